"""Tissue-stage benchmark: the vectorised ray caster against a dense brute force and the
previous k-d tree search, the whole stage on the small head phantom's model folder, and the
tissue stage on the full phantom's 20,000-vertex face, new against the previous code in the
same process.

Prints ratios against baselines measured in the same run and replaces the
"Tissue" section of benchmarks/RESULTS.md. Run: ``.venv/bin/python benchmarks/tissue.py
[--model DIR]`` with DIR a model folder of the full phantom (``facefem phantom --size full``
then ``facefem acquire``; without it one is built, ~1 min). ``--quick`` skips the full model.
"""

from __future__ import annotations

import argparse
import contextlib
import datetime
import os
import platform
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from pipeline import geometry, tissue  # noqa: E402
from pipeline.tissue import _maps, _model  # noqa: E402
from pipeline.tissue._maps import _reference_locate_pixels  # noqa: E402
from pipeline.tissue._model import _crosses_face, _reference_crosses_face  # noqa: E402


def _brute(pts, tris, o, d, max_t, chunk=64):
    """Dense Moller-Trumbore of every ray against every triangle (the baseline)."""
    v0 = pts[tris[:, 0]]
    e1, e2 = pts[tris[:, 1]] - v0, pts[tris[:, 2]] - v0
    out = np.full(len(o), np.inf)
    for s in range(0, len(o), chunk):
        oc, dc = o[s:s + chunk], d[s:s + chunk]
        p = np.cross(dc[:, None, :], e2[None])
        det = np.einsum("tk,rtk->rt", e1, p)
        with np.errstate(divide="ignore", invalid="ignore"):
            inv = 1.0 / det
            tv = oc[:, None, :] - v0[None]
            u = np.einsum("rtk,rtk->rt", tv, p) * inv
            q = np.cross(tv, e1[None])
            v = np.einsum("rk,rtk->rt", dc, q) * inv
            t = np.einsum("tk,rtk->rt", e2, q) * inv
        hit = (np.abs(det) > 1e-12) & (u >= 0) & (v >= 0) & (u + v <= 1) & (t >= 0) & (t <= max_t)
        out[s:s + chunk] = np.where(hit, t, np.inf).min(axis=1)
    return out


def bench_rays(lines):
    from skimage.measure import marching_cubes

    # a closed "skull": marching cubes of an ellipsoid shell, ~40k triangles
    g = np.mgrid[-80:81:2.0, -90:91:2.0, -80:81:2.0]
    f = (g[0] / 70) ** 2 + (g[1] / 80) ** 2 + (g[2] / 72) ** 2
    verts, faces, _, _ = marching_cubes(f, 1.0, spacing=(2.0, 2.0, 2.0))
    pts = verts - verts.mean(axis=0)
    rng = np.random.default_rng(0)
    n = 2000
    d = rng.normal(size=(n, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    o = 10.0 * rng.normal(size=(n, 3))
    loc = geometry.TriangleLocator(pts, faces)
    t0 = time.perf_counter()
    t, _ = loc.intersect(o, d, 150.0)
    fast = time.perf_counter() - t0
    t0 = time.perf_counter()
    tr, _ = loc.reference_intersect(o, d, 150.0)
    ref = time.perf_counter() - t0
    t0 = time.perf_counter()
    tb = _brute(pts, faces, o, d, 150.0)
    slow = time.perf_counter() - t0
    agree = np.allclose(t[np.isfinite(tb)], tb[np.isfinite(tb)], atol=1e-9) and \
        np.array_equal(np.isfinite(t), np.isfinite(tb))
    lines.append(f"ray casting, {n} rays x {len(faces)} triangles: TriangleLocator "
                 f"{fast:.3f} s (grid search incl. building it), previous k-d tree search "
                 f"{ref:.3f} s (ratio {ref / fast:.1f}x, identical first hits: "
                 f"{np.array_equal(t, tr)}), dense brute force {slow:.2f} s (ratio "
                 f"{slow / fast:.0f}x, same first hits: {agree})")


def bench_stage(lines):
    from pipeline.acquisition import run_acquisition
    from pipeline.io import read_volume, read_vtp
    from sample_volumes import make_phantom

    ph = make_phantom("small")
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp) / "model"
        t0 = time.perf_counter()
        run_acquisition(ph.ct, out_dir=d, labels=ph.labels, target_vertices=3000, picture=False)
        t_acq = time.perf_counter() - t0
        t0 = time.perf_counter()
        out = tissue.run_tissue(d)
        t_tis = time.perf_counter() - t0
        c = out["model"].counts
        face = tissue.as_surface(read_vtp(d / "face.vtp"), "face")
        skull = read_vtp(d / "skull.vtp")
        labels = read_volume(d / "labels.vti")
        times = {}
        for samp in ("nearest", "linear"):
            t0 = time.perf_counter()
            tissue.build_tissue_model(face, skull, labels, sampling=samp, on_missing="rigid")
            times[samp] = time.perf_counter() - t0
        t0 = time.perf_counter()
        tissue.build_tissue_model(face, skull, labels, struts=False, on_missing="rigid")
        t_nostrut = time.perf_counter() - t0
    lines.append(f"small phantom (3 mm voxels), {face.n_points} face nodes, {c['springs']} springs "
                 f"({c['main']} main): run_tissue {t_tis:.2f} s incl. I/O and picture "
                 f"(baseline: run_acquisition on the same phantom {t_acq:.2f} s, ratio "
                 f"{t_tis / t_acq:.2f}x)")
    ratio = times["linear"] / times["nearest"]
    lines.append(f"build_tissue_model: linear (partial-volume) sampling {times['linear']:.2f} s, "
                 f"nearest {times['nearest']:.2f} s (ratio {ratio:.2f}x); main springs only "
                 f"{t_nostrut:.2f} s")


def _reference_fraction_lengths(spring, piece, fractions):
    """The previous fraction_lengths (np.add.at)."""
    w = (piece[spring])[:, None] * fractions
    out = np.zeros((len(piece), fractions.shape[1]))
    np.add.at(out, spring, w)
    return out


@contextlib.contextmanager
def _previous_code():
    """Swap the previous implementations in: k-d tree ray search, crossing test built on it,
    k-d tree pixel location and np.add.at run lengths (the code before the grid search)."""
    saved = (geometry.TriangleLocator.intersect, _model._crosses_face, _maps.locate_pixels,
             _model.fraction_lengths)
    geometry.TriangleLocator.intersect = geometry.TriangleLocator.reference_intersect
    _model._crosses_face = _reference_crosses_face
    _maps.locate_pixels = _reference_locate_pixels
    _model.fraction_lengths = _reference_fraction_lengths
    try:
        yield
    finally:
        (geometry.TriangleLocator.intersect, _model._crosses_face, _maps.locate_pixels,
         _model.fraction_lengths) = saved


def _full_model(tmp: Path) -> Path:
    from pipeline.acquisition import run_acquisition
    from sample_volumes import make_phantom

    ph = make_phantom("full")
    d = tmp / "full_model"
    run_acquisition(ph.ct, out_dir=d, labels=ph.labels, picture=False)
    return d


def _load_outputs(d: Path) -> dict:
    import json

    from vtkmodules.util.numpy_support import vtk_to_numpy

    from pipeline.io import read_vtp

    out = {}
    for name in ("springs.vtp", "face.vtp"):
        poly = read_vtp(d / name)
        out[name + ":points"] = vtk_to_numpy(poly.GetPoints().GetData())
        for kind, data in (("pd", poly.GetPointData()), ("cd", poly.GetCellData())):
            for i in range(data.GetNumberOfArrays()):
                out[f"{name}:{kind}:{data.GetArrayName(i)}"] = vtk_to_numpy(data.GetArray(i))
    info = json.loads((d / "tissue.json").read_text())
    info.pop("inputs", None)
    out["tissue.json"] = json.dumps(info, sort_keys=True)
    out["stiffness.png"] = (d / "stiffness.png").read_bytes()
    return out


def _same(a: dict, b: dict) -> bool:
    def eq(x, y):
        if isinstance(x, np.ndarray):
            return x.dtype == y.dtype and np.array_equal(x, y, equal_nan=x.dtype.kind == "f")
        return x == y

    return a.keys() == b.keys() and all(eq(a[k], b[k]) for k in a)


def bench_full(lines, model: Path | None):
    """The tissue stage on the full phantom's face: crossing test, skull rays, pixel location
    and the whole run_tissue, new against the previous code in the same process."""
    from pipeline.io import read_vtp

    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        src = model if model is not None else _full_model(tmp)
        face = tissue.as_surface(read_vtp(src / "face.vtp"), "face")
        # the segments the stage tests for crossing the face (all its calls, in order)
        seen = []

        def record(loc, starts, ends):
            seen.append((loc, starts.copy(), ends.copy()))
            return _crosses_face(loc, starts, ends)

        _model._crosses_face = record
        try:
            d = tmp / "run0"
            shutil.copytree(src, d)
            tissue.run_tissue(d)
        finally:
            _model._crosses_face = _crosses_face
        n_seg = sum(len(s) for _, s, _ in seen)
        t_new = t_old = np.inf
        same = True
        for _ in range(2):  # interleaved, best of two: the machine is shared
            t0 = time.perf_counter()
            new = [_crosses_face(loc, s, e) for loc, s, e in seen]
            t_new = min(t_new, time.perf_counter() - t0)
            t0 = time.perf_counter()
            old = [_reference_crosses_face(loc, s, e) for loc, s, e in seen]
            t_old = min(t_old, time.perf_counter() - t0)
            same &= all(np.array_equal(a, b) for a, b in zip(new, old, strict=True))
        n_cross = int(sum(a.sum() for a in new))
        lines.append(f"full phantom, {face.n_points} face nodes, {len(face.triangles)} "
                     f"triangles: crossing test over the stage's {n_seg} segments ({len(seen)} "
                     f"calls, {n_cross} cross): grid search {t_new:.2f} s, previous k-d tree "
                     f"search {t_old:.2f} s, ratio {t_old / t_new:.1f}x (identical: {same})")

        # the whole stage, new and previous code, interleaved; outputs compared
        times = {"new": [], "previous": []}
        outs = {}
        for rep in range(2):
            for which in ("new", "previous"):
                d = tmp / f"run_{which}_{rep}"
                shutil.copytree(src, d)
                with _previous_code() if which == "previous" else contextlib.nullcontext():
                    t0 = time.perf_counter()
                    res = tissue.run_tissue(d)
                    times[which].append(time.perf_counter() - t0)
                outs[which] = _load_outputs(d)
                c = res["summary"]["counts"]
        t_n, t_p = min(times["new"]), min(times["previous"])
        load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
        lines.append(f"run_tissue on it ({c['springs']} springs: {c['main']} main, "
                     f"{c['flagged']} flagged, {c['repaired']} repaired, {c['dropped_main']} "
                     f"main + {c['dropped_strut']} strut dropped): {t_n:.2f} s, previous code "
                     f"{t_p:.2f} s (best of 2 each, interleaved; load average {load:.1f}), ratio "
                     f"{t_p / t_n:.2f}x; every written array, tissue.json and stiffness.png "
                     f"identical: {_same(outs['new'], outs['previous'])}")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", type=Path, help="model folder of the full phantom")
    ap.add_argument("--quick", action="store_true", help="skip the full phantom")
    args = ap.parse_args()
    lines = []
    bench_rays(lines)
    bench_stage(lines)
    if not args.quick:
        bench_full(lines, args.model)
    stamp = datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%d %H:%M UTC")
    note = ("" if args.quick else
            "\n\"Previous code\" is the k-d tree ray search "
            "(`TriangleLocator.reference_intersect`), the "
            "crossing test built on it (`_reference_crosses_face`), the k-d tree pixel location "
            "(`_reference_locate_pixels`) and np.add.at run lengths, swapped in within the same "
            "process. The machine's 2 cores are shared with other engineers' jobs: absolute "
            "times move by tens of percent with their load (the load average is printed); the "
            "ratios come from interleaved runs and are steadier.\n")
    section = (f"## Tissue\n\n`benchmarks/tissue.py`, {stamp}, {platform.machine()}, numpy "
               f"{np.__version__}, 2 shared cores.\n\n```\n" + "\n".join(lines) + "\n```\n"
               + note)
    print(section)
    res = ROOT / "benchmarks" / "RESULTS.md"
    text = res.read_text() if res.exists() else "# Benchmark results\n"
    if "## Tissue\n" in text:
        head, rest = text.split("## Tissue\n", 1)
        nxt = rest.find("\n## ")
        tail = rest[nxt + 1:] if nxt >= 0 else ""
        text = head + section + ("\n" + tail if tail else "")
    else:
        text = text.rstrip("\n") + "\n\n" + section
    from pipeline.io import write_text_atomic

    write_text_atomic(res, text)


if __name__ == "__main__":
    main()
