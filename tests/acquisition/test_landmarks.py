"""Automatic soft-tissue landmarks: the phantom's truth, its mouth, analytic chins, headsq."""

from __future__ import annotations

import copy

import numpy as np
import pytest

from pipeline.acquisition import LANDMARK_NAMES, face_surface
from pipeline.acquisition._landmarks import _menton

#: what the detector finds on the small (3 mm) phantom; subnasale and labrale superius
#: are less than two slices apart there and merge into one extremum of the profile
SMALL_DETECTED = ("glabella", "nasion", "pronasale", "stomion", "labrale_inferius",
                  "pogonion", "menton", "cheilion_l", "cheilion_r", "endocanthion_l",
                  "endocanthion_r", "exocanthion_l", "exocanthion_r")
EYE_CORNERS = ("endocanthion_l", "endocanthion_r", "exocanthion_l", "exocanthion_r")


@pytest.fixture(scope="module")
def small_landmarks(phantom_scan):
    warn: list[str] = []
    mesh = face_surface(phantom_scan, warn=warn)
    return mesh, {k: np.asarray(d["position"]) for k, d in
                  mesh.field_data["landmarks"].items()}, warn


def test_small_phantom_every_detected_landmark_within_two_voxels(small_landmarks, phantom_small):
    _, lm, warn = small_landmarks
    truth = phantom_small.truth["landmarks"]
    voxel = min(phantom_small.ct.spacing)
    for name in SMALL_DETECTED:
        assert name in lm, f"{name} not detected: {warn}"
    for name, p in lm.items():
        err = np.linalg.norm(p - truth[name])
        assert err < 2 * voxel, f"{name}: {err:.1f} mm"


def test_small_phantom_corners_of_mouth_and_eyes_in_anatomical_order(small_landmarks,
                                                                      phantom_small):
    _, lm, _ = small_landmarks
    voxel = min(phantom_small.ct.spacing)
    # left is +x (LPS); the mouth corners at the height of the stomion
    assert lm["cheilion_l"][0] > lm["stomion"][0] > lm["cheilion_r"][0]
    assert lm["cheilion_l"][2] == pytest.approx(lm["stomion"][2], abs=voxel)
    # the canthi: exo lateral of endo, both eyes at the height of the nasion
    for side, sgn in (("l", 1.0), ("r", -1.0)):
        assert sgn * lm[f"exocanthion_{side}"][0] > sgn * lm[f"endocanthion_{side}"][0] + 15
        for kind in ("endo", "exo"):
            assert abs(lm[f"{kind}canthion_{side}"][2] - lm["nasion"][2]) < 2 * voxel


def _closed_lids(scan):
    """The same scan with the eyes shut: the range over each palpebral fissure replaced by
    the lid surface bridged over it (its closing along z), everywhere else unchanged."""
    from scipy import ndimage

    g = scan.grid
    dz = float(np.median(np.diff(g.z)))
    env = ndimage.grey_closing(g.range_mm, size=(int(round(15.0 / dz)) | 1, 1))
    eyes = (np.abs(g.z - 2.5) < 8.0)[:, None] & (np.abs(g.range_mm * np.sin(g.theta)) > 12.0)
    closed = copy.deepcopy(scan)
    closed.grid.range_mm = np.where(eyes, env, g.range_mm)
    return closed


def test_closed_eyes_leave_the_canthi_missing_not_guessed(phantom_scan):
    warn: list[str] = []
    mesh = face_surface(_closed_lids(phantom_scan), warn=warn)
    lm = mesh.field_data["landmarks"]
    for name in EYE_CORNERS:
        assert name not in lm
        assert any(f"landmark {name} not found" in w for w in warn)
    assert any("no open palpebral fissure" in w for w in warn)
    # the rest is still found
    assert set(SMALL_DETECTED) - set(EYE_CORNERS) <= set(lm)
    ids = mesh.point_data["landmark_id"]
    assert sorted(ids[ids >= 0].tolist()) == sorted(LANDMARK_NAMES.index(k) for k in lm)


def _circle_chin(dz: float, z_bottom: float, radius: float = 17.0, r_centre: float = 78.0):
    """Midline range profile of a chin whose contour is a circle arc from pogonion (vertical
    tangent at z = z_bottom + radius) to its bottom at z_bottom, over a neck 25 mm behind."""
    z = np.arange(-130.0, -60.0 + dz / 2, dz)
    zc = z_bottom + radius
    arc = r_centre + np.sqrt(np.clip(radius**2 - (z - zc) ** 2, 0.0, None))
    r = np.where(z > zc, r_centre + radius, arc)
    r = np.where(z < z_bottom, r_centre - 25.0, r)
    k_pg = int(np.argmin(np.abs(z - zc)))
    return r, z, k_pg


@pytest.mark.parametrize("dz", [1.0, 1.5, 3.0])
@pytest.mark.parametrize("z_bottom", [-106.0, -105.3, -104.6])
def test_menton_is_the_bottom_of_a_circular_chin(dz, z_bottom):
    r, z, k_pg = _circle_chin(dz, z_bottom)
    zm, rm = _menton(r, z, k_pg, dz)
    # the fit is exact on the arc samples, so the bottom is found well inside a slice
    assert zm == pytest.approx(z_bottom, abs=0.05 * dz)
    assert rm == pytest.approx(78.0, abs=0.05 * dz)


def test_menton_without_an_arc_is_the_last_chin_slice():
    # a chin that ends in a flat front: no circle fits inside the slice bracket
    z = np.arange(-130.0, -60.0, 1.0)
    r = np.where(z < -105.0, 50.0, 90.0)
    k_pg = int(np.argmin(np.abs(z + 90.0)))
    zm, rm = _menton(r, z, k_pg, 1.0)
    assert zm == -105.0 and rm == 90.0


def test_headsq_landmarks_are_found_in_anatomical_order(headsq_scan):
    warn: list[str] = []
    mesh = face_surface(headsq_scan, warn=warn)
    lm = {k: np.asarray(d["position"]) for k, d in mesh.field_data["landmarks"].items()}
    expected = set(LANDMARK_NAMES) - set(EYE_CORNERS) - {"glabella"}  # forehead cut by the FOV
    assert expected <= set(lm), warn
    z = {k: p[2] for k, p in lm.items()}
    assert (z["nasion"] > z["pronasale"] > z["subnasale"] > z["labrale_superius"]
            > z["stomion"] > z["labrale_inferius"] > z["pogonion"] >= z["menton"])
    g = headsq_scan.grid

    def rng(p):
        return np.hypot(p[0] - g.axis[0], p[1] - g.axis[1])

    # menton lies under the chin, behind pogonion
    assert rng(lm["menton"]) <= rng(lm["pogonion"])
    # mouth corners either side of the stomion at its height, an adult mouth's width apart
    assert lm["cheilion_l"][0] > lm["stomion"][0] > lm["cheilion_r"][0]
    for side in ("cheilion_l", "cheilion_r"):
        assert abs(z[side] - z["stomion"]) <= 2 * max(np.diff(g.z))
    assert 35.0 < np.linalg.norm(lm["cheilion_l"] - lm["cheilion_r"]) < 70.0
