"""Model-folder stages: the AU library of a face (``facefem run``) and ``facefem express``.

Files written into the model folder by :func:`run_au_library`:

- ``muscles.json``          placed muscles (a definition file, editable and re-loadable)
- ``muscles_preview.vtp``   skin with force vectors / activation areas + fibre lines
- ``au_library.fau``        the fast binary library (memory-mappable)
- ``au_library.vtp``        rest render mesh with one point array per AU / unit / emotion
- ``emotions/*.vtp``, ``emotions/emotions.pvd``  the six emotions at full intensity
- ``expressions.json``      displacement (mm) of every landmark for every emotion and AU
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable, Mapping
from pathlib import Path

import numpy as np

from ..errors import InputError
from ._actions import FACS, load_facs
from ._build import JawModel, build_au_library
from ._library import AULibrary

__all__ = ["run_au_library", "express", "landmark_table", "LIBRARY_FILE"]

LIBRARY_FILE = "au_library.fau"


def landmark_table(lib: AULibrary, landmarks: Mapping[str, object]) -> dict:
    """Displacement (mm, [dx, dy, dz]) at the render vertex nearest each landmark, for every
    emotion (full intensity) and every full AU."""
    from ..muscles import check_landmarks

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


def run_au_library(model_dir: str | os.PathLike, face, bones, basis, system, solver, *,
                   landmarks: Mapping[str, object], facs: FACS | None = None,
                   jaw: JawModel | None = None, level: int = 2,
                   muscles: Mapping | None = None, nodal: bool = False,
                   progress: Callable[[str, float], None] | None = None) -> AULibrary:
    """Place the muscles, build the AU library and write it with the six emotions.

    Parameters
    ----------
    model_dir : path-like
        Output folder (created).
    face : pipeline.muscles.SkinSurface
        The FEM face mesh with (u, v) (``SkinSurface.from_polydata(face.vtp)``).
    bones : pipeline.muscles.BoneSurfaces
        ``BoneSurfaces.from_polydata(skull.vtp)``.
    basis, system, solver
        The FEM of the face (:mod:`pipeline.fem`, assembled with the tissue springs).
    landmarks : mapping name -> [x, y, z]
        Soft-tissue landmarks (acquisition's or a user file's). Template
        muscles that do not reach the scanned face or bone are left out, and
        AUs lose them; both are listed in ``lib.meta["warnings"]``.
    jaw : JawModel, optional
        ``JawModel.from_tissue(tissue_model, condyle_point, condyle_axis)``.
    muscles : mapping name -> Muscle, optional
        Already placed muscles (e.g. a user's edited ``muscles.json``); checked
        against the bones and the face instead of placing the template.
    nodal : bool
        Also keep the FEM DOF vectors and store them (float32) in
        ``au_library.fau`` (for :meth:`AULibrary.compose_nodal`); by default the
        file holds the render fields only.
    """
    from ..io import write_text_atomic
    from ..muscles import (
        check_attachments,
        check_landmarks,
        muscle_fields,
        muscles_to_dict,
        place_muscles,
        write_muscle_preview,
    )

    model_dir = Path(model_dir)
    model_dir.mkdir(parents=True, exist_ok=True)
    report = progress or (lambda stage, frac: None)
    facs = load_facs() if facs is None else facs
    report("placing muscles", 0.0)
    warnings: list[str] = []
    if muscles is None:
        # muscles outside the scanned face (a scan that ends at the brows) are left out and
        # named in the library's meta["warnings"]; one the scan covers must be placed
        placed = place_muscles(landmarks, face, bones, on_missing="outside_scan",
                               warn=warnings)
    else:
        placed = dict(muscles)
        check_attachments(placed, face, bones)
    write_text_atomic(model_dir / "muscles.json", json.dumps(muscles_to_dict(placed), indent=1))
    report("muscle forces and preview", 0.05)
    # fibres and forces once, for the preview and the library
    fields = muscle_fields(placed, face, skull=bones)
    write_muscle_preview(model_dir / "muscles_preview.vtp", placed, face, skull=bones,
                         fields=fields)
    report("AU library", 0.1)
    lib = build_au_library(basis, solver, face, placed, facs=facs, level=level, system=system,
                           jaw=jaw, bones=bones, allow_missing=True, muscle_fields=fields,
                           keep_nodal=nodal,
                           progress=lambda s, f: report(f"AU library: {s}", 0.1 + 0.7 * f))
    lib.meta["landmarks"] = {k: [float(v) for v in p]
                             for k, p in check_landmarks(landmarks, ()).items()}
    lib.meta["warnings"] = warnings + list(lib.meta.get("skipped", []))
    lib.meta["emotion_max_mm"] = lib.check_emotions_move()
    report("writing au_library.fau", 0.85)
    lib.save(model_dir / LIBRARY_FILE, nodal="float32")
    report("writing au_library.vtp", 0.87)
    lib.write_vtp(model_dir / "au_library.vtp")
    report("writing emotions", 0.93)
    lib.write_emotions(model_dir / "emotions")
    report("writing expressions.json", 0.98)
    write_text_atomic(model_dir / "expressions.json",
                      json.dumps(landmark_table(lib, landmarks), indent=1))
    report("done", 1.0)
    return lib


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


