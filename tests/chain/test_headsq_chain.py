"""headsq (the real CT) through the whole chain with automatic landmarks: a smile comes out."""

import json

import numpy as np
import pytest

from pipeline.cli import main
from pipeline.io import polydata_to_arrays, read_vtp


@pytest.mark.slow
def test_headsq_runs_end_to_end_and_smiles(headsq_path, tmp_path):
    from pipeline.facs import load_calibration
    from pipeline.muscles import landmarks_from_polydata

    model = tmp_path / "headsq"
    assert main(["run", str(headsq_path), "--vertices", "4000", "--no-pictures", "-q",
                 "-o", str(model)]) == 0
    run = json.loads((model / "run.json").read_text())
    assert run["jaw"] is False  # headsq's jaw cannot be separated (recorded, not faked)
    lms = landmarks_from_polydata(read_vtp(model / "face.vtp"))
    assert {"pronasale", "stomion", "cheilion_l", "cheilion_r", "pogonion"} <= set(lms)

    def expressed(*args):
        out = tmp_path / "e.vtp"
        assert main(["express", str(model), *args, "-q", "-o", str(out)]) == 0
        return polydata_to_arrays(read_vtp(out))["points"]

    rest, smile = expressed("--au", "12=0"), expressed("--au", "12=1")
    assert np.isfinite(smile).all()
    for side, outward in (("cheilion_l", 1.0), ("cheilion_r", -1.0)):
        i = int(np.argmin(np.linalg.norm(rest - np.asarray(lms[side]), axis=1)))
        d = smile[i] - rest[i]
        assert d[2] > 0.5, (side, d)  # the corner rises (+z superior) ...
        assert outward * d[0] > 0.0, (side, d)  # ... and moves towards its own side
        # calibrated (pipeline/facs/data/calibration.toml): at least half the published
        # mean excursion of a maximal smile, at the corner's vertex
        assert np.linalg.norm(d) >= 0.5 * load_calibration()["smile"].mean, (side, d)
    # far from the mouth (the brow line at the top of the scan) nothing moves
    top = rest[:, 2] > np.percentile(rest[:, 2], 97)
    assert np.linalg.norm(smile[top] - rest[top], axis=1).max() < 0.5


@pytest.mark.slow
def test_headsq_with_its_own_proposed_cut_places_the_jaw_muscles_and_opens_the_mouth(
        headsq_path, tmp_path):
    # the acquisition's advice on a jaw it cannot separate: check the proposed cut, pass
    # it back. The proposal's bound is the jaw's own (between its rami and the spine): with
    # a fixed 45 mm bound the rami were left out, and the risorius' origin (over the ramus)
    # lay 42 mm from the mandible: the placement refused the model.
    from pipeline.muscles import load_template

    acq = tmp_path / "acq"
    assert main(["acquire", str(headsq_path), "-q", "-o", str(acq)]) == 0
    doc = json.loads((acq / "mandible_cut_proposed.json").read_text())
    found = doc["found"]
    assert found["bound"] == "between the jaw and the spine"
    assert found["jaw_behind_stomion_mm"] + 1.5 < found["behind_stomion_mm"] \
        < found["spine_behind_stomion_mm"] - 1.5
    model = tmp_path / "model"
    assert main(["run", str(headsq_path), "--vertices", "4000", "--no-pictures", "-q",
                 "--mandible-cut", str(acq / "mandible_cut_proposed.json"),
                 "-o", str(model)]) == 0
    run = json.loads((model / "run.json").read_text())
    assert run["jaw"] is True
    placed = json.loads((model / "muscles.json").read_text())["muscle"]
    on_jaw = {f"{m['name']}_{m['side']}" if m.get("side") else m["name"]
              for m in placed if m["bone"] == "mandible"}
    want = {n for n, m in load_template().muscles.items() if m.bone == "mandible"}
    assert on_jaw == want and {"risorius_l", "risorius_r"} <= on_jaw
    # the mandible is the region: nothing of it behind the bound, the rami up to it
    skull = polydata_to_arrays(read_vtp(model / "skull.vtp"))
    lms = json.loads((model / "acquisition.json").read_text())["landmarks"]
    st = np.asarray(lms["stomion"]["position"])
    back = -np.asarray(doc["cut"][0]["bounds"][0]["normal"])
    depth = (skull["points"] - st) @ back
    jaw = skull["point_data"]["segment"] == 1
    assert depth[jaw].max() < found["behind_stomion_mm"]
    assert depth[jaw].max() > found["jaw_behind_stomion_mm"] - 3.0

    def expressed(*args):
        out = tmp_path / "e.vtp"
        assert main(["express", str(model), *args, "-q", "-o", str(out)]) == 0
        return polydata_to_arrays(read_vtp(out))["points"]

    # the condyles stay with the skull above the cut: the hinge is traced up the rami to
    # where they meet the skull base, and the run says so. A mirror pair (z within 3 mm,
    # y within 5 mm; y is posterior), 85-115 mm apart, 30 mm or more above the cut and
    # 50 mm or more behind the chin (measured: 54-55 mm above the cut, 98 mm apart)
    from pipeline.model import read_model

    m = read_model(model)
    assert m.condylar_axis_source == "traced up the rami above the mandible cut"
    left, right = (np.asarray(m.condylar_axis[k]) for k in ("left", "right"))
    assert abs(left[2] - right[2]) < 3.0 and abs(left[1] - right[1]) < 5.0
    assert 85.0 < np.linalg.norm(left - right) < 115.0
    top = skull["points"][jaw, 2].max()
    pog = np.asarray(lms["pogonion"]["position"])
    for c in (left, right):
        assert c[2] > top + 30.0 and c[1] > pog[1] + 50.0
    assert any("traced up the rami" in w and "condylar_axis.json" in w
               for w in run["warnings"])
    # the jaw drop (AU26: the mandible turned 10 degrees about that hinge) moves the chin
    # down and back. The scan ends 6 mm under the chin and its border is clamped, so the
    # chin's skin follows the bone (19 mm at pogonion) only in part (measured 5.6 mm)
    rest, open_ = expressed("--au", "26=0"), expressed("--au", "26=1")
    chin = int(np.argmin(np.linalg.norm(rest - pog, axis=1)))
    d = open_[chin] - rest[chin]
    assert d[2] < -1.0 and d[1] > 2.0, d
