"""The surgery basis on the small phantom: plans composed from its unit solves against the
full factorisation, to round-off; plans it cannot compose, and stale or broken files, fall
back to the full solve and say why."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

from pipeline import surgery as S

pytestmark = pytest.mark.slow

#: Plans over every kind of move: the presets, a bimaxillary plan with large rotations,
#: a hinge, and the live session's cut order (genioplasty on the mandible body).
PLANS = {
    "lefort1_advancement": "lefort1_advancement",
    "mandibular_advancement_5mm": "mandibular_advancement_5mm",
    "jaw_rotation_15deg": "jaw_rotation_15deg",
    "bimaxillary": {
        "name": "bimaxillary", "osteotomies": ["lefort1", "genioplasty", "bsso"],
        "move": [
            {"segment": "maxilla", "translation_mm": [1.0, -4.0, 2.0],
             "rotation_deg": [8.0, -3.0, 2.0], "centre": {"landmark": "upper_incisor"}},
            {"segment": "mandible_body", "translation_mm": [0.0, -6.0, 0.0],
             "rotation_deg": [-12.0, 0.0, 4.0]},
            {"segment": "chin", "translation_mm": [0.0, -3.0, 1.5]}]},
    "bsso_then_genioplasty_hinge": {
        "name": "hinge", "osteotomies": ["bsso", {"preset": "genioplasty",
                                                  "segment": "mandible_body"}],
        "move": [{"segment": "mandible_body", "translation_mm": [0.0, -3.0, 0.0]},
                 {"segment": "chin", "rotation_deg": [10.0, 0.0, 0.0]}]},
}


@pytest.fixture(scope="module")
def built(phantom_model, tmp_path_factory):
    """A copy of the phantom's model folder with its basis, the model, and the solver."""
    from pipeline.model import FaceSolver

    folder = tmp_path_factory.mktemp("basis") / "model"
    shutil.copytree(phantom_model[0], folder)
    model = S.read_surgery_model(folder)
    solver = FaceSolver(model.face, model.tissue)
    path, notes = S.write_model_basis(model, folder, solver=solver)
    return folder, model, solver, path, notes


def _soft(res):
    return {r["landmark"]: np.asarray(r["post_mm"]) for r in res.landmarks}


@pytest.mark.parametrize("name", list(PLANS))
def test_composed_plans_equal_the_full_solve(built, name):
    folder, model, solver, _, notes = built
    assert notes == []  # the phantom allows every preset
    plan = PLANS[name] if isinstance(PLANS[name], str) else S.parse_plan(PLANS[name])
    # collisions are of the bones alone (test_simulate): the same either way
    full = S.simulate_model(model, plan, solver=solver, check_collisions=False)
    fast = S.simulate_model(model, plan, check_collisions=False)  # the folder's basis
    assert full.solved_by == "factorisation" and fast.solved_by == "surgery basis"
    scale = np.abs(full.displacement).max()
    assert scale > 2.0  # the plan moves the face
    assert np.abs(fast.face_post - full.face_post).max() < 1e-9 * scale
    assert np.abs(fast.coeffs - full.coeffs).max() < 1e-9 * np.abs(full.coeffs).max()
    a, b = _soft(full), _soft(fast)
    assert a.keys() == b.keys()
    assert max(np.abs(a[k] - b[k]).max() for k in a) < 1e-9 * scale
    assert fast.warnings == full.warnings
    assert len(fast.cephalometry) == len(full.cephalometry)
    for x, y in zip(fast.cephalometry, full.cephalometry, strict=True):  # measures of the same faces
        assert x.keys() == y.keys()
        for k in x:
            if isinstance(x[k], float) and isinstance(y[k], float):
                assert abs(x[k] - y[k]) < 1e-9, (x["name"], k)
            else:
                assert x[k] == y[k], (x["name"], k)


def test_a_cut_through_a_region_is_solved_in_full(built):
    """A plan's own cut splits the maxilla region: the basis cannot compose it."""
    _, model, solver, _, _ = built
    plan = {"name": "own cut", "osteotomies": ["lefort1"],
            "cut": [{"name": "half", "segment": "maxilla",
                     "point": {"landmark": "upper_incisor"}, "normal": [1.0, 0.0, 0.0],
                     "positive": "maxilla_l"}],
            "move": [{"segment": "maxilla_l", "translation_mm": [0.0, -3.0, 0.0]}]}
    plan = S.parse_plan(plan)
    fast = S.simulate_model(model, plan, check_collisions=False)
    full = S.simulate_model(model, plan, solver=solver, check_collisions=False)
    assert fast.solved_by == "factorisation"
    assert np.abs(fast.face_post - full.face_post).max() < 1e-9


def test_the_file_reads_back_to_the_same_basis(built):
    folder, model, solver, path, _ = built
    basis = S.load_surgery_basis(path)
    again, _ = S.build_surgery_basis(model.face, model.skull.points, model.skull.triangles,
                                     model.skull_segment, model.tissue,
                                     condylar_axis=model.condylar_axis, solver=solver)
    assert basis.region_names == again.region_names
    assert {"skull", "maxilla", "mandible_body", "ramus_l", "ramus_r"} <= set(basis.region_names)
    assert any(n.startswith("chin") for n in basis.region_names)
    for key in ("spring_region", "centre", "coeffs", "landmark_values"):
        assert np.array_equal(getattr(basis, key), getattr(again, key)), key
    assert basis.digest == again.digest and basis.hard_landmarks == again.hard_landmarks
    # each region's springs: phi_r is 1 where its springs pull alone with infinite stiffness;
    # here it is a partition: the regions' phi add up to the response to d = 1 everywhere
    ones = solver.solve_springs(np.ones((len(model.tissue.k), 1)))[:, 0]
    assert np.allclose(basis.coeffs[:, 0::4].sum(1), ones, atol=1e-12 * np.abs(ones).max())


def test_a_changed_model_does_not_use_the_old_basis(built, tmp_path):
    """After a stage rewrites the springs the digest no longer matches: full solve, a note."""
    from pipeline.model import read_model, write_model

    folder = tmp_path / "model"
    shutil.copytree(built[0], folder)
    model = read_model(folder)
    model.tissue.anchor[:10] += 0.5  # (written from the file read, with its points)
    write_model(model, folder, parts=("springs",))
    changed = S.read_surgery_model(folder)
    basis, note = S.basis_of_model(changed)
    assert basis is None and "built on another state of the model" in note
    res = S.simulate_model(changed, "lefort1_advancement", check_collisions=False)
    assert res.solved_by == "factorisation"
    assert any("surgery_basis.npz was built on another state" in w for w in res.warnings)


@pytest.mark.parametrize("damage", ["truncated", "not npz", "version"])
def test_a_broken_basis_file_is_named_and_the_plan_solved_in_full(built, tmp_path, damage):
    folder = tmp_path / "model"
    shutil.copytree(built[0], folder)
    path = folder / S.BASIS_FILE
    data = path.read_bytes()
    if damage == "truncated":
        path.write_bytes(data[: len(data) // 2])
    elif damage == "not npz":
        path.write_text("surgery basis\n")
    else:
        import io

        with np.load(path) as z:
            arrays = {k: z[k] for k in z.files}
        meta = json.loads(str(arrays["meta"][()]))
        meta["version"] = 99
        arrays["meta"] = np.array(json.dumps(meta))
        buf = io.BytesIO()
        np.savez(buf, **arrays)
        path.write_bytes(buf.getvalue())
    model = S.read_surgery_model(folder)
    basis, note = S.basis_of_model(model)
    assert basis is None and str(path) in note and "surgery basis" in note


def test_the_cli_uses_the_basis_and_writes_what_the_full_solve_writes(built, tmp_path):
    from pipeline.cli import main
    from pipeline.io import polydata_to_arrays, read_vtp

    folder, model, solver, _, _ = built
    out = tmp_path / "out"
    assert main(["surgery", str(folder), "lefort1_advancement", "-o", str(out),
                 "--no-library", "--no-pictures", "-q"]) == 0
    doc = json.loads((out / "surgery.json").read_text())
    assert doc["solved_by"] == "surgery basis"
    post = polydata_to_arrays(read_vtp(out / "face_post.vtp"))["points"]
    full = S.simulate_model(model, "lefort1_advancement", solver=solver)
    assert np.abs(post - full.face_post).max() < 1e-9


@pytest.mark.parametrize("cuts", [["lefort1", "bsso", {"preset": "genioplasty",
                                                       "segment": "mandible_body"}], []])
def test_live_surgery_from_the_basis_equals_the_full_solve(built, cuts):
    """A live session on a model with a basis takes its unit solves from it (no
    factorisation); its preview is the full solve of the same moves to round-off."""
    folder, model, solver, _, _ = built
    live = S.LiveSurgery(model, cuts)
    assert live.from_basis and live.solver is None
    if cuts:
        live.set_move("maxilla", translation_mm=(0.5, -3.0, 1.0), rotation_deg=(12.0, -4.0, 2.0))
        live.set_move("chin", translation_mm=(0.0, -2.0, 0.0), rotation_deg=(0.0, 0.0, 15.0))
        live.set_move("mandible_body", rotation_deg=(-6.0, 0.0, 0.0))
    else:
        live.set_move("mandible", hinge_deg=12.0, translation_mm=(0.0, -1.0, 0.0))
    pv = live.preview()
    full = S.simulate_model(model, live.plan(), solver=solver, check_collisions=False)
    scale = np.abs(full.displacement).max()
    assert scale > 2.0
    assert np.abs(pv.face_post - full.face_post).max() < 1e-9 * scale
    soft = _soft(full)
    lm = dict(zip(pv.landmark_names, pv.landmarks_post, strict=True))
    assert max(np.abs(lm[k] - soft[k]).max() for k in lm) < 1e-9 * scale
