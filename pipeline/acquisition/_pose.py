"""The head's pose in the scanner from its anatomy: the midsagittal plane and the cranium.

A range scan casts rays in axial slices about a vertical cylinder axis, and its
landmark detectors read the face's midline profile in those slices; both assume
an upright head. A patient lies in the scanner tilted by up to 15 degrees or
more. The pose found here makes the head upright again:

- **roll and yaw** from the bilateral symmetry of the skull: the plane whose
  mirror image of the bone best overlaps the bone itself (a search over the
  plane's normal and offset on a 4 mm grid, refined on a finer one);
- **pitch** from the face: the soft-tissue facial line from pogonion up to
  nasion, which is close to vertical in an upright head (the soft-tissue
  facial angle against the Frankfort horizontal is about 90 degrees; here
  the phantom's line is 2 degrees and the Visible Human Female's 6 degrees
  off vertical). It comes from the landmarks of a first scan.

:func:`head_rotation` turns them into the head frame the face is scanned in.
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage

__all__ = ["symmetry_plane", "head_rotation"]


def _normal(yaw: float, roll: float) -> np.ndarray:
    """The lateral unit normal of a midsagittal plane: +x turned by yaw about z, then
    tilted by roll out of the horizontal (towards +z)."""
    return np.array([np.cos(roll) * np.cos(yaw), np.cos(roll) * np.sin(yaw), np.sin(roll)])


def _symmetry_plane(pts: np.ndarray, occ, grid_origin, h: float, centre: np.ndarray,
                    span_deg: float, step_deg: float, yaw0: float, roll0: float, *,
                    roll_span_deg: float | None = None):
    """Best mirror plane through a search over (yaw, roll) and its offset."""
    best = (-1.0, yaw0, roll0, 0.0)
    angles = np.radians(np.arange(-span_deg, span_deg + 1e-9, step_deg))
    rspan = span_deg if roll_span_deg is None else roll_span_deg
    rolls = np.radians(np.arange(-rspan, rspan + 1e-9, step_deg))
    q = pts - centre
    shape = np.array(occ.shape)
    for dy in angles:
        for dr in rolls:
            yaw, roll = yaw0 + dy, roll0 + dr
            n = _normal(yaw, roll)
            s = q @ n
            # the offset that centres the bone on the plane (its median), then +-1 voxel
            d0 = float(np.median(s))
            for d in (d0 - h, d0, d0 + h):
                m = pts - 2.0 * (s - d)[:, None] * n[None, :]
                idx = np.rint((m - grid_origin) / h).astype(int)[:, ::-1]  # (z, y, x)
                ok = np.all((idx >= 0) & (idx < shape), axis=1)
                score = float(occ[tuple(idx[ok].T)].sum()) / len(pts)
                if score > best[0]:
                    best = (score, yaw, roll, d)
    return best


def symmetry_plane(
    image: np.ndarray, spacing, origin, *, bone_level: float = 1.6, theta_face: float = 0.0,
    slices: slice | None = None,
) -> tuple[np.ndarray, np.ndarray, float] | None:
    """The skull's mirror plane: its unit normal towards the patient's left, a point on it
    (the skull's centroid moved onto the plane) and the fraction of bone that its mirror
    image overlaps (within a 4 mm voxel).

    Parameters
    ----------
    image : (Z, Y, X) float ndarray
        Normalised intensities (air 0, soft tissue 1) on an LPS-aligned grid;
        bone is above ``bone_level`` (about 1.6 for CT in HU).
    spacing, origin : (3,) float
        (x, y, z) mm.
    theta_face : float
        Unused (kept for callers); every plane through the long axis is tried.
    slices : slice, optional
        The head's slices (above the neck); default all.

    Returns
    -------
    (normal, point, overlap) or None when there is too little bone.
    """
    sl = slices if slices is not None else slice(0, image.shape[0])
    h = 4.0
    f = [max(1, int(round(h / float(s)))) for s in (spacing[2], spacing[1], spacing[0])]
    sub = np.asarray(image[sl])[:: f[0], :: f[1], :: f[2]]
    bone = sub > bone_level
    if bone.sum() < 200:
        return None
    lab, n = ndimage.label(bone)
    sizes = np.bincount(lab.ravel())
    sizes[0] = 0
    bone = lab == int(np.argmax(sizes))  # the skull, not loose bone or a head holder
    step = np.array([spacing[0] * f[2], spacing[1] * f[1], spacing[2] * f[0]], float)
    g0 = np.array([float(origin[0]), float(origin[1]),
                   float(origin[2]) + float(spacing[2]) * (sl.start or 0)])
    pts = g0 + np.argwhere(bone)[:, ::-1] * step
    centre = pts.mean(axis=0)
    occ_shape = np.ceil((pts.max(0) - g0) / h).astype(int)[::-1] + 2
    occ = np.zeros(occ_shape, bool)
    occ[tuple(np.rint((pts - g0) / h).astype(int)[:, ::-1].T)] = True
    occ = ndimage.binary_dilation(occ)  # a voxel's tolerance
    # every plane through the head's long axis (yaw over 180 degrees), tilted by up to
    # 30 degrees: coarse, then finer about the best
    best = (-1.0, 0.0, 0.0, 0.0)
    for yaw0 in np.radians(np.arange(-90.0, 90.0, 12.0)):
        cand = _symmetry_plane(pts, occ, g0, h, centre, 6.0, 6.0, float(yaw0), 0.0,
                               roll_span_deg=30.0)
        if cand[0] > best[0]:
            best = cand
    _, yaw, roll, _ = best
    score, yaw, roll, d = _symmetry_plane(pts, occ, g0, h, centre, 6.0, 1.5, yaw, roll)
    score, yaw, roll, d = _symmetry_plane(pts, occ, g0, h, centre, 1.5, 0.5, yaw, roll)
    n_lat = _normal(yaw, roll)
    return n_lat, centre + d * n_lat, float(score)


def head_rotation(left: np.ndarray, face_dir: np.ndarray, up_hint: np.ndarray | None = None
                  ) -> np.ndarray:
    """Head frame -> world rotation (columns: left, posterior, superior) from the
    midsagittal plane's normal ``left``, the face direction and, where known, the head's
    superior direction in that plane (e.g. soft-tissue pogonion -> nasion); without it the
    superior axis is world z projected onto the plane."""
    left = np.asarray(left, float) / np.linalg.norm(left)
    up = np.array([0.0, 0.0, 1.0]) if up_hint is None else np.asarray(up_hint, float)
    up = up - (up @ left) * left
    up /= np.linalg.norm(up)
    fwd = np.cross(left, up)
    if fwd @ np.asarray(face_dir, float) < 0:  # the normal pointed to the right
        left, fwd = -left, -fwd
    return np.stack([left, -fwd, up], axis=1)
