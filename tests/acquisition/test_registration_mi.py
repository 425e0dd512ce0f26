"""Mutual-information refinement of the cryo -> CT registration (ITK v4 framework).

Accuracy is measured as the max over the corners of the head's bounding box
(CT voxels above -500 HU) of the distance between the refined and the true
cryo -> CT map, in mm; for an affine difference the max over a box is at a
corner. The small phantom has 3 mm CT voxels, so "half a voxel" is 1.5 mm.
"""

from __future__ import annotations

import importlib.util
import json
import sys
import types

import numpy as np
import pytest

from pipeline.acquisition import (
    MIRefinement,
    refine_mutual_information,
    register_cryo,
    register_points,
    resample_onto,
)
from pipeline.errors import InputError
from pipeline.io import Volume
from tests.conftest import require


def _has_itk_registration() -> bool:
    try:
        return importlib.util.find_spec("itk.itkImageRegistrationMethodv4Python") is not None
    except ImportError:
        return False


@pytest.fixture
def itk_available():
    # skipped on a developer machine without it, a failure under CI=true (pyproject's
    # "full" extra installs it)
    require("ITK's registration module (pip package itk-registration)", _has_itk_registration())


needs_itk = pytest.mark.usefixtures("itk_available")

HALF_VOXEL_MM = 1.5  # small phantom: 3 mm CT voxels


def _rotation(axis, angle):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * k @ k


@pytest.fixture(scope="module")
def setting(phantom_small):
    ct = phantom_small.ct
    truth = np.array(phantom_small.truth["cryo_to_ct"]["matrix"])
    kji = np.argwhere(np.asarray(ct.array) > -500)
    lo, hi = kji.min(0), kji.max(0)
    box = ct.index_to_world(np.array(
        [[i, j, k] for i in (lo[2], hi[2]) for j in (lo[1], hi[1]) for k in (lo[0], hi[0])],
        float))
    # start: the truth followed by a 3 degree rotation about an oblique axis through the
    # head centre and a (3, -2, 2) mm shift, in the CT frame
    c = box.mean(0)
    pert = np.eye(4)
    pert[:3, :3] = _rotation([1.0, 1.0, 0.0], np.deg2rad(3.0))
    pert[:3, 3] = c - pert[:3, :3] @ c + [3.0, -2.0, 2.0]
    fid = phantom_small.truth["fiducials"]
    return types.SimpleNamespace(
        ct=ct, cryo=phantom_small.cryo, truth=truth, box=box, start=pert @ truth,
        fc=np.array(fid["ct"]), fm=np.array(fid["cryo"]))


def _error(matrix, s):
    """Max over the head box of |matrix(q) - truth(q)| for cryo points q = truth^-1(p), mm."""
    rel = matrix @ np.linalg.inv(s.truth)
    return float(np.linalg.norm(s.box @ rel[:3, :3].T + rel[:3, 3] - s.box, axis=1).max())


def _residuals(matrix, s, moving=None):
    moving = s.fm if moving is None else moving
    return np.linalg.norm(moving @ matrix[:3, :3].T + matrix[:3, 3] - s.fc, axis=1)


# -- frames ------------------------------------------------------------------------------------

@needs_itk
def test_itk_image_has_the_volume_geometry():
    from pipeline.acquisition._mutual_information import _import_itk_registration, _itk_image

    itk = _import_itk_registration()
    rot = _rotation([1.0, -2.0, 0.5], 0.3)
    arr = np.arange(4 * 5 * 6, dtype=np.int16).reshape(4, 5, 6)
    vol = Volume(arr, spacing=(0.5, 1.5, 2.0), origin=(10.0, -3.0, 7.0), direction=rot)
    for stride in (1, 2):
        img = _itk_image(itk, vol, vol.array, stride=stride)
        for ijk in ([0, 0, 0], [2, 1, 1], [1, 2, 0]):
            full = np.array(ijk) * stride
            p = img.TransformIndexToPhysicalPoint([int(v) for v in ijk])
            np.testing.assert_allclose(list(p), vol.index_to_world(full[None])[0], atol=1e-9)
            assert img.GetPixel([int(v) for v in ijk]) == arr[full[2], full[1], full[0]]


@needs_itk
def test_itk_affine_round_trip():
    from pipeline.acquisition._mutual_information import (
        _import_itk_registration,
        _itk_affine,
        _itk_matrix,
    )

    itk = _import_itk_registration()
    m = np.eye(4)
    m[:3, :3] = 1.1 * _rotation([0.2, 1.0, -0.4], 0.7) + 0.05 * np.ones((3, 3))
    m[:3, 3] = [4.0, -9.0, 2.5]
    np.testing.assert_allclose(_itk_matrix(itk, _itk_affine(itk, m)), m, atol=1e-12)


# -- accuracy ----------------------------------------------------------------------------------

@needs_itk
@pytest.mark.parametrize("kind", ["rigid", "similarity", "affine"])
def test_refinement_recovers_a_perturbed_transform(setting, kind):
    s = setting
    start_err = _error(s.start, s)
    assert start_err > 10.0  # the 3 degree / 3.7 mm perturbation is really there
    # the 12-dof affine gets more samples and a finer convergence step: with the defaults
    # it lands 1.43 mm off, too close to the bound to be robust across machines
    extra = {"sampling": 0.5, "min_step_mm": 0.003} if kind == "affine" else {}
    r = refine_mutual_information(s.ct, s.cryo, s.start, kind=kind,
                                  fixed_points=s.fc, moving_points=s.fm, **extra)
    assert isinstance(r, MIRefinement)
    assert r.accepted and not r.warnings
    err = _error(r.matrix, s)
    assert err < HALF_VOXEL_MM
    assert err < start_err / 8
    assert r.kind == ("affine" if kind == "affine" else "similarity")
    # fiducial residuals of the refined and the initial transform, as reported
    np.testing.assert_allclose(r.residuals_mm, _residuals(r.matrix, s), atol=1e-9)
    np.testing.assert_allclose(r.initial_residuals_mm, _residuals(s.start, s), atol=1e-9)
    assert r.rms_mm < HALF_VOXEL_MM < 5.0 < np.sqrt(np.mean(r.initial_residuals_mm**2))
    # the refinement moved the transform by about the perturbation, and MI went up
    assert abs(r.moved_fiducials_mm - _residuals(s.start, s).max()) < 2 * HALF_VOXEL_MM
    assert r.metric_final < r.metric_initial < 0
    assert len(r.iterations) == 3 and all(n >= 1 for n in r.iterations)
    np.testing.assert_array_equal(r.initial_matrix, s.start)
    # the JSON report carries the same figures
    js = json.loads(json.dumps(r.to_json()))
    assert js["refinement"]["accepted"] is True
    assert js["rms_mm"] == pytest.approx(r.rms_mm)
    assert js["refinement"]["moved_mm"] == pytest.approx(r.moved_mm)


@needs_itk
def test_register_cryo_refines_noisy_fiducials(setting):
    s = setting
    noisy = s.fm + np.random.default_rng(1).normal(0.0, 2.0, s.fm.shape)  # 2 mm per axis
    plain, _, _ = register_cryo(s.ct, s.cryo, s.fc, noisy)
    reg, on_ct, inside = register_cryo(s.ct, s.cryo, s.fc, noisy, refine="mi", channels=[2])
    fit_err, ref_err = _error(plain.matrix, s), _error(reg.matrix, s)
    assert fit_err > 2.0
    assert ref_err < HALF_VOXEL_MM and ref_err < fit_err / 2
    assert reg.accepted
    np.testing.assert_allclose(reg.initial_matrix, plain.matrix, atol=1e-12)
    # residuals are reported against the fiducials given (noisy), which the fiducial fit
    # minimises; against the true fiducials the refined transform is better
    np.testing.assert_allclose(reg.residuals_mm, _residuals(reg.matrix, s, noisy), atol=1e-9)
    np.testing.assert_allclose(reg.initial_residuals_mm, plain.residuals_mm, atol=1e-9)
    assert reg.rms_mm >= plain.rms_mm
    assert _residuals(reg.matrix, s).max() < _residuals(plain.matrix, s).max() / 2
    # the resampled cryosection is that of the refined transform
    ref_vol, ref_inside = resample_onto(s.cryo, s.ct, reg.matrix, channels=[2])
    np.testing.assert_array_equal(on_ct.array, ref_vol.array)
    np.testing.assert_array_equal(inside, ref_inside)


@needs_itk
def test_exact_start_is_kept_or_barely_moved(setting):
    s = setting
    fit = register_points(s.fc, s.fm)
    r = refine_mutual_information(s.ct, s.cryo, fit, fixed_points=s.fc, moving_points=s.fm)
    # either accepted within half a voxel, or rejected because MI did not improve
    assert _error(r.matrix, s) < HALF_VOXEL_MM
    if not r.accepted:
        np.testing.assert_array_equal(r.matrix, fit.matrix)
        assert any("did not improve" in w for w in r.warnings)


# -- guard rails -------------------------------------------------------------------------------

@needs_itk
def test_runaway_step_keeps_the_fiducial_transform(setting):
    s = setting
    fit = register_points(s.fc, s.fm)
    r = refine_mutual_information(s.ct, s.cryo, fit, fixed_points=s.fc, moving_points=s.fm,
                                  step_mm=200.0, iterations=1)
    assert not r.accepted
    np.testing.assert_array_equal(r.matrix, fit.matrix)
    np.testing.assert_allclose(r.residuals_mm, fit.residuals_mm, atol=1e-12)
    assert r.moved_mm > r.max_shift_mm
    assert r.max_shift_mm == pytest.approx(2 * fit.rms_mm + 3 * 3.0)
    assert any("kept the fiducial transform" in w and "max_shift_mm" in w for w in r.warnings)


@needs_itk
def test_unrelated_moving_volume_keeps_the_fiducial_transform(setting):
    s = setting
    rng = np.random.default_rng(0)
    noise = s.cryo.with_array(rng.integers(0, 256, s.cryo.array.shape).astype(np.uint8))
    fit = register_points(s.fc, s.fm)
    r = refine_mutual_information(s.ct, noise, fit, fixed_points=s.fc, moving_points=s.fm,
                                  max_shift_mm=1000.0)
    assert not r.accepted
    np.testing.assert_array_equal(r.matrix, fit.matrix)
    assert -r.metric_final < 0.01
    assert any("almost no information" in w for w in r.warnings)


# -- parameters --------------------------------------------------------------------------------

@pytest.mark.parametrize(
    "options, name",
    [
        ({"kind": "bspline"}, "kind"),
        ({"channel": 3}, "channel"),
        ({"channel": "red"}, "channel"),
        ({"shrink_factors": ()}, "shrink_factors"),
        ({"shrink_factors": (4, 0)}, "shrink_factors"),
        ({"shrink_factors": (2.5, 1)}, "shrink_factors"),
        ({"shrink_factors": (64, 1)}, "shrink_factors"),
        ({"smoothing_sigmas": (1.0,)}, "smoothing_sigmas"),
        ({"smoothing_sigmas": (1.0, -1.0, 0.0)}, "smoothing_sigmas"),
        ({"sampling": 0.0}, "sampling"),
        ({"sampling": 1.5}, "sampling"),
        ({"iterations": 0}, "iterations"),
        ({"bins": 2}, "bins"),
        ({"step_mm": -1.0}, "step_mm"),
        ({"min_step_mm": float("nan")}, "min_step_mm"),
        ({"step_mm": 1.0, "min_step_mm": 2.0}, "min_step_mm"),
        ({"relaxation": 1.0}, "relaxation"),
        ({"max_shift_mm": 0.0}, "max_shift_mm"),
        ({"fixed_points": np.zeros((8, 3))}, "fixed_points"),
        ({"fixed_points": np.zeros((8, 3)), "moving_points": np.zeros((7, 3))},
         "fixed_points"),
    ],
)
def test_bad_parameters_are_named(setting, options, name):
    s = setting
    with pytest.raises(InputError, match=name):
        refine_mutual_information(s.ct, s.cryo, s.truth, **options)


def test_bad_initial_and_volumes_are_named(setting):
    s = setting
    with pytest.raises(InputError, match="initial"):
        refine_mutual_information(s.ct, s.cryo, np.zeros((4, 4)))
    with pytest.raises(InputError, match="fixed"):
        refine_mutual_information(s.cryo, s.ct, s.truth)
    with pytest.raises(InputError, match="refine"):
        register_cryo(s.ct, s.cryo, s.fc, s.fm, refine="demons")
    with pytest.raises(InputError, match="refine_options"):
        register_cryo(s.ct, s.cryo, s.fc, s.fm, refine_options={"kind": "rigid"})
    with pytest.raises(InputError, match="fixed_points"):
        register_cryo(s.ct, s.cryo, s.fc, s.fm, refine="mi",
                      refine_options={"fixed_points": s.fc})


def test_missing_itk_registration_says_what_to_install(setting, monkeypatch):
    s = setting
    monkeypatch.setitem(sys.modules, "itk", types.ModuleType("itk"))  # itk-core without v4
    with pytest.raises(InputError, match=r"pip install itk-registration") as info:
        refine_mutual_information(s.ct, s.cryo, s.truth)
    assert "\n" not in str(info.value)


def _flipped(vol: Volume, axis_xyz: int) -> Volume:
    """The same world image on a grid whose index axis ``axis_xyz`` runs the other way."""
    n = vol.dims_xyz[axis_xyz]
    last = np.zeros(3)
    last[axis_xyz] = n - 1
    direction = np.array(vol.direction)
    direction[:, axis_xyz] *= -1
    arr = np.flip(np.asarray(vol.array), axis=2 - axis_xyz)
    return Volume(arr, spacing=vol.spacing, origin=tuple(vol.index_to_world(last[None])[0]),
                  direction=direction, modality=vol.modality, units=vol.units)


@needs_itk
def test_refinement_respects_volume_directions(setting):
    s = setting
    ct, cryo = _flipped(s.ct, 0), _flipped(s.cryo, 2)  # same world images, other index order
    probe = np.array([[3.0, 4.0, 5.0]])
    np.testing.assert_allclose(ct.index_to_world([[ct.dims_xyz[0] - 4.0, 4.0, 5.0]]),
                               s.ct.index_to_world(probe), atol=1e-9)
    r = refine_mutual_information(ct, cryo, s.start, fixed_points=s.fc, moving_points=s.fm)
    assert r.accepted
    assert _error(r.matrix, s) < HALF_VOXEL_MM


@needs_itk
def test_register_command_line_refines_and_records_it(setting, tmp_path):
    # facefem register CT CRYO --fiducials F --refine mi: fiducials 2 mm off per axis; the
    # written registration.json holds the refined matrix, better than the fiducial fit
    from pipeline.cli import main
    from pipeline.io import write_volume

    rng = np.random.default_rng(3)
    noisy = setting.fc + rng.normal(0.0, 2.0, setting.fc.shape)
    write_volume(setting.ct, tmp_path / "ct.nrrd")
    write_volume(setting.cryo, tmp_path / "cryo.nrrd")
    (tmp_path / "fid.json").write_text(json.dumps({"ct": noisy.tolist(),
                                                   "cryo": setting.fm.tolist()}))
    code = main(["register", str(tmp_path / "ct.nrrd"), str(tmp_path / "cryo.nrrd"),
                 "--fiducials", str(tmp_path / "fid.json"), "--refine", "mi",
                 "-o", str(tmp_path / "out"), "-q"])
    assert code == 0
    rec = json.loads((tmp_path / "out" / "registration.json").read_text())
    ref = rec["refinement"]
    assert ref["accepted"] is True
    e_fid = _error(np.array(ref["initial_matrix"]), setting)
    e_mi = _error(np.array(rec["matrix"]), setting)
    assert e_mi < HALF_VOXEL_MM and e_mi < 0.5 * e_fid, (e_fid, e_mi)
    assert (tmp_path / "out" / "cryo_on_ct.vti").is_file()
