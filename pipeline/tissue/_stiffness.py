"""Spring stiffness by the series integral over the segmented volume (seed eq. 18-19).

A spring from the skin node to its skull anchor crosses tissues of
different elasticity. Seed sec. 4.2: decompose it into short springs in
series; with the tissue elasticity E(s) along the spring

    1/k = int_0^L ds / (A E(s))                                       (18)

which for a segmented volume collapses to a sum over the runs of constant
tissue class, of lengths l_i and moduli E_i,

    k = A / sum_i (l_i / E_i).                                        (19)

Here A is the node's share of the skin area (mm^2), l_i in mm and E_i in
N/mm^2 (1 kPa = 1e-3 N/mm^2), so k is in N/mm, the unit of
:class:`pipeline.fem.Springs`.

Sampling: the segment is cut into n = ceil(L / step) equal pieces (each at
most ``step`` long, ``step`` at most half the smallest voxel spacing). At
each piece's midpoint either the nearest voxel's label gives the piece its
class (``order=0``), or the trilinearly interpolated indicator of each class
gives the fractions of the piece in each class (``order=1``, partial
volume; the default, which makes k vary smoothly with the tissue depth
instead of in whole voxels). The caller (the tissue model) gives the air
share of a sample to the tissue of the same sample and, with ``order=1``,
the bone share of the samples within a voxel of the anchor (the partial
volume of the bone surface the spring ends on); a spring with no labelled
tissue at all counts as skin. The run length of a class is the summed
(fractional) length of its pieces. For an axis-aligned spring whose class
boundaries lie on voxel faces both are exact (the interpolated indicator is
a ramp symmetric about the face).

Bone pieces add no compliance (bone is rigid). A spring with no soft tissue
at all would have k = inf, which the FEM cannot use; its compliance is
floored at ``min_compliance_mm / E_max`` (as if ``min_compliance_mm`` of the
stiffest soft tissue were left) and it is flagged ``rigid``. Air pieces are
not tissue: a spring with more than a set fraction of air leaves the head
(flagged by the caller); below that fraction they are partial-volume gaps at
the skin and take the class of the nearest tissue piece on the same spring.
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage

from ..errors import InputError
from ..io import Volume
from ._table import TissueTable

__all__ = [
    "sample_classes",
    "sample_fractions",
    "class_indicators",
    "fill_air",
    "fill_air_fractions",
    "fraction_lengths",
    "run_lengths",
    "series_stiffness",
    "template_run_lengths",
    "AIR",
    "BONE",
]

#: Class indices of the reserved classes in :attr:`TissueTable.classes`.
AIR, BONE = 0, 1


def _segment_samples(labels: Volume, starts, ends, step):
    starts = np.asarray(starts, float).reshape(-1, 3)
    ends = np.asarray(ends, float).reshape(-1, 3)
    length = np.linalg.norm(ends - starts, axis=1)
    n = np.maximum(1, np.ceil(length / step - 1e-9).astype(np.int64))
    spring = np.repeat(np.arange(len(starts)), n)
    first = np.concatenate([[0], np.cumsum(n)[:-1]]) if len(n) else np.zeros(0, np.int64)
    k = np.arange(len(spring)) - np.repeat(first, n)
    frac = (k + 0.5) / n[spring]
    pts = starts[spring] + frac[:, None] * (ends - starts)[spring]
    coords = labels.world_to_index(pts)[:, ::-1].T  # (z, y, x) index order of the array
    return spring, np.where(length > 0, length / n, 0.0), coords


def _label_array(labels: Volume) -> np.ndarray:
    arr = labels.array
    return arr[..., 0] if arr.ndim == 4 else arr


def sample_classes(labels: Volume, table: TissueTable, starts: np.ndarray, ends: np.ndarray,
                   *, step: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Tissue class (nearest voxel) at the midpoints of equal pieces of each segment.

    Parameters
    ----------
    labels : Volume
        Integer label volume; points outside it are air.
    table : TissueTable
        Maps labels to classes.
    starts, ends : (S, 3) float
        Segment end points, LPS mm.
    step : float
        Longest piece, mm (> 0).

    Returns
    -------
    spring : (M,) int
        Segment of each sample (sorted, samples of a segment in order from its start).
    piece : (S,) float
        Piece length of each segment, mm (0 for a zero-length segment).
    cls : (M,) int
        Class index (into ``table.classes``) of each sample.
    """
    if not step > 0:
        raise InputError(f"step must be > 0 mm, got {step!r}")
    spring, piece, coords = _segment_samples(labels, starts, ends, step)
    lab = ndimage.map_coordinates(_label_array(labels), coords, order=0, mode="constant",
                                  cval=_air_label(table), prefilter=False)
    cls = table.label_lookup(lab, source="labels volume")
    return spring, piece, cls


def sample_fractions(labels: Volume, table: TissueTable, starts: np.ndarray, ends: np.ndarray,
                     *, step: float, order: int = 1,
                     class_volume: np.ndarray | None = None,
                     indicators: list | None = None
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Fraction of each class at the piece midpoints of each segment (partial volume).

    Parameters
    ----------
    labels, table, starts, ends, step
        As :func:`sample_classes`.
    order : {0, 1}
        0: nearest label (fractions are 0 or 1); 1: trilinear interpolation
        of each class's indicator volume.
    class_volume : ndarray, optional
        ``table.label_lookup(labels.array)`` if already computed.
    indicators : list, optional
        ``class_indicators(class_volume)`` if already computed (for many calls
        on the same labels).

    Returns
    -------
    spring : (M,) int
    piece : (S,) float
    fractions : (M, C) float
        Rows sum to 1; outside the volume everything is air.
    """
    if order not in (0, 1):
        raise InputError(f"order must be 0 (nearest label) or 1 (trilinear), got {order!r}")
    n_classes = len(table.classes)
    if order == 0:
        spring, piece, cls = sample_classes(labels, table, starts, ends, step=step)
        return spring, piece, np.eye(n_classes)[cls]
    if not step > 0:
        raise InputError(f"step must be > 0 mm, got {step!r}")
    spring, piece, coords = _segment_samples(labels, starts, ends, step)
    if indicators is None:
        cv = class_volume if class_volume is not None else table.label_lookup(
            _label_array(labels), source="labels volume").astype(np.int8)
        indicators = class_indicators(cv)
    out = np.zeros((len(spring), n_classes))
    for c, ind in indicators:
        out[:, c] = ndimage.map_coordinates(ind(), coords, order=1, mode="constant",
                                            cval=1.0 if c == AIR else 0.0, prefilter=False)
    # samples partly outside the grid: the missing share is air
    out[:, AIR] += np.clip(1.0 - out.sum(axis=1), 0.0, None)
    out /= out.sum(axis=1, keepdims=True)  # float32 indicators: make rows sum to 1 exactly
    return spring, piece, out


def class_indicators(class_volume: np.ndarray, *, max_bytes: float | None = None) -> list:
    """The indicator volume (float32, 1 inside) of each class present in ``class_volume``.

    Parameters
    ----------
    class_volume : ndarray of int
        Class index per voxel.
    max_bytes : float, optional
        Keep the volumes in memory only if together they take at most this
        much; else each is computed again whenever it is asked for. None:
        always computed on demand.

    Returns
    -------
    list of (int, callable)
        Class index and a function returning its indicator volume.
    """
    present = np.unique(class_volume)
    keep = max_bytes is not None and 4.0 * class_volume.size * len(present) <= max_bytes
    out = []
    for c in present:
        if keep:
            ind = (class_volume == c).astype(np.float32)
            out.append((int(c), lambda ind=ind: ind))
        else:
            out.append((int(c), lambda c=c: (class_volume == c).astype(np.float32)))
    return out


def fill_air_fractions(spring: np.ndarray, fractions: np.ndarray) -> np.ndarray:
    """Tissue fractions with the air share given to the tissue (rows sum to 1).

    A sample's partial air goes to the tissue classes of that sample in
    proportion; a sample with no tissue takes the (filled) fractions of the
    nearest sample of its segment that has some (:func:`fill_air`).
    Segments that are air only stay air.
    """
    f = np.array(fractions, float)
    tissue = 1.0 - f[:, AIR]
    has = tissue > 1e-9
    f[has] /= tissue[has, None]
    f[has, AIR] = 0.0
    src = _nearest_source(spring, has)
    take = ~has & (src >= 0)
    f[take] = f[src[take]]
    return f


def _nearest_source(spring: np.ndarray, ok: np.ndarray) -> np.ndarray:
    """Index of the nearest sample with ``ok`` in the same segment (itself if ok), else -1."""
    m = len(ok)
    if m == 0:
        return np.zeros(0, np.int64)
    pos = np.arange(m)
    start = np.r_[0, np.flatnonzero(spring[1:] != spring[:-1]) + 1]
    seg_start = np.repeat(start, np.diff(np.r_[start, m]))
    seg_end = np.repeat(np.r_[start[1:], m], np.diff(np.r_[start, m])) - 1
    prev = np.maximum.accumulate(np.where(ok, pos, -1))
    nxt = np.minimum.accumulate(np.where(ok, pos, m)[::-1])[::-1]
    prev_ok = prev >= seg_start
    next_ok = nxt <= seg_end
    big = np.iinfo(np.int64).max
    d_prev = np.where(prev_ok, pos - prev, big)
    d_next = np.where(next_ok, nxt - pos, big)
    src = np.where(d_prev <= d_next, prev, nxt)
    return np.where(prev_ok | next_ok, src, -1)


def _air_label(table: TissueTable) -> int:
    return int(table.labels["air"][0])


def fill_air(spring: np.ndarray, cls: np.ndarray) -> np.ndarray:
    """Give each air sample the class of the nearest non-air sample of its segment.

    Segments that are air only keep their air samples. Ties go to the sample
    nearer the segment's start (the skin side).
    """
    src = _nearest_source(spring, cls != AIR)
    out = cls.copy()
    fix = (cls == AIR) & (src >= 0)
    out[fix] = cls[src[fix]]
    return out


def run_lengths(spring: np.ndarray, piece: np.ndarray, cls: np.ndarray, n_classes: int
                ) -> np.ndarray:
    """(S, C) summed length (mm) of the pieces of each class along each segment."""
    s = len(piece)
    w = piece[spring]
    out = np.bincount(spring * n_classes + cls, weights=w, minlength=s * n_classes)
    return out.reshape(s, n_classes)


def fraction_lengths(spring: np.ndarray, piece: np.ndarray, fractions: np.ndarray) -> np.ndarray:
    """(S, C) summed length (mm) of each class along each segment from sample fractions."""
    w = (piece[spring])[:, None] * fractions
    # per column, bincount adds the weights in sample order as np.add.at does (same sums),
    # several times faster
    out = np.zeros((len(piece), fractions.shape[1]))
    for c in range(fractions.shape[1]):
        out[:, c] = np.bincount(spring, weights=w[:, c], minlength=len(piece))
    return out


def template_run_lengths(length: np.ndarray, table: TissueTable) -> np.ndarray:
    """(S, C) run lengths of the template layers (no CT) along springs of ``length`` mm.

    From the skin inwards: the layers of ``table.template_thickness_mm`` in
    table order, then ``muscle`` for the rest, each clipped at the spring's end.
    """
    length = np.asarray(length, float)
    classes = table.classes
    out = np.zeros((len(length), len(classes)))
    depth = np.zeros(len(length))
    for name, t in table.template_thickness_mm.items():
        piece = np.clip(length - depth, 0.0, t)
        out[:, classes.index(name)] += piece
        depth += piece
    out[:, classes.index("muscle")] += np.maximum(length - depth, 0.0)
    return out


def series_stiffness(lengths: np.ndarray, moduli: np.ndarray, area: np.ndarray, *,
                     min_compliance_mm: float = 0.1) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Series-law stiffness k = A / sum_i (l_i / E_i) (seed eq. 19).

    Parameters
    ----------
    lengths : (S, C) float
        Run length of each class along each spring, mm.
    moduli : (C,) float
        Moduli, N/mm^2; ``inf`` for rigid classes (no compliance). Air
        (modulus 0) must have no length left (see :func:`fill_air`).
    area : (S,) float
        Skin area share of each spring, mm^2 (> 0).
    min_compliance_mm : float
        Floor of the compliance, as a length of the stiffest soft class, mm.

    Returns
    -------
    k : (S,) float
        Stiffness, N/mm; finite.
    compliance : (S,) float
        sum_i l_i / E_i, mm^3/N (0 for a spring through bone only).
    rigid : (S,) bool
        True where the spring crosses no soft tissue (k is then the cap
        A E_max / min_compliance_mm).
    """
    lengths = np.asarray(lengths, float)
    moduli = np.asarray(moduli, float)
    soft = np.isfinite(moduli) & (moduli > 0)
    if (lengths[:, ~soft & ~np.isinf(moduli)] > 0).any():
        raise InputError("series_stiffness: a spring still has air pieces; fill or flag them first")
    if not min_compliance_mm > 0:
        raise InputError(f"min_compliance_mm must be > 0, got {min_compliance_mm!r}")
    compliance = lengths[:, soft] @ (1.0 / moduli[soft])
    c_min = min_compliance_mm / moduli[soft].max()
    rigid = lengths[:, soft].sum(axis=1) <= 0
    k = np.asarray(area, float) / np.maximum(compliance, c_min)
    return k, compliance, rigid
