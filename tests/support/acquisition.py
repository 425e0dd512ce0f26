"""Analytic test heads for the acquisition tests."""

from __future__ import annotations

import numpy as np

from pipeline.io import Volume


def analytic_head(
    *,
    spacing: float = 2.0,
    radii: tuple[float, float, float] = (70.0, 85.0, 100.0),
    nose: float = 18.0,
    yaw_deg: float = 0.0,
    shape: tuple[int, int, int] | None = None,
    hu: bool = True,
) -> tuple[Volume, callable]:
    """An ellipsoid "head" with a Gaussian "nose" bump on its -y side, as a CT.

    The skin is the zero level of f(p) = |A p| - 1 + bump; voxels get their
    value from the signed distance (approximated as f * local scale) through
    a 1-voxel partial-volume ramp, so the half level lies on the surface.

    Returns
    -------
    volume : Volume
    radius_of(theta_world, z) : callable
        The exact skin range from the axis (x=0, y=0) along the world ray at
        ``theta`` (0 towards -y) in the slice at height ``z``, by bisection.
    """
    ax, ay, az = radii
    yaw = np.radians(yaw_deg)
    n = shape or (int(2 * az / spacing * 0.8) | 1, int(2.6 * ay / spacing) | 1,
                  int(2.6 * ax / spacing) | 1)
    nz, ny, nx = n
    origin = (-(nx - 1) / 2 * spacing, -(ny - 1) / 2 * spacing, -(nz - 1) / 2 * spacing)

    def f(x, y, z):
        # head frame rotated by yaw about z: the nose points to theta = yaw
        xr = np.cos(yaw) * x + np.sin(yaw) * y
        yr = -np.sin(yaw) * x + np.cos(yaw) * y
        base = np.sqrt((xr / ax) ** 2 + (yr / ay) ** 2 + (z / az) ** 2)
        bump = (nose / ay) * np.exp(-(xr**2 + (z + 10.0) ** 2) / (2 * 14.0**2)) * (yr < 0)
        return base - 1.0 - bump

    zz, yy, xx = np.meshgrid(*(o + spacing * np.arange(k) for o, k in
                               zip(origin[::-1], (nz, ny, nx), strict=False)), indexing="ij")
    sd = f(xx, yy, zz) * ay  # ~ signed distance in mm near the surface
    frac = np.clip(0.5 - sd / spacing, 0.0, 1.0)
    if hu:
        arr = (-1000.0 + 1040.0 * frac).astype(np.int16)
        vol = Volume(arr, spacing=(spacing,) * 3, origin=origin, modality="CT", units="HU")
    else:
        arr = (1040.0 * frac).astype(np.int16)
        vol = Volume(arr, spacing=(spacing,) * 3, origin=origin, modality="unknown", units="raw")

    def radius_of(theta, z):
        d = np.array([np.sin(theta), -np.cos(theta)])
        lo, hi = 0.0, 3 * max(radii)
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            if f(mid * d[0], mid * d[1], z) < 0:
                lo = mid
            else:
                hi = mid
        return 0.5 * (lo + hi)

    return vol, radius_of
