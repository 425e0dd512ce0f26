"""Barycentric coordinates of points in planar triangles.

For a point p in the plane of triangle (a, b, c), the coordinates
(l0, l1, l2) with l0 + l1 + l2 = 1 and p = l0 a + l1 b + l2 c are, by
Cramer's rule with e1 = b - a, e2 = c - a, r = p - a:

    l1 = (r x e2) / (e1 x e2),   l2 = (e1 x r) / (e1 x e2),   l0 = 1 - l1 - l2

(x the 2-D cross product). Used on the (u, v) parameter plane of the face:
the FEM's point location and the rasterised maps.
"""

from __future__ import annotations

import numpy as np

from ..errors import InputError

__all__ = ["barycentric"]


def barycentric(points, a, b, c) -> np.ndarray:
    """Barycentric coordinates of 2-D points in triangles, row by row.

    Parameters
    ----------
    points : (K, 2) array_like of float
        Points in the plane (e.g. (u, v), mm).
    a, b, c : (K, 2) array_like of float
        The corners of the triangle of each point.

    Returns
    -------
    (K, 3) float ndarray
        (l0, l1, l2): p = l0 a + l1 b + l2 c, all >= 0 inside the triangle;
        inf or NaN for a degenerate (zero-area) triangle.
    """
    p, pa, pb, pc = (np.asarray(x, dtype=np.float64) for x in (points, a, b, c))
    if p.ndim != 2 or p.shape[1] != 2 or any(x.shape != p.shape for x in (pa, pb, pc)):
        raise InputError(f"barycentric: points and corners must all have shape (K, 2), got "
                         f"{p.shape}, {pa.shape}, {pb.shape}, {pc.shape}")
    e1 = pb - pa
    e2 = pc - pa
    r = p - pa
    det = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]
    with np.errstate(divide="ignore", invalid="ignore"):
        l1 = (r[:, 0] * e2[:, 1] - r[:, 1] * e2[:, 0]) / det
        l2 = (e1[:, 0] * r[:, 1] - e1[:, 1] * r[:, 0]) / det
    return np.stack([1.0 - l1 - l2, l1, l2], axis=1)
