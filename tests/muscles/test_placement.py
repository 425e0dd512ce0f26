"""Placement of the template muscles: TPS warp, snapping, ground truth, landmark files."""

import json

import numpy as np
import pytest

from pipeline import muscles as M
from pipeline.errors import GeometryError, InputError
from pipeline.model import Surface


def test_tps_interpolates_landmarks_and_reproduces_affine_maps():
    rng = np.random.default_rng(1)
    src = rng.normal(size=(12, 3)) * 40
    a = np.array([[1.05, 0.02, 0.0], [-0.03, 0.97, 0.05], [0.0, 0.04, 1.1]])
    t = np.array([3.0, -2.0, 5.0])
    warp = M.tps_warp(src, src @ a.T + t)
    np.testing.assert_allclose(warp(src), src @ a.T + t, atol=1e-8)
    q = rng.normal(size=(20, 3)) * 60
    np.testing.assert_allclose(warp(q), q @ a.T + t, atol=1e-6)  # affine part is exact
    bent = src + rng.normal(size=src.shape)
    np.testing.assert_allclose(M.tps_warp(src, bent)(src), bent, atol=1e-8)


def test_tps_rejects_coplanar_landmarks():
    src = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0], [2, 3, 0.0]])
    with pytest.raises(InputError, match="coplanar"):
        M.tps_warp(src, src)


def test_placement_matches_phantom_ground_truth(phantom, placed):
    truth = phantom["truth"]
    face, bones = phantom["face"], phantom["bones"]
    ins, ori, cen = [], [], []
    for name, m in placed.items():
        if name not in truth:
            continue
        t = truth[name]
        if m.type == "linear":
            # truth insertions hidden from the range scan (under the nose) are not on this
            # face surface: compare where the scanned surface holds them
            if face.closest(np.asarray(t["insertion"])[None])[1][0] < 1.5:
                ins.append(np.linalg.norm(m.insertion - t["insertion"]))
            ori.append(np.linalg.norm(m.origin - t["origin"]))
            # snapped: on the skin and on the right bone
            assert face.closest(m.insertion[None])[1][0] < 1e-6
            assert bones.get(m.bone, name).closest(m.origin[None])[1][0] < 1e-6
            assert m.bone == t["bone"], name
        else:
            cen.append(np.linalg.norm(m.centre - t["centre"]))
    ins, ori, cen = map(np.array, (ins, ori, cen))
    assert len(ins) >= 30 and len(cen) == 6
    # insertions lie in the landmark hull: most within a few mm of the truth (a few of the
    # phantom's truth points sit on the mouth slit's or the nostril's inner walls)
    assert np.median(ins) < 3.0
    assert np.mean(ins < 5.0) >= 0.75 and ins.max() < 12.0
    assert cen.max() < 5.0
    # origins: deep (orbit apex) or far (galea, parotid) ones are only reached as far as
    # the ray-cast outer bone surface allows; the bulk is close
    assert np.median(ori) < 6.0


def test_placement_is_mirror_symmetric_on_the_symmetric_phantom(placed):
    for name, m in placed.items():
        if not name.endswith("_l") or m.type != "linear":
            continue
        r = placed[name[:-2] + "_r"]
        np.testing.assert_allclose(r.insertion * [-1, 1, 1], m.insertion, atol=1e-6)
        np.testing.assert_allclose(r.origin * [-1, 1, 1], m.origin, atol=1e-6)


def test_missing_landmarks_are_named(phantom):
    lms = dict(phantom["landmarks"])
    del lms["pronasale"], lms["cheilion_r"]
    with pytest.raises(InputError, match=r"\['pronasale', 'cheilion_r'\]"):
        M.place_muscles(lms, phantom["face"], phantom["bones"])


def test_check_attachments_names_the_muscle(phantom, placed):
    face, bones = phantom["face"], phantom["bones"]
    M.check_attachments(placed, face, bones, tol_mm=1e-3)  # placed ones pass
    bad = dict(placed)
    m = placed["zygomaticus_major_l"]
    bad["zygomaticus_major_l"] = m.with_points(origin=m.origin + [0, -12.0, 0])
    with pytest.raises(InputError, match="zygomaticus_major_l: origin .* not on bone"):
        M.check_attachments(bad, face, bones)
    bad = dict(placed)
    bad["mentalis_r"] = placed["mentalis_r"].with_points(
        insertion=placed["mentalis_r"].insertion + [0, -15.0, 0])
    with pytest.raises(InputError, match="mentalis_r: insertion .* not on the face"):
        M.check_attachments(bad, face, bones)


def test_landmark_files_round_trip(tmp_path):
    lms = {"nasion": [0.0, -98.5, 2.25], "cheilion_l": [19.5, -88.0, -52.0]}
    (tmp_path / "a.json").write_text(json.dumps({"landmarks": lms}))
    assert M.read_landmarks(tmp_path / "a.json") == lms
    (tmp_path / "b.csv").write_text("name,x,y,z\n" + "".join(
        f"{k},{v[0]},{v[1]},{v[2]}\n" for k, v in lms.items()))
    assert M.read_landmarks(tmp_path / "b.csv") == lms
    # 3D Slicer markups in RAS: x and y flip
    mrk = {"@schema": "https://raw.githubusercontent.com/slicer/slicer/master/Modules/Loadable/"
                      "Markups/Resources/Schema/markups-schema-v1.0.3.json#",
           "markups": [{"type": "Fiducial", "coordinateSystem": "RAS", "controlPoints": [
               {"label": k, "position": [-v[0], -v[1], v[2]]} for k, v in lms.items()]}]}
    (tmp_path / "c.mrk.json").write_text(json.dumps(mrk))
    assert M.read_landmarks(tmp_path / "c.mrk.json") == lms
    mrk["markups"][0]["coordinateSystem"] = "LPS"
    for cp, v in zip(mrk["markups"][0]["controlPoints"], lms.values(), strict=True):
        cp["position"] = v
    (tmp_path / "d.mrk.json").write_text(json.dumps(mrk))
    assert M.read_landmarks(tmp_path / "d.mrk.json") == lms


def test_bad_landmarks_are_named(phantom):
    lms = dict(phantom["landmarks"])
    lms["nasion"] = [0.0, float("nan"), 1.0]
    with pytest.raises(InputError, match="landmark 'nasion' must be three finite numbers"):
        M.place_muscles(lms)


def test_acquisition_landmark_format_and_few_landmarks(phantom, placed):
    # acquisition stores {"position": [...], "source": ...}; eye corners may be missing
    keep = ("nasion", "pronasale", "stomion", "pogonion", "cheilion_l", "cheilion_r",
            "glabella", "menton", "labrale_inferius")
    lms = {k: {"position": phantom["landmarks"][k], "source": "auto"} for k in keep}
    few = M.place_muscles(lms, phantom["face"], phantom["bones"])
    ins = [np.linalg.norm(few[n].insertion - placed[n].insertion)
           for n in few if few[n].type == "linear"]
    # the mouth and chin stay put; only the eye region loses its anchors
    for n in ("zygomaticus_major_l", "depressor_anguli_oris_r", "mentalis_l"):
        assert np.linalg.norm(few[n].insertion - placed[n].insertion) < 2.0, n
    assert np.median(ins) < 4.0


def test_bone_mesh_without_mandible_serves_both():
    pts = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1.0]])
    tris = np.array([[0, 1, 2], [0, 1, 3]])
    b = M.BoneSurfaces.from_arrays(pts, tris, np.zeros(4, int))
    assert b.get("mandible", "m") is b.get("skull", "m")
    b = M.BoneSurfaces.from_arrays(pts, tris, np.array([0, 0, 0, 1]))
    assert b.get("skull", "m").n_points == 3 and b.get("mandible", "m") is b.get("skull", "m")


def test_muscles_beyond_the_scan_error_or_drop(phantom):
    # a bone scan that ends 20 mm above the nasion (headsq ends at the brows)
    skull = phantom["bones"].surfaces["skull"]
    keep = np.all(skull.points[skull.triangles][:, :, 2] < 22.0, axis=1)
    used = np.unique(skull.triangles[keep])
    remap = -np.ones(skull.n_points, int)
    remap[used] = np.arange(len(used))
    low = Surface(skull.points[used], remap[skull.triangles[keep]])
    bones = M.BoneSurfaces({"skull": low, "mandible": phantom["bones"].surfaces["mandible"]})
    with pytest.raises(GeometryError,
                       match="frontalis_medial_l: its warped origin lies .* from the skull"):
        M.place_muscles(phantom["landmarks"], phantom["face"], bones)
    warn = []
    placed = M.place_muscles(phantom["landmarks"], phantom["face"], bones, on_missing="drop",
                             warn=warn)
    dropped = {f"{b}_{s}" for b in ("frontalis_medial", "frontalis_lateral") for s in "lr"}
    assert dropped <= set(M.load_template().muscles) - set(placed)
    assert all(any(n in w for w in warn) for n in dropped)
    assert "zygomaticus_major_l" in placed


def _cut_surface(surf, keep_tri):
    used = np.unique(surf.triangles[keep_tri])
    remap = -np.ones(surf.n_points, int)
    remap[used] = np.arange(len(used))
    return Surface(surf.points[used], remap[surf.triangles[keep_tri]])


def test_a_muscle_the_scan_covers_must_be_placed(phantom):
    # bone only above z = 0: the cheek muscles' origins (maxilla, zygoma) have no bone to
    # snap to although the scanned face covers them: an error naming a muscle, not a drop
    skull = phantom["bones"].surfaces["skull"]
    high = _cut_surface(skull, np.all(skull.points[skull.triangles][:, :, 2] > 0.0, axis=1))
    bones = M.BoneSurfaces({"skull": high, "mandible": phantom["bones"].surfaces["mandible"]})
    with pytest.raises(GeometryError, match=r"muscle \w+ cannot be placed although the scan "
                                            "covers it"):
        M.place_muscles(phantom["landmarks"], phantom["face"], bones, on_missing="outside_scan")
    # bone and face both end 20 mm above the nasion (headsq): the frontalis lies above
    # the scan and is left out, named; the rest is placed
    low = _cut_surface(skull, np.all(skull.points[skull.triangles][:, :, 2] < 22.0, axis=1))
    bones = M.BoneSurfaces({"skull": low, "mandible": phantom["bones"].surfaces["mandible"]})
    face = phantom["face"]
    cut_face = _cut_surface(face, np.all(face.points[face.triangles][:, :, 2] < 22.0, axis=1))
    warn = []
    placed = M.place_muscles(phantom["landmarks"], cut_face, bones, on_missing="outside_scan",
                             warn=warn)
    assert "frontalis_medial_l" not in placed and "zygomaticus_major_l" in placed
    assert any("frontalis_medial_l" in w and "outside the scanned face" in w for w in warn)
