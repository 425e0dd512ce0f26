"""The tissue model: skin-to-skull springs with CT-derived stiffness, surface tensors, rigid map.

Seed paper sec. 4.2-4.3. "The spring mesh is constructed by projecting the
facial surface triangulation onto the skull and connecting both surfaces
with main springs and strut springs": each face node is projected onto the
skull along its inward normal (its *anchor*); the main spring joins node and
anchor, strut springs join the node to its mesh neighbours' anchors. Each
spring's stiffness is the series integral over the tissues it crosses
(:mod:`._stiffness`, eq. 18-19).

Projection, in order of preference (``projection`` codes):

0. the inward normal ray hits the skull within ``max_depth_mm`` at an angle
   of incidence below ``grazing_deg``;
1. else the horizontal ray towards the cylinder axis of the range scan
   (the face's field data ``parametrisation.axis_xy_mm``) does;
2. else the nearest skull point, if it lies behind the node (not outside
   the skin's tangent plane) within ``max_depth_mm``;
3. else a grazing hit of ray 0 or 1;
4. (repair only) the anchor of a mesh neighbour, when every path of the
   node's own leaves the head.

A node with none of these has no skull behind it: an error naming the node
(``on_missing="error"``), or the node gets no springs (``"drop"``, counted)
and optionally joins the rigid region (``"rigid"``).

No spring may leave the head: a spring with more air (label air, or outside
the label volume) inside it than ``max_air_fraction * L``, or more air at its
skin end than ``air_tolerance_mm``, or that points out of the skin's
tangent plane, or that crosses the face surface, is flagged. A flagged main
spring is re-aimed (repaired) and dropped if still flagged; a flagged strut
is dropped. Re-aiming tries the nearest skull point, then the shortest of a
cone of rays about the inward normal (tilted by 20, 40 and 60 degrees, 8
azimuths each) whose spring stays in the head, then the nearest valid
neighbour's anchor. Counts are in :attr:`TissueModel.counts`.
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import GeometryError, InputError
from ..geometry import TriangleLocator, vertex_areas, vertex_normals
from ..io import Volume
from ..model import SoftTissue, Surface
from ._maps import (
    MAP_NAMES,
    UVCanvas,
    default_maps,
    map_values_at,
    maps_from_vtp,
    read_map_image,
)
from ._stiffness import (
    AIR,
    BONE,
    class_indicators,
    fill_air_fractions,
    fraction_lengths,
    sample_fractions,
    series_stiffness,
    template_run_lengths,
)
from ._surface import as_surface, vertex_neighbours
from ._table import TissueTable, default_tissue_table, load_tissue_table

__all__ = ["TissueModel", "build_tissue_model", "MAIN", "STRUT", "FLAG_AIR", "FLAG_REPAIRED",
           "FLAG_RIGID", "FLAG_TEMPLATE"]

MAIN, STRUT = 0, 1
#: Bits of :attr:`TissueModel.flags`.
FLAG_AIR = 1  # the spring was found leaving the head (more air than allowed)
FLAG_REPAIRED = 2  # re-aimed (nearest skull point or cone search) after FLAG_AIR
FLAG_RIGID = 4  # no soft tissue along the spring: stiffness is the cap
FLAG_TEMPLATE = 8  # stiffness from template thicknesses (no label volume)

# Largest total size of the cached class indicator volumes (float32), bytes.
_MAX_INDICATOR_BYTES = 512 * 2**20


@dataclasses.dataclass(kw_only=True)
class TissueModel(SoftTissue):
    """Springs, surface tensors and the rigid map of a face, as the tissue stage built them.

    A :class:`pipeline.model.SoftTissue` (``node``, ``point``, ``anchor``,
    ``point_uv``, ``segment``, ``k``, ``alpha``, ``beta``, ``boundary``: what the
    FEM and the model folder need) with how each spring was made.

    Spring arrays have one row per spring (S); vertex arrays one per face node
    (N); element arrays one per face triangle (T).

    Attributes
    ----------
    node : (S,) int
        Face node the spring is attached to.
    kind : (S,) int
        :data:`MAIN` (node to own anchor) or :data:`STRUT` (to a neighbour's anchor).
    point : (S, 3) float
        Attachment point (the node), LPS mm.
    anchor : (S, 3) float
        Far end on the skull, LPS mm.
    point_uv : (S, 2) float
        Attachment point in (u, v), mm (what :class:`pipeline.fem.Springs` takes).
    segment : (S,) int
        Bone segment of the anchor (skull point data ``segment``: 0 skull,
        1 mandible, later osteotomy segments); 0 when the skull has none.
    rest_length : (S,) float
        mm.
    k : (S,) float
        Stiffness, N/mm, finite and > 0.
    area : (S,) float
        Skin area the spring stands for, mm^2.
    composition : (S, C) float
        Length (mm) of each class of :attr:`classes` along the spring after
        air was given to the neighbouring tissue; these columns (all but
        the first) sum to the rest length. The first (air) column holds the
        raw air length that was so filled.
    flags : (S,) int
        Bits FLAG_AIR, FLAG_REPAIRED, FLAG_RIGID, FLAG_TEMPLATE.
    projection : (S,) int
        How the anchor was found (module docstring, codes 0-4).
    alpha, beta : (T,) float
        Membrane (N/mm) and plate (N mm) parameters per face element.
    boundary : (N,) bool
        Rigid (essential boundary condition) face nodes.
    node_area : (N,) float
        Skin area share per node, mm^2.
    counts : dict
        ``springs``, ``main``, ``strut``, ``flagged``, ``repaired``,
        ``dropped_main``, ``dropped_strut``, ``nodes_without_skull``, ``rigid``,
        ``projection_normal``/``_axis``/``_nearest``/``_grazing``.
    classes : tuple of str
    table : TissueTable
    parameters : dict
    """

    kind: np.ndarray
    rest_length: np.ndarray
    area: np.ndarray
    composition: np.ndarray
    flags: np.ndarray
    projection: np.ndarray
    node_area: np.ndarray
    counts: dict[str, int]
    classes: tuple[str, ...]
    table: TissueTable
    parameters: dict[str, Any]

    @property
    def n_springs(self) -> int:
        return int(len(self.k))

    @property
    def n_nodes(self) -> int:
        return int(len(self.boundary))

    def node_stiffness(self) -> np.ndarray:
        """(N,) summed stiffness of every spring at each node, N/mm (0 where none)."""
        return np.bincount(self.node, weights=self.k, minlength=self.n_nodes)

    def main_of_node(self) -> np.ndarray:
        """(N,) index of each node's main spring, -1 where it has none."""
        out = np.full(self.n_nodes, -1, np.int64)
        m = np.flatnonzero(self.kind == MAIN)
        out[self.node[m]] = m
        return out

    def node_values(self, values: np.ndarray, *, fill: float = np.nan) -> np.ndarray:
        """(N,) per-node value of a per-spring array, taken from the main spring."""
        idx = self.main_of_node()
        out = np.full(self.n_nodes, fill, dtype=float)
        out[idx >= 0] = np.asarray(values, float)[idx[idx >= 0]]
        return out

    def anchor_displacements(self, segment_displacement: Mapping[int, Any]) -> np.ndarray:
        """(S, 3) anchor displacements d_s from a displacement function per bone segment.

        Parameters
        ----------
        segment_displacement : mapping segment -> callable or (3,) array
            A callable maps (M, 3) anchor points (mm) to (M, 3) displacements
            (mm), e.g. a rigid motion of the mandible; a vector is a
            translation. Segments not given do not move.
        """
        d = np.zeros_like(self.anchor)
        for seg, move in segment_displacement.items():
            m = self.segment == int(seg)
            if not m.any():
                continue
            if callable(move):
                d[m] = np.asarray(move(self.anchor[m]), float).reshape(-1, 3)
            else:
                d[m] = np.asarray(move, float).reshape(3)
        return d


def _as_table(tissue_table: Any) -> TissueTable:
    if tissue_table is None:
        return default_tissue_table()
    if isinstance(tissue_table, TissueTable):
        return tissue_table
    if isinstance(tissue_table, (str, os.PathLike)):
        return load_tissue_table(tissue_table)
    raise InputError(f"tissue_table must be None, a TissueTable or a file path, got "
                     f"{type(tissue_table).__name__}")


def _check_labels(labels: Volume, ct: Volume | None, face_points: np.ndarray,
                  name: str = "labels") -> None:
    if not isinstance(labels, Volume):
        raise InputError(f"{name} must be a Volume, got {type(labels).__name__}")
    if labels.n_channels != 1:
        raise InputError(f"{name}: label volume must have one channel, got {labels.n_channels}")
    arr = labels.array
    if arr.dtype.kind == "f" and not np.array_equal(arr, np.round(arr)):
        raise InputError(f"{name}: label volume must hold integer labels, got fractional values")
    if ct is not None and not labels.same_grid(ct):
        raise InputError(
            f"{name} do not match the volume grid: labels {labels.shape} (z, y, x), spacing "
            f"{labels.spacing}, origin {labels.origin}; volume {ct.shape}, spacing {ct.spacing}, "
            f"origin {ct.origin}")
    ijk = labels.world_to_index(face_points)
    dims = np.array(labels.dims_xyz)
    inside = ((ijk >= -0.5) & (ijk <= dims - 0.5)).all(axis=1)
    if inside.mean() < 0.5:
        raise InputError(f"{name}: the label volume (bounds {labels.bounds().tolist()} mm) covers "
                         f"only {100 * inside.mean():.0f}% of the face nodes; labels and face "
                         "are not in the same frame")


def _outward_normals(face: Surface, skull_centroid: np.ndarray) -> np.ndarray:
    n = vertex_normals(face.points, face.triangles, rel_tol=1e-12)
    # The winding should give outward normals (acquisition: CCW in (u, v));
    # trust the majority of nodes against the skull's centroid either way.
    towards = np.einsum("ij,ij->i", n, skull_centroid[None, :] - face.points)
    if np.count_nonzero(towards > 0) > 0.5 * len(n):
        n = -n
    return n


def _segments_of(skull: Surface, tri: np.ndarray, anchor: np.ndarray) -> np.ndarray:
    seg = skull.point_data.get("segment")
    if seg is None:
        return np.zeros(len(tri), np.int64)
    seg = np.asarray(seg).reshape(-1).astype(np.int64)
    verts = skull.triangles[tri]  # (S, 3)
    d = np.linalg.norm(skull.points[verts] - anchor[:, None, :], axis=2)
    return seg[verts[np.arange(len(tri)), np.argmin(d, axis=1)]]


def _project(points, inward, loc: TriangleLocator, axis_xy, max_depth, cos_graze):
    n = len(points)
    anchor = np.zeros((n, 3))
    tri = np.full(n, -1, np.int64)
    method = np.full(n, -1, np.int64)
    graze_t = np.full(n, np.inf)
    graze_tri = np.full(n, -1, np.int64)
    graze_dir = np.zeros((n, 3))

    def try_rays(sel, dirs, code):
        t, tr = loc.intersect(points[sel], dirs, max_depth)
        hit = np.isfinite(t)
        cos = np.zeros(len(sel))
        cos[hit] = np.abs(np.einsum("ij,ij->i", dirs[hit], loc.normals[tr[hit]]))
        good = hit & (cos >= cos_graze)
        idx = sel[good]
        anchor[idx] = points[idx] + t[good, None] * dirs[good]
        tri[idx], method[idx] = tr[good], code
        g = hit & ~good & ~np.isfinite(graze_t[sel])
        gi = sel[g]
        graze_t[gi], graze_tri[gi], graze_dir[gi] = t[g], tr[g], dirs[g]

    try_rays(np.arange(n), inward, 0)
    if axis_xy is not None:
        sel = np.flatnonzero(method < 0)
        if len(sel):
            d = np.zeros((len(sel), 3))
            d[:, :2] = np.asarray(axis_xy, float)[None, :] - points[sel, :2]
            ln = np.linalg.norm(d, axis=1)
            ok = ln > 1e-6
            d[ok] /= ln[ok, None]
            if ok.any():
                try_rays(sel[ok], d[ok], 1)
    sel = np.flatnonzero(method < 0)
    if len(sel):
        cp, ct, _, cd = loc.closest(points[sel])
        behind = np.einsum("ij,ij->i", cp - points[sel], inward[sel]) >= -1e-6
        good = (cd <= max_depth) & behind
        idx = sel[good]
        anchor[idx], tri[idx], method[idx] = cp[good], ct[good], 2
    sel = np.flatnonzero((method < 0) & np.isfinite(graze_t))
    anchor[sel] = points[sel] + graze_t[sel, None] * graze_dir[sel]
    tri[sel], method[sel] = graze_tri[sel], 3
    return anchor, tri, method


class _SpringCheck:
    """Tissue composition of candidate springs and the leave-the-head test."""

    def __init__(self, labels, table, step, max_air_fraction, air_tol, face_loc, max_depth,
                 order=1):
        self.labels, self.table, self.step, self.order = labels, table, step, order
        self.class_volume = None
        self.skin = table.classes.index("skin")
        self.bone_pv = max(labels.spacing) if labels is not None else 0.0
        self.indicators = None
        if labels is not None and order == 1:
            arr = labels.array[..., 0] if labels.array.ndim == 4 else labels.array
            self.class_volume = table.label_lookup(arr, source="labels volume").astype(np.int8)
            # the stage samples the same labels several times: keep the class indicator
            # volumes unless they would be large (then they are rebuilt per call)
            self.indicators = class_indicators(self.class_volume, max_bytes=_MAX_INDICATOR_BYTES)
        self.max_air_fraction, self.air_tol = max_air_fraction, air_tol
        self.face_loc, self.max_depth = face_loc, max_depth

    def compose(self, starts, ends):
        """(S, C) run lengths (air filled, air column 0), raw air (S,), leading air (S,)."""
        c = len(self.table.classes)
        length = np.linalg.norm(ends - starts, axis=1)
        zero = np.zeros(len(length))
        if self.labels is None:
            return template_run_lengths(length, self.table), zero, zero
        spring, piece, frac = sample_fractions(self.labels, self.table, starts, ends,
                                               step=self.step, order=self.order,
                                               class_volume=self.class_volume,
                                               indicators=self.indicators)
        air_f = frac[:, AIR]
        w = piece[spring]
        raw_air = np.bincount(spring, weights=w * air_f, minlength=len(length))
        # leading air: the samples from the node up to the first one free of air
        # (the partial-volume ramp at the skin)
        tissue_like = air_f < (0.5 if self.order == 0 else 0.01)
        first = np.r_[0, np.flatnonzero(spring[1:] != spring[:-1]) + 1] if len(spring) else \
            np.zeros(0, np.int64)
        seg_id = np.repeat(np.arange(len(first)), np.diff(np.r_[first, len(spring)]))
        cum = np.cumsum(tissue_like)
        base = np.r_[0, cum][first][seg_id]
        before = (cum - base) == 0
        lead = np.bincount(spring, weights=w * air_f * before, minlength=len(length))
        filled = fill_air_fractions(spring, frac)
        # a spring with no labelled tissue at all (short, where the face surface lies
        # outside the labels) is taken as skin: its air is the skin's partial volume
        left = filled[:, AIR] > 0
        filled[left, self.skin] += filled[left, AIR]
        filled[left, AIR] = 0.0
        if self.order == 1:
            # The interpolated bone indicator ramps up over the voxel before the
            # anchor: that is the partial volume of the bone surface the spring
            # ends on, not bone along the spring; give it to the tissue there.
            n = np.bincount(spring, minlength=len(length))
            first_of = np.r_[0, np.cumsum(n)[:-1]]
            k = np.arange(len(spring)) - first_of[spring]
            to_end = (n[spring] - k - 0.5) * piece[spring]
            near = to_end < self.bone_pv
            soft = 1.0 - filled[:, BONE]
            move = near & (soft > 1e-9) & (filled[:, BONE] > 0)
            filled[move] /= soft[move, None]
            filled[move, BONE] = 0.0
        lengths = fraction_lengths(spring, piece, filled)
        lengths[:, AIR] = 0.0
        return lengths[:, :c], raw_air, lead

    def leaves_head(self, starts, ends, inward, raw_air, lead):
        """(S,) bool: the spring leaves the head (module docstring)."""
        d = ends - starts
        length = np.linalg.norm(d, axis=1)
        inner = raw_air - lead
        out = (lead > self.air_tol) | (inner > self.max_air_fraction * length)
        # pointing out of the skin's tangent plane: it leaves the head at once
        out |= np.einsum("ij,ij->i", d, inward) < -1e-6 * np.maximum(length, 1.0)
        out |= length > self.max_depth
        # crossing the face surface itself on the way to the skull
        out |= _crosses_face(self.face_loc, starts, ends)
        return out

    def check(self, starts, ends, inward):
        comp, raw_air, lead = self.compose(starts, ends)
        return comp, raw_air, self.leaves_head(starts, ends, inward, raw_air, lead)


def _crosses_face(face_loc: TriangleLocator, starts: np.ndarray, ends: np.ndarray) -> np.ndarray:
    """(S,) bool: the spring from ``starts`` (face nodes) to ``ends`` crosses the face mesh.

    A hit counts from 1e-3 mm past the node (its own triangles meet the spring
    only at the node) to 1e-3 mm before the anchor; springs shorter than
    1e-3 mm never cross.
    """
    d = ends - starts
    length = np.linalg.norm(d, axis=1)
    out = np.zeros(len(length), bool)
    ok = length > 1e-3
    if ok.any():
        u = d[ok] / length[ok, None]
        # the first hit t2 (from the shifted start) before length - 2e-3, as in
        # _reference_crosses_face
        cross = face_loc.any_hit(starts[ok] + 1e-3 * u, u, length[ok] - 2e-3)
        out[np.flatnonzero(ok)[cross]] = True
    return out


def _reference_crosses_face(face_loc: TriangleLocator, starts: np.ndarray, ends: np.ndarray
                            ) -> np.ndarray:
    """:func:`_crosses_face` by the previous search
    (:meth:`pipeline.geometry.TriangleLocator.reference_intersect`)."""
    d = ends - starts
    length = np.linalg.norm(d, axis=1)
    out = np.zeros(len(length), bool)
    ok = length > 1e-3
    if ok.any():
        u = d[ok] / length[ok, None]
        t2, _ = face_loc.reference_intersect(starts[ok] + 1e-3 * u, u, length[ok])
        hit = np.isfinite(t2) & (t2 < length[ok] - 2e-3)
        out[np.flatnonzero(ok)[hit]] = True
    return out


def _cone_directions(inward: np.ndarray, tilts_deg=(20.0, 40.0, 60.0), n_azimuth: int = 8):
    """(R, K, 3) unit directions tilted from each inward normal by each tilt, all azimuths."""
    ref = np.where(np.abs(inward[:, :1]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
    e1 = np.cross(inward, ref)
    e1 /= np.linalg.norm(e1, axis=1, keepdims=True)
    e2 = np.cross(inward, e1)
    dirs = []
    for tilt in np.radians(tilts_deg):
        for az in 2 * np.pi * np.arange(n_azimuth) / n_azimuth:
            dirs.append(np.cos(tilt) * inward
                        + np.sin(tilt) * (np.cos(az) * e1 + np.sin(az) * e2))
    return np.stack(dirs, axis=1)


def _repair(p, inward, loc, chk: _SpringCheck):
    """Re-aim flagged main springs: the nearest skull point, else the shortest of a cone of
    rays about the inward normal (tilts 20, 40, 60 degrees) that stays in the head."""
    cp, ct, _, cd = loc.closest(p)
    comp, air, bad = chk.check(p, cp, inward)
    ok = ~bad
    todo = np.flatnonzero(~ok)
    if len(todo):
        dirs = _cone_directions(inward[todo])
        kk = dirs.shape[1]
        o = np.repeat(p[todo], kk, axis=0)
        dd = dirs.reshape(-1, 3)
        t, tri = loc.intersect(o, dd, chk.max_depth)
        hit = np.isfinite(t)
        ends = o + np.where(hit, t, 0.0)[:, None] * dd
        inw = np.repeat(inward[todo], kk, axis=0)
        c3, a3, bad3 = chk.check(o, ends, inw)
        good = hit & ~bad3
        score = np.where(good, t, np.inf).reshape(len(todo), kk)
        best = np.argmin(score, axis=1)
        found = np.isfinite(score[np.arange(len(todo)), best])
        sel = np.arange(len(todo)) * kk + best
        for dst, src in ((cp, ends), (comp, c3), (air, a3)):
            dst[todo[found]] = src[sel[found]]
        ct[todo[found]] = tri[sel[found]]
        ok[todo[found]] = True
    return cp, ct, comp, air, ok


def build_tissue_model(
    face: Any,
    skull: Any,
    labels: Volume | None = None,
    *,
    tissue_table: TissueTable | str | os.PathLike | None = None,
    maps: Mapping[str, Any] | None = None,
    canvas: UVCanvas | None = None,
    ct: Volume | None = None,
    struts: bool = True,
    strut_fraction: float = 0.25,
    max_depth_mm: float = 60.0,
    grazing_deg: float = 75.0,
    max_air_fraction: float = 0.05,
    air_tolerance_mm: float | None = None,
    step_mm: float | None = None,
    sampling: str = "linear",
    min_compliance_mm: float | None = None,
    on_missing: str = "error",
    axis_xy: tuple[float, float] | None = None,
) -> TissueModel:
    """Build springs, stiffness, surface tensors and the rigid map of a face.

    Parameters
    ----------
    face : surface
        The face mesh (``face.vtp``): (N, 3) points (LPS mm), (T, 3)
        triangles, point data ``u``, ``v`` (mm). vtkPolyData, a dict of
        arrays or a mesh object (see :func:`as_surface`).
    skull : surface
        Skull (and mandible) mesh; point data ``segment`` (int) optional.
    labels : Volume, optional
        Tissue label volume on the CT grid. None: template stiffness from the
        table's default thicknesses (a template skull, no CT).
    tissue_table : TissueTable or path, optional
        Moduli and label classes; defaults :func:`default_tissue_table`.
    maps : mapping, optional
        ``alpha``, ``beta``, ``boundary``: each a painted image path
        (PNG/TIFF, see :mod:`._maps`), a ``.vtp`` path with per-vertex arrays,
        or an array ((T,) per element or (N,) per vertex for alpha and beta,
        (N,) bool for boundary). Key ``vtp``: one ``.vtp`` holding any of
        them. Missing maps take the anatomical defaults (:func:`default_maps`).
    canvas : UVCanvas, optional
        Size and (u, v) extent of painted images; default: the face's (u, v)
        bounding box, any image size.
    ct : Volume, optional
        The CT the labels were segmented from; only used to check that the
        label grid matches it.
    struts : bool
        Add strut springs (node to each neighbour's anchor).
    strut_fraction : float
        Share of a node's area given to its struts together (0..1); the main
        spring keeps the full area (so it alone is the column's series
        stiffness), each strut gets ``strut_fraction * A / n_struts``.
    max_depth_mm : float
        Longest accepted spring, mm.
    grazing_deg : float
        A ray hitting the skull at a larger angle of incidence is grazing.
    max_air_fraction, air_tolerance_mm : float
        A spring leaves the head when the air inside it (past the first
        air-free sample) exceeds ``max_air_fraction * L``, or the air at its
        skin end (the partial-volume ramp and any label/surface mismatch)
        exceeds ``air_tolerance_mm``. Default tolerance: 1.5 times the
        largest voxel spacing (half a voxel of ramp plus one voxel of
        disagreement between the face surface and the labels).
    step_mm : float, optional
        Sampling step along springs; default and maximum: half the smallest
        voxel spacing.
    sampling : {"linear", "nearest"}
        Class fractions at the samples by trilinear interpolation of the class
        indicators (partial volume) or the nearest label (:mod:`._stiffness`).
    min_compliance_mm : float, optional
        Stiffness cap of springs through bone only (:func:`series_stiffness`):
        the compliance of this length of the stiffest soft tissue. Default:
        half the sampling step (the resolution of the label volume), 0.1 mm
        for the template stiffness.
    on_missing : {"error", "drop", "rigid"}
        What to do with a face node with no skull behind it: raise
        :class:`GeometryError` naming it, give it no springs, or give it no
        springs and add it to the rigid region (e.g. the neck below the jaw
        when the face sector reaches down to it); with "rigid" a node whose
        main spring had to be dropped is held rigid as well.
    axis_xy : (2,) float, optional
        Cylinder axis (x, y) for the fallback projection; default from the
        face's field data ``parametrisation.axis_xy_mm``.

    Returns
    -------
    TissueModel

    Raises
    ------
    InputError
        Bad parameters, tables, maps or label volumes (named in the message).
    GeometryError
        A face node with no skull behind it (``on_missing="error"``), named by
        index and position.
    """
    face_s = as_surface(face, "face")
    skull_s = as_surface(skull, "skull")
    uv = face_s.require_uv()
    table = _as_table(tissue_table)
    if on_missing not in ("error", "drop", "rigid"):
        raise InputError(f"on_missing must be 'error', 'drop' or 'rigid', got {on_missing!r}")
    for pname, val, lo, hi in (("strut_fraction", strut_fraction, 0.0, 1.0),
                               ("max_air_fraction", max_air_fraction, 0.0, 1.0),
                               ("grazing_deg", grazing_deg, 0.0, 90.0)):
        if not (np.isfinite(val) and lo <= val <= hi):
            raise InputError(f"{pname} must be in [{lo}, {hi}], got {val!r}")
    if not (np.isfinite(max_depth_mm) and max_depth_mm > 0):
        raise InputError(f"max_depth_mm must be > 0, got {max_depth_mm!r}")
    if sampling not in ("linear", "nearest"):
        raise InputError(f"sampling must be 'linear' or 'nearest', got {sampling!r}")
    sampling_order = 1 if sampling == "linear" else 0
    if labels is not None:
        _check_labels(labels, ct, face_s.points)
        half = 0.5 * min(labels.spacing)
        step = half if step_mm is None else float(step_mm)
        if not 0 < step <= half + 1e-12:
            raise InputError(f"step_mm must be in (0, {half:g}] (half the smallest voxel "
                             f"spacing), got {step_mm!r}")
        air_tol = (1.5 * max(labels.spacing) if air_tolerance_mm is None
                   else float(air_tolerance_mm))
    else:
        step, air_tol = float("nan"), 0.0 if air_tolerance_mm is None else float(air_tolerance_mm)
    if axis_xy is None:
        par = face_s.field_data.get("parametrisation")
        if isinstance(par, Mapping) and par.get("axis_xy_mm") is not None:
            axis_xy = tuple(np.asarray(par["axis_xy_mm"], float).reshape(2))

    pts = face_s.points
    n = len(pts)
    loc = TriangleLocator(skull_s.points, skull_s.triangles)
    outward = _outward_normals(face_s, skull_s.points.mean(axis=0))
    inward = -outward
    anchor, atri, method = _project(pts, inward, loc, axis_xy, max_depth_mm,
                                    np.cos(np.radians(grazing_deg)))
    # only nodes that belong to a triangle need springs
    used = np.zeros(n, bool)
    used[face_s.triangles.ravel()] = True
    missing = used & (method < 0)
    if missing.any() and on_missing == "error":
        i = int(np.flatnonzero(missing)[0])
        raise GeometryError(
            f"face node {i} at ({', '.join(f'{x:.1f}' for x in pts[i])}) mm has no skull behind "
            f"it within {max_depth_mm:g} mm ({int(missing.sum())} such node(s)); check that face "
            "and skull are in the same frame, or pass on_missing='drop'")
    has = used & (method >= 0)

    # -- main springs, with the leave-the-head check and repair ------------------
    mi = np.flatnonzero(has)
    m_anchor, m_tri, m_method = anchor[mi], atri[mi], method[mi]
    m_flags = np.zeros(len(mi), np.int64)
    chk = _SpringCheck(labels, table, step, max_air_fraction, air_tol,
                       TriangleLocator(pts, face_s.triangles), max_depth_mm, order=sampling_order)
    comp, air, bad = chk.check(pts[mi], m_anchor, inward[mi])
    n_flagged = int(bad.sum())
    n_repaired = 0
    keep = np.ones(len(mi), bool)
    if bad.any():
        b = np.flatnonzero(bad)
        m_flags[b] |= FLAG_AIR
        cp, ct_, c2, a2, ok2 = _repair(pts[mi[b]], inward[mi[b]], loc, chk)
        fixed = b[ok2]
        m_anchor[fixed], m_tri[fixed], m_method[fixed] = cp[ok2], ct_[ok2], 2
        comp[fixed], air[fixed] = c2[ok2], a2[ok2]
        m_flags[fixed] |= FLAG_REPAIRED
        left = b[~ok2]
        if len(left):
            # last resort: the shortest valid path to a neighbour's anchor
            ei, ej = vertex_neighbours(n, face_s.triangles)
            pos = np.full(n, -1, np.int64)
            pos[mi] = np.arange(len(mi))
            good = np.zeros(len(mi), bool)
            good[~bad] = True
            good[fixed] = True
            want = np.zeros(n, bool)
            want[mi[left]] = True
            sel = want[ei] & (pos[ej] >= 0)
            sel[sel] &= good[pos[ej[sel]]]
            ci, cj = ei[sel], ej[sel]
            if len(ci):
                c3, a3, bad3 = chk.check(pts[ci], m_anchor[pos[cj]], inward[ci])
                ln = np.where(bad3, np.inf, np.linalg.norm(m_anchor[pos[cj]] - pts[ci], axis=1))
                order = np.lexsort((ln, ci))
                ci, cj, ln, c3, a3 = ci[order], cj[order], ln[order], c3[order], a3[order]
                first = np.r_[True, ci[1:] != ci[:-1]] & np.isfinite(ln)
                for i_, j_, cc, aa in zip(ci[first], cj[first], c3[first], a3[first], strict=True):
                    r = pos[i_]
                    m_anchor[r], m_tri[r], m_method[r] = m_anchor[pos[j_]], m_tri[pos[j_]], 4
                    comp[r], air[r] = cc, aa
                    m_flags[r] |= FLAG_REPAIRED
                    ok2[np.flatnonzero(b == r)] = True
        fixed = b[ok2]
        n_repaired = int(len(fixed))
        keep[b[~ok2]] = False
    n_dropped_main = int((~keep).sum())
    mi, m_anchor, m_tri, m_method = mi[keep], m_anchor[keep], m_tri[keep], m_method[keep]
    m_flags, comp, air = m_flags[keep], comp[keep], air[keep]
    m_seg = _segments_of(skull_s, m_tri, m_anchor)

    node_area = vertex_areas(pts, face_s.triangles)
    own = np.full(n, -1, np.int64)
    own[mi] = np.arange(len(mi))

    # -- strut springs -----------------------------------------------------------
    s_node = np.zeros(0, np.int64)
    s_from = np.zeros(0, np.int64)
    n_dropped_strut = 0
    n_strut_flagged = 0
    if struts and strut_fraction > 0 and len(mi):
        ei, ej = vertex_neighbours(n, face_s.triangles)
        ok = (own[ei] >= 0) & (own[ej] >= 0)
        ei, ej = ei[ok], ej[ok]
        s_anchor = m_anchor[own[ej]]
        s_comp, s_air, sbad = chk.check(pts[ei], s_anchor, inward[ei])
        n_strut_flagged = int(sbad.sum())
        n_dropped_strut = n_strut_flagged
        s_node, s_from = ei[~sbad], ej[~sbad]
        s_comp, s_air = s_comp[~sbad], s_air[~sbad]
    else:
        s_comp, s_air = np.zeros((0, len(table.classes))), np.zeros(0)

    # -- assemble spring arrays and stiffness ---------------------------------------
    n_struts_of = np.bincount(s_node, minlength=n)
    node = np.concatenate([mi, s_node])
    kind = np.concatenate([np.full(len(mi), MAIN), np.full(len(s_node), STRUT)]).astype(np.int64)
    anchor_all = np.concatenate([m_anchor, m_anchor[own[s_from]]]) if len(s_from) else m_anchor
    seg = np.concatenate([m_seg, m_seg[own[s_from]]]) if len(s_from) else m_seg
    projection = np.concatenate([m_method, m_method[own[s_from]]]) if len(s_from) else m_method
    flags = np.concatenate([m_flags, np.zeros(len(s_node), np.int64)])
    composition = np.concatenate([comp, s_comp])
    air_all = np.concatenate([air, s_air])
    area = np.concatenate([node_area[mi],
                           strut_fraction * node_area[s_node] / np.maximum(n_struts_of[s_node], 1)])
    if (area <= 0).any():
        i = int(node[np.flatnonzero(area <= 0)[0]])
        raise GeometryError(f"face node {i} has zero skin area (degenerate triangles around it)")
    if min_compliance_mm is None:
        min_compliance_mm = 0.5 * step if labels is not None else 0.1
    k, _compliance, rigid = series_stiffness(composition, table.moduli_n_per_mm2(), area,
                                             min_compliance_mm=min_compliance_mm)
    flags[rigid] |= FLAG_RIGID
    if labels is None:
        flags |= FLAG_TEMPLATE
    composition[:, AIR] = air_all
    rest = np.linalg.norm(anchor_all - pts[node], axis=1)

    # -- maps ----------------------------------------------------------------------
    alpha, beta, boundary, map_info = _resolve_maps(face_s, uv, table, maps, canvas)
    if on_missing == "rigid":
        # nodes left without any spring: no skull behind them, or every path left the head
        springless = used & (own < 0)
        boundary = boundary | springless

    counts = {
        "springs": int(len(k)), "main": int(len(mi)), "strut": int(len(s_node)),
        "flagged": n_flagged + n_strut_flagged, "flagged_main": n_flagged,
        "repaired": n_repaired, "dropped_main": n_dropped_main,
        "dropped_strut": n_dropped_strut, "nodes_without_skull": int(missing.sum()),
        "rigid": int(rigid.sum()),
        "projection_normal": int((m_method == 0).sum()),
        "projection_axis": int((m_method == 1).sum()),
        "projection_nearest": int((m_method == 2).sum()),
        "projection_grazing": int((m_method == 3).sum()),
        "projection_neighbour": int((m_method == 4).sum()),
    }
    params = {
        "struts": bool(struts), "strut_fraction": float(strut_fraction),
        "max_depth_mm": float(max_depth_mm), "grazing_deg": float(grazing_deg),
        "max_air_fraction": float(max_air_fraction), "air_tolerance_mm": float(air_tol),
        "step_mm": None if labels is None else float(step), "sampling": sampling,
        "min_compliance_mm": float(min_compliance_mm), "on_missing": on_missing,
        "axis_xy_mm": None if axis_xy is None else [float(x) for x in axis_xy],
        "stiffness_source": "labels" if labels is not None else "template thicknesses",
        "maps": map_info,
        "units": {"k": "N/mm", "alpha": "N/mm", "beta": "N mm", "length": "mm",
                  "area": "mm^2", "moduli": "kPa"},
    }
    return TissueModel(
        node=node, kind=kind, point=pts[node].copy(), anchor=anchor_all, point_uv=uv[node].copy(),
        segment=seg.astype(np.int64), rest_length=rest, k=k, area=area, composition=composition,
        flags=flags, projection=projection.astype(np.int64), alpha=alpha, beta=beta,
        boundary=boundary, node_area=node_area, counts=counts, classes=table.classes,
        table=table, parameters=params,
    )


def _resolve_maps(face: Surface, uv: np.ndarray, table: TissueTable,
                  maps: Mapping[str, Any] | None, canvas: UVCanvas | None):
    tris = face.triangles
    n, t = len(uv), len(tris)
    d = default_maps(face, uv, table)
    out = {"alpha": d["alpha"], "beta": d["beta"], "boundary": d["boundary"]}
    info: dict[str, Any] = {k: "default" for k in MAP_NAMES}
    info["guessed_landmarks"] = d["guessed_landmarks"]
    maps = dict(maps or {})
    unknown = set(maps) - set(MAP_NAMES) - {"vtp"}
    if unknown:
        raise InputError(f"maps: unknown key(s) {sorted(unknown)}; expected {MAP_NAMES + ('vtp',)}")
    canvas = canvas or UVCanvas.for_uv(uv)
    centroids = uv[tris].mean(axis=1)

    def from_vtp(path, only=None):
        got = maps_from_vtp(path, face)
        for key in ("alpha", "beta"):
            if only not in (None, key):
                continue
            if key in got:
                out[key], info[key] = got[key], str(path)
            elif key + "_vertex" in got:
                out[key] = got[key + "_vertex"][tris].mean(axis=1)
                info[key] = str(path)
        if only in (None, "boundary") and "boundary" in got:
            out["boundary"], info["boundary"] = got["boundary"], str(path)

    if "vtp" in maps and maps["vtp"] is not None:
        from_vtp(maps["vtp"])
    for key in MAP_NAMES:
        val = maps.get(key)
        if val is None:
            continue
        if isinstance(val, (str, os.PathLike)):
            p = Path(val)
            if p.suffix.lower() == ".vtp":
                from_vtp(p, key)
                continue
            img = read_map_image(p, key, canvas=canvas)
            if key == "boundary":
                out[key] = map_values_at(img, uv, canvas) > 0.5
            else:
                out[key] = map_values_at(img, centroids, canvas)
            info[key] = str(p)
            continue
        arr = np.asarray(val)
        if key == "boundary":
            if arr.shape != (n,):
                raise InputError(f"maps['boundary'] must have shape ({n},) (per vertex), got "
                                 f"{arr.shape}")
            out[key] = arr.astype(bool)
        else:
            arr = arr.astype(float)
            if arr.shape == (t,):
                out[key] = arr
            elif arr.shape == (n,):
                out[key] = arr[tris].mean(axis=1)
            else:
                raise InputError(f"maps[{key!r}] must have shape ({t},) per element or ({n},) "
                                 f"per vertex, got {arr.shape}")
            if not np.isfinite(out[key]).all() or (out[key] < 0).any():
                raise InputError(f"maps[{key!r}] must be finite and >= 0")
        info[key] = "array"
    return (np.asarray(out["alpha"], float), np.asarray(out["beta"], float),
            np.asarray(out["boundary"], bool), info)
