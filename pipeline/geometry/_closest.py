"""The closest point of a triangle to a point, row by row (the kernel of every closest-point
search in the pipeline).

C. Ericson, "Real-Time Collision Detection" (2005), sec. 5.1.5: the query
falls in one of seven Voronoi regions of the triangle (three vertices, three
edges, the face), told apart by six dot products; the closest point is that
vertex, the projection onto that edge or the projection onto the plane.
Vectorised over rows; where regions meet (the tests overlap only on their
common boundary, where they give the same point) a vertex wins over an edge
and an edge over the face. Triangles whose regions give no finite point
(coincident corners: an edge of zero length) are treated as their three edges,
which is what a zero-area triangle is.
"""

from __future__ import annotations

import numpy as np

from ..errors import InputError

__all__ = ["closest_on_triangles"]


def closest_on_triangles(points, a, b, c) -> tuple[np.ndarray, np.ndarray]:
    """Closest point of each triangle (a, b, c) to each point, row by row.

    Parameters
    ----------
    points : (M, 3) array_like of float
        Query points, mm.
    a, b, c : (M, 3) array_like of float
        The corners of the triangle of each query.

    Returns
    -------
    closest : (M, 3) float ndarray
        The closest point of the triangle, mm.
    bary : (M, 3) float ndarray
        Its barycentric coordinates: closest = bary[:, 0] a + bary[:, 1] b +
        bary[:, 2] c (to round-off), each in [0, 1], summing to 1.
    """
    p, a, b, c = (np.asarray(x, dtype=np.float64) for x in (points, a, b, c))
    if p.ndim != 2 or p.shape[1] != 3 or any(x.shape != p.shape for x in (a, b, c)):
        raise InputError(f"closest_on_triangles: points and corners must all have shape "
                         f"(M, 3), got {p.shape}, {a.shape}, {b.shape}, {c.shape}")

    def dot(x, y):
        return np.einsum("ij,ij->i", x, y)

    ab, ac, ap = b - a, c - a, p - a
    d1, d2 = dot(ab, ap), dot(ac, ap)
    bp = p - b
    d3, d4 = dot(ab, bp), dot(ac, bp)
    cp = p - c
    d5, d6 = dot(ab, cp), dot(ac, cp)
    va = d3 * d6 - d5 * d4
    vb = d5 * d2 - d1 * d6
    vc = d1 * d4 - d3 * d2
    zero = np.zeros(len(p))
    with np.errstate(divide="ignore", invalid="ignore"):
        # face region
        denom = va + vb + vc
        v = vb / denom
        w = vc / denom
        out = a + ab * v[:, None] + ac * w[:, None]
        bary = np.stack([1.0 - v - w, v, w], axis=1)
        # edge regions
        t = d1 / (d1 - d3)
        m = (vc <= 0) & (d1 >= 0) & (d3 <= 0)
        out[m] = (a + ab * t[:, None])[m]
        bary[m] = np.stack([1.0 - t, t, zero], axis=1)[m]
        t = d2 / (d2 - d6)
        m = (vb <= 0) & (d2 >= 0) & (d6 <= 0)
        out[m] = (a + ac * t[:, None])[m]
        bary[m] = np.stack([1.0 - t, zero, t], axis=1)[m]
        t = (d4 - d3) / ((d4 - d3) + (d5 - d6))
        m = (va <= 0) & ((d4 - d3) >= 0) & ((d5 - d6) >= 0)
        out[m] = (b + (c - b) * t[:, None])[m]
        bary[m] = np.stack([zero, 1.0 - t, t], axis=1)[m]
    # vertex regions
    for k, (corner, m) in enumerate(((a, (d1 <= 0) & (d2 <= 0)), (b, (d3 >= 0) & (d4 <= d3)),
                                     (c, (d6 >= 0) & (d5 <= d6)))):
        out[m] = corner[m]
        bary[m] = np.eye(3)[k]
    bad = ~(np.isfinite(out).all(axis=1) & np.isfinite(bary).all(axis=1))
    if bad.any():
        out[bad], bary[bad] = _closest_on_edges(p[bad], a[bad], b[bad], c[bad])
    return out, bary


def _closest_on_edges(p, a, b, c):
    """Closest point (M, 3) and barycentrics (M, 3) over the three edges of each triangle."""
    corners = (a, b, c)
    best = np.full(len(p), np.inf)
    out = np.zeros_like(p)
    bary = np.zeros_like(p)
    for i0, i1 in ((0, 1), (1, 2), (2, 0)):
        e0, e = corners[i0], corners[i1] - corners[i0]
        ee = np.einsum("ij,ij->i", e, e)
        t = np.einsum("ij,ij->i", p - e0, e) / np.where(ee > 0, ee, 1.0)
        t = np.clip(np.where(ee > 0, t, 0.0), 0.0, 1.0)
        q = e0 + t[:, None] * e
        d = np.linalg.norm(q - p, axis=1)
        better = d < best
        best[better] = d[better]
        out[better] = q[better]
        row = np.zeros_like(p)
        row[:, i0] = 1.0 - t
        row[:, i1] = t
        bary[better] = row[better]
    return out, bary
