"""The skin surface the muscles act on: points, triangles, (u, v), normals, nodal areas."""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from .. import geometry
from ..errors import InputError

__all__ = ["SkinSurface"]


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


@dataclass(frozen=True, eq=False)
class SkinSurface:
    """A triangulated skin surface with its (u, v) parametrisation.

    Parameters
    ----------
    points : (N, 3) ndarray
        Vertex positions, LPS mm.
    triangles : (T, 3) ndarray of int
        Triangles; their winding makes the normals point out of the head.
        Zero-area ones are dropped (their vertices stay, unused).
    uv : (N, 2) ndarray, optional
        Surface parameters (u, v) of the vertices, mm (the FEM's plane).
    normals : (N, 3) ndarray, optional
        Unit outward vertex normals; computed from the triangles if omitted.
    """

    points: np.ndarray
    triangles: np.ndarray
    uv: np.ndarray | None = None
    normals_in: np.ndarray | None = None

    def __post_init__(self) -> None:
        p, t = check_mesh(self.points, self.triangles, name="skin surface")
        # zero-area triangles (marching cubes collapses pinched voxels to a point) carry no
        # surface: no closest point or normal may come from them
        a = np.linalg.norm(geometry.triangle_cross(p, t), axis=1)
        if np.any(a == 0) and np.any(a > 0):
            t = t[a > 0]
        object.__setattr__(self, "points", p)
        object.__setattr__(self, "triangles", t)
        if self.uv is not None:
            uv = np.asarray(self.uv, dtype=np.float64)
            if uv.shape != (len(p), 2) or not np.isfinite(uv).all():
                raise InputError(f"uv must be a finite ({len(p)}, 2) array, got shape {uv.shape}")
            object.__setattr__(self, "uv", uv)
        if self.normals_in is not None:
            n = np.asarray(self.normals_in, dtype=np.float64)
            if n.shape != p.shape or not np.isfinite(n).all():
                raise InputError(f"normals must be a finite {p.shape} array, got {n.shape}")
            norm = np.linalg.norm(n, axis=1, keepdims=True)
            if np.any(norm < 1e-12):
                raise InputError("normals must be non-zero")
            object.__setattr__(self, "normals_in", n / norm)

    @classmethod
    def from_polydata(cls, poly) -> SkinSurface:
        """From a ``vtkPolyData`` with point arrays ``u``, ``v`` (and optionally ``Normals``)."""
        from ..io import polydata_to_arrays

        a = polydata_to_arrays(poly)
        pd = a["point_data"]
        uv = None
        if "u" in pd and "v" in pd:
            uv = np.stack([pd["u"], pd["v"]], axis=1)
        normals = None
        for key in ("Normals", "normals"):
            if key in pd and np.shape(pd[key]) == a["points"].shape:
                normals = pd[key]
        return cls(a["points"], a["triangles"], uv, normals)

    @property
    def n_points(self) -> int:
        return len(self.points)

    @cached_property
    def normals(self) -> np.ndarray:
        """Unit vertex normals (N, 3); a vertex on zero-area triangles only (marching cubes
        and decimation make such slivers on real bone and skin) takes the mean normal of
        its neighbours.

        Raises
        ------
        GeometryError
            A vertex and its neighbours within eight rings touch only zero-area triangles.
        """
        if self.normals_in is not None:
            return self.normals_in
        return geometry.vertex_normals(self.points, self.triangles, degenerate="neighbours")

    @cached_property
    def areas(self) -> np.ndarray:
        """Lumped nodal areas (N,), mm^2."""
        return geometry.vertex_areas(self.points, self.triangles)

    @cached_property
    def _locator(self) -> geometry.TriangleLocator:
        return geometry.TriangleLocator(self.points, self.triangles)

    def closest(self, queries):
        """Closest surface points of (Q, 3) queries.

        Returns
        -------
        points : (Q, 3) ndarray
        distance : (Q,) ndarray, mm
        normals : (Q, 3) ndarray
            Interpolated unit normals there.
        uv : (Q, 2) ndarray or None
            (u, v) there, by barycentric interpolation (None without uv).
        """
        cp, tri, bary, dist = self._locator.closest(queries)
        idx = self.triangles[tri]
        n = np.einsum("qk,qkd->qd", bary, self.normals[idx])
        n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)
        uv = None if self.uv is None else np.einsum("qk,qkd->qd", bary, self.uv[idx])
        return cp, dist, n, uv
