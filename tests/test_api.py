"""The scripting API (pipeline.build_model / read_model / express / simulate_surgery), as the
README shows it: its example runs as it stands (tests/conftest.py: readme_run)."""

from __future__ import annotations

import numpy as np
import pytest

import pipeline
from pipeline.errors import InputError
from pipeline.io import polydata_to_arrays, read_vtp

pytestmark = pytest.mark.slow


def test_the_readme_script_builds_a_model_with_its_library(readme_run):
    work, v = readme_run
    model = v["model"]
    assert (work / "my_model" / "au_library.fau").is_file()
    assert model.au_library is not None and model.tissue is not None
    # the requested vertex count, within the reduction's tolerance
    assert abs(model.face.n_points - 5000) < 0.05 * 5000
    assert model.condylar_axis_source == "condylar_axis.json"
    assert model.has_mandible


def test_express_is_the_library_composition_as_a_pyvista_mesh(readme_run):
    import pyvista

    work, v = readme_run
    smile, lib = v["smile"], v["model"].au_library
    assert isinstance(smile, pyvista.PolyData)
    want = lib.compose(None, {"happiness": 1.0})
    np.testing.assert_allclose(smile.points, want, atol=1e-5)
    np.testing.assert_allclose(smile.point_data["displacement"], want - lib.x0, atol=1e-5)
    # the file the script saved holds the same mesh
    saved = polydata_to_arrays(read_vtp(work / "smile.vtp"))
    np.testing.assert_allclose(saved["points"], want, atol=1e-5)
    assert len(saved["triangles"]) == len(lib.triangles)
    # happiness lifts the mouth corners (LPS: +z is up)
    lm = v["model"].landmarks
    for name in ("cheilion_l", "cheilion_r"):
        i = int(np.argmin(np.linalg.norm(lib.x0 - lm[name], axis=1)))
        assert smile.point_data["displacement"][i][2] > 0.3, name


def test_surgery_moves_the_chin_forward_and_the_smile_follows(readme_run):
    work, v = readme_run
    post, model = v["post"], v["model"]
    assert "the face moves up to" in v["stdout"]
    rows = {r["landmark"]: r for r in post.landmarks}
    # a 5 mm advancement: the soft pogonion comes forward (LPS: anterior is -y), by less
    # than the bone (the soft tissue follows its bone at a ratio below one)
    soft, bone = -rows["pogonion"]["displacement_mm"][1], -rows["bony_pogonion"][
        "displacement_mm"][1]
    assert 2.0 < soft <= bone + 0.1 and bone == pytest.approx(5.0, abs=0.2)
    assert post.face.n_points == model.face.n_points
    np.testing.assert_allclose(post.face.points - model.face.points,
                               post.face.point_data["displacement"], atol=1e-9)
    # the post-operative model expresses; its smile sits on the moved face
    post_smile = v["post_smile"]
    lib_post = post.model.au_library
    np.testing.assert_allclose(post_smile.points, lib_post.compose(None, {"happiness": 1.0}),
                               atol=1e-5)
    i = int(np.argmin(np.linalg.norm(lib_post.x0 - rows["pogonion"]["post_mm"], axis=1)))
    assert np.linalg.norm(lib_post.x0[i] - rows["pogonion"]["post_mm"]) < 2.0


def test_mesh_wraps_a_model_part_with_its_arrays(readme_run):
    _, v = readme_run
    face = v["model"].face
    m = pipeline.mesh(face)
    np.testing.assert_array_equal(m.points, face.points)
    np.testing.assert_array_equal(m.faces.reshape(-1, 4)[:, 1:], face.triangles)
    np.testing.assert_array_equal(m.point_data["u"], face.point_data["u"])
    with pytest.raises(InputError, match="expected a HeadModel or a Surface"):
        pipeline.mesh("face.vtp")


def test_in_memory_surgery_equals_the_written_one(readme_run):
    _, v = readme_run
    again = pipeline.simulate_surgery(v["model"], "mandibular_advancement_5mm")
    assert again.model is None
    np.testing.assert_allclose(again.face.points, v["post"].face.points, atol=1e-9)


def test_express_without_a_library_or_weights_says_what_is_missing(readme_run, tmp_path):
    _, v = readme_run
    with pytest.raises(InputError, match="at least one AU or emotion"):
        pipeline.express(v["model"])
    bare = pipeline.model.read_model(v["model"].folder)  # the parts only: no library
    with pytest.raises(InputError, match=r"no AU library \(au_library.fau\)"):
        pipeline.express(bare, aus={"12": 1.0})
    with pytest.raises(pipeline.errors.ReadError, match="no such folder"):
        pipeline.read_model(tmp_path / "nothing")
