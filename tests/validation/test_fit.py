"""Inverse fitting (issue #16, item 3) on the session's small model (the small phantom
through the whole chain: 3000 face vertices, 11,894 render vertices, the calibrated AU
library). Targets are composed from known weights with the library itself, moved by a
rigid motion (3 degrees, 5.7 mm) and given Gaussian noise.

What the tests hold the fit to (measured numbers in the README, *Fitting weights*):

- noise-free, every separable weight back within 0.01 and the pose within 0.01 mm;
- with 0.3 mm noise on every target vertex, every separable weight within 4 of its
  reported standard errors and 80 % of them within 0.05 (the issue's figure, which
  this 12k-vertex face does not reach for every weight: the noise limits it, see the
  README), the residual at the noise;
- from the face's landmarks alone (13 on this face: no subnasale, no labrale
  superius; 0.3 mm noise), the mouth AUs the landmarks can tell apart within 0.1;
- the expression file written, composed by ``facefem express``, is the fitted face.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from pipeline.geometry import RigidTransform, TriangleLocator, rotation_about_axis
from pipeline.validation import fit_basis, fit_weights

MOTION = RigidTransform(rotation_about_axis([0.2, 0.3, 1.0], 3.0), [4.0, -2.0, 5.0])
#: 3-6 active AUs each, all separable on this face at 0.3 mm (asserted; each determined
#: to 0.04 or better there, not at the edge of max_sd = 0.05)
CASES = [{"12": 0.7, "26": 0.3, "6": 0.4},
         {"12": 0.5, "4": 0.5, "9": 0.3, "17": 0.4},
         {"4": 0.4, "27": 0.2, "10": 0.5, "9": 0.3, "17": 0.3, "12": 0.3}]


@pytest.fixture(scope="module")
def model(small_model):
    from pipeline.facs import AULibrary
    from pipeline.model import read_model

    d = small_model["model"]
    lib = AULibrary.load(d / "au_library.fau")
    face = read_model(d, parts=("face",)).face
    cp = TriangleLocator(lib.x0, lib.triangles).closest(np.array(list(face.landmarks.values())))
    return {"dir": d, "lib": lib, "face": face, "basis": fit_basis(lib),
            "lm": (list(face.landmarks), lib.triangles[cp.triangle], cp.bary)}


def _target(model, truth, noise, seed, *, emotions=None):
    """The composed face (moved by MOTION) with noise on every vertex, and its
    landmarks (noise too)."""
    lib = model["lib"]
    x = np.asarray(lib.compose(truth, emotions), float)
    rng = np.random.default_rng(seed)
    names, tri, bary = model["lm"]
    y = np.einsum("lk,lkd->ld", bary, x[tri]) + rng.normal(0.0, noise, (len(names), 3))
    return (MOTION.apply(x + rng.normal(0.0, noise, x.shape)),
            dict(zip(names, MOTION.apply(y), strict=True)), x)


def _errors(res, truth):
    ident = res.identifiability
    err = ident.values(res.weights) - ident.values(truth)
    se = np.array([res.standard_error[n] for n in ident.separable])
    return err, se


@pytest.mark.slow  # 10 s; left out of the run under ParaView's Python
def test_noise_free_surface_gives_the_weights_and_the_pose_back(model):
    lib = model["lib"]
    pts, _, exact = _target(model, CASES[2], 0.0, 0)
    # from the identity: the rigid part of the fit finds the 3 degrees, 5.7 mm
    res = fit_weights(lib, basis=model["basis"], surface=(pts, lib.triangles))
    assert set(CASES[2]) <= set(res.identifiability.separable), res.identifiability.separable
    err, _ = _errors(res, CASES[2])
    assert np.abs(err).max() < 0.01, dict(zip(res.identifiability.separable, err.round(4), strict=True))
    assert res.converged and res.rms_mm["backward"] < 0.01
    back = res.transform.apply(MOTION.apply(exact))  # the target's pose recovered
    assert np.abs(back - exact).max() < 0.01


@pytest.mark.slow  # 20 s
def test_surface_with_noise_is_within_its_standard_errors(model):
    """0.3 mm on every target vertex. The weights come back within 4 reported standard
    errors (the fit is unbiased and says how sure it is); 0.05 holds for at least 80 % of
    them (measured over 12 such fits: 86 %, the worst 0.08); the residual is the noise
    (0.3 mm along the normal)."""
    lib = model["lib"]
    errs, ratios, rms = [], [], []
    for i, truth in enumerate(CASES[1:]):
        pts, _, _ = _target(model, truth, 0.3, 10 + i)
        res = fit_weights(lib, basis=model["basis"], surface=(pts, lib.triangles))
        assert set(truth) <= set(res.identifiability.separable), res.identifiability.separable
        err, se = _errors(res, truth)
        errs += list(err)
        ratios += list(err / se)
        rms.append(res.rms_mm["backward"])
    errs, ratios = np.abs(errs), np.abs(ratios)
    assert ratios.max() < 4.0, ratios.max()
    assert np.mean(errs <= 0.05) >= 0.8, (np.mean(errs <= 0.05), errs.max())
    assert 0.2 < np.sqrt(np.mean(np.square(ratios))) < 2.0  # the standard errors are right
    assert np.allclose(rms, 0.3, atol=0.02)


def test_landmarks_alone_give_the_mouth_aus(model):
    """15 landmarks, 0.3 mm noise: at that noise they determine the lip corners (AU12)
    and the jaw (AU27; AU26 is half of it to them) to 0.05; those come back within 0.1.
    Without noise (stated 0.05 mm) they tell more mouth AUs apart, to 0.01."""
    lib, face = model["lib"], model["face"]
    for i, truth in enumerate([{"12": 0.6, "26": 0.3}, {"12": 0.8, "27": 0.4},
                               {"12": 0.3, "26": 0.6}]):
        _, lms, _ = _target(model, truth, 0.3, 20 + i)
        res = fit_weights(lib, basis=model["basis"], landmarks=lms,
                          model_landmarks=face.landmarks, landmark_sd_mm=0.3)
        mouth = [n for n in res.identifiability.separable if n in ("12", "26", "27")]
        assert "12" in mouth and len(mouth) == 2, res.identifiability.separable
        err, _ = _errors(res, truth)
        assert np.abs(err).max() < 0.1, dict(zip(res.identifiability.separable, err, strict=True))
    truth = {"12": 0.5, "15": 0.3, "17": 0.4, "26": 0.3}
    _, lms, _ = _target(model, truth, 0.0, 30)
    res = fit_weights(lib, basis=model["basis"], landmarks=lms, model_landmarks=face.landmarks,
                      landmark_sd_mm=0.05)
    assert set(truth) <= set(res.identifiability.separable)
    err, _ = _errors(res, truth)
    assert np.abs(err).max() < 0.01


def test_a_target_beyond_the_bounds_is_named(model):
    """AU26 folds into AU27 to the landmarks (about half of it): AU26 0.8 with AU27 0.8 is
    more than a full AU27, which no weights in [0, 1] reproduce. The fit ends at the bound
    and its notes say so, naming the folded AU; a target inside the bounds gets no such
    note."""
    lib, face = model["lib"], model["face"]
    notes = {}
    for key, truth in (("beyond", {"12": 0.5, "26": 0.8, "27": 0.8}),
                       ("inside", {"12": 0.5, "26": 0.4, "27": 0.3})):
        _, lms, _ = _target(model, truth, 0.0, 50)
        res = fit_weights(lib, basis=model["basis"], landmarks=lms,
                          model_landmarks=face.landmarks, landmark_sd_mm=0.3)
        ident = res.identifiability
        assert "27" in ident.separable and "26" in ident.folded, ident.separable
        value = dict(zip(ident.separable, ident.values(truth), strict=True))["27"]
        assert (value > 1.05) == (key == "beyond"), value
        notes[key] = [n for n in res.notes if "upper bound" in n]
        if key == "beyond":
            assert res.weights["27"] == pytest.approx(1.0, abs=1e-6)
    assert len(notes["beyond"]) == 1 and notes["beyond"][0].startswith("AU27 came back")
    assert "AU26 folds into it" in notes["beyond"][0]
    assert notes["inside"] == []


def test_emotions_are_fitted_as_emotions(model):
    lib = model["lib"]
    truth = {"happiness": 0.6, "surprise": 0.3}
    pts, _, _ = _target(model, {}, 0.0, 40, emotions=truth)
    res = fit_weights(lib, basis=fit_basis(lib, kind="emotions"), surface=(pts, lib.triangles),
                      max_points=4000)
    assert res.kind == "emotions" and res.expression()["aus"] == {}
    assert res.weights["happiness"] == pytest.approx(0.6, abs=0.01)
    assert res.weights["surprise"] == pytest.approx(0.3, abs=0.01)
    assert max(v for k, v in res.weights.items() if k not in truth) < 0.01


def test_basis_sides_and_the_wink(model):
    lib = model["lib"]
    both = fit_basis(lib)
    assert "12" in both.names and "46L" not in both.names and "46" in both.left_out
    sided = fit_basis(lib, sided=True)
    assert {"12L", "12R", "46L", "46R", "26"} <= set(sided.names) and "12" not in sided.names
    i, j, k = both.names.index("12"), sided.names.index("12L"), sided.names.index("12R")
    assert np.allclose(both.fields[i], sided.fields[j] + sided.fields[k], atol=1e-5)


def test_fit_cli_round_trip_through_express_and_the_picture(model, tmp_path, capsys):
    """``facefem fit`` writes an expression file that ``facefem express`` composes into the
    fitted face (fit.vtp's points) and, for a noise-free target, the target's face; and a
    picture that is not blank."""
    from pipeline.cli import main
    from pipeline.io import polydata_to_arrays, read_vtp, write_vtp
    from pipeline.pictures import is_blank

    truth = CASES[0]
    pts, lms, exact = _target(model, truth, 0.0, 50)
    target = write_vtp(pts, tmp_path / "target.vtp", triangles=model["lib"].triangles,
                       field_data={"landmarks": {k: v.tolist() for k, v in lms.items()}})
    out = tmp_path / "fit"
    assert main(["fit", str(model["dir"]), str(target), "-o", str(out)]) == 0
    cap = capsys.readouterr()
    assert "AU12" in cap.out and "written:" in cap.out
    assert "note: the model face has no subnasale" in cap.err  # this face has no units
    doc = json.loads((out / "fit.json").read_text())
    assert doc["target_kind"] == "surface" and doc["converged"]
    assert doc["weights"]["12"] == pytest.approx(0.7, abs=0.01)
    assert doc["identifiability"]["variables"]["43"]["status"] == "opposite"
    assert doc["identifiability"]["variables"]["45"]["status"] in ("folded", "weak",
                                                                  "not representable")
    assert doc["rms_after_mm"]["landmarks"] < 0.01 < doc["rms_before_mm"]["landmarks"]
    from PIL import Image

    assert not is_blank(np.asarray(Image.open(out / "fit.png").convert("RGB")))
    face = tmp_path / "express.vtp"
    assert main(["express", str(model["dir"]), "--expression",
                 str(out / "fit_expression.json"), "-o", str(face), "-q"]) == 0
    expressed = polydata_to_arrays(read_vtp(face))["points"]
    fitted = polydata_to_arrays(read_vtp(out / "fit.vtp"))
    assert np.abs(expressed - fitted["points"]).max() < 1e-4
    assert np.abs(expressed - exact).max() < 0.05  # weights rounded to 4 decimals, 0.01 off
    res = fitted["point_data"]["residual_mm"]
    assert np.nanmax(np.abs(res)) < 0.05 and np.isfinite(res).mean() > 0.95


def test_fit_cli_landmark_target_and_its_picture(model, tmp_path, capsys):
    from pipeline.cli import main

    _, lms, _ = _target(model, {"12": 0.8, "27": 0.4}, 0.0, 60)
    path = tmp_path / "lms.json"
    path.write_text(json.dumps({k: v.tolist() for k, v in lms.items()}))
    out = tmp_path / "fit"
    assert main(["fit", str(model["dir"]), str(path), "-o", str(out), "--landmark-sd", "0.3",
                 "-q"]) == 0
    doc = json.loads((out / "fit.json").read_text())
    assert doc["target_kind"] == "landmarks" and doc["units"] == {}
    assert doc["expression"]["aus"]["12"] == pytest.approx(0.8, abs=0.01)
    assert doc["expression"]["aus"]["27"] == pytest.approx(0.4, abs=0.01)
    assert set(doc["landmark_residuals_mm"]) == set(model["face"].landmarks)
    assert "seen too weakly" in capsys.readouterr().err
    assert (out / "fit.png").is_file() and (out / "fit.vtp").is_file()
