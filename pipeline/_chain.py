"""The whole chain on one patient: ``facefem run``.

Orchestration only: every step is a stage of its own package
(:func:`pipeline.acquisition.acquire`, :func:`pipeline.tissue.run_tissue`,
:func:`pipeline.facs.run_au_library`), each of which reads the model folder,
runs and writes; this module wires them together, checks what the next stage
needs and reports progress.

A model folder after :func:`run_pipeline` holds the acquisition outputs
(``face.vtp``, ``skull.vtp``, ``labels.vti``, ``range.vti``/``.png``, ...),
the tissue outputs (``springs.vtp``, maps on ``face.vtp``,
``stiffness.png``), the placed muscles (``muscles.json``,
``muscles_preview.vtp``), the AU library (``au_library.fau``/``.vtp``), the
six emotions (``emotions/*.vtp``, ``emotions.pvd``, ``emotions.png``),
``expressions.json`` (mm at the landmarks) and ``run.json``.
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from ._progress import Progress, report, scaled
from .model import FILES, HeadModel, read_condylar_axis, write_manifest, write_model


def run_pipeline(
    volume_path: str | os.PathLike,
    out_dir: str | os.PathLike,
    *,
    cryo_path: str | os.PathLike | None = None,
    fiducials_path: str | os.PathLike | None = None,
    landmarks_path: str | os.PathLike | None = None,
    labels_path: str | os.PathLike | None = None,
    mandible_cut_path: str | os.PathLike | None = None,
    refine: str | None = None,
    condylar_axis_path: str | os.PathLike | None = None,
    target_vertices: int = 20000,
    facs_files: Sequence[str | os.PathLike] = (),
    pictures: bool = True,
    regularize_slices: bool = False,
    progress: Progress | None = None,
) -> dict[str, Any]:
    """Acquisition, tissue, muscles, AU library and the six emotions of one head.

    Parameters
    ----------
    volume_path : path-like or pipeline.io.Volume
        The head CT (DICOM folder or volume file, or a volume already read).
    out_dir : path-like
        The model folder (created; outputs replaced atomically; never an input).
    cryo_path, fiducials_path : path-like, optional
        A colour cryosection and the fiducials that register it onto the CT.
    landmarks_path : path-like, optional
        Soft-tissue landmarks overriding the automatic ones (JSON, CSV, ``.mrk.json``).
    labels_path : path-like, optional
        A label volume whose label 5 marks the mandible (the jaw segment).
    mandible_cut_path : path-like, optional
        Or a hand-placed region of the mandible (JSON/TOML ``[[cut]]`` table).
    refine : {None, "mi"}
        Refine the cryosection's fiducial registration by mutual information.
    condylar_axis_path : path-like, optional
        JSON with the condyle centres ``left``/``right`` (jaw rotation axis).
    target_vertices : int
        Vertex count of the face FEM mesh.
    facs_files : sequence of path-like
        User AU/emotion definitions added to the standard table.

    Returns
    -------
    dict
        ``model_dir``, ``seconds`` per stage, ``warnings`` and the landmark
        table of the emotions (``expressions``).
    """
    from .acquisition import acquire
    from .io import write_text_atomic
    from .tissue import run_tissue

    out = Path(out_dir)
    timing: dict[str, float] = {}
    warnings: list[str] = []
    t0 = time.perf_counter()
    axis = read_condylar_axis(condylar_axis_path) if condylar_axis_path else None

    acq = acquire(volume_path, out, cryo_path=cryo_path, fiducials_path=fiducials_path,
                  landmarks_path=landmarks_path, labels_path=labels_path,
                  mandible_cut_path=mandible_cut_path, refine=refine,
                  target_vertices=target_vertices,
                  picture=_face_skull_picture if pictures else None,
                  regularize_slices=regularize_slices,
                  progress=scaled(progress, 0.0, 0.4))
    warnings += [f"acquisition: {w}" for w in getattr(acq, "warnings", [])]
    timing["acquisition"] = time.perf_counter() - t0
    _check_placement_landmarks(acq.face.field_data.get("landmarks", {}), acq.warnings)
    if axis is not None:
        write_model(HeadModel(face=acq.face, condylar_axis=axis), out, parts=("condylar_axis",))

    t = time.perf_counter()
    report(progress, 0.4, "tissue springs and maps")
    tissue = run_tissue(out)
    counts = tissue["summary"]["counts"]
    timing["tissue"] = time.perf_counter() - t

    lib, seconds = library_stage(out, facs_files=facs_files,
                                 progress=scaled(progress, 0.5, 0.95))
    warnings += [f"AU library: {w}" for w in lib.meta.get("warnings", [])]
    timing.update(seconds)

    if pictures:
        t = time.perf_counter()
        report(progress, 0.95, "pictures of the six emotions")
        try:
            from .pictures import render_expressions

            render_expressions(lib, out / FILES["emotions_png"])
        except Exception as exc:  # noqa: BLE001 - a missing GPU/EGL must not lose the model
            warnings.append(f"emotions.png not written: {exc}")
        timing["pictures"] = time.perf_counter() - t
    timing["total"] = time.perf_counter() - t0
    expressions = json.loads((out / FILES["expressions"]).read_text()) if (
        out / FILES["expressions"]).is_file() else {}
    summary = {
        # inputs by role and content digest, never by path: a folder named after the
        # patient must not reach the model
        "inputs": {"volume": _s(volume_path, volume=True), "cryo": _s(cryo_path, volume=True),
                   "fiducials": _s(fiducials_path), "landmarks": _s(landmarks_path),
                   "labels": _s(labels_path, volume=True),
                   "condylar_axis": _s(condylar_axis_path)},
        "face_vertices": int(len(acq.face.points)),
        "render_vertices": int(lib.n_vertices),
        "springs": counts,
        "au_fields": list(lib.names),
        "jaw": not lib.meta.get("without_jaw"),
        "seconds": {k: round(v, 2) for k, v in timing.items()},
        "warnings": warnings,
    }
    write_text_atomic(out / FILES["run"], json.dumps(summary, indent=2) + "\n")
    write_manifest(out)  # what ParaView's File > Open opens
    report(progress, 1.0, "done")
    summary["model_dir"] = str(out)  # for the caller (the CLI prints it), not in run.json
    summary["expressions"] = expressions
    return summary


def library_stage(model_dir: str | os.PathLike, *, facs_files: Sequence[str | os.PathLike] = (),
                  progress: Progress | None = None):
    """The AU library and the surgery basis of a model folder, on one factorisation.

    Returns
    -------
    library : pipeline.facs.AULibrary
        Its ``meta["warnings"]`` end with the surgery basis's notes.
    seconds : dict
        ``au_library`` and ``surgery_basis``.
    """
    from .errors import InputError
    from .facs import run_au_library
    from .model import FaceSolver, read_model
    from .surgery import write_model_basis

    d = Path(model_dir)
    t = time.perf_counter()
    report(progress, 0.0, "reading the model")
    model = read_model(d)
    if model.skull is None or model.tissue is None:
        raise InputError("the AU library needs a head model with a skull and soft tissue")
    report(progress, 0.02, "assembling and factorising the face FEM")
    solver = FaceSolver(model.face, model.tissue)
    lib = run_au_library(d, facs_files=facs_files, model=model, solver=solver,
                         progress=scaled(progress, 0.1, 0.9))
    seconds = {"au_library": time.perf_counter() - t}
    t = time.perf_counter()
    report(progress, 0.9, "surgery basis (exact post-operative faces of the preset cuts)")
    try:
        _, notes = write_model_basis(model, d, solver=solver)
    except InputError as e:
        notes = [f"no surgery basis ({e}): surgery plans factorise the face FEM"]
    write_manifest(d)
    lib.meta.setdefault("warnings", []).extend(notes)
    seconds["surgery_basis"] = time.perf_counter() - t
    report(progress, 1.0, "AU library and surgery basis written")
    return lib, seconds


def _face_skull_picture(face, skull, path) -> None:
    """The acquisition's ``face_skull.png``, drawn by this layer for the stage."""
    from .pictures import render_face_and_skull

    render_face_and_skull(face, skull, path)


def _check_placement_landmarks(found: Mapping[str, Any], warnings: Sequence[str]) -> None:
    """Stop right after the acquisition when muscle placement would lack landmarks."""
    from .errors import LandmarkError
    from .muscles import PLACEMENT_LANDMARKS

    missing = [n for n in PLACEMENT_LANDMARKS if n not in found]
    if missing:
        why = [w for w in warnings if any(n in w for n in missing) or "no nose" in w]
        raise LandmarkError(
            f"landmarks {', '.join(missing)} were not detected on this face"
            + (f" ({why[0].removeprefix('landmarks: ')})" if why else "")
            + "; muscle placement needs them: give them in a landmark file (--landmarks FILE: "
            "JSON, CSV label,x,y,z or Slicer .mrk.json, LPS mm)")


def _s(p: Any, *, volume: bool = False) -> str | None:
    """An input's provenance: ``"sha256:<hex>"`` of its content (no path), or None."""
    from .io import Volume, content_digest

    if isinstance(p, Volume):  # read elsewhere (ParaView's volume reader): no file to hash
        return "a volume given in memory"
    if p is None:
        return None
    if isinstance(p, Mapping):  # a mandible cut or landmarks given as data
        return "given in memory"
    return f"sha256:{content_digest(p, volume=volume)}" if Path(p).exists() else None
