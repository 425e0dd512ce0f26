"""The model folder: the only code that knows which file holds which part of a head model.

A model folder (``facefem run -o MODEL``) holds:

=====================  =========================================================
``face.vtp``           the face FEM mesh: point data ``u``, ``v`` (mm) and
                       ``boundary``; cell data ``alpha``, ``beta``; field data
                       ``landmarks`` (acquisition, then the tissue maps)
``skull.vtp``          the bone surface: point data ``segment`` (0 skull,
                       1 mandible); field data ``condylar_axis`` may be there
``springs.vtp``        the tissue springs: lines skin end -> bone end; cell
                       data ``k`` (N/mm), ``segment``, ``node``
``muscles.json``       the placed muscles (a definition file; ``.toml`` read too)
``condylar_axis.json`` the jaw's hinge ``{"left": [..], "right": [..]}``
``truth.json``         a phantom's ground truth (its condylar axis is used)
``au_library.fau``     the action-unit library (memory-mappable)
``surgery_basis.npz``  exact unit solves of the preset osteotomies' segments
                       (:mod:`pipeline.surgery._basis`; a cache of the springs)
=====================  =========================================================

plus what the stages write for people to look at (pictures, previews, JSON
summaries), which is not part of the model. :func:`read_model` reads the parts,
:func:`write_model` writes them (atomically, each file through a temporary
file and a rename).
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import InputError, ReadError
from ..io import (
    field_data,
    polydata_to_arrays,
    read_document,
    read_vtp,
    set_field_json,
    write_text_atomic,
    write_vtp,
)
from ._condyle_trace import trace_condyles
from ._head import HeadModel
from ._jaw import check_condylar_axis, detect_condyles
from ._surface import Surface
from ._tissue import SoftTissue

__all__ = ["FILES", "MANIFEST", "read_model", "write_model", "find_condylar_axis",
           "model_files", "model_from_polydata", "model_folder_of", "manifest_of",
           "write_manifest"]

#: File of each part of a model folder (the model's parts, then what the stages write
#: beside them: summaries, pictures, the full-resolution face, the range image).
FILES = {
    "face": "face.vtp",
    "skull": "skull.vtp",
    "springs": "springs.vtp",
    "muscles": "muscles.json",
    "condylar_axis": "condylar_axis.json",
    "truth": "truth.json",
    "au_library": "au_library.fau",
    "surgery_basis": "surgery_basis.npz",
    "labels": "labels.vti",
    "range": "range.vti",
    "range_png": "range.png",
    "face_full": "face_full.vtp",
    "maps": "maps",
    "acquisition": "acquisition.json",
    "registration": "registration.json",
    "mandible_cut_proposed": "mandible_cut_proposed.json",
    "tissue": "tissue.json",
    "au_library_vtp": "au_library.vtp",
    "muscles_preview": "muscles_preview.vtp",
    "emotions": "emotions",
    "expressions": "expressions.json",
    "calibration": "calibration.json",
    "run": "run.json",
    "face_skull_png": "face_skull.png",
    "stiffness_png": "stiffness.png",
    "emotions_png": "emotions.png",
}
#: The manifest of a model folder: what File > Open in ParaView opens (the FaceFEM model reader).
MANIFEST = "model.facefem"
#: The stage that writes each required part (named in the error when one is missing).
_STAGE = {"face": "acquisition", "skull": "acquisition", "springs": "tissue"}
_MUSCLE_FILES = ("muscles.json", "muscles.toml")
#: Volumes a user may put in a model folder in any format the readers take.
_VOLUME_SUFFIXES = (".vti", ".nrrd", ".nhdr", ".nii.gz", ".nii", ".mha", ".mhd")


def model_files(folder: str | os.PathLike) -> dict[str, Path | None]:
    """Path of every part of a model folder that is there (None for the others); the
    label volume (``labels``) and a CT (``ct``) in any volume format."""
    d = Path(folder)
    out: dict[str, Path | None] = {k: (d / v if (d / v).exists() else None)
                                   for k, v in FILES.items()}
    out["muscles"] = next((d / n for n in _MUSCLE_FILES if (d / n).is_file()), None)
    for stem in ("labels", "ct"):
        out[stem] = next((d / f"{stem}{sfx}" for sfx in _VOLUME_SUFFIXES
                          if (d / f"{stem}{sfx}").is_file()), None)
    return out


def model_folder_of(path: str | os.PathLike) -> Path:
    """The model folder of ``path`` (the folder itself or its ``model.facefem``).

    Raises
    ------
    ReadError
        No such file or folder, or a folder without ``face.vtp`` (not a model).
    """
    p = Path(path)
    if p.is_file() and p.name.endswith(".facefem"):
        p = p.parent
    if not p.is_dir():
        raise ReadError(f"model folder {p}: no such folder")
    if not (p / FILES["face"]).is_file():
        raise ReadError(f"{p} is not a FaceFEM model folder (no {FILES['face']}; facefem run "
                        "-o FOLDER makes one)")
    return p


def manifest_of(path: str | os.PathLike) -> Path:
    """The manifest of a model (``model.facefem``) when it has one, else its folder."""
    d = model_folder_of(path)
    return d / MANIFEST if (d / MANIFEST).is_file() else d


def write_manifest(folder: str | os.PathLike) -> Path:
    """Write ``model.facefem``: the parts the folder has (name -> file), atomically."""
    d = Path(folder)
    found = model_files(d)
    doc = {"format": "FaceFEM model", "version": 1,
           "parts": {k: p.name for k, p in found.items() if p is not None}}
    return write_text_atomic(d / MANIFEST, json.dumps(doc, indent=1, sort_keys=True) + "\n")


def _read_json(path: Path) -> Any:
    return read_document(path, suffixes=(".json",))


def _tissue(poly, face: Surface, face_name: str, springs_name: str) -> SoftTissue:
    uv = face.require_uv()
    cd = face.cell_data
    if "alpha" not in cd or "beta" not in cd:
        raise InputError(f"{face_name}: no cell data 'alpha'/'beta' (run the tissue stage)")
    pa = polydata_to_arrays(poly)
    scd = pa["cell_data"]
    for key in ("k", "segment", "node"):
        if key not in scd:
            raise InputError(f"{springs_name}: missing cell data {key!r}")
    s = len(scd["k"])
    lines = pa["lines"]
    node = np.asarray(scd["node"]).astype(np.int64)
    if len(node) and (node.min() < 0 or node.max() >= face.n_points):
        raise InputError(f"{springs_name}: spring nodes outside the face's "
                         f"0..{face.n_points - 1}")
    anchor = pa["points"][lines[:, 1]] if len(lines) == s else np.zeros((s, 3))
    pd = face.point_data
    boundary = np.asarray(pd["boundary"]).astype(bool) if "boundary" in pd else None
    return SoftTissue(anchor=anchor, point=face.points[node], point_uv=uv[node],
                      k=np.asarray(scd["k"], float), segment=scd["segment"],
                      alpha=np.asarray(cd["alpha"], float), beta=np.asarray(cd["beta"], float),
                      boundary=boundary, node=node)


def find_condylar_axis(folder: str | os.PathLike | None, skull: Surface | None,
                       segment: np.ndarray, warnings: list[str]
                       ) -> tuple[dict | None, str | None]:
    """The jaw's hinge of a model, first found of: ``condylar_axis.json``, the phantom's
    ``truth.json``, the skull's field data ``condylar_axis``, else detected on the mandible
    (:func:`~pipeline.model.detect_condyles`, with a warning). None (with a warning) when
    there is neither an axis nor a mandible segment."""
    axis, source = None, None
    d = Path(folder) if folder is not None else None
    if d is not None and (d / FILES["condylar_axis"]).is_file():
        axis, source = _read_json(d / FILES["condylar_axis"]), FILES["condylar_axis"]
    if axis is None and d is not None and (d / FILES["truth"]).is_file():
        t = _read_json(d / FILES["truth"])
        if isinstance(t, Mapping) and isinstance(t.get("condylar_axis"), Mapping):
            axis, source = t["condylar_axis"], FILES["truth"]
    if axis is None and skull is not None:
        f = skull.field_data.get("condylar_axis")
        if isinstance(f, Mapping) and f:
            axis, source = f, "skull.vtp field data"
    if axis is None and not np.any(segment == 1):
        # no separate mandible (e.g. headsq): what needs no hinge still runs
        warnings.append("no mandible segment and no condylar axis: jaw rotation unavailable")
        return None, None
    if axis is None and (skull.field_data.get("skull") or {}).get("mandible_from") == "cut":
        # a cut at the occlusal level leaves the condyles with the skull: the mandible's
        # highest points are on the cut, far below and in front of the real hinge; the
        # condyles are where its rami, followed up the skull, meet the skull base
        try:
            axis, trace = trace_condyles(skull.points, skull.triangles, segment)
        except InputError as e:
            axis = detect_condyles(skull.points, segment)
            source = "detected on the mandible mesh, on its cut"
            warnings.append(
                f"condylar axis detected on the mandible mesh, whose top is the mandible cut "
                f"(the condyles stay with the skull, and tracing them up the rami failed: "
                f"{e}): the jaw turns about a line on the cut, tens of mm below and in front "
                "of the condyles, so jaw openings (AU25-27) and jaw surgery turn too little "
                "and the wrong way; give condylar_axis.json (the two condyle centres, e.g. "
                "picked on skull.vtp in ParaView)")
        else:
            source = "traced up the rami above the mandible cut"

            def at(side):
                xyz = ", ".join(f"{v:.1f}" for v in axis[side])
                return f"{side} [{xyz}], {trace[side]['rise_mm']:.0f} mm above the cut"

            warnings.append(
                "condylar axis traced up the rami above the mandible cut, where each "
                f"condylar process meets the skull base ({at('left')}; {at('right')}): an "
                "estimate from the bone's shape; check it on skull.vtp or give "
                "condylar_axis.json")
    elif axis is None:
        axis = detect_condyles(skull.points, segment)
        source = "detected on the mandible mesh"
        warnings.append("condylar axis detected on the mandible mesh (highest mandible "
                        "points per side); give condylar_axis.json for a measured axis")
    return check_condylar_axis(axis, source), source


def model_from_polydata(face, skull=None, springs=None, *,
                        names: Mapping[str, str] | None = None) -> HeadModel:
    """A head model from the VTK data of its parts (what a model folder's ``.vtp`` files
    hold; the VTK adapters' inputs).

    Parameters
    ----------
    face, skull, springs : vtkPolyData
        Face (point data ``u``, ``v``; for the springs also cell data ``alpha``,
        ``beta``), skull (point data ``segment``), springs (cell data ``k``,
        ``segment``, ``node``). Skull and springs are optional.
    names : mapping part -> str, optional
        How error messages name each part (e.g. its file).
    """
    names = {"face": "face", "skull": "skull", "springs": "springs", **(names or {})}
    surf = Surface.from_polydata(face, "face")
    if surf.uv is None:
        raise InputError(f"{names['face']}: needs point arrays 'u' and 'v'")
    model = HeadModel(face=surf, sources={"face": face})
    if skull is not None:
        model.skull = Surface.from_polydata(skull, "skull")
        model.sources["skull"] = skull
    if springs is not None:
        model.tissue = _tissue(springs, surf, names["face"], names["springs"])
        model.sources["springs"] = springs
    return model


def read_model(folder: str | os.PathLike, *,
               parts: Iterable[str] = ("face", "skull", "springs", "muscles", "condylar_axis"),
               ) -> HeadModel:
    """Read a model folder (module docstring) into a :class:`HeadModel`.

    Parameters
    ----------
    folder : path-like
        The folder, or its manifest ``model.facefem``.
    parts : iterable of str
        What to read: ``face`` (always), ``skull``, ``springs`` (the soft tissue;
        needs the face's tissue maps), ``muscles`` (when the folder has them),
        ``condylar_axis`` (found as :func:`find_condylar_axis` says; needs the
        skull). Required parts that are missing are a ReadError naming the
        stage that writes them. The AU library is loaded by
        :func:`pipeline.read_model` (the facs stage owns its format).

    Raises
    ------
    ReadError
        No such folder, or a required file missing or unreadable.
    InputError
        A file without the arrays its part needs.
    """
    d = Path(folder)
    if d.is_file() and d.name.endswith(".facefem"):  # the manifest: its folder
        d = d.parent
    if not d.is_dir():
        raise ReadError(f"model folder {d}: no such folder")
    want = {"face", *parts}
    unknown = want - {"face", "skull", "springs", "muscles", "condylar_axis"}
    if unknown:
        raise InputError(f"read_model: unknown part(s) {sorted(unknown)}")
    if "condylar_axis" in want:
        want.add("skull")
    for name in ("face", "skull", "springs"):
        if name in want and not (d / FILES[name]).is_file():
            raise ReadError(f"model folder {d}: no {FILES[name]} (run the {_STAGE[name]} stage "
                            "first)")
    polys = {n: read_vtp(d / FILES[n]) for n in ("face", "skull", "springs") if n in want}
    model = model_from_polydata(polys["face"], polys.get("skull"), polys.get("springs"),
                                names={n: str(d / FILES[n]) for n in polys})
    found = model_files(d)
    model.folder = d.resolve()
    model.files = {n: found[n] for n in polys}
    if "muscles" in want:
        path = model_files(d)["muscles"]
        if path is not None:
            model.muscles = read_document(path)
            model.files["muscles"] = path
    if "condylar_axis" in want:
        model.condylar_axis, model.condylar_axis_source = find_condylar_axis(
            d, model.skull, model.skull_segment, model.warnings)
    return model


def _moved_landmarks(doc: Any, landmarks: Mapping[str, np.ndarray]) -> Any:
    """The field-data landmark document with the positions of ``landmarks``, its layout
    kept (``{name: [x, y, z]}`` or ``{name: {"position": ..., ...}}``)."""
    if not isinstance(doc, Mapping):
        return {k: np.asarray(v, float).tolist() for k, v in landmarks.items()}
    new = {}
    for k, v in doc.items():
        if k in landmarks:
            pos = [float(c) for c in landmarks[k]]
            new[k] = dict(v, position=pos) if isinstance(v, Mapping) else pos
        else:
            new[k] = v
    return new


def _set_points(poly, pts: np.ndarray) -> None:
    from vtkmodules.util.numpy_support import numpy_to_vtk
    from vtkmodules.vtkCommonCore import vtkPoints

    vp = vtkPoints()
    vp.SetData(numpy_to_vtk(np.ascontiguousarray(pts, dtype=np.float64), deep=True))
    poly.SetPoints(vp)


def _copy(poly):
    out = poly.NewInstance()
    out.DeepCopy(poly)
    return out


def write_model(model: HeadModel, folder: str | os.PathLike, *,
                parts: Iterable[str] = ("face", "skull", "springs", "muscles", "condylar_axis")
                ) -> dict[str, Path]:
    """Write the parts of a head model that it has into ``folder`` (module docstring).

    A part read from a folder (``model.sources``) is written as read, with the
    model's points (face, springs: their skin and bone ends) and landmarks, and
    the field data the model's surface added or changed; a part made in memory
    is written from its arrays. Every file goes through a temporary file and a
    rename; the folder is created.

    Returns
    -------
    dict part -> Path
    """
    d = Path(folder)
    d.mkdir(parents=True, exist_ok=True)
    parts = set(parts)
    paths: dict[str, Path] = {}
    if "face" in parts:
        paths["face"] = _write_surface(model.face, model.sources.get("face"), d / FILES["face"])
    if "skull" in parts and model.skull is not None:
        paths["skull"] = _write_surface(model.skull, model.sources.get("skull"),
                                        d / FILES["skull"])
    if "springs" in parts and model.tissue is not None and "springs" in model.sources:
        sp = _copy(model.sources["springs"])
        arr = polydata_to_arrays(sp)
        pts = arr["points"].copy()
        lines = arr["lines"]
        pts[lines[:, 1]] = model.tissue.anchor
        pts[lines[:, 0]] = model.tissue.point
        _set_points(sp, pts)
        paths["springs"] = write_vtp(sp, d / FILES["springs"])
    elif "springs" in parts and model.tissue is not None:
        t = model.tissue
        n = len(t.k)
        pts = np.concatenate([t.point, t.anchor])
        lines = np.stack([np.arange(n), np.arange(n) + n], 1)
        cd: dict[str, Any] = {"k": t.k, "segment": t.segment}
        if t.node is not None:
            cd["node"] = t.node
        paths["springs"] = write_vtp(pts, d / FILES["springs"], lines=lines, cell_data=cd)
    if "muscles" in parts and model.muscles is not None:
        paths["muscles"] = write_text_atomic(d / FILES["muscles"],
                                             json.dumps(model.muscles, indent=1) + "\n")
    if "condylar_axis" in parts and model.condylar_axis:
        paths["condylar_axis"] = write_text_atomic(
            d / FILES["condylar_axis"], json.dumps(model.condylar_axis, indent=1) + "\n")
    if (d / FILES["face"]).is_file():
        paths["manifest"] = write_manifest(d)
    return paths


def _write_surface(surface: Surface, source, path: Path) -> Path:
    if source is None:
        fd = dict(surface.field_data)
        if surface.landmarks:
            fd["landmarks"] = _moved_landmarks(fd.get("landmarks"), surface.landmarks)
        return write_vtp(surface.points, path, triangles=surface.triangles,
                         point_data=surface.point_data, field_data=fd)
    poly = _copy(source)
    if poly.GetNumberOfPoints() != surface.n_points:
        raise InputError(f"{path.name}: the surface has {surface.n_points} points, the data it "
                         f"was read from {poly.GetNumberOfPoints()}")
    _set_points(poly, surface.points)
    old = field_data(source)
    for key, value in surface.field_data.items():
        if key != "landmarks" and old.get(key) != value:
            set_field_json(poly, key, value)
    if surface.landmarks and "landmarks" in old:
        moved = _moved_landmarks(old["landmarks"], surface.landmarks)
        if moved != old["landmarks"]:
            set_field_json(poly, "landmarks", moved)
    return write_vtp(poly, path)
