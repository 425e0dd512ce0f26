"""The surgery presets on the small phantom, through the acquisition and tissue stages
(the ``phantom_model`` fixture of conftest.py)."""

from __future__ import annotations

import json

import numpy as np
import pytest

pytestmark = pytest.mark.slow


def _rows(res):
    return {r["landmark"]: r for r in res.landmarks}


def test_mandibular_advancement_on_the_phantom(phantom_model, tmp_path):
    from pipeline.surgery import run_surgery

    model, _, _ = phantom_model
    out = run_surgery(model, "mandibular_advancement_5mm", tmp_path / "adv")
    res = out["result"]
    rows = _rows(res)
    assert -rows["pogonion"]["displacement_mm"][1] > 3.0
    assert rows["bony_pogonion"]["segment"] == "mandible_body"
    for name in ("glabella", "nasion"):
        assert rows[name]["total_mm"] < 0.1
    forehead = res.face_pre[:, 2] > 10.0
    assert np.linalg.norm(res.displacement[forehead], axis=1).max() < 0.1
    ratio = {r["soft"]: r for r in res.ratios}["pogonion"]["ratio_sagittal"]
    assert 0.5 < ratio < 1.2
    assert not [w for w in out["warnings"] if "intersects" in w]
    assert (tmp_path / "adv" / "landmarks.csv").is_file()


def test_jaw_rotation_on_the_phantom_opens_the_mouth(phantom_model, tmp_path):
    from pipeline.surgery import run_surgery

    model, ph, _ = phantom_model
    out = run_surgery(model, "jaw_rotation_15deg", tmp_path / "jaw")
    rows = _rows(out["result"])

    def gap(key):
        return np.linalg.norm(np.subtract(rows["labrale_inferius"][key],
                                          rows["labrale_superius"][key]))

    assert gap("post_mm") - gap("pre_mm") > 5.0
    assert rows["nasion"]["total_mm"] < 0.1
    # the lips are split along the lip line: the lower lip goes with the jaw, the upper
    # lip stays (with the lips joined it was dragged 4.3 mm down)
    assert rows["labrale_inferius"]["total_mm"] > 15.0
    assert rows["labrale_superius"]["total_mm"] < 1.0
    assert not [w for w in out["warnings"] if "intersects" in w]
    # the post-op model's condylar axis is the truth's (the condyles do not move)
    axis = json.loads((tmp_path / "jaw" / "model" / "condylar_axis.json").read_text())
    np.testing.assert_allclose(axis["left"], ph.truth["condylar_axis"]["left"], atol=1e-9)


def test_lefort1_on_the_phantom_moves_the_upper_lip(phantom_model, tmp_path):
    from pipeline.surgery import run_surgery

    model, _, _ = phantom_model
    out = run_surgery(model, "lefort1_advancement", tmp_path / "lf")
    res = out["result"]
    # the cut faces never count as a collision; the phantom's teeth touch at the mesh
    # resolution, so sliding the upper teeth over the lower ones may be reported
    assert all("mandible" in (c["segment"], c["other"]) for c in res.collisions)
    rows = _rows(res)
    assert rows["upper_incisor"]["segment"] == "maxilla"
    assert rows["a_point"]["segment"] == "maxilla"
    assert -rows["labrale_superius"]["displacement_mm"][1] > 1.5
    assert rows["pogonion"]["total_mm"] < 0.1 and rows["nasion"]["total_mm"] < 0.1


def test_tissue_model_in_memory_gives_the_same_face_as_the_model_folder(phantom_model, tmp_path):
    from pipeline.model import read_model
    from pipeline.surgery import load_plan, run_surgery, simulate_surgery

    model, ph, tissue_model = phantom_model
    m = read_model(model)
    res = simulate_surgery(m.face, m.skull.points, m.skull.triangles, m.skull_segment,
                           tissue_model, load_plan("mandibular_advancement_5mm"),
                           condylar_axis=ph.truth["condylar_axis"], check_collisions=False)
    ref = run_surgery(model, "mandibular_advancement_5mm", tmp_path / "o")["result"]
    np.testing.assert_allclose(res.face_post, ref.face_post, atol=1e-6)
