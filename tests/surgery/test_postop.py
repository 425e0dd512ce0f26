"""Post-operative muscles and expressions: origins ride with their segment; AU12 after surgery."""

import numpy as np
import pytest

from pipeline import fem
from pipeline import muscles as M
from pipeline.model import Surface
from pipeline.surgery import load_plan, parse_plan


def _muscles():
    zyg = M.Muscle(name="zygomaticus_major_l", base="zygomaticus_major", side="l",
                   type="linear", bone="skull", origin=np.array([55.0, -40.0, -20.0]),
                   insertion=np.array([25.0, -81.0, -52.0]), width=12.0)
    dao = M.Muscle(name="depressor_anguli_oris_l", base="depressor_anguli_oris", side="l",
                   type="linear", bone="mandible", origin=np.array([30.0, -65.0, -80.0]),
                   insertion=np.array([25.0, -81.0, -56.0]), width=10.0)
    return {m.name: m for m in (zyg, dao)}


def _au(head, points, muscle):
    surf = Surface(points, head.face.triangles, head.face.uv)
    f = M.muscle_forces(muscle, surf)
    s = head.solver()
    return s.vertex_values(s.factor.solve(fem.point_load_vector(s.basis, head.face.uv, f)))


def test_origins_move_with_their_segment(head):
    mus = _muscles()
    res = head.run(load_plan("mandibular_advancement_5mm"), muscles=mus)
    table = {r["muscle"]: r for r in res.muscle_table}
    assert table["depressor_anguli_oris_l"]["origin_segment"] == "mandible_body"
    np.testing.assert_allclose(res.muscles_post["depressor_anguli_oris_l"].origin,
                               mus["depressor_anguli_oris_l"].origin + [0, -5, 0], atol=1e-12)
    assert table["zygomaticus_major_l"]["origin_segment"] == "skull"
    np.testing.assert_array_equal(res.muscles_post["zygomaticus_major_l"].origin,
                                  mus["zygomaticus_major_l"].origin)
    # insertions follow the skin: the nearest face vertex's displacement
    i = np.argmin(np.linalg.norm(head.face.points - mus["zygomaticus_major_l"].insertion, axis=1))
    np.testing.assert_allclose(res.muscles_post["zygomaticus_major_l"].insertion,
                               mus["zygomaticus_major_l"].insertion + res.displacement[i])
    # the input muscles are untouched
    np.testing.assert_array_equal(mus["depressor_anguli_oris_l"].origin, [30.0, -65.0, -80.0])


def test_postop_smile_differs_where_bone_moved_and_equals_elsewhere(head):
    mus = _muscles()
    zyg = mus["zygomaticus_major_l"]
    pre = _au(head, head.face.points, zyg)
    res = head.run(load_plan("mandibular_advancement_5mm"), muscles=mus)
    post = _au(head, res.face_post, res.muscles_post[zyg.name])
    diff = np.linalg.norm(post - pre, axis=1)
    peak = np.linalg.norm(pre, axis=1).max()
    assert diff.max() > 0.05 * peak  # the mouth corner moved with the mandible
    far = head.face.points[:, 2] > 20.0  # forehead: nothing moved there
    assert diff[far].max() < 1e-6 * peak
    # nothing moved at all: identical smile
    res0 = head.run(parse_plan({"move": [{"segment": "mandible", "translation_mm": [0, 0, 0]}]}),
                    muscles=mus)
    same = _au(head, res0.face_post, res0.muscles_post[zyg.name])
    np.testing.assert_allclose(same, pre, atol=1e-12)


def test_expression_displacement_is_the_solve_of_the_muscle_forces(head):
    from pipeline.surgery import expression_displacement

    mus = _muscles()
    res = head.run(load_plan("lefort1_advancement"), muscles=mus)
    zyg = "zygomaticus_major_l"
    got = expression_displacement(head.solver(), res.face_post, res.muscles_post, {zyg: 0.5})
    np.testing.assert_allclose(got, 0.5 * _au(head, res.face_post, res.muscles_post[zyg]),
                               atol=1e-12)
    with pytest.raises(ValueError, match="did you mean 'zygomaticus_major_l'"):
        expression_displacement(head.solver(), res.face_post, res.muscles_post,
                                {"zygomaticus_major": 1.0})


def test_unknown_muscle_bone_is_an_error(head):
    import dataclasses

    bad = dataclasses.replace(_muscles()["zygomaticus_major_l"], bone="hyoid")
    with pytest.raises(ValueError, match="bone 'hyoid'"):
        head.run(load_plan("jaw_rotation_15deg"), muscles={"x": bad}, check_collisions=False)
