"""AU calibration: the AUs at intensity 1.0 reach the published 3-D measurements.

The logic on an analytic FEM (a face that moves 0.5 mm per N where it is pulled), then
the chain's models: the small phantom (3 mm voxels, 3000 vertices) and the full phantom
(1 mm, 5000 vertices) of the README's script, measured from the files they wrote.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from pipeline.errors import InputError
from pipeline.facs import (
    AULibrary,
    Measure,
    calibrate_muscles,
    load_calibration,
    marker,
    skin_points,
)
from pipeline.facs._calibration import measure_values
from pipeline.model import read_model
from pipeline.muscles import MuscleField, load_template, parse_muscles

COMPLIANCE = 0.5  # mm per N of the analytic FEM, spread over a Gaussian of 12 mm


def _solver(pts):
    d2 = ((pts[:, None, :] - pts[None, :, :]) ** 2).sum(axis=2)
    c = COMPLIANCE * np.exp(-d2 / (2 * 12.0 ** 2))
    return lambda f: c @ f


def _displacement(pts, fields):
    """Each muscle's displacement of the analytic FEM (what calibrate_muscles is given)."""
    solve = _solver(pts)
    return lambda name: solve(fields[name].forces)


def _face():
    """A grid of skin points in front of the template head (3 mm apart), with the
    template's muscles and landmarks (they act at and are measured on the nearest
    vertex)."""
    tpl = load_template()
    xs, zs = np.meshgrid(np.arange(-60.0, 61.0, 3.0), np.arange(-110.0, 41.0, 3.0))
    pts = np.column_stack([xs.ravel(), np.full(xs.size, -90.0), zs.ravel()])
    return tpl, pts


def _fields(muscles, pts):
    """Each muscle pulls its insertion's nearest vertex by its force, straight up (+z)."""
    out = {}
    for name, m in muscles.items():
        at = m.insertion if m.type == "linear" else m.centre
        f = np.zeros_like(pts)
        f[np.argmin(np.linalg.norm(pts - np.asarray(at), axis=1)), 2] = m.force
        out[name] = MuscleField(None, f, np.zeros(len(pts)))
    return out


def _units(muscles, facs_codes=("12", "1", "2", "15")):
    from pipeline.facs import load_facs

    sides: dict[str, str] = {}
    for m in muscles.values():
        sides[m.base] = sides.get(m.base, "") + m.side
    units = load_facs().unit_muscles(sides, missing="skip")
    return {k: v for k, v in units.items() if v["au"] in facs_codes}


def _lms(tpl):
    return {k: v.tolist() for k, v in tpl.landmarks.items()}


def test_bundled_measures_are_cited_and_consistent():
    ms = load_calibration()
    assert {"smile", "brow_raise"} <= set(ms)
    for m in ms.values():
        assert m.low <= m.mean <= m.high and m.sd > 0 and m.n > 0
        assert "2012" in m.source and m.points and m.aus
    assert ms["smile"].aus == ("12",) and ms["smile"].points == ("cheilion_l", "cheilion_r")


def test_gains_make_each_measure_its_published_mean_and_others_take_the_smiles():
    tpl, pts = _face()
    mus, lms = tpl.muscles, _lms(tpl)
    fields = _fields(mus, pts)
    placed, scaled, rec = calibrate_muscles(
        mus, fields, units=_units(mus), displacement=_displacement(pts, fields), points=pts,
        landmarks=lms)
    measures = load_calibration()
    # the value by hand: each marker's mean displacement of the two muscles' pulls
    solve = _solver(pts)
    verts = skin_points(["cheilion_l", "cheilion_r"], lms, pts, mus)
    d12 = solve(sum(fields[n].forces for n in ("zygomaticus_major_l", "zygomaticus_major_r")))
    want = np.mean([np.linalg.norm(d12[marker(pts, verts[p])].mean(axis=0))
                    for p in ("cheilion_l", "cheilion_r")])
    assert want > 0.1
    smile = rec["measures"]["smile"]
    assert smile["template_mm"] == pytest.approx(want, rel=1e-6)
    assert smile["gain"] == pytest.approx(measures["smile"].mean / want, rel=1e-6)
    assert set(smile["muscles"]) == {"zygomaticus_major_l", "zygomaticus_major_r"}
    # after: every measure is its published mean, solved again with the scaled fields
    for name, m in measures.items():
        disp = {}
        for code in m.aus:
            disp[code] = solve(sum(w * scaled[mn].forces
                                   for u in _units(placed, (code,)).values()
                                   for mn, w in u["muscles"].items()))
        markers = {k: marker(pts, v) for k, v in skin_points(m.points, lms, pts,
                                                              placed).items()}
        assert measure_values(disp, markers, m) == pytest.approx(m.mean, rel=1e-6), name
    # the forces are the template's times the gains; the muscles of no measure take the
    # smile's, and say so
    for name, m in placed.items():
        g = next((r["gain"] for r in rec["measures"].values() if name in r["muscles"]),
                 smile["gain"])
        assert m.force == pytest.approx(mus[name].force * g, rel=1e-12), name
        assert "template" in m.meta["note"]
    assert rec["other_gain"] == smile["gain"] and rec["other_gain_from"] == "smile"
    assert "depressor_anguli_oris_l" in rec["other_muscles"]


def test_a_measure_without_its_points_is_skipped_with_the_reason():
    tpl, pts = _face()
    lms = {k: v for k, v in _lms(tpl).items() if not k.startswith("cheilion")}
    mus = tpl.muscles
    fields = _fields(mus, pts)
    _, _, rec = calibrate_muscles(mus, fields, units=_units(mus),
                                  displacement=_displacement(pts, fields), points=pts,
                                  landmarks=lms)
    assert "smile" not in rec["measures"]
    assert "cheilion_l is not defined" in rec["skipped"]["smile"]
    # without the smile the others take the geometric mean of those made (the brow's)
    assert rec["other_gain"] == pytest.approx(rec["measures"]["brow_raise"]["gain"])


def test_a_muscle_in_two_measures_is_an_error():
    tpl, pts = _face()
    mus = tpl.muscles
    ms = dict(load_calibration())
    ms["also_smile"] = Measure("also_smile", "x", ("12",), ("cheilion_l",), 5.0, 1.0, 4.0,
                               6.0, 1, "test")
    with pytest.raises(InputError, match="in two measures"):
        fields = _fields(mus, pts)
        calibrate_muscles(mus, fields, units=_units(mus),
                          displacement=_displacement(pts, fields), points=pts,
                          landmarks=_lms(tpl), measures=ms)


# -- the chain's models ------------------------------------------------------------------

def _measured(folder):
    """Each measure's value in the written library (its render fields at the face
    vertices), the calibration record and the muscles as written."""
    model = read_model(folder)
    lib = AULibrary.load(folder / "au_library.fau")
    rec = json.loads((folder / "calibration.json").read_text())
    placed = parse_muscles(json.loads((folder / "muscles.json").read_text()))
    n, fields = model.face.n_points, lib.named_fields()
    pts = model.face.points
    lms = {k: v.tolist() for k, v in model.landmarks.items()}
    out = {}
    for name, m in load_calibration().items():
        disp = {c: fields[f"AU{c}"][:n].astype(float) for c in m.aus}
        markers = {k: marker(pts, v) for k, v in skin_points(m.points, lms, pts,
                                                              placed).items()}
        out[name] = measure_values(disp, markers, m)
    return out, rec, placed


@pytest.fixture(scope="module")
def calibrated(small_model, readme_run):
    work, _ = readme_run
    return {"3 mm": small_model["model"], "1 mm": work / "my_model"}


# the chain's models (the 1 mm one is the README script's, which needs pyvista): slow, and
# so not run under ParaView's Python, which has no pyvista
@pytest.mark.slow
@pytest.mark.parametrize("which", ["3 mm", "1 mm"])
def test_the_phantoms_calibrated_aus_are_within_the_published_ranges(calibrated, which):
    values, rec, placed = _measured(calibrated[which])
    template = {m.name: m.force for m in load_template().muscles.values()}
    assert not rec["skipped"], rec["skipped"]
    for name, m in load_calibration().items():
        # exactly the published mean (float32 fields), hence within its range
        assert values[name] == pytest.approx(m.mean, rel=2e-4), name
        assert m.low <= values[name] <= m.high
        r = rec["measures"][name]
        for mn in r["muscles"]:
            assert placed[mn].force == pytest.approx(template[mn] * r["gain"], rel=1e-9)
    for mn in rec["other_muscles"]:
        assert placed[mn].force == pytest.approx(template[mn] * rec["other_gain"], rel=1e-9)


@pytest.mark.slow
def test_strengths_follow_the_head_not_the_voxel_or_mesh_size(calibrated):
    """The same head at 3 mm voxels (3000 vertices) and 1 mm (5000): the forces that reach
    the published values agree within 15 %."""
    gains = {k: json.loads((f / "calibration.json").read_text())["measures"]
             for k, f in calibrated.items()}
    for name in load_calibration():
        a, b = gains["3 mm"][name]["gain"], gains["1 mm"][name]["gain"]
        assert abs(a / b - 1.0) < 0.15, (name, a, b)


@pytest.mark.slow
def test_the_operation_keeps_the_pre_operative_forces(readme_run):
    work, v = readme_run
    pre = json.loads((work / "my_model" / "muscles.json").read_text())["muscle"]
    post = json.loads((v["post"].model.folder / "muscles.json").read_text())["muscle"]
    forces = {(r["name"], r["side"]): r["force"] for r in pre}
    assert {(r["name"], r["side"]): r["force"] for r in post} == forces
    assert not (v["post"].model.folder / "calibration.json").exists()
