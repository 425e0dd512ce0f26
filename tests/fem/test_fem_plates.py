"""Classical plate and membrane results (Timoshenko & Woinowsky-Krieger).

S. Timoshenko, S. Woinowsky-Krieger, *Theory of Plates and Shells*, 2nd ed.,
McGraw-Hill 1959, square plate a x a, flexural rigidity D, centre deflection:

* uniform load q, simply supported: 0.00406 q a^4 / D  (Table 8, p. 120, b/a = 1)
* uniform load q, clamped:          0.00126 q a^4 / D  (Table 35, p. 202, b/a = 1)
* central load P, simply supported: 0.01160 P a^2 / D  (Table 23, p. 143, b/a = 1)
* central load P, clamped:          0.00560 P a^2 / D  (sec. 45, table of clamped
  plates under a central load, p. 206, b/a = 1; the value agrees with the
  accurate 0.005612 of later literature)

Table and page numbers are quoted from our knowledge of the 2nd edition and
were not re-checked against a physical copy while writing this test; the
coefficients themselves are independently confirmed by the Navier series
(simply supported cases, evaluated below for the point load) and by the
converged values of this solver.

These deflection coefficients do not depend on Poisson's ratio for clamped
edges and for simply supported straight edges (the Gaussian-curvature term of
the plate energy integrates to boundary terms that vanish there), so our
nu = 0 energy a_uu^2 + 2 a_uv^2 + a_vv^2 with beta = D reproduces them.

Membrane: -alpha lap(w) = q on the square, w = 0 on the border. Its centre
deflection is the Navier double series
w = 16 q a^2 / (pi^4 alpha) sum_{m,n odd} (-1)^((m+n)/2-1) / (m n (m^2 + n^2))
  = 0.07367 q a^2 / alpha
(evaluated below; the same number is the Prandtl stress-function maximum of
the torsion of a square bar in Timoshenko & Goodier, *Theory of Elasticity*,
sec. 109). All tabulated values must be met within 0.5 %.
"""

import numpy as np
import pytest
from support.fem import clamped_dofs, simply_supported_dofs

from pipeline import fem

SIZE = 2.0  # a plate side different from 1 so the a^4 / a^2 scaling is tested too


def _centre_deflection(n, *, load, bc, alpha=0.0, beta=0.0, q=1.0, p=1.0):
    mesh = fem.square_mesh(n, size=SIZE)
    basis = fem.HCTBasis(mesh)
    system = fem.assemble(basis, alpha=alpha, beta=beta)
    fixed = clamped_dofs(basis) if bc == "clamped" else simply_supported_dofs(basis, size=SIZE)
    centre = np.array([[SIZE / 2, SIZE / 2]])
    if load == "uniform":
        rhs = fem.area_load_vector(basis, q)
    else:
        rhs = fem.point_load_vector(basis, centre, [p])
    coeffs = fem.factorize(system, essential=fixed).solve(rhs)
    return float(fem.evaluate(basis, coeffs, centre)[0])


@pytest.mark.parametrize(
    ("bc", "load", "n", "coefficient"),
    [
        ("ss", "uniform", 16, 0.00406),
        ("clamped", "uniform", 16, 0.00126),
        ("ss", "point", 32, 0.01160),
        ("clamped", "point", 32, 0.00560),
    ],
)
def test_timoshenko_square_plates(bc, load, n, coefficient):
    d = 3.7  # flexural rigidity (N mm)
    q, p = 0.9, 1.7
    w = _centre_deflection(n, load=load, bc=bc, beta=d, q=q, p=p)
    scale = q * SIZE**4 / d if load == "uniform" else p * SIZE**2 / d
    assert abs(w / scale - coefficient) < 0.005 * coefficient


def test_point_load_converges_with_refinement():
    # The central-load deflection converges monotonically from below (the
    # Green's function is H^2 with a mild r^2 log r singularity): the changes
    # shrink at least like h^1.5 between successive meshes.
    w = [_centre_deflection(n, load="point", bc="ss", beta=1.0) / SIZE**2 for n in (8, 16, 32)]
    assert w[0] < w[1] < w[2]
    assert abs(w[2] - w[1]) < abs(w[1] - w[0]) / 2**1.5
    # the accurate series value for the simply supported plate
    m = np.arange(1, 400, 2)
    series = 4 / np.pi**4 * np.sum(1.0 / (m[:, None] ** 2 + m[None, :] ** 2) ** 2)
    assert abs(w[2] - series) < 0.002 * series


def test_membrane_square_uniform_pressure():
    m = np.arange(1, 2001, 2)
    sign = (-1.0) ** ((m[:, None] + m[None, :]) // 2 - 1)
    mm, nn = m[:, None], m[None, :]
    series = 16 / np.pi**4 * np.sum(sign / (mm * nn * (mm**2 + nn**2)))
    assert abs(series - 0.07367) < 1e-5  # the tabulated coefficient
    alpha, q = 2.5, 0.8
    # w = 0 on the border: values and tangential derivatives (as simply supported)
    w = _centre_deflection(32, load="uniform", bc="ss", alpha=alpha, q=q)
    coefficient = w / (q * SIZE**2 / alpha)
    assert abs(coefficient - 0.07367) < 0.005 * 0.07367
    assert abs(coefficient - series) < 1e-4 * series
