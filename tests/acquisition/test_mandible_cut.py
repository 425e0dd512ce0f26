"""The user's mandible cut in the skull stage (skull_surface(..., mandible_cut=...)).

On headsq (3.2 mm) and on the 3 mm phantom the teeth touch, so neither the
connected components nor (on real data) labels separate the mandible; the
user cuts it with a convex region, the surgery plan's ``[[cut]]`` schema.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from pipeline.acquisition import (
    face_surface,
    mandible_cut_from_spec,
    read_mandible_cut,
    skull_surface,
)
from pipeline.errors import FormatError, GeometryError, InputError, VolumeReadError
from pipeline.geometry import Cut, HalfSpace, cuts_from_specs
from pipeline.io import Volume
from pipeline.surgery import cut_skull, load_plan

# the jaw region tests/surgery/test_headsq.py cuts by hand in the surgery plan: below the
# occlusal level (3 mm above the stomion) and in front of the spine (45 mm behind it)
JAW_REGION = {"name": "jaw_region", "segment": "skull",
              "point": {"landmark": "stomion", "offset_mm": [0.0, 0.0, 3.0]},
              "normal": [0.0, 0.0, -1.0], "positive": "mandible",
              "bounds": [{"point": {"landmark": "stomion", "offset_mm": [0.0, 45.0, 0.0]},
                          "normal": [0.0, -1.0, 0.0]}]}
JAW_TOML = """\
name = "jaw_region"
segment = "skull"
positive = "mandible"
point = {landmark = "stomion", offset_mm = [0.0, 0.0, 3.0]}
normal = [0.0, 0.0, -1.0]
bounds = [{point = {landmark = "stomion", offset_mm = [0.0, 45.0, 0.0]}, normal = [0.0, -1.0, 0.0]}]
"""
HEADSQ_BONE = 1150.0  # headsq's bone iso-value in VTK's examples (scanner units)


def _largest_piece_share(triangles: np.ndarray, member: np.ndarray) -> float:
    """Share of the ``member`` vertices in the largest edge-connected piece among them."""
    t = triangles[member[triangles].all(axis=1)]
    e = np.concatenate([t[:, [0, 1]], t[:, [1, 2]], t[:, [2, 0]]])
    n = len(member)
    g = coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(n, n))
    _, lab = connected_components(g, directed=False)
    counts = np.bincount(lab[member])
    return counts.max() / member.sum()


@pytest.fixture(scope="module")
def headsq_landmarks(headsq_scan):
    return face_surface(headsq_scan).field_data["landmarks"]


@pytest.fixture(scope="module")
def headsq_cut(headsq, headsq_landmarks, tmp_path_factory):
    path = tmp_path_factory.mktemp("cut") / "jaw.toml"
    path.write_text(JAW_TOML, encoding="utf-8")
    warn: list[str] = []
    mesh = skull_surface(headsq, threshold=HEADSQ_BONE, mandible_cut=path,
                         landmarks=headsq_landmarks, warn=warn)
    return mesh, warn, path


def test_headsq_cut_segment_is_exactly_the_region(headsq_cut, headsq_landmarks):
    mesh, warn, path = headsq_cut
    refs = {k: np.asarray(d["position"]) for k, d in headsq_landmarks.items()}
    cut = cuts_from_specs([JAW_REGION], refs)[0]  # the surgery stage's reading of the table
    seg = mesh.point_data["segment"]
    # every segment-1 vertex inside the region, every vertex in the region segment 1
    np.testing.assert_array_equal(seg == 1, cut.inside(mesh.points))
    # and the surgery module, cutting the uncut skull with the same table, agrees on every
    # vertex and leaves the same triangles (those spanning the cut) as the kerf
    sk = cut_skull(mesh.points, mesh.triangles, None, [cut])
    np.testing.assert_array_equal(sk.vertex_segment == sk.names.index("mandible"), seg == 1)
    fd = mesh.field_data["skull"]
    assert fd["mandible_from"] == "cut"
    mc = fd["mandible_cut"]
    assert mc["kerf_triangles"] == int((sk.triangle_segment == -1).sum()) > 0
    assert mc["source"] == str(path) and mc["name"] == "jaw_region"
    np.testing.assert_allclose(mc["plane"]["point"], cut.plane.point)
    np.testing.assert_allclose(mc["bounds"][0]["point"], cut.bounds[0].point)
    assert mc["spec"]["point"] == JAW_REGION["point"]  # the cut as written
    assert mc["mandible_vertices"] == int(seg.sum())
    assert not any("not separable" in w for w in warn)


def test_headsq_cut_mandible_is_anatomically_plausible(headsq_cut, headsq_landmarks):
    mesh, _, _ = headsq_cut
    lm = {k: np.asarray(d["position"]) for k, d in headsq_landmarks.items()}
    seg = mesh.point_data["segment"] == 1
    p = mesh.points[seg]
    lo, hi = p.min(0), p.max(0)
    share = seg.mean()
    # the jaw below the occlusal level is a small part of this skull (cranium cut at the brow)
    assert 0.02 < share < 0.15, share
    # adult mandible below the occlusal plane: width 50-110 mm (intermolar ~60, bigonial
    # ~95), incisal edge to menton 25-55 mm, depth (front to the cut behind the molars)
    # at least 30 mm
    w, d, h = hi - lo
    assert 50 < w < 110 and 30 < d <= 45.5 and 25 < h < 55, (w, d, h)
    # on the midline between the mouth corners, and its front at the chin: the most
    # anterior mandible vertex within 10 mm of the soft-tissue pogonion's depth
    midx = 0.5 * (lm["cheilion_l"][0] + lm["cheilion_r"][0])
    assert abs(0.5 * (lo[0] + hi[0]) - midx) < 8.0
    assert abs(lo[1] - lm["pogonion"][1]) < 10.0
    # the lowest bone of the skull's front half belongs to the mandible (the chin), and the
    # condyles (average adult: 80 mm behind, 30 mm above the stomion) are not in it
    front = mesh.points[:, 1] < lm["stomion"][1] + 45.0
    assert seg[front][np.argmin(mesh.points[front, 2])]
    assert hi[2] < lm["stomion"][2] + 3.0 + 1e-9 and hi[1] < lm["stomion"][1] + 80.0
    # one piece of bone, not stray islands (hyoid, spine): 95.5 % of it is in the largest
    # piece; the rest are slivers the planes cut off (upper incisor tips at the occlusal level,
    # bone at the posterior bound) and inner (marrow) surfaces
    assert _largest_piece_share(mesh.triangles, seg) > 0.9


def test_a_plan_file_serves_both_stages(headsq, headsq_landmarks, tmp_path):
    """One file: the surgery plan's [[cut]] is the skull stage's mandible cut."""
    plan = {"name": "jaw", "cut": [JAW_REGION, {"name": "other", "segment": "mandible",
                                                "point": [0, 0, 0], "normal": [1, 0, 0],
                                                "positive": "left_half"}],
            "move": [{"segment": "mandible", "hinge_deg": 10.0}]}
    path = tmp_path / "plan.json"
    path.write_text(json.dumps(plan), encoding="utf-8")
    assert [c["name"] for c in load_plan(path).cuts] == ["jaw_region", "other"]
    cut = read_mandible_cut(path, landmarks=headsq_landmarks)
    refs = {k: np.asarray(d["position"]) for k, d in headsq_landmarks.items()}
    ref = cuts_from_specs([JAW_REGION], refs)[0]
    assert cut.name == "jaw_region" and (cut.segment, cut.positive) == ("skull", "mandible")
    np.testing.assert_allclose(cut.plane.point, ref.plane.point)
    np.testing.assert_allclose(cut.plane.normal, ref.plane.normal)
    np.testing.assert_allclose(cut.bounds[0].point, ref.bounds[0].point)


@pytest.fixture(scope="module")
def phantom_pair(phantom_small):
    """The label-derived skull and the skull cut by a region placed from the phantom's truth:
    below the occlusal level (the true stomion) and 10 mm behind the condylar centres (the
    spine's front is 20 mm further back)."""
    ph = phantom_small
    ax = ph.truth["condylar_axis"]
    mid = 0.5 * (np.asarray(ax["left"]) + np.asarray(ax["right"]))
    spec = {"name": "truth_jaw", "point": {"landmark": "stomion"}, "normal": [0.0, 0.0, -1.0],
            "bounds": [{"point": (mid + [0.0, 10.0, 0.0]).tolist(), "normal": [0.0, -1.0, 0.0]}]}
    ref = skull_surface(ph.ct, labels=ph.labels)
    warn: list[str] = []
    cut = skull_surface(ph.ct, mandible_cut=spec, landmarks=ph.truth["landmarks"], warn=warn)
    return ref, cut, mandible_cut_from_spec(spec, landmarks=ph.truth["landmarks"]), warn


def test_phantom_cut_agrees_with_the_labels_away_from_the_cut(phantom_pair, phantom_small):
    ref, mesh, cut, _ = phantom_pair
    np.testing.assert_array_equal(ref.points, mesh.points)  # same surface, only segment differs
    lab, got = ref.point_data["segment"] == 1, mesh.point_data["segment"] == 1
    voxel = max(phantom_small.ct.spacing)
    depth = cut.depth(mesh.points)
    far = np.abs(depth) > voxel  # more than one voxel from the region's boundary
    above = cut.plane.signed_distance(mesh.points) < 0  # above the occlusal plane
    agree = np.mean(lab[far] == got[far])
    # inside the region only mandible (no maxillary tooth, no spine)
    assert np.mean(lab[far & got]) > 0.99
    # every mandible vertex below the occlusal plane, in front of the bound, is cut out
    assert np.mean(got[far & lab & ~above]) > 0.99
    # the only disagreement away from the cut: the rami and condyles above the occlusal
    # plane, which no convex region below the upper teeth holds (the upper molars lie in
    # the convex hull of the mandible); they are ~15 % of the mandible, < 3 % of the skull
    wrong = far & (lab != got)
    assert np.all(lab[wrong] & above[wrong])
    assert np.mean(lab[far & above]) < 0.03
    assert agree > 0.97, agree
    assert mesh.field_data["skull"]["mandible_from"] == "cut"


def test_labels_take_precedence_over_the_cut(phantom_pair, phantom_small):
    ref, _, cut, _ = phantom_pair
    warn: list[str] = []
    both = skull_surface(phantom_small.ct, labels=phantom_small.labels, mandible_cut=cut,
                         warn=warn)
    np.testing.assert_array_equal(both.point_data["segment"], ref.point_data["segment"])
    assert both.field_data["skull"]["mandible_from"] == "labels"
    assert "mandible_cut" not in both.field_data["skull"]
    assert any("'truth_jaw'" in w and "ignored" in w for w in warn)


def _two_bones() -> Volume:
    """A ball (skull) and, 4 mm below and in front of it, a slab (mandible): two components."""
    z, y, x = np.mgrid[0:40, 0:40, 0:40].astype(float)
    a = np.zeros((40, 40, 40), np.int16)
    a[(x - 20) ** 2 + (y - 24) ** 2 + (z - 26) ** 2 < 100] = 1000
    a[(np.abs(x - 20) < 8) & (np.abs(y - 14) < 4) & (np.abs(z - 9) < 3)] = 1000
    return Volume(a, spacing=(2.0, 2.0, 2.0), units="HU", modality="CT")


def test_cut_takes_precedence_over_the_components(tmp_path):
    from pipeline.io import field_json, read_vtp

    ct = _two_bones()
    auto = skull_surface(ct, threshold=500, target_triangles=None)
    assert auto.field_data["skull"]["mandible_from"] == "components"
    # the cut takes only the left half of the slab (x > 40 mm) and none of the ball
    half = Cut("left_jaw", "skull", HalfSpace([40.0, 0.0, 0.0], [1.0, 0.0, 0.0]), "mandible",
               bounds=(HalfSpace([0.0, 0.0, 30.0], [0.0, 0.0, -1.0]),))
    mesh = skull_surface(ct, threshold=500, target_triangles=None, mandible_cut=half)
    seg = mesh.point_data["segment"] == 1
    np.testing.assert_array_equal(seg, half.inside(mesh.points))
    assert 0 < seg.sum() < (auto.point_data["segment"] == 1).sum()
    assert np.all(auto.point_data["segment"][seg] == 1)  # a part of the slab
    # the record survives the .vtp round trip
    mesh.write(tmp_path / "skull.vtp")
    fd = field_json(read_vtp(tmp_path / "skull.vtp"), "skull")
    assert fd["mandible_from"] == "cut" and fd["mandible_cut"]["name"] == "left_jaw"
    assert fd["mandible_cut"]["mandible_vertices"] == int(seg.sum())


def test_cut_selecting_no_vertex_or_every_vertex_is_an_error(phantom_small):
    ct = phantom_small.ct
    below = {"name": "under_the_chin", "point": [0.0, 0.0, -500.0], "normal": [0.0, 0.0, -1.0]}
    with pytest.raises(InputError, match=r"'under_the_chin'.*selects no vertex"):
        skull_surface(ct, mandible_cut=below)
    above = {"name": "everything", "point": [0.0, 0.0, 500.0], "normal": [0.0, 0.0, -1.0]}
    with pytest.raises(InputError, match=r"'everything'.*selects every vertex"):
        skull_surface(ct, mandible_cut=above)


@pytest.mark.parametrize("name, text, exc, match", [
    ("no_normal.json", '{"point": [0, 0, -50]}', InputError, r"no_normal\.json.*missing 'normal'"),
    ("nan.json", '{"point": [0, NaN, -50], "normal": [0, 0, -1]}', InputError,
     r"nan\.json.*\.point must be 3 finite numbers"),
    ("inf.toml", "point = [0.0, 0.0, -50.0]\nnormal = [0.0, inf, -1.0]\n", InputError,
     r"inf\.toml.*\.normal must be 3 finite numbers"),
    ("zero.toml", "point = [0.0, 0.0, -50.0]\nnormal = [0.0, 0.0, 0.0]\n", InputError,
     r"zero\.toml.*\.normal: direction must be non-zero"),
    ("short.json", '{"point": [0, -50], "normal": [0, 0, -1]}', InputError,
     r"short\.json.*\.point must be 3"),
    ("bound.json", '{"point": [0, 0, -50], "normal": [0, 0, -1], "bounds": [{"point": [0, 0, 0]}]}',
     InputError, r"bound\.json.*bounds\[0\] needs exactly 'point' and 'normal'"),
    ("typo.json", '{"point": [0, 0, -50], "normal": [0, 0, -1], "bound": []}', InputError,
     r"typo\.json.*unknown key.*'bound'"),
    ("maxilla.json", '{"point": [0, 0, -50], "normal": [0, 0, -1], "positive": "maxilla"}',
     InputError, r"maxilla\.json.*positive 'maxilla'"),
    ("two.json", '{"cut": [{"name": "a", "point": [0, 0, 0], "normal": [0, 0, -1]}, '
     '{"name": "a", "point": [0, 0, 9], "normal": [0, 0, -1]}]}', InputError,
     r"two\.json.*the mandible's cuts need different names, got \['a', 'a'\]"),
    ("none.json", '{"cut": [{"name": "le_fort", "point": [0, 0, 0], "normal": [0, 0, 1], '
     '"positive": "maxilla"}]}', InputError,
     r"none\.json.*'cut' holds no cut with positive = 'mandible' \(names \['le_fort'\]\)"),
    ("part.json", '{"cut": [{"point": [0, 0, 0], "normal": [0, 0, -1]}, '
     '{"point": [0, 0, 9], "normal": [0, 0, 0]}]}', InputError,
     r"part\.json.*'part_2'.*\.normal: direction must be non-zero"),
    ("list.json", "[1, 2, 3]", InputError, r"list\.json.*must be a table"),
    ("relative.json", '{"point": {"landmark": "stomion"}, "normal": [0, 0, -1]}', InputError,
     r"relative\.json.*unknown reference point 'stomion'.*face landmarks"),
    ("broken.json", '{"point": [0, 0, -50], ', FormatError, r"broken\.json: not valid JSON"),
    ("broken.toml", "point = [0, 0", FormatError, r"broken\.toml: not valid TOML"),
    ("cut.yaml", "point: [0, 0, -50]", FormatError, r"cut\.yaml.*unknown extension"),
])
def test_malformed_cut_files_name_the_file_and_the_key(tmp_path, name, text, exc, match):
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    with pytest.raises(exc, match=match):
        read_mandible_cut(path)


def test_cut_file_is_read_before_any_work(tmp_path):
    soft = Volume(np.full((8, 8, 8), 40, np.int16), units="HU", modality="CT")
    with pytest.raises(GeometryError, match="empty bone class"):
        skull_surface(soft, mandible_cut={"point": [0, 0, 0], "normal": [0, 0, 1]})
    with pytest.raises(VolumeReadError, match="no such file"):
        skull_surface(soft, mandible_cut=tmp_path / "missing.json")
    (tmp_path / "zero.json").write_text('{"point": [0, 0, 0], "normal": [0, 0, 0]}')
    with pytest.raises(InputError, match=r"zero\.json.*non-zero"):
        skull_surface(soft, mandible_cut=tmp_path / "zero.json")
    with pytest.raises(InputError, match="mandible_cut must be"):
        skull_surface(soft, mandible_cut=3)


def test_landmark_relative_cut_from_face_field_data(tmp_path):
    lm = {"stomion": {"position": [1.0, -80.0, -50.0], "method": "test"}}
    (tmp_path / "jaw.toml").write_text(JAW_TOML, encoding="utf-8")
    cut = read_mandible_cut(tmp_path / "jaw.toml", landmarks=lm)
    np.testing.assert_allclose(cut.plane.point, [1.0, -80.0, -47.0])
    np.testing.assert_allclose(cut.bounds[0].point, [1.0, -35.0, -50.0])
    np.testing.assert_allclose(cut.bounds[0].normal, [0.0, -1.0, 0.0])
    # 1 mm below the plane and in front of the bound: in; 1 mm above, or behind: out
    pts = np.array([[1.0, -70.0, -48.0], [1.0, -70.0, -46.0], [1.0, -30.0, -60.0]])
    np.testing.assert_array_equal(cut.inside(pts), [True, False, False])
