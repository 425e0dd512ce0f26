"""Skull surface: isosurface of the CT at a bone threshold, or a fitted template.

Seed paper section 4.1: "The skull mesh is extracted from the CT similarly
to the facial surface from the cryosections. If there is no volume data
available a template skull - scaled and registered to the face - must be
employed."

CT path: bone mask (CT >= threshold), small islands removed (26-connected
components smaller than ``min_island_fraction`` of the largest, e.g.
fiducial markers or calcifications), marching cubes (Lewiner, scikit-image)
on the CT itself at the threshold, restricted to the kept components, so
the surface sits at the sub-voxel iso-level; optional quadric decimation
(VTK). Point array ``segment``: 0 skull, 1 mandible, taken from (first
that applies):

1. a reference label volume (label 5) when one is given;
2. a user cut (``mandible_cut``): a convex region, the intersection of the
   half-space of a plane (point, normal pointing into the mandible) with
   optional bounding half-spaces -- the geometry and the file schema of the
   osteotomy cuts of :mod:`pipeline.surgery` (a ``[[cut]]`` table with
   ``segment = "skull"``, ``positive = "mandible"``), or the union of several
   such regions (several ``[[cut]]`` tables into the mandible: the body in front
   and each ramus beside the spine), see :func:`read_mandible_cut`;
3. the connected components, when the mandible is a component of its own
   (the temporo-mandibular joint gap separates it);

else all 0 with a warning. Labels come first because they are a
segmentation of the bone itself, a cut only a region around it; a cut
comes before the components because the user asked for it.

The cut is applied per vertex, after the decimation, so that exactly the
vertices inside the region are segment 1 (``Cut.inside``: depth > 0). No
triangle is split: triangles spanning the cut keep vertices of both
segments. That is deliberate: :func:`pipeline.surgery.cut_skull` applies the
same per-vertex rule and treats such triangles as the saw kerf (left out of
every moved segment), so the skull stage and the surgery stage agree on
every vertex; the kerf is one mesh edge wide (mean 3 mm on headsq's
decimated skull). The field data ``skull`` records ``mandible_from``
("labels", "cut", "components" or "none") and, for a cut,
``mandible_cut`` (the resolved planes, the spec as written, its source,
the vertex and kerf-triangle counts).

Template path (no CT): a template skull with known face landmarks is
scaled non-proportionally (one scale and offset per axis, least squares
over the common landmarks; axes the landmarks do not span use the mean
scale) so that its landmarks match the patient's face landmarks; with no
landmarks, the face bounding boxes are matched instead.
"""

from __future__ import annotations

import dataclasses
import json
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from scipy import ndimage

from ..errors import FormatError, GeometryError, InputError, ReadError
from ..geometry import Cut, CutUnion, cut_from_spec
from ..io import Volume
from ..model import Surface
from ._orient import to_lps_grid

__all__ = ["skull_surface", "fit_template_skull", "SkullTemplate", "phantom_template",
           "read_mandible_cut", "mandible_cut_from_spec"]


def _components(mask: np.ndarray, min_fraction: float) -> tuple[np.ndarray, list[int], list[int]]:
    lab, n = ndimage.label(mask, structure=np.ones((3, 3, 3), bool))
    if n == 0:
        return lab, [], []
    sizes = np.bincount(lab.ravel())
    sizes[0] = 0
    order = [int(i) for i in np.argsort(-sizes) if sizes[i] > 0]
    keep = [i for i in order if sizes[i] >= min_fraction * sizes[order[0]]]
    return lab, keep, [int(sizes[i]) for i in keep]


def _mesh_volume(points: np.ndarray, tris: np.ndarray) -> float:
    a, b, c = points[tris[:, 0]], points[tris[:, 1]], points[tris[:, 2]]
    return float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0)


def decimate_quadric(mesh: Surface, target_triangles: int) -> Surface:
    """Quadric-error decimation (VTK's vtkQuadricDecimation) to about ``target_triangles``.

    Point arrays are interpolated by VTK (``segment`` is re-rounded to 0/1).
    """
    from vtkmodules.vtkFiltersCore import vtkQuadricDecimation

    from ..io import polydata_from_arrays, polydata_to_arrays, run_algorithm

    n = len(mesh.triangles)
    if target_triangles >= n:
        return mesh
    pd = {k: np.asarray(v, float) for k, v in mesh.point_data.items()}
    poly = polydata_from_arrays(mesh.points, triangles=mesh.triangles, point_data=pd)
    alg = vtkQuadricDecimation()
    alg.SetInputData(poly)
    alg.SetTargetReduction(1.0 - target_triangles / n)
    alg.VolumePreservationOn()
    alg.AttributeErrorMetricOff()
    if hasattr(alg, "MapPointDataOn"):  # VTK >= 9.3; 9.2 (ParaView 5.11) drops point data
        alg.MapPointDataOn()
    out = polydata_to_arrays(run_algorithm(alg))
    pd = {k: np.asarray(v) for k, v in out.get("point_data", {}).items()}
    missing = [k for k in mesh.point_data if k not in pd]
    if missing:  # carry them over from the nearest input vertex
        from scipy.spatial import cKDTree

        _, near = cKDTree(mesh.points).query(np.asarray(out["points"]))
        for k in missing:
            pd[k] = np.asarray(mesh.point_data[k])[near]
    if "segment" in pd:
        pd["segment"] = np.rint(pd["segment"]).astype(np.uint8)
    return Surface(np.asarray(out["points"]), np.asarray(out["triangles"], np.int64),
                   point_data=pd, field_data=dict(mesh.field_data), name="skull")


# -- the user's mandible cut ----------------------------------------------------------------
#: Segment names of a mandible cut (the skull stage knows only these two).
_CUT_SEGMENT, _CUT_POSITIVE = "skull", "mandible"


def _reference_landmarks(landmarks: Mapping[str, Any] | None) -> dict[str, np.ndarray]:
    """name -> (3,) from ``{name: [x, y, z]}`` or the face's field data ``{name: {position}}``."""
    if landmarks is None:
        return {}
    if not isinstance(landmarks, Mapping):
        raise InputError(f"landmarks must be a mapping name -> [x, y, z]; got "
                         f"{type(landmarks).__name__}")
    out = {}
    for k, v in landmarks.items():
        pos = v.get("position") if isinstance(v, Mapping) else v
        try:
            arr = np.asarray(pos, dtype=np.float64)
        except (TypeError, ValueError):
            raise InputError(f"landmark {k!r} must be 3 numbers, got {pos!r}") from None
        if arr.shape != (3,) or not np.all(np.isfinite(arr)):
            raise InputError(f"landmark {k!r} must be 3 finite numbers, got {pos!r}")
        out[str(k)] = arr
    return out


def _check_mandible_cut(cut: Cut | CutUnion, where: str) -> Cut | CutUnion:
    if cut.segment != _CUT_SEGMENT or cut.positive != _CUT_POSITIVE or \
            cut.negative not in (None, _CUT_SEGMENT):
        raise InputError(
            f"{where}: a mandible cut takes segment {_CUT_SEGMENT!r} to positive "
            f"{_CUT_POSITIVE!r} (negative absent or {_CUT_SEGMENT!r}); got segment "
            f"{cut.segment!r}, positive {cut.positive!r}, negative {cut.negative!r}")
    return cut


def mandible_cut_from_spec(spec: Mapping[str, Any], *, landmarks: Mapping[str, Any] | None = None,
                           source: str = "<dict>", name: str | None = None) -> Cut:
    """A mandible cut from a mapping (the parsed JSON/TOML of :func:`read_mandible_cut`).

    Parameters
    ----------
    spec : mapping
        Either one cut table (``point``, ``normal``, optional ``bounds``,
        ``name``, ``description``, ``segment = "skull"``, ``positive =
        "mandible"``) or a table with a ``cut`` list (a surgery plan or a
        list of cuts), of which the cuts with ``positive = "mandible"``
        are used (several: the union of their regions, each part named).
        Points and normals as in a surgery plan
        (:func:`pipeline.surgery.resolve_point`): ``[x, y, z]`` (LPS mm),
        ``{landmark, offset_mm}``, ``{between, t}``; normals ``[x, y, z]`` or
        ``{from, to}``.
    landmarks : mapping name -> (3,) or name -> {"position": (3,)}, optional
        Reference points for landmark-relative specs (the face landmarks).
    source : str
        Where the spec comes from; starts every error message.
    name : str, optional
        Default cut name when the spec has none (default ``"mandible_cut"``).

    Returns
    -------
    pipeline.geometry.Cut or pipeline.geometry.CutUnion
        ``segment`` "skull", ``positive`` "mandible", unit normals, world LPS mm.

    Raises
    ------
    InputError
        Not a table; no mandible cut in a ``cut`` list, or several with one name; missing
        ``point``/``normal``; unknown keys; points or normals that are not 3
        finite numbers; a zero normal; an unknown landmark; other segment
        names. The message starts with ``source`` and names the key.
    """
    try:
        if not isinstance(spec, Mapping):
            raise InputError(f"a mandible cut must be a table (JSON object), got "
                             f"{type(spec).__name__}")
        if "cut" in spec:
            if {"point", "normal", "bounds"} & set(spec):
                raise InputError("give either one cut (point, normal at the top level) or a "
                                 "'cut' list, not both")
            cuts = spec["cut"]
            if isinstance(cuts, Mapping):
                cuts = [cuts]
            if isinstance(cuts, str) or not isinstance(cuts, Sequence) or \
                    not all(isinstance(c, Mapping) for c in cuts):
                raise InputError("'cut' must be a list of tables ([[cut]])")
            mand = [c for c in cuts if c.get("positive", _CUT_POSITIVE) == _CUT_POSITIVE]
            if not mand:
                raise InputError(
                    f"'cut' holds no cut with positive = {_CUT_POSITIVE!r} (names "
                    f"{[str(c.get('name', '?')) for c in cuts]}); the mandible needs one")
            if len(mand) > 1:
                # several regions: the mandible is their union (each part checked alone)
                parts = tuple(mandible_cut_from_spec(c, landmarks=landmarks, source=source,
                                                     name=f"{name or 'mandible_cut'}_{i + 1}")
                              for i, c in enumerate(mand))
                if len({c.name for c in parts}) != len(parts):
                    raise InputError(f"the mandible's cuts need different names, got "
                                     f"{[c.name for c in parts]}")
                union = CutUnion(str(spec.get("name", name or "mandible_cut")), parts)
                return _check_mandible_cut(union, f"cut {union.name!r}")
            spec = mand[0]
        body = dict(spec)
        body.setdefault("segment", _CUT_SEGMENT)
        body.setdefault("positive", _CUT_POSITIVE)
        cut_name = body.get("name", name or "mandible_cut")
        if not isinstance(cut_name, str) or not cut_name:
            raise InputError(f"'name' must be a non-empty string, got {cut_name!r}")
        if "description" in body and not isinstance(body["description"], str):
            raise InputError(f"'description' must be a string, got {body['description']!r}")
        refs = _reference_landmarks(landmarks)
        try:
            cut = cut_from_spec(cut_name, body, refs)
        except InputError as exc:
            if "unknown reference point" in str(exc) and not refs:
                raise InputError(f"{exc} (a landmark-relative cut needs the face landmarks: "
                                 "pass landmarks=, or --face face.vtp)") from None
            raise
        return _check_mandible_cut(cut, f"cut {cut_name!r}")
    except InputError as exc:
        msg = str(exc)
        raise InputError(msg if msg.startswith(source) else f"{source}: {msg}") from None


def _read_cut_file(path: str | os.PathLike) -> dict:
    p = Path(path)
    if not p.is_file():
        raise ReadError(f"mandible cut file {p}: no such file")
    suffix = p.suffix.lower()
    if suffix not in (".json", ".toml"):
        raise FormatError(f"mandible cut file {p}: unknown extension {suffix!r}; use .json or "
                          ".toml")
    try:
        text = p.read_text("utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ReadError(f"mandible cut file {p}: cannot be read ({exc})") from None
    import tomllib

    try:
        data = json.loads(text) if suffix == ".json" else tomllib.loads(text)
    except (json.JSONDecodeError, tomllib.TOMLDecodeError) as exc:
        raise FormatError(f"mandible cut file {p}: not valid {suffix[1:].upper()} ({exc})") \
            from None
    except RecursionError:
        raise FormatError(f"mandible cut file {p}: nested too deeply") from None
    return data


def read_mandible_cut(path: str | os.PathLike, *, landmarks: Mapping[str, Any] | None = None
                      ) -> Cut:
    """Read a hand-written mandible cut (``.json`` or ``.toml``).

    The schema is the surgery plan's ``[[cut]]`` table
    (:mod:`pipeline.surgery`), so the same table serves both stages; in TOML::

        name = "jaw"                             # optional (default: the file's stem)
        point = [0.0, -60.0, -52.0]              # LPS mm, or {landmark = "stomion",
                                                 #   offset_mm = [0, 0, 3]}, {between, t}
        normal = [0.0, 0.0, -1.0]                # points into the mandible (here: down)
        bounds = [{point = [0.0, 10.0, 0.0], normal = [0.0, -1.0, 0.0]}]  # optional
        # segment = "skull", positive = "mandible" are implied

    The mandible is the intersection of ``(x - point) . normal > 0`` with
    every bound. A plan file (or any file with a ``cut`` list) works too:
    its cuts with ``positive = "mandible"`` are used (the other keys are
    ignored); several are the union of their regions
    (:class:`pipeline.geometry.CutUnion`), e.g. :func:`proposed_mandible_cut`'s
    body in front and rami beside the spine. JSON: the same keys, e.g. ``{"point": [0, -60, -52],
    "normal": [0, 0, -1]}``.

    Parameters
    ----------
    path : path-like
        ``.json`` or ``.toml`` file.
    landmarks : mapping name -> (3,), optional
        Reference points for ``{landmark = ...}`` specs (the face landmarks).

    Returns
    -------
    pipeline.geometry.Cut or pipeline.geometry.CutUnion

    Raises
    ------
    ReadError
        No such file.
    FormatError
        Not valid JSON/TOML, or another extension.
    InputError
        A malformed cut (:func:`mandible_cut_from_spec`); the message names
        the file and the key.
    """
    return _load_mandible_cut(path, landmarks)[0]


def _load_mandible_cut(obj: Any, landmarks: Mapping[str, Any] | None
                       ) -> tuple[Cut, str, Any]:
    """(cut, source, spec as written) from a Cut, a mapping or a file path."""
    if isinstance(obj, (Cut, CutUnion)):
        return (_check_mandible_cut(obj, f"mandible cut {obj.name!r}"), type(obj).__name__,
                obj.to_json())
    if isinstance(obj, Mapping):
        data, source, name = obj, "mandible_cut", None
    elif isinstance(obj, (str, os.PathLike)):
        data, source, name = _read_cut_file(obj), f"mandible cut file {Path(obj)}", Path(obj).stem
    else:
        raise InputError(f"mandible_cut must be a pipeline.geometry.Cut, a mapping or a "
                         f".json/.toml path; got {type(obj).__name__}")
    cut = mandible_cut_from_spec(data, landmarks=landmarks, source=source, name=name)
    spec = data
    if "cut" in data:  # of a plan, keep only the mandible cut
        cuts = data["cut"] if isinstance(data["cut"], Sequence) else [data["cut"]]
        spec = {"cut": [c for c in cuts if c.get("positive", _CUT_POSITIVE) == _CUT_POSITIVE]}
    return cut, (source if isinstance(obj, Mapping) else str(Path(obj))), _jsonable(spec)


def _jsonable(value: Any) -> Any:
    return json.loads(json.dumps(value, default=lambda o: o.tolist() if hasattr(o, "tolist")
                                 else str(o)))


def _apply_mandible_cut(mesh: Surface, cut: Cut, source: str, spec: Any) -> dict:
    """Set ``segment`` to the cut region (in place); the field-data record of the cut."""
    pts = mesh.points
    depth = cut.depth(pts)
    inside = depth > 0.0  # Cut.inside, the surgery stage's rule
    n_in, n = int(inside.sum()), len(pts)
    planes = [c.plane for c in getattr(cut, "parts", (cut,))]
    d = np.concatenate([p.signed_distance(pts) for p in planes])
    where = f"mandible cut {cut.name!r} ({source})"
    if n_in == 0:
        raise InputError(
            f"{where} selects no vertex of the skull surface: no vertex lies inside its region "
            f"(deepest vertex {-depth.max():.1f} mm outside; plane signed distances "
            f"{d.min():.1f} .. {d.max():.1f} mm); move the plane or flip the normal")
    if n_in == n:
        raise InputError(
            f"{where} selects every vertex of the skull surface ({n}): the whole skull lies "
            f"inside its region (plane signed distances {d.min():.1f} .. {d.max():.1f} mm); "
            "move the plane or flip the normal")
    seg = inside.astype(np.uint8)
    mesh.point_data["segment"] = seg
    ts = seg[mesh.triangles]
    kerf = int(np.count_nonzero(ts.min(axis=1) != ts.max(axis=1)))
    return dict(cut.to_json(), source=source, spec=spec, mandible_vertices=n_in,
                skull_vertices=n - n_in, kerf_triangles=kerf,
                kerf_rule="per vertex (depth > 0), no triangle split; triangles spanning the "
                          "cut are the saw kerf (as in pipeline.surgery.cut_skull)")


def skull_surface(
    ct: Volume,
    *,
    threshold: float = 200.0,
    labels: Volume | None = None,
    min_island_fraction: float = 0.01,
    target_triangles: int | None = 60000,
    step_mm: float | None = 2.0,
    mandible_cut: Cut | Mapping[str, Any] | str | os.PathLike | None = None,
    landmarks: Mapping[str, Any] | None = None,
    warn: list | None = None,
) -> Surface:
    """Extract the skull (and mandible) surface from a CT.

    Parameters
    ----------
    ct : Volume
        Scalar CT, any axis-aligned orientation.
    threshold : float
        Bone iso-level in the CT's units (HU: 200, see the segmentation docs).
    labels : Volume, optional
        Reference labels on the CT grid (4 skull, 5 mandible) for ``segment``;
        they take precedence over ``mandible_cut`` (which is then ignored
        with a warning).
    min_island_fraction : float
        Components smaller than this share of the largest are dropped.
    target_triangles : int or None
        Quadric decimation target (None: keep the marching-cubes mesh).
    step_mm : float or None
        Marching-cubes step in mm (rounded to whole voxels, at least one);
        None: every voxel.
    mandible_cut : pipeline.geometry.Cut, mapping or path, optional
        The user's cut of the mandible (module docstring): a ``Cut`` with
        segment "skull" and positive "mandible", a cut spec mapping
        (:func:`mandible_cut_from_spec`) or a ``.json``/``.toml`` file
        (:func:`read_mandible_cut`). Read and checked before any work.
    landmarks : mapping name -> (3,) or name -> {"position": (3,)}, optional
        Reference points of a landmark-relative cut (the face landmarks, mm).
    warn : list, optional
        Receives warnings.

    Returns
    -------
    Surface
        World LPS points (mm), outward-oriented triangles, point data
        ``segment`` (uint8, 0 skull, 1 mandible) and ``component``; field
        data ``skull`` with ``mandible_from`` ("labels", "cut",
        "components", "none") and, for a cut, ``mandible_cut``.

    Raises
    ------
    GeometryError
        When no voxel reaches the bone threshold (empty bone class).
    InputError
        A malformed cut, or one that selects no vertex or every vertex of
        the skull surface (the message names the cut and its source).
    ReadError, FormatError
        A cut file that is missing or not valid JSON/TOML.
    """
    if target_triangles is not None and int(target_triangles) < 100:
        raise InputError(f"the skull's triangle count (--triangles) must be at least 100; got "
                         f"{target_triangles!r}")
    from skimage.measure import marching_cubes

    warn = [] if warn is None else warn
    # the cut first: a bad file must fail before the marching cubes
    cut = _load_mandible_cut(mandible_cut, landmarks) if mandible_cut is not None else None
    v = to_lps_grid(ct)
    a = np.asarray(v.array, np.float32)
    if a.ndim != 3:
        raise InputError(f"skull extraction needs a scalar CT; got shape {a.shape}")
    mask = a >= threshold
    if not mask.any():
        raise GeometryError(
            f"no voxel reaches the bone threshold {threshold:g} (empty bone class; maximum "
            f"{a.max():g}): no skull can be extracted from this volume; use the template skull"
        )
    lab, keep, sizes = _components(mask, min_island_fraction)
    dropped = int(mask.sum() - sum(sizes))
    # a skull is one piece (and a mandible): bone shattered into many comparable parts
    # is a threshold above the bone or no head
    if len(sizes) > 1 and sizes[0] < 0.4 * sum(sizes):
        raise GeometryError(
            f"the skull found is not one piece: its largest part holds only "
            f"{100 * sizes[0] / sum(sizes):.0f}% of the bone, in {len(sizes)} parts of 1% or "
            f"more; is the bone threshold ({threshold:g}) right for this scan?")
    keep_mask = np.isin(lab, keep)
    # marching cubes on the CT restricted to the kept components (plus a rim for the iso-level)
    near = ndimage.binary_dilation(keep_mask, iterations=2)
    floor = np.float32(min(a.min(), threshold - 1))
    work = np.where(near, a, floor)
    work = np.pad(work, 1, constant_values=floor)
    sx, sy, sz = v.spacing
    # at fine resolution a coarser marching-cubes step (~2 mm) keeps the mesh (and the
    # decimation after it) small; the surface still sits at the sub-voxel iso-level
    step = max(1, int(round(step_mm / min(v.spacing)))) if step_mm else 1
    verts, faces, normals, _ = marching_cubes(work, level=float(threshold), spacing=(sz, sy, sx),
                                              step_size=step)
    verts = verts - np.array([sz, sy, sx])  # undo the padding
    pts = np.column_stack([verts[:, 2], verts[:, 1], verts[:, 0]]) + np.asarray(v.origin)
    faces = faces.astype(np.int64)
    if _mesh_volume(pts, faces) < 0:  # outward orientation
        faces = faces[:, [0, 2, 1]]
    # segment / component at a point half a voxel inside the bone
    nrm = np.column_stack([normals[:, 2], normals[:, 1], normals[:, 0]])
    inside = pts - 0.5 * min(v.spacing) * nrm  # skimage normals point to decreasing intensity
    ijk = np.rint(v.world_to_index(inside)).astype(int)
    for ax, n in zip(range(3), v.dims_xyz, strict=False):
        ijk[:, ax] = np.clip(ijk[:, ax], 0, n - 1)
    comp = lab[ijk[:, 2], ijk[:, 1], ijk[:, 0]]
    segment = np.zeros(len(pts), np.uint8)
    how = "none"
    if labels is not None:
        lv = to_lps_grid(labels)
        if not lv.same_grid(v):
            raise InputError("labels must be on the CT grid to split the mandible")
        la = np.asarray(lv.array)
        # the bone label (4 skull, 5 mandible) at 0.5, 1.5, 2.5 voxels inside the surface:
        # the first depth that lands in bone decides
        segment = np.zeros(len(pts), np.uint8)
        undecided = np.ones(len(pts), bool)
        for depth in (0.5, 1.5, 2.5):
            q = np.rint(v.world_to_index(pts - depth * min(v.spacing) * nrm)).astype(int)
            for ax, n in zip(range(3), v.dims_xyz, strict=False):
                q[:, ax] = np.clip(q[:, ax], 0, n - 1)
            lq = la[q[:, 2], q[:, 1], q[:, 0]]
            hit = undecided & np.isin(lq, (4, 5))
            segment[hit] = (lq[hit] == 5).astype(np.uint8)
            undecided &= ~hit
        how = "labels"
        if cut is not None:
            warn.append(f"mandible cut {cut[0].name!r} ({cut[1]}) ignored: the label volume "
                        "decides the mandible (labels > cut > components)")
    elif cut is not None:
        how = "cut"  # applied to the final (decimated) vertices below
    elif len(keep) >= 2:
        cents = {c: np.mean(pts[comp == c], axis=0) for c in keep[:3] if np.any(comp == c)}
        skull_c = keep[0]
        # the mandible: a large component below and in front of the skull's centroid
        cand = [c for c in keep[1:3] if c in cents and sizes[keep.index(c)] >= 0.05 * sizes[0]
                and cents[c][2] < cents[skull_c][2] and cents[c][1] < cents[skull_c][1]]
        if cand:
            segment = (comp == cand[0]).astype(np.uint8)
            how = "components"
    if how == "none":
        warn.append("mandible not separable (no labels and not a separate bone component): "
                    "segment is 0 everywhere; give a label volume or cut it by hand "
                    "(mandible_cut=, facefem skull/acquire --mandible-cut FILE)")
    if dropped:
        warn.append(f"skull: {dropped} bone voxels in small islands removed")
    mesh = Surface(pts, faces, name="skull",
                   point_data={"segment": segment, "component": comp.astype(np.int32)},
                   field_data={"skull": {"threshold": float(threshold), "mandible_from": how,
                                         "components_kept": len(keep),
                                         "island_voxels_removed": dropped}})
    if target_triangles is not None and len(faces) > target_triangles:
        mesh = decimate_quadric(mesh, int(target_triangles))
        mesh.field_data["skull"]["decimated_to_triangles"] = int(len(mesh.triangles))
    if how == "cut":
        mesh.field_data["skull"]["mandible_cut"] = _apply_mandible_cut(mesh, *cut)
    return mesh


@dataclasses.dataclass
class SkullTemplate:
    """A skull surface with the face landmarks and face bounding box of its head."""

    mesh: Surface
    landmarks: dict[str, list[float]]
    face_bounds: np.ndarray  # (2, 3) min/max corner of the face surface, mm


_TEMPLATE_CACHE: dict[str, SkullTemplate] = {}


def phantom_template() -> SkullTemplate:
    """The default template: the skull of the project's small head phantom (3 mm CT),
    with the phantom's true face landmarks. Built once per process."""
    if "phantom" not in _TEMPLATE_CACHE:
        try:
            from sample_volumes import make_phantom
        except ImportError as exc:  # pragma: no cover - the phantom ships with the project
            raise InputError("the default template skull needs the sample_volumes package") from exc
        ph = make_phantom("small", seed=0)
        mesh = skull_surface(ph.ct, threshold=200.0, labels=ph.labels, target_triangles=20000)
        lm = {k: list(map(float, v)) for k, v in ph.truth["landmarks"].items()}
        lab = np.asarray(ph.labels.array)
        skin = np.isin(lab, (1,))
        zz, yy, xx = np.nonzero(skin)
        w = ph.labels.index_to_world(np.column_stack([xx, yy, zz]))
        front = w[:, 1] < np.median(w[:, 1])
        fb = np.stack([w[front].min(0), w[front].max(0)])
        _TEMPLATE_CACHE["phantom"] = SkullTemplate(mesh, lm, fb)
    return _TEMPLATE_CACHE["phantom"]


def fit_template_skull(
    *,
    landmarks: dict[str, Any] | None = None,
    face_bounds: np.ndarray | None = None,
    template: SkullTemplate | None = None,
    warn: list | None = None,
) -> tuple[Surface, dict[str, Any]]:
    """Scale a template skull non-proportionally onto a face.

    Parameters
    ----------
    landmarks : dict name -> [x, y, z], optional
        The patient's face landmarks (mm); used when at least 3 are shared
        with the template.
    face_bounds : (2, 3) float, optional
        Min/max corners of the patient's face surface, the fallback fit.
    template : SkullTemplate, optional
        Default :func:`phantom_template`.

    Returns
    -------
    mesh : Surface
        The fitted skull.
    fit : dict
        ``scale`` (3,), ``offset`` (3,) with ``p = scale * p_template + offset``,
        ``method`` and the landmark residuals in mm.
    """
    warn = [] if warn is None else warn
    template = template or phantom_template()
    tl = template.landmarks
    common = [k for k in (landmarks or {}) if k in tl]
    if len(common) >= 3:
        src = np.array([tl[k] for k in common], float)
        dst = np.array([landmarks[k] for k in common], float)
        scale, offset = np.ones(3), np.zeros(3)
        fitted = np.zeros(3, bool)
        for ax in range(3):
            if np.ptp(src[:, ax]) > 5.0:
                A = np.column_stack([src[:, ax], np.ones(len(src))])
                (s, o), *_ = np.linalg.lstsq(A, dst[:, ax], rcond=None)
                scale[ax], offset[ax] = s, o
                fitted[ax] = True
        if not fitted.any():
            raise InputError("template fit: the landmarks span less than 5 mm on every axis")
        mean_s = float(scale[fitted].mean())
        for ax in np.nonzero(~fitted)[0]:
            scale[ax] = mean_s
            offset[ax] = float(np.mean(dst[:, ax] - mean_s * src[:, ax]))
            warn.append(f"template fit: landmarks do not span axis {'xyz'[ax]}; mean scale used")
        method = "landmarks"
        res = np.linalg.norm(src * scale + offset - dst, axis=1)
        residuals = {k: float(r) for k, r in zip(common, res, strict=False)}
    elif face_bounds is not None:
        fb = np.asarray(face_bounds, float)
        if fb.shape != (2, 3) or (fb[1] <= fb[0]).any():
            raise InputError(f"face_bounds must be (2, 3) min/max corners; got {fb.tolist()}")
        tb = template.face_bounds
        scale = (fb[1] - fb[0]) / (tb[1] - tb[0])
        offset = fb[0] - scale * tb[0]
        method = "bounding_box"
        residuals = {}
    else:
        raise InputError("template fit needs at least 3 landmarks shared with the template "
                         "or the face bounding box")
    if (scale <= 0.3).any() or (scale >= 3).any():
        warn.append(f"template fit scales {np.round(scale, 3).tolist()} are implausible for a head")
    m = template.mesh
    pts = m.points * scale + offset
    mesh = Surface(pts, m.triangles.copy(), name="skull",
                   point_data={k: v.copy() for k, v in m.point_data.items()},
                   field_data={"skull": {"template": True, "method": method}})
    fit = {"method": method, "scale": scale.tolist(), "offset": offset.tolist(),
           "residuals_mm": residuals}
    mesh.field_data["skull"]["fit"] = fit
    return mesh, fit
