"""Round trips through every writer/reader pair keep values and geometry."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from pipeline.io import Volume, read_volume, write_volume


def _itk():
    from tests.conftest import require

    try:
        import itk
    except ImportError:
        itk = None
    require("itk (pip package itk-io)", itk is not None)
    return itk


def _volume(kind: str) -> Volume:
    rng = np.random.default_rng(7)
    d = Rotation.from_euler("zyx", [25, -10, 5], degrees=True).as_matrix()
    if kind == "rgb":
        a = rng.integers(0, 256, (5, 6, 7, 3), dtype=np.uint8)
        return Volume(a, spacing=(1.25, 1.25, 2.5), origin=(-5, 4, 3), direction=d,
                      modality="RGB", units="RGB")
    if kind == "float":
        a = rng.normal(size=(5, 6, 7)).astype(np.float32)
        return Volume(a, spacing=(0.7, 0.9, 1.1), origin=(1, 2, 3), direction=d, modality="MR")
    a = rng.integers(-1024, 3000, (5, 6, 7)).astype(np.int16)
    return Volume(a, spacing=(0.5, 0.6, 2.0), origin=(-100, 20.5, 33), direction=d,
                  modality="CT", units="HU")


CASES = [(k, s) for k in ("ct", "float", "rgb") for s in (".nrrd", ".mha", ".vti", ".nii.gz")
         if not (k == "rgb" and s == ".nii.gz")]  # NIfTI output is scalar only (documented)


@pytest.mark.parametrize(("kind", "suffix"), CASES)
def test_round_trip_keeps_values_and_orientation(tmp_path, suffix, kind):
    v = _volume(kind)
    w = read_volume(write_volume(v, tmp_path / f"v{suffix}"))
    assert w.array.shape == v.array.shape
    np.testing.assert_array_equal(w.array, v.array)
    np.testing.assert_allclose(w.spacing, v.spacing, rtol=1e-6)
    np.testing.assert_allclose(w.origin, v.origin, atol=1e-5)
    np.testing.assert_allclose(w.direction, v.direction, atol=1e-6)
    # world position of a corner voxel is the same in both
    np.testing.assert_allclose(w.index_to_world([[6, 5, 4]]), v.index_to_world([[6, 5, 4]]),
                               atol=1e-4)
    if suffix in (".nrrd", ".vti", ".mha") and kind != "rgb":
        assert w.modality == v.modality


@pytest.mark.parametrize("suffix", [".nrrd", ".mha", ".vti", ".nii.gz"])
def test_the_same_volume_written_at_two_times_gives_the_same_bytes(tmp_path, monkeypatch,
                                                                   suffix):
    """No time stamp in the file (gzip's header has one unless told otherwise): a run's
    outputs, and the digests its provenance records, do not change with the clock."""
    import time

    v = _volume("ct")
    data = []
    for i, now in enumerate((1.0e9, 1.7e9)):
        monkeypatch.setattr(time, "time", lambda now=now: now)
        data.append(write_volume(v, tmp_path / f"{i}{suffix}").read_bytes())
    assert data[0] == data[1]


def test_itk_reads_our_nrrd_and_mha_with_the_same_geometry(tmp_path):
    itk = _itk()
    v = _volume("ct")
    for suffix in (".nrrd", ".mha"):
        path = write_volume(v, tmp_path / f"v{suffix}")
        image = itk.imread(str(path))
        np.testing.assert_array_equal(itk.array_view_from_image(image), v.array)
        np.testing.assert_allclose(np.array(image.GetDirection()), v.direction, atol=1e-9)
        np.testing.assert_allclose(tuple(image.GetSpacing()), v.spacing)
        np.testing.assert_allclose(tuple(image.GetOrigin()), v.origin)


def test_we_read_itk_written_mhd_and_nifti(tmp_path):
    itk = _itk()
    v = _volume("float")
    # ITK segfaults on read-only buffers: hand it writeable copies.
    image = itk.image_from_array(np.array(v.array))
    image.SetSpacing(v.spacing)
    image.SetOrigin(v.origin)
    image.SetDirection(itk.matrix_from_array(np.array(v.direction)))
    for suffix in (".mhd", ".nii.gz"):
        itk.imwrite(image, str(tmp_path / f"itk{suffix}"))
        w = read_volume(tmp_path / f"itk{suffix}")
        np.testing.assert_allclose(w.array, v.array, rtol=1e-6)
        np.testing.assert_allclose(w.direction, v.direction, atol=1e-5)
        np.testing.assert_allclose(w.origin, v.origin, atol=1e-4)


def test_writers_are_atomic_and_leave_no_partial_file(tmp_path, monkeypatch):
    v = _volume("ct")
    target = write_volume(v, tmp_path / "v.nrrd")
    before = target.read_bytes()
    import pipeline.io._nrrd as nrrd_mod

    def boom(*a, **k):
        raise RuntimeError("disk full")

    monkeypatch.setattr(nrrd_mod.gzip, "compress", boom)
    with pytest.raises(RuntimeError, match="disk full"):
        write_volume(v.with_array(v.array + 1), target)
    assert target.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["v.nrrd"]


def test_orientation_override():
    from pipeline.io import orientation_matrix

    np.testing.assert_array_equal(orientation_matrix("LPS"), np.eye(3))
    m = orientation_matrix("RAI")
    np.testing.assert_array_equal(m, np.diag([-1, -1, -1]))
    assert np.linalg.det(orientation_matrix("PLS")) == pytest.approx(-1)


def test_rgb_nifti_output_is_refused(tmp_path):
    from pipeline.errors import FormatError

    with pytest.raises(FormatError, match="scalar volumes only"):
        write_volume(_volume("rgb"), tmp_path / "c.nii.gz")
    assert list(tmp_path.iterdir()) == []
