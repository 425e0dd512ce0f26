"""Shared helpers of the FEM tests: meshes, boundary DOF sets, error norms."""

from __future__ import annotations

import numpy as np
from scipy.spatial import Delaunay

from pipeline import fem
from pipeline.fem._quadrature import triangle_rule


def random_mesh(n_points: int, seed: int) -> fem.TriMesh:
    """Delaunay mesh of the unit square corners plus random interior points."""
    rng = np.random.default_rng(seed)
    pts = np.vstack([[[0, 0], [1, 0], [1, 1], [0, 1]], rng.uniform(0.02, 0.98, (n_points, 2))])
    tri = Delaunay(pts).simplices
    p = pts[tri]
    area2 = (p[:, 1, 0] - p[:, 0, 0]) * (p[:, 2, 1] - p[:, 0, 1]) - (
        p[:, 1, 1] - p[:, 0, 1]) * (p[:, 2, 0] - p[:, 0, 0])
    tri[area2 < 0] = tri[area2 < 0][:, [0, 2, 1]]
    return fem.TriMesh(pts, tri)


def side_masks(mesh: fem.TriMesh, size: float = 1.0, origin=(0.0, 0.0)):
    """Vertices on the sides u = const and on the sides v = const of a square."""
    u = mesh.uv[:, 0] - origin[0]
    v = mesh.uv[:, 1] - origin[1]
    tol = 1e-12 * size
    on_u = (np.abs(u) < tol) | (np.abs(u - size) < tol)
    on_v = (np.abs(v) < tol) | (np.abs(v - size) < tol)
    return on_u, on_v


def simply_supported_dofs(basis: fem.HCTBasis, size: float = 1.0, origin=(0.0, 0.0)) -> np.ndarray:
    """a = 0 on the border of a square: values, and the tangential derivative on each side."""
    on_u, on_v = side_masks(basis.mesh, size, origin)
    return np.concatenate([
        fem.essential_dofs(basis, on_u | on_v, components=["value"]),
        fem.essential_dofs(basis, on_u, components=["dv"]),
        fem.essential_dofs(basis, on_v, components=["du"]),
    ])


def clamped_dofs(basis: fem.HCTBasis) -> np.ndarray:
    return fem.essential_dofs(basis, basis.mesh.boundary_vertices())


def quadrature_points(basis: fem.HCTBasis, degree: int):
    """Physical points (T, 3, Q, 2), weights (T, 3, Q) and shape derivatives (T, 3, 6, Q, 12)."""
    bary, w = triangle_rule(degree)
    mesh = basis.mesh
    p = mesh.uv[mesh.tris]
    c = basis.centroid
    pts = np.stack([
        bary[None, :, 0, None] * c[:, None] + bary[None, :, 1, None] * p[:, None, (k + 1) % 3]
        + bary[None, :, 2, None] * p[:, None, (k + 2) % 3] for k in range(3)], axis=1)
    wts = (mesh.areas / 3.0)[:, None, None] * w[None, None, :] * np.ones((1, 3, 1))
    phi = basis.eval_subtriangles(bary, 2)
    return pts, wts, phi


def error_norms(basis: fem.HCTBasis, coeffs: np.ndarray, exact) -> dict[str, float]:
    """L2 error, H1 and H2 seminorm errors against exact(u, v) -> (6, ...) derivatives.

    ``exact`` returns (a, a_u, a_v, a_uu, a_uv, a_vv) at arrays of points.
    """
    pts, wts, phi = quadrature_points(basis, 10)
    vals = np.einsum("tkdqj,tj->tkdq", phi, coeffs[basis.element_dofs])
    ex = np.asarray(exact(pts[..., 0], pts[..., 1]))  # (6, T, 3, Q)
    err = vals - np.moveaxis(ex, 0, 2)
    l2 = np.sqrt(np.sum(wts * err[:, :, 0] ** 2))
    h1 = np.sqrt(np.sum(wts * (err[:, :, 1] ** 2 + err[:, :, 2] ** 2)))
    h2 = np.sqrt(np.sum(wts * (err[:, :, 3] ** 2 + 2 * err[:, :, 4] ** 2 + err[:, :, 5] ** 2)))
    return {"L2": float(l2), "H1": float(h1), "H2": float(h2)}


def fitted_rate(h, errors) -> float:
    """Least-squares slope of log(error) against log(h)."""
    return float(np.polyfit(np.log(h), np.log(errors), 1)[0])
