"""Plane sections of triangle meshes."""

from __future__ import annotations

import numpy as np

__all__ = ["plane_section", "section_pieces"]


def plane_section(points, triangles, value: float, *, axis: int = 0) -> np.ndarray:
    """The segments where the plane ``points[:, axis] == value`` cuts a triangle mesh.

    Each triangle whose corners lie on both sides of the plane gives one segment
    between the two edge crossings (linear interpolation along the edges); a corner
    exactly on the plane counts on its + side, so the section stays closed.

    Parameters
    ----------
    points : (N, 3) array_like
    triangles : (T, 3) array_like of int
    value : float
        The plane's coordinate along ``axis``.
    axis : int
        0, 1 or 2 (x, y, z); e.g. 0 with the midsagittal x for a profile.

    Returns
    -------
    (K, 2, 3) ndarray
        The segments' end points, on the plane.
    """
    p = np.asarray(points, float)
    t = np.asarray(triangles, np.int64)
    if len(t) == 0:
        return np.zeros((0, 2, 3))
    d = p[t][:, :, axis] - float(value)
    s = np.where(d >= 0.0, 1.0, -1.0)  # a corner on the plane counts on the + side
    cross = []
    for i, j in ((0, 1), (1, 2), (2, 0)):
        m = s[:, i] * s[:, j] < 0
        w = np.where(m, d[:, i] / np.where(m, d[:, i] - d[:, j], 1.0), 0.0)
        q = p[t[:, i]] + w[:, None] * (p[t[:, j]] - p[t[:, i]])
        cross.append((m, q))
    segs = []
    for (m1, p1), (m2, p2) in ((cross[0], cross[1]), (cross[1], cross[2]), (cross[2], cross[0])):
        both = m1 & m2
        if both.any():
            segs.append(np.stack([p1[both], p2[both]], 1))
    return np.concatenate(segs) if segs else np.zeros((0, 2, 3))


def section_pieces(segments, *, decimals: int = 5) -> tuple[np.ndarray, int]:
    """The connected pieces of a section: segments that share an end point (equal to
    ``decimals`` places; :func:`plane_section` gives both triangles of an edge the same
    crossing) are one piece.

    Parameters
    ----------
    segments : (K, 2, D) array_like
        Segment end points (D = 2 or 3).

    Returns
    -------
    labels : (K,) ndarray of int
        Each segment's piece, 0 .. P - 1.
    pieces : int
        P.
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    s = np.asarray(segments, float)
    if len(s) == 0:
        return np.zeros(0, np.int64), 0
    _, inv = np.unique(np.round(s.reshape(-1, s.shape[-1]), decimals), axis=0,
                       return_inverse=True)
    inv = inv.reshape(-1, 2)
    n = int(inv.max()) + 1
    g = coo_matrix((np.ones(len(s)), (inv[:, 0], inv[:, 1])), shape=(n, n))
    count, lab = connected_components(g, directed=False)
    return lab[inv[:, 0]], int(count)
