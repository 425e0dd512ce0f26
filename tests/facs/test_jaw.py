"""Jaw rotation of AUs 25-27: the anchor displacements."""

from types import SimpleNamespace

import numpy as np
import pytest

from pipeline import facs as F
from pipeline.errors import InputError
from pipeline.model import JawHinge


def test_jaw_opening_rotates_the_mandible_anchors_about_the_hinge():
    # a point 10 mm in front of (-y) and level with the axis, 90 degrees about +x: goes down
    jaw = F.JawModel(np.array([[0.0, -10.0, 0.0]]), np.array([True]),
                     JawHinge(right=np.zeros(3), left=np.array([2.0, 0, 0])))
    np.testing.assert_allclose(jaw.anchor_displacements(90.0), [[0.0, 10.0, -10.0]],
                               atol=1e-12)
    # small angle: |d| = 2 r sin(theta / 2), and points on the axis stay
    jaw = F.JawModel(np.array([[5.0, 1, 2], [9, 1, -60]]), np.array([True, True]),
                     JawHinge(right=np.array([5.0, 1, 2]), left=np.array([6.0, 1, 2])))
    d = jaw.anchor_displacements(1.0)
    np.testing.assert_allclose(d[0], 0, atol=1e-12)
    assert np.linalg.norm(d[1]) == pytest.approx(2 * 62 * np.sin(np.radians(0.5)), rel=1e-12)


def test_jaw_model_moves_mandible_anchors_only():
    tissue = SimpleNamespace(anchor=np.array([[0.0, -90, -90], [0, -90, 10]]),
                             segment=np.array([1, 0]))
    jaw = F.JawModel.from_tissue(tissue, JawHinge.from_axis({"right": [-50, -3, -26],
                                                             "left": [50, -3, -26]}))
    d = jaw.anchor_displacements(10.0)
    assert d[0, 2] < 0 and d[0, 1] > 0  # chin: down and back (LPS)
    np.testing.assert_array_equal(d[1], 0.0)


def test_surgery_and_the_au_library_turn_about_the_same_hinge():
    # the jaw part of AUs 25-27 and surgery's hinge move give the same displacement
    from pipeline.surgery import hinge_transform, jaw_rotation_anchor_displacements

    axis = {"right": [-48.0, -2.0, -25.0], "left": [51.0, -4.0, -27.0]}
    pts = np.random.default_rng(3).uniform(-60, 60, (50, 3))
    on = np.arange(50) % 2 == 0
    jaw = F.JawModel(pts, on, JawHinge.from_axis(axis))
    d = jaw.anchor_displacements(12.0)
    np.testing.assert_array_equal(d[on], hinge_transform(axis, 12.0).displacement(pts[on]))
    np.testing.assert_array_equal(d, jaw_rotation_anchor_displacements(
        pts, on.astype(int), axis["right"], axis["left"], 12.0))
    np.testing.assert_array_equal(d[~on], 0.0)


def test_a_hinge_needs_two_distinct_condyles():
    with pytest.raises(InputError, match="two distinct"):
        JawHinge(right=np.ones(3), left=np.ones(3))
    with pytest.raises(InputError, match="needs 'left' and 'right'"):
        JawHinge.from_axis({"left": [1, 2, 3]})
