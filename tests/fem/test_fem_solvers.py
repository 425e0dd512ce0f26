"""Solvers, springs, superposition, singular systems and input validation."""

import numpy as np
import pytest
import scipy.sparse as sp
from support.fem import clamped_dofs

from pipeline import fem
from pipeline.errors import GeometryError, InputError, SolverError


@pytest.fixture(scope="module")
def plate():
    mesh = fem.square_mesh(10, perturb=0.25, seed=3)
    basis = fem.HCTBasis(mesh)
    rng = np.random.default_rng(0)
    springs = fem.Springs(rng.uniform(0, 1, (60, 2)), rng.uniform(0.5, 2.0, 60))
    alpha = rng.uniform(0.5, 2.0, mesh.n_triangles)
    beta = rng.uniform(0.5, 2.0, mesh.n_triangles)
    system = fem.assemble(basis, alpha=alpha, beta=beta, springs=springs)
    return basis, system


def test_superposition(plate):
    basis, system = plate
    rng = np.random.default_rng(1)
    solver = fem.factorize(system, essential=clamped_dofs(basis))
    loads = [
        fem.point_load_vector(basis, rng.uniform(0, 1, (7, 2)), rng.standard_normal((7, 3))),
        fem.area_load_vector(basis, lambda u, v: np.stack([u, v * v, np.sin(u)], axis=1)),
        fem.spring_rhs(system, rng.standard_normal((60, 3))),
    ]
    weights = [0.7, -1.3, 2.1]
    sols = [solver.solve(f) for f in loads]
    combined = solver.solve(sum(w * f for w, f in zip(weights, loads, strict=True)))
    expected = sum(w * s for w, s in zip(weights, sols, strict=True))
    assert np.linalg.norm(combined - expected) < 1e-10 * np.linalg.norm(expected)


def test_many_right_hand_sides_match_single_solves(plate):
    basis, system = plate
    solver = fem.factorize(system, essential=clamped_dofs(basis))
    rhs = np.random.default_rng(2).standard_normal((basis.ndof, 5))
    block = solver.solve(rhs)
    for j in range(5):
        single = solver.solve(rhs[:, j])
        assert np.abs(block[:, j] - single).max() <= 1e-12 * np.abs(block).max()


def test_direct_solvers_agree_and_residual_is_small(plate):
    basis, system = plate
    fixed = clamped_dofs(basis)
    rhs = fem.point_load_vector(basis, [[0.31, 0.62]], [[1.0, -2.0]])
    a = fem.factorize(system, essential=fixed, method="cholespy").solve(rhs)
    b = fem.factorize(system, essential=fixed, method="scipy").solve(rhs)
    assert np.abs(a - b).max() < 1e-10 * np.abs(a).max()
    free = np.setdiff1d(np.arange(basis.ndof), fixed)
    k = system.matrix[free][:, free]
    assert np.linalg.norm(k @ a[free] - rhs[free]) < 1e-10 * np.linalg.norm(rhs)


def test_springs_only_square_system_closed_form():
    # One element (12 DOFs) and 12 springs at generic points: P is square and
    # invertible, so equilibrium k_s (a(p_s) - d_s) = f_s holds spring by spring:
    # a(p_s) = d_s + f_s / k_s exactly.
    mesh = fem.TriMesh([[0.0, 0.0], [2.0, 0.2], [0.5, 1.5]], [[0, 1, 2]])
    basis = fem.HCTBasis(mesh)
    rng = np.random.default_rng(4)
    bary = rng.dirichlet(np.ones(3), 12)
    pts = bary @ mesh.uv
    k = rng.uniform(0.5, 3.0, 12)
    d = rng.standard_normal((12, 3))
    f = rng.standard_normal((12, 3))
    system = fem.assemble(basis, springs=fem.Springs(pts, k))
    assert np.linalg.cond(system.spring_matrix.toarray()) < 1e8
    solver = fem.factorize(system)
    coeffs = solver.solve(fem.spring_rhs(system, d) + fem.point_load_vector(basis, pts, f))
    got = fem.evaluate(basis, coeffs, pts)
    assert np.abs(got - (d + f / k[:, None])).max() < 1e-9


def test_springs_only_reproduce_a_cubic_anchor_field():
    # Springs only, many anchors moved by a cubic field: the energy minimum is 0
    # and is reached by the cubic itself (it is in the HCT space).
    mesh = fem.square_mesh(4, perturb=0.2, seed=5)
    basis = fem.HCTBasis(mesh)
    rng = np.random.default_rng(6)
    pts = rng.uniform(0, 1, (600, 2))
    cubic = lambda u, v: 1 + u - 2 * v + u * v + 0.5 * u**3 - v**3  # noqa: E731
    system = fem.assemble(basis, springs=fem.Springs(pts, rng.uniform(1, 2, 600)))
    coeffs = fem.factorize(system).solve(fem.spring_rhs(system, cubic(*pts.T)))
    q = rng.uniform(0, 1, (100, 2))
    assert np.abs(fem.evaluate(basis, coeffs, q) - cubic(*q.T)).max() < 1e-10


def test_moved_anchors_translate_the_surface_rigidly(plate):
    # All anchors moved by the same vector: a = d everywhere costs no membrane,
    # plate or spring energy, so it is the solution (moved bone, no boundary).
    basis, system = plate
    d = np.array([0.5, -1.0, 2.0])
    coeffs = fem.factorize(system).solve(fem.spring_rhs(system, np.tile(d, (60, 1))))
    n = basis.mesh.n_vertices
    assert np.abs(coeffs[:n] - d).max() < 1e-10
    assert np.abs(coeffs[n:]).max() < 1e-10  # gradients and normal derivatives vanish


def test_singular_without_boundary_or_springs():
    basis = fem.HCTBasis(fem.square_mesh(3))
    system = fem.assemble(basis, alpha=1.0, beta=1.0)
    with pytest.raises(SolverError, match="connected part 0"):
        fem.factorize(system)


def test_singular_second_component_is_named():
    a = fem.square_mesh(2)
    uv = np.vstack([a.uv, a.uv + [3.0, 0.0]])
    tris = np.vstack([a.tris, a.tris + len(a.uv)])
    mesh = fem.TriMesh(uv, tris)
    basis = fem.HCTBasis(mesh)
    mask = np.zeros(mesh.n_vertices, dtype=bool)
    mask[: len(a.uv)] = True
    system = fem.assemble(basis, beta=1.0)
    with pytest.raises(SolverError, match=f"containing vertex {len(a.uv)}"):
        fem.factorize(system, essential=fem.essential_dofs(basis, mask))


def _two_squares():
    a = fem.square_mesh(2)
    mesh = fem.TriMesh(np.vstack([a.uv, a.uv + [3.0, 0.0]]),
                       np.vstack([a.tris, a.tris + len(a.uv)]))
    return fem.HCTBasis(mesh), len(a.uv)


def test_springs_anchor_only_their_own_component():
    # membrane only: one spring per part holds it. A spring inside a triangle of the first
    # square, one at a vertex of the second with k = 0: the second part is not anchored.
    basis, n0 = _two_squares()
    first_inside, second_vertex = [0.3, 0.2], [3.0 + 0.5, 0.5]
    system = fem.assemble(basis, alpha=1.0,
                          springs=fem.Springs([first_inside, second_vertex], [1.0, 0.0]))
    with pytest.raises(SolverError, match=f"connected part 1 .*containing vertex {n0}"):
        fem.factorize(system)
    # with k > 0 at the second part's vertex, or a spring inside its triangle, both are held
    for second in (second_vertex, [3.7, 0.9]):
        system = fem.assemble(basis, alpha=1.0,
                              springs=fem.Springs([first_inside, second], [1.0, 2.0]))
        a = fem.factorize(system).solve(fem.spring_rhs(system, np.array([[1.0], [-2.0]])))
        n = basis.mesh.n_vertices
        assert np.allclose(a[:n0], 1.0) and np.allclose(a[n0:n], -2.0)


@pytest.mark.parametrize("method", ["cholespy", "scipy"])
def test_plate_held_by_one_spring_is_singular(method):
    # One spring fixes one value; the plate still has the two tilts: singular.
    basis = fem.HCTBasis(fem.square_mesh(3))
    system = fem.assemble(basis, beta=1.0, springs=fem.Springs([[0.5, 0.5]], [1.0]))
    with pytest.raises(SolverError, match="singular|positive definite"):
        fem.factorize(system, method=method)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"alpha": -1.0}, "alpha must be finite and >= 0"),
        ({"beta": np.nan}, "beta must be finite and >= 0"),
        ({"alpha": np.ones(3)}, "alpha must be a scalar or have shape"),
    ],
)
def test_invalid_stiffness_parameters(kwargs, match):
    basis = fem.HCTBasis(fem.square_mesh(2))
    with pytest.raises(InputError, match=match):
        fem.assemble(basis, **kwargs)


def test_invalid_springs():
    with pytest.raises(InputError, match=r"Springs.k must be finite and >= 0, got -2.0 at index 1"):
        fem.Springs([[0.1, 0.1], [0.2, 0.2]], [1.0, -2.0])
    with pytest.raises(InputError, match="Springs.k must be finite"):
        fem.Springs([[0.1, 0.1]], [np.inf])
    with pytest.raises(InputError, match=r"points_uv must have shape \(S, 2\)"):
        fem.Springs(np.zeros((3, 3)), 1.0)


def test_flipped_and_degenerate_triangles_are_named():
    uv = [[0, 0], [1, 0], [0, 1], [1, 1]]
    with pytest.raises(GeometryError, match="triangle 1 .* flipped"):
        fem.TriMesh(uv, [[0, 1, 2], [1, 2, 3]])
    with pytest.raises(GeometryError, match="triangle 0 .* degenerate"):
        fem.TriMesh([[0, 0], [1, 0], [2, 0]], [[0, 1, 2]])
    with pytest.raises(InputError, match="non-finite coordinate at vertex 2"):
        fem.TriMesh([[0, 0], [1, 0], [np.nan, 1]], [[0, 1, 2]])
    with pytest.raises(InputError, match="indices must lie in"):
        fem.TriMesh(uv, [[0, 1, 4]])


def test_solve_validates_shapes(plate):
    basis, system = plate
    solver = fem.factorize(system, essential=clamped_dofs(basis))
    with pytest.raises(InputError, match="rhs must have shape"):
        solver.solve(np.zeros(basis.ndof + 1))
    with pytest.raises(InputError, match="prescribed must have shape"):
        solver.solve(np.zeros(basis.ndof), prescribed=np.zeros(3))


# -- conjugate gradients with incomplete Cholesky ---------------------------------------

@pytest.fixture(scope="module")
def reduced():
    mesh = fem.square_mesh(6, perturb=0.2, seed=0)
    basis = fem.HCTBasis(mesh)
    system = fem.assemble(basis, beta=1.0)
    fixed = clamped_dofs(basis)
    free = np.setdiff1d(np.arange(basis.ndof), fixed)
    k = system.matrix[free][:, free].tocsr()
    b = fem.area_load_vector(basis, 1.0)[free]
    return k, b


@pytest.mark.parametrize("ordering", ["rcm", "natural"])
def test_fast_incomplete_cholesky_equals_reference(reduced, ordering):
    k, _ = reduced
    ref = fem.incomplete_cholesky(k, shift=0.1, ordering=ordering, reference=True)
    fast = fem.incomplete_cholesky(k, shift=0.1, ordering=ordering)
    assert abs(ref.lower - fast.lower).max() < 1e-12 * abs(ref.lower).max()
    # IC(0): the factor keeps exactly the pattern of tril(A)
    low = sp.tril(k[fast.perm][:, fast.perm]).tocsr()
    assert fast.lower.nnz == low.nnz
    # and L L^T equals the shifted A on that pattern
    llt = (fast.lower @ fast.lower.T).tocsr()
    target = (low + sp.diags(0.1 * low.diagonal())).tocsr()
    mask = low.copy()
    mask.data[:] = 1.0
    diff = (llt.multiply(mask) - target).tocsr()
    assert abs(diff).max() < 1e-10 * abs(target).max()


def test_plain_ic0_breaks_down_on_the_plate(reduced):
    # Documented behaviour on this fourth-order problem: a negative pivot.
    k, _ = reduced
    for ref in (True, False):
        with pytest.raises(SolverError, match="breakdown"):
            fem.incomplete_cholesky(k, shift=0.0, reference=ref)


def test_pcg_with_shifted_ic_converges_to_the_direct_solution(reduced):
    k, b = reduced
    x_direct = sp.linalg.spsolve(k.tocsc(), b)
    prec = fem.incomplete_cholesky(k, shift=0.1)
    res = fem.pcg(k, b, preconditioner=prec, tol=1e-10)
    plain = fem.pcg(k, b, tol=1e-10)
    assert res.converged and plain.converged
    assert res.residual[0] < 1e-9
    assert np.linalg.norm(res.x - x_direct) < 1e-7 * np.linalg.norm(x_direct)
    assert res.iterations[0] < plain.iterations[0] / 3


def test_essential_dofs_groups_and_validation():
    mesh = fem.square_mesh(3)  # odd n: two corner triangles have all vertices on the border
    basis = fem.HCTBasis(mesh)
    mask = mesh.boundary_vertices()
    n, nb = mesh.n_vertices, int(mask.sum())
    clamped = fem.essential_dofs(basis, mask)
    full = mask[mesh.tris].all(axis=1)
    region_edges = np.union1d(mesh.boundary_edges, mesh.tri_edges[full].ravel())
    # value, a_u, a_v of each border vertex and the normal DOF of each edge bounding the region
    assert len(clamped) == 3 * nb + len(region_edges)
    # a chord between two masked vertices across free triangles stays free
    ring = np.zeros(n, dtype=bool)
    e = mesh.edges[np.flatnonzero(mesh.edge_counts == 2)[0]]
    ring[e] = True
    assert len(fem.essential_dofs(basis, ring, components=["normal"])) == 0
    assert np.array_equal(fem.essential_dofs(basis, mask, components=["du"]), n + np.flatnonzero(mask))
    with pytest.raises(InputError, match="vertex_mask must be a boolean array"):
        fem.essential_dofs(basis, mask.astype(int))
    with pytest.raises(InputError, match="components must be among"):
        fem.essential_dofs(basis, mask, components=["slope"])


def test_unused_vertex_and_folded_mesh_are_rejected():
    with pytest.raises(InputError, match="vertex 3 is used by no triangle"):
        fem.TriMesh([[0, 0], [1, 0], [0, 1], [5, 5]], [[0, 1, 2]])
    # two counter-clockwise triangles stacked on the same edge direction (a fold)
    with pytest.raises(GeometryError, match="folded|more than two"):
        fem.TriMesh([[0, 0], [1, 0], [0, 1], [0.2, 0.5]], [[0, 1, 2], [0, 1, 3]])
