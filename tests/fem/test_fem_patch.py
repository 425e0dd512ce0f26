"""Patch tests: polynomials the discrete space contains are reproduced exactly."""

import numpy as np
import pytest
from support.fem import clamped_dofs, random_mesh

from pipeline import fem


def _poly(c):
    """Quadratic + cubic polynomial with its derivatives (a, a_u, a_v, a_uu, a_uv, a_vv)."""

    def d(u, v):
        a = (c[0] + c[1] * u + c[2] * v + c[3] * u * u + c[4] * u * v + c[5] * v * v
             + c[6] * u**3 + c[7] * u * u * v + c[8] * u * v * v + c[9] * v**3)
        au = c[1] + 2 * c[3] * u + c[4] * v + 3 * c[6] * u * u + 2 * c[7] * u * v + c[8] * v * v
        av = c[2] + c[4] * u + 2 * c[5] * v + c[7] * u * u + 2 * c[8] * u * v + 3 * c[9] * v * v
        auu = 2 * c[3] + 6 * c[6] * u + 2 * c[7] * v
        auv = c[4] + 2 * c[7] * u + 2 * c[8] * v
        avv = 2 * c[5] + 2 * c[8] * u + 6 * c[9] * v
        return np.stack([a, au, av, auu, auv, avv])

    return d


@pytest.mark.parametrize("mesh_kind", ["perturbed", "delaunay"])
@pytest.mark.parametrize("degree", [2, 3])
def test_solution_is_exact_for_polynomials(mesh_kind, degree):
    # -alpha lap(w) + beta lap^2(w) = f with w polynomial of degree <= 3 and its
    # clamped boundary data (non-zero prescribed values and gradients): the exact
    # solution lies in the HCT space, so Galerkin returns it to round-off.
    mesh = (fem.square_mesh(6, perturb=0.3, seed=2) if mesh_kind == "perturbed"
            else random_mesh(30, seed=9))
    basis = fem.HCTBasis(mesh)
    rng = np.random.default_rng(degree)
    c = rng.standard_normal(10)
    if degree == 2:
        c[6:] = 0.0
    exact = _poly(c)
    alpha, beta = 0.7, 1.3

    def load(u, v):  # lap^2 of a cubic is 0; lap is linear
        d = exact(u, v)
        return -alpha * (d[3] + d[5])

    system = fem.assemble(basis, alpha=alpha, beta=beta)
    fixed = clamped_dofs(basis)
    interp = basis.interpolate(lambda u, v: exact(u, v)[0],
                               lambda u, v: (exact(u, v)[1], exact(u, v)[2]))
    solver = fem.factorize(system, essential=fixed)
    coeffs = solver.solve(fem.area_load_vector(basis, load), prescribed=interp[solver.fixed])
    assert np.abs(coeffs - interp).max() < 1e-10 * np.abs(interp).max()
    pts = rng.uniform(0, 1, (200, 2))
    got = fem.evaluate(basis, coeffs, pts, derivatives=2)
    want = exact(pts[:, 0], pts[:, 1]).T
    assert np.abs(got - want).max() < 1e-8 * np.abs(want).max()


def test_plate_without_load_keeps_prescribed_linear_field():
    # A pure plate (beta only) with a linear field prescribed on the border
    # stays that plane: linear functions carry no bending energy.
    mesh = fem.square_mesh(5, perturb=0.2, seed=1)
    basis = fem.HCTBasis(mesh)
    f = lambda u, v: 0.3 + 2.0 * u - 1.5 * v  # noqa: E731
    g = lambda u, v: (np.full_like(u, 2.0), np.full_like(u, -1.5))  # noqa: E731
    interp = basis.interpolate(f, g)
    solver = fem.factorize(fem.assemble(basis, beta=2.0), essential=clamped_dofs(basis))
    coeffs = solver.solve(np.zeros(basis.ndof), prescribed=interp[solver.fixed])
    assert np.abs(coeffs - interp).max() < 1e-12
