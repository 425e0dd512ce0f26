"""Adaptive vs regular reduction, (u, v) validity, point-to-surface distances."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.acquisition import (
    adaptive_reduction,
    check_uv_triangulation,
    face_surface,
    grid_mesh,
    reduce_face,
    regular_reduction,
    surface_deviation,
)
from pipeline.acquisition._reduction import _rasterize
from pipeline.errors import GeometryError, InputError
from pipeline.geometry import TriangleLocator
from pipeline.model import Surface


def test_closest_point_distance_agrees_with_vtk_on_a_reduced_face(phantom_scan):
    from vtkmodules.util.numpy_support import vtk_to_numpy
    from vtkmodules.vtkFiltersGeneral import vtkDistancePolyDataFilter

    from pipeline.algorithms._vtk import run_algorithm
    from pipeline.io import polydata_from_arrays

    full = grid_mesh(phantom_scan.grid)
    red = adaptive_reduction(phantom_scan.grid, full, 800)
    ours = TriangleLocator(red.points, red.triangles).closest(full.points).distance
    f = vtkDistancePolyDataFilter()
    f.SetInputData(0, polydata_from_arrays(full.points, triangles=full.triangles))
    f.SetInputData(1, polydata_from_arrays(red.points, triangles=red.triangles))
    f.SignedDistanceOff()
    f.ComputeSecondDistanceOff()
    vtk_d = vtk_to_numpy(run_algorithm(f).GetPointData().GetArray("Distance"))
    np.testing.assert_allclose(ours, vtk_d, atol=1e-6)


def test_rasterize_covers_a_lattice_square_exactly():
    # two triangles of a 4 x 3 cell: every lattice point once, the diagonal twice
    tj = np.array([[0, 4, 4], [0, 4, 0]])
    tk = np.array([[0, 0, 3], [0, 3, 3]])
    pj, pk, tri = _rasterize(tj, tk)
    pts = set(zip(pj.tolist(), pk.tolist(), strict=False))
    assert pts == {(j, k) for j in range(5) for k in range(4)}
    # points with 3 j = 4 k lie on the diagonal: (0,0) and (4,3)
    assert len(pj) == 20 + 2


@pytest.fixture(scope="module")
def headsq_meshes(headsq_scan):
    full = face_surface(headsq_scan, warn=[])
    return full, {n: (reduce_face(headsq_scan, full, n)[0],
                      regular_reduction(headsq_scan.grid, full, n)) for n in (1500, 5000)}


def test_reduced_meshes_are_valid_uv_triangulations(headsq_meshes):
    full, meshes = headsq_meshes
    for n, (ada, reg) in meshes.items():
        twins = int((ada.point_data["lip_margin"] == 2).sum())  # the lower lip's margin
        assert ada.field_data["mouth"]["n_twins"] == twins > 0
        assert abs(ada.n_points - twins - n) <= 0.01 * n
        assert abs(reg.n_points - n) < 0.02 * n
        qa = check_uv_triangulation(ada)
        assert check_uv_triangulation(reg)["n_flipped"] == 0
        assert qa["n_flipped"] == qa["n_degenerate"] == 0
        # shape: the adaptive mesh has no angle below 5 degrees, and almost none below 10
        assert qa["min_angle"] > 5.0
        assert qa["n_below_10deg"] <= 0.002 * qa["n_triangles"]
        # the (u, v) triangulation covers the full parameter rectangle exactly, but for the
        # mouth slit: with the lower lip's twins back on their upper originals, exactly
        inner = ada.field_data["mouth"]["path_vertices"][1:-1]
        uv = ada.uv.copy()
        uv[ada.point_data["lip_margin"] == 2] = uv[inner]
        area = _uv_area(Surface(ada.points, ada.triangles, point_data={"uv": uv}))
        assert _uv_area(ada) < area
        box = np.ptp(full.uv, axis=0).prod()
        assert area == pytest.approx(box, rel=1e-9)
        # landmark vertices are kept and labelled
        assert set(ada.field_data["landmarks"]) == set(full.field_data["landmarks"])
        for d in ada.field_data["landmarks"].values():
            assert ada.point_data["landmark_id"][d["vertex"]] == d["id"]


def _uv_area(mesh: Surface) -> float:
    uv, t = mesh.uv, mesh.triangles
    a, b, c = uv[t[:, 0]], uv[t[:, 1]], uv[t[:, 2]]
    return float(0.5 * ((b - a)[:, 0] * (c - a)[:, 1] - (b - a)[:, 1] * (c - a)[:, 0]).sum())


def test_adaptive_mesh_is_closer_than_a_regular_one_at_equal_vertex_count(headsq_meshes):
    """Seed paper figure 5, as a measurement."""
    full, meshes = headsq_meshes
    for n, (ada, reg) in meshes.items():
        da, dr = surface_deviation(full, ada), surface_deviation(full, reg)
        assert da["rms"] < 0.75 * dr["rms"], (n, da, dr)
        assert da["hausdorff"] < dr["hausdorff"], (n, da, dr)


def test_check_uv_triangulation_rejects_a_flipped_triangle(headsq_meshes):
    full, meshes = headsq_meshes
    ada = meshes[1500][0]
    bad = Surface(ada.points, ada.triangles.copy(), point_data=dict(ada.point_data))
    bad.triangles[0] = bad.triangles[0][[0, 2, 1]]
    with pytest.raises(GeometryError, match="flipped"):
        check_uv_triangulation(bad)


def test_reduction_refuses_a_silly_target(phantom_scan):
    full = grid_mesh(phantom_scan.grid)
    with pytest.raises(InputError, match="target_vertices"):
        adaptive_reduction(phantom_scan.grid, full, 3)
