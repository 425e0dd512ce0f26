"""Surgery plans: presets, TOML/JSON parsing, validation and anatomical-range warnings."""

import json

import numpy as np
import pytest

from pipeline.errors import FormatError, InputError, VolumeReadError
from pipeline.surgery import PLAN_PRESETS, load_plan, parse_plan, realise_plan


@pytest.mark.parametrize("name", PLAN_PRESETS)
def test_presets_load(name):
    plan = load_plan(name)
    assert plan.name == name and plan.moves


def _realise(head, data):
    return realise_plan(parse_plan(data), head.skull_points, head.skull_tris, head.skull_seg,
                        condylar_axis=head.condyles, soft_landmarks=head.face.landmarks)


def test_toml_and_json_give_the_same_transforms(tmp_path, head):
    toml = tmp_path / "p.toml"
    toml.write_text('osteotomies = ["lefort1"]\n[[move]]\nsegment = "maxilla"\n'
                    'translation_mm = [0, -4, 1]\nrotation_deg = [3, 0, 0]\n'
                    'centre = {landmark = "upper_incisor"}\n')
    js = tmp_path / "p.json"
    js.write_text(json.dumps({"osteotomies": ["lefort1"], "move": [
        {"segment": "maxilla", "translation_mm": [0, -4, 1], "rotation_deg": [3, 0, 0],
         "centre": {"landmark": "upper_incisor"}}]}))
    a = realise_plan(load_plan(toml), head.skull_points, head.skull_tris, head.skull_seg,
                     condylar_axis=head.condyles, soft_landmarks=head.face.landmarks)
    b = realise_plan(load_plan(js), head.skull_points, head.skull_tris, head.skull_seg,
                     condylar_axis=head.condyles, soft_landmarks=head.face.landmarks)
    np.testing.assert_allclose(a.transforms["maxilla"].as_matrix(),
                               b.transforms["maxilla"].as_matrix())
    # the centre (upper incisor) moves by the translation only
    ui = a.refs["upper_incisor"]
    np.testing.assert_allclose(a.transforms["maxilla"].apply(ui), ui + [0, -4, 1], atol=1e-12)


def test_moves_of_one_segment_compose_in_order(head):
    r = _realise(head, {"move": [{"segment": "mandible", "translation_mm": [0, -5, 0]},
                                 {"segment": "mandible", "translation_mm": [0, 5, 0]}]})
    assert r.transforms["mandible"].is_identity(tol=1e-12)


def test_unknown_segment_after_cuts_suggests_names(head):
    with pytest.raises(InputError, match="did you mean 'mandible_body'"):
        _realise(head, {"osteotomies": ["bsso"],
                        "move": [{"segment": "mandible_bdy", "translation_mm": [0, -5, 0]}]})


def test_unknown_keys_and_presets_are_rejected():
    with pytest.raises(InputError, match="did you mean 'osteotomies'"):
        parse_plan({"osteotomy": ["bsso"], "move": []})
    with pytest.raises(InputError, match="did you mean 'translation_mm'"):
        parse_plan({"move": [{"segment": "maxilla", "translation": [0, 1, 0]}]})
    with pytest.raises(InputError, match="unknown preset 'leforti'.*'lefort1'"):
        parse_plan({"osteotomies": ["leforti"]})


def test_non_rigid_matrix_move_names_the_segment():
    m = np.eye(4)
    m[0, 0] = 1.2
    with pytest.raises(InputError, match="segment 'chin'.*not a rigid transform"):
        parse_plan({"move": [{"segment": "chin", "matrix": m.tolist()}]})


def test_out_of_range_moves_are_warned(head):
    r = _realise(head, {"osteotomies": ["bsso"], "move": [
        {"segment": "mandible_body", "translation_mm": [0, -20, 0]}]})
    assert any("20 mm is beyond the anatomical range" in w for w in r.warnings)
    r = _realise(head, {"move": [{"segment": "mandible", "hinge_deg": 50}]})
    assert any("jaw opening 50 deg is outside the anatomical range" in w for w in r.warnings)
    r = _realise(head, {"move": [{"segment": "mandible", "hinge_deg": 15}]})
    assert not [w for w in r.warnings if not w.startswith("note:")]


def test_cut_missing_the_skull_is_an_error(head):
    with pytest.raises(InputError, match="cut 'high' misses segment 'skull'"):
        _realise(head, {"cut": [{"name": "high", "segment": "skull", "point": [0, 0, 500],
                                 "normal": [0, 0, 1], "positive": "cap"}],
                        "move": [{"segment": "cap", "translation_mm": [0, 0, 1]}]})


def test_file_errors(tmp_path):
    with pytest.raises(VolumeReadError, match="no such file"):
        load_plan(tmp_path / "none.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("move = [[[")
    with pytest.raises(FormatError, match="not valid TOML"):
        load_plan(bad)


def test_plan_condylar_axis_relative_to_landmarks(head):
    plan = parse_plan({"condylar_axis": {
        "left": {"landmark": "stomion", "offset_mm": [45.0, 80.0, 27.0]},
        "right": [-45.0, -5.0, -25.0]},
        "move": [{"segment": "mandible", "hinge_deg": 10.0}]})
    r = realise_plan(plan, head.skull_points, head.skull_tris, head.skull_seg,
                     soft_landmarks=head.face.landmarks)
    stomion = np.asarray(head.face.landmarks["stomion"])
    np.testing.assert_allclose(r.refs["condyle_l"], stomion + [45.0, 80.0, 27.0])
    np.testing.assert_allclose(r.transforms["mandible"].apply(r.refs["condyle_l"]),
                               r.refs["condyle_l"], atol=1e-9)


_AWKWARD = {
    "name": "round trip", "description": 'quotes " and \\ and \u00e9\nsecond line',
    "osteotomies": ["lefort1", {"preset": "genioplasty", "segment": "mandible"}],
    "on_collision": "error", "spring_target": "anchor",
    "bony_landmarks": {"upper_incisor": [0.1, -82.0 / 3.0, -1e-17]},
    "condylar_axis": {"left": [45.0, -5.0, -25.0], "right": {"landmark": "nasion",
                                                             "offset_mm": [-45, -20, -60]}},
    "cut": [{"name": "my cut", "segment": "skull", "point": {"between": ["nasion", "pogonion"],
                                                             "t": 0.25},
             "normal": [0, 0, -1], "positive": "upper",
             "bounds": [{"point": [0, -30, 0], "normal": [0.0, -1.0, 1e300]}]}],
    "move": [{"segment": "maxilla", "translation_mm": [0.1, -0.0, 2.0 ** -40],
              "rotation_deg": [1.0 / 7.0, 0, 0], "centre": [-0.3, -55.5, -44.123456789012345],
              "order": "zyx"},
             {"segment": "mandible", "hinge_deg": 12}],
}


@pytest.mark.parametrize("suffix", [".toml", ".json"])
def test_written_plans_read_back_bit_for_bit(tmp_path, suffix):
    from pipeline.surgery import write_plan

    path = write_plan(_AWKWARD, tmp_path / f"plan{suffix}")
    plan = load_plan(path)
    assert plan.raw == _AWKWARD
    # -0.0 and the tiny numbers survive as the same doubles
    t = plan.moves[0].spec["translation_mm"]
    assert np.signbit(t[1]) and t[2] == 2.0 ** -40
    assert plan.raw["bony_landmarks"]["upper_incisor"][1] == -82.0 / 3.0


def test_plan_writing_refuses_what_a_plan_file_cannot_hold(tmp_path):
    from pipeline.errors import OutputError
    from pipeline.surgery import plan_text, write_plan

    with pytest.raises(InputError, match="unknown key"):
        plan_text({"move": [], "moves": []})
    with pytest.raises(InputError, match=r"plan\.move\[0\]\.hinge_deg: nan cannot be written"):
        plan_text({"move": [{"segment": "mandible", "hinge_deg": float("nan")}]})
    with pytest.raises(InputError, match="NoneType"):
        plan_text({"description": None, "move": []})
    with pytest.raises(OutputError, match=r"\.yaml"):
        write_plan({"move": []}, tmp_path / "plan.yaml")
    assert not list(tmp_path.iterdir())
