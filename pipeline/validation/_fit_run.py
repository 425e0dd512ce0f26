"""``facefem fit``: read a model and a target, fit the AU (or emotion) weights, write.

The target is a surface (``.vtp``, ``.stl``, ``.ply``, ``.obj``: aligned onto the rest
face on the stable regions as ``facefem compare`` does, then refined with the weights)
or a landmark file (JSON, CSV, Slicer ``.mrk.json``: started from the Kabsch fit of the
upper-face landmarks); landmarks of a surface target (field data ``landmarks`` of a
``.vtp``, or ``landmarks=``) are fitted with it.

Writes into the output folder (each file atomically):

- ``fit_expression.json``: the weights as an expression file
  (``facefem express MODEL --expression fit_expression.json -o face.vtp`` composes it);
- ``fit.json``: the weights, every variable's identifiability, the RMS residuals before
  and after, per aesthetic unit (surface targets) and per landmark, the pose, the notes;
- ``fit.vtp``: the fitted face (the render mesh as ``facefem express`` composes it) with
  point arrays ``residual_mm`` (signed distance to the target, + outside; NaN where
  the target does not reach or for a landmark target), ``residual_before_mm`` (the
  rest face's), ``displacement`` (mm, from the rest face), ``unit``, ``u``, ``v``, and
  field data ``landmarks`` (the model's landmarks on the fitted face) and ``fit``.

The picture (``fit.png``) is drawn by the command line (:mod:`pipeline.pictures`).
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from .._progress import Progress, report, scaled
from ..errors import InputError, LandmarkError
from ._align import kabsch
from ._compare import UPPER_FACE_LANDMARKS, align_region, compare_surfaces
from ._distance import signed_distance
from ._fit import FitResult, fit_basis, fit_weights
from ._statistics import distance_statistics
from ._units import REQUIRED_LANDMARKS, UNIT_CODES, UNITS

__all__ = ["FIT_FILES", "LANDMARK_SUFFIXES", "MIN_LANDMARKS", "run_fit"]

#: What :func:`run_fit` writes (and the command line's picture).
FIT_FILES = {"expression": "fit_expression.json", "json": "fit.json", "vtp": "fit.vtp",
             "png": "fit.png"}
#: Targets read as landmark files.
LANDMARK_SUFFIXES = (".json", ".csv")
#: The least number of landmarks a target of landmarks alone needs.
MIN_LANDMARKS = 5


def _read_model(model):
    """(face Surface, AULibrary) of a model folder."""
    from ..facs import LIBRARY_FILE, AULibrary
    from ..model import model_folder_of, read_model

    d = model_folder_of(model)
    face = read_model(d, parts=("face",)).face
    lib = AULibrary.load(d / LIBRARY_FILE)
    if lib.triangles is None:
        raise InputError(f"{d / LIBRARY_FILE} has no render triangles: rebuild it with "
                         "facefem library")
    return face, lib


def _check_landmarks(target: Mapping[str, Any], model: Mapping[str, Any], where: str
                     ) -> dict[str, np.ndarray]:
    """The target's landmarks the model has; an unknown name is an error (a misspelt
    label would silently leave a landmark out), hard-tissue names are left out."""
    from ..cephalometry import HARD_LANDMARKS

    unknown = sorted(k for k in target if k not in model and k not in HARD_LANDMARKS)
    if unknown:
        raise LandmarkError(f"{where}: unknown landmark name(s) {', '.join(unknown)}; the "
                            f"model's face has {', '.join(sorted(model))}")
    return {k: np.asarray(v, float).reshape(3) for k, v in target.items() if k in model}


def _render_face(face, lib):
    """The rest render mesh as a Surface with the face's (u, v), landmarks and lip line
    (what the aesthetic units need)."""
    from ..model import Surface

    fd = {k: face.field_data[k] for k in ("mouth",) if k in face.field_data}
    if lib.uv is None:
        raise InputError("the AU library has no (u, v) of its render mesh: rebuild it with "
                         "facefem library")
    return Surface(lib.x0, lib.triangles, uv=lib.uv, landmarks=face.landmarks,
                   field_data=fd, name="model face")


def run_fit(model: str | os.PathLike, target: str | os.PathLike, out_dir: str | os.PathLike,
            *, landmarks: str | os.PathLike | None = None, kind: str = "aus",
            sided: bool = False, progress: Progress | None = None,
            **options: Any) -> dict[str, Any]:
    """Fit the weights that best explain ``target`` on ``model``; write ``out_dir``.

    Parameters
    ----------
    model : path-like
        A model folder with its AU library (``facefem run``; a surgery's ``OUT/model``).
    target : path-like
        A surface (``.vtp``, ``.stl``, ``.ply``, ``.obj``, mm, the same head) or a
        landmark file (``.json``, ``.csv``, ``.mrk.json``; LPS mm).
    out_dir : path-like
        Output folder (created; its files replaced). May be neither input nor hold them.
    landmarks : path-like, optional
        The target's landmarks (JSON, CSV, Slicer markups), fitted with the surface;
        they replace those of a ``.vtp`` target of the same names.
    kind : {"aus", "emotions"}
    sided : bool
        Left and right AUs apart.
    **options
        Passed to :func:`pipeline.validation.fit_weights` (``landmark_weight``,
        ``max_points``, ``rtol``, ...).

    Returns
    -------
    dict
        ``fit`` (:class:`FitResult`), ``face`` (the fitted face Surface), ``document``
        (the JSON written), ``paths`` (name -> Path), ``kind`` ("surface" or
        "landmarks"), ``comparison`` (the start's :class:`Comparison` or None).

    Raises
    ------
    InputError, LandmarkError, ReadError, FormatError
        Unreadable inputs; a target of another kind; unknown landmark names; too few
        landmarks; surfaces that do not overlap after alignment; a unit the target does
        not cover (as ``facefem compare``).
    """
    from ..acquisition import read_points
    from ..io import SURFACE_SUFFIXES, check_not_input, read_surface, write_text_atomic
    from ..model import Surface

    out = Path(out_dir)
    inputs = {"model": model, "target": target, "landmarks file": landmarks}
    check_not_input(out, inputs)
    for name in FIT_FILES.values():
        check_not_input(out / name, inputs)
    # every input is read and checked before the first progress line
    face, lib = _read_model(model)
    basis = fit_basis(lib, kind=kind, sided=sided)
    model_lms = face.landmarks
    tpath = Path(target)
    is_points = tpath.suffix.lower() in LANDMARK_SUFFIXES
    if not is_points and tpath.suffix.lower() not in SURFACE_SUFFIXES:
        raise InputError(f"{tpath}: the target must be a surface ({', '.join(SURFACE_SUFFIXES)}) "
                         f"or a landmark file (.json, .csv, .mrk.json), got "
                         f"'{tpath.suffix or tpath.name}'")
    tgt = None
    given: dict[str, Any] = {}
    if is_points:
        given = _check_landmarks(read_points(tpath), model_lms, str(tpath))
    else:
        tgt = Surface.from_polydata(read_surface(tpath), name="target")
        if len(np.unique(tgt.triangles)) < 3 * MIN_LANDMARKS:
            raise InputError(f"{tpath}: the target surface has only "
                             f"{len(np.unique(tgt.triangles))} points in triangles: too few "
                             "to fit")
        given = _check_landmarks(tgt.landmarks, model_lms, f"{tpath} (field data landmarks)")
    if landmarks is not None:
        given.update(_check_landmarks(read_points(landmarks), model_lms, str(landmarks)))
    rest = _render_face(face, lib)
    comp, notes = None, []
    if tgt is None:
        if len(given) < MIN_LANDMARKS:
            raise LandmarkError(f"{tpath}: {len(given)} of the model's landmarks "
                                f"({', '.join(sorted(given)) or 'none'}); a fit to landmarks "
                                f"alone needs at least {MIN_LANDMARKS} (the face has "
                                f"{', '.join(sorted(model_lms))})")
        start = _landmark_start(given, model_lms, str(tpath))
    else:
        # the alignment's errors (no overlap, a unit not covered) before any progress line
        if given:
            tgt.landmarks = {**tgt.landmarks, **given}
        missing = [k for k in REQUIRED_LANDMARKS if k not in rest.landmarks]
        if not missing:
            comp = compare_surfaces(rest, tgt)
            start = comp.target_to_predicted
        else:  # no aesthetic units, so no stable region: the whole face
            start = _align_whole_face(rest, tgt)
            notes.append(f"the model face has no {', '.join(missing)}: without the aesthetic "
                         "units the target was aligned on the whole face (then with the "
                         "weights), and the residual has no per-unit numbers")
    report(progress, 0.15, "inputs read and aligned" if tgt is not None else "inputs read")
    fit: FitResult = fit_weights(
        lib, basis=basis, surface=None if tgt is None else (tgt.points, tgt.triangles),
        landmarks=given or None, model_landmarks=model_lms, initial=start,
        progress=scaled(progress, 0.15, 0.85), **options)
    report(progress, 0.85, "the residual map")
    table = fit.expression()
    fitted = np.asarray(lib.compose(table["aus"], table["emotions"]), np.float64)
    arrays = {"u": lib.uv[:, 0].copy(), "v": lib.uv[:, 1].copy(),
              "displacement": (fitted - lib.x0).astype(np.float32)}
    doc_units: dict[str, Any] = {}
    fit.notes[:0] = notes
    if tgt is not None:
        tp = fit.transform.apply(tgt.points)
        tn = tgt.normals @ fit.transform.rotation.T
        if _flipped(rest, tp, tn):
            tn = -tn
        d_after, _ = signed_distance(fitted, tp, tgt.triangles, target_normals=tn)
        d_before, _ = signed_distance(lib.x0, tp, tgt.triangles, target_normals=tn)
        unit = comp.unit if comp is not None else np.zeros(lib.n_vertices, np.int64)
        arrays.update(residual_mm=d_after, residual_before_mm=d_before,
                      unit=unit.astype(np.int32))
        for name in UNITS if comp is not None else ():
            sel = comp.unit == UNIT_CODES[name]
            doc_units[name] = {"before": distance_statistics(d_before[sel]),
                               "after": distance_statistics(d_after[sel])}
        doc_units["all units" if comp is not None else "whole face"] = {
            "before": distance_statistics(d_before if comp is None else d_before[unit > 0]),
            "after": distance_statistics(d_after if comp is None else d_after[unit > 0])}
    else:
        arrays.update(residual_mm=np.full(lib.n_vertices, np.nan),
                      residual_before_mm=np.full(lib.n_vertices, np.nan))
    doc = _document(model, target, landmarks, fit, basis, table, comp, doc_units,
                    "landmarks" if tgt is None else "surface")
    moved = _moved_landmarks(lib, fitted, model_lms)
    res_face = Surface(fitted, lib.triangles, point_data=arrays,
                       field_data={"landmarks": moved, "fit": doc,
                                   "expression": {"aus": table["aus"],
                                                  "emotions": table["emotions"]}},
                       name="fitted face")
    text = json.dumps(doc, indent=2, allow_nan=False) + "\n"  # before any file is written
    expr = json.dumps({**table, "about": {
        "written_by": "facefem fit", "target": tpath.name, "kind": kind,
        "rms_before_mm": doc["rms_before_mm"], "rms_after_mm": doc["rms_after_mm"]}},
        indent=1, sort_keys=True, allow_nan=False) + "\n"
    out.mkdir(parents=True, exist_ok=True)
    paths = {"expression": write_text_atomic(out / FIT_FILES["expression"], expr),
             "vtp": res_face.write(out / FIT_FILES["vtp"])}
    paths["json"] = write_text_atomic(out / FIT_FILES["json"], text)
    report(progress, 1.0, "written")
    return {"fit": fit, "face": res_face, "document": doc, "paths": paths,
            "kind": "landmarks" if tgt is None else "surface", "comparison": comp}


def _align_whole_face(rest, tgt, *, max_points: int = 5000,
                      max_median_mm: float = 3.0):
    """Target -> model for a face without the aesthetic units: trimmed ICP of (a sample
    of) the whole rest face, started as :func:`align_region` starts; refused when its
    median distance to the target stays above ``max_median_mm``."""
    idx = np.arange(rest.n_points)
    if len(idx) > max_points:
        idx = np.sort(np.random.default_rng(0).choice(idx, max_points, replace=False))
    start, al = align_region(rest.points[idx], tgt.points, tgt.triangles, rest.landmarks,
                             tgt.landmarks, centroid_of=rest.points)
    if not al.median_mm <= max_median_mm:
        raise InputError(f"the surfaces do not overlap after alignment: over the whole face "
                         f"the median distance is {al.median_mm:.2f} mm (at most "
                         f"{max_median_mm:g} mm allowed, {start} start); check that both are "
                         "the same head in mm, or give landmarks on both to start the "
                         "alignment")
    return al.transform.inverse()


def _flipped(rest, tp, tn) -> bool:
    """Whether the target's normals (model frame) point into the head: the median of
    n_model . n_target over the rest face is negative."""
    from scipy.spatial import cKDTree

    _, j = cKDTree(tp).query(rest.points)
    return bool(np.median(np.einsum("ij,ij->i", rest.normals, tn[j])) < 0)


def _landmark_start(given, model_lms, where: str):
    """Target -> model: the Kabsch fit of the upper-face landmarks (expressions hardly
    move them) when three are there and not on a line, else of all common ones."""
    common = [k for k in model_lms if k in given]
    upper = [k for k in common if k in UPPER_FACE_LANDMARKS]
    for use in (upper, common):
        if len(use) >= 3:
            try:
                return kabsch([given[k] for k in use], [model_lms[k] for k in use])
            except InputError:
                continue
    raise LandmarkError(f"{where}: the landmarks {', '.join(common)} lie on a line; the "
                        "target's pose is undetermined")


def _moved_landmarks(lib, fitted, model_lms) -> dict[str, list[float]]:
    """The model's landmarks carried onto the fitted face (barycentric on the render mesh)."""
    from ..geometry import TriangleLocator

    names = list(model_lms)
    if not names:
        return {}
    cp = TriangleLocator(lib.x0, lib.triangles).closest(np.array([model_lms[k] for k in names]))
    tri = lib.triangles[cp.triangle]
    y = np.einsum("lk,lkd->ld", cp.bary, fitted[tri])
    return {k: [float(c) for c in v] for k, v in zip(names, y, strict=True)}


def _clean(value):
    """JSON-ready: NaN and inf as None, numpy scalars as Python numbers."""
    if isinstance(value, Mapping):
        return {str(k): _clean(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_clean(v) for v in value]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not np.isfinite(value):
        return None
    return value


def _document(model, target, landmarks, fit: FitResult, basis, table, comp, units, kind
              ) -> dict[str, Any]:
    ident = fit.identifiability.to_json()
    for n, se in fit.standard_error.items():
        ident["variables"][n]["standard_error"] = round(se, 4)
    doc = {
        "model": str(model), "target": str(target),
        "landmarks": None if landmarks is None else str(landmarks),
        "target_kind": kind, "variables": basis.kind,
        "weights": {k: round(v, 4) for k, v in fit.weights.items()},
        "expression": table,
        "identifiability": ident,
        "rms_before_mm": {k: round(v, 4) for k, v in fit.rms_before_mm.items()},
        "rms_after_mm": {k: round(v, 4) for k, v in fit.rms_mm.items()},
        "units": units,
        "landmark_residuals_mm": fit.landmarks,
        "transform_target_to_model": fit.transform.to_json(),
        "start": None if comp is None else comp.start,
        "iterations": fit.iterations, "converged": fit.converged,
        "notes": fit.notes,
        "settings": fit.settings,
        "sign": "residual + where the fitted face lies outside the target surface",
    }
    return _clean(doc)
