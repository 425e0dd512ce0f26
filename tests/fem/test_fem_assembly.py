"""Element and global stiffness: exact integration, kernels, symmetry, load vectors."""

import numpy as np
import pytest
from support.fem import random_mesh

from pipeline import fem


def _cubic(c):
    f = lambda u, v: (c[0] + c[1] * u + c[2] * v + c[3] * u * u + c[4] * u * v  # noqa: E731
                      + c[5] * v * v + c[6] * u**3 + c[7] * u * u * v + c[8] * u * v * v + c[9] * v**3)
    g = lambda u, v: (c[1] + 2 * c[3] * u + c[4] * v + 3 * c[6] * u * u + 2 * c[7] * u * v  # noqa: E731
                      + c[8] * v * v,
                      c[2] + c[4] * u + 2 * c[5] * v + c[7] * u * u + 2 * c[8] * u * v
                      + 3 * c[9] * v * v)
    h = lambda u, v: (2 * c[3] + 6 * c[6] * u + 2 * c[7] * v,  # noqa: E731
                      c[4] + 2 * c[7] * u + 2 * c[8] * v, 2 * c[5] + 2 * c[8] * u + 6 * c[9] * v)
    return f, g, h


@pytest.mark.parametrize(("mesh_kind", "tol"), [("perturbed", 1e-12), ("delaunay", 1e-9)])
def test_energy_of_a_cubic_is_integrated_exactly(mesh_kind, tol):
    # a^T K a for the interpolant of a cubic p equals
    # int alpha |grad p|^2 + beta (p_uu^2 + 2 p_uv^2 + p_vv^2) over the unit square,
    # computed here with a tensor Gauss rule exact for these quartics.
    mesh = fem.square_mesh(4, perturb=0.3, seed=7) if mesh_kind == "perturbed" else random_mesh(25, 4)
    basis = fem.HCTBasis(mesh)
    alpha, beta = 0.6, 1.7
    system = fem.assemble(basis, alpha=alpha, beta=beta)
    f, g, h = _cubic(np.random.default_rng(1).standard_normal(10))
    a = basis.interpolate(f, g)
    x, w = np.polynomial.legendre.leggauss(5)
    x, w = 0.5 * (x + 1), 0.5 * w
    uu, vv = np.meshgrid(x, x)
    ww = np.outer(w, w)
    gu, gv = g(uu, vv)
    huu, huv, hvv = h(uu, vv)
    exact = np.sum(ww * (alpha * (gu**2 + gv**2) + beta * (huu**2 + 2 * huv**2 + hvv**2)))
    # (round-off grows with the slivers of the random Delaunay mesh)
    assert abs(a @ (system.matrix @ a) - exact) < tol * exact


def test_element_kernels_and_symmetry():
    # plate only: affine functions cost nothing; membrane: constants cost nothing;
    # every K_e is symmetric positive semi-definite.
    mesh = random_mesh(10, 2)
    basis = fem.HCTBasis(mesh)
    t = mesh.n_triangles
    funcs = {
        "1": (lambda u, v: np.ones_like(u), lambda u, v: (0 * u, 0 * v)),
        "u": (lambda u, v: u, lambda u, v: (np.ones_like(u), 0 * u)),
        "v": (lambda u, v: v, lambda u, v: (0 * u, np.ones_like(u))),
    }
    dofs = {name: basis.interpolate(*fg)[basis.element_dofs] for name, fg in funcs.items()}
    for alpha, beta, kernel in ((0.0, 1.0, "1uv"), (1.0, 0.0, "1"), (1.0, 1.0, "1")):
        k = fem.element_matrices(basis, np.full(t, alpha), np.full(t, beta))
        scale = np.abs(k).max(axis=(1, 2))
        assert (np.abs(k - k.transpose(0, 2, 1)).max(axis=(1, 2)) < 1e-12 * scale).all()
        assert (np.linalg.eigvalsh(k)[:, 0] > -1e-10 * scale).all()
        for name in kernel:
            d = dofs[name]
            assert (np.abs(np.einsum("tij,tj->ti", k, d)).max(axis=1)
                    < 1e-10 * scale * np.abs(d).max(axis=1)).all()
    # and a linear function does cost membrane energy
    k = fem.element_matrices(basis, np.ones(t), np.zeros(t))
    assert (np.einsum("ti,tij,tj->t", dofs["u"], k, dofs["u"]) > 0).all()


def test_area_load_integrates_polynomials_exactly():
    # 1^T-like check: the load vector of q paired with the interpolant of a cubic p
    # is int q p; with q = 1 + u this is a polynomial integral over the square.
    mesh = fem.square_mesh(3, perturb=0.25, seed=2)
    basis = fem.HCTBasis(mesh)
    f, g, _ = _cubic(np.arange(1.0, 11.0) / 10)
    a = basis.interpolate(f, g)
    load = fem.area_load_vector(basis, lambda u, v: 1.0 + u)
    x, w = np.polynomial.legendre.leggauss(4)
    x, w = 0.5 * (x + 1), 0.5 * w
    uu, vv = np.meshgrid(x, x)
    exact = np.sum(np.outer(w, w) * (1.0 + uu) * f(uu, vv))
    assert abs(load @ a - exact) < 1e-12 * abs(exact)
    # a constant load: total force = q * area on the value DOFs of a constant field
    ones = basis.interpolate(lambda u, v: np.ones_like(u), lambda u, v: (0 * u, 0 * v))
    assert abs(fem.area_load_vector(basis, 2.5) @ ones - 2.5) < 1e-12


def test_point_load_is_work_conjugate():
    # F = P^T f: F . a equals sum_i f_i a(p_i) for any DOF vector.
    mesh = random_mesh(20, 6)
    basis = fem.HCTBasis(mesh)
    rng = np.random.default_rng(3)
    pts = rng.uniform(0, 1, (9, 2))
    f = rng.standard_normal((9, 2))
    a = rng.standard_normal((basis.ndof, 2))
    work = np.sum(f * fem.evaluate(basis, a, pts))
    assert abs(np.sum(fem.point_load_vector(basis, pts, f) * a) - work) < 1e-12 * np.abs(work) + 1e-12


def test_evaluation_at_vertices_is_the_nodal_value_and_matches_the_located_evaluation():
    """At a mesh vertex the HCT field is the vertex's value DOF: the shortcut's rows are unit
    rows, equal to evaluating the element there; points elsewhere are located as before."""
    mesh = random_mesh(40, 11)
    basis = fem.HCTBasis(mesh)
    rng = np.random.default_rng(5)
    a = rng.standard_normal((basis.ndof, 3))
    idx = rng.permutation(mesh.n_vertices)[:25]
    inside = rng.uniform(0.05, 0.95, (10, 2))
    nudged = mesh.uv[idx[:5]] + 1e-9  # near a vertex, not on it
    pts = np.vstack([mesh.uv[idx], inside, nudged])
    p = fem.evaluation_matrix(basis, pts)
    assert np.array_equal(p[:25].toarray(), np.eye(basis.ndof)[basis.value_dofs[idx]])
    # the same rows by locating every point in its triangle and evaluating the element
    tri, bary = mesh.locate(pts)
    vals = basis.eval_local(tri, bary, 0)[:, 0]
    located = np.einsum("qk,qkc->qc", vals, a[basis.element_dofs[tri]])
    assert np.abs(p @ a - located).max() < 1e-12
    assert np.abs(p[25:] @ a - located[25:]).max() < 1e-14  # identical path off the vertices
    assert np.abs((p @ a)[:25] - a[idx]).max() == 0.0
