"""Cutting the skull into named bone segments by planes (osteotomies).

A *cut* takes one existing segment (``segment``) and a convex region, the
intersection of the half-space of its cut plane with optional bounding
half-spaces (``bounds``): the part of the segment inside the region becomes
the segment ``positive``; the rest keeps the segment's name, or becomes
``negative`` when given. A half-space (point p, normal n) holds the points
with (x - p) . n > 0. Cuts apply in order, so a later cut may split a
segment made by an earlier one (the bilateral sagittal split first cuts the
rami off the mandible behind the molars, then splits them at the midline).

Segment assignment is per vertex; no triangle is split. A triangle whose
vertices fall in different segments is a *cut triangle*: it belongs to the
pre-operative skull but is left out of the moved skull (the kerf of the saw),
and :attr:`SkullSegments.triangle_segment` is -1 on it.

The same rules assign any point (spring anchors, muscle origins, voxel
centres of a label volume) with :meth:`SkullSegments.segment_of`; the base
segment of a point (0 skull, 1 mandible) is given or taken from the nearest
skull vertex.

Presets (``data/cuts.toml``) place their planes relative to reference
points (:func:`reference_points`): the condyles, the hard-tissue cephalometric
landmarks detected on the skull mesh and the soft-tissue landmarks, so they fit any
head.
"""

from __future__ import annotations

import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from importlib import resources
from typing import Any

import numpy as np

from ..cephalometry import HARD_LANDMARKS, detect_hard_landmarks
from ..errors import InputError
from ..geometry import Cut, cut_from_spec, suggest

__all__ = ["SkullSegments", "cut_skull", "reference_points", "load_cut_presets", "preset_cuts",
           "segment_labels", "BASE_SEGMENTS", "BONY_LANDMARKS"]

#: Base segments of skull.vtp's point array ``segment``.
BASE_SEGMENTS = {0: "skull", 1: "mandible"}
#: Bony landmarks :func:`reference_points` detects on the skull mesh (or takes as given).
BONY_LANDMARKS = tuple(HARD_LANDMARKS)


def _apply_cuts(base: np.ndarray, points: np.ndarray, names: list[str],
                cuts: Sequence[Cut], *, check: bool) -> tuple[np.ndarray, list[str], list[dict]]:
    """Sequentially assign segment ids; ``names`` grows with new segment names."""
    ids = base.astype(np.int64).copy()
    info = []
    for cut in cuts:
        if cut.segment not in names:
            raise InputError(f"cut {cut.name!r}: unknown segment {cut.segment!r}"
                             f"{suggest(cut.segment, names)}; segments so far: {names}")
        src = names.index(cut.segment)
        member = ids == src
        if check and not member.any():
            raise InputError(f"cut {cut.name!r}: segment {cut.segment!r} has no vertices left "
                             "(an earlier cut took all of it)")
        inside = member & cut.inside(points)
        if check:
            d = cut.plane.signed_distance(points[member])
            n_in = int(inside.sum())
            if n_in == 0:
                if cut.positive in names:
                    region = cut.inside(points)
                    owner = ids[region]
                    if region.any() and np.all(owner == names.index(cut.positive)):
                        # e.g. the acquisition's --mandible-cut already made this region
                        # the mandible: the plan repeats it
                        raise InputError(
                            f"cut {cut.name!r} finds no {cut.segment!r} in its region: the "
                            f"region is already segment {cut.positive!r} (skull.vtp came with "
                            f"it, e.g. from a mandible cut in the acquisition); drop this cut "
                            "from the plan")
                raise InputError(
                    f"cut {cut.name!r} misses segment {cut.segment!r}: no vertex of it lies on the "
                    f"positive side of the cut region (plane signed distances "
                    f"{d.min():.1f} .. {d.max():.1f} mm)")
            if n_in == int(member.sum()):
                raise InputError(
                    f"cut {cut.name!r} misses segment {cut.segment!r}: the whole segment lies on "
                    f"the positive side (plane signed distances {d.min():.1f} .. {d.max():.1f} mm)")
        for nm in (cut.positive, cut.negative):
            if nm is not None and nm not in names:
                names.append(nm)
        ids[inside] = names.index(cut.positive)
        if cut.negative is not None and cut.negative != cut.segment:
            ids[member & ~inside] = names.index(cut.negative)
        info.append({"cut": cut.name, "segment": cut.segment, "positive": cut.positive,
                     "negative": cut.negative or cut.segment,
                     "positive_vertices": int(inside.sum()),
                     "negative_vertices": int((member & ~inside).sum())})
    return ids, names, info


@dataclass
class SkullSegments:
    """A skull surface cut into named segments.

    Attributes
    ----------
    points : (P, 3) ndarray
        Skull vertices, LPS mm.
    triangles : (T, 3) ndarray of int
    base : (P,) ndarray of int
        Base segment per vertex (keys of ``base_names``).
    base_names : dict int -> str
    cuts : tuple of Cut
    names : list of str
        Segment names; ids index this list (base names first).
    vertex_segment : (P,) ndarray of int
    triangle_segment : (T,) ndarray of int
        Segment of each triangle, -1 for a cut triangle (vertices in different segments).
    info : list of dict
        Vertex counts per cut.
    """

    points: np.ndarray
    triangles: np.ndarray
    base: np.ndarray
    base_names: dict[int, str]
    cuts: tuple[Cut, ...]
    names: list[str]
    vertex_segment: np.ndarray
    triangle_segment: np.ndarray
    info: list[dict] = field(default_factory=list)
    _tree: Any = None

    def id_of(self, name: str, *, what: str = "segment") -> int:
        """Id of a segment name; InputError with close matches when unknown."""
        if name not in self.names:
            raise InputError(f"unknown {what} {name!r}{suggest(name, self.names)}; the segments "
                             f"are {self.present_names()}")
        return self.names.index(name)

    def present_names(self) -> list[str]:
        """Names of segments that hold at least one vertex."""
        have = np.unique(self.vertex_segment)
        return [n for i, n in enumerate(self.names) if i in have]

    def counts(self) -> dict[str, int]:
        c = np.bincount(self.vertex_segment, minlength=len(self.names))
        return {n: int(c[i]) for i, n in enumerate(self.names)}

    def base_of(self, points) -> np.ndarray:
        """(M,) base segment of the nearest skull vertex."""
        from scipy.spatial import cKDTree

        if self._tree is None:
            self._tree = cKDTree(self.points)
        _, idx = self._tree.query(np.asarray(points, dtype=np.float64).reshape(-1, 3))
        return self.base[idx]

    def segment_of(self, points, base=None) -> np.ndarray:
        """(M,) segment id of arbitrary points (anchors, muscle origins, voxels).

        Parameters
        ----------
        points : (M, 3) array_like
            LPS mm.
        base : (M,) array_like of int, optional
            Base segment of each point (e.g. the tissue model's anchor segment,
            0 skull, 1 mandible); default: that of the nearest skull vertex.
        """
        p = np.asarray(points, dtype=np.float64)
        if p.ndim != 2 or p.shape[1] != 3:
            raise InputError(f"points must have shape (M, 3), got {p.shape}")
        if base is None:
            b = self.base_of(p) if len(p) else np.zeros(0, np.int64)
        else:
            b = np.asarray(base).astype(np.int64).reshape(-1)
            if b.shape != (len(p),):
                raise InputError(f"base must have shape ({len(p)},), got {np.shape(base)}")
            unknown = set(np.unique(b).tolist()) - set(self.base_names)
            if unknown:
                raise InputError(f"base segment ids {sorted(unknown)} are not among "
                                 f"{self.base_names}")
        names = list(self.names)
        ids, _, _ = _apply_cuts(self._base_index(b), p, names, self.cuts, check=False)
        return ids

    def _base_index(self, base: np.ndarray) -> np.ndarray:
        """Map base keys to indices into ``names`` (the base names come first)."""
        keys = sorted(self.base_names)
        lut = {k: i for i, k in enumerate(keys)}
        return np.array([lut[int(v)] for v in base], dtype=np.int64) if len(base) else \
            np.zeros(0, np.int64)

    def components(self) -> dict[str, int]:
        """Number of connected pieces (over whole triangles) of every present segment."""
        from scipy.sparse import coo_matrix
        from scipy.sparse.csgraph import connected_components

        out = {}
        for i, name in enumerate(self.names):
            tri = self.triangles[self.triangle_segment == i]
            if len(tri) == 0:
                continue
            used, inv = np.unique(tri, return_inverse=True)
            inv = inv.reshape(-1, 3)
            e = np.concatenate([inv[:, [0, 1]], inv[:, [1, 2]], inv[:, [2, 0]]])
            g = coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(len(used), len(used)))
            out[name] = int(connected_components(g, directed=False)[0])
        return out


def cut_skull(points, triangles, base, cuts: Sequence[Cut] = (), *,
              base_names: Mapping[int, str] | None = None) -> SkullSegments:
    """Cut a skull surface into named segments.

    Parameters
    ----------
    points : (P, 3) array_like of float
        Skull vertices, LPS mm.
    triangles : (T, 3) array_like of int
    base : (P,) array_like of int or None
        Base segment per vertex (skull.vtp point array ``segment``: 0 skull,
        1 mandible); None = everything is segment 0.
    cuts : sequence of Cut
        Applied in order (module docstring).
    base_names : mapping int -> str, optional
        Default :data:`BASE_SEGMENTS`.

    Returns
    -------
    SkullSegments

    Raises
    ------
    InputError
        Bad shapes; a cut names an unknown segment (with close matches); a cut
        plane misses its segment (no vertex, or every vertex, inside its
        region) -- the message names the cut.
    """
    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3 or len(p) == 0 or not np.all(np.isfinite(p)):
        raise InputError(f"skull points must be a finite (P, 3) array, got shape {p.shape}")
    t = np.asarray(triangles)
    if t.ndim != 2 or t.shape[1] != 3 or not np.issubdtype(t.dtype, np.integer):
        raise InputError(f"skull triangles must be an integer (T, 3) array, got {t.dtype} "
                         f"{t.shape}")
    t = t.astype(np.int64)
    if len(t) and (t.min() < 0 or t.max() >= len(p)):
        raise InputError(f"skull triangle indices must lie in [0, {len(p) - 1}]")
    names_map = dict(BASE_SEGMENTS if base_names is None else base_names)
    b = np.zeros(len(p), np.int64) if base is None else np.rint(np.asarray(base, float)).astype(
        np.int64).reshape(-1)
    if b.shape != (len(p),):
        raise InputError(f"skull segment array must have shape ({len(p)},), got {np.shape(base)}")
    unknown = set(np.unique(b).tolist()) - set(names_map)
    if unknown:
        raise InputError(f"skull segment ids {sorted(unknown)} have no name in {names_map}")
    for c in cuts:
        if not isinstance(c, Cut):
            raise InputError(f"cuts must be Cut instances, got {type(c).__name__}")
    seen = set()
    for c in cuts:
        if c.name in seen:
            raise InputError(f"cut name {c.name!r} is used twice")
        seen.add(c.name)
    keys = sorted(names_map)
    names = [names_map[k] for k in keys]
    lut = np.zeros(max(keys) + 1, np.int64)
    lut[keys] = np.arange(len(keys))
    ids, names, info = _apply_cuts(lut[b], p, names, tuple(cuts), check=True)
    if len(t):
        ts = ids[t]
        tri_seg = np.where((ts[:, 0] == ts[:, 1]) & (ts[:, 1] == ts[:, 2]), ts[:, 0], -1)
    else:
        tri_seg = np.zeros(0, np.int64)
    for row in info:
        row["cut_triangles"] = int((tri_seg == -1).sum())
    return SkullSegments(points=p, triangles=t, base=b, base_names=names_map, cuts=tuple(cuts),
                         names=names, vertex_segment=ids, triangle_segment=tri_seg, info=info)


# -- reference points -----------------------------------------------------------------------

def reference_points(skull_points, skull_triangles, base,
                     condylar_axis: Mapping[str, Any] | None = None,
                     soft_landmarks: Mapping[str, Any] | None = None,
                     bony_landmarks: Mapping[str, Any] | None = None, *,
                     with_frame: bool = False, hard=None):
    """Named points the presets and the landmark table refer to.

    The hard-tissue cephalometric landmarks (:data:`BONY_LANDMARKS`, detected on the
    skull by :func:`pipeline.cephalometry.detect_hard_landmarks`, or given), the
    condyles when there is a condylar axis, and the soft-tissue landmarks.

    Parameters
    ----------
    skull_points : (P, 3) array_like
    skull_triangles : (T, 3) array_like of int
    base : (P,) array_like of int
        0 skull, 1 mandible.
    condylar_axis : mapping with "left", "right" (3,) points, mm, optional
    soft_landmarks, bony_landmarks : mapping name -> (3,), optional
        Given bony points override detected ones.

    Returns
    -------
    points : dict name -> (3,) ndarray
        ``condyle_l``, ``condyle_r``, ``condylar_mid`` (with an axis), the bony and the
        soft landmarks (soft names unchanged, e.g. ``pogonion``).
    notes : list of str
        Bony landmarks that could not be detected, with the reason.
    frame : pipeline.cephalometry.HeadFrame
        Only with ``with_frame``: the cephalometric frame they were found in.

    ``hard`` (a :class:`pipeline.cephalometry.HardLandmarks` detected before on the same
    skull, landmarks and axis, e.g. the surgery basis's) replaces the detection; it
    cannot be combined with ``bony_landmarks``.
    """
    out: dict[str, np.ndarray] = {}
    if condylar_axis is not None:
        left = np.asarray(condylar_axis["left"], float)
        right = np.asarray(condylar_axis["right"], float)
        if left.shape != (3,) or right.shape != (3,) or np.linalg.norm(left - right) < 1.0:
            raise InputError(f"condylar_axis needs distinct 'left' and 'right' points (3 "
                             f"numbers each), got {dict(condylar_axis)!r}")
        out.update(condyle_l=left, condyle_r=right, condylar_mid=0.5 * (left + right))
    for k, v in (soft_landmarks or {}).items():
        out[str(k)] = np.asarray(v, float).reshape(3)
    given = {str(k): v for k, v in (bony_landmarks or {}).items()}
    unknown = set(given) - set(BONY_LANDMARKS)
    if unknown:
        raise InputError(f"bony landmarks {sorted(unknown)} unknown; expected among "
                         f"{list(BONY_LANDMARKS)}")
    if hard is not None and given:
        raise InputError("reference_points: cached hard landmarks cannot be combined with "
                         "given bony landmarks")
    if hard is None:
        hard = detect_hard_landmarks(skull_points, skull_triangles, base,
                                     soft_landmarks=soft_landmarks,
                                     condylar_axis=condylar_axis, given=given)
    out.update(hard.points)
    notes = [f"bony landmark {k!r} not detected: {why}" for k, why in hard.missing.items()
             if not k.startswith("porion")]
    return (out, notes, hard.frame) if with_frame else (out, notes)


def load_cut_presets() -> dict[str, list[dict]]:
    """The preset osteotomies of ``data/cuts.toml``: preset name -> list of cut specs."""
    text = resources.files("pipeline.surgery").joinpath("data/cuts.toml").read_text("utf-8")
    data = tomllib.loads(text)
    out = {}
    for pname, body in data.get("preset", {}).items():
        out[pname] = [dict(c) for c in body.get("cut", [])]
    return out


def preset_cuts(name: str, refs: Mapping[str, np.ndarray]) -> list[Cut]:
    """The cuts of a preset osteotomy placed on a head by its reference points."""
    presets = load_cut_presets()
    if name not in presets:
        raise InputError(f"unknown osteotomy preset {name!r}{suggest(name, list(presets))}; "
                         f"available: {sorted(presets)}")
    return [cut_from_spec(c["name"], c, refs) for c in presets[name]]


def segment_labels(labels, skull: SkullSegments, *, bone_labels: Mapping[int, int] | None = None
                   ) -> np.ndarray:
    """Segment id per voxel of a label volume (the cuts applied at voxel centres).

    Parameters
    ----------
    labels : pipeline.io.Volume
        Tissue labels (z, y, x).
    skull : SkullSegments
    bone_labels : mapping label -> base segment, optional
        Default {4: 0 (skull), 5: 1 (mandible)} (``sample_volumes.LABELS``).

    Returns
    -------
    (Z, Y, X) ndarray of int16
        Segment id (index into ``skull.names``), -1 outside bone.
    """
    bl = {4: 0, 5: 1} if bone_labels is None else dict(bone_labels)
    lab = np.asarray(labels.array)
    if lab.ndim != 3:
        raise InputError(f"labels must be a 3-D volume, got shape {lab.shape}")
    out = np.full(lab.shape, -1, np.int16)
    for label, base in bl.items():
        zyx = np.argwhere(lab == label)
        if len(zyx) == 0:
            continue
        world = labels.index_to_world(zyx[:, ::-1].astype(float))
        ids = skull.segment_of(world, np.full(len(zyx), int(base)))
        out[zyx[:, 0], zyx[:, 1], zyx[:, 2]] = ids
    return out
