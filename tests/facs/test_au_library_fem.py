"""The AU library built with the FEM on the phantom face: linearity and anatomy."""

import numpy as np
import pytest

from pipeline import facs as F
from pipeline import fem
from pipeline.errors import InputError

pytestmark = pytest.mark.slow


def vertex_at(lib, point):
    return int(np.argmin(np.linalg.norm(lib.x0 - np.asarray(point), axis=1)))


def test_composition_equals_direct_solve(phantom_fem, phantom_library):
    p, lib = phantom_fem, phantom_library
    aus = {"12": 0.8, "4L": 0.3, "26": 0.5, "9": -0.2}
    emotions = {"sadness": 0.4}
    composed = lib.compose_nodal(aus, emotions)
    # the direct route: sum the muscle loads and the moved anchors, then one solve
    units = {n: {"muscles": u["muscles"], "jaw_deg": u["jaw_deg"]}
             for n, u in lib.meta["units"].items()}
    w = lib.facs.unit_weights(aus, emotions, list(units))
    forces = F.unit_forces(units, p["muscles"], p["face"], bones=p["bones"])
    f = sum(v * forces[k] for k, v in w.items())
    rhs = fem.point_load_vector(p["basis"], p["face"].uv, f)
    for k, v in w.items():
        if units[k]["jaw_deg"]:
            rhs += v * fem.spring_rhs(p["system"], p["jaw"].anchor_displacements(
                units[k]["jaw_deg"]))
    direct = p["solver"].solve(rhs)
    assert np.abs(direct).max() > 0.1  # a real expression, mm
    err = np.linalg.norm(composed - direct) / np.linalg.norm(direct)
    assert err < 1e-9
    # and the render composition (float32) matches the sampled direct solution
    _, _, smat = fem.sampling_matrix(p["basis"], lib.meta["level"])
    want = lib.x0 + smat @ direct
    got = lib.compose(aus, emotions)
    assert np.abs(got - want).max() < 1e-5 * np.abs(want).max()


def test_au12_raises_and_pulls_back_the_mouth_corners(phantom_fem, phantom_library):
    lib, lm = phantom_library, phantom_fem["landmarks"]
    d = lib.displacement(lib.weights({"12": 1.0}))
    for side, sgn in (("l", 1), ("r", -1)):
        v = d[vertex_at(lib, lm[f"cheilion_{side}"])]
        assert v[2] > 0.05 and v[1] > 0 and sgn * v[0] > 0, (side, v)  # up, back, outwards
    left = d[vertex_at(lib, lm["cheilion_l"])]
    right = d[vertex_at(lib, lm["cheilion_r"])]
    np.testing.assert_allclose(right * [-1, 1, 1], left, atol=1e-4 * np.abs(left).max())


def test_left_au12_moves_the_left_corner_only(phantom_fem, phantom_library):
    lib, lm = phantom_library, phantom_fem["landmarks"]
    d = lib.displacement(lib.weights({"12L": 1.0}))
    left = np.linalg.norm(d[vertex_at(lib, lm["cheilion_l"])])
    right = np.linalg.norm(d[vertex_at(lib, lm["cheilion_r"])])
    assert left > 0.1 and right < 0.02 * left


def test_au15_lowers_the_corners(phantom_fem, phantom_library):
    lib, lm = phantom_library, phantom_fem["landmarks"]
    d = lib.displacement(lib.weights({"15": 1.0}))
    for side in ("l", "r"):
        assert d[vertex_at(lib, lm[f"cheilion_{side}"]), 2] < -0.05


def test_au1_2_raise_the_brows(phantom_fem, phantom_library):
    lib, mus = phantom_library, phantom_fem["muscles"]
    d = lib.displacement(lib.weights({"1": 1.0, "2": 1.0}))
    for name in ("frontalis_medial_l", "frontalis_lateral_r"):
        assert d[vertex_at(lib, mus[name].insertion), 2] > 0.05, name


def test_au26_opens_the_mouth(phantom_fem, phantom_library):
    lib, lm = phantom_library, phantom_fem["landmarks"]
    assert lib.meta["without_jaw"] == []
    d = lib.displacement(lib.weights({"26": 1.0}))
    lower = d[vertex_at(lib, lm["pogonion"])]
    upper = d[vertex_at(lib, lm["labrale_superius"])]
    assert lower[2] < -0.5  # the chin goes down
    assert abs(upper[2]) < 0.25 * abs(lower[2])


def test_happiness_is_symmetric_and_smiles(phantom_fem, phantom_library):
    lib, lm = phantom_library, phantom_fem["landmarks"]
    x = lib.compose(emotions={"happiness": 1.0}).astype(float)
    for side in ("l", "r"):
        i = vertex_at(lib, lm[f"cheilion_{side}"])
        assert x[i, 2] - lib.x0[i, 2] > 0.05


def test_missing_muscles_leave_their_aus_out(phantom_fem, phantom_library):
    p = phantom_fem
    muscles = {n: m for n, m in p["muscles"].items() if not n.startswith("frontalis_medial")}
    with pytest.raises(InputError, match="AU1 .* uses muscle 'frontalis_medial'"):
        F.build_au_library(p["basis"], p["solver"], p["face"], muscles, level=1)
    lib = F.build_au_library(p["basis"], p["solver"], p["face"], muscles, level=1,
                             allow_missing=True)
    assert "AU1L" not in lib.names and "AU2L" in lib.names
    assert any("AU1 " in w for w in lib.meta["skipped"])
    assert lib.meta["without_jaw"] == ["AU25", "AU26", "AU27"]  # no jaw model given
    with pytest.raises(InputError, match="the library has no field for '1'"):
        lib.compose({"1": 1.0})
    # surprise without AU1: the rest of its AUs, same as the full library's at level 1
    w = lib.weights(emotions={"surprise": 1.0})
    assert np.count_nonzero(w) == 1 and w[lib.names.index("surprise")] == 1.0
    want = lib.displacement(lib.weights({"2": 1.0, "5": 0.4}))
    np.testing.assert_allclose(lib.field("surprise"), want, atol=1e-6)


def test_render_rest_shape_and_fields_without_nodal_vectors(phantom_fem, phantom_library):
    p, ref = phantom_fem, phantom_library
    lib = F.build_au_library(p["basis"], p["solver"], p["face"], p["muscles"],
                             system=p["system"], jaw=p["jaw"], bones=p["bones"], level=3,
                             keep_nodal=False)
    assert lib.nodal is None and lib.names == ref.names
    # x0: linear interpolation of the face over the (u, v) triangles, which the
    # sub-grid's own (triangle, barycentric) give without locating points
    mesh = p["basis"].mesh
    tri, bary = mesh.locate(lib.uv)
    want = np.einsum("rk,rkd->rd", bary, p["face"].points[mesh.tris[tri]])
    np.testing.assert_allclose(lib.x0, want, rtol=0, atol=1e-9)
    # render vertex i < N is mesh vertex i at every level: same displacements there
    n = mesh.n_vertices
    np.testing.assert_allclose(lib.fields[:, :n], ref.fields[:, :n], rtol=0,
                               atol=1e-6 * np.abs(ref.fields).max())


def test_calibrated_library_equals_solving_the_calibrated_forces(phantom_fem):
    # au_library_for solves every muscle once at the template forces, measures them and
    # scales their columns by the gains: the same as solving the calibrated muscles anew
    p = phantom_fem
    lib, placed, _ = F.au_library_for(p["face_solver"], p["face"], p["bones"],
                                      landmarks=p["landmarks"], jaw=p["jaw"], level=1,
                                      nodal=True)
    gains = F.muscle_gains(lib.meta["calibration"], placed)
    assert min(gains.values()) != max(gains.values())  # the smile's and the brow's differ
    for name, m in placed.items():
        assert m.force == pytest.approx(p["muscles"][name].force * gains[name], rel=1e-12)
    direct = F.build_au_library(p["basis"], p["solver"], p["face"], placed,
                                system=p["system"], jaw=p["jaw"], bones=p["bones"], level=1)
    assert lib.names == direct.names
    scale = np.abs(direct.nodal).max()
    np.testing.assert_allclose(lib.nodal, direct.nodal, rtol=0, atol=1e-9 * scale)
    # the jaw openings have no muscle: no gain (AU26 is the uncalibrated library's)
    plain = F.build_au_library(p["basis"], p["solver"], p["face"], p["muscles"],
                               system=p["system"], jaw=p["jaw"], bones=p["bones"], level=1)
    i = lib.names.index("AU26")
    np.testing.assert_allclose(lib.nodal[i], plain.nodal[i], rtol=0, atol=1e-9 * scale)
    assert np.abs(lib.nodal[i]).max() > 0.5
