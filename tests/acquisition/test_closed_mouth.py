"""Mouth corners of closed lips from the air behind them: the closed-lip phantom.

At 1 mm (clinical resolution) the corners must come within 2 mm of the truth (the ends
of the mouth slit, where the lips meet); at 3 mm the phantom's 2 mm layer of air is
below the CT's resolution, and the corners must be reported missing, with the reason.
"""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.acquisition import face_surface, range_scan
from pipeline.errors import InputError
from sample_volumes import make_phantom

CORNERS = ("cheilion_l", "cheilion_r")


@pytest.fixture(scope="module")
def closed_1mm():
    ph = make_phantom("full", seed=0, closed_lips=True)
    return ph, range_scan(ph.ct)


def _landmarks(scan, **kw):
    warn: list[str] = []
    lm = face_surface(scan, warn=warn, **kw).field_data["landmarks"]
    return lm, warn


def _err(lm, truth, name):
    return float(np.linalg.norm(np.subtract(lm[name]["position"], truth[name])))


@pytest.mark.slow
def test_closed_lips_corners_lie_within_2_mm_of_the_truth(closed_1mm):
    ph, scan = closed_1mm
    truth = ph.truth["landmarks"]
    lm, warn = _landmarks(scan, ct=ph.ct)
    for name in CORNERS:
        assert name in lm, warn
        assert _err(lm, truth, name) < 2.0, (name, _err(lm, truth, name))
        assert lm[name]["source"] == "auto"
        assert lm[name]["certainty"].startswith("low: closed lips")
    # either side of the stomion, at its height, a mouth's width apart
    st = np.asarray(lm["stomion"]["position"])
    left, right = (np.asarray(lm[n]["position"]) for n in CORNERS)
    assert left[0] > st[0] > right[0]
    assert abs(left[2] - st[2]) < 2.0 and abs(right[2] - st[2]) < 2.0
    assert 40.0 < np.linalg.norm(left - right) < 48.0  # truth: 44.3 mm
    # the stomion is the lip line in front of the air, not the deeper mentolabial sulcus
    assert _err(lm, truth, "stomion") < 2.0
    assert not any("implausible" in w or "mouth corners not detected" in w for w in warn)


@pytest.mark.slow
def test_closed_lips_without_the_ct_give_no_corners_and_say_why(closed_1mm):
    ph, scan = closed_1mm
    lm, warn = _landmarks(scan)
    assert not set(CORNERS) & set(lm)
    said = [w for w in warn if w.startswith("mouth corners not detected: the lips are closed")]
    assert len(said) == 1 and "no CT" in said[0]
    # and the groove taken for the stomion (here the mentolabial sulcus, 17 mm too low) is
    # marked uncertain, not given as sure
    assert lm["stomion"]["certainty"].startswith("low: the lips look closed")
    assert _err(lm, ph.truth["landmarks"], "stomion") > 10.0


def test_closed_lips_at_3_mm_leave_the_corners_missing_with_the_reason():
    ph = make_phantom("small", seed=0, closed_lips=True)
    lm, warn = _landmarks(range_scan(ph.ct), ct=ph.ct)
    assert not set(CORNERS) & set(lm)
    said = [w for w in warn if w.startswith("mouth corners not detected: the lips are closed")]
    assert len(said) == 1 and "no air behind them" in said[0], warn
    for name in CORNERS:
        assert f"landmark {name} not found automatically" in warn
    assert lm["stomion"]["certainty"].startswith("low: the lips look closed")


def test_open_lips_give_the_same_landmarks_with_the_ct(phantom_scan, phantom_small):
    # an open mouth's corners are its fissure's ends: the CT changes nothing
    with_ct, _ = _landmarks(phantom_scan, ct=phantom_small.ct)
    without, _ = _landmarks(phantom_scan)
    assert set(with_ct) == set(without) and set(CORNERS) <= set(with_ct)
    for name, d in with_ct.items():
        assert d["position"] == without[name]["position"], name
        assert d["certainty"] == without[name]["certainty"], name


def test_a_colour_volume_is_refused_as_the_ct(phantom_scan, phantom_small):
    with pytest.raises(InputError, match="ct must be a scalar"):
        face_surface(phantom_scan, ct=phantom_small.cryo)
