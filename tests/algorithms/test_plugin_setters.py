"""Adapter additions for the ParaView filters: the skull filter's automatic threshold and
the model-folder surgery source."""

import json

import numpy as np
import pytest

from pipeline.algorithms._vtk import run_algorithm
from pipeline.errors import InputError, VolumeReadError
from pipeline.io import field_json, polydata_to_arrays, write_text_atomic, write_vtp


@pytest.fixture(scope="module")
def headsq_image(headsq_path):
    from pipeline.algorithms.readers import VolumeReader
    from pipeline.io import read_volume

    r = VolumeReader()
    r.SetFileName(str(headsq_path))
    return run_algorithm(r), read_volume(headsq_path)


def test_skull_filter_automatic_threshold_is_the_segmentation_bone_threshold(headsq_image):
    from pipeline.acquisition import SegmentationParameters, segment_tissues, skull_surface
    from pipeline.algorithms.acquisition import SkullFilter

    image, ct = headsq_image
    s = SkullFilter()
    s.SetInputDataObject(0, image)
    s.SetTargetTriangles(5000)
    s.SetThreshold(200.0)  # headsq is in scanner units: 200 is in the air/soft-tissue range
    s.SetAutomaticThreshold(True)
    poly = run_algorithm(s)
    thr = segment_tissues(ct, SegmentationParameters(majority_size=1)).thresholds[2]
    assert thr > 500.0  # well above the fixed 200, i.e. the fixed value was not used
    assert s.threshold_used == field_json(poly, "bone_threshold") == pytest.approx(thr)
    ref = skull_surface(ct, threshold=thr, target_triangles=5000)
    np.testing.assert_allclose(polydata_to_arrays(poly)["points"], ref.points, atol=1e-9)
    t = s.GetMTime()
    s.SetAutomaticThreshold(True)
    assert s.GetMTime() == t  # unchanged value: no re-execution


def test_skull_filter_fixed_threshold_is_used_when_automatic_is_off(headsq_image):
    from pipeline.algorithms.acquisition import SkullFilter

    image, _ = headsq_image
    s = SkullFilter()
    s.SetInputDataObject(0, image)
    s.SetTargetTriangles(5000)
    s.SetThreshold(1500.0)
    poly = run_algorithm(s)
    assert s.threshold_used == field_json(poly, "bone_threshold") == 1500.0


def _model_folder(head, d):
    """The synthetic head of tests/surgery as a model folder (face, skull, springs, axis)."""
    f, t = head.face, head.tissue
    n_tri = len(f.triangles)
    write_vtp(f.points, d / "face.vtp", triangles=f.triangles,
              point_data={"u": f.uv[:, 0].copy(), "v": f.uv[:, 1].copy()},
              cell_data={"alpha": np.full(n_tri, 1.0), "beta": np.full(n_tri, 5.0)},
              field_data={"landmarks": {k: {"position": list(v)} for k, v in f.landmarks.items()}})
    write_vtp(head.skull_points, d / "skull.vtp", triangles=head.skull_tris,
              point_data={"segment": head.skull_seg.astype(np.uint8)})
    s = len(t.k)
    write_vtp(np.concatenate([t.point, t.anchor]), d / "springs.vtp",
              lines=np.stack([np.arange(s), s + np.arange(s)], 1),
              cell_data={"k": t.k, "segment": t.segment.astype(np.int32),
                         "node": t.node.astype(np.int64)})
    write_text_atomic(d / "condylar_axis.json", json.dumps(head.condyles))


@pytest.fixture(scope="module")
def model_folder(tmp_path_factory):
    from tests.surgery.conftest import Head

    d = tmp_path_factory.mktemp("model")
    _model_folder(Head(), d)
    return d


def test_model_surgery_source_equals_run_surgery(model_folder, tmp_path):
    from pipeline.algorithms.surgery import ModelSurgerySource
    from pipeline.surgery import run_surgery

    before = {p.name: p.read_bytes() for p in model_folder.iterdir()}
    alg = ModelSurgerySource()
    alg.SetModelFolder(str(model_folder))
    alg.SetPlanFile("mandibular_advancement_5mm")
    face = polydata_to_arrays(run_algorithm(alg, 0))
    ref = run_surgery(model_folder, "mandibular_advancement_5mm", tmp_path / "out",
                      pictures=False)["result"]
    np.testing.assert_allclose(face["points"], ref.face_post, atol=1e-12, rtol=0)
    np.testing.assert_allclose(face["point_data"]["displacement"], ref.displacement, atol=1e-12,
                               rtol=0)
    assert face["point_data"]["displacement_total"].max() == pytest.approx(
        np.linalg.norm(ref.displacement, axis=1).max(), rel=1e-12)
    skull = run_algorithm(alg, 1)
    np.testing.assert_allclose(polydata_to_arrays(skull)["points"], ref.skull_post, atol=1e-12)
    assert field_json(skull, "surgery")["segments"] == ref.skull.names
    assert {p.name: p.read_bytes() for p in model_folder.iterdir()} == before  # nothing written


def test_model_surgery_source_errors(model_folder, tmp_path):
    from pipeline.algorithms.surgery import ModelSurgerySource

    alg = ModelSurgerySource()
    with pytest.raises(InputError, match="no model folder set"):
        run_algorithm(alg)
    alg.SetModelFolder(str(tmp_path))
    with pytest.raises(VolumeReadError, match="no face.vtp"):
        run_algorithm(alg)
    alg.SetModelFolder(str(model_folder))
    alg.SetPlanFile("no_such_plan")
    with pytest.raises(VolumeReadError, match="not a preset"):
        run_algorithm(alg)
