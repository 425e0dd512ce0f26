"""Hard-tissue cephalometric landmarks detected on the skull surface.

Every landmark follows its definition in the cephalometric literature (Downs 1948,
Steiner 1953, Ricketts 1960, Jacobson's *Radiographic Cephalometry* 1995), read on the
outline of the bone in the midsagittal plane of the head frame (:mod:`._frame`)
for the midline points, and on the 3-D surface of each side for the bilateral ones.
"Anterior", "superior", "lowest" refer to that frame. The midline points lie on the
detected midsagittal plane by construction.

A point that the field of view does not contain, or that the segmentation does not
resolve (a mandible that is not a separate segment, an upper and lower jaw that
touch in the midline, a palate joined to the skull base), is reported in
:attr:`HardLandmarks.missing` with the reason; it is never guessed. Any landmark
can be given (``given``), e.g. from a landmark file a user corrected in 3D Slicer.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..errors import InputError
from ..geometry import vertex_normals
from ._frame import HeadFrame, head_frame
from ._porion import find_porion
from ._section import Section

__all__ = ["HARD_LANDMARKS", "MIDLINE_LANDMARKS", "HardLandmarks", "detect_hard_landmarks"]

#: name -> definition (as detected), in the order a cephalometric tracing lists them.
HARD_LANDMARKS: dict[str, str] = {
    "bony_nasion": "Nasion (N): the most anterior point of the frontonasal suture; on CT, "
                   "where the suture is not resolved, the deepest point of the midline bone "
                   "profile between glabella and the nasal bones (Downs 1948).",
    "orbitale_l": "Orbitale (Or), left: the lowest point on the inferior margin of the orbit "
                  "(Downs 1948); the margin is traced in parasagittal planes as the rim's "
                  "outermost point in the anterior-superior direction, and its lowest point "
                  "is the middle of the stretch within 2 mm of the lowest sample.",
    "orbitale_r": "Orbitale (Or), right: as orbitale_l.",
    "porion_l": "Porion (Po), left: the most superior point of the external acoustic meatus.",
    "porion_r": "Porion (Po), right: as porion_l.",
    "ans": "Anterior nasal spine (ANS): the tip of the anterior nasal spine, the most anterior "
           "point of the maxilla at the lower margin of the piriform aperture.",
    "pns": "Posterior nasal spine (PNS): the most posterior point of the hard palate in the "
           "midsagittal plane.",
    "a_point": "A point (subspinale): the deepest midline point of the premaxilla's anterior "
               "concavity between ANS and prosthion (Downs 1948), taken as the profile point "
               "deepest behind the line from the upper incisor tip to ANS.",
    "upper_incisor": "Upper incisor tip (UIT): the incisal edge of the most prominent upper "
                     "central incisor, the extreme point of the anterior maxillary outline "
                     "along the incisor's mean long axis (20 degrees anterior of straight "
                     "down); prosthion, the alveolar crest, in an edentulous maxilla.",
    "lower_incisor": "Lower incisor tip (LIT): the incisal edge of the most prominent lower "
                     "central incisor, the extreme point of the anterior mandibular outline "
                     "along the incisor's mean long axis (25 degrees anterior of straight "
                     "up); infradentale in an edentulous mandible.",
    "b_point": "B point (supramentale): the deepest midline point of the anterior concavity "
               "of the mandible between infradentale and pogonion (Downs 1948), taken as the "
               "profile point deepest behind the line from the lower incisor tip to pogonion.",
    "bony_pogonion": "Pogonion (Pog): the most anterior point of the bony chin in the "
                     "midsagittal plane.",
    "gnathion": "Gnathion (Gn): the most anterior-inferior point of the bony chin, midway "
                "between pogonion and menton on the outline (the outline's extreme point "
                "along the bisector of the anterior and inferior directions).",
    "bony_menton": "Menton (Me): the lowest point of the mandibular symphysis.",
    "gonion_l": "Gonion (Go), left: the point of the mandibular angle farthest out along the "
                "bisector of the angle formed by the tangents to the posterior border of the "
                "ramus and to the lower border of the mandible (seen from the side).",
    "gonion_r": "Gonion (Go), right: as gonion_l.",
    "condylion_l": "Condylion (Co), left: the most superior point of the head of the "
                   "mandibular condyle.",
    "condylion_r": "Condylion (Co), right: as condylion_l.",
}
#: Landmarks on the midsagittal plane.
MIDLINE_LANDMARKS = ("bony_nasion", "ans", "pns", "a_point", "upper_incisor", "lower_incisor",
                     "b_point", "bony_pogonion", "gnathion", "bony_menton")

_STEP = 0.1  # profile sampling along the height, mm
#: On a mandible cut below the condyles, gonion needs this much of the ramus' posterior
#: border (its tangent, mm): the occlusal level leaves about 25-35 mm above the angle
_MIN_RAMUS_BORDER_MM = 10.0
# The incisors' mean long axes, (anterior, superior) towards the incisal edge: the upper
# incisor at 110 degrees to the Frankfort horizontal (20 degrees anterior of straight down),
# the lower at 65 degrees (FMIA; 25 degrees anterior of straight up) (Downs 1948, Tweed
# 1954); the incisal edge is the crown's extreme point along its axis.
_UPPER_AXIS = np.array([np.sin(np.radians(20.0)), -np.cos(np.radians(20.0))])
_LOWER_AXIS = np.array([np.sin(np.radians(25.0)), np.cos(np.radians(25.0))])
_SIDES = {"l": 1.0, "r": -1.0}


@dataclass
class HardLandmarks:
    """Detected (and given) hard-tissue landmarks of one head.

    Attributes
    ----------
    points : dict name -> (3,) ndarray
        World LPS mm.
    missing : dict name -> str
        Why a landmark is not there.
    given : set of str
        Names taken from the user's points rather than detected.
    frame : HeadFrame
    notes : list of str
    """

    points: dict[str, np.ndarray]
    missing: dict[str, str]
    frame: HeadFrame
    given: set[str] = field(default_factory=set)
    notes: list[str] = field(default_factory=list)

    @classmethod
    def from_dict(cls, doc: Mapping[str, Any]) -> HardLandmarks:
        """The landmarks of :meth:`to_dict` (a cached detection; notes are not kept)."""
        return cls(points={k: np.asarray(v, float) for k, v in doc["points"].items()},
                   missing=dict(doc["missing"]), frame=HeadFrame.from_dict(doc["frame"]),
                   given=set(doc.get("given", ())))

    def to_dict(self) -> dict[str, Any]:
        return {"points": {k: self.points[k].tolist() for k in HARD_LANDMARKS if k in self.points},
                "missing": {k: self.missing[k] for k in HARD_LANDMARKS if k in self.missing},
                "given": sorted(self.given), "frame": self.frame.to_dict(),
                "definitions": {k: HARD_LANDMARKS[k] for k in HARD_LANDMARKS}}


def _profile_extreme(sec: Section, s_lo: float, s_hi: float, *, most_anterior: bool,
                     tol: float = 0.25):
    """(a, s) of the most anterior (or most posterior) point of a section's anterior
    profile between two heights, or None; the mean height of the rows within ``tol`` mm
    of the extreme (see :meth:`Section.extreme`)."""
    if not s_hi > s_lo:
        return None
    s = np.arange(s_lo, s_hi + _STEP / 2, _STEP)
    a = sec.anterior_profile(s)
    ok = np.isfinite(a)
    if not ok.any():
        return None
    sign = 1.0 if most_anterior else -1.0
    v = np.where(ok, sign * a, -np.inf)
    near = v > v.max() - tol
    return np.array([sign * v.max(), s[near].mean()])


def _chord_deepest(sec: Section, p: np.ndarray, q: np.ndarray, *, skip: float = 0.2):
    """(a, s) of the anterior profile point deepest behind the chord from ``p`` (an
    incisor tip) to ``q`` ((a, s) outline points) between their heights, or None; the
    ``skip`` share of the height next to ``p`` is left out (the crown's rounded tip,
    whose profile lies behind any chord)."""
    lo, hi = sorted((float(p[1]), float(q[1])))
    if p[1] > q[1]:
        hi -= skip * (hi - lo)
    else:
        lo += skip * (hi - lo)
    s = np.arange(lo, hi + _STEP / 2, _STEP)
    if len(s) < 3:
        return None
    a = sec.anterior_profile(s)
    chord = p[0] + (s - p[1]) * (q[0] - p[0]) / (q[1] - p[1])
    off = np.where(np.isfinite(a), a - chord, np.inf)
    if not np.isfinite(off.min()):
        return None
    near = np.flatnonzero(off < off.min() + 0.1)
    i = int(near[len(near) // 2])
    return np.array([a[i], s[i]])


def _hull_edges(q: np.ndarray) -> np.ndarray:
    """(H, 2) counter-clockwise convex hull vertices of 2-D points."""
    from scipy.spatial import ConvexHull

    return q[ConvexHull(q).vertices]


def _gonion(q: np.ndarray, *, min_border_mm: float = 0.0) -> int | None:
    """Index into ``q`` ((N, 2) a, s of one hemimandible) of gonion, or None (also when
    the longest hull edge facing back, the ramus' posterior border, is shorter than
    ``min_border_mm``)."""
    if len(q) < 20:
        return None
    h = _hull_edges(q)
    e = np.roll(h, -1, axis=0) - h
    length = np.linalg.norm(e, axis=1)
    d = e / np.maximum(length, 1e-12)[:, None]
    out = np.stack([d[:, 1], -d[:, 0]], 1)  # outward normals of a counter-clockwise hull
    lower = np.flatnonzero(out[:, 1] < -np.cos(np.radians(45)))  # faces down
    back = np.flatnonzero(out[:, 0] < -np.cos(np.radians(45)))  # faces posteriorly
    if len(lower) == 0 or len(back) == 0:
        return None
    i, j = lower[np.argmax(length[lower])], back[np.argmax(length[back])]
    if length[j] < min_border_mm:
        return None
    bis = out[i] + out[j]
    if np.linalg.norm(bis) < 1e-6:
        return None
    bis /= np.linalg.norm(bis)
    return int(np.argmax(q @ bis))


def detect_hard_landmarks(skull_points, skull_triangles, skull_segment=None, *,
                          soft_landmarks: Mapping[str, Any] | None = None,
                          condylar_axis: Mapping[str, Any] | None = None,
                          given: Mapping[str, Any] | None = None,
                          frame: HeadFrame | None = None) -> HardLandmarks:
    """The hard-tissue landmarks of :data:`HARD_LANDMARKS` on a skull surface.

    Parameters
    ----------
    skull_points : (P, 3) array_like
        Skull (and mandible) vertices, LPS mm.
    skull_triangles : (T, 3) array_like of int
    skull_segment : (P,) array_like of int, optional
        0 skull, 1 mandible (skull.vtp's ``segment``); None: one piece.
    soft_landmarks : mapping name -> (3,), optional
        The face's landmarks: they start the midsagittal plane and give the heights
        the search windows are placed at (nasion, subnasale, stomion).
    condylar_axis : mapping with "left", "right", optional
        Condyle centres; they locate condylion.
    given : mapping name -> (3,), optional
        Points that replace detection (names of :data:`HARD_LANDMARKS`).
    frame : HeadFrame, optional
        Default :func:`head_frame` of the skull.

    Returns
    -------
    HardLandmarks
    """
    p = np.asarray(skull_points, float)
    t = np.asarray(skull_triangles, np.int64)
    if p.ndim != 2 or p.shape[1] != 3 or len(p) == 0 or not np.isfinite(p).all():
        raise InputError(f"skull points must be a finite (P, 3) array, got shape {p.shape}")
    if t.ndim != 2 or t.shape[1] != 3 or (len(t) and (t.min() < 0 or t.max() >= len(p))):
        raise InputError("skull triangles must be a (T, 3) array of vertex indices")
    base = (np.zeros(len(p), np.int64) if skull_segment is None
            else np.rint(np.asarray(skull_segment, float)).astype(np.int64).reshape(-1))
    if base.shape != (len(p),):
        raise InputError(f"skull segment must have shape ({len(p)},), got {base.shape}")
    giv = {}
    for k, v in (given or {}).items():
        if k not in HARD_LANDMARKS:
            raise InputError(f"unknown hard-tissue landmark {k!r}; the names are "
                             f"{list(HARD_LANDMARKS)}")
        a = np.asarray(v, float).reshape(-1)
        if a.shape != (3,) or not np.isfinite(a).all():
            raise InputError(f"hard-tissue landmark {k!r} must be 3 finite numbers")
        giv[k] = a
    soft = {str(k): np.asarray(v, float).reshape(3) for k, v in (soft_landmarks or {}).items()
            if v is not None}
    fr = frame if frame is not None else head_frame(p, soft, condylar_axis)
    loc = fr.local(p)
    found: dict[str, np.ndarray] = {}
    missing: dict[str, str] = {}
    s_soft = {k: float(fr.local(v)[0, 2]) for k, v in soft.items()}
    tri_base = base[t[:, 0]] if len(t) else np.zeros(0, np.int64)
    both = base[t].min(1) == base[t].max(1) if len(t) else np.zeros(0, bool)
    sk = Section(p, t[(tri_base == 0) & both], fr, local=loc)
    md = Section(p, t[(tri_base == 1) & both], fr, local=loc)

    def put(name, a_s, sec=None):
        found[name] = (sec or sk).world(a_s)

    # -- a mandible that is not its own segment: its outline is a separate piece of the
    # midline section unless the jaws touch there
    mand_note = None
    if len(md) == 0:
        mand_note = _split_jaws(sk, s_soft)
        if isinstance(mand_note, tuple):
            sk, md = mand_note
            mand_note = None
    # -- mandible, midline
    li = me = pog = None
    if len(md):
        a_front = md.vertices[:, 0].max()
        front = md.window(a=(a_front - 15.0, np.inf))
        li = front[np.argmax(front @ _LOWER_AXIS)]
        low = md.window(a=(a_front - 30.0, np.inf))
        me = low[np.argmin(low[:, 1])]
        put("lower_incisor", li, md)
        put("bony_menton", me, md)
        pog = _profile_extreme(md, me[1], me[1] + 0.5 * (li[1] - me[1]), most_anterior=True)
        if pog is not None:
            put("bony_pogonion", pog, md)
            b = _chord_deepest(md, li, pog)
            if b is not None:
                put("b_point", b, md)
            gn = md.extreme(np.array([1.0, -1.0]) / np.sqrt(2.0), a=(me[0] - 2.0, np.inf),
                            s=(-np.inf, pog[1]))
            if gn is not None:
                put("gnathion", gn, md)
    else:
        why = mand_note or "the mandible is not a separate segment of skull.vtp"
        for n in ("lower_incisor", "bony_menton", "bony_pogonion", "b_point", "gnathion"):
            missing[n] = why
    # -- maxilla, midline
    ui = None
    if li is not None:
        s_win = (li[1] - 5.0, li[1] + 25.0)
    elif "stomion" in s_soft:
        s_win = (s_soft["stomion"] - 15.0, s_soft["stomion"] + 15.0)
    else:
        s_win = None
    if s_win is not None and len(sk):
        reg = sk.window(s=s_win)
        if len(reg):
            a_front = reg[:, 0].max()
            front = reg[reg[:, 0] > a_front - 15.0]
            ui = front[np.argmax(front @ _UPPER_AXIS)]
            put("upper_incisor", ui)
    if ui is None:
        missing["upper_incisor"] = ("no anterior maxillary outline near the occlusal level "
                                    "(needs the lower incisor or the soft-tissue stomion)")
    ans = None
    if ui is not None:
        s = np.arange(ui[1] + 8.0, ui[1] + 50.0, _STEP)
        a = sk.anterior_profile(s)
        # the piriform aperture: the first height where the profile is gone or lies 8 mm
        # behind the most anterior point below it (the septum is cartilage)
        run = np.fmax.accumulate(np.where(np.isfinite(a), a, -np.inf))
        deep = ~np.isfinite(a) | (a < run - 8.0)
        deep[0] = False
        drop = int(np.argmax(deep)) - 1 if deep.any() and np.isfinite(a[0]) else None
        if drop is None or drop < 1:
            missing["ans"] = ("no piriform aperture found above the upper incisor (the bone "
                              "profile does not recede by 8 mm within 50 mm)")
        else:
            seg = a[:drop + 1]
            near = np.flatnonzero(seg > np.nanmax(seg) - 0.25)
            ans = np.array([np.nanmax(seg), s[near].mean()])
            put("ans", ans)
            ap = _chord_deepest(sk, ui, ans)
            if ap is not None:
                put("a_point", ap)
    else:
        missing["ans"] = missing["a_point"] = "needs the upper incisor"
    if ans is not None:
        pns, why = _pns(sk, ans)
        if pns is None:
            missing["pns"] = why
        else:
            put("pns", pns)
    elif "pns" not in missing:
        missing["pns"] = "needs ANS"
    if ans is None:
        missing.setdefault("a_point", "needs ANS")
    # -- nasion
    if "nasion" in s_soft:
        sn = s_soft["nasion"]
        glab = _profile_extreme(sk, sn, sn + 25.0, most_anterior=True)
        nasal = _profile_extreme(sk, sn - 20.0, sn, most_anterior=True)
        n_pt = (None if glab is None or nasal is None else
                _profile_extreme(sk, nasal[1], glab[1], most_anterior=False))
        if n_pt is None:
            missing["bony_nasion"] = "no frontonasal bone outline near the soft-tissue nasion"
        else:
            put("bony_nasion", n_pt)
    else:
        missing["bony_nasion"] = "needs the soft-tissue nasion to find its height"
    # -- orbitale
    if "bony_nasion" in found:
        nl = fr.local(found["bony_nasion"])[0]
        for side, sg in _SIDES.items():
            rims = []
            for lat in np.arange(18.0, 50.5, 1.0):
                sec = Section(p, t[tri_base == 0], fr, sg * lat, local=loc)
                c = sec.extreme(np.array([1.0, 1.0]), a=(nl[1] - 25.0, np.inf),
                                s=(nl[2] - 35.0, nl[2] - 8.0))
                if c is not None and c[1] > nl[2] - 35.0 + 0.5:
                    rims.append(sec.world(c))
            if not rims:
                missing[f"orbitale_{side}"] = "no infraorbital margin found below the orbit"
            else:
                # the lowest rim point; the margin's bottom is shallow, and its facets
                # move the lowest sample sideways: the middle of the stretch of margin
                # within 2 mm of the lowest point, the rim there interpolated between the
                # planes on either side
                rims = np.array(rims)
                rl = fr.local(rims)
                low = rl[:, 2] < rl[:, 2].min() + 2.0
                x = 0.5 * (rl[low, 0].min() + rl[low, 0].max())
                o = np.argsort(rl[:, 0])
                pt = np.array([np.interp(x, rl[o, 0], rims[o, i]) for i in range(3)])
                found[f"orbitale_{side}"] = pt
    else:
        for side in _SIDES:
            missing[f"orbitale_{side}"] = "needs bony nasion (the orbits' height)"
    # -- porion
    for side, sg in _SIDES.items():
        orb = found.get(f"orbitale_{side}", giv.get(f"orbitale_{side}"))
        if orb is None:
            missing[f"porion_{side}"] = "needs orbitale (the search region lies behind it)"
            continue
        po, why = find_porion(p, t[tri_base == 0], fr, orb, sg)
        if po is None:
            missing[f"porion_{side}"] = why
        else:
            found[f"porion_{side}"] = po
    if "porion_l" in found and "porion_r" in found:
        # the two canals of a head are near mirror images: candidates that are not are
        # other holes (mastoid air cells) on at least one side
        d = np.linalg.norm((fr.local(found["porion_l"]) - fr.local(found["porion_r"]))[0, 1:])
        if d > 6.0:
            for side in _SIDES:
                del found[f"porion_{side}"]
                missing[f"porion_{side}"] = (
                    f"not resolved: the canals found left and right are {d:.0f} mm apart "
                    "in the side view (no mirror pair; air cells?)")
    # -- gonion, condylion
    mand = np.flatnonzero(base == 1)
    for side, sg in _SIDES.items():
        if len(mand) == 0:
            missing[f"gonion_{side}"] = missing[f"condylion_{side}"] = (
                "the mandible is not a separate segment of skull.vtp")
            continue
        half = mand[sg * loc[mand, 0] > 15.0]
        cut_below = li is not None and (not len(half) or loc[half, 2].max() < li[1] + 15.0)
        if cut_below:
            # a mandible cut at the occlusal level (the acquisition's proposed cut): the
            # condyles stay with the skull, the angle and the lower ramus are here
            missing[f"condylion_{side}"] = (
                "the mandible segment ends less than 15 mm above the lower incisor (cut "
                "below the condyles: they are on the skull segment)")
        g = _gonion(loc[half, 1:], min_border_mm=_MIN_RAMUS_BORDER_MM if cut_below
                    else 0.0) if len(half) else None
        if g is None:
            missing[f"gonion_{side}"] = (
                f"no ramus on this side (less than {_MIN_RAMUS_BORDER_MM:g} mm of its "
                "posterior border in the mandible segment)" if cut_below
                else "no ramus and lower border on this side")
        else:
            found[f"gonion_{side}"] = p[half[g]]
        if cut_below:
            continue
        cands = np.zeros(0, np.int64)
        if condylar_axis is not None:
            c = np.asarray(condylar_axis["left" if side == "l" else "right"], float)
            cands = mand[np.linalg.norm(p[mand] - c, axis=1) < 15.0]
        if len(cands) == 0 and len(half):
            back = loc[half, 1].min()
            cands = half[loc[half, 1] < back + 20.0]
        if len(cands) == 0:
            missing[f"condylion_{side}"] = "no condyle on this side"
        else:
            # the condyle's top is flat: the mean of the vertices within 0.25 mm (or a
            # third of the mesh's edge length) of the highest, at the highest one's height
            e = np.linalg.norm(p[t[:, 0]] - p[t[:, 1]], axis=1)
            tol = max(0.25, float(np.median(e)) / 3.0)
            top = loc[cands, 2].max()
            near_i = cands[loc[cands, 2] > top - tol]
            near = loc[near_i]
            # the top must face up: where the joint space is not resolved (a voxel or
            # less) the condyle merges with its fossa and its highest mandible vertex is
            # a pole on its side
            nrm = vertex_normals(p, t, degenerate="zero")[near_i] @ fr.superior
            off = None
            if condylar_axis is not None:
                c = fr.local(np.asarray(condylar_axis["left" if side == "l" else "right"],
                                        float))[0]
                off = float(np.linalg.norm(near[:, :2].mean(0) - c[:2]))
            if off is not None and off > 6.0:
                missing[f"condylion_{side}"] = (
                    "the condyle's top is not resolved (the mandible's highest point near the "
                    f"condyle lies {off:.0f} mm to the side of the condyle's centre: the joint "
                    "space is closed at this resolution)")
            elif nrm.max() < 0.7:
                missing[f"condylion_{side}"] = (
                    "the condyle's top is not resolved (its highest mandible point faces "
                    f"sideways, normal {np.degrees(np.arccos(np.clip(nrm.max(), -1, 1))):.0f} "
                    "degrees from superior: the joint space is closed at this resolution)")
            else:
                found[f"condylion_{side}"] = fr.world(np.r_[near[:, :2].mean(0), top])[0]
    points = {}
    for k in HARD_LANDMARKS:
        if k in giv:
            points[k] = giv[k]
            missing.pop(k, None)
        elif k in found:
            points[k] = found[k]
            missing.pop(k, None)
        else:
            missing.setdefault(k, "not detected")
    return HardLandmarks(points=points, missing=missing, frame=fr, given=set(giv))


def _split_jaws(sk: Section, s_soft: Mapping[str, float]):
    """(maxillary section, mandibular section) of a midline section whose mandible is no
    segment of its own, or the reason it cannot be split."""
    if "stomion" not in s_soft:
        return "the mandible is not a separate segment of skull.vtp"
    st = s_soft["stomion"]
    pieces = sk.pieces()
    front = max((pc.vertices[:, 0].max() for pc in pieces
                 if (pc.vertices[:, 1] < st).any()), default=None)
    if front is None:
        return "no bone below the mouth in the midline section"
    chin = [pc for pc in pieces if pc.vertices[:, 0].max() > front - 25.0
            and pc.vertices[:, 1].max() < st + 3.0 and pc.vertices[:, 1].min() < st - 15.0]
    if not chin:
        return ("the mandible is not a separate segment of skull.vtp and its midline outline "
                "touches the maxilla's (teeth in occlusion)")
    rest = [pc for pc in pieces if all(pc is not c for c in chin)]
    return sk.subset(rest), sk.subset(chin)


def _pns(sk: Section, ans: np.ndarray, *, pixel: float = 0.25):
    """(a, s) of PNS: the posterior end of the bone of the palate, followed back from ANS
    in the band from 15 mm below to 4 mm above ANS; or (None, reason)."""
    from scipy import ndimage

    s = np.arange(ans[1] - 15.0, ans[1] + 4.0, pixel) + pixel / 2
    a = np.arange(ans[0] - 75.0, ans[0] + 1.0, pixel) + pixel / 2
    img = np.zeros((len(s), len(a)), bool)
    for r, c in enumerate(sk.crossings(s)):
        if len(c) % 2:
            continue  # an open outline on this row (a truncated mesh): leave it empty
        for x0, x1 in zip(c[0::2], c[1::2], strict=True):
            img[r, (a > x0) & (a < x1)] = True
    lab, _ = ndimage.label(img)
    r0 = int(np.argmin(np.abs(s - (ans[1] - 2.0))))
    row = np.flatnonzero(img[r0] & (a < ans[0] - 2.0))
    if len(row) == 0:
        return None, "no palatal bone behind ANS"
    comp = lab == lab[r0, row[-1]]
    cols = np.flatnonzero(comp.any(0))
    if cols[0] == 0:
        return None, ("the hard palate is not separated from the skull base in the midline "
                      "section (no posterior end within 75 mm of ANS)")
    rows = np.flatnonzero(comp[:, cols[0]])
    return np.array([a[cols[0]] - pixel / 2, s[rows].mean()]), None
