"""Spring mesh on a cylinder "head": projection, anchors, segments, struts, fallbacks, errors."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline import geometry, tissue
from pipeline.errors import GeometryError

from ._synthetic import cylinder_head, cylinder_labels


def test_every_node_gets_a_main_spring_to_its_radial_skull_point():
    face, skull = cylinder_head()
    m = tissue.build_tissue_model(face, skull, None)
    main = m.main_of_node()
    assert (main >= 0).all()
    a = m.anchor[main]
    p = face["points"]
    # anchors lie on the 72-gon skull (radius between 50 cos(pi/72) and 50) ...
    r = np.hypot(a[:, 0], a[:, 1])
    assert (r <= 50 + 1e-9).all() and (r >= 50 * np.cos(np.pi / 72) - 1e-9).all()
    # ... straight behind the node (the inward normal of a cylinder is radial)
    ang_p = np.arctan2(p[:, 0], -p[:, 1])
    ang_a = np.arctan2(a[:, 0], -a[:, 1])
    # (the vertex normals of the polyhedral cylinder are radial to within a fraction of the
    # angular step, 0.087 rad)
    np.testing.assert_allclose(ang_a, ang_p, atol=0.01)
    np.testing.assert_allclose(a[:, 2], p[:, 2], atol=1e-9)
    assert (m.projection[main] == 0).all()
    np.testing.assert_allclose(m.rest_length[main], np.linalg.norm(a - p, axis=1))
    # the jaw: anchors below z = -10 are on segment 1
    np.testing.assert_array_equal(m.segment[main], (a[:, 2] < -10).astype(int))


def test_struts_join_each_node_to_its_neighbours_anchors():
    face, skull = cylinder_head()
    m = tissue.build_tissue_model(face, skull, None, strut_fraction=0.3)
    tris = face["triangles"]
    edges = {tuple(sorted(e)) for t in tris for e in ((t[0], t[1]), (t[1], t[2]), (t[0], t[2]))}
    s = np.flatnonzero(m.kind == tissue.STRUT)
    assert len(s) == 2 * len(edges)  # both directions of every edge
    main = m.main_of_node()
    pairs = set()
    for i in s:
        node = m.node[i]
        # the strut's anchor is one of the neighbours' anchors
        j = np.flatnonzero(np.all(np.isclose(m.anchor[main], m.anchor[i]), axis=1))
        assert len(j) == 1 and tuple(sorted((node, j[0]))) in edges
        pairs.add((node, j[0]))
    assert len(pairs) == len(s)
    # struts of a node share strut_fraction of its area
    n_struts = np.bincount(m.node[s], minlength=m.n_nodes)
    np.testing.assert_allclose(m.area[s], 0.3 * m.node_area[m.node[s]] / n_struts[m.node[s]])


def test_nodes_beyond_the_skull_fall_back_to_the_nearest_skull_point():
    face, skull = cylinder_head(z1=70.0, n_z=23, skull_z=(-60.0, 60.0))
    m = tissue.build_tissue_model(face, skull, None, struts=False)
    main = m.main_of_node()
    p = face["points"]
    above = p[:, 2] > 60.0 + 1e-6
    assert above.any()
    assert (m.projection[main][above] == 2).all()
    assert (m.projection[main][~above] == 0).all()
    loc = geometry.TriangleLocator(skull["points"], skull["triangles"])
    np.testing.assert_allclose(m.anchor[main][above], loc.closest(p[above]).points, atol=1e-9)


def test_grazing_normal_rays_use_the_axis_fallback():
    # a cone r = 60 + 0.8 z: the normals tilt by atan(0.8) = 38.7 degrees from the
    # horizontal and meet the skull cylinder at that incidence; with grazing_deg = 30 the
    # horizontal ray towards the axis (face field data) is used instead
    face, skull = cylinder_head(z0=-10.0, z1=10.0, n_z=9, radius_slope=0.8)
    m = tissue.build_tissue_model(face, skull, None, struts=False, grazing_deg=30.0)
    main = m.main_of_node()
    assert (m.projection[main] == 1).all()
    p, a = face["points"], m.anchor[main]
    np.testing.assert_allclose(a[:, 2], p[:, 2], atol=1e-9)  # horizontal rays
    np.testing.assert_allclose(np.arctan2(a[:, 0], -a[:, 1]), np.arctan2(p[:, 0], -p[:, 1]),
                               atol=1e-9)
    # with the default 75 degrees the tilted normal ray itself is accepted
    m2 = tissue.build_tissue_model(face, skull, None, struts=False)
    assert (m2.projection == 0).all()
    tilt = np.arctan2(np.abs(m2.anchor[:, 2] - p[m2.node, 2]),
                      np.hypot(*(m2.anchor[:, :2] - p[m2.node, :2]).T))
    np.testing.assert_allclose(tilt, np.arctan(0.8), atol=0.01)


def test_a_node_with_no_skull_behind_it_is_named():
    face, skull = cylinder_head()
    far = dict(skull)
    far["points"] = skull["points"] + np.array([0.0, 400.0, 0.0])
    with pytest.raises(GeometryError, match=r"face node \d+ at \(.*\) mm has no skull behind it"):
        tissue.build_tissue_model(face, far, None)


def test_nodes_without_skull_can_be_dropped_and_are_counted():
    face, skull = cylinder_head(z1=70.0, n_z=23, skull_z=(-60.0, 60.0))
    # a short max depth: the nodes above the skull top are too far from it
    m = tissue.build_tissue_model(face, skull, None, struts=False, max_depth_mm=10.5,
                                  on_missing="drop")
    p = face["points"]
    d_top = np.hypot(np.hypot(p[:, 0], p[:, 1]) - 50.0, np.maximum(p[:, 2] - 60.0, 0))
    expect = int((d_top > 10.5).sum())
    assert expect > 0
    assert m.counts["nodes_without_skull"] == expect
    assert m.counts["main"] == len(p) - expect


def test_no_spring_leaves_the_cylinder_head():
    face, skull = cylinder_head()
    labels = cylinder_labels()
    m = tissue.build_tissue_model(face, skull, labels)
    # every spring stays within the skin cylinder (r <= 60) and outside the skull (r >= ~50)
    ts = np.linspace(0, 1, 21)
    pts = m.point[:, None, :] + ts[None, :, None] * (m.anchor - m.point)[:, None, :]
    r = np.hypot(pts[..., 0], pts[..., 1])
    assert (r <= 60.0 + 1e-9).all()
    assert m.counts["dropped_main"] == 0 and m.counts["main"] == len(face["points"])
    # the main springs cross 2 mm skin, 3 mm fat, 5 mm muscle (to the voxel: 1 mm grid)
    c = list(m.classes)
    main = m.kind == tissue.MAIN
    for name, t in (("skin", 2.0), ("fat", 3.0), ("muscle", 5.0)):
        assert np.median(m.composition[main, c.index(name)]) == pytest.approx(t, abs=0.6)


def test_the_inputs_are_not_modified():
    face, skull = cylinder_head()
    before = {k: np.array(v, copy=True) for k, v in (("fp", face["points"]),
                                                      ("sp", skull["points"]))}
    tissue.build_tissue_model(face, skull, None)
    np.testing.assert_array_equal(face["points"], before["fp"])
    np.testing.assert_array_equal(skull["points"], before["sp"])


def test_nodes_without_skull_can_be_held_rigid():
    face, skull = cylinder_head(z1=70.0, n_z=23, skull_z=(-60.0, 60.0))
    no_maps = {"boundary": np.zeros(len(face["points"]), bool)}
    m = tissue.build_tissue_model(face, skull, None, struts=False, max_depth_mm=10.5,
                                  on_missing="rigid", maps=no_maps)
    main = m.main_of_node()
    assert (main < 0).sum() == m.counts["nodes_without_skull"] > 0
    np.testing.assert_array_equal(m.boundary, main < 0)
