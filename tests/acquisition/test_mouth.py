"""The lips split along the lip line: topology, placement on the phantom, the FEM across it."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from pipeline.acquisition import check_uv_triangulation, face_surface, reduce_face
from pipeline.acquisition._mouth import split_mouth
from pipeline.model import Surface


def _grid_face(n: int = 21, h: float = 2.0, line_v: float = 0.3):
    """A flat face: a jittered lattice in (u, v) = (x, z) with points at y = 0, and
    landmarks cheilion_r / stomion / cheilion_l on a horizontal lip line near v = 0."""
    rng = np.random.default_rng(1)
    g = (np.arange(n) - n // 2) * h
    uu, vv = np.meshgrid(g, g, indexing="xy")
    uv = np.stack([uu.ravel(), vv.ravel()], axis=1)
    inner = (np.abs(uv) < g.max() - 1e-9).all(axis=1)
    uv[inner] += rng.uniform(-0.3, 0.3, (int(inner.sum()), 2))
    tris = []
    for r in range(n - 1):
        for c in range(n - 1):
            a, b, d, e = r * n + c, r * n + c + 1, (r + 1) * n + c, (r + 1) * n + c + 1
            tris += [(a, b, e), (a, e, d)]
    pts = np.stack([uv[:, 0], np.zeros(len(uv)), uv[:, 1]], axis=1)
    names = ("cheilion_r", "stomion", "cheilion_l")
    lms = {}
    for k, u in zip(names, (-12.0, 0.0, 12.0), strict=True):
        vi = int(np.argmin(np.linalg.norm(uv - [u, line_v], axis=1)))
        lms[k] = {"position": pts[vi].tolist(), "vertex": vi, "id": len(lms)}
    ids = np.full(len(uv), -1, np.int32)
    for d in lms.values():
        ids[d["vertex"]] = d["id"]
    return Surface(pts, np.array(tris), point_data={"uv": uv, "u": uv[:, 0].copy(),
                                                    "v": uv[:, 1].copy(), "landmark_id": ids},
                   field_data={"landmarks": lms})


def _triangle_components(tris: np.ndarray) -> int:
    """Connected components of triangles sharing an edge."""
    e = np.concatenate([tris[:, [0, 1]], tris[:, [1, 2]], tris[:, [2, 0]]])
    key = np.sort(e, axis=1)
    owner = np.tile(np.arange(len(tris)), 3)
    order = np.lexsort(key.T[::-1])
    k, o = key[order], owner[order]
    same = (k[1:] == k[:-1]).all(axis=1)
    a, b = o[:-1][same], o[1:][same]
    g = coo_matrix((np.ones(len(a)), (a, b)), shape=(len(tris), len(tris)))
    return connected_components(g, directed=False)[0]


def _boundary_loops(tris: np.ndarray, n: int) -> list[np.ndarray]:
    e = np.sort(np.concatenate([tris[:, [0, 1]], tris[:, [1, 2]], tris[:, [2, 0]]]), axis=1)
    uniq, cnt = np.unique(e, axis=0, return_counts=True)
    be = uniq[cnt == 1]
    g = coo_matrix((np.ones(len(be)), (be[:, 0], be[:, 1])), shape=(n, n))
    _, lab = connected_components(g, directed=False)
    verts = np.unique(be)
    return [verts[lab[verts] == c] for c in np.unique(lab[verts])]


def test_split_cuts_the_lips_apart_between_the_corners_only():
    face = _grid_face()
    before = face.triangles.copy()
    out = split_mouth(face)
    np.testing.assert_array_equal(face.triangles, before)  # the input is not modified
    m = out.field_data["mouth"]
    path = np.array(m["path_vertices"])
    twins = np.flatnonzero(out.point_data["lip_margin"] == 2)
    assert len(twins) == m["n_twins"] == len(path) - 2
    # the path runs from corner to corner along the lip line
    lms = face.field_data["landmarks"]
    assert path[0] == lms["cheilion_r"]["vertex"] and path[-1] == lms["cheilion_l"]["vertex"]
    assert np.linalg.norm(out.uv[path] - face.uv[lms["stomion"]["vertex"]], axis=1).min() < 2.0
    assert np.abs(out.uv[path, 1] - 0.3).max() < 2.0
    # twins: same 3-D point as their originals, a little below them in (u, v)
    np.testing.assert_array_equal(out.points[twins], out.points[path[1:-1]])
    dv = out.uv[twins] - out.uv[path[1:-1]]
    np.testing.assert_allclose(np.linalg.norm(dv, axis=1), 0.02, rtol=1e-9)
    assert (dv[:, 1] < 0).mean() > 0.8
    # still one valid (u, v) triangulation, now with two boundary loops: the outer border
    # and the slit, whose loop is exactly the path and the twins
    check_uv_triangulation(out)
    loops = sorted(_boundary_loops(out.triangles, out.n_points), key=len)
    assert len(loops) == 2
    assert set(loops[0].tolist()) == set(path.tolist()) | set(twins.tolist())
    # no triangle edge crosses from the upper lip to the lower one, yet the face is one
    # piece (joined round the corners)
    assert _triangle_components(out.triangles) == 1
    uses_twin = np.isin(out.triangles, twins).any(axis=1)
    uses_inner = np.isin(out.triangles, path[1:-1]).any(axis=1)
    assert not (uses_twin & uses_inner).any()
    assert out.uv[out.triangles[uses_twin]].mean(axis=1)[:, 1].max() < 0.3 + 2.0
    assert out.uv[out.triangles[uses_inner]].mean(axis=1)[:, 1].min() > 0.3 - 2.0


def test_membrane_across_the_slit_no_longer_carries_the_load():
    # a membrane (unit tension) clamped on its outer border with a point load just below
    # the lip line: the upper lip just above moves with it when joined, hardly when split
    from pipeline import fem

    face = _grid_face()
    out = split_mouth(face)
    res = {}
    for name, m in (("joined", face), ("split", out)):
        basis = fem.HCTBasis(fem.TriMesh(m.uv, m.triangles))
        system = fem.assemble(basis, alpha=1.0, beta=1e-3)
        outer = np.zeros(m.n_points, bool)
        outer[max(_boundary_loops(m.triangles, m.n_points), key=len)] = True
        solver = fem.factorize(system, essential=fem.essential_dofs(basis, outer))
        a = solver.solve(fem.point_load_vector(basis, np.array([[2.0, -1.2]]), np.array([1.0])))
        res[name] = fem.evaluate(basis, a, np.array([[2.0, -1.2], [2.0, 1.2]]))
    below_j, above_j = res["joined"]
    below_s, above_s = res["split"]
    assert above_j > 0.3 * below_j  # joined: the load spreads across
    assert above_s < 0.1 * below_s  # split: the free lip margin stops it
    assert below_s > below_j  # and the lower lip gives more


def test_missing_corner_leaves_the_lips_joined_with_a_warning():
    face = _grid_face()
    del face.field_data["landmarks"]["cheilion_l"]
    warn: list[str] = []
    assert split_mouth(face, warn=warn) is face
    assert warn == ["mouth not split (no cheilion_l): the lips stay joined, so opening the "
                    "jaw drags the upper lip"]


def test_phantom_lips_are_split_along_its_mouth_slit(phantom_scan, phantom_small):
    full = face_surface(phantom_scan, warn=[])
    face, _ = reduce_face(phantom_scan, full, 3000)
    m = face.field_data["mouth"]
    path = face.points[m["path_vertices"]]
    lm = phantom_small.truth["landmarks"]
    voxel = min(phantom_small.ct.spacing)
    # the cut follows the phantom's mouth slit (its mid-plane z) from corner to corner
    assert np.abs(path[:, 2] - lm["stomion"][2]).max() <= 1.5 * voxel
    assert path[:, 0].min() == pytest.approx(lm["cheilion_r"][0], abs=2 * voxel)
    assert path[:, 0].max() == pytest.approx(lm["cheilion_l"][0], abs=2 * voxel)
    # and nowhere else: the twins lie within the mouth
    twins = face.points[face.point_data["lip_margin"] == 2]
    assert (np.abs(twins[:, 0]) < abs(lm["cheilion_l"][0]) + voxel).all()
