"""The model-folder stage (facefem run's AU part) and facefem express."""

import json

import numpy as np
import pytest

from pipeline import facs as F
from pipeline.errors import InputError, OutputError
from pipeline.io import polydata_to_arrays, read_vtp

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def model_dir(tmp_path_factory, phantom_fem):
    p = phantom_fem
    d = tmp_path_factory.mktemp("model")
    lib, placed, fields = F.au_library_for(p["face_solver"], p["face"], p["bones"],
                                           landmarks=p["landmarks"], jaw=p["jaw"])
    F.write_au_outputs(d, lib, placed, p["face"], p["bones"], fields)
    return d, lib


def test_model_folder_contents(model_dir):
    d, lib = model_dir
    for name in ("muscles.json", "muscles_preview.vtp", "au_library.fau", "au_library.vtp",
                 "emotions/emotions.pvd", "expressions.json"):
        assert (d / name).is_file(), name
    pvd = (d / "emotions" / "emotions.pvd").read_text()
    assert all(f'name="{e}"' in pvd for e in F.EMOTIONS)
    table = json.loads((d / "expressions.json").read_text())
    assert set(F.EMOTIONS) <= set(table) and "AU12" in table and "AU46L" in table
    # numbers are the library's displacements at the landmarks: happiness lifts the corners
    assert table["happiness"]["cheilion_l"][2] > 0.05 and table["AU15"]["cheilion_r"][2] < 0
    pd = polydata_to_arrays(read_vtp(d / "au_library.vtp"))["point_data"]
    assert {"AU12", "AU12L", "AU26", "happiness"} <= set(pd)


def test_express_writes_the_composed_face(model_dir, tmp_path):
    d, lib = model_dir
    out = F.express(d, tmp_path / "face.vtp", aus={"12": 0.8}, emotions={"happiness": 0.5})
    pts = polydata_to_arrays(read_vtp(out))["points"]
    np.testing.assert_allclose(pts, lib.compose({"12": 0.8}, {"happiness": 0.5}), atol=1e-5)


def test_express_bad_input(model_dir, tmp_path):
    d, _ = model_dir
    with pytest.raises(InputError, match="unknown action unit '99'"):
        F.express(d, tmp_path / "f.vtp", aus={"99": 1.0})
    with pytest.raises(InputError, match="at least one"):
        F.express(d, tmp_path / "f.vtp")
    with pytest.raises(InputError, match=r"must be a \.vtp"):
        F.express(d, tmp_path / "f.stl", aus={"12": 1.0})
    with pytest.raises(OutputError, match="refusing to overwrite"):
        F.express(d / "au_library.fau", d / "au_library.fau", aus={"12": 1.0})


def test_express_with_a_user_emotion(model_dir, tmp_path):
    d, lib = model_dir
    f = tmp_path / "mine.toml"
    f.write_text('[emotion.smirk]\naus = { "12L" = 1.0, "14L" = 0.3 }\n')
    out = F.express(d, tmp_path / "s.vtp", emotions={"smirk": 1.0}, user_facs=(f,))
    pts = polydata_to_arrays(read_vtp(out))["points"]
    np.testing.assert_allclose(pts, lib.compose({"12L": 1.0, "14L": 0.3}), atol=1e-5)
