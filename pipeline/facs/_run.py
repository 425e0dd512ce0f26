"""Model-folder stages: the AU library of a face (``facefem run``) and ``facefem express``.

The stage (:func:`run_au_library`) reads the model (:func:`pipeline.model.read_model`),
places the muscles and builds the library (:func:`au_library_for`) and writes
(:func:`write_au_outputs`) into the model folder:

- ``muscles.json``          placed muscles (a definition file, editable and re-loadable)
- ``muscles_preview.vtp``   skin with force vectors / activation areas + fibre lines
- ``au_library.fau``        the fast binary library (memory-mappable)
- ``au_library.vtp``        rest render mesh with one point array per AU / unit / emotion
- ``emotions/*.vtp``, ``emotions/emotions.pvd``  the six emotions at full intensity
- ``expressions.json``      displacement (mm) of every landmark for every emotion and AU
- ``calibration.json``      the muscle forces' calibration (published values, the model's
                            value at the template forces, the gains; :mod:`._calibration`)
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .._progress import Progress, report, scaled
from ..errors import InputError
from ..io import write_text_atomic
from ..model import (
    FILES,
    FaceSolver,
    HeadModel,
    JawHinge,
    Surface,
    read_model,
    write_manifest,
    write_model,
)
from ..muscles import (
    BoneSurfaces,
    check_attachments,
    check_landmarks,
    muscle_fields,
    muscles_to_dict,
    parse_muscles,
    place_muscles,
    write_muscle_preview,
)
from ._actions import FACS, load_facs
from ._build import JawModel, MuscleSolutions, build_au_library, library_units, solve_muscles
from ._calibration import calibrate_muscles, muscle_gains
from ._library import AULibrary

__all__ = ["run_au_library", "model_au_library", "read_model_with_library", "au_library_for",
           "write_au_outputs", "express", "landmark_table", "LIBRARY_FILE"]

LIBRARY_FILE = FILES["au_library"]


def landmark_table(lib: AULibrary, landmarks: Mapping[str, object]) -> dict:
    """Displacement (mm, [dx, dy, dz]) at the render vertex nearest each landmark, for every
    emotion (full intensity) and every full AU."""
    idx = {n: int(np.argmin(np.linalg.norm(lib.x0 - p, axis=1)))
           for n, p in check_landmarks(dict(landmarks), ()).items()}
    out: dict[str, dict] = {}
    fields = lib.named_fields()
    keys = [n for n in lib.names if lib.facs is not None and n in lib.facs.emotions]
    for code, au in (lib.facs.aus.items() if lib.facs is not None else ()):
        names = [f"AU{code}L", f"AU{code}R"] if au.unilateral == "only" else [f"AU{code}"]
        keys += [n for n in names if n in fields]
    for k in keys:
        f = fields[k]
        out[k] = {n: [round(float(v), 4) for v in f[i]] for n, i in idx.items()}
    return out


def au_library_for(solver: FaceSolver, face: Surface, bones, *,
                   landmarks: Mapping[str, object], facs: FACS | None = None,
                   jaw: JawModel | None = None, level: int = 2,
                   muscles: Mapping | None = None, nodal: bool = False,
                   calibrate: bool = True, progress: Progress | None = None):
    """Place the muscles and build the AU library of a face (nothing is written).

    Parameters
    ----------
    solver : pipeline.model.FaceSolver
        The face's FEM with its springs (factorised once).
    face : pipeline.model.Surface
        The FEM face mesh with (u, v), in the solver's vertex order.
    bones : pipeline.muscles.BoneSurfaces
        The bones the muscles originate on.
    landmarks : mapping name -> [x, y, z]
        Soft-tissue landmarks (acquisition's or a user file's). Template
        muscles that do not reach the scanned face or bone are left out, and
        AUs lose them; both are listed in ``lib.meta["warnings"]``.
    jaw : JawModel, optional
        The jaw's hinge with the springs that ride on the mandible.
    muscles : mapping name -> Muscle, optional
        Already placed muscles (e.g. a user's edited ``muscles.json``); checked
        against the bones and the face instead of placing the template, with their
        forces as they are (a surgery's moved muscles keep the pre-operative calibration).
    calibrate : bool
        Set the placed template's forces so that the AUs reach the published 3-D
        measurements (:func:`pipeline.facs.calibrate_muscles`; ``lib.meta["calibration"]``
        says what was set). Only for a placed template, never for given ``muscles``.
    nodal : bool
        Also keep the FEM DOF vectors (for :meth:`AULibrary.compose_nodal`).
    progress : callable(fraction, message), optional

    Returns
    -------
    library : AULibrary
    placed : dict name -> Muscle
    fields : dict name -> the muscles' fibres and forces (for the preview)
    """
    facs = load_facs() if facs is None else facs
    report(progress, 0.0, "placing muscles")
    warnings: list[str] = []
    if muscles is None:
        # muscles outside the scanned face (a scan that ends at the brows) are left out and
        # named in the library's meta["warnings"]; one the scan covers must be placed
        placed = place_muscles(landmarks, face, bones, on_missing="outside_scan",
                               warn=warnings)
    else:
        placed = dict(muscles)
        check_attachments(placed, face, bones)
    report(progress, 0.05, "muscle fibres and forces")
    # fibres and forces once, for the preview and the library
    fields = muscle_fields(placed, face, skull=bones)
    units = library_units(facs, placed, allow_missing=True)
    # every muscle and jaw opening solved once: the calibration measures them, the library
    # combines them
    solutions = solve_muscles(solver.basis, solver.factor, face, placed, units,
                              system=solver.system, jaw=jaw, muscle_fields=fields,
                              progress=scaled(progress, 0.08, 0.7))
    calibration = None
    if muscles is None and calibrate:
        report(progress, 0.7, "calibrating the muscle forces")
        n = face.n_points
        placed, fields, calibration = calibrate_muscles(
            placed, fields, units=units, displacement=lambda m: solutions.values(m, n),
            points=face.points, landmarks=landmarks)
        solutions.scale(muscle_gains(calibration, MuscleSolutions.needed(units)))
        warnings += [f"calibration: {k} not made ({why})"
                     for k, why in calibration["skipped"].items()]
        warnings += [f"calibration: {w}" for w in calibration.get("warnings", [])]
    lib = build_au_library(solver.basis, solver.factor, face, placed, facs=facs, level=level,
                           system=solver.system, jaw=jaw, bones=bones, allow_missing=True,
                           muscle_fields=fields, keep_nodal=nodal, solutions=solutions,
                           progress=scaled(progress, 0.75, 0.9))
    if calibration is not None:
        lib.meta["calibration"] = calibration
    lib.meta["landmarks"] = {k: [float(v) for v in p]
                             for k, p in check_landmarks(landmarks, ()).items()}
    lib.meta["warnings"] = warnings + list(lib.meta.get("skipped", []))
    lib.meta["emotion_max_mm"] = lib.check_emotions_move()
    report(progress, 1.0, "AU library built")
    return lib, placed, fields


def write_au_outputs(model_dir: str | os.PathLike, lib: AULibrary, placed: Mapping,
                     face: Surface, bones, fields: Mapping, *,
                     progress: Progress | None = None) -> dict[str, Path]:
    """Write the AU stage's files into a model folder (module docstring)."""
    d = Path(model_dir)
    d.mkdir(parents=True, exist_ok=True)
    paths = write_model(HeadModel(face=face, muscles=muscles_to_dict(placed)), d,
                        parts=("muscles",))
    report(progress, 0.0, "writing muscles_preview.vtp")
    paths["muscles_preview"] = write_muscle_preview(d / FILES["muscles_preview"], placed, face,
                                                    skull=bones, fields=fields)
    report(progress, 0.1, "writing au_library.fau")
    paths["au_library"] = lib.save(d / LIBRARY_FILE, nodal="float32")
    report(progress, 0.3, "writing au_library.vtp")
    paths["au_library_vtp"] = lib.write_vtp(d / FILES["au_library_vtp"])
    report(progress, 0.6, "writing emotions")
    paths["emotions"] = lib.write_emotions(d / FILES["emotions"])
    report(progress, 0.9, "writing expressions.json")
    paths["expressions"] = write_text_atomic(
        d / FILES["expressions"], json.dumps(landmark_table(lib, lib.meta["landmarks"]), indent=1))
    if "calibration" in lib.meta:
        paths["calibration"] = write_text_atomic(
            d / FILES["calibration"], json.dumps(lib.meta["calibration"], indent=1))
    paths["manifest"] = write_manifest(d)
    report(progress, 1.0, "AU library written")
    return paths


def read_model_with_library(folder: str | os.PathLike) -> HeadModel:
    """A model folder (:func:`pipeline.model.read_model`) with its AU library
    (``au_library.fau``, memory-mapped) when it has one."""
    from ..model import model_files

    model = read_model(folder)
    path = model_files(folder)["au_library"]
    if path is not None:
        model.au_library = AULibrary.load(path)
        model.files["au_library"] = path
    return model


def run_au_library(model_dir: str | os.PathLike, *,
                   landmarks: Mapping[str, Any] | None = None,
                   facs_files: Sequence[str | os.PathLike] = (), level: int = 2,
                   nodal: bool = False, model: HeadModel | None = None,
                   solver: FaceSolver | None = None,
                   progress: Progress | None = None) -> AULibrary:
    """The AU-library stage on a model folder: read, place the muscles, build, write.

    The folder needs ``face.vtp`` (with the tissue maps), ``skull.vtp`` and
    ``springs.vtp`` (:func:`pipeline.model.read_model`). Placed muscles in
    ``muscles.json`` (e.g. moved by a surgery plan) are used as they are;
    otherwise the template is placed from the landmarks (the face's unless
    given). The jaw part of AUs 25-27 needs a mandible segment and a condylar
    axis (``condylar_axis.json`` or ``truth.json`` in the folder). With
    ``nodal`` the library keeps the FEM DOF vectors and ``au_library.fau``
    stores them (float32); by default it holds the render fields only. ``model`` (the
    folder's, already read) and ``solver`` (its face's factorisation) are reused when
    given.
    """
    d = Path(model_dir)
    if model is None:
        report(progress, 0.0, "reading the model")
        model = read_model(d)
    lib, placed, fields, bones = model_au_library(
        model, landmarks=landmarks, facs_files=facs_files, level=level, nodal=nodal,
        solver=solver, progress=scaled(progress, 0.05, 0.85))
    write_au_outputs(d, lib, placed, model.face, bones, fields,
                     progress=scaled(progress, 0.85, 1.0))
    return lib


def model_au_library(model: HeadModel, *, solver: FaceSolver | None = None,
                     landmarks: Mapping[str, Any] | None = None,
                     facs_files: Sequence[str | os.PathLike] = (), level: int = 2,
                     nodal: bool = False, progress: Progress | None = None):
    """The AU library of a head model (face, skull, springs; muscles and condylar axis
    if it has them), built in memory: what :func:`run_au_library` writes.

    ``solver`` reuses a factorisation of the same face and springs (a surgery's: moving
    bone moves the springs' anchors, not the stiffness, so K is that of the pre-operative
    face); by default the face's FEM is assembled and factorised here.

    Returns
    -------
    library : AULibrary
    placed : dict name -> Muscle
    fields : dict
        The muscles' fibres and forces.
    bones : pipeline.muscles.BoneSurfaces
    """
    if model.skull is None or model.tissue is None:
        raise InputError("the AU library needs a head model with a skull and soft tissue")
    bones = BoneSurfaces.from_arrays(model.skull.points, model.skull.triangles,
                                     model.skull.point_data.get("segment"))
    lms = dict(landmarks) if landmarks else {k: v.tolist() for k, v in model.landmarks.items()}
    placed = (parse_muscles(model.muscles, source=str(model.files.get("muscles", "muscles")))
              if model.muscles is not None else None)
    if solver is None:
        report(progress, 0.0, "assembling and factorising the face FEM")
        solver = FaceSolver(model.face, model.tissue)
    jaw = None
    if model.condylar_axis is not None and model.has_mandible:
        jaw = JawModel.from_tissue(model.tissue, JawHinge.from_axis(
            model.condylar_axis, model.condylar_axis_source or "the model"))
    table = load_facs(*facs_files) if tuple(facs_files) else None
    # the forces are calibrated on the pre-operative face only: a post-operative model
    # carries the moved, calibrated muscles (without them its smile would be calibrated
    # to the published mean again, hiding what the operation changed)
    postop = placed is None and "surgery" in model.face.field_data
    uncalibrated = placed is not None and not postop and "surgery" not in \
        model.face.field_data and not any(
            str(m.meta.get("note", "")).startswith("force calibrated") for m in placed.values())
    lib, placed, fields = au_library_for(solver, model.face, bones, landmarks=lms, facs=table,
                                         jaw=jaw, level=level, muscles=placed, nodal=nodal,
                                         calibrate=not postop,
                                         progress=scaled(progress, 0.15, 1.0))
    lib.meta.setdefault("warnings", []).extend(model.warnings)
    if uncalibrated:
        lib.meta["warnings"].append(
            "muscle forces not calibrated: muscles.json was given or written before the "
            "calibration, and its forces are used as they are (remove it to place and "
            "calibrate the template)")
    if postop:
        lib.meta["warnings"].append(
            "muscle forces not calibrated: a post-operative model without the "
            "pre-operative muscles (run the library stage on the model before the surgery)")
    return lib, placed, fields, bones


def express(model: str | os.PathLike, out: str | os.PathLike, *,
            aus: Mapping[str, float] | None = None, emotions: Mapping[str, float] | None = None,
            user_facs: tuple = ()) -> Path:
    """Compose an expression from a model's AU library and write it as ``.vtp``.

    ``facefem express MODEL --au 12=0.8 --emotion happiness=0.5 -o face.vtp``.

    Parameters
    ----------
    model : path-like
        A model folder (holding ``au_library.fau``) or the ``.fau`` file itself.
    out : path-like
        Output ``.vtp``; an existing file that is the library itself is refused.
    aus, emotions : mapping name -> weight
        E.g. from :func:`parse_weight_args`.
    user_facs : tuple of path-like
        User AU/emotion files; new emotions made of stored AUs can be composed.
    """
    from ..errors import OutputError

    model = Path(model)
    path = model / LIBRARY_FILE if model.is_dir() else model
    out = Path(out)
    if out.exists() and out.resolve() == path.resolve():
        raise OutputError(f"refusing to overwrite the library {path}")
    if out.suffix.lower() != ".vtp":
        raise InputError(f"output must be a .vtp file, got {out}")
    lib = AULibrary.load(path)
    if user_facs:
        from ._actions import _parse_doc, _read

        merged = dict(lib.facs.aus) if lib.facs is not None else {}
        emos = dict(lib.facs.emotions) if lib.facs is not None else {}
        for f in user_facs:
            a, e = _parse_doc(_read(f), str(f))
            merged.update(a)
            emos.update(e)
        lib.facs = FACS(merged, emos)
    if not aus and not emotions:
        raise InputError("express: give at least one --au or --emotion weight")
    return lib.write_expression(out, aus, emotions)


