"""``run_surgery(model_dir, plan, out_dir)``: what ``facefem surgery MODEL PLAN -o OUT`` calls.

Reads from the model folder (the acquisition and tissue stages' outputs):

- ``face.vtp``: face mesh, point data ``u``, ``v`` (and ``boundary``), cell
  data ``alpha``, ``beta``, field data ``landmarks``;
- ``skull.vtp``: point data ``segment`` (0 skull, 1 mandible);
- ``springs.vtp``: the tissue springs (cell data ``k``, ``segment``, ``node``);
- the condylar axis, first found of: the plan's ``condylar_axis``,
  ``condylar_axis.json`` ({"left": [..], "right": [..]}), ``truth.json``
  (the phantom's ground truth), field data ``condylar_axis`` of skull.vtp,
  else detected on the skull mesh (:func:`detect_condyles`, recorded as a
  warning);
- ``muscles.json`` / ``muscles.toml`` (optional): placed muscles, moved with
  their bone.

Writes the files of :mod:`._outputs` into ``out_dir`` plus ``out_dir/model/``,
a post-operative model folder (``face.vtp`` with the post-op points and the
same (u, v), alpha, beta, boundary and landmarks moved; ``skull.vtp`` moved;
``springs.vtp`` with moved anchors; ``muscles.json`` moved) that the
expression stage takes like any model folder. Inputs are never modified;
``out_dir`` must not be the model folder.
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import InputError, OutputError, ReadError
from ._plan import SurgeryPlan, load_plan
from ._simulate import FaceModel, SoftTissue, SurgeryResult, simulate_surgery

__all__ = ["load_model", "run_surgery", "detect_condyles"]


def detect_condyles(skull_points, base, *, top_mm: float = 6.0) -> dict[str, list[float]]:
    """Condyle centres from the mandible mesh: per side, the mean of the mandible
    vertices within ``top_mm`` of that side's highest mandible point (the
    condylar head; the coronoid process lies lower on a normal mandible).

    Raises
    ------
    InputError
        No mandible vertices on one side.
    """
    p = np.asarray(skull_points, float)
    m = p[np.asarray(base).astype(np.int64) == 1]
    if len(m) < 10:
        raise InputError("cannot detect the condyles: the skull has no mandible vertices "
                         "(segment 1); give condylar_axis")
    mid = np.median(m[:, 0])
    out = {}
    for side, sel in (("left", m[:, 0] > mid + 10.0), ("right", m[:, 0] < mid - 10.0)):
        q = m[sel]
        if len(q) == 0:
            raise InputError(f"cannot detect the {side} condyle: no mandible vertices on that "
                             "side; give condylar_axis")
        top = q[:, 2].max()
        out[side] = [float(v) for v in q[q[:, 2] > top - top_mm].mean(0)]
    return out


def _read_json(path: Path) -> Any:
    try:
        return json.loads(path.read_text("utf-8"))
    except json.JSONDecodeError as exc:
        raise ReadError(f"{path}: not valid JSON ({exc})") from None


def _landmarks_from_field(fd: Any) -> dict[str, list[float]]:
    out = {}
    if isinstance(fd, Mapping):
        for k, v in fd.items():
            pos = v.get("position") if isinstance(v, Mapping) else v
            arr = np.asarray(pos, float).reshape(-1) if pos is not None else np.zeros(0)
            if arr.size == 3 and np.isfinite(arr).all():
                out[str(k)] = arr.tolist()
    return out


def load_model(model_dir: str | os.PathLike, *, plan: SurgeryPlan | None = None
               ) -> dict[str, Any]:
    """Read a model folder (module docstring) into the arrays of :func:`simulate_surgery`.

    Returns
    -------
    dict
        ``face`` (FaceModel), ``skull`` {points, triangles, segment}, ``tissue``
        (SoftTissue), ``condylar_axis``, ``muscles`` (dict or None), ``polys``
        (the read vtkPolyData), ``warnings``, ``sources``.
    """
    from ..io import field_json, polydata_to_arrays, read_vtp

    d = Path(model_dir)
    if not d.is_dir():
        raise ReadError(f"model folder {d}: no such folder")
    need = {"face": "acquisition", "skull": "acquisition", "springs": "tissue"}
    for name, stage in need.items():
        if not (d / f"{name}.vtp").is_file():
            raise ReadError(f"model folder {d}: no {name}.vtp (run the {stage} stage first)")
    polys = {n: read_vtp(d / f"{n}.vtp") for n in need}
    fa = polydata_to_arrays(polys["face"])
    sa = polydata_to_arrays(polys["skull"])
    pa = polydata_to_arrays(polys["springs"])
    pd = fa["point_data"]
    if "u" not in pd or "v" not in pd:
        raise InputError(f"{d / 'face.vtp'}: needs point arrays 'u' and 'v'")
    uv = np.stack([pd["u"], pd["v"]], 1).astype(float)
    face_lm = _landmarks_from_field(field_json(polys["face"], "landmarks"))
    face = FaceModel(fa["points"], uv, fa["triangles"], face_lm)
    n_tri = len(fa["triangles"])
    cd = fa["cell_data"]
    alpha = np.asarray(cd["alpha"], float)[-n_tri:] if "alpha" in cd else None
    beta = np.asarray(cd["beta"], float)[-n_tri:] if "beta" in cd else None
    warnings = []
    if alpha is None or beta is None:
        raise InputError(f"{d / 'face.vtp'}: no cell data 'alpha'/'beta' (run the tissue stage)")
    boundary = np.asarray(pd["boundary"]).astype(bool) if "boundary" in pd else None
    scd = pa["cell_data"]
    for key in ("k", "segment", "node"):
        if key not in scd:
            raise InputError(f"{d / 'springs.vtp'}: missing cell data {key!r}")
    s = len(scd["k"])
    lines = pa["lines"]
    node = np.asarray(scd["node"]).astype(np.int64)
    anchor = pa["points"][lines[:, 1]] if len(lines) == s else np.zeros((s, 3))
    tissue = SoftTissue(anchor=anchor, point=face.points[node], point_uv=uv[node],
                        k=np.asarray(scd["k"], float), segment=scd["segment"], alpha=alpha,
                        beta=beta, boundary=boundary, node=node)
    seg = sa["point_data"].get("segment")
    seg = np.zeros(len(sa["points"]), np.int64) if seg is None else np.rint(seg).astype(np.int64)
    skull = {"points": sa["points"], "triangles": sa["triangles"], "segment": seg}
    axis, source = None, None
    if plan is not None and plan.condylar_axis is not None:
        # placed (and resolved against the landmarks) by realise_plan
        return {"face": face, "skull": skull, "tissue": tissue, "condylar_axis": None,
                "condylar_axis_source": "plan", "muscles": _muscles(d), "polys": polys,
                "warnings": warnings}
    if (d / "condylar_axis.json").is_file():
        axis, source = _read_json(d / "condylar_axis.json"), "condylar_axis.json"
    if axis is None and (d / "truth.json").is_file():
        t = _read_json(d / "truth.json")
        if isinstance(t, Mapping) and isinstance(t.get("condylar_axis"), Mapping):
            axis, source = t["condylar_axis"], "truth.json"
    if axis is None:
        f = field_json(polys["skull"], "condylar_axis")
        if isinstance(f, Mapping):
            axis, source = f, "skull.vtp field data"
    if axis is None and not (seg == 1).any():
        # No separate mandible (e.g. headsq): plans without hinge moves still run.
        warnings.append("no mandible segment and no condylar axis: jaw rotation unavailable")
        return {"face": face, "skull": skull, "tissue": tissue, "condylar_axis": None,
                "condylar_axis_source": None, "muscles": _muscles(d), "polys": polys,
                "warnings": warnings}
    if axis is None:
        axis, source = detect_condyles(skull["points"], seg), "detected on the mandible mesh"
        warnings.append("condylar axis detected on the mandible mesh (highest mandible points "
                        "per side); give condylar_axis.json for a measured axis")
    if not isinstance(axis, Mapping) or not {"left", "right"} <= set(axis):
        raise InputError(f"condylar axis from {source} needs 'left' and 'right' points")
    axis = {"left": [float(v) for v in axis["left"]], "right": [float(v) for v in axis["right"]]}
    return {"face": face, "skull": skull, "tissue": tissue, "condylar_axis": axis,
            "condylar_axis_source": source, "muscles": _muscles(d), "polys": polys,
            "warnings": warnings}


def _muscles(d: Path):
    for name in ("muscles.json", "muscles.toml"):
        if (d / name).is_file():
            from ..muscles import load_muscle_file

            return load_muscle_file(d / name)
    return None


def _write_postop_model(res: SurgeryResult, model: dict, out: Path) -> dict[str, Path]:
    """A model folder of the post-operative head (module docstring)."""
    from ..io import field_json, polydata_to_arrays, set_field_json, write_text_atomic, write_vtp

    mdir = out / "model"
    mdir.mkdir(parents=True, exist_ok=True)
    paths = {}
    face_poly = model["polys"]["face"].NewInstance()
    face_poly.DeepCopy(model["polys"]["face"])
    _set_points(face_poly, res.face_post)
    lm = field_json(face_poly, "landmarks")
    post_lm = {r["landmark"]: r["post_mm"] for r in res.landmarks if r["kind"] == "soft"}
    if isinstance(lm, Mapping):
        new = {}
        for k, v in lm.items():
            if isinstance(v, Mapping) and k in post_lm:
                new[k] = dict(v, position=post_lm[k])
            elif k in post_lm:
                new[k] = post_lm[k]
            else:
                new[k] = v
        set_field_json(face_poly, "landmarks", new)
    set_field_json(face_poly, "surgery", {"plan": res.realised.plan.name,
                                          "warnings": res.warnings})
    paths["face"] = write_vtp(face_poly, mdir / "face.vtp")
    sk = res.skull
    paths["skull"] = write_vtp(res.skull_post, mdir / "skull.vtp",
                               triangles=res.skull_triangles_post,
                               point_data={"segment": sk.base.astype(np.uint8),
                                           "surgical_segment": sk.vertex_segment.astype(np.int32)},
                               field_data={"segments": sk.names,
                                           "condylar_axis": _moved_axis(res, model)})
    sp = model["polys"]["springs"].NewInstance()
    sp.DeepCopy(model["polys"]["springs"])
    arr = polydata_to_arrays(sp)
    pts = arr["points"].copy()
    lines = arr["lines"]
    tr = res.realised.segment_transforms()
    for sid in np.unique(res.spring_segment):
        m = res.spring_segment == sid
        pts[lines[m, 1]] = tr[int(sid)].apply(pts[lines[m, 1]])
    # the skin end of each spring follows its node
    pts[lines[:, 0]] = res.face_post[model["tissue"].node]
    _set_points(sp, pts)
    paths["springs"] = write_vtp(sp, mdir / "springs.vtp")
    axis = _moved_axis(res, model)
    if axis:
        paths["condylar_axis"] = write_text_atomic(mdir / "condylar_axis.json",
                                                   json.dumps(axis, indent=1) + "\n")
    if res.muscles_post is not None:
        from ..muscles import muscles_to_dict

        paths["muscles"] = write_text_atomic(
            mdir / "muscles.json", json.dumps(muscles_to_dict(res.muscles_post), indent=1) + "\n")
    return paths


def _moved_axis(res: SurgeryResult, model: dict) -> dict:
    """The condylar axis after surgery: each condyle moves with its segment."""
    refs = res.realised.refs
    if "condyle_l" not in refs:
        return {}
    axis = {"left": refs["condyle_l"], "right": refs["condyle_r"]}
    sk = res.skull
    tr = res.realised.segment_transforms()
    out = {}
    for side in ("left", "right"):
        p = np.asarray(axis[side], float)
        sid = int(sk.segment_of(p[None])[0])  # the segment of the nearest bone vertex
        out[side] = tr[sid].apply(p).tolist()
    return out


def _set_points(poly, pts: np.ndarray) -> None:
    from vtkmodules.util.numpy_support import numpy_to_vtk
    from vtkmodules.vtkCommonCore import vtkPoints

    vp = vtkPoints()
    vp.SetData(numpy_to_vtk(np.ascontiguousarray(pts, dtype=np.float64), deep=True))
    poly.SetPoints(vp)


def run_surgery(model_dir: str | os.PathLike, plan: str | os.PathLike | SurgeryPlan,
                out_dir: str | os.PathLike, *, use_boundary: bool = True,
                pictures: bool = True) -> dict[str, Any]:
    """Run a surgery plan on a model folder (module docstring for the files).

    Parameters
    ----------
    model_dir : path-like
    plan : path-like, preset name or SurgeryPlan
    out_dir : path-like
        Created if missing; must differ from ``model_dir``.

    Returns
    -------
    dict
        ``paths``, ``summary``, ``warnings`` and ``result`` (SurgeryResult).
    """
    t0 = time.perf_counter()
    out = Path(out_dir)
    if out.resolve() == Path(model_dir).resolve():
        raise OutputError(f"output folder {out} is the model folder; choose another "
                          "(inputs are never overwritten)")
    p = plan if isinstance(plan, SurgeryPlan) else load_plan(plan)
    model = load_model(model_dir, plan=p)
    sk = model["skull"]
    res = simulate_surgery(model["face"], sk["points"], sk["triangles"], sk["segment"],
                           model["tissue"], p, condylar_axis=model["condylar_axis"],
                           muscles=model["muscles"], use_boundary=use_boundary)
    res.warnings[:0] = model["warnings"]
    paths = write_surgery_outputs_for(res, model, out, pictures=pictures,
                                      extra={"inputs": {"model": str(model_dir),
                                                        "plan": p.source},
                                             "condylar_axis": {
                                                 k: res.realised.refs[f"condyle_{k[0]}"].tolist()
                                                 for k in ("left", "right")
                                                 if f"condyle_{k[0]}" in res.realised.refs},
                                             "condylar_axis_source":
                                                 model["condylar_axis_source"],
                                             "seconds": time.perf_counter() - t0})
    paths.update({f"model_{k}": v for k, v in _write_postop_model(res, model, out).items()})
    return {"paths": paths, "summary": res.summary(), "warnings": res.warnings, "result": res}


def write_surgery_outputs_for(res: SurgeryResult, model: dict, out: Path, **kw):
    from ._outputs import write_surgery_outputs

    return write_surgery_outputs(res, out, face_uv=model["face"].uv,
                                 face_triangles=model["face"].triangles,
                                 skull_base=model["skull"]["segment"], **kw)
