"""Uncertainty bands on the small phantom (3000 face vertices, its AU library built here):
zero-width ranges give no band, a wider range a wider one, the series law reproduces the
stored springs, the Latin hypercube fills every stratum, and the command writes what it
reports."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

from pipeline.errors import InputError
from pipeline.validation import _uncertainty as U

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def model_dir(phantom_model, tmp_path_factory):
    """The phantom's model (with its true landmarks: every aesthetic unit) and its AU
    library (placed muscles: the smile)."""
    from pipeline._chain import library_stage

    folder = tmp_path_factory.mktemp("uncertainty") / "model"
    shutil.copytree(phantom_model[0], folder)
    library_stage(folder)
    return folder


@pytest.fixture(scope="module")
def model(model_dir):
    from pipeline.model import read_model

    return read_model(model_dir)


def _fixed(model, **free):
    """Every range fixed at the model's value, except those given."""
    lengths, area, c_min, moduli = U._spring_arrays(model)
    out = {c: (moduli[c], moduli[c]) for c in ("skin", "fat", "muscle", "soft")}
    out["spring_scale"] = (1.0, 1.0)
    out.update(free)
    return out


def test_the_series_law_reproduces_the_stored_springs_and_scales_with_the_moduli(model):
    lengths, area, c_min, moduli = U._spring_arrays(model)
    k = U.spring_stiffness(lengths, area, moduli, min_compliance_mm=c_min)
    assert np.allclose(k, model.tissue.k, rtol=1e-12, atol=0)
    # k = A / max(sum l/E, c_min / E_max): every modulus doubled doubles every spring
    k2 = U.spring_stiffness(lengths, area, {c: 2 * v for c, v in moduli.items()},
                            min_compliance_mm=c_min)
    assert np.allclose(k2, 2 * k, rtol=1e-12, atol=0)
    assert np.allclose(U.spring_stiffness(lengths, area, moduli, min_compliance_mm=c_min,
                                          scale=0.5), 0.5 * k, rtol=1e-12)


def test_the_latin_hypercube_puts_one_sample_in_each_stratum():
    ranges = {"fat": (1.0, 8.0), "spring_scale": (0.5, 2.0), "skin": (35.0, 35.0)}
    draws = U.latin_hypercube(ranges, 10, seed=3)
    for name, (lo, hi) in ranges.items():
        if hi == lo:
            assert np.all(draws[name] == lo)
            continue
        stratum = np.floor(10 * np.log(draws[name] / lo) / np.log(hi / lo)).astype(int)
        assert sorted(stratum) == list(range(10)), name
    again = U.latin_hypercube(ranges, 10, seed=3)
    assert all(np.array_equal(draws[n], again[n]) for n in ranges)  # seeded


def test_zero_width_ranges_give_a_zero_band(model):
    res = U.uncertainty_bands(model, "lefort1_advancement", samples=3, ranges=_fixed(model))
    assert np.abs(res.face_post - model.face.points).max() > 2.0  # the plan moves the face
    for band in (res.postop, res.smile_band):
        assert band["std_mm"].max() < 1e-9 and np.abs(band["band90_mm"]).max() < 1e-9
    assert np.linalg.norm(res.smile, axis=1).max() > 0.5  # the smile is there


def test_doubling_a_range_widens_the_band(model):
    c, r = 3.25, 1.3  # fat: log-width doubled about the same centre, the same draws
    narrow = U.uncertainty_bands(model, "mandibular_advancement_5mm", samples=4,
                                 ranges=_fixed(model, fat=(c / r, c * r)))
    wide = U.uncertainty_bands(model, "mandibular_advancement_5mm", samples=4,
                               ranges=_fixed(model, fat=(c / r**2, c * r**2)))
    for key in ("postop", "smile_band"):
        a, b = getattr(narrow, key), getattr(wide, key)
        assert a["band90_mm"].max() > 1e-3  # the fat modulus matters
        assert b["band90_mm"].max() > 1.5 * a["band90_mm"].max(), key
        assert b["std_mm"].mean() > 1.5 * a["std_mm"].mean(), key


def test_bad_ranges_are_named():
    with pytest.raises(InputError, match=r"range of fat: min 5 > max 2"):
        U.parse_range("fat=5:2")
    with pytest.raises(InputError, match=r"NAME one of"):
        U.parse_range("bone=1:2")
    with pytest.raises(InputError, match=r"finite and > 0"):
        U.check_range("skin", (0.0, 10.0))
    assert U.parse_range("fat=2.5") == ("fat", (2.5, 2.5))


def test_the_command_writes_the_bands_it_reports(model_dir, tmp_path, capsys):
    from pipeline.cli import main
    from pipeline.io import polydata_to_arrays, read_vtp
    from pipeline.pictures import is_blank

    out = tmp_path / "unc"
    assert main(["uncertainty", str(model_dir), "lefort1_advancement", "--samples", "3",
                 "--range", "spring_scale=0.8:1.25", "-o", str(out)]) == 0
    printed = capsys.readouterr().out
    doc = json.loads((out / "uncertainty.json").read_text())
    assert doc["parameters"]["spring_scale"]["range"] == [0.8, 1.25]
    assert doc["parameters"]["fat"]["range"] == list(U.RANGES["fat"])
    assert "Samani" in doc["parameters"]["fat"]["source"]
    assert len(doc["drawn"]["skin"]) == 3
    arr = polydata_to_arrays(read_vtp(out / "uncertainty.vtp"))
    pd = arr["point_data"]
    unit = pd["unit"]
    for name, row in doc["postop_face"].items():
        m = np.ones(len(unit), bool) if name == "whole face" else \
            unit == 1 + ["forehead", "nose", "upper_lip", "lower_lip", "chin", "left_cheek",
                         "right_cheek"].index(name)
        assert row["points"] == int(m.sum())
        assert abs(row["band90_max_mm"] - pd["postop_band90_mm"][m].max()) < 1e-12
        assert abs(doc["smile"][name]["std_mean_mm"] - pd["smile_std_mm"][m].mean()) < 1e-12
    assert f"{doc['postop_face']['upper_lip']['band90_mean_mm']:10.2f}" in printed
    from PIL import Image

    assert not is_blank(np.asarray(Image.open(out / "uncertainty.png")))


def test_a_face_without_the_units_landmarks_still_gets_its_bands(small_model, tmp_path):
    """The session's automatic-landmark model lacks subnasale: no units, the whole face."""
    from pipeline.validation import run_uncertainty

    run = run_uncertainty(small_model["model"], "lefort1_advancement", tmp_path / "u",
                          samples=2)
    assert list(run["document"]["postop_face"]) == ["whole face"]
    assert any("aesthetic units" in n for n in run["document"]["notes"])
    assert np.all(run["units"] == 0) and (tmp_path / "u" / "uncertainty.vtp").is_file()
