"""The mandible region proposed when the CT does not separate the jaw (acquisition).

A synthetic bone: a skull slab above the occlusal level, a U-shaped jaw below it whose
rami rise into the slab (one surface, as where the teeth and condyles touch), and a
cervical spine behind it. The proposal must hold the whole jaw below the occlusal level
and none of the spine: one region when the rami end in front of the spine, the union of
three when they reach behind its front (as on vhf_head).
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from skimage.measure import marching_cubes

from pipeline.acquisition import proposed_mandible_cut, read_mandible_cut
from pipeline.model import Surface

STOMION = np.array([0.0, 0.0, 0.0])


def _bone(rami_back: float, spine_front: float, *, yaw_deg: float = 0.0):
    """Surface of the synthetic bone (1 mm grid), its jaw and spine vertices below the
    occlusal level (3 mm above the stomion), world frame turned by ``yaw_deg`` about z."""
    x, y, z = np.meshgrid(np.arange(-70, 71), np.arange(-20, 141), np.arange(-70, 31),
                          indexing="ij")
    slab = (z >= 6) & (z <= 25) & (np.abs(x) <= 60) & (y >= -5) & (y <= 135)
    body = (y >= 5) & (y <= 22) & (np.abs(x) <= 46) & (z >= -40) & (z <= 2)
    rami = (np.abs(x) >= 36) & (np.abs(x) <= 46) & (y >= 5) & (y <= rami_back) & \
        (z >= -40) & (z <= 8)
    r = spine_front + 12.0
    spine = ((x ** 2 + (y - r) ** 2) <= 12.0 ** 2) & (z >= -70) & (z <= 8)
    vol = (slab | body | rami | spine).astype(np.float32)
    verts, faces, _, _ = marching_cubes(np.pad(vol, 1), 0.5)
    pts = verts - 1 + [x.min(), y.min(), z.min()]
    below = pts[:, 2] < 3.0
    on_spine = below & (np.hypot(pts[:, 0], pts[:, 1] - r) <= 13.0)
    on_jaw = below & ~on_spine
    c, s = np.cos(np.radians(yaw_deg)), np.sin(np.radians(yaw_deg))
    rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return Surface(pts @ rot.T, faces.astype(np.int64)), on_jaw, on_spine


def _region(doc, tmp_path):
    path = tmp_path / "proposed.json"
    path.write_text(json.dumps(doc))
    return read_mandible_cut(path, landmarks={"stomion": STOMION.tolist()})


@pytest.mark.parametrize("yaw_deg", [0.0, 12.0])
def test_rami_ending_in_front_of_the_spine_get_one_region_bounded_between(tmp_path, yaw_deg):
    skull, jaw, spine = _bone(rami_back=70.0, spine_front=80.0, yaw_deg=yaw_deg)
    doc = proposed_mandible_cut({"stomion": STOMION.tolist()}, np.radians(yaw_deg),
                                skull=skull)
    assert len(doc["cut"]) == 1
    found = doc["found"]
    assert found["jaw_behind_stomion_mm"] == pytest.approx(70.5, abs=1.0)
    assert found["spine_behind_stomion_mm"] == pytest.approx(79.5, abs=1.0)
    assert 71.0 < found["behind_stomion_mm"] < 79.0
    inside = _region(doc, tmp_path).inside(skull.points)
    assert inside[jaw].all() and not inside[spine].any()
    assert not inside[skull.points[:, 2] > 3.0].any()  # the condyles stay with the skull
    assert "the spine begins 80 mm behind it" in doc["note"]


@pytest.mark.parametrize("yaw_deg", [0.0, -15.0])
def test_rami_reaching_behind_the_spines_front_get_three_regions_joined(tmp_path, yaw_deg):
    skull, jaw, spine = _bone(rami_back=96.0, spine_front=86.0, yaw_deg=yaw_deg)
    doc = proposed_mandible_cut({"stomion": STOMION.tolist()}, np.radians(yaw_deg),
                                skull=skull)
    assert [c["name"] for c in doc["cut"]] == [
        "mandible_proposed_body", "mandible_proposed_ramus_l", "mandible_proposed_ramus_r"]
    region = _region(doc, tmp_path)
    assert type(region).__name__ == "CutUnion"
    inside = region.inside(skull.points)
    assert inside[jaw].all() and not inside[spine].any()
    # a single convex region of the same extent would have taken the spine's front
    behind = jaw & (skull.points @ [-np.sin(np.radians(yaw_deg)),
                                    np.cos(np.radians(yaw_deg)), 0.0] > 86.0)
    assert behind.sum() > 100
    found = doc["found"]
    assert found["jaw_vertices_left_out"] == 0
    assert found["spine_half_width_mm"]["l"] == pytest.approx(12.0, abs=1.0)
    assert "three regions joined" in doc["note"]


def test_without_a_jaw_near_the_stomion_the_bound_is_fixed_and_says_why(tmp_path):
    skull, _, _ = _bone(rami_back=70.0, spine_front=80.0)
    far = STOMION + [0.0, -80.0, 0.0]  # the lips 80 mm in front of the jaw
    doc = proposed_mandible_cut({"stomion": far.tolist()}, 0.0, skull=skull)
    assert len(doc["cut"]) == 1 and doc["found"]["bound"] == "fixed"
    assert "within 30 mm of the stomion" in doc["found"]["reason"]
    assert "the rami behind it are left out" in doc["note"]
