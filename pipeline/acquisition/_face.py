"""The face sector of a range image and its triangulation with the (u, v) parametrisation.

DESIGN.md: u = R_bar * theta (arc length at the mean radius of the face
sector, mm), v = z (mm). Here ``theta`` is measured from the detected face
direction (the nose ray), so the sector is centred on u = 0 and never
straddles the theta wrap-around, whatever the head's yaw in the scanner; the
world angle of the face direction is kept (``theta_face``).
"""

from __future__ import annotations

import dataclasses
import warnings as _warnings

import numpy as np

from ..errors import GeometryError, InputError
from ..model import Surface
from ._rangescan import RangeImage

__all__ = ["FaceGrid", "face_grid", "grid_mesh", "remove_straps"]


@dataclasses.dataclass
class FaceGrid:
    """The face sector of a range image, on its regular (slice, ray) grid.

    Attributes
    ----------
    range_mm : (Z, T) float ndarray
        Repaired ranges, mm.
    theta : (T,) float ndarray
        Ray angle relative to the face direction, rad, ascending (0 = nose ray,
        positive towards the patient's left).
    z : (Z,) float ndarray
        Slice positions, mm, ascending.
    status : (Z, T) uint8 ndarray
        :attr:`RangeImage.status` of each sample.
    axis : (2,) float ndarray
        Cylinder axis (cx, cy), mm.
    theta_face : float
        World angle of the face direction, rad (0 = -y).
    mean_radius : float
        R_bar of the parametrisation, mm.
    frame : (4, 4) ndarray, optional
        Scan frame -> world, when the head was scanned upright in its own
        frame (a tilted head): ``z``, ``axis`` and ``theta`` are of that frame,
        and :meth:`points`, :meth:`point_at`, :meth:`at` give world points.
    """

    range_mm: np.ndarray
    theta: np.ndarray
    z: np.ndarray
    status: np.ndarray
    axis: np.ndarray
    theta_face: float
    mean_radius: float
    frame: np.ndarray | None = None

    @property
    def shape(self) -> tuple[int, int]:
        return tuple(self.range_mm.shape)  # type: ignore[return-value]

    def world_theta(self) -> np.ndarray:
        return self.theta + self.theta_face

    def world(self, pts) -> np.ndarray:
        """Points of the scan's frame (``(..., 3)``, mm) in world coordinates: the same
        unless the head was scanned upright in its own frame (``frame``, 4 x 4 head ->
        world)."""
        p = np.asarray(pts, float)
        if self.frame is None:
            return p
        return p @ self.frame[:3, :3].T + self.frame[:3, 3]

    def local(self, pts) -> np.ndarray:
        """World points (``(..., 3)``, mm) in the scan's frame (inverse of :meth:`world`)."""
        p = np.asarray(pts, float)
        if self.frame is None:
            return p
        return (p - self.frame[:3, 3]) @ self.frame[:3, :3]

    def at(self, r, theta, z) -> np.ndarray:
        """World point(s) at range ``r`` (mm), relative angle ``theta`` (rad) and scan
        height ``z`` (mm)."""
        th = np.asarray(theta, float) + self.theta_face
        r = np.asarray(r, float)
        p = np.stack(np.broadcast_arrays(self.axis[0] + r * np.sin(th),
                                         self.axis[1] - r * np.cos(th),
                                         np.asarray(z, float)), axis=-1)
        return self.world(p)

    def points(self) -> np.ndarray:
        """(Z, T, 3) skin points in world mm."""
        th = self.world_theta()
        x = self.axis[0] + self.range_mm * np.sin(th)[None, :]
        y = self.axis[1] - self.range_mm * np.cos(th)[None, :]
        z = np.broadcast_to(self.z[:, None], self.range_mm.shape)
        return self.world(np.stack([x, y, z], axis=-1))

    def point_at(self, z: float, theta: float) -> np.ndarray:
        """(3,) skin point at slice position ``z`` (mm) and relative angle ``theta`` (rad),
        bilinear in the range image."""
        kz = np.interp(z, self.z, np.arange(len(self.z)))
        jt = np.interp(theta, self.theta, np.arange(len(self.theta)))
        k0, j0 = int(np.floor(kz)), int(np.floor(jt))
        k1, j1 = min(k0 + 1, len(self.z) - 1), min(j0 + 1, len(self.theta) - 1)
        fk, fj = kz - k0, jt - j0
        r = self.range_mm
        rr = (1 - fk) * ((1 - fj) * r[k0, j0] + fj * r[k0, j1]) + fk * (
            (1 - fj) * r[k1, j0] + fj * r[k1, j1]
        )
        return self.at(rr, theta, z)

    def uv(self) -> np.ndarray:
        """(Z, T, 2) parameter coordinates: u = R_bar * theta, v = z (mm)."""
        u = np.broadcast_to(self.mean_radius * self.theta[None, :], self.range_mm.shape)
        v = np.broadcast_to(self.z[:, None], self.range_mm.shape)
        return np.stack([u, v], axis=-1)


def face_grid(
    rimg: RangeImage,
    theta_face: float,
    *,
    half_width_deg: float = 90.0,
    z_range: tuple[float, float] | None = None,
    cap_fraction: float = 0.75,
    max_hole_fraction: float = 0.2,
    max_cut_fraction: float = 0.05,
    warn: list | None = None,
) -> FaceGrid:
    """Cut the face sector out of a repaired range image.

    Parameters
    ----------
    rimg : RangeImage
        Repaired (finite) range image.
    theta_face : float
        World angle of the face direction (:func:`find_face_direction`), rad.
    half_width_deg : float
        Half opening of the sector about the face direction (90: ear to ear in front).
    z_range : (2,) float, optional
        (z_min, z_max) in mm. Default: every slice with a head, minus the skull
        cap (slices whose median sector range is below ``cap_fraction`` of
        the largest, above the widest slice), where horizontal rays graze the
        surface.
    max_hole_fraction : float
        Largest accepted fraction of repaired (not measured) samples in the
        sector; more raises :class:`GeometryError` (e.g. the head is cut by
        the field of view).
    max_cut_fraction : float
        Largest accepted fraction of rays that leave the field of view inside
        tissue; more raises :class:`GeometryError`.
    warn : list, optional
        Warnings are appended here (and issued as ``UserWarning`` when None).

    Returns
    -------
    FaceGrid
    """
    if not 10 <= half_width_deg <= 170:
        raise InputError(f"half_width_deg must be in [10, 170]; got {half_width_deg!r}")
    if not np.isfinite(rimg.range_mm).all():
        raise InputError("range image has holes: call repair_range first")
    rel = np.angle(np.exp(1j * (rimg.theta - theta_face)))
    order = np.argsort(rel)
    rel = rel[order]
    sel = np.abs(rel) <= np.radians(half_width_deg) + 1e-9
    cols = order[sel]
    rel = rel[sel]
    r = rimg.range_mm[:, cols]
    st = rimg.status[:, cols]
    has_head = (st == 0).mean(axis=1) >= 0.5
    if not has_head.any():
        raise GeometryError("no slice has skin along at least half of the face-sector rays")
    if z_range is None:
        ks = np.nonzero(has_head)[0]
        k_lo, k_hi = int(ks.min()), int(ks.max())
        med = np.median(r, axis=1)
        k_wide = int(np.argmax(np.where(has_head, med, -np.inf)))
        k_top = k_hi
        for k in range(k_wide, k_hi + 1):
            if med[k] < cap_fraction * med[k_wide]:
                k_top = k - 1
                break
        rows = np.arange(k_lo, k_top + 1)
    else:
        z0, z1 = (float(v) for v in z_range)
        rows = np.nonzero((rimg.z >= z0) & (rimg.z <= z1))[0]
    if len(rows) < 3:
        raise GeometryError(f"face sector has only {len(rows)} slices; need at least 3")
    r, st = r[rows], st[rows]
    bad = float((st != 0).mean())
    if bad > max_hole_fraction:
        raise GeometryError(
            f"no skin found along {100 * bad:.0f}% of the face-sector rays (limit "
            f"{100 * max_hole_fraction:.0f}%): the head may be cut by the field of view or the "
            "intensity levels do not match the data"
        )
    cut = int((st == 3).sum())
    if cut > max_cut_fraction * st.size:
        raise GeometryError(
            f"the head is cut by the field of view: {cut} of {st.size} face-sector rays "
            "leave the volume inside tissue"
        )
    if cut:
        msg = (f"{cut} face-sector rays left the field of view inside tissue "
               "(filled by interpolation)")
        if warn is None:
            _warnings.warn(msg, stacklevel=2)
        else:
            warn.append(msg)
    mean_r = float(r.mean())
    return FaceGrid(r.copy(), rel.copy(), rimg.z[rows].copy(), st.copy(), rimg.axis.copy(),
                    float(theta_face), mean_r)


def remove_straps(
    grid: FaceGrid, *, width_mm: float = 8.0, height_mm: float = 0.25, min_length_mm: float = 25.0,
    max_thickness_mm: float = 5.0, midline_mm: float = 25.0, edge_deg: float = 15.0,
) -> tuple[FaceGrid, int]:
    """Take straps, wires and tubes lying on the skin off the face surface.

    A strap or a cable taped along the face is a thin ridge on the skin: it
    stands above a grey opening of each slice's range profile (a disc of
    ``width_mm`` arc length, wider than the strap) by more than ``height_mm``,
    over a run at least ``min_length_mm`` long in z and at most
    ``max_thickness_mm`` thick on average. Nothing on a face is like that
    lateral of the nose: the nasal dorsum (within ``midline_mm`` of the
    midline) and the ears (within ``edge_deg`` of the sector's edges) are
    kept. The ridge and one sample either side are bridged over (linear
    interpolation along the slice's profile between the skin either side) and
    take status 2 (replaced).

    Returns
    -------
    grid : FaceGrid
        A new grid (the input is not modified).
    n_removed : int
        Samples replaced.
    """
    from scipy import ndimage

    r = grid.range_mm
    dth = float(np.median(np.diff(grid.theta)))
    dz = float(np.median(np.diff(grid.z))) if len(grid.z) > 1 else 1.0
    arc = grid.mean_radius * dth
    w = max(3, int(round(width_mm / arc)) | 1)
    op = ndimage.grey_opening(r, size=(1, w))
    ridge = (r - op) > height_mm
    lab, n = ndimage.label(ridge)
    lateral = np.abs(grid.mean_radius * grid.theta)
    edge = np.abs(grid.theta) > np.radians(90.0 - edge_deg) if grid.theta.size else None
    take = np.zeros(r.shape, bool)
    for i, sl in enumerate(ndimage.find_objects(lab), start=1):
        if sl is None:
            continue
        m = lab[sl] == i
        rows = np.nonzero(m.any(axis=1))[0]
        length = (rows.max() - rows.min()) * dz
        thick = float(m.sum()) / len(rows) * arc
        cols = np.arange(sl[1].start, sl[1].stop)[m.any(axis=0)]
        if (length >= min_length_mm and thick <= max_thickness_mm
                and lateral[cols].min() > midline_mm and not np.all(edge[cols])):
            take[sl] |= m
    if not take.any():
        return grid, 0
    take = ndimage.binary_dilation(take, structure=np.ones((1, 3), bool))
    # bridge each slice's profile over the ridge, linearly from the skin either side
    r2 = r.copy()
    cols = np.arange(r.shape[1])
    for k in np.nonzero(take.any(axis=1))[0]:
        ok = ~take[k]
        if ok.sum() >= 2:
            r2[k, ~ok] = np.interp(cols[~ok], cols[ok], r[k, ok])
    st = np.where(take & (grid.status == 0), np.uint8(2), grid.status)
    return dataclasses.replace(grid, range_mm=r2, status=st), int(take.sum())


def grid_mesh(grid: FaceGrid) -> Surface:
    """Full-resolution triangulation of the face grid, two triangles per cell.

    Triangles are counter-clockwise in (u, v) (u right, v up), which is an
    outward normal in 3-D. Point data: ``u``, ``v``, ``uv``, ``theta`` (rad,
    relative to the face direction), ``range_mm``, ``repaired`` (status code,
    0 = measured), ``grid_index`` (k * T + j).
    """
    nz, nt = grid.shape
    idx = np.arange(nz * nt).reshape(nz, nt)
    a, b = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel()
    c, d = idx[1:, 1:].ravel(), idx[1:, :-1].ravel()
    tris = np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])
    uv = grid.uv().reshape(-1, 2)
    pts = grid.points().reshape(-1, 3)
    pd = {
        "u": uv[:, 0].copy(),
        "v": uv[:, 1].copy(),
        "uv": uv.copy(),
        "theta": np.broadcast_to(grid.theta[None, :], grid.shape).ravel().copy(),
        "range_mm": grid.range_mm.ravel().copy(),
        "repaired": grid.status.ravel().astype(np.uint8),
        "grid_index": idx.ravel().astype(np.int64),
    }
    fd = {
        "parametrisation": {
            "u": "mean_radius_mm * theta (theta in rad from the face direction, + = patient left)",
            "v": "world z, mm",
            "mean_radius_mm": grid.mean_radius,
            "axis_xy_mm": grid.axis.tolist(),
            "theta_face_deg": float(np.degrees(grid.theta_face)),
        }
    }
    if grid.frame is not None:  # a tilted head, scanned upright in its own frame
        fd["parametrisation"]["v"] = "z of the head frame, mm"
        fd["parametrisation"]["head_frame_to_world"] = grid.frame.tolist()
    return Surface(pts, tris, point_data=pd, field_data=fd, name="face")
