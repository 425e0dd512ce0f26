"""A head lying tilted and off-centre in the scanner gives the same landmarks as upright.

The phantom is rendered posed (rotated by 15 degrees about each axis and shifted by
up to 50 mm), not resampled, so the test compares the acquisition's answers on two
scans of one anatomy, at clinical resolution (1 mm): about 1.5 minutes per pose. (At
1.5 mm voxels a mouth corner of the second pose comes out 2.1 mm off: the fissure's
ends are a voxel's width.)
"""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.acquisition import LANDMARK_NAMES, range_scan
from pipeline.acquisition._landmarks import detect_landmarks
from sample_volumes import make_phantom, pose_matrix

SPACING = 1.0


@pytest.fixture(scope="module")
def upright():
    ph = make_phantom("full", seed=0, spacing=SPACING)
    scan = range_scan(ph.ct)
    return scan, detect_landmarks(scan.grid)


def _rotation_angle_deg(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.degrees(np.arccos(np.clip((np.trace(a @ b.T) - 1) / 2, -1.0, 1.0))))


@pytest.mark.slow
@pytest.mark.parametrize("rotation_deg, shift_mm", [((15, 15, 15), (50, 0, 0)),
                                                    ((-15, -15, -15), (0, -30, 40))])
def test_a_tilted_shifted_head_gives_the_upright_landmarks(upright, rotation_deg, shift_mm):
    scan_a, lm_a = upright
    pose = pose_matrix(rotation_deg, shift_mm)
    ph = make_phantom("full", seed=0, spacing=SPACING, pose=pose)
    scan_b = range_scan(ph.ct)
    lm_b = detect_landmarks(scan_b.grid)
    # the upright phantom is scanned as it lies; the posed one upright in its own frame
    assert scan_a.face_info["pose"]["resampled"] is False
    assert scan_b.face_info["pose"]["resampled"] is True
    assert any("tilted by" in w for w in scan_b.warnings)
    # the pose found is the pose applied (to within 2 degrees)
    r_a = np.asarray(scan_a.face_info["pose"]["rotation"])
    r_b = np.asarray(scan_b.face_info["pose"]["rotation"])
    assert _rotation_angle_deg(r_b, pose[:3, :3] @ r_a) < 2.0
    # every landmark found upright is found posed, at the posed place within 2 mm
    assert set(lm_a) == set(LANDMARK_NAMES) and set(lm_b) == set(lm_a)
    back = {k: pose[:3, :3] @ np.asarray(p) + pose[:3, 3] for k, p in lm_a.items()}
    err = {k: float(np.linalg.norm(np.asarray(lm_b[k]) - back[k])) for k in lm_a}
    assert max(err.values()) < 2.0, str({k: round(v, 2) for k, v in err.items()})
    # and the face points are world points: the posed face lies on the posed skin
    truth = ph.truth["landmarks"]
    assert np.linalg.norm(np.subtract(lm_b["pronasale"], truth["pronasale"])) < 2.0
