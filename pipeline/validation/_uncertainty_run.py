"""``facefem uncertainty MODEL PLAN``: the bands of :mod:`._uncertainty`, written.

Writes into the output folder (each file atomically):

- ``uncertainty.vtp``: the nominal post-operative face with point arrays
  ``postop_std_mm``, ``postop_band90_mm``, ``postop_p05_mm``, ``postop_p95_mm`` (mm, the
  5th/95th percentile of the samples' offset along the outward normal), the same with
  ``smile_`` for the post-operative smile (when the model has placed muscles),
  ``smile`` (the nominal smile's displacement, vector), ``unit`` (0 none, 1..7),
  ``u``, ``v``; field data ``uncertainty`` (the JSON below);
- ``uncertainty.json``: the ranges with their sources, the model's values, every sample,
  per aesthetic unit the mean and maximum of the standard deviation and of the band,
  the seconds per sample against one factorisation.

The picture (``uncertainty.png``) is drawn by the command line (:mod:`pipeline.pictures`).
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import numpy as np

from .._progress import Progress, report, scaled
from ..errors import InputError
from ._uncertainty import PARAMETERS, SOURCES, UncertaintyResult, uncertainty_bands
from ._units import UNITS, aesthetic_units

__all__ = ["UNCERTAINTY_FILES", "face_units", "run_uncertainty"]

#: What :func:`run_uncertainty` writes (and the command line's picture).
UNCERTAINTY_FILES = {"vtp": "uncertainty.vtp", "json": "uncertainty.json",
                     "png": "uncertainty.png"}


def face_units(face) -> np.ndarray:
    """(N,) aesthetic unit code of every vertex of a FaceFEM face (its (u, v) and landmarks)."""
    lms = {k: np.asarray(v, float).reshape(3) for k, v in face.landmarks.items()}
    names = sorted(lms)
    lm_uv = {}
    if names:
        _, _, _, luv = face.closest(np.array([lms[k] for k in names]))
        lm_uv = dict(zip(names, luv, strict=True))
    mouth = face.field_data.get("mouth")
    lip = mouth.get("lip_line_uv") if isinstance(mouth, dict) else None
    unit, _ = aesthetic_units(face.require_uv(), lm_uv, lip_line_uv=lip)
    return unit


def _per_unit(unit: np.ndarray, band: dict[str, np.ndarray]) -> dict[str, dict]:
    out = {}
    for code, name in enumerate(UNITS, start=1):
        m = unit == code
        if not m.any():
            continue
        out[name] = {"points": int(m.sum()),
                     "std_mean_mm": float(band["std_mm"][m].mean()),
                     "std_max_mm": float(band["std_mm"][m].max()),
                     "band90_mean_mm": float(band["band90_mm"][m].mean()),
                     "band90_max_mm": float(band["band90_mm"][m].max())}
    out["whole face"] = {"points": int(len(unit)),
                         "std_mean_mm": float(band["std_mm"].mean()),
                         "std_max_mm": float(band["std_mm"].max()),
                         "band90_mean_mm": float(band["band90_mm"].mean()),
                         "band90_max_mm": float(band["band90_mm"].max())}
    return out


def run_uncertainty(model_dir: str | os.PathLike, plan: Any, out_dir: str | os.PathLike, *,
                    samples: int = 20, seed: int = 0,
                    ranges: dict[str, tuple[float, float]] | None = None,
                    progress: Progress | None = None) -> dict[str, Any]:
    """Sample, solve and write the bands of a plan on a model folder (module docstring).

    Returns
    -------
    dict
        ``result`` (:class:`UncertaintyResult`), ``document`` (the JSON), ``units``,
        ``face`` (the Surface written), ``paths``.
    """
    from ..io import check_not_input, write_text_atomic
    from ..model import Surface, model_folder_of, read_model
    from ..surgery import load_plan

    folder = model_folder_of(model_dir)
    out = Path(out_dir)
    if out.resolve() == folder.resolve():
        raise InputError(f"output folder {out} is the model folder; choose another (inputs are "
                         "never overwritten)")
    p = load_plan(plan) if isinstance(plan, str | os.PathLike) else plan
    check_not_input(out, {"model folder": folder})
    if int(samples) < 2:
        raise InputError(f"--samples must be at least 2, got {samples}")
    model = read_model(folder)
    report(progress, 0.0, "model read")
    res: UncertaintyResult = uncertainty_bands(model, p, samples=samples, seed=seed,
                                               ranges=ranges,
                                               progress=scaled(progress, 0.0, 0.92))
    report(progress, 0.92, "writing the bands")
    try:
        unit = face_units(model.face)
    except InputError as e:  # a face without the units' landmarks: the whole face only
        unit = np.zeros(model.face.n_points, np.int64)
        res.notes.append(f"aesthetic units not computed ({e}); the whole face only")
    doc = {
        "plan": p.name, "samples": int(samples), "seed": int(seed),
        "method": "Latin hypercube, log-uniform in each range; per sample the series-law "
                  "springs and the skin's tensors at the sampled moduli, the face FEM "
                  "factorised, the plan and the smile solved (pipeline.validation."
                  "_uncertainty)",
        "parameters": {n: {"range": list(res.ranges[n]), "model_value": res.nominal[n],
                           "unit": "kPa" if n != "spring_scale" else "",
                           "source": SOURCES[n]} for n in PARAMETERS},
        "drawn": {n: res.samples[n].tolist() for n in PARAMETERS},
        "postop_face": _per_unit(unit, res.postop),
        "smile": None if res.smile_band is None else _per_unit(unit, res.smile_band),
        "seconds": {k: round(v, 3) for k, v in res.seconds.items()},
        "seconds_per_sample_over_factorisation": round(
            res.seconds["per_sample"] / max(res.seconds["factorisation"], 1e-9), 2),
        "notes": res.notes,
    }
    arrays: dict[str, np.ndarray] = {"u": model.face.uv[:, 0].copy(),
                                     "v": model.face.uv[:, 1].copy(),
                                     "unit": unit.astype(np.int32)}
    for key, band in (("postop", res.postop), ("smile", res.smile_band)):
        if band is not None:
            for name, v in band.items():
                arrays[f"{key}_{name}"] = np.asarray(v, np.float64)
    if res.smile is not None:
        arrays["smile"] = np.asarray(res.smile, np.float64)
    face = Surface(res.face_post, model.face.triangles, point_data=arrays,
                   field_data={"uncertainty": doc}, name="uncertainty")
    text = json.dumps(doc, indent=2, allow_nan=False) + "\n"
    out.mkdir(parents=True, exist_ok=True)
    paths = {"vtp": face.write(out / UNCERTAINTY_FILES["vtp"]),
             "json": write_text_atomic(out / UNCERTAINTY_FILES["json"], text)}
    report(progress, 1.0, "done")
    return {"result": res, "document": doc, "units": unit, "face": face, "paths": paths}
