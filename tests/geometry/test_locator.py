"""The triangle locator (rays, closest points) and the closest-point kernel against
brute-force and independent references."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.errors import InputError
from pipeline.geometry import TriangleLocator, closest_on_triangles

from ._meshes import uv_sphere


def _brute_first_hit(pts, tris, o, d, max_t):
    """Reference: Moller-Trumbore of every ray against every triangle (dense)."""
    v0, v1, v2 = pts[tris[:, 0]], pts[tris[:, 1]], pts[tris[:, 2]]
    e1, e2 = v1 - v0, v2 - v0
    p = np.cross(d[:, None, :], e2[None])
    det = np.einsum("tk,rtk->rt", e1, p)
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / det
        tv = o[:, None, :] - v0[None]
        u = np.einsum("rtk,rtk->rt", tv, p) * inv
        q = np.cross(tv, e1[None])
        v = np.einsum("rk,rtk->rt", d, q) * inv
        t = np.einsum("tk,rtk->rt", e2, q) * inv
    hit = (np.abs(det) > 1e-12) & (u >= -1e-9) & (v >= -1e-9) & (u + v <= 1 + 1e-9)
    hit &= (t >= -1e-9) & (t <= max_t)
    t = np.where(hit, t, np.inf)
    k = np.argmin(t, axis=1)
    tt = t[np.arange(len(o)), k]
    return tt, np.where(np.isfinite(tt), k, -1)


def test_rays_match_the_brute_force_reference():
    pts, tris = uv_sphere()
    # a second, coarse sphere: triangles of very different sizes (several search groups)
    p2, t2 = uv_sphere(radius=35.0, n_theta=6, n_phi=4)
    allp = np.concatenate([pts, p2])
    allt = np.concatenate([tris, t2 + len(pts)])
    loc = TriangleLocator(allp, allt)
    rng = np.random.default_rng(3)
    o = rng.uniform(-30, 30, (400, 3))
    d = rng.normal(size=(400, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    t, tri = loc.intersect(o, d, 50.0)
    tb, trib = _brute_first_hit(allp, allt, o, d, 50.0)
    np.testing.assert_array_equal(np.isfinite(t), np.isfinite(tb))
    f = np.isfinite(t)
    np.testing.assert_allclose(t[f], tb[f], atol=1e-9)
    assert f.sum() > 200  # most rays hit something: the test has teeth
    # per-ray limits
    lim = rng.uniform(0, 50, 400)
    t3, _ = loc.intersect(o, d, lim)
    tb3, _ = _brute_first_hit(allp, allt, o, d, 50.0)
    np.testing.assert_array_equal(np.isfinite(t3), tb3 <= lim)


def test_rays_from_the_centre_hit_the_sphere_at_its_radius_bound():
    pts, tris = uv_sphere(radius=20.0, n_theta=48, n_phi=24)
    loc = TriangleLocator(pts, tris)
    rng = np.random.default_rng(0)
    d = rng.normal(size=(200, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    t, tri = loc.intersect(np.zeros((200, 3)), d, 100.0)
    # inscribed polyhedron: between r cos(max half-angle) and r
    assert (t <= 20.0 + 1e-9).all() and (t >= 20.0 * np.cos(np.pi / 24) ** 2).all()
    assert (tri >= 0).all()


def _reference_closest(p, a, b, c):
    """Closest point of one triangle to one point, independently of Ericson's regions: the
    projection onto the plane when it falls inside, else the nearest of the three edges."""
    e1, e2 = b - a, c - a
    g = np.array([[e1 @ e1, e1 @ e2], [e1 @ e2, e2 @ e2]])
    if abs(np.linalg.det(g)) > 1e-12 * (e1 @ e1) * (e2 @ e2):
        v, w = np.linalg.solve(g, [e1 @ (p - a), e2 @ (p - a)])
        if v >= 0 and w >= 0 and v + w <= 1:
            return a + v * e1 + w * e2
    best, out = np.inf, None
    for x, y in ((a, b), (b, c), (c, a)):
        e = y - x
        t = 0.0 if e @ e == 0 else float(np.clip((p - x) @ e / (e @ e), 0.0, 1.0))
        q = x + t * e
        if np.linalg.norm(q - p) < best:
            best, out = np.linalg.norm(q - p), q
    return out


def _random_soup(rng, n):
    """Triangles of very different sizes and shapes (slivers too), scattered in a box."""
    centre = rng.uniform(-30, 30, (n, 1, 3))
    size = np.exp(rng.uniform(np.log(0.2), np.log(25.0), (n, 1, 1)))
    corners = centre + size * rng.normal(size=(n, 3, 3))
    sliver = rng.random(n) < 0.2  # third corner nearly on the first edge
    t = rng.uniform(0.1, 0.9, sliver.sum())[:, None]
    corners[sliver, 2] = (1 - t) * corners[sliver, 0] + t * corners[sliver, 1] + 1e-3 * \
        rng.normal(size=(sliver.sum(), 3))
    return corners.reshape(-1, 3), np.arange(3 * n).reshape(n, 3)


def test_kernel_matches_an_independent_reference_in_every_region():
    rng = np.random.default_rng(7)
    m = 4000
    a, b, c = (rng.normal(size=(m, 3)) * 5 for _ in range(3))
    p = rng.normal(size=(m, 3)) * 8
    cp, bary = closest_on_triangles(p, a, b, c)
    ref = np.array([_reference_closest(*x) for x in zip(p, a, b, c, strict=True)])
    np.testing.assert_allclose(cp, ref, atol=1e-9)
    # the barycentric coordinates are those of the point, in [0, 1], summing to 1
    np.testing.assert_allclose(bary[:, :1] * a + bary[:, 1:2] * b + bary[:, 2:] * c, cp,
                               atol=1e-9)
    np.testing.assert_allclose(bary.sum(axis=1), 1.0, atol=1e-12)
    assert bary.min() >= -1e-12 and bary.max() <= 1 + 1e-12
    # every kind of region occurs: vertex (one coordinate 1), edge (two), face (three)
    kinds = (bary > 1e-12).sum(axis=1)
    assert min(np.bincount(kinds, minlength=4)[1:]) > 200


@pytest.mark.parametrize("p, point, bary", [
    ((0.2, 0.2, 5.0), (0.2, 0.2, 0.0), (0.6, 0.2, 0.2)),   # face
    ((-1.0, -1.0, 0.0), (0.0, 0.0, 0.0), (1, 0, 0)),       # vertex a
    ((2.0, -1.0, 1.0), (1.0, 0.0, 0.0), (0, 1, 0)),        # vertex b
    ((-1.0, 3.0, -2.0), (0.0, 1.0, 0.0), (0, 0, 1)),       # vertex c
    ((0.5, -2.0, 0.0), (0.5, 0.0, 0.0), (0.5, 0.5, 0)),    # edge ab
    ((1.0, 1.0, 0.0), (0.5, 0.5, 0.0), (0, 0.5, 0.5)),     # edge bc
    ((-3.0, 0.25, 4.0), (0.0, 0.25, 0.0), (0.75, 0, 0.25)),  # edge ca
])
def test_closest_point_on_a_triangle_regions(p, point, bary):
    a, b, c = np.array([[0.0, 0, 0]]), np.array([[1.0, 0, 0]]), np.array([[0.0, 1, 0]])
    cp, got = closest_on_triangles(np.array([p], float), a, b, c)
    np.testing.assert_allclose(cp[0], point, atol=1e-12)
    np.testing.assert_allclose(got[0], bary, atol=1e-12)


def test_a_triangle_with_coincident_corners_is_its_edges():
    # c == b: the triangle is the segment a-b; Ericson's edge bc divides 0 by 0 there
    a = np.array([[0.0, 0, 0], [1.0, 1, 1], [0.0, 0, 0]])
    b = np.array([[4.0, 0, 0], [1.0, 1, 1], [4.0, 0, 0]])  # the second: one point
    p = np.array([[1.0, 2.0, 0.0], [3.0, 1.0, 1.0], [6.0, 1.0, 0.0]])
    cp, bary = closest_on_triangles(p, a, b, b.copy())
    np.testing.assert_allclose(cp, [[1.0, 0, 0], [1.0, 1, 1], [4.0, 0, 0]], atol=1e-15)
    np.testing.assert_allclose(bary[0], [0.75, 0.25, 0.0], atol=1e-15)
    np.testing.assert_allclose(bary.sum(axis=1), 1.0)
    # and so do the locator's closest points on a mesh holding such a triangle
    pts = np.array([[0.0, 0, 0], [4.0, 0, 0], [4.0, 0, 0], [0.0, 0, 9], [0.0, 5, 9]])
    got = TriangleLocator(pts, [[0, 1, 2], [0, 3, 4]]).closest([[1.0, 2.0, 0.0]])
    assert got.distance[0] == pytest.approx(2.0, abs=1e-12)


def test_kernel_names_the_shapes_it_got():
    with pytest.raises(InputError, match=r"shape \(M, 3\)"):
        closest_on_triangles(np.zeros((2, 3)), np.zeros((2, 3)), np.zeros((2, 3)),
                             np.zeros((3, 3)))


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_closest_points_match_the_brute_force_on_random_meshes(seed):
    rng = np.random.default_rng(seed)
    pts, tris = _random_soup(rng, 300)
    loc = TriangleLocator(pts, tris)
    q = rng.uniform(-60, 60, (400, 3))
    got = loc.closest(q)
    # brute force: the kernel over every triangle for every query
    a, b, c = (np.tile(pts[tris[:, k]], (len(q), 1)) for k in range(3))
    cp, _ = closest_on_triangles(np.repeat(q, len(tris), axis=0), a, b, c)
    dist = np.linalg.norm(cp - np.repeat(q, len(tris), axis=0), axis=1).reshape(len(q), -1)
    np.testing.assert_allclose(got.distance, dist.min(axis=1), atol=1e-12)
    # the triangle found is one at that distance, and point, bary and distance agree
    np.testing.assert_allclose(dist[np.arange(len(q)), got.triangle], got.distance, atol=1e-12)
    corners = pts[tris[got.triangle]]
    np.testing.assert_allclose(np.einsum("qk,qkd->qd", got.bary, corners), got.points,
                               atol=1e-9)
    np.testing.assert_allclose(np.linalg.norm(got.points - q, axis=1), got.distance,
                               atol=1e-12)


def test_closest_points_on_a_sphere_lie_on_it_and_radially():
    pts, tris = uv_sphere(radius=20.0, n_theta=48, n_phi=24)
    rng = np.random.default_rng(1)
    d = rng.normal(size=(300, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    q = d * rng.uniform(0, 60, 300)[:, None]
    got = TriangleLocator(pts, tris).closest(q)
    r = np.linalg.norm(got.points, axis=1)
    # on the inscribed polyhedron: between r cos^2(half the largest angle step) and r
    assert (r <= 20.0 + 1e-9).all() and (r >= 20.0 * np.cos(np.pi / 24) ** 2).all()
    np.testing.assert_allclose(got.distance, np.abs(np.linalg.norm(q, axis=1) - r), atol=0.3)


def test_closest_point_finds_a_large_triangle_far_from_its_centroid():
    # one big triangle in z = 0 and a cluster of 30 small ones at z = 4 above the query:
    # the nearest centroids are all small triangles', the nearest surface is the big one
    big = np.array([[-100.0, -100.0, 0.0], [200.0, -100.0, 0.0], [-100.0, 200.0, 0.0]])
    rng = np.random.default_rng(2)
    small = (rng.uniform(-3.0, 3.0, (30, 1, 3)) * [1, 1, 0] + [30.0, 30.0, 4.0]
             + np.array([[0, 0, 0], [0.5, 0, 0], [0, 0.5, 0]]))
    small[0] = [[29.0, 29.0, 4.0], [31.0, 29.0, 4.0], [29.0, 31.0, 4.0]]  # over the queries
    pts = np.concatenate([big, small.reshape(-1, 3)])
    tris = np.arange(len(pts)).reshape(-1, 3)
    q = np.array([[30.0, 30.0, 1.0], [30.0, 30.0, 3.5]])
    got = TriangleLocator(pts, tris).closest(q)
    np.testing.assert_allclose(got.distance, [1.0, 0.5], atol=1e-12)
    np.testing.assert_array_equal(got.triangle, [0, 1])


def test_closest_rejects_bad_queries_and_meshes():
    pts, tris = uv_sphere()
    loc = TriangleLocator(pts, tris)
    with pytest.raises(InputError, match="NaN or inf"):
        loc.closest([[0.0, np.nan, 0.0]])
    with pytest.raises(InputError, match=r"shape \(Q, 3\)"):
        loc.closest(np.zeros((4, 2)))
    with pytest.raises(InputError, match="outside 0.."):
        TriangleLocator(pts, tris + 1)
