"""Slice regularisation: resample an unevenly spaced stack of slices onto a regular grid.

A DICOM series with a missing slice, or one whose slices sit at uneven
positions along the slice normal, is read only when the caller asks for
it (``read_volume(..., regularize=True)``, ``--regularize-slices``), in
the spirit of 3D Slicer's acquisition-geometry regularisation: the
slices are resampled onto a grid of the series' median step by linear
interpolation along the slice normal, and what was done is recorded in
``Volume.metadata["regularized"]`` so that later stages (and the output
files that carry the metadata) can see which slabs were interpolated.

Positions along the slice normal ``n`` are ``p = x · n`` in mm for a world
(LPS) point ``x`` on the slice, as DICOM's ImagePositionPatient gives them.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from ..errors import InputError
from ._volume import Volume

METHOD = "linear along the slice normal"

#: Default widest gap (mm) bridged by interpolation is ``max(MIN_GAP_MM, MIN_GAP_STEPS * step)``.
MIN_GAP_MM = 5.0
MIN_GAP_STEPS = 3


def default_max_gap(step: float) -> float:
    """Widest gap between two measured slices that regularisation bridges, mm.

    ``max(5 mm, 3 * step)``. Facial structures that the model needs are only
    5-10 mm tall along the body axis (the nasal tip and columella, each lip's
    vermilion, the stomion): a slab wider than 5 mm rebuilt by interpolation
    can lose the nose tip or fuse the lips. On a coarse series (step above
    5/3 mm) one missing slice already leaves a 2-step gap wider than 5 mm, so
    up to two consecutive missing slices (a 3-step gap) are bridged whatever
    the step; the series' own resolution is then the limit, not the gap.
    """
    return max(MIN_GAP_MM, MIN_GAP_STEPS * float(step))


@dataclasses.dataclass(frozen=True)
class SliceGrid:
    """Where the regular slices lie and how each is made from the measured ones.

    ``positions`` (M,) grid positions along the normal, mm; ``below`` (M,)
    index of the measured slice at or below each grid slice; ``weight`` (M,)
    linear weight of slice ``below + 1``; ``copied`` (M,) bool, True where a
    grid slice coincides (within ``tol``) with a measured slice, taken as is.
    """

    positions: np.ndarray
    below: np.ndarray
    weight: np.ndarray
    copied: np.ndarray


def regular_grid(positions: np.ndarray, step: float, tol: float) -> SliceGrid:
    """The regular grid of spacing ``step`` that keeps the most measured slices as they are.

    Parameters
    ----------
    positions : (N,) ndarray
        Sorted, distinct slice positions along the normal, mm.
    step : float
        Grid spacing, mm (the series' median step).
    tol : float
        A measured slice within ``tol`` mm of a grid position is that grid slice.

    The grid is anchored on the measured slice that puts the most slices on
    grid points (the first such slice on ties) and covers the measured span
    ``[positions[0], positions[-1]]`` without extrapolating: an end slab
    thinner than one step beyond the last grid point is left out.
    """
    p = np.asarray(positions, float)
    rel = (p[None, :] - p[:, None]) / step  # rel[a, i]: slice i seen from anchor a, steps
    on_grid = np.abs(rel - np.round(rel)) * step <= tol
    anchor = p[int(np.argmax(on_grid.sum(axis=1)))]
    k_lo = math.ceil((p[0] - anchor - tol) / step)
    k_hi = math.floor((p[-1] - anchor + tol) / step)
    grid = anchor + step * np.arange(k_lo, k_hi + 1)
    below = np.clip(np.searchsorted(p, grid, side="right") - 1, 0, p.size - 2)
    lo, hi = p[below], p[below + 1]
    weight = np.clip((grid - lo) / (hi - lo), 0.0, 1.0)
    at_hi = np.abs(grid - hi) <= tol
    weight[at_hi] = 1.0
    at_lo = np.abs(grid - lo) <= tol
    weight[at_lo] = 0.0
    return SliceGrid(grid, below, weight, at_lo | at_hi)


def resample_slices(stack: np.ndarray, grid: SliceGrid) -> np.ndarray:
    """Linear interpolation of ``stack`` (N, Y, X[, C]) onto ``grid``: (M, Y, X[, C]) float32.

    Slice ``m`` is ``(1 - w) * stack[b] + w * stack[b + 1]`` with ``b =
    grid.below[m]``, ``w = grid.weight[m]``, computed in the precision of
    ``stack`` and stored as float32 (which holds every integer and half
    integer up to 2**23 exactly, so rounding HU afterwards is unaffected);
    a copied slice is taken exactly.
    """
    out = np.empty((grid.positions.size, *stack.shape[1:]), dtype=np.float32)
    for m, (b, w) in enumerate(zip(grid.below, grid.weight, strict=True)):
        if grid.copied[m]:
            out[m] = stack[b + 1] if w == 1.0 else stack[b]
        else:
            out[m] = (1.0 - w) * stack[b] + w * stack[b + 1]
    return out


def regularization_record(
    positions: np.ndarray, grid: SliceGrid, step: float, normal: np.ndarray, max_gap: float,
    *, tol: float, rounding: str,
) -> dict:
    """The JSON-serialisable ``metadata["regularized"]`` entry (no patient data).

    ``gaps`` lists every pair of consecutive measured slices whose spacing
    differs from ``step`` or that brackets interpolated grid slices, with
    ``after_position_mm`` (the lower slice), ``gap_mm`` and
    ``missing_slices`` (grid slices inside the pair that no measured slice
    provides, hence interpolated). ``grid_span_mm`` is the first and last grid
    position: an end slab thinner than a step outside it was left out.
    """
    p = np.asarray(positions, float)
    interpolated = ~grid.copied
    gaps = []
    for i, g in enumerate(np.diff(p)):
        n_missing = int(np.count_nonzero(interpolated & (grid.below == i)))
        if n_missing or abs(g - step) > tol:
            gaps.append({"after_position_mm": _mm(p[i]), "gap_mm": _mm(g),
                         "missing_slices": n_missing})
    return {
        "method": METHOD,
        "step_mm": _mm(step),
        "slice_normal": [round(float(v), 9) for v in normal],
        "original_positions_mm": [_mm(v) for v in p],
        "interpolated_positions_mm": [_mm(v) for v in grid.positions[interpolated]],
        "grid_span_mm": [_mm(grid.positions[0]), _mm(grid.positions[-1])],
        "gaps": gaps,
        "max_gap_mm": _mm(max_gap),
        "rounding": rounding,
    }


def reframe_record(record: dict, origin: np.ndarray, old_normal: np.ndarray,
                   new_normal: np.ndarray) -> dict:
    """``record`` re-expressed after the volume's direction was overridden.

    The grid index along the slices is unchanged, so a position ``p`` along
    the old normal becomes ``p + origin · (new_normal - old_normal)``.
    """
    shift = float(np.dot(origin, np.asarray(new_normal) - np.asarray(old_normal)))
    out = dict(record)
    out["slice_normal"] = [round(float(v), 9) for v in new_normal]
    for key in ("original_positions_mm", "interpolated_positions_mm", "grid_span_mm"):
        out[key] = [_mm(v + shift) for v in record[key]]
    out["gaps"] = [dict(g, after_position_mm=_mm(g["after_position_mm"] + shift))
                   for g in record["gaps"]]
    return out


def regularized_gaps(volume: Volume) -> list[tuple[float, float]]:
    """World z intervals (LPS, mm, z towards S) of the slabs rebuilt by interpolation.

    Parameters
    ----------
    volume : Volume
        A volume read with ``regularize=True`` (and possibly re-indexed
        since, e.g. brought onto an LPS grid: the intervals are in world
        coordinates and follow the voxels).

    Returns
    -------
    list of (z_lo_mm, z_hi_mm)
        One interval per pair of consecutive measured slices between which
        at least one slice was interpolated, sorted by ``z_lo_mm``, not
        merged: the open slab between the two measured slices, intersected
        with the volume's box, projected onto world z (for oblique slices
        the slab's full z extent). Empty when nothing was interpolated.

    Rule for the stages that use it: the reader cannot know where the face
    is, so a stage that builds the face (the acquisition) refuses the volume
    when an interval overlaps the face's z range, i.e. ``z_lo < face_z_max``
    and ``z_hi > face_z_min``; an interpolated slab across the face could
    have lost the nose tip or the lips. Gaps elsewhere (vertex, neck) are
    harmless to the face model.
    """
    if not isinstance(volume, Volume):
        raise InputError(f"volume must be a pipeline.io.Volume; got {type(volume).__name__}")
    record = volume.metadata.get("regularized")
    if not record:
        return []
    n = np.asarray(record["slice_normal"], float)
    x, y, z = volume.dims_xyz
    corners = volume.index_to_world(
        np.array([[i, j, k] for i in (0, x - 1) for j in (0, y - 1) for k in (0, z - 1)], float))
    depth = corners @ n
    out = []
    for g in record["gaps"]:
        if not g["missing_slices"]:
            continue
        lo, hi = np.clip([g["after_position_mm"], g["after_position_mm"] + g["gap_mm"]],
                         depth.min(), depth.max())
        # The box's in-plane extent moved onto each bounding plane along n.
        pts = np.concatenate([corners + (p - depth)[:, None] * n[None, :] for p in (lo, hi)])
        out.append((float(pts[:, 2].min()), float(pts[:, 2].max())))
    return sorted(out)


def _mm(value: float) -> float:
    return round(float(value), 6)
