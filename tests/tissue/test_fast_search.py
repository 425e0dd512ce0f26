"""The tissue stage's fast paths against brute-force references and the previous code.

The grid ray search only chooses which (ray, triangle) pairs get the exact
Moller-Trumbore test, so the references run that same exact test over every
pair: the answers must be equal, not close. Edge cases (a segment through a
vertex or an edge, ending on the mesh, lying in its plane) also have known
answers. Pixel location, run lengths and the cached class indicators are
compared with the previous code bit for bit.
"""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.errors import InputError
from pipeline.geometry import TriangleLocator
from pipeline.tissue import UVCanvas
from pipeline.tissue._maps import _reference_locate_pixels, locate_pixels
from pipeline.tissue._model import _crosses_face, _reference_crosses_face
from pipeline.tissue._stiffness import class_indicators, fraction_lengths, sample_fractions
from pipeline.tissue._table import default_tissue_table

from ._synthetic import grid_mesh, slab


def _wavy_face(seed=7):
    """A wavy 30 x 30 mm sheet (folds: rays from it can cross it again) with jittered
    vertices, plus a coarse flap of large triangles cutting through it (a second grid)."""
    rng = np.random.default_rng(seed)
    pts, tris = grid_mesh(30, 30, 1.0, 0.0, x0=-15.0, y0=-15.0)
    pts[:, :2] += rng.uniform(-0.3, 0.3, (len(pts), 2))
    pts[:, 2] = 3.0 * np.sin(pts[:, 0] / 2.5) * np.cos(pts[:, 1] / 3.0)
    fp, ft = grid_mesh(2, 2, 15.0, 0.0, x0=-15.0, y0=-15.0)
    fp[:, 2] = -2.0 + 0.2 * fp[:, 0]  # tilted, crossing the sheet's troughs
    return np.concatenate([pts, fp]), np.concatenate([tris, ft + len(pts)])


def _brute_first_hits(loc, o, d, max_t):
    """First hit of every ray: the exact test of the locator over every triangle."""
    n_t = len(loc.triangles)
    ray = np.repeat(np.arange(len(o)), n_t)
    tri = np.tile(np.arange(n_t), len(o))
    t, hit = loc._moller_trumbore(o[ray], d[ray], tri)
    hit &= (t >= -1e-9) & (t <= np.broadcast_to(max_t, (len(o),))[ray])
    t = np.where(hit, np.maximum(t, 0.0), np.inf).reshape(len(o), n_t)
    k = np.argmin(t, axis=1)  # the smallest index of equal first hits
    tt = t[np.arange(len(o)), k]
    return tt, np.where(np.isfinite(tt), k, -1)


def _brute_crosses(loc, starts, ends):
    """The crossing rule (:func:`_crosses_face`) by the exact test over every triangle."""
    d = ends - starts
    length = np.linalg.norm(d, axis=1)
    out = np.zeros(len(d), bool)
    ok = length > 1e-3
    u = d[ok] / length[ok, None]
    t, _ = _brute_first_hits(loc, starts[ok] + 1e-3 * u, u, length[ok])
    out[np.flatnonzero(ok)] = t < length[ok] - 2e-3
    return out


@pytest.fixture(scope="module")
def wavy():
    pts, tris = _wavy_face()
    rng = np.random.default_rng(11)
    start_v = rng.integers(0, len(pts), 700)
    start_v[:20] = np.arange(len(pts) - 9, len(pts)).repeat(3)[:20]  # the flap's vertices too
    d = rng.normal(size=(700, 3))
    d[:500, 2] = -np.abs(d[:500, 2])  # mostly into the "head"
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    length = rng.uniform(0.5, 20.0, 700)
    length[:10] = rng.uniform(0.0, 2e-3, 10)  # near-zero springs never cross
    starts = pts[start_v]
    return TriangleLocator(pts, tris), starts, starts + length[:, None] * d


def test_fast_crossing_test_equals_the_brute_force_and_the_previous_search(wavy):
    loc, starts, ends = wavy
    assert len(loc._search_grids()) >= 2  # the flap's large triangles have their own grid
    fast = _crosses_face(loc, starts, ends)
    np.testing.assert_array_equal(fast, _brute_crosses(loc, starts, ends))
    np.testing.assert_array_equal(fast, _reference_crosses_face(loc, starts, ends))
    # the configuration has teeth: many crossings and many clear springs
    assert 50 < fast.sum() < 650
    assert not fast[:10].any()


def test_first_hits_equal_the_brute_force_and_the_previous_search(wavy):
    loc, starts, ends = wavy
    d = ends - starts
    ln = np.linalg.norm(d, axis=1)
    ok = ln > 1e-3
    o, u = starts[ok] + 1e-3 * d[ok] / ln[ok, None], d[ok] / ln[ok, None]
    lim = np.random.default_rng(2).uniform(0.0, 25.0, len(o))
    for max_t in (25.0, lim):
        t, tri = loc.intersect(o, u, max_t)
        tb, trib = _brute_first_hits(loc, o, u, max_t)
        np.testing.assert_array_equal(t, tb)
        hit = np.isfinite(t)
        assert hit.sum() > 100
        # the triangle returned is hit at that t (the brute force takes the smallest index
        # of tied ones; ties keep the previous search's choice)
        t_own, hit_own = loc._moller_trumbore(o[hit], u[hit], tri[hit])
        assert hit_own.all()
        np.testing.assert_array_equal(np.maximum(t_own, 0.0), t[hit])
        np.testing.assert_array_equal(tri[~hit], trib[~hit])
        tr, trr = loc.reference_intersect(o, u, max_t)
        np.testing.assert_array_equal(t, tr)
        np.testing.assert_array_equal(tri, trr)
        # any_hit(b) is intersect(m)[0] < b
        b = np.minimum(np.broadcast_to(max_t, t.shape), 12.0)
        np.testing.assert_array_equal(loc.any_hit(o, u, b), t < b)


def _two_triangles():
    """The unit square at z = 0 split along its diagonal (0,0)-(1,1)."""
    pts = np.array([[0.0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]])
    tris = np.array([[0, 1, 2], [0, 2, 3]])
    return pts, tris


@pytest.mark.parametrize("start, end, crosses", [
    ((0.5, 0.5, 1.0), (0.5, 0.5, -1.0), True),     # through the shared edge (the diagonal)
    ((1.0, 1.0, 1.0), (1.0, 1.0, -1.0), True),     # through a shared vertex
    ((0.25, 0.75, 1.0), (-0.25, 0.75, -1.0), True),  # through the border edge x = 0
    ((0.3, 0.6, 2.0), (0.3, 0.6, 0.0), False),     # ending on the mesh
    ((0.3, 0.6, 2.0), (0.3, 0.6, -0.5), True),     # ending just beyond it
    ((0.3, 0.6, 2.0), (0.3, 0.6, 0.001), False),   # ending 1 um before it
    ((-0.5, 0.5, 0.0), (1.5, 0.5, 0.0), False),    # in the plane of the mesh (parallel)
    ((-0.5, 0.5, 0.2), (1.5, 0.5, 0.2), False),    # parallel above it
    ((0.0, 0.0, 0.0), (0.6, 0.3, -1.0), False),    # from a mesh vertex, away from the mesh
    ((1.0, 0.0, 0.0), (0.2, 0.9, 0.0), False),     # from a vertex, along the mesh in its plane
    ((1.5, 0.5, 1.0), (1.5, 0.5, -1.0), False),    # beside the mesh
])
def test_crossing_edge_cases(start, end, crosses):
    pts, tris = _two_triangles()
    loc = TriangleLocator(pts, tris)
    s, e = np.array([start], float), np.array([end], float)
    assert _crosses_face(loc, s, e)[0] == crosses
    assert _brute_crosses(loc, s, e)[0] == crosses
    assert _reference_crosses_face(loc, s, e)[0] == crosses


def test_hits_on_shared_edges_keep_the_previous_search_choice():
    # a grid mesh and rays straight down through its vertices and edge midpoints: every
    # first hit is tied between 2 to 6 triangles; 2500 rays span three reference batches
    pts, tris = grid_mesh(20, 20, 1.0, 0.0)
    loc = TriangleLocator(pts, tris)
    rng = np.random.default_rng(4)
    xy = rng.integers(0, 41, (2500, 2)) / 2.0
    o = np.c_[xy, np.full(len(xy), 3.0)]
    d = np.tile([0.0, 0.0, -1.0], (len(o), 1))
    t, tri = loc.intersect(o, d, 10.0)
    np.testing.assert_array_equal(t, np.full(len(o), 3.0))
    tr, trr = loc.reference_intersect(o, d, 10.0)
    np.testing.assert_array_equal(tri, trr)
    # the chosen triangle contains the hit point
    corners = pts[tris[tri]]
    assert (corners[:, :, :2].min(axis=1) <= xy + 1e-12).all()
    assert (corners[:, :, :2].max(axis=1) >= xy - 1e-12).all()


def test_ray_queries_validate_their_inputs():
    pts, tris = _two_triangles()
    loc = TriangleLocator(pts, tris)
    o, d = np.zeros((2, 3)), np.array([[0.0, 0, 1]] * 2)
    with pytest.raises(InputError, match="max_t must be finite"):
        loc.intersect(o, d, np.inf)
    with pytest.raises(InputError, match="t_end must be finite"):
        loc.any_hit(o, d, [1.0, np.nan])
    with pytest.raises(InputError, match="same length"):
        loc.intersect(o, d[:1], 1.0)
    # no rays: empty answers
    t, tri = loc.intersect(np.zeros((0, 3)), np.zeros((0, 3)), 1.0)
    assert t.shape == tri.shape == (0,)


def test_pixel_location_equals_the_previous_search_with_ties_everywhere():
    # a jittered grid mesh whose unjittered vertices sit on pixel centres: many pixel
    # centres on shared edges and vertices
    rng = np.random.default_rng(5)
    pts, tris = grid_mesh(12, 9, 2.0, 0.0)
    uv = pts[:, :2].copy()
    move = rng.random(len(uv)) < 0.3
    uv[move] += rng.uniform(-0.4, 0.4, (int(move.sum()), 2))
    canvas = UVCanvas((37, 49), (-0.0, 24.0, 0.0, 18.0))  # 0.5 mm pixels
    tri, bary = locate_pixels(uv, tris, canvas)
    tri_r, bary_r = _reference_locate_pixels(uv, tris, canvas)
    np.testing.assert_array_equal(tri, tri_r)
    np.testing.assert_array_equal(bary, bary_r)
    assert (tri >= 0).mean() > 0.9
    # barycentric coordinates reproduce the pixel centres
    ok = tri >= 0
    rows, cols = np.divmod(np.flatnonzero(ok), 49)
    q = np.stack([cols * 0.5, 18.0 - rows * 0.5], 1)
    np.testing.assert_allclose(np.einsum("ij,ijk->ik", bary[ok], uv[tris[tri[ok]]]), q,
                               atol=1e-9)


def test_fraction_lengths_equal_an_add_at_reference():
    rng = np.random.default_rng(0)
    spring = np.sort(rng.integers(0, 300, 20000))
    piece = rng.uniform(0.1, 0.5, 300)
    frac = rng.dirichlet(np.ones(6), 20000)
    ref = np.zeros((300, 6))
    np.add.at(ref, spring, piece[spring][:, None] * frac)
    np.testing.assert_array_equal(fraction_lengths(spring, piece, frac), ref)


def test_cached_class_indicators_give_the_same_fractions():
    labels, _, _, top = slab()
    table = default_tissue_table()
    cv = table.label_lookup(labels.array, source="labels").astype(np.int8)
    rng = np.random.default_rng(1)
    starts = np.c_[rng.uniform(-6, 6, (200, 2)), np.full(200, top + 1.0)]
    ends = np.c_[rng.uniform(-6, 6, (200, 2)), rng.uniform(-2.0, top, 200)]
    ref = sample_fractions(labels, table, starts, ends, step=0.25)
    kept = class_indicators(cv, max_bytes=1e9)
    assert sorted(c for c, _ in kept) == sorted(np.unique(cv).tolist())
    for ind in (kept, class_indicators(cv)):
        got = sample_fractions(labels, table, starts, ends, step=0.25, indicators=ind)
        for a, b in zip(got, ref, strict=True):
            np.testing.assert_array_equal(a, b)
    # the fractions have teeth: several classes along the springs
    assert (ref[2] > 0.5).any(axis=0).sum() >= 4
