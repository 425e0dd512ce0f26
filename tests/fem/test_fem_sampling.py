"""Point location, evaluation and the subsampled render mesh."""

import numpy as np
import pytest
from support.fem import random_mesh

from pipeline import fem
from pipeline.errors import InputError


def _cubic(u, v):
    return 0.5 - u + 2 * v + u * v - 0.3 * u**3 + 0.7 * u * v * v + v**3


def _cubic_grad(u, v):
    return (-1 + v - 0.9 * u * u + 0.7 * v * v, 2 + u + 1.4 * u * v + 3 * v * v)


def test_locate_returns_containing_triangle():
    mesh = random_mesh(50, seed=8)
    rng = np.random.default_rng(0)
    pts = np.vstack([rng.uniform(0, 1, (300, 2)), mesh.uv, [[1.0, 1.0], [0.0, 0.5]]])
    tri, bary = mesh.locate(pts)
    assert (bary.min(axis=1) >= -1e-9).all()
    back = np.einsum("qk,qkd->qd", bary, mesh.uv[mesh.tris[tri]])
    assert np.abs(back - pts).max() < 1e-12
    with pytest.raises(InputError, match="outside the triangulation"):
        mesh.locate([[1.5, 0.5]])


@pytest.mark.parametrize("level", [1, 2, 4])
def test_render_mesh_is_watertight_and_samples_the_cubic(level):
    mesh = fem.square_mesh(5, perturb=0.25, seed=1)
    basis = fem.HCTBasis(mesh)
    coeffs = np.stack([basis.interpolate(_cubic, _cubic_grad),
                       2 * basis.interpolate(_cubic, _cubic_grad)], axis=1)
    uv, tris, values = fem.sample(basis, coeffs, level)
    n, e, t = mesh.n_vertices, mesh.n_edges, mesh.n_triangles
    assert len(uv) == n + e * (level - 1) + t * (level - 1) * (level - 2) // 2
    assert len(tris) == t * level**2
    assert np.array_equal(uv[:n], mesh.uv)  # render vertex i is mesh vertex i
    # every render vertex used, counter-clockwise triangles, total area preserved
    assert np.array_equal(np.unique(tris), np.arange(len(uv)))
    p = uv[tris]
    area2 = (p[:, 1, 0] - p[:, 0, 0]) * (p[:, 2, 1] - p[:, 0, 1]) - (
        p[:, 1, 1] - p[:, 0, 1]) * (p[:, 2, 0] - p[:, 0, 0])
    assert (area2 > 0).all()
    assert abs(area2.sum() / 2 - 1.0) < 1e-12
    # watertight: the render mesh is a valid triangulation of the same square
    # (interior edges shared by exactly two triangles, same boundary length)
    render = fem.TriMesh(uv, tris)
    b = render.edges[render.boundary_edges]
    assert abs(np.linalg.norm(uv[b[:, 1]] - uv[b[:, 0]], axis=1).sum() - 4.0) < 1e-12
    # values: the interpolated cubic is exact at every render vertex
    assert np.abs(values[:, 0] - _cubic(*uv.T)).max() < 1e-12
    assert np.abs(values[:, 1] - 2 * _cubic(*uv.T)).max() < 1e-12


def test_sampling_matrix_equals_pointwise_evaluation():
    mesh = random_mesh(20, seed=2)
    basis = fem.HCTBasis(mesh)
    coeffs = np.random.default_rng(3).standard_normal((basis.ndof, 3))
    uv, _, mat = fem.sampling_matrix(basis, 3)
    diff = mat @ coeffs - fem.evaluate(basis, coeffs, uv)
    assert np.abs(diff).max() < 1e-10 * np.abs(coeffs).max()


def test_evaluate_shapes_and_derivative_order():
    mesh = fem.square_mesh(3)
    basis = fem.HCTBasis(mesh)
    c = basis.interpolate(_cubic, _cubic_grad)
    pts = np.array([[0.3, 0.4], [0.9, 0.1]])
    assert fem.evaluate(basis, c, pts).shape == (2,)
    d1 = fem.evaluate(basis, c, pts, derivatives=1)
    assert d1.shape == (2, 3)
    assert np.allclose(d1[:, 1:], np.stack(_cubic_grad(*pts.T), axis=1), atol=1e-12)
    assert fem.evaluate(basis, np.stack([c, c], 1), pts, derivatives=2).shape == (2, 6, 2)
    with pytest.raises(InputError, match="derivatives must be 0, 1 or 2"):
        fem.evaluate(basis, c, pts, derivatives=3)
    with pytest.raises(InputError, match="coeffs must have shape"):
        fem.evaluate(basis, c[:-1], pts)
    with pytest.raises(InputError, match="level must be an integer >= 1"):
        fem.sample(basis, c, 0)


def test_vertex_values_are_the_first_dofs():
    mesh = fem.square_mesh(4, perturb=0.2)
    basis = fem.HCTBasis(mesh)
    c = basis.interpolate(_cubic, _cubic_grad)
    assert np.abs(fem.evaluate(basis, c, mesh.uv) - c[: mesh.n_vertices]).max() < 1e-13
    assert np.array_equal(basis.value_dofs, np.arange(mesh.n_vertices))
