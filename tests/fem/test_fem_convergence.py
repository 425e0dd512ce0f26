"""Convergence on manufactured solutions (scikit-fem style: rate bands and absolute bounds).

Expected orders for a cubic C1 element on a smooth solution (Ciarlet 1978,
sec. 6.1, HCT interpolation error, with
the Aubin-Nitsche duality argument for the L2 and H1 norms):
|e|_H2 = O(h^2), |e|_H1 = O(h^3), ||e||_L2 = O(h^4).
"""

import numpy as np
import pytest
from support.fem import clamped_dofs, error_norms, fitted_rate, simply_supported_dofs

from pipeline import fem

PI = np.pi


def clamped_solution(u, v):
    """w = sin^2(pi u) sin^2(pi v): w = grad w = 0 on the border of the unit square."""
    su, sv = np.sin(PI * u) ** 2, np.sin(PI * v) ** 2
    du, dv = PI * np.sin(2 * PI * u), PI * np.sin(2 * PI * v)  # d/du sin^2(pi u)
    ddu, ddv = 2 * PI**2 * np.cos(2 * PI * u), 2 * PI**2 * np.cos(2 * PI * v)
    return np.stack([su * sv, du * sv, su * dv, ddu * sv, du * dv, su * ddv])


def clamped_load(alpha, beta):
    def q(u, v):
        su, sv = np.sin(PI * u) ** 2, np.sin(PI * v) ** 2
        cu, cv = np.cos(2 * PI * u), np.cos(2 * PI * v)
        lap = 2 * PI**2 * (cu * sv + su * cv)
        bilap = -8 * PI**4 * (cu * sv + su * cv) + 8 * PI**4 * cu * cv
        return -alpha * lap + beta * bilap

    return q


def ss_solution(u, v):
    """w = sin(pi u) sin(pi v): w = 0 and w_nn = 0 (free moment, nu = 0) on the border."""
    s, t = np.sin(PI * u), np.sin(PI * v)
    c, d = np.cos(PI * u), np.cos(PI * v)
    return np.stack([s * t, PI * c * t, PI * s * d, -PI**2 * s * t, PI**2 * c * d, -PI**2 * s * t])


def ss_load(alpha, beta):
    return lambda u, v: (2 * PI**2 * alpha + 4 * PI**4 * beta) * np.sin(PI * u) * np.sin(PI * v)


CASES = {
    "biharmonic-clamped": (clamped_solution, clamped_load(0.0, 1.0), "clamped", 0.0, 1.0),
    "mixed-clamped": (clamped_solution, clamped_load(10.0, 1.0), "clamped", 10.0, 1.0),
    "biharmonic-ss": (ss_solution, ss_load(0.0, 1.0), "ss", 0.0, 1.0),
    "mixed-ss": (ss_solution, ss_load(10.0, 1.0), "ss", 10.0, 1.0),
}
# (lower, upper) bands of the fitted rates and absolute bounds on the finest mesh
RATES = {"L2": (3.7, 4.3), "H1": (2.8, 3.2), "H2": (1.85, 2.15)}


def _errors(case, n, perturb):
    exact, load, bc, alpha, beta = CASES[case]
    mesh = fem.square_mesh(n, perturb=perturb, seed=n)
    basis = fem.HCTBasis(mesh)
    system = fem.assemble(basis, alpha=alpha, beta=beta)
    fixed = clamped_dofs(basis) if bc == "clamped" else simply_supported_dofs(basis)
    coeffs = fem.factorize(system, essential=fixed).solve(fem.area_load_vector(basis, load))
    return error_norms(basis, coeffs, exact)


@pytest.mark.parametrize("perturb", [0.0, 0.25])
@pytest.mark.parametrize("case", sorted(CASES))
def test_convergence_rates(case, perturb):
    ns = [4, 8, 16, 32]
    errs = [_errors(case, n, perturb) for n in ns]
    h = 1.0 / np.array(ns)
    for norm, (lo, hi) in RATES.items():
        e = np.array([x[norm] for x in errs])
        rate = fitted_rate(h[1:], e[1:])
        assert lo < rate < hi, f"{norm} rate {rate:.2f} outside ({lo}, {hi}); errors {e}"
    # absolute bounds on the finest mesh (h = 1/32), a few times the observed error
    assert errs[-1]["L2"] < 2e-5
    assert errs[-1]["H1"] < 5e-4
    assert errs[-1]["H2"] < 1e-1
