"""Soft-tissue landmarks from the range image and its midline profile.

The midline profile p(z) is the range along the face direction (theta = 0).
Walking down from the nose tip, a face profile alternates between
prominences and concavities in a fixed anatomical order (Farkas'
anthropometric landmarks):

    glabella (max) > nasion (min) > pronasale (max) > subnasale (min) >
    labrale superius (max) > stomion (min) > labrale inferius (max) >
    (mentolabial sulcus, min) > pogonion (max) > menton (the chin's lower end)

The nose tip is found first as the strongest protrusion of the midline over
the cheeks (robust against a chin or a forehead that lies further from the
axis); the others are the next extrema of p(z) above and below it. Menton,
the lowest point of the soft-tissue chin, is seen by horizontal rays only
from the front: it is the bottom of the circle fitted to the chin contour
from pogonion down to the last slice above the step to the neck. The mouth
corners (cheilion) are the lateral ends of the lip fissure at the stomion
level, where its depth, extrapolated along its steepest decline, reaches
zero. The eye corners (endo- and exocanthion) are the medial and lateral
ends of the palpebral fissures, found the same way on the depth of the
range image below its vertical closing (the lid surface bridged over the
opening) when the eyes are open; closed lids leave no groove a range image
at CT resolution can see, and the canthi are then reported missing. Any
landmark can be given or overridden by a landmark file.
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage

from ..io import Volume
from ._closed_mouth import closed_mouth_corners, vestibule_air
from ._face import FaceGrid

__all__ = ["LANDMARK_NAMES", "detect_landmarks"]

LANDMARK_NAMES = (
    "glabella", "nasion", "pronasale", "subnasale", "labrale_superius", "stomion",
    "labrale_inferius", "pogonion", "menton", "cheilion_l", "cheilion_r",
    "endocanthion_l", "endocanthion_r", "exocanthion_l", "exocanthion_r",
)


def _extrema(p: np.ndarray, kind: str, prominence: float) -> list[int]:
    """Indices of local maxima (kind='max') or minima of p with at least ``prominence`` mm
    relief against the nearest opposite extremum on either side."""
    s = p if kind == "max" else -p
    n = len(s)
    out = []
    for i in range(1, n - 1):
        if not (s[i] >= s[i - 1] and s[i] > s[i + 1]):
            continue
        # relief: drop to the lowest value before s rises above s[i] again, each side
        lo_l = s[i]
        for j in range(i - 1, -1, -1):
            if s[j] > s[i]:
                break
            lo_l = min(lo_l, s[j])
        lo_r = s[i]
        for j in range(i + 1, n):
            if s[j] > s[i]:
                break
            lo_r = min(lo_r, s[j])
        if s[i] - max(lo_l, lo_r) >= prominence or (
            min(s[i] - lo_l, s[i] - lo_r) >= prominence * 0.5
            and max(s[i] - lo_l, s[i] - lo_r) >= prominence
        ):
            out.append(i)
    return out


def _refine(p: np.ndarray, i: int) -> float:
    """Sub-sample position of an extremum by a parabola through three samples."""
    if 0 < i < len(p) - 1:
        den = p[i - 1] - 2 * p[i] + p[i + 1]
        if abs(den) > 1e-12:
            return float(i + np.clip(0.5 * (p[i - 1] - p[i + 1]) / den, -0.5, 0.5))
    return float(i)


def _fit_circle(a: np.ndarray, b: np.ndarray) -> tuple[float, float, float] | None:
    """Least-squares circle through points (a, b): algebraic fit of
    a^2 + b^2 + D a + E b + F = 0 (Kasa 1976); returns (a_c, b_c, radius) or None."""
    m = np.stack([a, b, np.ones_like(a)], axis=1)
    if len(a) < 3 or np.linalg.matrix_rank(m) < 3:
        return None
    (d, e, f), *_ = np.linalg.lstsq(m, -(a * a + b * b), rcond=None)
    ac, bc = -0.5 * d, -0.5 * e
    r2 = ac * ac + bc * bc - f
    return (float(ac), float(bc), float(np.sqrt(r2))) if r2 > 0 else None


def _menton(mid: np.ndarray, z: np.ndarray, k_pg: int, dz: float) -> tuple[float, float] | None:
    """Soft-tissue menton, the lowest point of the chin contour in the midline: (z, range).

    Horizontal rays graze the underside of the chin, so the range image sees its front
    only down to the last slice above the steepest fall of the profile (the step from
    the chin to the neck); the lowest point of the contour lies between that slice and
    the next, up to a few mm behind the last front point when the underside is flat.
    The contour from pogonion (vertical tangent) down to the last chin slice is close to
    a quarter circle, so menton is taken as the bottom (horizontal tangent) of the
    circle fitted to it, kept within the bracket of those two slices; with fewer than
    three contour points, or a fit outside that bracket, the last chin slice itself.
    A chin tucked onto the neck has no step but a crease (the profile's deepest
    point within 25 mm below pogonion, with the neck at least 1.5 mm further out
    within 12 mm below it): menton is then the crease.
    """
    lo = max(0, k_pg - int(round(35.0 / dz)))
    if k_pg - lo < 2:
        return None
    # a chin tucked onto the neck (a head bent forward, a supine cadaver) ends in a fold:
    # the profile recedes below pogonion to a crease and comes forward again over the
    # neck; the chin's lowest point is the crease itself
    lo25 = max(0, k_pg - int(round(25.0 / dz)))
    seg = mid[lo25 : k_pg + 1]
    if seg.size >= 5:
        i_f = lo25 + int(np.argmin(seg))
        below = mid[max(0, i_f - int(round(12.0 / dz))) : i_f]
        if lo25 < i_f < k_pg and below.size and below.max() - mid[i_f] >= 1.5:
            return float(z[i_f]), float(mid[i_f])
    drop = np.diff(mid[lo : k_pg + 1])  # mid[k+1] - mid[k] > 0 where the range falls going down
    k_next = lo + int(np.argmax(drop))  # first slice below the chin
    k_last = k_next + 1
    fallback = (float(z[k_last]), float(mid[k_last]))
    ks = np.arange(k_last, k_pg + 1)
    fit = _fit_circle(mid[ks], z[ks])
    if fit is None:
        return fallback
    rc, zc, rad = fit
    z_me = zc - rad
    # a bottom behind the neck, in front of the last chin point, or outside the slice
    # bracket (with a margin of half a slice) means the arc model does not hold here
    if not (mid[k_next] <= rc <= mid[k_last] and z[k_next] - 0.5 * dz <= z_me <= z[k_last]):
        return fallback
    return float(max(z_me, z[k_next])), float(rc)


def _fissure_depth(r: np.ndarray, k_st: int, dz: float) -> np.ndarray | None:
    """Depth (mm) of the lip fissure in each column of the range image ``r``: the groove
    below the mean of the range 3 mm above and below, deepest within 2 mm of the stomion's
    row ``k_st`` (so that a lip line a little off the horizontal, a head scanned a degree
    rolled, is followed to its ends), smoothed over three columns; None when the stomion
    lies within 3 mm of the grid's top or bottom."""
    h = max(1, int(round(3.0 / dz)))
    if not h <= k_st < r.shape[0] - h:
        return None
    w = int(round(2.0 / dz))
    ks = range(max(h, k_st - w), min(r.shape[0] - h, k_st + w + 1))
    groove = np.max([0.5 * (r[k - h] + r[k + h]) - r[k] for k in ks], axis=0)
    return ndimage.uniform_filter1d(groove, 3)


def detect_landmarks(
    grid: FaceGrid, *, prominence_mm: float = 0.8, fissure_depth_mm: float = 2.5,
    lip_fissure_mm: float = 2.0, ct: Volume | None = None,
    warn: list | None = None, certainty: dict | None = None,
) -> dict[str, list[float]]:
    """Detect facial landmarks on a face grid.

    Parameters
    ----------
    grid : FaceGrid
        The face sector.
    prominence_mm : float
        Least relief of a profile extremum to count (noise suppression).
    fissure_depth_mm : float
        Least depth of an open palpebral fissure below the lids (see
        :func:`_eye_corners`); shallower grooves (closed eyes) give no canthi.
    lip_fissure_mm : float
        Least depth (mm) of the lip fissure at the stomion (:func:`_fissure_depth`)
        for the lips to count as open, their corners being the fissure's ends;
        shallower, the lips are closed and their corners come from the air
        behind them in ``ct`` (:mod:`._closed_mouth`). Open mouths measure
        4-12 mm (the phantom, headsq), vhf_head's closed lips 0.6 mm.
    ct : Volume, optional
        The scalar volume the face was scanned from (or registered onto) in
        which air is darker than tissue, world mm: the CT. Without it closed
        lips give no mouth corners (a warning says why).
    warn : list, optional
        Names of landmarks that could not be found, or were found implausible
        (see :func:`_check_plausible`) and dropped, are reported here.
    certainty : dict, optional
        Receives name -> "high" or "low: <why>" for every landmark returned.

    Returns
    -------
    dict name -> [x, y, z]
        World positions (mm) on the skin surface of the landmarks found
        (names from :data:`LANDMARK_NAMES`).
    """
    warn = [] if warn is None else warn
    certainty = {} if certainty is None else certainty
    r = grid.range_mm
    th = grid.theta
    z = grid.z
    dz = float(np.median(np.diff(z)))
    j0 = int(np.argmin(np.abs(th)))
    mid = r[:, max(j0 - 1, 0) : j0 + 2].mean(axis=1)
    p = ndimage.gaussian_filter1d(mid, max(0.5, 1.0 / dz), mode="nearest")

    def at(i: float, theta: float = 0.0) -> list[float]:
        zz = float(np.interp(i, np.arange(len(z)), z))
        return [float(v) for v in grid.point_at(zz, theta)]

    out: dict[str, list[float]] = {}
    # nose tip: the strongest protrusion of the midline over the rays 25 mm to either side
    # that has a subnasal concavity (a fall of at least 3 mm) within 25 mm below it; this
    # and then a rise (the upper lip): this rejects a chin, which falls to the neck, and a
    # nasal bridge between the orbits, which protrude over their sides too
    d25 = 25.0 / grid.mean_radius
    jl, jr = np.abs(th - d25).argmin(), np.abs(th + d25).argmin()
    sides = ndimage.gaussian_filter1d(0.5 * (r[:, jl] + r[:, jr]), max(0.5, 1.0 / dz),
                                      mode="nearest")
    prot = p - sides
    cands = [i for i in range(1, len(p) - 1)
             if prot[i] >= prot[i - 1] and prot[i] >= prot[i + 1] and i >= 2]

    maxima_all = _extrema(p, "max", prominence_mm)
    n_lo, n_hi = max(1, int(round(10.0 / dz))), max(2, int(round(45.0 / dz)))

    def has_subnasale(i: int) -> bool:
        # the lips: another prominence of the profile 10-45 mm under the candidate (a chin
        # at the bottom of the field of view falls off to the neck and has none)
        return any(i - n_hi <= m <= i - n_lo for m in maxima_all)

    good = [i for i in cands if has_subnasale(i)]
    if not good:
        warn.append("no nose found (no protrusion with lips below it): "
                    "landmarks not detected; give them in a landmark file")
        return {}
    i_prn = max(good, key=lambda i: prot[i])
    # the tip itself: the most prominent profile point near the protrusion peak
    lo, hi = max(0, i_prn - int(round(6.0 / dz))), min(len(p), i_prn + int(round(6.0 / dz)) + 1)
    i_prn = lo + int(np.argmax(p[lo:hi]))
    # a nose tip cut by the scan's field of view is a flat run of edge samples: the
    # tip is the middle of the run, and the true tip lies further out
    cut_mid = grid.status[:, max(j0 - 1, 0) : j0 + 2].max(axis=1) == 3
    cut_run = None
    if cut_mid[i_prn] or cut_mid[max(0, i_prn - 2) : i_prn + 3].any():
        lab, _ = ndimage.label(cut_mid)
        c = lab[max(0, i_prn - 2) : i_prn + 3].max()
        ks = np.nonzero(lab == c)[0]
        cut_run = (int(ks.min()), int(ks.max()))
        i_prn = int(round(0.5 * (ks.min() + ks.max())))
        out["pronasale"] = at(float(0.5 * (ks.min() + ks.max())))
        warn.append(f"landmark pronasale: the nose tip is cut by the scan's field of view "
                    f"(a flat run of {(ks.max() - ks.min() + 1) * dz:.0f} mm in the midline); "
                    "pronasale is the middle of the cut and the true tip lies further anterior")
    else:
        out["pronasale"] = at(_refine(p, i_prn))
    maxima = _extrema(p, "max", prominence_mm)
    minima = _extrema(p, "min", prominence_mm)

    def below(cands, i):
        c = [m for m in cands if m < i]
        return max(c) if c else None

    def above(cands, i):
        c = [m for m in cands if m > i]
        return min(c) if c else None

    found_idx = {"pronasale": i_prn}
    # the mouth first: the deepest groove of the profile 12-45 mm below the nose tip is the
    # stomion (its depth: below the lower of the highest points 10 mm above and below it)
    h10 = max(1, int(round(10.0 / dz)))
    cand_st = [m for m in minima if i_prn - n_hi <= m <= i_prn - max(1, int(round(12.0 / dz)))]

    def depth(m: int) -> float:
        return min(p[m + 1 : m + h10 + 1].max(initial=p[m]),
                   p[max(0, m - h10) : m].max(initial=p[m])) - p[m]

    vest, vest_why = None, "no CT was given to find the air behind them"
    if cand_st:
        k_st = max(cand_st, key=depth)
        fis = _fissure_depth(r, k_st, dz)
        if fis is not None and fis[j0] < lip_fissure_mm:
            # closed lips: the air of the labial vestibule lies behind the lip line, and the
            # stomion is the groove in front of it (the deepest may be the mentolabial sulcus)
            k_near = None
            if ct is not None:
                zc = [float(z[m]) for m in cand_st]
                vest, vest_why = vestibule_air(grid, ct, min(zc) - 8.0, max(zc) + 6.0)
            if vest is not None:
                lo_v, hi_v = vest.z_mid

                def off(m: int) -> float:
                    return max(lo_v - float(z[m]), float(z[m]) - hi_v, 0.0)

                k_near = min(cand_st, key=off)
                if off(k_near) > 6.0:  # that air is not behind the lips
                    k_near, vest = None, None
                    vest_why = ("the air found behind the face lies more than 6 mm from every "
                                "groove of its profile")
            if k_near is None:
                certainty["stomion"] = (
                    f"low: the lips look closed (a groove {max(fis[j0], 0.0):.1f} mm deep) and "
                    + ("no air behind them" if ct is not None else "without the CT nothing")
                    + " marks it as the lip line: it may be the mentolabial sulcus")
            elif k_near != k_st:
                k_st = k_near
                certainty["stomion"] = ("low: closed lips; the groove in front of the air "
                                        "behind them, not the deepest one")
        found_idx["stomion"] = k_st

        def walk(k: int, step: int, rising: bool) -> int:
            """From k, go while the profile rises (or falls); return the turning point."""
            sgn = 1.0 if rising else -1.0
            while 0 < k + step < len(p) and sgn * (p[k + step] - p[k]) > 1e-3:
                k += step
            return k

        k_ls = walk(k_st, +1, True)  # up from the stomion to the upper lip crest
        if cut_run is not None and k_ls >= cut_run[0]:
            # the walk ran onto the cut nose: the lip crest is the highest point of the
            # profile between the stomion and the cut, the subnasale the cut's foot
            seg = p[k_st : cut_run[0]]
            k_ls = k_st + int(np.argmax(seg)) if seg.size else k_st
            if k_st < k_ls < cut_run[0]:
                found_idx["labrale_superius"] = k_ls
                seg = p[k_ls : cut_run[0] + 1]
                chord = np.linspace(seg[0], seg[-1], len(seg))
                k_sn = k_ls + int(np.argmin(seg - chord))
                found_idx["subnasale"] = k_sn if k_ls < k_sn < cut_run[0] else cut_run[0]
        elif k_ls < i_prn:
            found_idx["labrale_superius"] = k_ls
            k_sn = walk(k_ls, +1, False)  # then down into the subnasal corner
            if not k_ls < k_sn < i_prn or p[k_sn] >= p[k_ls]:
                # no dip: the corner is the point deepest under the chord lip -> nose tip
                seg = p[k_ls : i_prn + 1]
                chord = np.linspace(seg[0], seg[-1], len(seg))
                k_sn = k_ls + int(np.argmin(seg - chord))
            if k_ls < k_sn < i_prn:
                found_idx["subnasale"] = k_sn
        k_li = walk(k_st, -1, True)  # down from the stomion to the lower lip crest
        if k_li < k_st:
            found_idx["labrale_inferius"] = k_li
            k_su = below(minima, k_li)
            if k_su is not None:
                k_pg = below(maxima, k_su)
                if k_pg is not None:
                    found_idx["pogonion"] = k_pg
    i = i_prn
    for name, cands in (("nasion", minima), ("glabella", maxima)):
        nxt = above(cands, i)
        if nxt is None and name == "nasion":
            # a head bent forward has no minimum there (the forehead leans out over the
            # nose's root): the root is then the point deepest under the chord from the
            # nose tip to the forehead 60 mm above it, if it lies 20-55 mm above the tip
            hi = min(len(p) - 1, i_prn + int(round(60.0 / dz)))
            if hi - i_prn >= 3:
                seg = p[i_prn : hi + 1]
                chord = np.linspace(seg[0], seg[-1], len(seg))
                k = int(np.argmax(chord - seg))
                if (chord - seg)[k] > prominence_mm and 20.0 <= k * dz <= 55.0:
                    nxt = i_prn + k
                    certainty["nasion"] = "low: no concavity, deepest under the chord"
        if nxt is None:
            break
        found_idx[name] = nxt
        i = nxt
    if "pogonion" not in found_idx and "labrale_inferius" in found_idx:
        # a chin without a marked mentolabial sulcus: the point most prominent over the
        # chord from the lower lip to 35 mm below it
        k_li = found_idx["labrale_inferius"]
        lo = max(0, k_li - int(round(35.0 / dz)))
        if k_li - lo >= 3:
            seg = p[lo : k_li + 1]
            chord = np.linspace(seg[0], seg[-1], len(seg))
            rel = (seg - chord)[:-2]
            if rel.size and rel.max() > prominence_mm:
                found_idx["pogonion"] = lo + int(np.argmax(rel))
    for name, k in found_idx.items():
        if not name.startswith("_") and name != "pronasale":
            out[name] = at(_refine(p, k))

    def lip_contact(k: int, j: int) -> list[float]:
        """Point of the closed-lip surface at slice k, ray j: the rays of a mouth fissure
        run into the slit, so the range is the lower of the two lip crests within 6 mm."""
        h = max(1, int(round(6.0 / dz)))
        up = r[k + 1 : k + h + 1, j]
        dn = r[max(0, k - h) : k, j]
        rr = min(up.max(), dn.max()) if up.size and dn.size else r[k, j]
        rr = max(rr, r[k, j])
        return [float(c) for c in grid.at(rr, th[j], z[k])]

    if "stomion" in found_idx:
        out["stomion"] = lip_contact(found_idx["stomion"], j0)
    if "pogonion" in found_idx:
        me = _menton(mid, z, found_idx["pogonion"], dz)
        if me is not None:
            zz, rr = me
            out["menton"] = [float(c) for c in grid.at(rr, th[j0], zz)]
    # mouth corners: lateral ends of the fissure (a groove in z) at the stomion level
    closed = False
    if "stomion" in found_idx:
        k_st = found_idx["stomion"]
        groove = _fissure_depth(r, k_st, dz)
        if groove is not None and groove[j0] < lip_fissure_mm:
            # closed lips: the corners in front of the ends of the air behind them (looked
            # for with the stomion above: the fissure there was as shallow)
            closed = True
            if vest is None:
                warn.append(f"mouth corners not detected: the lips are closed (the fissure at the "
                            f"stomion is {max(groove[j0], 0.0):.1f} mm deep, an open one "
                            f"{lip_fissure_mm:g} mm or more) and {vest_why}; give them in a "
                            "landmark file")
            else:
                corners, why = closed_mouth_corners(grid, vest, k_st)
                out.update(corners)
                warn.extend(why)
        elif groove is not None:
            thr = 0.1 * max(groove[j0], prominence_mm)  # the fissure ends where it is 10% as deep
            for name, sgn in (("cheilion_l", 1), ("cheilion_r", -1)):
                j = j0
                while (0 < j < len(th) - 1 and groove[j + sgn] >= thr
                       and abs(th[j]) < np.radians(60)):
                    j += sgn
                if j == j0:
                    continue
                # the end of the opening, independent of the threshold and of the blur:
                # where the depth, extrapolated along its steepest decline, reaches zero
                js = np.arange(j0, j + sgn, sgn)
                slope = groove[js[:-1]] - groove[js[1:]]
                i = int(np.argmax(slope))
                val = 0.5 * (groove[js[i]] + groove[js[i + 1]])
                jf = js[i] + sgn * (0.5 + val / max(slope[i], 1e-9))
                jf = float(np.clip(jf, min(j0, j + sgn), max(j0, j + sgn)))
                ja = int(np.clip(np.floor(jf), 0, len(th) - 2))
                f = jf - ja
                out[name] = [float(v) for v in (1 - f) * np.asarray(lip_contact(k_st, ja))
                             + f * np.asarray(lip_contact(k_st, ja + 1))]
    # eye corners: the ends of the open palpebral fissures, above the nose tip
    z_ref = (float(grid.local(out["nasion"])[2]) if "nasion" in out
             else float(np.interp(i_prn, np.arange(len(z)), z)) + 30.0)
    eyes, why = _eye_corners(grid, z_ref, min_depth_mm=fissure_depth_mm)
    out.update(eyes)
    if why:
        warn.append(why)
    _check_plausible(out, grid, warn, certainty)
    if closed:
        for name in ("cheilion_l", "cheilion_r"):
            if name in out:
                certainty[name] = ("low: closed lips; on the skin in front of the lateral end of "
                                   "the air in the labial vestibule")
    if cut_run is not None:
        certainty["pronasale"] = "low: the nose tip is cut by the field of view"
    for name in LANDMARK_NAMES:
        if name not in out:
            warn.append(f"landmark {name} not found automatically")
    for name in out:
        certainty.setdefault(name, "high")
    return {k: out[k] for k in LANDMARK_NAMES if k in out}


#: The midline landmarks from top to bottom: each lies below the one before it.
_PROFILE_ORDER = ("glabella", "nasion", "pronasale", "subnasale", "labrale_superius",
                  "stomion", "labrale_inferius", "pogonion", "menton")


def _check_plausible(out: dict, grid: FaceGrid, warn: list, certainty: dict) -> None:
    """Drop detections that contradict a face's anatomy, with a warning naming each.

    - the profile landmarks must run downwards in the anatomical order;
    - the mouth must be 30-75 mm wide (adult cheilion-cheilion width is about
      45-55 mm, Farkas 1994) with its corners mirrored about the stomion within
      30 % of the width (at least 8 mm): the ends of a short groove, or of air
      behind closed lips that stops short of the corners, are no mouth corners;
    - the nose tip must be the most anterior midline point between the nasion
      and the stomion (within 2 mm).
    """
    prev = None
    for name in _PROFILE_ORDER:
        if name not in out:
            continue
        zn, zp = float(grid.local(out[name])[2]), float(grid.local(out[prev])[2]) if prev else 0
        if prev is not None and zn >= zp:
            warn.append(f"landmark {name} is implausible: it lies at z = {zn:.1f} mm, "
                        f"not below {prev} ({zp:.1f} mm) along the head's axis; not used")
            del out[name]
            continue
        prev = name
    if "cheilion_l" in out and "cheilion_r" in out:
        th = grid.theta_face
        lat_dir = np.array([np.cos(th), np.sin(th), 0.0])  # patient left, across the face
        if grid.frame is not None:
            lat_dir = grid.frame[:3, :3] @ lat_dir
        mid = np.asarray(out.get("stomion", out.get("pronasale", [0, 0, 0])), float)
        lat_l = float(np.dot(np.asarray(out["cheilion_l"]) - mid, lat_dir))
        lat_r = float(np.dot(np.asarray(out["cheilion_r"]) - mid, lat_dir))
        width = lat_l - lat_r
        if not 30.0 <= width <= 75.0 or abs(lat_l + lat_r) > max(8.0, 0.3 * width):
            warn.append(
                f"landmarks cheilion_l, cheilion_r are implausible: mouth {width:.0f} mm wide, "
                f"corners {lat_l:+.0f} / {lat_r:+.0f} mm from the midline (expected 30-75 mm, "
                "mirrored within 30 %); not used: give them in a landmark file")
            del out["cheilion_l"], out["cheilion_r"]
    elif "cheilion_l" in out or "cheilion_r" in out:
        one = "cheilion_l" if "cheilion_l" in out else "cheilion_r"
        warn.append(f"landmark {one} found without its mirror image; not used")
        del out[one]
    if all(k in out for k in ("pronasale", "nasion", "stomion")):
        j0 = int(np.argmin(np.abs(grid.theta)))
        z = grid.z
        z_n, z_s, z_p = (float(grid.local(out[k])[2]) for k in ("nasion", "stomion",
                                                                   "pronasale"))
        sel = (z <= z_n) & (z >= z_s)
        r_tip = float(np.interp(z_p, z, grid.range_mm[:, j0]))
        r_max = float(grid.range_mm[sel, j0].max()) if sel.any() else r_tip
        if r_tip < r_max - 2.0:
            warn.append(f"landmark pronasale is uncertain: the midline reaches {r_max - r_tip:.1f} "
                        "mm further out between nasion and stomion than the detected nose tip")
            certainty["pronasale"] = "low: not the most anterior midline point"


def _zero_crossing(depth: np.ndarray, j0: int, sgn: int, stop: float) -> float | None:
    """Fractional index where a groove's depth profile, walked from ``j0`` in direction
    ``sgn`` until it falls below ``stop``, reaches zero when extrapolated along its
    steepest decline (independent of the threshold and of the blur of the edge)."""
    j = j0
    while 0 < j + sgn < len(depth) and depth[j + sgn] >= stop:
        j += sgn
    if not 0 <= j + sgn < len(depth) or j == j0:
        return None
    js = np.arange(j0, j + 2 * sgn, sgn)
    slope = depth[js[:-1]] - depth[js[1:]]
    i = int(np.argmax(slope))
    val = 0.5 * (depth[js[i]] + depth[js[i + 1]])
    jf = js[i] + sgn * (0.5 + val / max(slope[i], 1e-9))
    return float(np.clip(jf, min(j0, j + sgn), max(j0, j + sgn)))


def _eye_corners(
    grid: FaceGrid, z_ref: float, *, min_depth_mm: float = 2.5, closing_mm: float = 15.0
) -> tuple[dict[str, list[float]], str | None]:
    """Endo- and exocanthion as the ends of the open palpebral fissures.

    An open eye is a lens-shaped opening between the lids; in the range image
    it is a groove below the lid surface, which a grey closing along z of
    ``closing_mm`` (longer than the opening is high) bridges over. On each
    side, within 25 mm below to 10 mm above ``z_ref`` (the nasion) and 8-60 mm
    from the midline, the fissure is the connected region deeper than 1 mm
    with the largest volume, at least ``min_depth_mm`` deep, 10-45 mm wide and
    at most 16 mm high; the two sides must mirror each other (centres within
    12 mm in |x| and 6 mm in z), else the canthi are not reported. Each end
    is where the depth profile along theta (deepest value of each column)
    reaches zero when extrapolated along its steepest decline, at the
    depth-weighted height of the end columns, on the bridged lid surface.

    Returns
    -------
    corners : dict name -> [x, y, z]
        World mm; empty when no fissure pair is found.
    reason : str or None
        Why the canthi are missing.
    """
    r, th, z = grid.range_mm, grid.theta, grid.z
    if len(z) < 3 or not np.isfinite(r).all():
        return {}, "eye corners not detected: the range image has holes or too few slices"
    dz = float(np.median(np.diff(z)))
    n_close = max(3, int(round(closing_mm / dz)) | 1)
    env = ndimage.grey_closing(r, size=(n_close, 1))
    depth = env - r
    lateral = r * np.sin(th)[None, :]  # mm from the face's mid-sagittal plane (+: left)
    band = ((z >= z_ref - 25.0) & (z <= z_ref + 10.0))[:, None]
    found = {}
    for side, sgn in (("l", 1), ("r", -1)):
        win = band & (sgn * lateral >= 8.0) & (sgn * lateral <= 60.0)
        lab, n = ndimage.label((depth > 1.0) & win)
        best = None
        for c in range(1, n + 1):
            m = lab == c
            ks, js = np.nonzero(m)
            width = float(np.ptp(sgn * lateral[m]))
            height = float(z[ks].max() - z[ks].min())
            if depth[m].max() < min_depth_mm or not 10.0 <= width <= 45.0 or height > 16.0:
                continue
            vol = float(depth[m].sum())
            if best is None or vol > best[0]:
                best = (vol, m, ks, js)
        if best is None:
            return {}, (f"eye corners not detected: no open palpebral fissure on the {side} side "
                        f"(no groove {min_depth_mm:g} mm deep below the lids; closed eyes?)")
        found[side] = best
    cen = {s: (float(np.mean(lateral[b[1]])), float(np.mean(z[b[2]]))) for s, b in found.items()}
    if abs(cen["l"][0] + cen["r"][0]) > 12.0 or abs(cen["l"][1] - cen["r"][1]) > 6.0:
        return {}, ("eye corners not detected: the grooves found on the two sides do not mirror "
                    f"each other (centres at lateral {cen['l'][0]:.0f}/{cen['r'][0]:.0f} mm, "
                    f"height {cen['l'][1]:.0f}/{cen['r'][1]:.0f} mm)")
    out: dict[str, list[float]] = {}
    for side, sgn in (("l", 1), ("r", -1)):
        _, m, ks, js = found[side]
        k_lo, k_hi = max(0, ks.min() - 1), min(len(z), ks.max() + 2)
        prof = depth[k_lo:k_hi].max(axis=0)
        j_peak = int(js[np.argmax(depth[ks, js])])
        stop = max(0.1 * prof[j_peak], 1.0)  # within the region (its 1 mm outline)
        # medial end: towards the midline (theta decreasing on the left side)
        for name, step in ((f"endocanthion_{side}", -sgn), (f"exocanthion_{side}", sgn)):
            jf = _zero_crossing(prof, j_peak, step, stop)
            if jf is None:
                return {}, f"eye corners not detected: the {side} fissure runs out of the image"
            # the height of the end: depth-weighted over the two columns inside the end
            jin = int(np.floor(jf)) if step > 0 else int(np.ceil(jf))
            cols = [jin, jin - step]
            w = np.clip(depth[k_lo:k_hi, cols], 0.0, None).sum(axis=1)
            zc = float(np.sum(w * z[k_lo:k_hi]) / w.sum()) if w.sum() > 0 else float(
                np.mean(z[ks]))
            kz = float(np.interp(zc, z, np.arange(len(z))))
            ja = int(np.clip(np.floor(jf), 0, len(th) - 2))
            f = jf - ja
            rr = 0.0
            for jj, wj in ((ja, 1 - f), (ja + 1, f)):
                rr += wj * float(np.interp(kz, np.arange(len(z)), env[:, jj]))
            thr = float(np.interp(jf, np.arange(len(th)), th))
            out[name] = [float(c) for c in grid.at(rr, thr, zc)]
    return out, None
