"""Triangle-mesh geometry the muscle code needs: normals, nodal areas, closest points.

Plain numpy/scipy; the face and skull surfaces come in as (points, triangles)
arrays (LPS mm).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from .. import geometry
from ..errors import InputError

__all__ = ["check_mesh", "vertex_normals", "vertex_areas", "closest_points", "ClosestPointIndex"]


def check_mesh(points, triangles, *, name: str = "mesh") -> tuple[np.ndarray, np.ndarray]:
    """Validate and convert a triangle mesh.

    Parameters
    ----------
    points : (N, 3) array_like of float
        Vertex positions, mm.
    triangles : (T, 3) array_like of int
        Vertex indices.
    name : str
        Used in error messages.

    Returns
    -------
    points : (N, 3) float64 ndarray
    triangles : (T, 3) int64 ndarray
    """
    p = np.asarray(points, dtype=np.float64)
    t = np.asarray(triangles)
    if p.ndim != 2 or p.shape[1] != 3 or len(p) == 0:
        raise InputError(f"{name} points must have shape (N, 3) with N > 0, got {p.shape}")
    if not np.isfinite(p).all():
        raise InputError(f"{name} points contain NaN or inf")
    if t.ndim != 2 or t.shape[1] != 3 or len(t) == 0 or t.dtype.kind not in "iu":
        raise InputError(f"{name} triangles must be a non-empty (T, 3) integer array, "
                         f"got shape {t.shape} dtype {t.dtype}")
    t = t.astype(np.int64)
    if t.min() < 0 or t.max() >= len(p):
        raise InputError(f"{name} triangles refer to vertices outside 0..{len(p) - 1}")
    return p, t


def _face_cross(p: np.ndarray, t: np.ndarray) -> np.ndarray:
    return np.cross(p[t[:, 1]] - p[t[:, 0]], p[t[:, 2]] - p[t[:, 0]])


def vertex_normals(points, triangles) -> np.ndarray:
    """Area-weighted unit vertex normals, (N, 3); a vertex on zero-area triangles only
    (marching cubes and decimation make such slivers on real bone and skin) takes the
    mean normal of its neighbours (:func:`pipeline.geometry.vertex_normals`).

    Raises
    ------
    GeometryError
        A vertex belongs to no triangle of non-zero area, nor do its
        neighbours within eight rings.
    """
    p, t = check_mesh(points, triangles)
    return geometry.vertex_normals(p, t, degenerate="neighbours")


def vertex_areas(points, triangles) -> np.ndarray:
    """Lumped nodal areas (one third of each adjacent triangle), (N,) mm^2."""
    p, t = check_mesh(points, triangles)
    return geometry.vertex_areas(p, t)


def _closest_on_triangles(q: np.ndarray, a: np.ndarray, b: np.ndarray, c: np.ndarray):
    """Closest points of q (M, 3) on triangles (a, b, c) (M, 3) each; returns (bary (M, 3))
    following Ericson, Real-Time Collision Detection, sec. 5.1.5 (vectorised)."""
    ab, ac, ap = b - a, c - a, q - a
    d1 = np.einsum("ij,ij->i", ab, ap)
    d2 = np.einsum("ij,ij->i", ac, ap)
    bp = q - b
    d3 = np.einsum("ij,ij->i", ab, bp)
    d4 = np.einsum("ij,ij->i", ac, bp)
    cp = q - c
    d5 = np.einsum("ij,ij->i", ab, cp)
    d6 = np.einsum("ij,ij->i", ac, cp)
    va = d3 * d6 - d5 * d4
    vb = d5 * d2 - d1 * d6
    vc = d1 * d4 - d3 * d2
    m = len(q)
    bary = np.zeros((m, 3))
    done = np.zeros(m, bool)

    def put(mask, w):
        nonlocal done
        mask = mask & ~done
        bary[mask] = w[mask] if np.ndim(w) == 2 else w
        done |= mask

    with np.errstate(divide="ignore", invalid="ignore"):
        put((d1 <= 0) & (d2 <= 0), np.array([1.0, 0, 0]))
        put((d3 >= 0) & (d4 <= d3), np.array([0, 1.0, 0]))
        put((d6 >= 0) & (d5 <= d6), np.array([0, 0, 1.0]))
        v = d1 / (d1 - d3)
        put((vc <= 0) & (d1 >= 0) & (d3 <= 0), np.stack([1 - v, v, 0 * v], 1))
        w = d2 / (d2 - d6)
        put((vb <= 0) & (d2 >= 0) & (d6 <= 0), np.stack([1 - w, 0 * w, w], 1))
        w = (d4 - d3) / ((d4 - d3) + (d5 - d6))
        put((va <= 0) & ((d4 - d3) >= 0) & ((d5 - d6) >= 0), np.stack([0 * w, 1 - w, w], 1))
        den = va + vb + vc
        v = vb / den
        w = vc / den
        put(np.ones(m, bool), np.stack([1 - v - w, v, w], 1))
    return bary


class ClosestPointIndex:
    """Reusable search structure for :func:`closest_points` on one mesh."""

    def __init__(self, points, triangles):
        p, t = check_mesh(points, triangles)
        self.points, self.triangles = p, t
        counts = np.bincount(t.ravel(), minlength=len(p))
        order = np.argsort(t.ravel(), kind="stable")
        start = np.concatenate([[0], np.cumsum(counts)])
        maxdeg = int(counts.max())
        # padded vertex -> incident triangles table, -1 where a vertex has fewer
        inc = -np.ones((len(p), maxdeg), np.int64)
        col = np.arange(len(order)) - np.repeat(start[:-1], counts)
        inc[np.repeat(np.arange(len(p)), counts), col] = order // 3
        self.incident = inc
        self.tree = cKDTree(p)

    def query(self, queries, *, candidates: int = 12):
        q = np.asarray(queries, dtype=np.float64).reshape(-1, 3)
        if not np.isfinite(q).all():
            raise InputError("closest_points: queries contain NaN or inf")
        p, t = self.points, self.triangles
        k = int(min(max(candidates, 1), len(p)))
        _, near = self.tree.query(q, k=k)
        near = np.asarray(near).reshape(len(q), k)
        cand = self.incident[near].reshape(len(q), -1)  # (Q, k * maxdeg)
        qi, ci = np.nonzero(cand >= 0)
        tri = cand[qi, ci]
        ta = t[tri]
        bary = _closest_on_triangles(q[qi], p[ta[:, 0]], p[ta[:, 1]], p[ta[:, 2]])
        cp = np.einsum("ik,ikd->id", bary, p[ta])
        d = np.linalg.norm(q[qi] - cp, axis=1)
        # per query, the candidate of least distance
        order = np.lexsort((d, qi))
        first = order[np.concatenate([[True], qi[order][1:] != qi[order][:-1]])]
        best_t = tri[first]
        best_b = bary[first]
        best_d = d[first]
        closest = cp[first]
        return closest, best_t, best_b, best_d


def closest_points(points, triangles, queries, *, candidates: int = 12):
    """Closest points on a triangle mesh.

    Candidate triangles are those around the ``candidates`` nearest vertices of each
    query; exact on meshes without slivers much longer than the vertex spacing.

    Parameters
    ----------
    points : (N, 3) array_like of float
    triangles : (T, 3) array_like of int
    queries : (Q, 3) array_like of float
        Points to project, mm.
    candidates : int
        Nearest vertices whose triangles are searched.

    Returns
    -------
    closest : (Q, 3) ndarray
        The nearest surface points, mm.
    triangle : (Q,) ndarray of int
        The triangle each lies on.
    bary : (Q, 3) ndarray
        Its barycentric coordinates in that triangle.
    distance : (Q,) ndarray
        |query - closest|, mm.
    """
    return ClosestPointIndex(points, triangles).query(queries, candidates=candidates)
