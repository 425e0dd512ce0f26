"""Compare two FaceFEM output folders (e.g. ``make demo`` before and after a refactor).

Run:  .venv/bin/python tests/support/compare_outputs.py OLD NEW [--atol 0]

Every file of either folder is compared by what it holds, not by its bytes alone:
VTK XML files by their points, cells and every point/cell array and field-data
string; JSON by value (run times and the folders' own paths are left out); PNG by
pixels; volumes by voxels and geometry (a gzip stream carries its time); AU
libraries (``.fau``) by their fields; anything else by bytes with the folder
paths normalised. Prints one line per file that differs (and the largest
difference of each array) and a summary; exits 1 when anything differs beyond
``--atol``.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

#: JSON keys whose values are run times, not results.
VOLATILE_KEYS = {"seconds", "timings_s", "timing_s", "timing", "elapsed_s", "total_s", "time_s"}


def _norm_text(text: str, root: Path) -> str:
    return text.replace(str(root.resolve()), "<ROOT>").replace(str(root), "<ROOT>")


def _json_clean(obj, root: Path):
    if isinstance(obj, dict):
        return {k: _json_clean(v, root) for k, v in obj.items() if k not in VOLATILE_KEYS}
    if isinstance(obj, list):
        return [_json_clean(v, root) for v in obj]
    if isinstance(obj, str):
        return _norm_text(obj, root)
    return obj


def _diff_values(a, b, where: str, atol: float, out: list[str]) -> None:
    if isinstance(a, dict) and isinstance(b, dict):
        for k in sorted(set(a) | set(b)):
            if k not in a or k not in b:
                out.append(f"{where}.{k}: only in {'new' if k in b else 'old'}")
            else:
                _diff_values(a[k], b[k], f"{where}.{k}", atol, out)
    elif isinstance(a, list) and isinstance(b, list) and len(a) == len(b):
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            _diff_values(x, y, f"{where}[{i}]", atol, out)
    elif isinstance(a, (int, float)) and isinstance(b, (int, float)) and not isinstance(
            a, bool):
        if not (a == b or abs(a - b) <= atol):
            out.append(f"{where}: {a!r} -> {b!r}")
    elif a != b:
        out.append(f"{where}: {str(a)[:80]!r} -> {str(b)[:80]!r}")


def _vtk_arrays(path: Path, root: Path) -> dict[str, np.ndarray | str]:
    from vtkmodules.util.numpy_support import vtk_to_numpy
    from vtkmodules.vtkIOXML import (
        vtkXMLImageDataReader,
        vtkXMLPolyDataReader,
        vtkXMLUnstructuredGridReader,
    )

    reader = {".vtp": vtkXMLPolyDataReader, ".vti": vtkXMLImageDataReader,
              ".vtu": vtkXMLUnstructuredGridReader}[path.suffix]()
    reader.SetFileName(str(path))
    reader.Update()
    data = reader.GetOutput()
    out: dict[str, np.ndarray | str] = {}
    if data.IsA("vtkImageData"):
        out["image.geometry"] = np.array(list(data.GetDimensions()) + list(data.GetSpacing())
                                         + list(data.GetOrigin()), float)
    else:
        if data.GetPoints() is not None:
            out["points"] = vtk_to_numpy(data.GetPoints().GetData())
        if data.IsA("vtkPolyData"):
            for kind in ("Polys", "Lines", "Verts", "Strips"):
                c = getattr(data, f"Get{kind}")()
                if c.GetNumberOfCells():
                    out[f"{kind.lower()}.connectivity"] = vtk_to_numpy(c.GetConnectivityArray())
                    out[f"{kind.lower()}.offsets"] = vtk_to_numpy(c.GetOffsetsArray())
        elif data.GetCells() is not None:
            out["cells.connectivity"] = vtk_to_numpy(data.GetCells().GetConnectivityArray())
            out["cells.types"] = vtk_to_numpy(data.GetCellTypesArray())
    for prefix, attrs in (("point", data.GetPointData()), ("cell", data.GetCellData())):
        for i in range(attrs.GetNumberOfArrays()):
            arr = attrs.GetAbstractArray(i)
            out[f"{prefix}.{arr.GetName()}"] = vtk_to_numpy(arr)
    fd = data.GetFieldData()
    for i in range(fd.GetNumberOfArrays()):
        arr = fd.GetAbstractArray(i)
        if arr.IsA("vtkStringArray"):
            text = "\n".join(arr.GetValue(j) for j in range(arr.GetNumberOfValues()))
            try:
                out[f"field.{arr.GetName()}"] = json.dumps(_json_clean(json.loads(text), root),
                                                           sort_keys=True)
            except json.JSONDecodeError:
                out[f"field.{arr.GetName()}"] = _norm_text(text, root)
        else:
            out[f"field.{arr.GetName()}"] = vtk_to_numpy(arr)
    return out


def _compare_arrays(a: dict, b: dict, atol: float, out: list[str]) -> None:
    for k in sorted(set(a) | set(b)):
        if k not in a or k not in b:
            out.append(f"{k}: only in {'new' if k in b else 'old'}")
            continue
        x, y = a[k], b[k]
        if isinstance(x, str) or isinstance(y, str):
            if x != y:
                sub: list[str] = []
                try:
                    _diff_values(json.loads(x), json.loads(y), k, atol, sub)
                except (json.JSONDecodeError, TypeError):
                    sub = [f"{k}: text differs"]
                out += sub or [f"{k}: text differs"]
            continue
        if x.shape != y.shape or x.dtype != y.dtype:
            out.append(f"{k}: {x.dtype}{x.shape} -> {y.dtype}{y.shape}")
            continue
        if not np.array_equal(x, y, equal_nan=x.dtype.kind == "f"):
            d = float(np.nanmax(np.abs(x.astype(float) - y.astype(float))))
            if d > atol:
                out.append(f"{k}: max |difference| {d:.3g}")


def compare_file(old: Path, new: Path, roots: tuple[Path, Path], atol: float) -> list[str]:
    """The differences between two files of one name (empty when they agree)."""
    out: list[str] = []
    suf = old.suffix.lower()
    if suf in (".vtp", ".vti", ".vtu"):
        _compare_arrays(_vtk_arrays(old, roots[0]), _vtk_arrays(new, roots[1]), atol, out)
    elif suf == ".json":
        a = _json_clean(json.loads(old.read_text()), roots[0])
        b = _json_clean(json.loads(new.read_text()), roots[1])
        _diff_values(a, b, old.name, atol, out)
    elif suf == ".png":
        from PIL import Image

        x, y = np.asarray(Image.open(old)), np.asarray(Image.open(new))
        if x.shape != y.shape:
            out.append(f"picture size {x.shape} -> {y.shape}")
        elif not np.array_equal(x, y):
            frac = float(np.mean(np.any(x != y, axis=-1) if x.ndim == 3 else x != y))
            out.append(f"{100 * frac:.2f} % of the pixels differ")
    elif suf in (".nrrd", ".nhdr", ".mha", ".mhd", ".nii", ".gz"):
        from pipeline.io import read_volume

        va, vb = read_volume(old), read_volume(new)
        geo = [np.array(list(v.spacing) + list(v.origin) + list(np.ravel(v.direction)), float)
               for v in (va, vb)]
        _compare_arrays({"voxels": np.asarray(va.array), "geometry": geo[0]},
                        {"voxels": np.asarray(vb.array), "geometry": geo[1]}, atol, out)
    elif suf == ".npz":
        with np.load(old, allow_pickle=False) as za, np.load(new, allow_pickle=False) as zb:
            def arrays(z):
                return {k: str(z[k][()]) if z[k].dtype.kind == "U" else z[k] for k in z.files}

            # float64 unit solves (the surgery basis): a BLAS with another thread count
            # rounds the last bits differently; 1e-12 of each array's largest value
            xa, xb = arrays(za), arrays(zb)
            tol = max([atol] + [1e-12 * float(np.abs(v).max()) for v in xa.values()
                                if isinstance(v, np.ndarray) and v.dtype.kind == "f" and v.size])
            _compare_arrays(xa, xb, tol, out)
    elif suf == ".fau":
        from pipeline.facs import AULibrary

        la, lb = AULibrary.load(old), AULibrary.load(new)
        if la.names != lb.names:
            out.append("AU field names differ")
        else:
            _compare_arrays({"x0": np.asarray(la.x0), "fields": np.asarray(la.stack)},
                            {"x0": np.asarray(lb.x0), "fields": np.asarray(lb.stack)}, atol, out)
    else:
        a, b = old.read_bytes(), new.read_bytes()
        if a != b:
            try:
                same = _norm_text(a.decode(), roots[0]) == _norm_text(b.decode(), roots[1])
            except UnicodeDecodeError:
                same = False
            if not same:
                out.append("bytes differ")
    return out


def compare_folders(old: Path, new: Path, atol: float = 0.0) -> dict[str, list[str]]:
    """relative path -> differences, for every file that differs or is only on one side."""
    fa = {p.relative_to(old) for p in old.rglob("*") if p.is_file()}
    fb = {p.relative_to(new) for p in new.rglob("*") if p.is_file()}
    res: dict[str, list[str]] = {}
    for rel in sorted(fa | fb):
        if rel not in fa or rel not in fb:
            res[str(rel)] = [f"only in {'new' if rel in fb else 'old'}"]
            continue
        d = compare_file(old / rel, new / rel, (old, new), atol)
        if d:
            res[str(rel)] = d
    return res


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("old", type=Path)
    ap.add_argument("new", type=Path)
    ap.add_argument("--atol", type=float, default=0.0,
                    help="largest accepted absolute difference of a number (default 0: exact)")
    args = ap.parse_args(argv)
    res = compare_folders(args.old, args.new, args.atol)
    n = sum(1 for p in args.old.rglob("*") if p.is_file())
    for rel, diffs in res.items():
        print(f"{rel}: " + "; ".join(diffs[:6]) + (f" (+{len(diffs) - 6} more)"
                                                 if len(diffs) > 6 else ""))
    print(f"{n} files in {args.old}; {len(res)} differ"
          + (f" beyond {args.atol:g}" if args.atol else ""))
    return 1 if res else 0


if __name__ == "__main__":
    raise SystemExit(main())
