"""Planar triangulations in the surface parameter plane (u, v).

:class:`TriMesh` validates a triangulation once (finite coordinates,
indices in range, counter-clockwise non-degenerate triangles), enumerates its
edges and locates points in it. Everything the HCT element needs about the
mesh topology lives here.
"""

from __future__ import annotations

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from .. import geometry
from ..errors import GeometryError, InputError

__all__ = ["TriMesh", "square_mesh"]

# A triangle whose doubled area is below this fraction of its squared longest
# edge is degenerate (angles below ~1e-8 rad): its element system is singular.
_DEGENERATE_RATIO = 1e-10


class TriMesh:
    """A valid planar triangulation in (u, v).

    Parameters
    ----------
    uv : (N, 2) array_like of float
        Vertex coordinates in the parameter plane (mm for a face mesh).
    tris : (T, 3) array_like of int
        Vertex indices of each triangle, counter-clockwise in (u, v).

    Attributes
    ----------
    uv : (N, 2) ndarray of float64
    tris : (T, 3) ndarray of int64
    edges : (E, 2) ndarray of int64
        Unique edges, each stored as (lower, higher) vertex index, sorted.
    tri_edges : (T, 3) ndarray of int64
        ``tri_edges[t, k]`` is the edge opposite local vertex ``k`` of triangle ``t``,
        i.e. the edge (``tris[t, k+1]``, ``tris[t, k+2]``).
    boundary_edges : (B,) ndarray of int64
        Indices into ``edges`` of the edges used by exactly one triangle.

    Raises
    ------
    InputError
        Wrong shapes, non-finite coordinates, indices out of range, unused or
        repeated vertices in a triangle.
    GeometryError
        A degenerate or clockwise (flipped) triangle, or an edge shared by more
        than two triangles; the message names the first offending triangle.
    """

    def __init__(self, uv, tris) -> None:
        uv = np.asarray(uv, dtype=np.float64)
        tris = np.asarray(tris)
        if uv.ndim != 2 or uv.shape[1] != 2 or uv.shape[0] < 3:
            raise InputError(f"uv must have shape (N, 2) with N >= 3, got {uv.shape}")
        if not np.all(np.isfinite(uv)):
            bad = int(np.flatnonzero(~np.isfinite(uv).all(axis=1))[0])
            raise InputError(f"uv has a non-finite coordinate at vertex {bad}: {uv[bad]}")
        if tris.ndim != 2 or tris.shape[1] != 3 or tris.shape[0] < 1:
            raise InputError(f"tris must have shape (T, 3) with T >= 1, got {tris.shape}")
        if not np.issubdtype(tris.dtype, np.integer):
            raise InputError(f"tris must be integer, got dtype {tris.dtype}")
        tris = tris.astype(np.int64)
        n = uv.shape[0]
        if tris.min() < 0 or tris.max() >= n:
            raise InputError(
                f"tris indices must lie in [0, {n - 1}], got [{tris.min()}, {tris.max()}]")
        rep = (tris[:, 0] == tris[:, 1]) | (tris[:, 1] == tris[:, 2]) | (tris[:, 0] == tris[:, 2])
        if rep.any():
            t = int(np.flatnonzero(rep)[0])
            raise GeometryError(f"triangle {t} repeats a vertex: {tris[t].tolist()}")
        used = np.zeros(n, dtype=bool)
        used[tris.ravel()] = True
        if not used.all():
            v = int(np.flatnonzero(~used)[0])
            raise InputError(f"vertex {v} is used by no triangle (every vertex carries DOFs)")
        p = uv[tris]
        e1 = p[:, 1] - p[:, 0]
        e2 = p[:, 2] - p[:, 0]
        area2 = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]
        lmax2 = np.max(np.sum((p - np.roll(p, 1, axis=1)) ** 2, axis=2), axis=1)
        degenerate = np.abs(area2) <= _DEGENERATE_RATIO * lmax2
        if degenerate.any():
            t = int(np.flatnonzero(degenerate)[0])
            raise GeometryError(
                f"triangle {t} (vertices {tris[t].tolist()}) is degenerate: "
                f"doubled area {area2[t]:.3g} for longest edge {np.sqrt(lmax2[t]):.3g}"
            )
        if (area2 < 0).any():
            t = int(np.flatnonzero(area2 < 0)[0])
            raise GeometryError(
                f"triangle {t} (vertices {tris[t].tolist()}) is flipped (clockwise in (u, v)); "
                "every triangle must be counter-clockwise"
            )
        self.uv = uv
        self.tris = tris
        self.areas = 0.5 * area2
        # Edge k of a triangle is opposite local vertex k: (k+1, k+2).
        a = tris[:, [1, 2, 0]]
        b = tris[:, [2, 0, 1]]
        lo = np.minimum(a, b).ravel()
        hi = np.maximum(a, b).ravel()
        key = lo * n + hi
        ukey, inverse, counts = np.unique(key, return_inverse=True, return_counts=True)
        if (counts > 2).any():
            k = ukey[np.flatnonzero(counts > 2)[0]]
            t = int(np.flatnonzero(key == k)[0] // 3)
            raise GeometryError(
                f"edge ({k // n}, {k % n}) of triangle {t} is shared by more than two triangles"
            )
        # Two triangles using an edge in the same direction means one is flipped
        # relative to the other (a fold), even if both are counter-clockwise.
        directed = a.ravel() * n + b.ravel()
        _, dcount = np.unique(directed, return_counts=True)
        if (dcount > 1).any():
            raise GeometryError(
                "two triangles traverse an edge in the same direction (folded mesh)")
        self.edges = np.stack([ukey // n, ukey % n], axis=1)
        self.tri_edges = inverse.reshape(-1, 3)
        self.edge_counts = counts
        self.boundary_edges = np.flatnonzero(counts == 1)
        self._tree: cKDTree | None = None

    @property
    def n_vertices(self) -> int:
        return self.uv.shape[0]

    @property
    def n_triangles(self) -> int:
        return self.tris.shape[0]

    @property
    def n_edges(self) -> int:
        return self.edges.shape[0]

    def boundary_vertices(self) -> np.ndarray:
        """Boolean mask (N,) of the vertices on the mesh boundary."""
        mask = np.zeros(self.n_vertices, dtype=bool)
        mask[self.edges[self.boundary_edges].ravel()] = True
        return mask

    def components(self) -> tuple[int, np.ndarray]:
        """Connected parts: ``(count, label (N,) int)`` over shared vertices."""
        n = self.n_vertices
        e = self.edges
        g = coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(n, n))
        return connected_components(g, directed=False)

    def locate(self, uv, *, tol: float = 1e-9) -> tuple[np.ndarray, np.ndarray]:
        """Find the triangle containing each point.

        Parameters
        ----------
        uv : (Q, 2) array_like of float
            Query points in the parameter plane.
        tol : float
            Points up to ``tol`` (relative, in barycentric coordinates) outside a
            triangle count as inside it, so points on edges and at vertices are found.

        Returns
        -------
        tri : (Q,) ndarray of int64
            Containing triangle (the first one found for points on shared edges;
            the FEM solution is C1, so the value and gradient do not depend on it).
        bary : (Q, 3) ndarray of float64
            Barycentric coordinates in that triangle.

        Raises
        ------
        InputError
            A point is not finite or lies outside the triangulation.
        """
        uv = np.asarray(uv, dtype=np.float64)
        if uv.ndim != 2 or uv.shape[1] != 2:
            raise InputError(f"uv must have shape (Q, 2), got {uv.shape}")
        if not np.all(np.isfinite(uv)):
            raise InputError("uv query points must be finite")
        q = uv.shape[0]
        tri = np.full(q, -1, dtype=np.int64)
        bary = np.zeros((q, 3))
        if q == 0:
            return tri, bary
        if self._tree is None:
            self._tree = cKDTree(self.uv[self.tris].mean(axis=1))
        todo = np.arange(q)
        k = 8
        t_count = self.n_triangles
        # Candidates by nearest centroid; widen the search for the few points
        # (near slivers) not found among the nearest ones.
        while todo.size:
            kk = min(k, t_count)
            _, cand = self._tree.query(uv[todo], k=kk)
            cand = cand.reshape(todo.size, kk)
            found = np.zeros(todo.size, dtype=bool)
            for j in range(kk):
                rest = np.flatnonzero(~found)
                if rest.size == 0:
                    break
                c = cand[rest, j]
                p = self.uv[self.tris[c]]
                b = geometry.barycentric(uv[todo[rest]], p[:, 0], p[:, 1], p[:, 2])
                ok = b.min(axis=1) >= -tol
                tri[todo[rest[ok]]] = c[ok]
                bary[todo[rest[ok]]] = b[ok]
                found[rest[ok]] = True
            todo = todo[~found]
            if kk == t_count and todo.size:
                raise InputError(
                    f"point {int(todo[0])} at uv={uv[todo[0]].tolist()} "
                    "lies outside the triangulation"
                )
            k *= 8
        return tri, bary


def square_mesh(n: int, *, size: float = 1.0, perturb: float = 0.0, seed: int = 0,
                origin=(0.0, 0.0)) -> TriMesh:
    """A structured triangulation of a square, optionally with jittered interior vertices.

    Parameters
    ----------
    n : int
        Cells per side (``(n+1)**2`` vertices, ``2 n**2`` triangles).
    size : float
        Side length (mm).
    perturb : float
        Interior vertices move by up to ``perturb`` times the cell size in each
        coordinate (uniform random); must be below 0.35 so no triangle flips.
    seed : int
        Seed of the perturbation.
    origin : (2,) float
        Lower-left corner.

    Returns
    -------
    TriMesh
        Diagonals alternate direction from cell to cell (the "union jack"
        pattern), so the mesh is symmetric about both mid-lines for even ``n``.
    """
    if int(n) < 1:
        raise InputError(f"n must be >= 1, got {n}")
    if not 0.0 <= perturb < 0.35:
        raise InputError(f"perturb must be in [0, 0.35), got {perturb}")
    n = int(n)
    x = np.linspace(0.0, size, n + 1)
    uu, vv = np.meshgrid(x, x, indexing="xy")
    uv = np.stack([uu.ravel(), vv.ravel()], axis=1)
    if perturb > 0:
        rng = np.random.default_rng(seed)
        interior = (uv[:, 0] > 0) & (uv[:, 0] < size) & (uv[:, 1] > 0) & (uv[:, 1] < size)
        h = size / n
        uv[interior] += rng.uniform(-perturb * h, perturb * h, size=(int(interior.sum()), 2))
    uv += np.asarray(origin, dtype=float)
    i, j = np.meshgrid(np.arange(n), np.arange(n), indexing="xy")
    i = i.ravel()
    j = j.ravel()
    v00 = j * (n + 1) + i
    v10 = v00 + 1
    v01 = v00 + n + 1
    v11 = v01 + 1
    alt = (i + j) % 2 == 0
    t1 = np.where(alt[:, None], np.stack([v00, v10, v11], 1), np.stack([v00, v10, v01], 1))
    t2 = np.where(alt[:, None], np.stack([v00, v11, v01], 1), np.stack([v10, v11, v01], 1))
    return TriMesh(uv, np.concatenate([t1, t2]))
