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

import dataclasses
import os
import time
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import InputError, OutputError
from ..model import MANIFEST, HeadModel, Surface, read_model, write_model
from ..muscles import muscles_to_dict, parse_muscles
from ._basis import basis_of_model
from ._plan import SurgeryPlan, load_plan
from ._simulate import SurgeryResult, simulate_surgery

__all__ = ["run_surgery", "read_surgery_model", "simulate_model", "postop_model"]


def _write_postop_model(res: SurgeryResult, model: HeadModel, out: Path) -> dict[str, Path]:
    """The post-operative model folder ``out/model`` (module docstring)."""
    return write_model(postop_model(res, model), out / "model")


def postop_model(res: SurgeryResult, model: HeadModel) -> HeadModel:
    """The post-operative head model of a simulation (in memory; module docstring): the
    face at its post-operative points with the same (u, v) and tissue maps, the moved
    skull and condylar axis, the springs with moved anchors, the moved muscles."""
    face = model.face.with_points(res.face_post)
    face.landmarks = {r["landmark"]: r["post_mm"] for r in res.landmarks if r["kind"] == "soft"}
    face.field_data["surgery"] = {"plan": res.realised.plan.name, "warnings": res.warnings}
    sk = res.skull
    axis = _moved_axis(res)
    skull = Surface(res.skull_post, res.skull_triangles_post, name="skull",
                    point_data={"segment": sk.base.astype(np.uint8),
                                "surgical_segment": sk.vertex_segment.astype(np.int32)},
                    field_data={"segments": sk.names, "condylar_axis": axis})
    t = model.tissue
    anchor = t.anchor.copy()
    tr = res.realised.segment_transforms()
    for sid in np.unique(res.spring_segment):
        m = res.spring_segment == sid
        anchor[m] = tr[int(sid)].apply(t.anchor[m])
    # the skin end of each spring follows its node
    tissue = dataclasses.replace(t.soft_tissue(), anchor=anchor, point=res.face_post[t.node])
    post = HeadModel(face=face, skull=skull, tissue=tissue,
                     muscles=None if res.muscles_post is None
                     else muscles_to_dict(res.muscles_post),
                     condylar_axis=axis or None,
                     sources={k: model.sources[k] for k in ("face", "springs")})
    return post


def _moved_axis(res: SurgeryResult) -> dict:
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
    model = read_surgery_model(model_dir, p)
    res = simulate_model(model, p, use_boundary=use_boundary)
    paths = write_surgery_outputs_for(res, model, out, pictures=pictures,
                                      extra={"inputs": _provenance(model_dir, p),
                                             "condylar_axis": {
                                                 k: res.realised.refs[f"condyle_{k[0]}"].tolist()
                                                 for k in ("left", "right")
                                                 if f"condyle_{k[0]}" in res.realised.refs},
                                             "condylar_axis_source":
                                                 model.condylar_axis_source,
                                             "seconds": time.perf_counter() - t0})
    paths.update({f"model_{k}": v for k, v in _write_postop_model(res, model, out).items()})
    return {"paths": paths, "summary": res.summary(), "warnings": res.warnings, "result": res}


def write_surgery_outputs_for(res: SurgeryResult, model: HeadModel, out: Path, **kw):
    from ._outputs import write_surgery_outputs

    return write_surgery_outputs(res, out, face_uv=model.face.uv,
                                 face_triangles=model.face.triangles,
                                 skull_base=model.skull_segment, **kw)


def simulate_model(model: HeadModel, plan: str | os.PathLike | SurgeryPlan, *,
                   use_boundary: bool = True, solver=None, check_collisions: bool = True,
                   basis: Any = "auto") -> SurgeryResult:
    """A surgery plan on a head model (:func:`simulate_surgery` on its face, skull, soft
    tissue, muscles and condylar axis); the model's reading warnings come first in the
    result's.

    ``basis``: a :class:`SurgeryBasis`, None (always factorise), or ``"auto"``: the
    model folder's ``surgery_basis.npz`` when it was built on the model as it is
    (:func:`basis_of_model`; a stale one is named in a note).
    """
    p = plan if isinstance(plan, SurgeryPlan) else load_plan(plan)
    if model.skull is None or model.tissue is None:
        raise InputError("surgery needs a head model with a skull and soft tissue (springs)")
    muscles = None
    if model.muscles is not None:
        muscles = parse_muscles(model.muscles, source=str(model.files.get("muscles",
                                                                          "muscles")))
    note = None
    if isinstance(basis, str):
        if basis != "auto":
            raise InputError(f"basis must be a SurgeryBasis, None or 'auto', got {basis!r}")
        basis, note = (None, None) if solver is not None else basis_of_model(model)
    res = simulate_surgery(model.face, model.skull.points, model.skull.triangles,
                           model.skull_segment, model.tissue, p,
                           condylar_axis=model.condylar_axis, muscles=muscles,
                           use_boundary=use_boundary, solver=solver,
                           check_collisions=check_collisions, basis=basis)
    res.warnings[:0] = model.warnings + ([f"note: {note}"] if note else [])
    return res


def read_surgery_model(model_dir: str | os.PathLike, plan: SurgeryPlan | None = None
                       ) -> HeadModel:
    """The parts of a model folder surgery needs (:func:`pipeline.model.read_model`); a
    plan that places its own condylar axis (resolved by :func:`realise_plan`) skips the
    folder's."""
    own_axis = plan is not None and plan.condylar_axis is not None
    model = read_model(model_dir, parts=("face", "skull", "springs", "muscles")
                       + (() if own_axis else ("condylar_axis",)))
    if own_axis:
        model.condylar_axis_source = "plan"
    return model


def _provenance(model_dir, plan: SurgeryPlan) -> dict:
    """The surgery's inputs by content digest (the model's manifest, a plan file) or preset
    name, never by path (a folder named after the patient must not reach an output)."""
    from ..io import content_digest

    manifest = Path(model_dir) / MANIFEST
    src = plan.source
    is_file = not src.startswith("preset ") and src != "<dict>" and Path(src).is_file()
    return {"model": f"sha256:{content_digest(manifest)}" if manifest.is_file() else None,
            "plan": f"sha256:{content_digest(src)}" if is_file else src}
