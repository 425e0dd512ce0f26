"""The direct solver backends on the FEM's own systems.

CHOLMOD supernodal (scikit-sparse, "cholmod"), CHOLMOD simplicial (cholespy) and
SuperLU ("scipy") must give the same solutions; the backend that factored is
recorded; an explicit backend that is not installed is an InputError, and "auto"
falls back in that order (ParaView's Python has neither optional package). Tests
that need an optional backend call ``require``: skipped locally, failed under CI.
"""

import importlib
import sys

import numpy as np
import pytest
from support.fem import clamped_dofs, simply_supported_dofs

from pipeline import fem
from pipeline.errors import InputError, SolverError
from tests.conftest import require

MODULES = {"cholmod": "sksparse.cholmod", "cholespy": "cholespy"}
WHAT = {
    "cholmod": "scikit-sparse (CHOLMOD supernodal; pip install 'scikit-sparse>=0.4.16,<0.5' "
               "after Debian libsuitesparse-dev)",
    "cholespy": "cholespy",
}
# Measured largest column-wise relative difference between any two backends on these
# systems (cond(K_ff) 1e7 clamped, 3e7 simply supported): 5e-13 and 3e-12. Backward
# stable solvers differ by at most ~cond * eps = 7e-9; a wrong solve differs by O(1).
RTOL = 1e-10


def require_backend(method: str) -> None:
    try:
        importlib.import_module(MODULES[method])
    except ImportError:
        require(WHAT[method], False)


def hide(monkeypatch, *methods: str) -> None:
    """Make the backends' modules unimportable (as where they are not installed)."""
    for m in methods:
        for name in (MODULES[m], MODULES[m].split(".")[0]):
            monkeypatch.setitem(sys.modules, name, None)


@pytest.fixture(scope="module")
def face_system():
    """The benchmark's problem, small: jittered square, membrane + plate with per-element
    alpha, beta, a tissue spring at every vertex."""
    mesh = fem.square_mesh(20, perturb=0.2, seed=1)
    basis = fem.HCTBasis(mesh)
    rng = np.random.default_rng(0)
    system = fem.assemble(
        basis, alpha=rng.uniform(0.01, 0.1, mesh.n_triangles),
        beta=rng.uniform(0.5, 2.0, mesh.n_triangles),
        springs=fem.Springs(mesh.uv, rng.uniform(0.005, 0.02, mesh.n_vertices)))
    return basis, system


def _loads(basis, system, m: int, seed: int) -> np.ndarray:
    """m load cases (ndof, m): point forces of 12 muscle points each plus moved anchors."""
    rng = np.random.default_rng(seed)
    forces = np.zeros((12 * m, m))
    for j in range(m):
        forces[12 * j:12 * (j + 1), j] = rng.standard_normal(12)
    rhs = fem.point_load_vector(basis, rng.uniform(0.05, 0.95, (12 * m, 2)), forces)
    return rhs + fem.spring_rhs(system, rng.standard_normal((len(system.springs.k), m)))


def _rel(a: np.ndarray, b: np.ndarray) -> float:
    a, b = a.reshape(len(a), -1), b.reshape(len(b), -1)
    return float((np.linalg.norm(a - b, axis=0) / np.linalg.norm(b, axis=0)).max())


@pytest.mark.parametrize("boundary", ["clamped", "simply_supported"])
@pytest.mark.parametrize("columns", [1, 40])
def test_cholmod_equals_cholespy_and_superlu(face_system, boundary, columns):
    require_backend("cholmod")
    require_backend("cholespy")
    basis, system = face_system
    # sorted: ``prescribed`` is in the order of Factorization.fixed
    fixed = np.unique(clamped_dofs(basis) if boundary == "clamped"
                      else simply_supported_dofs(basis))
    rhs = _loads(basis, system, columns, seed=columns)
    g = np.random.default_rng(7).standard_normal((len(fixed), columns))  # moved essential DOFs
    if columns == 1:
        rhs, g = rhs[:, 0], g[:, 0]
    sols = {}
    for method in ("cholmod", "cholespy", "scipy"):
        solver = fem.factorize(system, essential=fixed, method=method)
        np.testing.assert_array_equal(solver.fixed, fixed)
        sols[method] = solver.solve(rhs, prescribed=g)
        assert sols[method].shape == rhs.shape
    x = sols["cholmod"]
    assert _rel(x, sols["cholespy"]) < RTOL
    assert _rel(x, sols["scipy"]) < RTOL
    # and it is the solution: essential DOFs as prescribed, K_ff x_f = F_f - K_fc g
    free = np.setdiff1d(np.arange(basis.ndof), fixed)
    np.testing.assert_array_equal(x[fixed], g)
    k = system.matrix.tocsr()
    b = rhs[free] - k[free][:, fixed] @ g
    assert _rel(k[free][:, free] @ x[free], b) < 1e-10


@pytest.mark.parametrize("method", ["cholmod", "cholespy", "scipy"])
@pytest.mark.parametrize("columns", [1, 7])
def test_overwrite_rhs_writes_the_same_solution_into_the_loads(face_system, method, columns):
    if method != "scipy":  # SuperLU is scipy's, always there
        require_backend(method)
    basis, system = face_system
    fixed = np.unique(clamped_dofs(basis))
    solver = fem.factorize(system, essential=fixed, method=method)
    rhs = _loads(basis, system, columns, seed=11)
    g = np.random.default_rng(5).standard_normal((len(fixed), columns))
    if columns == 1:
        rhs, g = rhs[:, 0].copy(), g[:, 0]
    for prescribed in (None, g):
        kept = rhs.copy()
        want = solver.solve(kept, prescribed=prescribed)
        np.testing.assert_array_equal(kept, rhs)  # not overwritten unless asked
        loads = rhs.copy()
        got = solver.solve(loads, prescribed=prescribed, overwrite_rhs=True)
        assert np.shares_memory(got, loads)
        np.testing.assert_array_equal(got, want)
        np.testing.assert_array_equal(got[fixed], 0.0 if prescribed is None else g)
    # a load that is not float64 C-ordered is converted, and left as it is
    loads = np.asfortranarray(rhs.reshape(len(rhs), -1)).astype(np.float32)
    before = loads.copy()
    got = solver.solve(loads, overwrite_rhs=True)
    assert not np.shares_memory(got, loads)
    np.testing.assert_array_equal(loads, before)


def test_cholmod_block_is_one_call_and_equals_column_solves(face_system):
    require_backend("cholmod")
    basis, system = face_system
    solver = fem.factorize(system, essential=clamped_dofs(basis), method="cholmod")
    rhs = _loads(basis, system, 40, seed=3)
    calls = []

    class Counting:
        def __init__(self, factor):
            self.factor = factor

        def solve_A(self, b):  # noqa: N802 (scikit-sparse's name)
            calls.append(b.shape)
            return self.factor.solve_A(b)

    solver._cholmod = Counting(solver._cholmod)
    block = solver.solve(rhs)
    assert calls == [(len(solver.free), 40)]
    singles = np.stack([solver.solve(rhs[:, j]) for j in range(40)], axis=1)
    assert _rel(block, singles) < 1e-13  # measured 2e-15: same factor, BLAS-3 vs BLAS-2 order


@pytest.mark.parametrize("method", ["cholmod", "cholespy", "scipy"])
def test_method_is_recorded(face_system, method):
    if method != "scipy":
        require_backend(method)
    basis, system = face_system
    solver = fem.factorize(system, essential=clamped_dofs(basis), method=method)
    assert solver.method == {"scipy": "scipy-splu"}.get(method, method)
    assert solver.factor_seconds > 0


def test_auto_takes_cholmod_when_installed(face_system):
    require_backend("cholmod")
    basis, system = face_system
    assert fem.factorize(system, essential=clamped_dofs(basis)).method == "cholmod"


def test_auto_falls_back_in_order(face_system, monkeypatch):
    basis, system = face_system
    fixed = clamped_dofs(basis)
    rhs = _loads(basis, system, 3, seed=5)
    hide(monkeypatch, "cholmod")
    x_cholespy = None
    try:
        importlib.import_module("cholespy")
    except ImportError:
        pass  # as on ParaView's Python: straight to SuperLU below
    else:
        solver = fem.factorize(system, essential=fixed)
        assert solver.method == "cholespy"
        x_cholespy = solver.solve(rhs)
    hide(monkeypatch, "cholespy")
    solver = fem.factorize(system, essential=fixed)
    assert solver.method == "scipy-splu"
    x = solver.solve(rhs)
    free = solver.free
    k = system.matrix.tocsr()[free][:, free]
    assert _rel(k @ x[free], rhs[free]) < 1e-10
    if x_cholespy is not None:
        assert _rel(x, x_cholespy) < RTOL


NOT_INSTALLED = {
    "cholmod": "method='cholmod' but scikit-sparse .* is not installed.*libsuitesparse-dev",
    "cholespy": "method='cholespy' but cholespy is not installed",
}


@pytest.mark.parametrize("method", sorted(NOT_INSTALLED))
def test_explicit_method_not_installed_is_an_input_error(face_system, monkeypatch, method):
    basis, system = face_system
    hide(monkeypatch, method)
    with pytest.raises(InputError, match=NOT_INSTALLED[method]):
        fem.factorize(system, essential=clamped_dofs(basis), method=method)


def test_unknown_method_names_the_choices(face_system):
    _, system = face_system
    with pytest.raises(InputError, match="'auto', 'cholmod', 'cholespy', 'scipy', got 'mkl'"):
        fem.factorize(system, method="mkl")


def test_cholmod_refuses_a_singular_plate():
    # One spring fixes one value; the plate keeps the two tilts: K is singular.
    require_backend("cholmod")
    basis = fem.HCTBasis(fem.square_mesh(3))
    system = fem.assemble(basis, beta=1.0, springs=fem.Springs([[0.5, 0.5]], [1.0]))
    with pytest.raises(SolverError, match="singular|positive definite"):
        fem.factorize(system, method="cholmod")
