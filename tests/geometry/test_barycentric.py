"""Barycentric coordinates in planar triangles: round trip, corners, inside test."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.errors import InputError
from pipeline.geometry import barycentric


def test_barycentric_round_trip_on_random_triangles():
    rng = np.random.default_rng(5)
    a, b, c = (rng.uniform(-50, 50, (500, 2)) for _ in range(3))
    lam = rng.dirichlet([1, 1, 1], 500) * 1.6 - 0.2  # inside and outside, sum 1
    lam[:, 2] = 1.0 - lam[:, 0] - lam[:, 1]
    p = lam[:, :1] * a + lam[:, 1:2] * b + lam[:, 2:] * c
    got = barycentric(p, a, b, c)
    np.testing.assert_allclose(got.sum(axis=1), 1.0, atol=1e-12)
    back = got[:, :1] * a + got[:, 1:2] * b + got[:, 2:] * c
    # well-shaped triangles recover the coordinates; every triangle recovers the point
    e1, e2 = b - a, c - a
    area = 0.5 * np.abs(e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0])
    good = area > 50.0
    assert good.sum() > 400
    np.testing.assert_allclose(got[good], lam[good], atol=1e-9)
    np.testing.assert_allclose(back, p, atol=1e-9)


def test_barycentric_corners_and_centroid_and_sign_outside():
    a, b, c = np.array([[0.0, 0]]), np.array([[4.0, 0]]), np.array([[0.0, 2]])
    for p, want in [((0, 0), (1, 0, 0)), ((4, 0), (0, 1, 0)), ((0, 2), (0, 0, 1)),
                    ((4 / 3, 2 / 3), (1 / 3, 1 / 3, 1 / 3)), ((2, 1), (0, 0.5, 0.5)),
                    ((-1, 1), (0.75, -0.25, 0.5))]:
        np.testing.assert_allclose(barycentric(np.array([p], float), a, b, c)[0], want,
                                   atol=1e-15)


def test_barycentric_names_the_shapes_it_got():
    with pytest.raises(InputError, match=r"shape \(K, 2\).*\(1, 3\)"):
        barycentric(np.zeros((1, 3)), np.zeros((1, 3)), np.zeros((1, 3)), np.zeros((1, 3)))
