"""Hard-tissue landmarks on phantom skulls against the phantom's analytic truth.

The skull surfaces come from the phantom CT by the acquisition's skull stage (marching
cubes at 2 mm steps, decimated), with the reference labels for the mandible; the soft
landmarks and the condylar axis are the truth's, so that only the hard-tissue detection
is tested here (the chain's own landmarks are used by the surgery tests).
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from pipeline.acquisition import read_points, skull_surface
from pipeline.cephalometry import HARD_LANDMARKS, MIDLINE_LANDMARKS, detect_hard_landmarks
from pipeline.errors import InputError
from pipeline.io import MARKUPS_SCHEMA, Volume, write_markups
from sample_volumes import make_phantom, pose_matrix


def _detect(ph):
    s = skull_surface(ph.ct, labels=ph.labels)
    return detect_hard_landmarks(s.points, s.triangles, s.point_data["segment"],
                                 soft_landmarks=ph.truth["landmarks"],
                                 condylar_axis=ph.truth["condylar_axis"])


def _errors(found, truth):
    return {k: float(np.linalg.norm(found.points[k] - np.asarray(v)))
            for k, v in truth.items() if k in found.points}


#: At the small phantom's 3 mm voxels the 3 mm joint space is one voxel: the condyle merges
#: with its fossa, the mandible's highest point near it is its lateral pole (10-12 mm from
#: condylion), and the detection reports condylion as not resolved (checked below).
COARSE_LIMIT = ("condylion_l", "condylion_r")


def _coarse_condylion_reported(found):
    for k in COARSE_LIMIT:
        assert k not in found.points and "not resolved" in found.missing[k], k


@pytest.fixture(scope="module")
def small():
    ph = make_phantom("small", seed=0)
    return ph, _detect(ph)


def test_truth_has_every_landmark_and_a_point_on_the_maxilla(small):
    ph, _ = small
    truth = ph.truth["hard_landmarks"]
    assert set(truth) == set(HARD_LANDMARKS)
    # the A point was 43 mm behind the maxilla: the truth's lies on its front
    a = np.asarray(truth["a_point"])
    assert ph.bone_distance(a[None])[0] == pytest.approx(0.0, abs=0.3)
    assert a[1] < -75.0 and abs(a[0]) < 1e-9


def test_small_phantom_landmarks_within_4_mm_and_midline_on_the_plane(small):
    ph, found = small
    err = _errors(found, ph.truth["hard_landmarks"])
    assert set(err) == set(ph.truth["hard_landmarks"]) - set(COARSE_LIMIT)
    assert max(v for k, v in err.items() if k not in COARSE_LIMIT) < 4.0, err
    assert set(found.missing) == set(COARSE_LIMIT)
    _coarse_condylion_reported(found)
    fr = found.frame
    # the symmetric phantom's midsagittal plane is x = 0
    assert np.degrees(np.arccos(abs(fr.lateral[0]))) < 1.0
    assert abs(fr.origin[0]) < 0.5
    for k in MIDLINE_LANDMARKS:
        assert abs(fr.local(found.points[k])[0, 0]) < 0.5, k


@pytest.mark.slow
def test_full_phantom_landmarks_within_2_mm():
    ph = make_phantom("full", seed=0)
    err = _errors(_detect(ph), ph.truth["hard_landmarks"])
    assert len(err) == 18 and max(err.values()) < 2.0, err


def test_a_mirrored_phantom_gives_mirrored_landmarks(small):
    ph, found = small
    ct, lab = ph.ct, ph.labels
    assert np.allclose(ct.direction, np.eye(3))
    c = 2.0 * ct.origin[0] + (ct.array.shape[2] - 1) * ct.spacing[0]

    def flip(v):
        return Volume(np.ascontiguousarray(v.array[:, :, ::-1]), spacing=v.spacing,
                      origin=v.origin, direction=v.direction)

    def mirror(p):
        return np.array([c - p[0], p[1], p[2]])

    def side(name):
        return name[:-1] + {"l": "r", "r": "l"}[name[-1]] if name[-2:] in ("_l", "_r") else name

    soft = {side(k): mirror(v) for k, v in ph.truth["landmarks"].items()}
    axis = {"left": mirror(ph.truth["condylar_axis"]["right"]),
            "right": mirror(ph.truth["condylar_axis"]["left"])}
    s = skull_surface(flip(ct), labels=flip(lab))
    m = detect_hard_landmarks(s.points, s.triangles, s.point_data["segment"],
                              soft_landmarks=soft, condylar_axis=axis)
    for k, p in found.points.items():
        if k in COARSE_LIMIT:
            continue
        # the mirror of the left point is the mirrored head's right one
        # (3 mm voxels: the flipped grid samples the anatomy at other places)
        assert np.linalg.norm(m.points[side(k)] - mirror(p)) < 3.0, k


POSE = pose_matrix((10.0, 10.0, 10.0), (4.0, -6.0, 3.0))


@pytest.fixture(scope="module")
def rotated():
    ph = make_phantom("small", seed=0, pose=POSE)
    return ph, _detect(ph)


def test_a_phantom_rotated_10_degrees_about_each_axis_gives_the_rotated_landmarks(rotated):
    pose = POSE
    ph, found = rotated
    err = _errors(found, ph.truth["hard_landmarks"])  # the truth is posed with the head
    assert len(err) == 16
    _coarse_condylion_reported(found)
    assert max(v for k, v in err.items() if k not in COARSE_LIMIT) < 4.0, err
    upright = make_phantom("small", seed=0).truth["hard_landmarks"]
    r, t = pose[:3, :3], pose[:3, 3]
    for k, v in upright.items():
        np.testing.assert_allclose(ph.truth["hard_landmarks"][k], r @ np.asarray(v) + t,
                                   atol=1e-9)


def test_given_points_win_and_bad_ones_are_refused(small):
    ph, found = small
    s = skull_surface(ph.ct, labels=ph.labels)
    g = {"a_point": [1.0, -80.0, -40.0]}
    h = detect_hard_landmarks(s.points, s.triangles, s.point_data["segment"],
                              soft_landmarks=ph.truth["landmarks"], given=g)
    np.testing.assert_array_equal(h.points["a_point"], g["a_point"])
    assert h.given == {"a_point"}
    with pytest.raises(InputError, match="unknown hard-tissue landmark 'a_pt'"):
        detect_hard_landmarks(s.points, s.triangles, given={"a_pt": [0, 0, 0]})
    with pytest.raises(InputError, match="'ans' must be 3 finite numbers"):
        detect_hard_landmarks(s.points, s.triangles, given={"ans": [0, np.nan, 0]})
    bad = s.points.copy()
    bad[0, 0] = np.inf
    with pytest.raises(InputError, match="finite"):
        detect_hard_landmarks(bad, s.triangles)


def test_without_a_mandible_segment_the_reasons_are_given(small):
    ph, _ = small
    s = skull_surface(ph.ct, labels=ph.labels)
    # one piece, and no stomion to split the jaws by: the mandible's points are missing
    soft = {k: v for k, v in ph.truth["landmarks"].items() if k != "stomion"}
    h = detect_hard_landmarks(s.points, s.triangles, None, soft_landmarks=soft)
    for k in ("lower_incisor", "bony_menton", "gonion_l", "condylion_r"):
        assert k not in h.points and "not a separate segment" in h.missing[k]
    assert "gonion_l" in h.missing


def test_a_mandible_cut_at_the_occlusal_level_keeps_gonion(small):
    """The acquisition's proposed cut ends the mandible 3 mm above the stomion: the angle
    and the lower ramus are in it, the condyles stay with the skull. Gonion comes from
    the ramus border that is left (the same point as on the whole mandible); condylion is
    missing and says why. Cut just above the angle (less than 10 mm of the ramus' border
    left) gonion is missing too, with its reason, not guessed."""
    ph, whole = small
    s = skull_surface(ph.ct, labels=ph.labels)
    seg = np.asarray(s.point_data["segment"]).copy()
    fr = whole.frame
    loc = fr.local(s.points)
    top = fr.local(np.asarray(ph.truth["landmarks"]["stomion"]))[0, 2] + 3.0
    cut = seg.copy()
    cut[(seg == 1) & (loc[:, 2] > top)] = 0
    h = detect_hard_landmarks(s.points, s.triangles, cut, soft_landmarks=ph.truth["landmarks"],
                              frame=fr)
    truth = ph.truth["hard_landmarks"]
    for side in ("l", "r"):
        g = h.points[f"gonion_{side}"]
        assert np.linalg.norm(g - whole.points[f"gonion_{side}"]) < 0.5
        assert np.linalg.norm(g - np.asarray(truth[f"gonion_{side}"])) < 4.0
        assert f"condylion_{side}" not in h.points
        assert "cut below the condyles" in h.missing[f"condylion_{side}"]
    # the midline points do not depend on the rami
    for k in ("lower_incisor", "bony_menton", "b_point"):
        assert np.linalg.norm(h.points[k] - whole.points[k]) < 1e-9
    low = max(fr.local(whole.points[f"gonion_{side}"])[0, 2] for side in ("l", "r")) + 5.0
    cut = seg.copy()
    cut[(seg == 1) & (loc[:, 2] > low)] = 0
    h = detect_hard_landmarks(s.points, s.triangles, cut, soft_landmarks=ph.truth["landmarks"],
                              frame=fr)
    for side in ("l", "r"):
        assert f"gonion_{side}" not in h.points
        assert "less than 10 mm of its posterior border" in h.missing[f"gonion_{side}"]


def test_markups_round_trip(tmp_path, small):
    _, found = small
    path = write_markups(tmp_path / "lm.mrk.json", found.points,
                         descriptions=HARD_LANDMARKS)
    doc = json.loads(path.read_text())
    assert doc["@schema"] == MARKUPS_SCHEMA
    mk = doc["markups"][0]
    assert mk["type"] == "Fiducial" and mk["coordinateSystem"] == "LPS"
    assert [c["label"] for c in mk["controlPoints"]] == list(found.points)
    back = read_points(path)
    for k, v in found.points.items():
        np.testing.assert_array_equal(back[k], v)
    with pytest.raises(InputError, match="must end with .mrk.json"):
        write_markups(tmp_path / "lm.txt", found.points)
