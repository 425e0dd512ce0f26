"""Jaw rotation of AUs 25-27: the anchor displacements."""

from types import SimpleNamespace

import numpy as np
import pytest

from pipeline import facs as F


def test_jaw_opening_rotates_the_mandible_anchors_about_the_hinge():
    # a point 10 mm in front of (-y) and level with the axis, 90 degrees about +x: goes down
    jaw = F.JawModel(np.array([[0.0, -10.0, 0.0]]), np.array([True]), np.zeros(3),
                     np.array([2.0, 0, 0]))
    np.testing.assert_allclose(jaw.anchor_displacements(90.0), [[0.0, 10.0, -10.0]],
                               atol=1e-12)
    # small angle: |d| = 2 r sin(theta / 2), and points on the axis stay
    jaw = F.JawModel(np.array([[5.0, 1, 2], [9, 1, -60]]), np.array([True, True]),
                     np.array([5.0, 1, 2]), np.array([1.0, 0, 0]))
    d = jaw.anchor_displacements(1.0)
    np.testing.assert_allclose(d[0], 0, atol=1e-12)
    assert np.linalg.norm(d[1]) == pytest.approx(2 * 62 * np.sin(np.radians(0.5)), rel=1e-12)


def test_jaw_model_moves_mandible_anchors_only():
    tissue = SimpleNamespace(anchor=np.array([[0.0, -90, -90], [0, -90, 10]]),
                             segment=np.array([1, 0]))
    jaw = F.JawModel.from_tissue(tissue, [0, -3, -26], [1, 0, 0])
    d = jaw.anchor_displacements(10.0)
    assert d[0, 2] < 0 and d[0, 1] > 0  # chin: down and back (LPS)
    np.testing.assert_array_equal(d[1], 0.0)
