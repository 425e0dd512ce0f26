"""Vertex normals and areas, once for every stage (pipeline.geometry)."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.errors import GeometryError
from pipeline.geometry import triangle_cross, vertex_areas, vertex_normals

from ._meshes import hull_sphere


def test_sphere_normals_are_radial_and_areas_sum_to_the_surface():
    p, t = hull_sphere()
    n = vertex_normals(p, t)
    np.testing.assert_allclose(np.linalg.norm(n, axis=1), 1.0, atol=1e-12)
    cos = np.einsum("ij,ij->i", n, p / 10.0)
    assert cos.min() > 0.99  # radial to within ~8 degrees on a 2000-point sphere
    a = vertex_areas(p, t)
    total = 0.5 * np.linalg.norm(triangle_cross(p, t), axis=1).sum()
    assert a.sum() == pytest.approx(total, rel=1e-12)
    assert total == pytest.approx(4 * np.pi * 100.0, rel=0.01)  # the polyhedron ~ the sphere


def test_degenerate_vertices_raise_take_their_neighbours_or_get_zero():
    p = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0.5, 0, 0]], float)
    t = np.array([[0, 1, 2], [0, 2, 3], [0, 4, 1]])  # vertex 4 only on a zero-area triangle
    with pytest.raises(GeometryError, match="vertex 4 has no normal"):
        vertex_normals(p, t)
    np.testing.assert_allclose(vertex_normals(p, t, degenerate="neighbours")[4], [0, 0, 1])
    z = vertex_normals(p, t, degenerate="zero")
    np.testing.assert_array_equal(z[4], [0, 0, 0])
    np.testing.assert_allclose(z[:4], np.tile([0, 0, 1.0], (4, 1)))
    # a relative tolerance counts a sliver of 1e-14 mm^2 as degenerate too
    q = p.copy()
    q[4] = [0.5, 1e-14, 0]
    assert np.linalg.norm(vertex_normals(q, t)[4]) == pytest.approx(1.0)
    with pytest.raises(GeometryError):
        vertex_normals(q * 100, t, rel_tol=1e-12)
    with pytest.raises(ValueError, match="degenerate must be one of"):
        vertex_normals(p, t, degenerate="ignore")
