"""Registration of the cryosection volume onto the CT from reference points
(seed paper section 4.1, first step: "scaling, clipping and registering of
the cryosections and the computer tomographies with respect to reference
points").

Closed forms
------------
- similarity, ``p_ct = s R p_cryo + t``: Umeyama (1991), "Least-squares
  estimation of transformation parameters between two point patterns",
  IEEE PAMI 13(4), eqs. (34)-(42): SVD of the cross-covariance, with the
  reflection guard ``S = diag(1, 1, det(U V^T))``;
- affine, ``p_ct = A p_cryo + t``: ordinary linear least squares.

Both minimise the sum of squared fiducial residuals. ITK's
``LandmarkBasedTransformInitializer`` computes the same similarity; the
closed form avoids the dependency.

The optional intensity refinement is :mod:`._mutual_information`.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np
from scipy import ndimage

from ..errors import InputError
from ..io import Volume

__all__ = [
    "RegistrationResult",
    "fit_similarity",
    "fit_affine",
    "register_points",
    "resample_onto",
    "check_point_geometry",
]


@dataclasses.dataclass
class RegistrationResult:
    """A fitted moving -> fixed (cryo -> CT) transform and its fiducial residuals.

    Attributes
    ----------
    matrix : (4, 4) ndarray
        Homogeneous map of moving-frame world points (mm) to fixed-frame world points.
    kind : str
        "similarity" or "affine".
    scale : float
        Isotropic scale s (similarity), or the cube root of det(A) (affine).
    rotation : (3, 3) ndarray
        R (similarity) or the polar rotation factor of A (affine).
    translation : (3,) ndarray, mm
    residuals_mm : (N,) ndarray
        |T(p_moving_i) - p_fixed_i| per fiducial.
    names : list of str
    warnings : list of str
    """

    matrix: np.ndarray
    kind: str
    scale: float
    rotation: np.ndarray
    translation: np.ndarray
    residuals_mm: np.ndarray
    names: list[str]
    warnings: list[str] = dataclasses.field(default_factory=list)

    @property
    def rms_mm(self) -> float:
        """Root mean square fiducial residual, mm (NaN without fiducials)."""
        r = np.asarray(self.residuals_mm, float)
        return float(np.sqrt(np.mean(r**2))) if r.size else math.nan

    def apply(self, points: np.ndarray) -> np.ndarray:
        """Map (N, 3) moving-frame points to the fixed frame."""
        p = np.asarray(points, float)
        return p @ self.matrix[:3, :3].T + self.matrix[:3, 3]

    def to_json(self) -> dict[str, Any]:
        return {
            "kind": self.kind,
            "convention": "p_ct = matrix @ [p_cryo, 1] (LPS mm); for a similarity "
            "matrix[:3,:3] = scale * rotation",
            "matrix": self.matrix.tolist(),
            "scale": self.scale,
            "rotation": self.rotation.tolist(),
            "translation": self.translation.tolist(),
            "residuals_mm": {n: float(r)
                             for n, r in zip(self.names, self.residuals_mm, strict=False)},
            "rms_mm": self.rms_mm if len(self.residuals_mm) else None,
            "max_mm": float(self.residuals_mm.max()) if len(self.residuals_mm) else None,
            "warnings": list(self.warnings),
        }


def check_point_geometry(points: np.ndarray, kind: str, *, what: str = "fiducials") -> None:
    """Raise :class:`InputError` when ``points`` cannot determine a ``kind`` transform.

    A similarity needs at least 3 points not on one line; an affine map at
    least 4 points not in one plane. Degeneracy is judged by the singular
    values of the centred points relative to the largest (1e-3).
    """
    p = np.asarray(points, float)
    if p.ndim != 2 or p.shape[1] != 3:
        raise InputError(f"{what} must be an (N, 3) array; got shape {p.shape}")
    need = 3 if kind == "similarity" else 4
    if len(p) < need:
        raise InputError(
            f"a {kind} registration needs at least {need} {what}; got {len(p)}"
        )
    sv = np.linalg.svd(p - p.mean(0), compute_uv=False)
    if sv[0] <= 0:
        raise InputError(f"all {len(p)} {what} coincide")
    rel = sv / sv[0]
    if rel[1] < 1e-3:
        raise InputError(
            f"the {len(p)} {what} are collinear (singular values {np.round(sv, 3).tolist()}): "
            f"a {kind} is not determined"
        )
    if kind == "affine" and rel[2] < 1e-3:
        raise InputError(
            f"the {len(p)} {what} are coplanar (singular values {np.round(sv, 3).tolist()}): "
            "an affine map is not determined; use kind='similarity'"
        )


def fit_similarity(moving: np.ndarray, fixed: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
    """Umeyama's least-squares similarity ``fixed ~ s R moving + t``.

    Parameters
    ----------
    moving, fixed : (N, 3) float ndarray
        Corresponding points, mm (N >= 3, not collinear).

    Returns
    -------
    s : float
    R : (3, 3) ndarray, det +1
    t : (3,) ndarray, mm
    """
    x, y = np.asarray(moving, float), np.asarray(fixed, float)
    mx, my = x.mean(0), y.mean(0)
    xc, yc = x - mx, y - my
    n = len(x)
    cov = yc.T @ xc / n  # Umeyama eq. (38)
    u, d, vt = np.linalg.svd(cov)
    sgn = np.ones(3)
    if np.linalg.det(u) * np.linalg.det(vt) < 0:
        sgn[2] = -1.0  # eq. (39): no reflection
    rot = u @ np.diag(sgn) @ vt
    var_x = (xc**2).sum() / n
    s = float((d * sgn).sum() / var_x)  # eq. (42)
    t = my - s * rot @ mx
    return s, rot, t


def fit_affine(moving: np.ndarray, fixed: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Least-squares affine map ``fixed ~ A moving + t``; returns (A (3, 3), t (3,))."""
    x, y = np.asarray(moving, float), np.asarray(fixed, float)
    xh = np.column_stack([x, np.ones(len(x))])
    sol, *_ = np.linalg.lstsq(xh, y, rcond=None)
    return sol[:3].T.copy(), sol[3].copy()


def register_points(
    fixed: np.ndarray,
    moving: np.ndarray,
    *,
    kind: str = "similarity",
    names: list[str] | None = None,
    residual_warn_mm: float | None = None,
) -> RegistrationResult:
    """Fit the cryo -> CT transform from corresponding fiducials.

    Parameters
    ----------
    fixed : (N, 3) float ndarray
        Fiducials in the CT frame, mm.
    moving : (N, 3) float ndarray
        The same fiducials in the cryosection frame, mm.
    kind : {"similarity", "affine"}
    names : list of str, optional
    residual_warn_mm : float, optional
        Warn when a residual exceeds this (default 5 mm).

    Returns
    -------
    RegistrationResult
        With a warning when the scale suggests mismatched units (s or 1/s
        near 10, 25.4 or 1000), when the transform mirrors (affine), or when
        a residual is large.
    """
    if kind not in ("similarity", "affine"):
        raise InputError(f"kind must be 'similarity' or 'affine'; got {kind!r}")
    f, m = np.asarray(fixed, float), np.asarray(moving, float)
    if f.shape != m.shape:
        raise InputError(
            f"fixed and moving fiducials must pair up; got shapes {f.shape} and {m.shape}"
        )
    if not (np.isfinite(f).all() and np.isfinite(m).all()):
        raise InputError("fiducial coordinates must be finite")
    check_point_geometry(m, kind, what="cryosection fiducials")
    check_point_geometry(f, kind, what="CT fiducials")
    names = list(names) if names is not None else [f"F{i + 1}" for i in range(len(f))]
    warn: list[str] = []
    if kind == "similarity":
        s, rot, t = fit_similarity(m, f)
        a = s * rot
    else:
        a, t = fit_affine(m, f)
        det = float(np.linalg.det(a))
        if det <= 0:
            warn.append(
                f"affine fit mirrors the volume (det A = {det:.3g}): check the fiducial order")
        u, _, vt = np.linalg.svd(a)
        rot = u @ vt
        s = float(abs(det) ** (1 / 3))
    mat = np.eye(4)
    mat[:3, :3] = a
    mat[:3, 3] = t
    res = np.linalg.norm(m @ a.T + t - f, axis=1)
    for factor, label in ((10.0, "cm vs mm"), (25.4, "inch vs mm"), (1000.0, "m vs mm")):
        for val, direction in ((s, ""), (1 / s if s > 0 else np.inf, "1/")):
            if abs(np.log(val / factor)) < np.log(1.25):
                warn.append(
                    f"registration scale {s:.4g} is near {direction}{factor:g}: the two point sets "
                    f"are probably in different units ({label}); check the fiducial files"
                )
    if not 0.5 < s < 2.0 and not warn:
        warn.append(f"registration scale {s:.4g} is far from 1: check the units of both volumes")
    limit = 5.0 if residual_warn_mm is None else float(residual_warn_mm)
    worst = int(np.argmax(res))
    if res[worst] > limit:
        warn.append(
            f"fiducial {names[worst]} has a residual of {res[worst]:.2f} mm (> {limit:g} mm): "
            "a mislabelled or misplaced point?"
        )
    return RegistrationResult(mat, kind, float(s), rot, np.asarray(t, float), res, names, warn)


def resample_onto(
    moving: Volume, fixed: Volume, matrix: np.ndarray, *, order: int = 1,
    cval: float | None = None,
    channels: list[int] | None = None,
) -> tuple[Volume, np.ndarray]:
    """Resample ``moving`` onto the grid of ``fixed`` through ``matrix`` (moving -> fixed).

    Parameters
    ----------
    moving : Volume
        E.g. the RGB cryosection, (Z, Y, X) or (Z, Y, X, C).
    fixed : Volume
        Defines the output grid (the CT).
    matrix : (4, 4) ndarray
        Maps moving-frame world points to fixed-frame world points.
    order : int
        Spline order of :func:`scipy.ndimage.map_coordinates` (1: trilinear).
    cval : float, optional
        Value outside the moving volume ("clipping"); default: per channel the
        median of the moving volume's outer faces (its background, e.g. the
        blue of a cryosection), so clipping adds no artificial edge.
    channels : list of int, optional
        Resample only these channels of a colour volume (one channel gives a
        scalar volume); default all.

    Returns
    -------
    Volume
        On ``fixed``'s grid, same dtype and channels as ``moving``.
    inside : (Z, Y, X) bool ndarray
        Where the fixed grid lies inside the moving volume.
    """
    mat = np.asarray(matrix, float)
    if mat.shape != (4, 4) or not np.isfinite(mat).all():
        raise InputError(f"matrix must be a finite 4x4 array; got shape {mat.shape}")
    inv = np.linalg.inv(mat)
    nz, ny, nx = fixed.shape
    # fixed voxel index -> fixed world -> moving world -> moving index, one affine map,
    # written for numpy's (k, j, i) axis order; affine_transform evaluates it voxel by voxel
    # without building coordinate arrays
    full = np.linalg.inv(moving.affine) @ inv @ fixed.affine  # (i, j, k, 1) -> (i', j', k', 1)
    rev = np.eye(4)[[2, 1, 0, 3]]
    m_kji = rev @ full @ rev
    mz, my, mx = moving.shape
    # coverage ("clipping"): where the mapped index lies within half a voxel of the grid
    kk = np.arange(nz, dtype=np.float32)[:, None, None]
    jj = np.arange(ny, dtype=np.float32)[None, :, None]
    ii = np.arange(nx, dtype=np.float32)[None, None, :]
    inside = np.ones((nz, ny, nx), bool)
    for row, n in zip(m_kji[:3], (mz, my, mx), strict=False):
        c = row[0] * kk + row[1] * jj + row[2] * ii + np.float32(row[3])
        inside &= (c >= -0.5) & (c <= n - 0.5)
    arr = np.asarray(moving.array)
    if arr.ndim == 4 and channels is not None:
        bad = [c for c in channels if not 0 <= int(c) < arr.shape[3]]
        if bad or not channels:
            raise InputError(f"channels must be indices 0..{arr.shape[3] - 1}; got {channels!r}")
        arr = arr[..., list(channels)] if len(channels) > 1 else arr[..., int(channels[0])]
    chans = [arr] if arr.ndim == 3 else [arr[..., c] for c in range(arr.shape[3])]
    out = []
    for ch in chans:
        fill = _border_median(ch) if cval is None else float(cval)
        v = ndimage.affine_transform(ch.astype(np.float32), m_kji[:3, :3], offset=m_kji[:3, 3],
                                     output_shape=(nz, ny, nx), order=order, mode="nearest")
        v = np.where(inside, v, fill)
        if arr.dtype.kind in "iu":
            info = np.iinfo(arr.dtype)
            v = np.clip(np.rint(v), info.min, info.max)
        out.append(v.astype(arr.dtype))
    res = out[0] if arr.ndim == 3 else np.stack(out, axis=-1)
    vol = Volume(
        res,
        spacing=fixed.spacing,
        origin=fixed.origin,
        direction=fixed.direction,
        modality=moving.modality if res.ndim == 4 else "unknown",
        units=moving.units if res.ndim == 4 else "raw",
        metadata={"resampled_from": dict(moving.metadata).get("file", "volume")},
    )
    return vol, inside


def _border_median(a: np.ndarray) -> float:
    return float(np.median(np.concatenate([
        a[0].ravel(), a[-1].ravel(), a[:, 0].ravel(), a[:, -1].ravel(), a[:, :, 0].ravel(),
        a[:, :, -1].ravel()])))
