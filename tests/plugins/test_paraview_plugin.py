"""The ParaView plugin in real ParaView 5.11 (pvpython) against the core in this process.

pvpython runs the plugin's proxies (reader -> filter, or a source) and writes
their outputs as VTK XML files; the test reads them here (numpy 2, VTK 9.7)
and compares them with the core stage run on the same input. Each pvpython
run prints one ``RESULT{json}`` line with what the proxies themselves report.
"""

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from support.paraview import HEADER, run_script

ROOT = Path(__file__).resolve().parents[2]

READER_AND_EXPRESSION = HEADER + """
r = FaceFEMvolumereader(FileName=sys.argv[2])
r.UpdatePipeline()
di = r.GetDataInformation()
out["extent"] = list(di.GetExtent())
out["bounds"] = list(di.GetBounds())
out["range"] = list(r.PointData["scalars"].GetRange())
e = FaceFEMexpression(LibraryFile=sys.argv[3], ActionUnits="12=1")
e.UpdatePipeline()
out["n_points"] = e.GetDataInformation().GetNumberOfPoints()
out["disp_max"] = e.PointData["displacement"].GetRange(-1)[1]
e.ActionUnits = "12=0.5"
e.UpdatePipeline()
out["disp_max_half"] = e.PointData["displacement"].GetRange(-1)[1]
print("RESULT" + json.dumps(out))
"""

ACQUISITION = HEADER + """
d = sys.argv[3]
r = FaceFEMvolumereader(FileName=sys.argv[2])
f = FaceFEMrangescan(Input=r, RaysPerSlice=360, TargetVertices=3000)
save(f, d + "/face.vtp")
out["face_points"] = f.GetDataInformation().GetNumberOfPoints()
f.TargetVertices = 0
f.LandmarkFile = sys.argv[4]
save(f, d + "/face_full.vtp")
s = FaceFEMskull(Input=r, TargetTriangles=20000)
save(s, d + "/skull.vtp")
out["skull_bounds"] = list(s.GetDataInformation().GetBounds())
g = FaceFEMsegmentation(Input=r)
save(g, d + "/labels.vti")
e = FaceFEMedges(Input=r, Sigma=1.5, LowThreshold=0.2, HighThreshold=0.5)
save(e, d + "/edges.vti")
print("RESULT" + json.dumps(out))
"""

SURGERY = HEADER + """
d = sys.argv[3]
s = FaceFEMsurgery(ModelFolder=sys.argv[2], Preset="mandibular_advancement_5mm")
save(s, d + "/face_post.vtp", 0)
save(s, d + "/skull_post.vtp", 1)
out["ports"] = [s.SMProxy.GetOutputPortName(i) for i in range(2)]
out["disp_max"] = s.PointData["displacement_total"].GetRange()[1]
s.PlanFile = sys.argv[4]  # a plan file wins over the preset
s.UpdatePipeline()
out["disp_max_file"] = s.PointData["displacement_total"].GetRange()[1]
print("RESULT" + json.dumps(out))
"""

BAD_INPUT = HEADER + """
r = FaceFEMvolumereader(FileName=sys.argv[2])
s = FaceFEMskull(Input=r)
s.UpdatePipeline()
out["skull_points"] = s.GetDataInformation().GetNumberOfPoints()
m = FaceFEMsurgery(ModelFolder=sys.argv[3])
m.UpdatePipeline()
out["surgery_points"] = m.GetDataInformation().GetNumberOfPoints()
print("RESULT" + json.dumps(out))
"""


def _run(script, tmp_path, *args):
    """Run ``script`` in pvpython with the plugin and ``args``; its RESULT dict and stderr
    (its bad-input script expects FaceFEM's error lines)."""
    return run_script(script, tmp_path, *args, allow_errors=True)


@pytest.fixture(scope="module")
def phantom_model(tmp_path_factory):
    """A model folder of the small phantom (``facefem run``, 1500 vertices); with its
    labels, landmarks and condylar axis, so that the mandible is a segment and the
    presets can be placed."""
    from pipeline.cli import main

    tmp = tmp_path_factory.mktemp("pv_model")
    ph, model = tmp / "ph", tmp / "model"
    assert main(["phantom", "--size", "small", "-q", "-o", str(ph)]) == 0
    truth = json.loads((ph / "truth.json").read_text())
    (tmp / "landmarks.json").write_text(json.dumps(truth["landmarks"]))
    (tmp / "axis.json").write_text(json.dumps(truth["condylar_axis"]))
    assert main(["run", str(ph / "ct.nrrd"), "--labels", str(ph / "labels.nrrd"),
                 "--landmarks", str(tmp / "landmarks.json"),
                 "--condylar-axis", str(tmp / "axis.json"),
                 "--vertices", "1500", "--no-pictures", "-q", "-o", str(model)]) == 0
    return model


@pytest.mark.slow
def test_plugin_reads_headsq_and_composes_a_smile_in_paraview(headsq_path, phantom_model,
                                                              tmp_path):
    from pipeline.facs import AULibrary

    lib_path = phantom_model / "au_library.fau"
    out, _ = _run(READER_AND_EXPRESSION, tmp_path, headsq_path, lib_path)
    # headsq: 64 x 64 x 93 voxels, 3.2 x 3.2 x 1.5 mm, slices stored top down (k -> inferior)
    assert out["extent"] == [0, 63, 0, 63, 0, 92]
    np.testing.assert_allclose(out["bounds"], [0, 201.6, 0, 201.6, -138.0, 0.0], atol=1e-6)
    assert out["range"] == [0.0, 3926.0]
    lib = AULibrary.load(lib_path)
    expected = np.linalg.norm(lib.compose({"12": 1.0}) - lib.x0, axis=1).max()
    assert out["n_points"] == len(lib.x0)
    assert out["disp_max"] == pytest.approx(expected, rel=1e-5)
    assert out["disp_max_half"] == pytest.approx(0.5 * expected, rel=1e-5)


@pytest.mark.slow
def test_acquisition_filters_on_headsq_equal_the_core(headsq_path, tmp_path):
    from scipy.spatial import cKDTree

    from pipeline.acquisition import (
        EdgeParameters,
        RangeScanParameters,
        SegmentationParameters,
        detect_edges,
        face_surface,
        range_scan,
        reduce_face,
        segment_tissues,
        skull_surface,
    )
    from pipeline.io import field_json, polydata_to_arrays, read_volume, read_vtp

    ct = read_volume(headsq_path)
    scan = range_scan(ct, params=RangeScanParameters(n_theta=360))
    face, _ = reduce_face(scan, face_surface(scan, warn=scan.warnings), 3000)
    # a landmark file for the second (full-resolution) pass: glabella (not found
    # automatically on headsq) 15 mm above the detected nasion
    nasion = np.asarray(face.field_data["landmarks"]["nasion"]["position"])
    extra = {"glabella": (nasion + [0.0, 0.0, 15.0]).tolist()}
    (tmp_path / "landmarks.json").write_text(json.dumps(extra))
    out, _ = _run(ACQUISITION, tmp_path, headsq_path, tmp_path, tmp_path / "landmarks.json")

    # Range scan. The full-resolution face depends only on the range image, which
    # both environments compute to rounding (measured: 6e-14 mm): compare every
    # vertex at 1e-9 mm. The adaptive reduction to 3000 vertices picks the same
    # number of vertices on both but not always the same ones: its Delaunay
    # triangulations of (u, v) grid points (co-circular quadruples) first differ in
    # a few diagonals at the 7th refinement step between numpy 1.24/scipy 1.10 and
    # numpy 2/scipy 1.1x, while the plugin's output equals the core's bit for bit
    # inside pvpython. So the reduced mesh is checked by its counts, its landmarks
    # and by being a subset of the full mesh's vertices.
    full = face_surface(scan, landmarks=extra, warn=[])
    poly = read_vtp(tmp_path / "face_full.vtp")
    pv_full = polydata_to_arrays(poly)
    np.testing.assert_allclose(pv_full["points"], full.points, atol=1e-9, rtol=0)
    np.testing.assert_array_equal(pv_full["triangles"], full.triangles)
    for key in ("u", "v", "landmark_id"):
        np.testing.assert_allclose(pv_full["point_data"][key], full.point_data[key], atol=1e-9)
    lms = field_json(poly, "landmarks")
    assert lms["glabella"]["source"] == "file"
    for name, lm in full.field_data["landmarks"].items():
        np.testing.assert_allclose(lms[name]["position"], lm["position"], atol=1e-6)
    poly = read_vtp(tmp_path / "face.vtp")
    pv_face = polydata_to_arrays(poly)
    assert out["face_points"] == len(pv_face["points"]) == len(face.points)
    # the reduced mesh's Delaunay choices among co-circular lattice points differ at
    # round-off between numpy 1.24 and 2 (about 1% of the vertices): counts within 0.1%
    assert abs(len(pv_face["triangles"]) - len(face.triangles)) <= 0.001 * len(face.triangles)
    assert cKDTree(full.points).query(pv_face["points"])[0].max() < 1e-9
    lms = field_json(poly, "landmarks")
    assert set(lms) == set(face.field_data["landmarks"]) and len(lms) >= 8
    for name, lm in face.field_data["landmarks"].items():
        np.testing.assert_allclose(lms[name]["position"], lm["position"], atol=1e-6)
    for key in ("u", "v", "landmark_id"):
        assert key in pv_face["point_data"]

    # Skull: the automatic threshold of `facefem skull`, then the same isosurface.
    thr = segment_tissues(ct, SegmentationParameters(majority_size=1)).thresholds[2]
    skull = skull_surface(ct, threshold=thr, target_triangles=20000)
    poly = read_vtp(tmp_path / "skull.vtp")
    pv_skull = polydata_to_arrays(poly)
    assert field_json(poly, "bone_threshold") == pytest.approx(thr, rel=1e-12)
    assert len(pv_skull["points"]) == len(skull.points)
    assert len(pv_skull["triangles"]) == len(skull.triangles)
    bounds = np.stack([skull.points.min(0), skull.points.max(0)], 1).ravel()
    np.testing.assert_allclose(out["skull_bounds"], bounds, atol=1e-6)
    np.testing.assert_allclose(pv_skull["points"], skull.points, atol=1e-6, rtol=0)

    # Segmentation: voxel count of every class, and the grid.
    seg = segment_tissues(ct)
    labels = read_volume(tmp_path / "labels.vti")
    np.testing.assert_array_equal(np.bincount(labels.array.ravel(), minlength=6),
                                  np.bincount(seg.labels.array.ravel(), minlength=6))
    np.testing.assert_allclose(labels.index_to_world([[63, 63, 92]]),
                               seg.labels.index_to_world([[63, 63, 92]]), atol=1e-9)

    # Edges with non-default properties: the same edge voxels.
    edges = detect_edges(ct, EdgeParameters(sigma=1.5, low=0.2, high=0.5))
    pv_edges = read_volume(tmp_path / "edges.vti")
    assert pv_edges.array.shape == edges.array.shape
    assert int(pv_edges.array.sum()) == int(edges.array.sum()) > 0
    np.testing.assert_array_equal(pv_edges.array, edges.array)


@pytest.mark.slow
def test_surgery_source_equals_run_surgery(phantom_model, tmp_path):
    from pipeline.io import polydata_to_arrays, read_vtp
    from pipeline.surgery import run_surgery

    plan = tmp_path / "jaw.toml"
    shutil.copy(ROOT / "pipeline" / "surgery" / "data" / "jaw_rotation_15deg.toml", plan)
    out, _ = _run(SURGERY, tmp_path, phantom_model, tmp_path, plan)
    res = run_surgery(phantom_model, "mandibular_advancement_5mm", tmp_path / "core",
                      pictures=False)["result"]
    assert out["ports"] == ["PostOpFace", "PostOpSkull"]
    expected = np.linalg.norm(res.displacement, axis=1).max()
    assert expected > 3.0  # the chin moves (5 mm advancement, soft tissue follows less)
    # two direct solvers (cholespy here, scipy's splu in pvpython, which has no
    # cholespy): agreement to rounding; measured: identical maximum, 1e-13 mm per vertex
    assert out["disp_max"] == pytest.approx(expected, rel=1e-9)
    face = polydata_to_arrays(read_vtp(tmp_path / "face_post.vtp"))
    np.testing.assert_allclose(face["points"], res.face_post, atol=1e-9, rtol=0)
    np.testing.assert_allclose(face["point_data"]["displacement"], res.displacement, atol=1e-9,
                               rtol=0)
    skull = polydata_to_arrays(read_vtp(tmp_path / "skull_post.vtp"))
    np.testing.assert_allclose(skull["points"], res.skull_post, atol=1e-9, rtol=0)
    jaw = run_surgery(phantom_model, plan, tmp_path / "jaw", pictures=False)["result"]
    jaw_max = np.linalg.norm(jaw.displacement, axis=1).max()
    assert abs(jaw_max - expected) > 1.0  # so that the next line tells file from preset
    assert out["disp_max_file"] == pytest.approx(jaw_max, rel=1e-9)


@pytest.mark.slow
def test_bad_input_gives_a_readable_message_not_a_crash(phantom_model, tmp_path):
    from pipeline.io import Volume, write_volume

    # a calibrated CT of a soft-tissue block in air: no voxel reaches 200 HU
    a = np.full((20, 30, 30), -1000, np.int16)
    a[4:16, 5:25, 5:25] = 40
    ct = write_volume(Volume(a, spacing=(2, 2, 2), modality="CT", units="HU"),
                      tmp_path / "nobone.nrrd")
    partial = tmp_path / "no_springs"
    partial.mkdir()
    for name in ("face.vtp", "skull.vtp"):
        shutil.copy(phantom_model / name, partial / name)
    out, err = _run(BAD_INPUT, tmp_path, ct, partial)
    assert out == {"skull_points": 0, "surgery_points": 0}
    assert "FaceFEM: no voxel reaches the bone threshold 200 (empty bone class; maximum 40)" in err
    assert f"FaceFEM: model folder {partial}: no springs.vtp (run the tissue stage first)" in err
    assert "Traceback" not in err
