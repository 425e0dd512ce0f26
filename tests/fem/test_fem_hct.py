"""The HCT element: nodality, derivatives, C1 continuity, cubic reproduction."""

import numpy as np
import pytest
from support.fem import random_mesh

from pipeline import fem
from pipeline.fem._hct import _REF_VERTICES
from pipeline.geometry import barycentric

# Random Delaunay meshes contain slivers (shape quality down to ~0.02), which
# amplify round-off by about cond(J); the bounds below are round-off for them.
# Perturbed structured meshes get the tight bounds.
MESHES = {
    "perturbed": (lambda: fem.square_mesh(8, perturb=0.3, seed=4), 1e-13),
    "delaunay": (lambda: random_mesh(40, seed=3), 1e-10),
}


@pytest.fixture(scope="module", params=sorted(MESHES))
def case(request):
    make, tol = MESHES[request.param]
    return fem.HCTBasis(make()), tol


@pytest.fixture(scope="module")
def basis():
    return fem.HCTBasis(random_mesh(40, seed=3))


def _dof_functionals(basis):
    """Apply the 12 DOF functionals of each element to its 12 local shape functions."""
    mesh = basis.mesh
    t = mesh.n_triangles
    out = np.empty((t, 12, 12))
    tri = np.arange(t)
    for k in range(3):
        bary = np.zeros((t, 3))
        bary[:, k] = 1.0
        phi = basis.eval_local(tri, bary, 1)  # (T, 3, 12): a, a_u, a_v
        out[:, 3 * k:3 * k + 3] = phi
    normals = basis.edge_normals()[mesh.tri_edges]  # (T, 3, 2)
    for k in range(3):
        bary = np.full((t, 3), 0.5)
        bary[:, k] = 0.0
        phi = basis.eval_local(tri, bary, 1)
        out[:, 9 + k] = normals[:, k, :1] * phi[:, 1] + normals[:, k, 1:] * phi[:, 2]
    return out


def test_nodality(case):
    # DOF functional i applied to shape function j is delta_ij, on every element.
    basis, tol = case
    m = _dof_functionals(basis)
    assert np.abs(m - np.eye(12)).max() < 10 * tol


def test_derivatives_match_finite_differences(basis):
    mesh = basis.mesh
    rng = np.random.default_rng(0)
    coeffs = rng.standard_normal(basis.ndof)
    # the centroid of each sub-triangle, well inside it
    pts = []
    for k in range(3):
        p = mesh.uv[mesh.tris]
        pts.append((basis.centroid + p[:, (k + 1) % 3] + p[:, (k + 2) % 3]) / 3.0)
    pts = np.concatenate(pts)
    h = 1e-5 * np.tile(np.sqrt(basis.mesh.areas), 3)[:, None]
    d = fem.evaluate(basis, coeffs, pts, derivatives=2)
    fd = np.zeros((len(pts), 5))
    for col, off in ((0, np.array([1.0, 0.0])), (1, np.array([0.0, 1.0]))):
        plus = fem.evaluate(basis, coeffs, pts + h * off, derivatives=1)
        minus = fem.evaluate(basis, coeffs, pts - h * off, derivatives=1)
        fd[:, col] = (plus[:, 0] - minus[:, 0]) / (2 * h[:, 0])
        if col == 0:
            fd[:, 2] = (plus[:, 1] - minus[:, 1]) / (2 * h[:, 0])  # a_uu
            fd[:, 3] = (plus[:, 2] - minus[:, 2]) / (2 * h[:, 0])  # a_uv
        else:
            fd[:, 4] = (plus[:, 2] - minus[:, 2]) / (2 * h[:, 0])  # a_vv
    for col, row in enumerate((1, 2, 3, 4, 5)):
        scale = np.abs(d[:, row]).max()
        assert np.abs(fd[:, col] - d[:, row]).max() < 1e-6 * scale, f"derivative {row}"


def _edge_jumps(basis, coeffs, order):
    """Largest jump of each derivative across interior element edges, relative to its size."""
    mesh = basis.mesh
    interior = np.flatnonzero(mesh.edge_counts == 2)
    owners = np.full((mesh.n_edges, 2), -1)
    flat = mesh.tri_edges.ravel()
    tri_of = np.repeat(np.arange(mesh.n_triangles), 3)
    first = np.full(mesh.n_edges, -1)
    first[flat[::-1]] = tri_of[::-1]
    last = np.full(mesh.n_edges, -1)
    last[flat] = tri_of
    owners[:, 0], owners[:, 1] = first, last
    jumps, scales = [], []
    for s in (0.0, 0.17, 0.5, 0.81, 1.0):
        e = mesh.edges[interior]
        pts = (1 - s) * mesh.uv[e[:, 0]] + s * mesh.uv[e[:, 1]]
        vals = []
        for side in range(2):
            tri = owners[interior, side]
            corners = mesh.uv[mesh.tris[tri]]
            bary = barycentric(pts, corners[:, 0], corners[:, 1], corners[:, 2])
            phi = basis.eval_local(tri, bary, order)
            vals.append(np.einsum("qdj,qj->qd", phi, coeffs[basis.element_dofs[tri]]))
        jumps.append(np.abs(vals[0] - vals[1]).max(axis=0))
        scales.append(np.abs(vals[0]).max(axis=0))
    return np.max(jumps, axis=0) / np.max(scales, axis=0)


@pytest.mark.parametrize("seed", [1, 2])
def test_c1_across_element_edges(case, seed):
    basis, tol = case
    coeffs = np.random.default_rng(seed).standard_normal(basis.ndof)
    jumps = _edge_jumps(basis, coeffs, 2)  # relative to the largest |a|, |a_u|, ... on edges
    assert jumps[:3].max() < tol  # a, a_u, a_v continuous to round-off
    # the test sees jumps when there are some: second derivatives are not continuous
    assert jumps[3:].max() > 1e-2


def test_c1_across_interior_split_edges(case):
    # On the segment centroid -> vertex k both neighbouring sub-triangle cubics agree to C1.
    basis, tol = case
    rng = np.random.default_rng(5)
    coeffs = rng.standard_normal(basis.ndof)
    t = basis.mesh.n_triangles
    tri = np.arange(t)
    worst = 0.0
    for k in range(3):
        for s in (0.2, 0.6, 0.95):
            xi = np.tile(s * _REF_VERTICES[k], (t, 1))
            sides = []
            for sub in ((k + 1) % 3, (k + 2) % 3):
                phi = basis.eval_reference(tri, np.full(t, sub), xi, 1)
                sides.append(np.einsum("qdj,qj->qd", phi, coeffs[basis.element_dofs]))
            rel = np.abs(sides[0] - sides[1]).max(axis=0) / np.abs(sides[0]).max(axis=0)
            worst = max(worst, rel.max())
    assert worst < tol


def _cubic(c):
    def f(u, v):
        return (c[0] + c[1] * u + c[2] * v + c[3] * u * u + c[4] * u * v + c[5] * v * v
                + c[6] * u**3 + c[7] * u * u * v + c[8] * u * v * v + c[9] * v**3)

    def grad(u, v):
        return (c[1] + 2 * c[3] * u + c[4] * v + 3 * c[6] * u * u + 2 * c[7] * u * v + c[8] * v * v,
                c[2] + c[4] * u + 2 * c[5] * v + c[7] * u * u + 2 * c[8] * u * v + 3 * c[9] * v * v)

    def hess(u, v):
        return (2 * c[3] + 6 * c[6] * u + 2 * c[7] * v, c[4] + 2 * c[7] * u + 2 * c[8] * v,
                2 * c[5] + 2 * c[8] * u + 6 * c[9] * v)

    return f, grad, hess


@pytest.mark.parametrize("scale", [1e-4, 1.0, 1e4])
def test_cubics_are_reproduced_at_any_mesh_scale(scale):
    # Every cubic is in the HCT space: its interpolant equals it (value, gradient,
    # Hessian) everywhere, and the scaled local systems keep this exact at any size.
    base = random_mesh(30, seed=7)
    mesh = fem.TriMesh(base.uv * scale, base.tris)
    basis = fem.HCTBasis(mesh)
    rng = np.random.default_rng(11)
    c = rng.standard_normal(10) / scale ** np.array([0, 1, 1, 2, 2, 2, 3, 3, 3, 3])
    f, grad, hess = _cubic(c)
    coeffs = basis.interpolate(f, grad)
    pts = rng.uniform(0, scale, (500, 2))
    d = fem.evaluate(basis, coeffs, pts, derivatives=2)
    u, v = pts.T
    exact = np.stack([f(u, v), *grad(u, v), *hess(u, v)], axis=1)
    for row in range(6):
        order = 0 if row == 0 else (1 if row < 3 else 2)
        tol = 1e-10 * np.abs(exact[:, 0]).max() / scale**order
        assert np.abs(d[:, row] - exact[:, row]).max() < tol, f"row {row}"


def test_edge_normals_are_shared_and_oriented_low_to_high(basis):
    mesh = basis.mesh
    n = basis.edge_normals()
    t = mesh.uv[mesh.edges[:, 1]] - mesh.uv[mesh.edges[:, 0]]
    assert np.allclose(np.linalg.norm(n, axis=1), 1.0)
    assert np.abs(np.einsum("ed,ed->e", n, t)).max() < 1e-12
    # clockwise from the tangent lower -> higher vertex: cross(t, n) < 0
    assert np.all(t[:, 0] * n[:, 1] - t[:, 1] * n[:, 0] < 0)
