"""Vertex normals on real meshes: slivers must not stop a muscle from being placed."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.errors import GeometryError
from pipeline.model import Surface


def test_a_zero_area_triangle_does_not_stop_the_normals():
    # a flat square (normal +z) with one extra vertex on an edge, joined by a zero-area
    # triangle only: marching cubes leaves such slivers on real bone
    p = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0.5, 0, 0]], float)
    t = np.array([[0, 1, 2], [0, 2, 3], [0, 4, 1]])
    s = Surface(p, t)
    assert len(s.surface_triangles) == 2  # the sliver carries no surface
    assert len(s.triangles) == 3  # but stays in the mesh
    np.testing.assert_allclose(s.normals[:4], np.tile([0, 0, 1.0], (4, 1)), atol=1e-12)


def test_a_surface_of_only_degenerate_triangles_is_still_an_error():
    p = np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0]], float)
    with pytest.raises(GeometryError, match="degenerate"):
        _ = Surface(p, np.array([[0, 1, 2]])).normals


def test_a_collapsed_patch_of_bone_gives_no_closest_point():
    # a flat square and, 5 mm away, a patch of three coincident vertices (marching cubes
    # collapses a pinched voxel configuration so): placement queries must still work and
    # land on the square
    p = np.array([[0, 0, 0], [10, 0, 0], [10, 10, 0], [0, 10, 0],
                  [5, 5, 5], [5, 5, 5], [5, 5, 5]], float)
    t = np.array([[0, 1, 2], [0, 2, 3], [4, 5, 6]])
    s = Surface(p, t)
    cp, d, n, _ = s.closest(np.array([[5.0, 5.0, 4.0]]))
    np.testing.assert_allclose(cp[0], [5, 5, 0])
    assert d[0] == pytest.approx(4.0)
    np.testing.assert_allclose(n[0], [0, 0, 1], atol=1e-12)
