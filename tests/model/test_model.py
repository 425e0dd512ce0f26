"""The model layer: the surface type, the folder format (read/write round trip) and the
face's FEM solver."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

from pipeline.errors import InputError, ReadError
from pipeline.model import (
    FaceSolver,
    HeadModel,
    SoftTissue,
    Surface,
    read_model,
    write_model,
)


def _grid(n=9, size=40.0):
    """A flat n x n vertex grid in the (u, v) plane, lifted to z = 0: points, triangles, uv."""
    u, v = np.meshgrid(np.linspace(0, size, n), np.linspace(0, size, n))
    uv = np.stack([u.ravel(), v.ravel()], 1)
    tris = []
    for j in range(n - 1):
        for i in range(n - 1):
            a = j * n + i
            tris += [[a, a + 1, a + n + 1], [a, a + n + 1, a + n]]
    pts = np.column_stack([uv, np.zeros(len(uv))])
    return pts, np.array(tris), uv


def _tissue(pts, uv, boundary=None, k=1.0):
    n = len(pts)
    return SoftTissue(anchor=pts - [0, 0, 10.0], point=pts, point_uv=uv, k=np.full(n, k),
                      segment=np.zeros(n, int), alpha=0.5, beta=2.0, boundary=boundary,
                      node=np.arange(n))


# --- Surface ---------------------------------------------------------------------------

def test_surface_derives_uv_landmarks_and_normals_from_its_arrays():
    pts, tris, uv = _grid()
    s = Surface(pts, tris, point_data={"u": uv[:, 0], "v": uv[:, 1]},
                field_data={"landmarks": {"a": {"position": [1, 2, 3], "certainty": "high"},
                                          "b": [4, 5, 6], "bad": [1, 2]}})
    np.testing.assert_array_equal(s.uv, uv)
    assert set(s.landmarks) == {"a", "b"}
    np.testing.assert_array_equal(s.landmarks["a"], [1, 2, 3])
    np.testing.assert_allclose(s.normals, np.tile([0, 0, 1.0], (len(pts), 1)))
    # lumped areas add up to the plane's area
    assert s.areas.sum() == pytest.approx(40.0 * 40.0)
    cp, d, n, quv = s.closest(np.array([[10.3, 20.7, 5.0]]))
    np.testing.assert_allclose(cp[0], [10.3, 20.7, 0.0], atol=1e-12)
    assert d[0] == pytest.approx(5.0)
    np.testing.assert_allclose(quv[0], [10.3, 20.7], atol=1e-12)
    # moving the points clears what was derived from them
    s.points = pts[:, [0, 2, 1]] * [1, 1, -1]
    np.testing.assert_allclose(np.abs(s.normals[:, 1]), 1.0)


@pytest.mark.parametrize("points, tris, match", [
    (np.zeros((3, 2)), [[0, 1, 2]], r"points must have shape \(N, 3\)"),
    ([[0, 0, 0], [1, 0, 0], [np.nan, 1, 0]], [[0, 1, 2]], "NaN or inf"),
    ([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 1, 3]], r"outside 0\.\.2"),
    ([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0.0, 1.0, 2.0]], "integer array"),
])
def test_surface_refuses_bad_geometry(points, tris, match):
    with pytest.raises(InputError, match=match):
        Surface(points, tris, name="face")


def test_soft_tissue_checks_its_shapes():
    pts, _, uv = _grid(3)
    with pytest.raises(InputError, match=r"point_uv must have shape \(9, 2\)"):
        SoftTissue(anchor=pts, point=pts, point_uv=uv[:4], k=np.ones(9), segment=np.zeros(9))


# --- FaceSolver ------------------------------------------------------------------------

def test_equal_spring_moves_carry_a_free_face_rigidly():
    # membrane and plate energies vanish for a constant field: with every spring end moved
    # by d and no boundary, the face moves by exactly d
    pts, tris, uv = _grid()
    solver = FaceSolver(Surface(pts, tris, uv), _tissue(pts, uv))
    d = np.array([1.5, -2.0, 0.25])
    a = solver.vertex_values(solver.solve_springs(np.tile(d, (len(pts), 1))))
    np.testing.assert_allclose(a, np.tile(d, (len(pts), 1)), atol=1e-9)
    assert np.allclose(solver.solve_springs(np.zeros((len(pts), 3))), 0.0)


def test_clamped_boundary_stays_and_a_pull_decays_inwards_from_it():
    pts, tris, uv = _grid()
    edge = (uv == 0).any(1) | (uv == 40.0).any(1)
    solver = FaceSolver(Surface(pts, tris, uv), _tissue(pts, uv, boundary=edge))
    a = solver.vertex_values(solver.solve_springs(np.tile([0, 0, 1.0], (len(pts), 1))))
    assert np.abs(a[edge]).max() < 1e-12
    centre = int(np.argmin(np.linalg.norm(uv - 20.0, axis=1)))
    assert 0.0 < a[centre, 2] < 1.0
    # use_boundary=False ignores the clamp: back to the rigid carry
    free = FaceSolver(Surface(pts, tris, uv), _tissue(pts, uv, boundary=edge),
                      use_boundary=False)
    a = free.vertex_values(free.solve_springs(np.tile([0, 0, 1.0], (len(pts), 1))))
    np.testing.assert_allclose(a[:, 2], 1.0, atol=1e-9)


def test_solver_needs_uv():
    pts, tris, uv = _grid(3)
    with pytest.raises(InputError, match="no point data 'u' and 'v'"):
        FaceSolver(Surface(pts, tris), _tissue(pts, uv))


# --- the folder ------------------------------------------------------------------------

@pytest.fixture(scope="module")
def folder(readme_run):
    work, _ = readme_run
    return work / "my_model"


def test_read_write_read_keeps_every_part(folder, tmp_path):
    m = read_model(folder)
    paths = write_model(m, tmp_path / "copy")
    assert set(paths) == {"face", "skull", "springs", "muscles", "condylar_axis", "manifest"}
    assert json.loads((tmp_path / "copy" / "model.facefem").read_text())["parts"]["face"] == \
        "face.vtp"
    r = read_model(tmp_path / "copy")
    np.testing.assert_array_equal(r.face.points, m.face.points)
    np.testing.assert_array_equal(r.face.triangles, m.face.triangles)
    assert set(r.face.point_data) == set(m.face.point_data)
    for key in ("alpha", "beta"):
        np.testing.assert_array_equal(r.face.cell_data[key], m.face.cell_data[key])
    for key in ("anchor", "point", "point_uv", "k", "segment", "node", "boundary"):
        np.testing.assert_array_equal(getattr(r.tissue, key), getattr(m.tissue, key), key)
    np.testing.assert_array_equal(r.skull_segment, m.skull_segment)
    assert r.muscles == m.muscles and r.condylar_axis == m.condylar_axis
    assert r.face.field_data == m.face.field_data


def test_moved_parts_are_written_moved_with_the_landmark_records_kept(folder, tmp_path):
    m = read_model(folder)
    shift = np.array([0.0, -3.0, 1.0])
    face = m.face.with_points(m.face.points + shift)
    face.landmarks = {k: p + shift for k, p in m.face.landmarks.items()}
    t = m.tissue
    tissue = SoftTissue(anchor=t.anchor + shift, point=t.point + shift, point_uv=t.point_uv,
                        k=t.k, segment=t.segment, alpha=t.alpha, beta=t.beta,
                        boundary=t.boundary, node=t.node)
    write_model(HeadModel(face=face, tissue=tissue, sources=m.sources), tmp_path / "moved",
                parts=("face", "springs"))
    shutil.copy(folder / "skull.vtp", tmp_path / "moved" / "skull.vtp")
    r = read_model(tmp_path / "moved", parts=("face", "skull", "springs"))
    np.testing.assert_allclose(r.face.points, m.face.points + shift)
    np.testing.assert_allclose(r.tissue.anchor, t.anchor + shift)
    for k, p in m.face.landmarks.items():
        np.testing.assert_allclose(r.face.landmarks[k], p + shift)
    # each landmark's record (certainty, source, ...) is kept around its new position
    old, new = m.face.field_data["landmarks"], r.face.field_data["landmarks"]
    for k, rec in old.items():
        if isinstance(rec, dict):
            assert {a: b for a, b in new[k].items() if a != "position"} == \
                {a: b for a, b in rec.items() if a != "position"}


def test_a_folder_without_a_part_names_the_stage_that_writes_it(folder, tmp_path):
    part = tmp_path / "partial"
    part.mkdir()
    for name in ("face.vtp", "skull.vtp"):
        shutil.copy(folder / name, part / name)
    with pytest.raises(ReadError, match=r"no springs\.vtp \(run the tissue stage first\)"):
        read_model(part)
    m = read_model(part, parts=("face", "skull"))
    assert m.tissue is None and m.skull is not None
    with pytest.raises(ReadError, match="no such folder"):
        read_model(tmp_path / "nothing")
    with pytest.raises(InputError, match="unknown part"):
        read_model(part, parts=("face", "teeth"))


def test_the_condylar_axis_is_found_in_the_documented_order(folder, tmp_path):
    d = tmp_path / "axis"
    shutil.copytree(folder, d, ignore=shutil.ignore_patterns("emotions", "*.fau", "*.png"))
    m = read_model(d)
    assert m.condylar_axis_source == "condylar_axis.json"
    (d / "condylar_axis.json").unlink()
    m = read_model(d)
    assert m.condylar_axis_source == "detected on the mandible mesh"
    assert any("detected on the mandible" in w for w in m.warnings)
    assert m.condylar_axis["left"][0] > m.condylar_axis["right"][0]  # LPS: +x is left
    (d / "condylar_axis.json").write_text(json.dumps({"left": [1, 2, 3]}))
    with pytest.raises(InputError, match="needs 'left' and 'right'"):
        read_model(d)


def test_read_condylar_axis_takes_a_truth_file_and_refuses_what_is_no_axis(tmp_path):
    from pipeline.errors import FormatError
    from pipeline.model import read_condylar_axis

    truth = tmp_path / "truth.json"
    truth.write_text(json.dumps({"condylar_axis": {"left": [50, -3, -26],
                                                   "right": [-50, -3, -26]}, "other": 1}))
    assert read_condylar_axis(truth) == {"left": [50.0, -3.0, -26.0],
                                         "right": [-50.0, -3.0, -26.0]}
    close = tmp_path / "close.json"
    close.write_text(json.dumps({"left": [5, 0, 0], "right": [-5, 0, 0]}))
    with pytest.raises(InputError, match="less than 20 mm apart"):
        read_condylar_axis(close)
    bad = tmp_path / "bad.json"
    bad.write_text("{left: 1")
    with pytest.raises(FormatError, match="not valid JSON"):
        read_condylar_axis(bad)
    with pytest.raises(ReadError, match="no such file"):
        read_condylar_axis(tmp_path / "missing.json")
    two = tmp_path / "two.json"
    two.write_text(json.dumps({"left": [1, 2], "right": [3, 4, 5]}))
    with pytest.raises(InputError, match="three numbers"):
        read_condylar_axis(two)
