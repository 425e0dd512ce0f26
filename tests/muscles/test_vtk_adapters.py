"""VTK adapters of the muscle preview and the expression composition."""

import numpy as np
import pytest

from pipeline import facs as F
from pipeline import muscles as M
from pipeline.algorithms._vtk import run_algorithm
from pipeline.algorithms.muscles import ExpressionSource, MusclePreviewFilter
from pipeline.errors import InputError
from pipeline.io import polydata_from_arrays, polydata_to_arrays
from pipeline.model import Surface


def plane_face(n=31, size=60.0):
    x = np.linspace(-size / 2, size / 2, n)
    xx, zz = np.meshgrid(x, x)
    pts = np.stack([xx.ravel(), np.full(n * n, -90.0), zz.ravel()], 1)
    idx = np.arange(n * n).reshape(n, n)
    a, b = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel()
    c, d = idx[1:, :-1].ravel(), idx[1:, 1:].ravel()
    tris = np.concatenate([np.stack([a, d, b], 1), np.stack([a, c, d], 1)])  # normals -y
    return pts, tris


def test_preview_filter_matches_core(tmp_path):
    pts, tris = plane_face()
    poly = polydata_from_arrays(pts, triangles=tris,
                                point_data={"u": pts[:, 0], "v": pts[:, 2]})
    mfile = tmp_path / "m.toml"
    mfile.write_text("""
[[muscle]]
name = "zyg"
side = "l"
origin = [25.0, -80.0, 10.0]
insertion = [5.0, -90.0, -10.0]
width = 10.0
fibres = 5
""")
    alg = MusclePreviewFilter()
    alg.SetInputDataObject(0, poly)
    alg.SetMuscleFile(str(mfile))
    out = polydata_to_arrays(run_algorithm(alg))
    face = Surface(pts, tris, pts[:, [0, 2]])
    want = M.muscle_forces(M.load_muscle_file(mfile)["zyg_l"], face)
    np.testing.assert_allclose(out["point_data"]["force"][: len(pts)], want, atol=1e-12)
    alg.SetActivations("nope_l=1")
    with pytest.raises(InputError, match="unknown muscles"):
        run_algorithm(alg)


def test_expression_source_matches_compose(tmp_path):
    facs = F.load_facs()
    rng = np.random.default_rng(0)
    x0 = rng.normal(size=(30, 3))
    names = ["AU12L", "AU12R", "AU6L", "AU6R", "happiness"]
    lib = F.AULibrary(names, x0, rng.normal(size=(5, 30, 3)),
                      triangles=np.array([[0, 1, 2], [2, 3, 4]]), facs=facs)
    path = lib.save(tmp_path / "lib.fau")
    src = ExpressionSource()
    src.SetLibraryFile(str(path))
    src.SetActionUnits("12=0.8")
    src.SetEmotions("happiness=0.5")
    out = polydata_to_arrays(run_algorithm(src))
    np.testing.assert_allclose(out["points"], lib.compose({"12": 0.8}, {"happiness": 0.5}),
                               atol=1e-6)
    src.SetActionUnits("12=abc")
    with pytest.raises(InputError, match="not a number"):
        run_algorithm(src)


def test_render_expressions_picture(tmp_path):
    from vtkmodules.util.numpy_support import vtk_to_numpy
    from vtkmodules.vtkIOImage import vtkPNGReader

    from pipeline.algorithms.muscles import render_expressions

    pts, tris = plane_face(n=21)
    names = ["AU12L", "AU12R", "happiness"]
    fields = np.zeros((3, len(pts), 3))
    bump = np.exp(-((pts[:, 0] - 10) ** 2 + pts[:, 2] ** 2) / 50.0)
    fields[2, :, 1] = -5.0 * bump  # the emotion bulges the plane towards the camera
    lib = F.AULibrary(names, pts, fields, triangles=tris, facs=F.load_facs())
    path = render_expressions(lib, tmp_path / "e.png", size=(400, 200),
                              expressions=[("rest", None, None), ("happy", None, {"happiness": 1})])
    reader = vtkPNGReader()
    reader.SetFileName(str(path))
    img = run_algorithm(reader)
    assert img.GetDimensions()[:2] == (400, 200)
    rgb = vtk_to_numpy(img.GetPointData().GetScalars()).reshape(200, 400, -1)[..., :3]
    # VTK images start at the bottom row: leave out the captions (bottom 40 rows)
    left, right = rgb[40:, :200].astype(int), rgb[40:, 200:].astype(int)
    # the displaced panel is coloured where the face moved; the rest panel is not
    assert np.abs(left - right).max() > 40
