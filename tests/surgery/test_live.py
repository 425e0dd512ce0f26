"""Live surgery on the small phantom: the preview against the full surgery solve.

The preview composes the exact segment transforms from the unit solves, so it is the
exact solve to round-off at any angle; the linear unit fields' error is second order
(halving the angle quarters it) and below their bound. The exact solve and the saved
plan reproduce ``facefem surgery`` to 1e-9 mm.
"""

from __future__ import annotations

import numpy as np
import pytest

from pipeline import surgery as S
from pipeline.errors import InputError

pytestmark = pytest.mark.slow

CUTS = ["lefort1", "bsso", {"preset": "genioplasty", "segment": "mandible_body"}]


@pytest.fixture(scope="module")
def head(phantom_model):
    from pipeline.model import FaceSolver

    folder = phantom_model[0]
    model = S.read_surgery_model(folder)
    return folder, model, FaceSolver(model.face, model.tissue)


@pytest.fixture(scope="module")
def cut_session(head):
    _, model, solver = head
    return S.LiveSurgery(model, CUTS, solver=solver)


@pytest.fixture(scope="module")
def jaw_session(head):
    _, model, solver = head
    return S.LiveSurgery(model, solver=solver)


@pytest.fixture
def live(cut_session):
    cut_session.reset()
    yield cut_session
    cut_session.reset()


@pytest.fixture
def jaw(jaw_session):
    jaw_session.reset()
    yield jaw_session
    jaw_session.reset()


def _soft(result) -> dict[str, np.ndarray]:
    return {r["landmark"]: np.asarray(r["post_mm"]) for r in result.landmarks
            if r["kind"] == "soft"}


def _differences(live) -> tuple[float, float]:
    """Largest |preview - exact| over the face and at the soft landmarks, mm."""
    pv, ex = live.preview(), live.exact(check_collisions=False)
    soft = _soft(ex)
    lm = max(np.linalg.norm(pv.landmarks_post[i] - soft[n]) for i, n in
             enumerate(pv.landmark_names))
    return float(np.linalg.norm(pv.face_post - ex.face_post, axis=1).max()), float(lm)


def test_the_sessions_have_the_segments_of_their_cuts(cut_session, jaw_session):
    assert set(cut_session.segments) == {"maxilla", "mandible_body", "ramus_l", "ramus_r",
                                         "chin"}
    assert jaw_session.segments == ("mandible",)
    # the jaw turns about the condylar midpoint; the others about their centroid
    axis = jaw_session.model.condylar_axis
    np.testing.assert_allclose(jaw_session.pivots["mandible"],
                               0.5 * np.add(axis["left"], axis["right"]), atol=1e-12)
    sk = cut_session.skull
    chin = sk.points[sk.vertex_segment == sk.names.index("chin")]
    np.testing.assert_allclose(cut_session.pivots["chin"], chin.mean(0), atol=1e-12)
    n = cut_session.model.face.n_points
    assert cut_session.fields.shape == (5, 6, n, 3)


def test_translations_superpose_exactly(live):
    live.set_move("maxilla", translation_mm=(1.0, -5.0, 2.0))
    live.set_move("mandible_body", translation_mm=(0.0, -4.0, 0.5))
    live.set_move("chin", translation_mm=(-0.5, -15.0, -2.0))  # no linear range for these
    live.set_move("ramus_l", translation_mm=(0.7, 0.0, 0.0))
    face, lm = _differences(live)
    assert face < 1e-9 and lm < 1e-9
    assert np.abs(live.preview().displacement).max() > 3.0  # the move is not trivial
    assert not [w for w in live.preview().warnings if "linear range" in w]


def _linear_differences(live) -> float:
    """Largest |linear unit-field composition - exact| over the face, mm."""
    ex = live.exact(check_collisions=False)
    lin = live.model.face.points + live.compose(live.coefficients())
    return float(np.linalg.norm(lin - ex.face_post, axis=1).max())


@pytest.mark.parametrize("segment", ["maxilla", "mandible_body", "chin", "ramus_r"])
def test_rotations_are_exact_at_any_angle(live, segment):
    """The preview composes the exact transforms: the full solve to round-off at 20 degrees
    about each axis, far beyond the linear unit fields' range, whose own error is second
    order."""
    for axis in range(3):
        rot = [0.0, 0.0, 0.0]
        rot[axis] = 20.0
        live.set_move(segment, rotation_deg=tuple(rot))
        face, lm = _differences(live)
        scale = np.abs(live.preview().displacement).max()
        assert scale > 1.0 and face < 1e-9 * scale and lm < 1e-9 * scale
        assert not [w for w in live.preview().warnings if "linear" in w]
    lin = {}
    for angle in (5.0, 2.5):
        live.set_move(segment, rotation_deg=(angle, 0.0, 0.0))
        lin[angle] = _linear_differences(live)
        assert lin[angle] <= live.error_bound_mm()[segment]
    assert lin[5.0] > 1e-3 and 3.8 < lin[5.0] / lin[2.5] < 4.2
    assert live.linear_range_deg[segment] > 5.0
    assert live.preview().error_bound_mm[segment] == 0.0


def test_jaw_hinge_is_exact(jaw):
    for angle in (20.0, 5.0):
        jaw.set_move("mandible", hinge_deg=angle)
        face, lm = _differences(jaw)
        assert face < 1e-9 and lm < 1e-9
    lin = {}
    for angle in (5.0, 2.5):  # the linear unit fields: second order
        jaw.set_move("mandible", hinge_deg=angle)
        lin[angle] = _linear_differences(jaw)
    assert 3.8 < lin[5.0] / lin[2.5] < 4.2
    # the exact hinge move is the seed paper's jaw rotation
    model, solver = jaw.model, jaw.solver
    jaw.set_move("mandible", hinge_deg=5.0)
    ref = S.jaw_rotation(model.face, model.skull.points, model.skull.triangles,
                         model.skull_segment, model.tissue, model.condylar_axis, 5.0,
                         solver=solver, check_collisions=False)
    np.testing.assert_allclose(jaw.exact(check_collisions=False).face_post, ref.face_post,
                               atol=1e-12)
    np.testing.assert_allclose(jaw.preview().face_post, ref.face_post, atol=1e-9)


def test_zero_move_gives_zero_displacement(live):
    before = live.model.face.points.copy()
    live.set_move("maxilla", translation_mm=(0.0, -3.0, 0.0), rotation_deg=(4.0, 0.0, 0.0))
    live.set_move("maxilla")  # back to no move
    pv = live.preview()
    assert np.all(pv.displacement == 0.0) and np.all(pv.coefficients == 0.0)
    assert np.all(pv.landmarks_post == pv.landmarks_pre)
    assert live.plan_document()["move"] == []
    assert np.abs(live.exact(check_collisions=False).displacement).max() < 1e-12
    np.testing.assert_array_equal(live.model.face.points, before)  # inputs untouched


def test_beyond_the_linear_range_the_preview_stays_exact(live):
    limit = live.linear_range_deg["chin"]
    live.set_move("chin", rotation_deg=(0.0, 0.0, 2.0 * limit))
    assert not [w for w in live.preview().warnings if "linear range" in w]
    face, lm = _differences(live)
    assert face < 1e-9 and lm < 1e-9
    assert live.error_bound_mm()["chin"] > 0.5  # what the linear unit fields would miss


@pytest.fixture(scope="module")
def exact_move(cut_session):
    """A mixed move of two segments and its exact solve (collision test included)."""
    cut_session.reset()
    cut_session.set_move("maxilla", translation_mm=(0.5, -4.0, 1.0),
                         rotation_deg=(3.0, -1.0, 0.5))
    cut_session.set_move("chin", translation_mm=(0.0, -2.5, 0.0), rotation_deg=(0.0, 0.0, 2.0))
    doc = cut_session.plan_document()
    result = cut_session.exact()
    collisions = cut_session.collisions()
    cut_session.reset()
    return doc, result, collisions


def test_exact_and_the_saved_plan_match_facefem_surgery(head, exact_move, tmp_path):
    from pipeline.cli import main
    from pipeline.io import polydata_to_arrays, read_vtp

    folder = head[0]
    doc, ex, _ = exact_move
    plan = S.write_plan(doc, tmp_path / "live.toml")
    assert S.load_plan(plan).raw == doc  # the file is the plan, to the last bit
    out = tmp_path / "out"
    assert main(["surgery", str(folder), str(plan), "-o", str(out), "--no-library",
                 "--no-pictures", "-q"]) == 0
    post = polydata_to_arrays(read_vtp(out / "face_post.vtp"))["points"]
    assert np.abs(post - ex.face_post).max() < 1e-9
    assert np.abs(ex.displacement).max() > 2.0


def test_json_plan_reproduces_exact_with_its_collisions(head, exact_move, tmp_path):
    folder = head[0]
    doc, ex, live_collisions = exact_move
    run = S.run_surgery(folder, S.write_plan(doc, tmp_path / "live.json"), tmp_path / "o",
                        pictures=False)["result"]
    assert np.abs(run.face_post - ex.face_post).max() < 1e-9
    soft, ref = _soft(ex), _soft(run)
    assert max(np.abs(soft[n] - ref[n]).max() for n in soft) < 1e-9
    # collisions of the live moves (the bones move exactly) are those of the full solve
    assert run.collisions == ex.collisions == live_collisions


def test_unknown_or_uncut_segments_are_named(head, live, jaw):
    _, model, solver = head
    with pytest.raises(InputError, match=r"unknown segment 'maxila'.*'maxilla'"):
        live.set_move("maxila", translation_mm=(0, -1, 0))
    with pytest.raises(InputError, match=r"'maxilla' is not made by the plan's cuts.*lefort1"):
        jaw.set_move("maxilla", translation_mm=(0, -1, 0))
    with pytest.raises(InputError, match=r"'chin' is not made .*genioplasty"):
        S.LiveSurgery(model, "lefort1", segments=["maxilla", "chin"], solver=solver)
    with pytest.raises(InputError, match=r"'mandible' has no bone left"):
        live.set_move("mandible", hinge_deg=5.0)
    with pytest.raises(InputError, match=r"'skull' is the cranium, held fixed"):
        live.set_move("skull", translation_mm=(0, -1, 0))
    with pytest.raises(InputError, match=r"translation_mm must be 3 finite numbers"):
        live.set_move("chin", translation_mm=(0, np.nan, 0))
    with pytest.raises(InputError, match=r"unknown osteotomy preset|unknown preset 'lefort2'"):
        S.LiveSurgery(model, ["lefort2"], solver=solver)
    only = S.LiveSurgery(model, CUTS, segments=["maxilla"], solver=solver)
    with pytest.raises(InputError, match=r"'chin' is not one of this session's segments"):
        only.set_move("chin", translation_mm=(0, -1, 0))
    with pytest.raises(InputError, match=r"unknown segment 'chn'"):
        S.LiveSurgery(model, CUTS, pivots={"chn": [0, 0, 0]}, solver=solver)
