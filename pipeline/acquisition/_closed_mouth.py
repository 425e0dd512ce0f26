"""Mouth corners of closed lips, from the air of the labial vestibule in the CT.

Closed lips leave no fissure a range image at CT resolution can follow: on
vhf_head the lip line is a groove 0.6 mm deep in the midline (below the
mean of the range 3 mm above and below) that fades out within 10 mm of it,
while the mouth corners lie 18-26 mm out; nothing on the skin marks them
(measured against the hand-placed corners: the groove's ends, even at 2 %
of its depth, are 6-9 mm off, the end of the lower lip's bulge 15 mm, the
most concave point of the range image beside the mouth 16-20 mm). Behind
the lips, between them and the teeth, the labial vestibule often holds
air, and its lateral ends lie behind the mouth corners, where the cheeks
close it. The detector here

1. samples the CT behind the face, along each ray of the range image from
   3 mm outside the skin to ``max_depth_mm`` inside, in the slices around
   the stomion candidates;
2. takes the air there (below the level half way between the air outside
   the face and the tissue under it, so any scanner's units will do) and,
   of its connected parts at least ``min_width_mm`` wide that cross the
   midline within ``max_mid_depth_mm`` of the skin, the one nearest the
   skin: the vestibule (the oral cavity proper lies further back, behind
   the teeth);
3. gives each mouth corner at the height of the lip line (the faint groove
   between the lips, weighted by its depth from the midline out to the
   air's end; the stomion's height where there is none), on the skin
   straight in front (along the face direction) of the lateral end of that
   air within ``band_mm`` of that height, the end found to a fraction of a
   ray by interpolating the intensity to the air level.

This is how the hand-placed reference of vhf_head was read (the corners on
the skin in front of the lateral ends of the vestibule's air). It needs air
in the vestibule: a vestibule collapsed onto the teeth, or a CT too coarse
to show a 2-3 mm layer of air (3 mm voxels), leaves the corners missing,
with the reason.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from scipy import ndimage

from ..io import Volume
from ._face import FaceGrid

__all__ = ["Vestibule", "closed_mouth_corners", "vestibule_air"]


@dataclasses.dataclass
class Vestibule:
    """The air behind closed lips, on the sampling grid of :func:`vestibule_air`.

    Attributes
    ----------
    mask : (K, J, D) bool ndarray
        The vestibule's samples: slices ``k`` (grid rows ``rows``), rays
        ``j`` (grid columns ``cols``), depths ``depth_mm`` under the skin.
    values : (K, J, D) float ndarray
        The CT sampled there (NaN outside the volume).
    level : float
        Air is below this value.
    rows, cols : (K,), (J,) int ndarrays
        Rows (slices) and columns (rays) of the face grid sampled.
    depth_mm : (D,) float ndarray
        Depth under the skin of each sample along its ray, mm (negative: outside).
    lateral_mm : (K, J, D) float ndarray
        Each sample's distance from the face's mid-sagittal plane, mm (+: left).
    z_mid : (2,) float
        Lowest and highest scan height (mm) of the vestibule at the midline.
    """

    mask: np.ndarray
    values: np.ndarray
    level: float
    rows: np.ndarray
    cols: np.ndarray
    depth_mm: np.ndarray
    lateral_mm: np.ndarray
    z_mid: tuple[float, float]


def vestibule_air(
    grid: FaceGrid, ct: Volume, z_lo: float, z_hi: float, *, max_depth_mm: float = 30.0,
    max_mid_depth_mm: float = 25.0, half_width_deg: float = 60.0, midline_mm: float = 3.0,
    min_width_mm: float = 10.0,
) -> tuple[Vestibule | None, str | None]:
    """Find the air of the labial vestibule behind the lips (module docstring, steps 1-2).

    Parameters
    ----------
    grid : FaceGrid
        The face sector (its frame gives the rays' world positions).
    ct : Volume
        Scalar volume of the same head (world mm) in which air is darker than
        tissue: the CT, in HU or scanner units.
    z_lo, z_hi : float
        Scan heights (mm, the grid's frame) between which to look.
    max_depth_mm : float
        How deep under the skin each ray is sampled.
    max_mid_depth_mm : float
        The vestibule must cross the midline at most this deep under the skin.
    half_width_deg : float
        Rays within this angle of the face direction are sampled.
    midline_mm : float
        Half width (arc length) of the band of rays that is the midline.
    min_width_mm : float
        Least width across the face of the vestibule's air (narrower air is a
        bubble in the lips).

    Returns
    -------
    vestibule : Vestibule or None
    reason : str or None
        Why no vestibule was found, as a clause about the lips ("the CT shows no air
        behind them ...").
    """
    r, th, z = grid.range_mm, grid.theta, grid.z
    rows = np.nonzero((z >= z_lo) & (z <= z_hi))[0]
    cols = np.nonzero(np.abs(th) <= np.radians(half_width_deg))[0]
    if len(rows) < 2 or len(cols) < 3:
        return None, "the face grid has too few slices or rays there"
    step = min(0.5, 0.5 * float(min(ct.spacing)))
    depth = np.arange(-3.0, max_depth_mm + step / 2, step)
    rad = r[np.ix_(rows, cols)][:, :, None] - depth[None, None, :]
    pts = grid.at(rad, th[cols][None, :, None], z[rows][:, None, None])
    ijk = ct.world_to_index(pts.reshape(-1, 3))
    arr = np.asarray(ct.array)
    # the CT in the box of the samples only (a 512 x 512 slice is mostly elsewhere)
    lo = np.clip(np.floor(ijk.min(axis=0)).astype(int) - 1, 0, None)
    hi = np.minimum(np.ceil(ijk.max(axis=0)).astype(int) + 2, np.array(arr.shape[::-1]))
    if np.any(hi - lo < 2):
        return None, "the CT does not cover them"
    sub = np.asarray(arr[lo[2]:hi[2], lo[1]:hi[1], lo[0]:hi[0]], np.float32)
    vals = ndimage.map_coordinates(sub, (ijk - lo)[:, ::-1].T, order=1, mode="constant",
                                   cval=np.nan).reshape(rad.shape)
    outside = vals[:, :, depth <= -2.0]
    inside = vals[:, :, depth >= 1.5]
    if not (np.isfinite(outside).any() and np.isfinite(inside).any()):
        return None, "the CT does not cover them"
    bg, tissue = float(np.nanmedian(outside)), float(np.nanmedian(inside))
    if not tissue > bg:
        return None, "the CT shows no contrast between them and the air in front of them"
    level = 0.5 * (bg + tissue)
    # inside the skin by a voxel at least: its partial-volume rim is no air of the mouth
    air = (vals < level) & (depth >= max(1.0, float(max(ct.spacing[:2]))))[None, None, :]
    lab, n = ndimage.label(air)
    mid = (np.abs(grid.mean_radius * th[cols]) <= midline_mm)[None, :, None] & (
        depth <= max_mid_depth_mm)[None, None, :]
    lateral = rad * np.sin(th[cols])[None, :, None]
    best = None
    for c in np.unique(lab[mid & air]):
        m = lab == c
        if np.ptp(lateral[m]) < min_width_mm:  # a bubble, not the vestibule
            continue
        ks, _, ds = np.nonzero(m & mid)
        key = (float(depth[ds].min()), -int(m.sum()))  # nearest the skin, then the largest
        if best is None or key < best[0]:
            best = (key, m, ks)
    if best is None:
        return None, ("the CT shows no air behind them (none in the labial vestibule, at "
                      "least none this CT's resolution shows)")
    _, m, ks = best
    zm = z[rows][ks]
    return Vestibule(m, vals, level, rows, cols, depth, lateral,
                     (float(zm.min()), float(zm.max()))), None


def _lip_line_height(grid: FaceGrid, k_st: int, cols: np.ndarray, *, half_mm: float = 3.0,
                     scale_mm: float = 3.0) -> float:
    """Height (mm) of the lip line over the columns ``cols``: in each, the deepest point of
    the groove between the lips (range below the mean of the range ``scale_mm`` above and
    below) within ``half_mm`` of the stomion's slice, averaged weighted by that depth; the
    stomion's height when no column shows a groove."""
    r, z = grid.range_mm, grid.z
    dz = float(np.median(np.diff(z)))
    h = max(1, int(round(scale_mm / dz)))
    w = max(1, int(round(half_mm / dz)))
    ks = np.arange(max(h, k_st - w), min(len(z) - h, k_st + w + 1))
    if len(ks) == 0:
        return float(z[k_st])
    g = 0.5 * (r[ks - h][:, cols] + r[ks + h][:, cols]) - r[ks][:, cols]  # (K, C)
    i = np.argmax(g, axis=0)
    depth = np.clip(g[i, np.arange(len(cols))], 0.0, None)
    if depth.sum() <= 1e-6:
        return float(z[k_st])
    return float(np.sum(depth * z[ks[i]]) / depth.sum())


def closed_mouth_corners(
    grid: FaceGrid, vest: Vestibule, k_st: int, *, band_mm: float = 1.5,
) -> tuple[dict[str, list[float]], list[str]]:
    """Cheilion_l and cheilion_r of closed lips (module docstring, step 3).

    Parameters
    ----------
    grid : FaceGrid
    vest : Vestibule
        From :func:`vestibule_air`.
    k_st : int
        Row of the stomion in the grid.
    band_mm : float
        Half height of the band about the lip line in which the air's lateral
        end is taken (at least one slice).

    Returns
    -------
    corners : dict name -> [x, y, z]
        World mm, on the skin.
    reasons : list of str
        For each corner not found, why.
    """
    th, z = grid.theta, grid.z
    j0 = int(np.argmin(np.abs(th)))
    dz = float(np.median(np.diff(z)))
    zr = z[vest.rows]
    out: dict[str, list[float]] = {}
    why: list[str] = []
    for name, sgn in (("cheilion_l", 1), ("cheilion_r", -1)):
        ks, js, ds = np.nonzero(vest.mask)
        if (js == (len(vest.cols) - 1 if sgn > 0 else 0)).any():
            why.append(f"landmark {name} not found: the air behind the closed lips runs on into "
                       "the cheek (no lateral end within 60 degrees of the face direction)")
            continue
        far = vest.cols[js[np.argmax(sgn * vest.lateral_mm[ks, js, ds])]]
        side = np.arange(min(j0, far), max(j0, far) + 1)
        z_c = _lip_line_height(grid, k_st, side)
        band = np.abs(zr[ks] - z_c) <= max(band_mm, 0.5 * dz)
        if not band.any():  # the air lies wholly above or below the lip line: its nearest slice
            band = ks == ks[np.argmin(np.abs(zr[ks] - z_c))]
        ks, js, ds = ks[band], js[band], ds[band]
        # the end to a fraction of a ray: the intensity interpolated to the air level between
        # each outermost air sample and the sample beyond it on the next ray out
        jn = js + sgn
        edge = ~vest.mask[ks, jn, ds]
        ks, js, ds, jn = ks[edge], js[edge], ds[edge], jn[edge]
        v0, v1 = vest.values[ks, js, ds], vest.values[ks, jn, ds]
        f = np.where(np.isfinite(v1), (vest.level - v0) / np.maximum(v1 - v0, 1e-6), 0.0)
        f = np.clip(f, 0.0, 1.0)
        q = vest.lateral_mm[ks, js, ds] + f * (vest.lateral_mm[ks, jn, ds]
                                               - vest.lateral_mm[ks, js, ds])
        q_end = float(q[np.argmax(sgn * q)])
        p = _skin_in_front(grid, q_end, z_c, sgn)
        if p is None:
            why.append(f"landmark {name} not found: no skin in front of the end of the air behind "
                       "the closed lips")
            continue
        out[name] = [float(c) for c in p]
    return out, why


def _skin_in_front(grid: FaceGrid, lateral: float, z_c: float, sgn: int) -> np.ndarray | None:
    """The skin point at scan height ``z_c`` whose distance from the face's mid-sagittal
    plane is ``lateral`` (mm), on the side ``sgn`` (+1 left): straight in front, along the
    face direction, of any point at that lateral distance."""
    r, th, z = grid.range_mm, grid.theta, grid.z
    kz = float(np.interp(z_c, z, np.arange(len(z))))
    k0 = int(np.floor(kz))
    k1 = min(k0 + 1, len(z) - 1)
    rr = (1 - (kz - k0)) * r[k0] + (kz - k0) * r[k1]
    j0 = int(np.argmin(np.abs(th)))
    js = np.arange(j0, len(th)) if sgn > 0 else np.arange(j0, -1, -1)
    lat = sgn * rr[js] * np.sin(th[js])
    # out to where the face turns away (the lateral distance stops growing)
    stop = int(np.argmax(lat)) + 1
    lat, js = lat[:stop], js[:stop]
    if len(js) < 2 or not lat[0] <= sgn * lateral <= lat[-1]:
        return None
    keep = np.concatenate([[True], np.diff(np.maximum.accumulate(lat)) > 0])
    t = float(np.interp(sgn * lateral, lat[keep], th[js][keep]))
    return grid.point_at(z_c, t)
