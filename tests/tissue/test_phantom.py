"""Acceptance on the head phantom, through the acquisition stage's model folder.

The phantom's analytic anatomy is the reference: its signed distances to
skin and bone, its landmarks, and its layer thickness maps.
"""

from __future__ import annotations

import numpy as np
import pytest
from PIL import Image

from pipeline import geometry, tissue
from pipeline.io import read_vtp

acquisition = pytest.importorskip("pipeline.acquisition")
sample_volumes = pytest.importorskip("sample_volumes")


def _model_folder(tmp, spacing):
    ph = sample_volumes.make_phantom("small", spacing=spacing)
    d = tmp / f"model_{spacing:g}"
    acquisition.run_acquisition(ph.ct, out_dir=d, labels=ph.labels, target_vertices=3000,
                                picture=False)
    out = tissue.run_tissue(d)
    face = tissue.as_surface(read_vtp(d / "face.vtp"), "face")
    return ph, d, out["model"], face


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    return _model_folder(tmp_path_factory.mktemp("phantom"), 3.0)


def test_every_face_node_above_the_jaw_line_has_a_main_spring_on_bone(small):
    ph, d, m, face = small
    main = m.main_of_node()
    z = face.points[:, 2]
    menton = ph.truth["landmarks"]["menton"][2]
    above = z > menton + 10.0  # the face proper; below, the sector reaches the neck
    assert (main[above] >= 0).all()
    # nodes without a main spring have no skull behind them and are held rigid
    assert m.boundary[main < 0].all()
    assert m.counts["nodes_without_skull"] + m.counts["dropped_main"] == int((main < 0).sum())
    # anchors lie on the skull surface ...
    skull = tissue.as_surface(read_vtp(d / "skull.vtp"), "skull")
    dist = geometry.TriangleLocator(skull.points, skull.triangles).closest(
        m.anchor[main[main >= 0]]).distance
    assert dist.max() < 1e-6
    # ... which is on the phantom's bone to the label resolution (3 mm voxels)
    bd = np.abs(ph.bone_distance(m.anchor[main[main >= 0]]))
    assert np.median(bd) < 2.0 and np.percentile(bd, 99) < 3.0


def test_chin_nodes_anchor_on_the_mandible_and_forehead_nodes_on_the_skull(small):
    ph, _, m, face = small
    main = m.main_of_node()
    lm = ph.truth["landmarks"]
    for name, seg in (("pogonion", 1), ("glabella", 0), ("nasion", 0)):
        near = (np.linalg.norm(face.points - lm[name], axis=1) < 15.0) & (main >= 0)
        assert near.sum() >= 5, name
        assert (m.segment[main[near]] == seg).all(), name


def test_no_spring_leaves_the_head(small):
    ph, _, m, face = small
    ts = np.linspace(0.05, 0.95, 10)
    pts = m.point[:, None, :] + ts[None, :, None] * (m.anchor - m.point)[:, None, :]
    sd = ph.skin_distance(pts.reshape(-1, 3)).reshape(m.n_springs, -1).max(axis=1)
    # the face mesh itself lies within about a voxel (3 mm) of the analytic skin; no spring
    # goes further outside than its own node by a voxel, the resolution of the labels it is
    # checked against, and 99.9 % of them not by half a voxel
    out = sd - np.maximum(ph.skin_distance(m.point), 0.0)
    assert out.max() < 3.0
    assert np.percentile(out, 99.9) < 1.5
    c = m.counts
    assert c["flagged_main"] == c["repaired"] + c["dropped_main"]


def test_a_picture_of_the_stiffness_map_is_written(small):
    _, d, m, face = small
    img = np.asarray(Image.open(d / "stiffness.png"))
    rng = np.asarray(Image.open(d / "range.png"))
    assert img.shape[:2] == rng.shape[:2]  # on the range image's canvas
    assert img.shape[2] == 4
    on = img[..., 3] == 255
    assert on.mean() > 0.5
    assert len(np.unique(img[on][:, :3], axis=0)) > 50  # a map, not a flat colour


def _truth_stiffness_per_area(ph, m, face):
    """k / A of a column through the phantom's analytic skin and fat layers, muscle below."""
    from sample_volumes import _sdf

    e = tissue.DEFAULT_MODULI_KPA
    ev = _sdf.PointEvaluator(face.points)
    n = len(face.points)
    ts = np.broadcast_to(ph.model.skin_thickness(ev), (n,))
    tf = np.broadcast_to(ph.model.fat_thickness(ev), (n,))
    depth = m.node_values(m.rest_length)
    skin = np.minimum(ts, depth)
    fat = np.clip(depth - skin, 0, tf)
    mus = np.maximum(depth - skin - fat, 0)
    return 1.0 / (skin / (1e-3 * e["skin"]) + fat / (1e-3 * e["fat"])
                  + mus / (1e-3 * e["muscle"]))


@pytest.mark.slow
def test_the_stiffness_map_is_smooth_where_the_tissue_is(tmp_path_factory):
    # 1.5 mm voxels: the phantom's fat (1-8 mm) spans a few voxels
    ph, _, m, face = _model_folder(tmp_path_factory.mktemp("phantom15"), 1.5)
    main = m.main_of_node()
    assert (main[face.points[:, 2] > ph.truth["landmarks"]["menton"][2] + 10.0] >= 0).all()
    ka = m.node_values(m.k / m.area)
    tissue_ok = main >= 0
    tissue_ok[main >= 0] &= (m.flags[main[main >= 0]] & (tissue.FLAG_AIR | tissue.FLAG_RIGID)) == 0
    tris = face.triangles
    e = np.unique(np.sort(np.concatenate([tris[:, [0, 1]], tris[:, [1, 2]], tris[:, [0, 2]]]),
                          axis=1), axis=0)
    e = e[tissue_ok[e[:, 0]] & tissue_ok[e[:, 1]]]
    jump = np.abs(np.log(ka[e[:, 0]] / ka[e[:, 1]]))
    # neighbouring nodes (about 4 mm apart) differ by less than 15 % in the median and
    # 50 % at the 90th percentile
    assert np.median(jump) < np.log(1.15)
    assert np.percentile(jump, 90) < np.log(1.5)
    # and the map follows the anatomy: correlated with the analytic layer stiffness, where
    # that column model (skin, fat, muscle down to the bone) holds: not on the open lids,
    # whose springs run past the palpebral opening into the eye ball (5x softer there)
    from sample_volumes import _sdf

    kt = _truth_stiffness_per_area(ph, m, face)
    columns = tissue_ok & (np.asarray(ph.model.eyes_d(_sdf.PointEvaluator(face.points))) > 8.0)
    assert columns.sum() > 0.9 * tissue_ok.sum()
    r = np.corrcoef(np.log(ka[columns]), np.log(kt[columns]))[0, 1]
    assert r > 0.5
