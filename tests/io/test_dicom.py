"""DICOM series: geometry and HU round trip, slice ordering, bad series, no identity leaks,
and the regularisation of missing or unevenly spaced slices."""

import json
import shutil
import subprocess
import sys

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from pipeline.errors import DicomSeriesError, FormatError, InputError
from pipeline.io import (
    Volume,
    read_dicom_series,
    read_volume,
    regularized_gaps,
    write_dicom_series,
    write_volume,
)

PATIENT = {"PatientName": "Doe^Jane^Q", "PatientID": "MRN-8675309",
           "PatientBirthDate": "19610213", "InstitutionName": "St Elsewhere Hospital",
           "ReferringPhysicianName": "House^Gregory"}
SECRETS = ["Doe", "Jane", "8675309", "19610213", "Elsewhere", "House"]


def _ct():
    rng = np.random.default_rng(3)
    a = rng.integers(-1024, 2500, (7, 9, 10)).astype(np.int16)
    d = Rotation.from_euler("xyz", [4, -8, 15], degrees=True).as_matrix()
    return Volume(a, spacing=(0.8, 0.75, 1.25), origin=(-50, 12, 300), direction=d,
                  modality="CT", units="HU")


@pytest.fixture
def series(tmp_path):
    v = _ct()
    folder = tmp_path / "series"
    write_dicom_series(v, folder, extra_tags=PATIENT)
    return v, folder


def test_series_reads_back_to_same_hu_and_geometry(series):
    v, folder = series
    w = read_volume(folder)
    np.testing.assert_array_equal(w.array, v.array)
    np.testing.assert_allclose(w.spacing, v.spacing, rtol=1e-9)
    np.testing.assert_allclose(w.origin, v.origin, atol=1e-6)
    np.testing.assert_allclose(w.direction, v.direction, atol=1e-6)
    assert (w.modality, w.units) == ("CT", "HU")


def test_rescale_slope_and_intercept_are_applied(tmp_path):
    v = _ct()
    v = v.with_array(v.array.astype(np.float32) + 0.5)  # needs a non-trivial rescale
    write_dicom_series(v, tmp_path / "s")
    w = read_volume(tmp_path / "s")
    step = (v.array.max() - v.array.min()) / 65000
    np.testing.assert_allclose(w.array, v.array, atol=step)


def test_slice_files_in_any_order_give_the_same_volume(series, tmp_path):
    v, folder = series
    shuffled = tmp_path / "shuffled"
    shuffled.mkdir()
    files = sorted(folder.iterdir())
    for i, f in enumerate(reversed(files)):
        shutil.copy(f, shuffled / f"img{(i * 5) % len(files):03d}_{i}")
    np.testing.assert_array_equal(read_volume(shuffled).array, v.array)


def test_no_identifying_tag_reaches_metadata_info_or_written_files(series, tmp_path, capsys):
    from pipeline.cli import main

    _, folder = series
    w = read_volume(folder)
    text = repr(dict(w.metadata))
    assert main(["info", str(folder)]) == 0
    assert main(["info", "--json", str(folder)]) == 0
    text += capsys.readouterr().out
    for suffix in (".nrrd", ".mha", ".vti"):
        text += write_volume(w, tmp_path / f"out{suffix}").read_bytes().decode("latin-1")
    for secret in SECRETS:
        assert secret not in text


def test_missing_slice_is_named_with_the_option_that_goes_on(series):
    _, folder = series
    sorted(folder.iterdir())[3].unlink()
    with pytest.raises(DicomSeriesError, match="1 missing slice") as err:
        read_volume(folder)
    msg = str(err.value)
    assert "between positions" in msg and "series step 1.250 mm" in msg
    assert "pass --regularize-slices" in msg and "regularize=True" in msg


def test_duplicated_slice_is_named(series):
    _, folder = series
    f = sorted(folder.iterdir())[2]
    shutil.copy(f, folder / "copy_of_slice.dcm")
    with pytest.raises(DicomSeriesError, match="duplicated slice"):
        read_volume(folder)


def test_mixed_series_is_rejected(series, tmp_path):
    _, folder = series
    write_dicom_series(_ct(), tmp_path / "other")
    shutil.copy(sorted((tmp_path / "other").iterdir())[0], folder / "stranger.dcm")
    with pytest.raises(DicomSeriesError, match="mixes 2 DICOM series"):
        read_volume(folder)


def test_inconsistent_spacing_is_rejected(tmp_path):
    import pydicom

    v = _ct()
    folder = tmp_path / "s"
    files = write_dicom_series(v, folder)
    ds = pydicom.dcmread(files[4])
    normal = v.direction[:, 2]
    ds.ImagePositionPatient = [float(x) for x in np.array(ds.ImagePositionPatient) + 0.4 * normal]
    ds.save_as(files[4])
    with pytest.raises(DicomSeriesError, match="inconsistent slice spacing.*--regularize-slices"):
        read_volume(folder)


def test_empty_folder_and_folder_without_dicom(tmp_path):
    (tmp_path / "empty").mkdir()
    with pytest.raises(DicomSeriesError, match="empty"):
        read_volume(tmp_path / "empty")
    (tmp_path / "notes").mkdir()
    (tmp_path / "notes" / "readme.txt").write_text("not an image")
    with pytest.raises(DicomSeriesError, match="no DICOM image files"):
        read_volume(tmp_path / "notes")


def test_corrupt_dicom_slice_is_named(series):
    _, folder = series
    f = sorted(folder.iterdir())[1]
    f.write_bytes(f.read_bytes()[:300])
    with pytest.raises((FormatError, DicomSeriesError), match=f.name):
        read_volume(folder)


def test_phantom_ct_as_dicom_round_trips_and_leaks_nothing(tmp_path, capsys):
    from pipeline.cli import main
    from sample_volumes import make_phantom

    ct = make_phantom("small").ct
    folder = tmp_path / "phantom_dicom"
    write_dicom_series(ct, folder, extra_tags=PATIENT)
    w = read_volume(folder)
    np.testing.assert_array_equal(w.array, ct.array)
    np.testing.assert_allclose(w.index_to_world([[0, 0, 0], [66, 79, 79]]),
                               ct.index_to_world([[0, 0, 0], [66, 79, 79]]), atol=1e-6)
    assert main(["info", str(folder)]) == 0
    out = capsys.readouterr().out + write_volume(w, tmp_path / "ct.vti").read_bytes().decode(
        "latin-1")
    assert "CT (HU)" in out
    for secret in SECRETS:
        assert secret not in out


# -- regularisation ----------------------------------------------------------------------------
ROT = Rotation.from_euler("xyz", [4, -8, 15], degrees=True).as_matrix()
SLOPE = 10  # HU per slice of the linear-in-z volumes


def _linear_ct(n=9, step=1.25, direction=ROT):
    """``a[k] = base + SLOPE * k``: integer HU, linear along the slice normal."""
    base = np.random.default_rng(5).integers(-900, 1500, (6, 7))
    a = (base[None] + SLOPE * np.arange(n)[:, None, None]).astype(np.int16)
    return Volume(a, spacing=(0.8, 0.75, step), origin=(-50, 12, 300), direction=direction,
                  modality="CT", units="HU")


def _drop(folder, *indices):
    files = sorted(folder.iterdir())
    for i in indices:
        files[i].unlink()


def test_regularize_fills_a_missing_slice_with_the_mean_of_its_neighbours(series):
    v, folder = series  # random HU, not linear: the interpolation itself is checked
    _drop(folder, 3)
    w = read_volume(folder, regularize=True)
    assert w.same_grid(v, atol=1e-6) and w.array.dtype == np.int16
    keep = [0, 1, 2, 4, 5, 6]
    np.testing.assert_array_equal(w.array[keep], v.array[keep])  # measured slices untouched
    mean = (v.array[2].astype(float) + v.array[4]) / 2
    assert np.abs(w.array[3] - mean).max() <= 0.5  # rounded to the nearest integer HU
    rec = w.metadata["regularized"]
    p0 = float(np.dot(v.origin, v.direction[:, 2]))
    assert rec["method"] == "linear along the slice normal"
    assert rec["step_mm"] == pytest.approx(1.25)
    assert rec["original_positions_mm"] == pytest.approx([p0 + 1.25 * k for k in keep])
    assert rec["interpolated_positions_mm"] == pytest.approx([p0 + 3 * 1.25])
    assert len(rec["gaps"]) == 1
    gap = rec["gaps"][0]
    assert gap["after_position_mm"] == pytest.approx(p0 + 2 * 1.25)
    assert gap["gap_mm"] == pytest.approx(2.5) and gap["missing_slices"] == 1
    assert w.metadata["n_slices"] == 7


def test_regularize_reproduces_a_volume_linear_in_z_exactly(tmp_path):
    v = _linear_ct()
    write_dicom_series(v, tmp_path / "s")
    _drop(tmp_path / "s", 3, 6, 7)  # one single and one double gap
    w = read_volume(tmp_path / "s", regularize=True)
    assert w.same_grid(v, atol=1e-6)
    np.testing.assert_array_equal(w.array, v.array)
    assert [g["missing_slices"] for g in w.metadata["regularized"]["gaps"]] == [1, 2]


def test_regularize_keeps_float_data_float(tmp_path):
    v = _linear_ct()
    v = v.with_array(v.array.astype(np.float32) * 0.37 + 0.25)  # needs a non-trivial rescale
    write_dicom_series(v, tmp_path / "s")
    _drop(tmp_path / "s", 4)
    w = read_volume(tmp_path / "s", regularize=True)
    assert w.array.dtype == np.float32
    assert w.metadata["regularized"]["rounding"] == "none (float32)"
    quantum = float(v.array.max() - v.array.min()) / 64000  # the writer's rescale slope
    np.testing.assert_allclose(w.array, v.array, atol=quantum + 1e-3)


def test_uneven_spacing_regularises_a_linear_volume_within_round_off(tmp_path):
    import pydicom

    v = _linear_ct()
    files = write_dicom_series(v, tmp_path / "s")
    ds = pydicom.dcmread(files[4])  # slice 4 moved by 0.3 step, its content to match
    shift = 0.3 * v.spacing[2]
    ds.ImagePositionPatient = [float(x) for x in np.array(ds.ImagePositionPatient)
                               + shift * v.direction[:, 2]]
    ds.PixelData = (ds.pixel_array + round(0.3 * SLOPE)).astype(np.int16).tobytes()
    ds.save_as(files[4])
    w = read_volume(tmp_path / "s", regularize=True)
    assert w.same_grid(v, atol=1e-6)
    np.testing.assert_array_equal(w.array, v.array)  # 30 + 13 / 1.3 = 40, rounded
    rec = w.metadata["regularized"]
    p4 = float(np.dot(v.origin, v.direction[:, 2])) + 4 * v.spacing[2]
    assert rec["interpolated_positions_mm"] == pytest.approx([p4])
    assert [(g["gap_mm"], g["missing_slices"]) for g in rec["gaps"]] == [
        (pytest.approx(1.3 * 1.25), 1), (pytest.approx(0.7 * 1.25), 0)]


@pytest.mark.parametrize(("moved", "kept"), [(0, slice(1, None)), (8, slice(0, 8))])
def test_regularize_anchors_the_grid_on_the_measured_slices(tmp_path, moved, kept):
    import pydicom

    v = _linear_ct()
    files = write_dicom_series(v, tmp_path / "s")
    ds = pydicom.dcmread(files[moved])  # an end slice 0.3 step inwards
    inwards = 0.3 * v.spacing[2] * (1 if moved == 0 else -1)
    ds.ImagePositionPatient = [float(x) for x in np.array(ds.ImagePositionPatient)
                               + inwards * v.direction[:, 2]]
    ds.save_as(files[moved])
    w = read_volume(tmp_path / "s", regularize=True)
    np.testing.assert_array_equal(w.array, v.array[kept])  # the other 8 slices as measured
    k0 = 1 if moved == 0 else 0
    np.testing.assert_allclose(w.origin, v.index_to_world([[0, 0, k0]])[0], atol=1e-6)
    rec = w.metadata["regularized"]
    assert rec["interpolated_positions_mm"] == []
    p = float(np.dot(v.origin, v.direction[:, 2])) + v.spacing[2] * np.array([k0, k0 + 7])
    assert rec["grid_span_mm"] == pytest.approx(p.tolist())
    assert regularized_gaps(w) == []


def test_regularize_leaves_an_even_series_as_it_is(series):
    v, folder = series
    w = read_volume(folder, regularize=True)
    np.testing.assert_array_equal(w.array, v.array)
    assert "regularized" not in w.metadata
    assert regularized_gaps(w) == []


@pytest.mark.parametrize("orientation", [None, "RAI"])
def test_regularized_gaps_are_the_world_z_extent_of_the_interpolated_slabs(tmp_path,
                                                                          orientation):
    v = _linear_ct()
    write_dicom_series(v, tmp_path / "s")
    _drop(tmp_path / "s", 3, 6, 7)
    w = read_volume(tmp_path / "s", regularize=True, orientation=orientation)
    x, y, _ = w.dims_xyz
    expected = []
    for k_lo, k_hi in ((2, 4), (5, 8)):  # measured slices around the interpolated ones
        c = w.index_to_world(np.array([[i, j, k] for i in (0, x - 1) for j in (0, y - 1)
                                       for k in (k_lo, k_hi)], float))
        expected.append((c[:, 2].min(), c[:, 2].max()))
    np.testing.assert_allclose(regularized_gaps(w), sorted(expected), atol=1e-6)


def test_regularized_gaps_of_axial_slices_are_the_gap_positions(tmp_path):
    v = _linear_ct(direction=Rotation.from_euler("z", 30, degrees=True).as_matrix())
    write_dicom_series(v, tmp_path / "s")
    _drop(tmp_path / "s", 3)
    w = read_volume(tmp_path / "s", regularize=True)
    assert regularized_gaps(w) == [(pytest.approx(302.5), pytest.approx(305.0))]


def test_regularized_record_survives_a_vti_round_trip(tmp_path):
    v = _linear_ct()
    write_dicom_series(v, tmp_path / "s")
    _drop(tmp_path / "s", 3)
    w = read_volume(tmp_path / "s", regularize=True)
    back = read_volume(write_volume(w, tmp_path / "ct.vti"))
    assert back.metadata["regularized"] == json.loads(json.dumps(w.metadata["regularized"]))
    np.testing.assert_allclose(regularized_gaps(back), regularized_gaps(w), atol=1e-6)


@pytest.mark.parametrize(
    ("step", "dropped", "refused"),
    [
        (1.25, (2, 3, 4), False),     # gap 5.0 mm = the 5 mm limit
        (1.25, (1, 2, 3, 4), True),   # gap 6.25 mm
        (2.5, (3, 4), False),         # coarse: gap 7.5 mm = 3 steps, the limit
        (2.5, (3, 4, 5), True),       # gap 10 mm
    ],
)
def test_default_widest_gap_is_5_mm_or_3_steps(tmp_path, step, dropped, refused):
    v = _linear_ct(step=step)
    write_dicom_series(v, tmp_path / "s")
    _drop(tmp_path / "s", *dropped)
    if refused:
        gap = (len(dropped) + 1) * step
        with pytest.raises(DicomSeriesError, match=rf"gap {gap:.3f} mm.*wider than the "
                                                   rf"{max(5.0, 3 * step):.3f} mm"):
            read_volume(tmp_path / "s", regularize=True)
    else:
        np.testing.assert_array_equal(read_volume(tmp_path / "s", regularize=True).array,
                                      v.array)


def test_max_gap_mm_refuses_a_narrower_gap_and_is_validated(series):
    _, folder = series
    _drop(folder, 3)
    with pytest.raises(DicomSeriesError, match=r"1 missing slice.*wider than the 2\.000 mm "
                                               r"\(max_gap_mm\)"):
        read_dicom_series(folder, regularize=True, max_gap_mm=2.0)
    assert read_dicom_series(folder, regularize=True, max_gap_mm=2.5).shape[0] == 7
    for bad in (0, -1.0, float("nan"), "5", True):
        with pytest.raises(InputError, match="max_gap_mm"):
            read_dicom_series(folder, regularize=True, max_gap_mm=bad)


def test_duplicated_slice_is_an_error_even_with_regularize(series):
    _, folder = series
    files = sorted(folder.iterdir())
    shutil.copy(files[2], folder / "copy_of_slice.dcm")
    files[5].unlink()  # a missing slice too: regularisation must not hide the duplicate
    with pytest.raises(DicomSeriesError, match="duplicated slice"):
        read_volume(folder, regularize=True)


def test_info_regularize_slices_reads_and_reports_the_interpolation(series, capsys):
    from pipeline.cli import main

    _, folder = series
    _drop(folder, 3)
    assert main(["info", str(folder), "--regularize-slices"]) == 0
    out = capsys.readouterr().out
    lines = [ln for ln in out.splitlines() if ln.startswith("regularised")]
    assert len(lines) == 1 and "1 slice(s) interpolated" in lines[0], out
    assert "1.25 mm grid" in lines[0]
    assert "10 x 9 x 7 voxels" in out
    assert main(["info", "--json", str(folder), "--regularize-slices"]) == 0
    text = capsys.readouterr().out
    gaps = json.loads(text)["metadata"]["regularized"]["gaps"]
    assert [g["missing_slices"] for g in gaps] == [1]
    for secret in SECRETS:
        assert secret not in out + text


def test_info_without_the_flag_exits_2_with_one_line_naming_it(series):
    _, folder = series
    _drop(folder, 3)
    proc = subprocess.run([sys.executable, "-m", "pipeline.cli", "info", str(folder)],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert "1 missing slice" in lines[0] and "--regularize-slices" in lines[0]
    assert "Traceback" not in proc.stderr


def test_without_pydicom_the_error_says_how_to_install_it(tmp_path, monkeypatch):
    import sys

    from pipeline.errors import ReadError
    from pipeline.io import read_dicom_series

    (tmp_path / "slice.dcm").write_bytes(b"\0" * 200)
    monkeypatch.setitem(sys.modules, "pydicom", None)  # as in ParaView's own Python
    with pytest.raises(ReadError, match=r"needs the Python package pydicom: pip install pydicom "
                                        r"\(for ParaView's Python on Debian: apt install "
                                        r"python3-pydicom\)"):
        read_dicom_series(tmp_path)
