"""Skull isosurface, template skull, tissue segmentation."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import ndimage

from pipeline.acquisition import (
    CLASS_LABELS,
    SegmentationParameters,
    SkullTemplate,
    fit_template_skull,
    segment_tissues,
    skull_surface,
)
from pipeline.errors import GeometryError, InputError
from pipeline.io import Volume
from pipeline.model import Surface


@pytest.fixture(scope="module")
def phantom_skull(phantom_small):
    warn: list[str] = []
    mesh = skull_surface(phantom_small.ct, labels=phantom_small.labels, warn=warn)
    return mesh, warn


def test_skull_within_one_voxel_of_the_true_bone(phantom_skull, phantom_small):
    mesh, warn = phantom_skull
    d = phantom_small.bone_distance(mesh.points)
    voxel = min(phantom_small.ct.spacing)
    assert np.sqrt(np.mean(d**2)) < voxel
    # the fiducial markers (2000 HU spheres in the air) are islands, removed
    assert any("small islands removed" in w for w in warn)
    assert np.min(np.linalg.norm(
        mesh.points[:, None, :] - np.asarray(phantom_small.truth["fiducials"]["ct"])[None],
        axis=2)) > 10.0


def test_skull_is_closed_and_outward(phantom_skull):
    mesh, _ = phantom_skull
    p, t = mesh.points, mesh.triangles
    vol = np.einsum("ij,ij->i", p[t[:, 0]], np.cross(p[t[:, 1]], p[t[:, 2]])).sum() / 6
    assert vol > 0  # outward orientation: positive enclosed volume
    e = np.sort(np.concatenate([t[:, [0, 1]], t[:, [1, 2]], t[:, [2, 0]]]), axis=1)
    _, counts = np.unique(e, axis=0, return_counts=True)
    assert (counts == 2).mean() > 0.999  # a closed (watertight) surface


def test_mandible_segment_matches_the_true_mandible(phantom_skull, phantom_small):
    mesh, _ = phantom_skull
    seg = mesh.point_data["segment"]
    dm = np.abs(phantom_small.bone_distance(mesh.points, bone="mandible"))
    ds = np.abs(phantom_small.bone_distance(mesh.points, bone="skull"))
    truth = dm < ds
    assert 0.05 < truth.mean() < 0.5
    assert np.mean((seg == 1) == truth) > 0.97


def test_empty_bone_class_is_a_clear_error():
    soft = Volume(np.full((8, 8, 8), 40, np.int16), units="HU", modality="CT")
    with pytest.raises(GeometryError, match="empty bone class"):
        skull_surface(soft, threshold=200)


def test_template_fit_recovers_a_non_proportional_scale():
    pts = np.array([[0.0, 0, 0], [10, 0, 0], [0, 20, 0], [0, 0, 30]])
    tmpl = SkullTemplate(
        Surface(pts, np.array([[0, 1, 2], [0, 2, 3]]), point_data={"segment": np.zeros(4, np.uint8)}),
        {"a": [0.0, -50, 0], "b": [30.0, -40, 10], "c": [-30.0, -40, 10], "d": [0.0, -45, -60]},
        np.array([[-40.0, -60, -70], [40, 0, 40]]),
    )
    scale, offset = np.array([1.1, 0.9, 1.2]), np.array([2.0, -3.0, 5.0])
    lm = {k: (np.asarray(v) * scale + offset).tolist() for k, v in tmpl.landmarks.items()}
    mesh, fit = fit_template_skull(landmarks=lm, template=tmpl)
    np.testing.assert_allclose(fit["scale"], scale, atol=1e-9)
    np.testing.assert_allclose(mesh.points, pts * scale + offset, atol=1e-9)
    fb = tmpl.face_bounds * scale + offset
    mesh2, fit2 = fit_template_skull(face_bounds=fb, template=tmpl)
    assert fit2["method"] == "bounding_box"
    np.testing.assert_allclose(mesh2.points, mesh.points, atol=1e-9)
    with pytest.raises(InputError, match="at least 3 landmarks"):
        fit_template_skull(landmarks={"a": [0, 0, 0]}, template=tmpl)


def _reference_classes(labels: np.ndarray) -> np.ndarray:
    """The phantom's labels in the segmentation's classes (skin, muscle, other soft -> soft;
    skull, mandible, markers -> bone)."""
    return np.select([labels == 0, labels == 2, np.isin(labels, (1, 3, 6)),
                      np.isin(labels, (4, 5, 7))], [0, 2, 3, 4], 255).astype(np.uint8)


def test_segmentation_agrees_with_the_labels_away_from_boundaries():
    from sample_volumes import make_phantom

    # 2 mm voxels: at 3 mm the phantom's fat layers are too thin to have an interior
    ph = make_phantom("small", seed=0, spacing=2.0)
    res = segment_tissues(ph.ct)
    assert res.method == "hu"
    got = np.asarray(res.labels.array)
    ref = _reference_classes(np.asarray(ph.labels.array))
    for name in ("air", "fat", "soft", "bone"):
        c = CLASS_LABELS[name]
        inner = ndimage.binary_erosion(ref == c, iterations=2)
        assert inner.sum() > 50, name
        assert np.mean(got[inner] == c) >= 0.9, name


def test_uncalibrated_ct_is_calibrated_from_its_peaks(headsq):
    res = segment_tissues(headsq)
    assert res.method == "peak-calibrated-hu"
    assert any("not in Hounsfield units" in w for w in res.warnings)
    # headsq's bone iso-value in VTK's examples is 1150 and soft tissue ~1000-1100
    assert 1100 < res.thresholds[2] < 1400
    assert all(res.fractions[c] > 0.01 for c in ("air", "fat", "soft", "bone"))


def test_hu_shifted_by_a_constant_gives_the_same_classes(phantom_small):
    ct = phantom_small.ct
    shifted = Volume(np.asarray(ct.array).astype(np.int32) + 1024, spacing=ct.spacing,
                     origin=ct.origin, modality="CT", units="raw")
    a = np.asarray(segment_tissues(ct).labels.array)
    b = np.asarray(segment_tissues(shifted).labels.array)
    assert np.mean(a == b) > 0.98


def test_segmentation_parameters_are_validated():
    with pytest.raises(InputError, match="air_max < fat_max < soft_max"):
        SegmentationParameters(air_max=0.0, fat_max=-100.0)
    with pytest.raises(InputError, match="method"):
        SegmentationParameters(method="kmeans")
