"""The generalised winding number of a triangle mesh (Jacobson et al. 2013).

w(q) = sum over triangles of the signed solid angle the triangle subtends at q,
over 4 pi; each solid angle by Van Oosterom and Strackee's formula
(IEEE Trans. Biomed. Eng. 30 (1983) 125-126):

    tan(Omega / 2) = a . (b x c) / (|a||b||c| + (a.b)|c| + (b.c)|a| + (c.a)|b|)

with a, b, c the corners relative to q. It is +-1 inside a closed, consistently
wound surface (+1 when the triangles wind counter-clockwise seen from outside),
0 outside, and fractional near holes.
"""

from __future__ import annotations

import numpy as np

__all__ = ["winding_number"]


def winding_number(points, triangles, queries, *, chunk: int = 4_000_000) -> np.ndarray:
    """Generalised winding number of a triangle mesh at query points.

    Parameters
    ----------
    points : (N, 3) array_like of float
        Vertex positions, mm.
    triangles : (T, 3) array_like of int
    queries : (Q, 3) array_like of float
        Where to evaluate, mm.
    chunk : int
        Query-triangle pairs per batch (bounds the temporaries).

    Returns
    -------
    (Q,) float ndarray
    """
    p = np.asarray(points, float)
    t = np.asarray(triangles, np.int64)
    q = np.asarray(queries, float).reshape(-1, 3)
    out = np.zeros(len(q))
    step = max(1, chunk // max(len(t), 1))
    for s0 in range(0, len(q), step):
        qq = q[s0:s0 + step, None, :]
        a, b, c = p[t[:, 0]] - qq, p[t[:, 1]] - qq, p[t[:, 2]] - qq
        la, lb, lc = (np.linalg.norm(x, axis=-1) for x in (a, b, c))
        num = np.einsum("qtk,qtk->qt", a, np.cross(b, c))
        den = (la * lb * lc + np.einsum("qtk,qtk->qt", a, b) * lc
               + np.einsum("qtk,qtk->qt", b, c) * la + np.einsum("qtk,qtk->qt", c, a) * lb)
        out[s0:s0 + step] = 2.0 * np.arctan2(num, den).sum(1) / (4.0 * np.pi)
    return out
