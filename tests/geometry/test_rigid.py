"""Rigid transforms: analytic rotations, composition, inverse, rigidity checks."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.errors import InputError
from pipeline.geometry import RigidTransform, rotation_about_axis


def test_rotation_about_z_by_90_degrees_is_the_analytic_matrix():
    r = rotation_about_axis([0, 0, 3.0], 90.0)  # any length of the axis
    np.testing.assert_allclose(r, [[0, -1, 0], [1, 0, 0], [0, 0, 1]], atol=1e-15)
    np.testing.assert_allclose(r @ [1, 0, 0], [0, 1, 0], atol=1e-15)
    # the right-hand rule: about -z the same angle turns the other way
    np.testing.assert_allclose(rotation_about_axis([0, 0, -1], 90.0), r.T, atol=1e-15)


@pytest.mark.parametrize("axis, angle", [([1, 0, 0], 30.0), ([0, 1, 0], -75.0),
                                         ([1, 2, -2], 123.0)])
def test_rotation_about_an_axis_is_proper_and_fixes_the_axis(axis, angle):
    r = rotation_about_axis(axis, angle)
    np.testing.assert_allclose(r.T @ r, np.eye(3), atol=1e-15)
    assert np.linalg.det(r) == pytest.approx(1.0, abs=1e-15)
    np.testing.assert_allclose(r @ np.asarray(axis, float), axis, atol=1e-14)
    # trace = 1 + 2 cos(angle)
    assert np.trace(r) == pytest.approx(1 + 2 * np.cos(np.radians(angle)), abs=1e-15)


def test_about_line_is_about_axis_through_two_points():
    p, d = np.array([5.0, 1.0, 2.0]), np.array([1.0, 0.0, 0.0])
    line = RigidTransform.about_line(p, d, 90.0)
    # 10 mm in front of (-y) the axis, 90 degrees about +x: 10 mm down (-z)
    np.testing.assert_allclose(line.displacement([p + [0, -10.0, 0]]), [[0, 10.0, -10.0]],
                               atol=1e-13)
    two = RigidTransform.about_axis(p, p + 2 * d, 90.0)
    np.testing.assert_allclose(line.as_matrix(), two.as_matrix(), atol=1e-15)
    with pytest.raises(InputError, match="axis direction must be non-zero"):
        RigidTransform.about_line(p, [0, 0, 0], 10.0)


def test_translation_rotation_about_centre_keeps_centre_fixed():
    c = np.array([3.0, -2.0, 5.0])
    tr = RigidTransform.from_translation_rotation([0, 0, 0], [10, 20, 30], centre=c)
    np.testing.assert_allclose(tr.apply(c), c, atol=1e-12)
    tr2 = RigidTransform.from_translation_rotation([1, 2, 3], [0, 0, 0])
    np.testing.assert_allclose(tr2.apply([[0, 0, 0]]), [[1, 2, 3]])


def test_axis_order_is_extrinsic_and_matters():
    xyz = RigidTransform.from_translation_rotation(rotation_deg=[90, 90, 0], order="xyz")
    yxz = RigidTransform.from_translation_rotation(rotation_deg=[90, 90, 0], order="yxz")
    # xyz: first about x, then about y: R = Ry Rx
    np.testing.assert_allclose(xyz.rotation, rotation_about_axis([0, 1, 0], 90)
                               @ rotation_about_axis([1, 0, 0], 90), atol=1e-15)
    assert np.abs(xyz.rotation - yxz.rotation).max() > 0.5


def test_about_axis_fixes_axis_and_rotates_by_angle():
    a, b = np.array([-45.0, -5, -25]), np.array([45.0, -5, -25])
    tr = RigidTransform.about_axis(a, b, 15.0)
    np.testing.assert_allclose(tr.apply(np.stack([a, b, 0.3 * a + 0.7 * b])),
                               np.stack([a, b, 0.3 * a + 0.7 * b]), atol=1e-12)
    assert tr.angle_deg == pytest.approx(15.0)
    # chin below and in front of the axis: positive angle about right->left opens (down, back)
    d = tr.displacement(np.array([[0.0, -100.0, -80.0]]))[0]
    assert d[1] > 0 and d[2] < 0
    r = np.linalg.norm([0, -95.0, -55.0])
    assert np.linalg.norm(d) == pytest.approx(2 * r * np.sin(np.radians(7.5)))


def test_compose_inverse_round_trip():
    rng = np.random.default_rng(1)
    t1 = RigidTransform.from_translation_rotation(rng.normal(size=3), rng.normal(size=3) * 20,
                                                  centre=rng.normal(size=3), order="zxy")
    t2 = RigidTransform.about_axis(rng.normal(size=3), rng.normal(size=3), 33.0)
    p = rng.normal(size=(10, 3)) * 50
    np.testing.assert_allclose(t2.compose(t1).apply(p), t2.apply(t1.apply(p)), atol=1e-11)
    assert t1.compose(t1.inverse()).is_identity(tol=1e-12)
    np.testing.assert_allclose(t1.inverse().apply(t1.apply(p)), p, atol=1e-11)
    m = RigidTransform.from_matrix(t1.as_matrix())
    np.testing.assert_allclose(m.apply(p), t1.apply(p), atol=1e-12)


@pytest.mark.parametrize("matrix, word", [
    (np.diag([1.1, 1.0, 1.0, 1.0]), "not a rigid"),
    (np.array([[1, 0.2, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]]), "shear"),
    (np.diag([-1.0, 1, 1, 1]), "reflection"),
    (np.array([[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 1, 1.0]]), "bottom row"),
])
def test_non_rigid_matrix_is_rejected_naming_the_segment(matrix, word):
    with pytest.raises(InputError, match=f"maxilla.*{word}"):
        RigidTransform.from_matrix(matrix, name="maxilla")
