"""Surgery simulation on the synthetic head: the "done when" properties of issue 7."""

import numpy as np
import pytest

from pipeline import fem
from pipeline.errors import InputError
from pipeline.geometry import RigidTransform
from pipeline.surgery import (
    jaw_rotation_anchor_displacements,
    load_plan,
    parse_plan,
    spring_displacements,
)

TOL = 1e-8


def test_zero_movement_gives_zero_displacement(head):
    res = head.run(parse_plan({"osteotomies": ["bsso"],
                               "move": [{"segment": "mandible_body",
                                         "translation_mm": [0, 0, 0]}]}))
    assert np.abs(res.spring_target_displacement).max() == 0.0
    assert np.abs(res.displacement).max() < TOL
    assert np.abs(res.skull_post - res.skull_pre).max() == 0.0


def test_t_then_minus_t_returns_the_original_face(head):
    fwd = head.run(parse_plan({"osteotomies": ["lefort1"],
                               "move": [{"segment": "maxilla", "translation_mm": [1, -4, 2]}]}))
    both = head.run(parse_plan({"osteotomies": ["lefort1"], "move": [
        {"segment": "maxilla", "translation_mm": [1, -4, 2]},
        {"segment": "maxilla", "translation_mm": [-1, 4, -2]}]}))
    back = head.run(parse_plan({"osteotomies": ["lefort1"],
                                "move": [{"segment": "maxilla", "translation_mm": [-1, 4, -2]}]}))
    assert np.abs(fwd.displacement).max() > 3.0
    assert np.abs(both.displacement).max() < TOL
    # linear model: the face moved by t and then by -t is the original
    np.testing.assert_allclose(fwd.displacement + back.displacement, 0.0, atol=1e-8)


@pytest.mark.parametrize("use_boundary", [False, True])
def test_rigid_move_of_the_whole_skull_moves_the_face_rigidly(head, use_boundary):
    mv = {"translation_mm": [2.0, -3.0, 1.5], "rotation_deg": [4.0, -2.0, 6.0],
          "centre": [0.0, 0.0, 0.0]}
    plan = parse_plan({"osteotomies": ["bsso"], "move": [
        dict(mv, segment=s) for s in ("skull", "mandible_body", "ramus_l", "ramus_r")]})
    kw = {}
    if use_boundary:
        import dataclasses

        from pipeline.model import FaceSolver

        tissue = dataclasses.replace(head.tissue, boundary=head.face.points[:, 2] > 50)
        kw["solver"] = FaceSolver(head.face, tissue, use_boundary=True)
    res = head.run(plan, **kw)
    tr = RigidTransform.from_translation_rotation(mv["translation_mm"], mv["rotation_deg"])
    np.testing.assert_allclose(res.face_post, tr.apply(head.face.points), atol=1e-9)
    np.testing.assert_allclose(res.skull_post, tr.apply(head.skull_points), atol=1e-9)


def test_fem_translation_with_springs_only_is_rigid_to_solver_tolerance(head):
    """No reference decomposition: every spring target moved by t, no essential BC."""
    solver = head.solver()
    t = RigidTransform.from_translation_rotation([1.0, -2.0, 3.0])
    seg = np.zeros(len(head.tissue.k), np.int64)
    d = spring_displacements(head.tissue, seg, [t])
    np.testing.assert_allclose(d, np.tile([1.0, -2.0, 3.0], (len(d), 1)))
    a = solver.vertex_values(solver.solve(d))
    np.testing.assert_allclose(a, d[: len(a)], atol=1e-8)


def test_rotation_deviation_from_rigid_falls_with_spring_stiffness(head):
    """The seed's membrane/plate energy is not rotation invariant: without the
    reference decomposition a rotated skull moves the face rigidly only in the
    limit of stiff springs; the deviation falls like 1/k."""
    import dataclasses

    from pipeline.model import FaceSolver

    tr = RigidTransform.from_translation_rotation(rotation_deg=[0, 0, 5.0])
    errs = []
    for k in (2.0, 20.0, 200.0):
        tissue = dataclasses.replace(head.tissue, k=np.full(len(head.tissue.k), k))
        s = FaceSolver(head.face, tissue, use_boundary=False)
        d = spring_displacements(tissue, np.zeros(len(tissue.k), np.int64), [tr])
        a = s.vertex_values(s.solve(d))
        errs.append(np.abs(a - tr.displacement(head.face.points)).max())
    rates = np.log10(np.array(errs[:-1]) / np.array(errs[1:]))
    assert rates.min() > 0.8, errs


def test_node_and_anchor_targets_agree_for_translations(head):
    t = RigidTransform.from_translation_rotation([0.0, -5.0, 0.0])
    seg = head.tissue.segment
    tr = [RigidTransform.identity(), t]
    np.testing.assert_allclose(spring_displacements(head.tissue, seg, tr, target="node"),
                               spring_displacements(head.tissue, seg, tr, target="anchor"),
                               atol=1e-12)


def test_mandibular_advancement_moves_chin_forward_not_forehead(head, tmp_path):
    res = head.run(load_plan("mandibular_advancement_5mm"))
    rows = {r["landmark"]: r for r in res.landmarks}
    assert -rows["pogonion"]["displacement_mm"][1] > 3.0  # forward = -y
    assert rows["bony_pogonion"]["displacement_mm"] == pytest.approx([0, -5, 0], abs=1e-12)
    forehead = head.face.points[:, 2] > 20.0
    assert np.linalg.norm(res.displacement[forehead], axis=1).max() < 0.1
    assert rows["forehead"]["total_mm"] < 0.1
    ratios = {r["soft"]: r for r in res.ratios}
    assert 0.5 < ratios["pogonion"]["ratio_sagittal"] < 1.1
    assert 0.3 < ratios["labrale_inferius"]["ratio_sagittal"] < 1.0
    assert ratios["subnasale"]["ratio_sagittal"] is None  # the A point did not move
    assert res.warnings == [] or all(w.startswith("note:") for w in res.warnings)
    # the chin moves outwards along the skin normal
    chin = np.argmin(np.linalg.norm(head.face.points - head.face.landmarks["pogonion"], axis=1))
    assert res.normal_displacement[chin] > 3.0


def test_lefort1_advancement_moves_the_upper_lip(head):
    res = head.run(load_plan("lefort1_advancement"))
    ratios = {r["soft"]: r for r in res.ratios}
    assert ratios["labrale_superius"]["bone_sagittal_mm"] == pytest.approx(4.0)
    assert 0.5 < ratios["labrale_superius"]["ratio_sagittal"] < 1.1
    rows = {r["landmark"]: r for r in res.landmarks}
    assert rows["menton"]["total_mm"] < 0.1 and rows["forehead"]["total_mm"] < 0.1


def test_jaw_rotation_15deg_opens_the_mouth(head):
    res = head.run(load_plan("jaw_rotation_15deg"), check_collisions=True)
    rows = {r["landmark"]: r for r in res.landmarks}

    def gap(key):
        return np.linalg.norm(np.subtract(rows["labrale_inferius"][key],
                                          rows["labrale_superius"][key]))

    assert gap("post_mm") - gap("pre_mm") > 8.0
    assert rows["labrale_superius"]["total_mm"] < 0.1
    # bony pogonion: exact chord of a 15 degree rotation about the condylar axis
    p = np.asarray(rows["bony_pogonion"]["pre_mm"])
    r = np.linalg.norm((p - [0, -5, -25])[1:])
    assert rows["bony_pogonion"]["total_mm"] == pytest.approx(2 * r * np.sin(np.radians(7.5)))
    assert res.collisions == []


def test_jaw_rotation_anchor_displacements_analytic():
    a, b = np.array([-45.0, -5, -25]), np.array([45.0, -5, -25])
    pts = np.array([[0.0, -5, -25], [0.0, -65, -25], [0.0, -65, -25], [10, 20, 30]])
    seg = np.array([1, 1, 0, 1])
    d = jaw_rotation_anchor_displacements(pts, seg, a, b, 15.0)
    np.testing.assert_allclose(d[0], 0.0, atol=1e-12)
    assert np.linalg.norm(d[1]) == pytest.approx(2 * 60 * np.sin(np.radians(7.5)))
    assert d[1, 2] < 0 and d[1, 1] > 0  # the front of the jaw goes down and back
    np.testing.assert_array_equal(d[2], 0.0)


def test_setback_into_the_rami_is_detected(head):
    plan = {"osteotomies": ["bsso"],
            "move": [{"segment": "mandible_body", "translation_mm": [0, 8, 0]}]}
    res = head.run(parse_plan(plan), check_collisions=True)
    assert {(c["segment"], c["other"]) for c in res.collisions} >= {("mandible_body", "ramus_l"),
                                                                   ("mandible_body", "ramus_r")}
    assert any("intersects" in w for w in res.warnings)
    with pytest.raises(InputError, match="'mandible_body' intersects"):
        head.run(parse_plan(dict(plan, on_collision="error")), check_collisions=True)


def test_simulation_does_not_modify_inputs(head):
    before = (head.face.points.copy(), head.skull_points.copy(), head.tissue.anchor.copy())
    head.run(load_plan("mandibular_advancement_5mm"))
    for a, b in zip(before, (head.face.points, head.skull_points, head.tissue.anchor),
                    strict=True):
        np.testing.assert_array_equal(a, b)


def test_landmark_field_is_the_fem_field(head):
    """A landmark at a mesh vertex moves exactly like that vertex."""
    res = head.run(load_plan("mandibular_advancement_5mm"))
    rows = {r["landmark"]: r for r in res.landmarks}
    for name, p in head.face.landmarks.items():
        i = int(np.argmin(np.linalg.norm(head.face.points - p, axis=1)))
        if np.linalg.norm(head.face.points[i] - p) < 1e-9:
            np.testing.assert_allclose(rows[name]["displacement_mm"], res.displacement[i],
                                       atol=1e-9)
    assert fem is not None


def test_force_vectors_of_the_jaw_rotation(head):
    """Seed fig. 11 (left): the pull k_s d_s of the rotated jaw on each face node."""
    res = head.run(load_plan("jaw_rotation_15deg"))
    t = head.tissue
    np.testing.assert_allclose(res.spring_load, t.k[:, None] * res.spring_target_displacement)
    on_jaw = res.spring_segment == res.skull.names.index("mandible")
    assert np.abs(res.spring_load[~on_jaw]).max() == 0.0
    assert np.linalg.norm(res.spring_load[on_jaw], axis=1).max() > 10.0  # N: k = 2, |d| > 5 mm


def test_jaw_pushed_up_into_the_skull_is_detected(head):
    # two bones (different closed surfaces): the mandible driven 10 mm up into the maxilla
    plan = {"move": [{"segment": "mandible", "translation_mm": [0, 0, 10]}]}
    res = head.run(parse_plan(plan), check_collisions=True)
    hits = {(c["segment"], c["other"]): c for c in res.collisions}
    assert ("mandible", "skull") in hits
    assert hits[("mandible", "skull")]["depth_mm"] > 1.0


@pytest.mark.parametrize("moves", [
    [{"segment": "mandible", "translation_mm": [0, 0, 10]}],  # two bones, deep
    [{"segment": "mandible", "translation_mm": [0, 0, 5], "rotation_deg": [12, 0, 0]}],
    [{"segment": "maxilla", "translation_mm": [0, -3, 9]},  # cut bone, and two bones
     {"segment": "mandible", "translation_mm": [0, 0, 6]}],
])
def test_collisions_bounded_by_the_move_are_those_of_the_exact_search(head, moves):
    # the search skips probes a move cannot carry inside another bone. Against the truth
    # (every probe searched, every candidate confirmed by its winding number): the same
    # pairs, none deeper; the full search with 64 exact checks per pair can miss a pair
    # whose checks all went to probes that could not be inside (the third plan)
    from pipeline.surgery import realise_plan, segment_collisions

    osteo = ["lefort1"] if any(m["segment"] == "maxilla" for m in moves) else []
    realised = realise_plan(parse_plan({"osteotomies": osteo, "move": moves}),
                            head.skull_points, head.skull_tris, head.skull_seg,
                            condylar_axis=head.condyles, soft_landmarks=head.face.landmarks)
    tr = realised.segment_transforms()
    bounded = segment_collisions(realised.skull, tr)
    truth = segment_collisions(realised.skull, tr, bound_by_move=False, max_exact=10 ** 9)
    assert any({c["segment"], c["other"]} == {"mandible", "skull"} for c in truth)
    pairs = {(c["segment"], c["other"]): c for c in bounded}
    assert set(pairs) == {(c["segment"], c["other"]) for c in truth}
    for c in truth:
        b = pairs[(c["segment"], c["other"])]
        assert b["points"] <= c["points"] and b["depth_mm"] <= c["depth_mm"] + 1e-9
        # and with every candidate confirmed, bounding changes nothing at all
    exact = segment_collisions(realised.skull, tr, max_exact=10 ** 9)
    assert exact == truth
