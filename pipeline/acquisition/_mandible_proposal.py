"""The mandible region proposed when the CT does not separate the jaw from the skull.

Where the teeth are in occlusion, the jaw and the skull are one bone surface at CT
resolution, and the condyles touch their fossae: the acquisition cannot say which bone
is the mandible. It writes a proposal for the user to check, in the ``[[cut]]`` schema
of :func:`pipeline.acquisition.read_mandible_cut`, with its points relative to the
soft-tissue stomion so that it follows a corrected landmark:

- the bone below the occlusal level, a plane ``above_stomion_mm`` above the stomion
  normal to the head's long axis (the condyles and coronoids stay with the skull, so a
  jaw rotation about the condylar axis moves the rest as a rigid body);
- in front of the spine. With the skull surface, the plane is the jaw's own: below the
  occlusal level the mandible (body, symphysis, lower rami) and the cervical spine are
  separate pieces of bone; the mandible is the largest piece reaching within
  ``JAW_NEAR_STOMION_MM`` of the stomion, the spine the largest piece behind it. Where
  the jaw ends at least ``MARGIN_MM`` in front of the spine (headsq: the rami end 74 mm
  behind the stomion, the spine begins at 78 mm) one region holds it, bounded halfway
  between. Where the rami
  reach behind the front of the spine (vhf_head: 95 mm against 90 mm), no one convex
  region holds them without the spine: the proposal is the union of the region in front
  of the spine and one region per ramus, lateral of the spine (its width where the rami
  are, plus ``MARGIN_MM``). Without the skull (or when no such pieces are found) the
  bound is a fixed ``behind_stomion_mm``, which may leave the rami out; the note says so.

The rami carry the masseter's and the risorius' origins: a mandible without them leaves
those muscles' origins far from their bone (on headsq the fixed 45 mm bound left the
risorius origin 42 mm from the mandible and the muscle placement refused the model).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from ..errors import InputError

__all__ = ["proposed_mandible_cut", "JAW_NEAR_STOMION_MM", "MARGIN_MM"]

#: The mandible's piece below the occlusal level reaches this close to the stomion (its
#: incisors and symphysis lie 5-20 mm behind and below the lips).
JAW_NEAR_STOMION_MM = 30.0
#: Clearance kept between a proposed region and the bone it must leave out, mm.
MARGIN_MM = 3.0
#: Pieces of bone smaller than this share of the bone below the occlusal level (and than
#: ``_MIN_PIECE_VERTICES``) are fragments: neither jaw nor spine.
_MIN_PIECE_SHARE = 0.01
_MIN_PIECE_VERTICES = 30


def _position(v: Any) -> np.ndarray:
    return np.asarray(v["position"] if isinstance(v, dict) else v, dtype=np.float64)


def _pieces_below(points: np.ndarray, triangles: np.ndarray, z_occ: float):
    """Connected pieces of the bone surface below ``z_occ``: (label per vertex, -1 off;
    the labels of the pieces kept, largest first)."""
    below = np.all(points[triangles][:, :, 2] < z_occ, axis=1)
    t = triangles[below]
    n = len(points)
    label = np.full(n, -1, np.int64)
    if not len(t):
        return label, []
    e = np.concatenate([t[:, [0, 1]], t[:, [1, 2]], t[:, [2, 0]]])
    _, lab = connected_components(coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])),
                                             shape=(n, n)), directed=False)
    used = np.unique(t)
    label[used] = lab[used]
    ids, counts = np.unique(lab[used], return_counts=True)
    keep = counts >= max(_MIN_PIECE_VERTICES, _MIN_PIECE_SHARE * len(used))
    return label, [int(i) for i in ids[keep][np.argsort(-counts[keep], kind="stable")]]


def _jaw_and_spine(skull, st: np.ndarray, back: np.ndarray, z_occ: float):
    """(depths behind the stomion of the jaw's and of the spine's vertices, lateral
    coordinates likewise) below the occlusal level, or a reason why not."""
    pts = np.asarray(skull.points, dtype=np.float64)
    label, pieces = _pieces_below(pts, np.asarray(skull.triangles, dtype=np.int64), z_occ)
    if not pieces:
        return None, "no bone below the occlusal level"
    near = [p for p in pieces
            if np.linalg.norm(pts[label == p] - st, axis=1).min() <= JAW_NEAR_STOMION_MM]
    if not near:
        return None, (f"no piece of bone below the occlusal level within "
                      f"{JAW_NEAR_STOMION_MM:g} mm of the stomion")
    jaw = near[0]  # pieces are largest first
    lat = np.array([back[1], -back[0], 0.0])
    depth, side = (pts - st) @ back, (pts - st) @ lat
    jaw_depth = np.median(depth[label == jaw])
    behind = [p for p in pieces if p != jaw and np.median(depth[label == p]) > jaw_depth]
    spine = behind[0] if behind else None
    j, s = label == jaw, (label == spine) if spine is not None else np.zeros(len(pts), bool)
    return (depth[j], side[j], depth[s], side[s]), None


def _region(name: str, above: float, bounds: list[tuple[list[float], list[float]]]
            ) -> dict[str, Any]:
    return {"name": name, "segment": "skull",
            "point": {"landmark": "stomion", "offset_mm": [0.0, 0.0, above]},
            "normal": [0.0, 0.0, -1.0], "positive": "mandible",
            "bounds": [{"point": {"landmark": "stomion", "offset_mm": [round(c, 3) for c in p]},
                        "normal": [round(c, 12) for c in n]} for p, n in bounds]}


def proposed_mandible_cut(landmarks: dict[str, Any], theta_face: float, *, skull=None,
                          above_stomion_mm: float = 3.0,
                          behind_stomion_mm: float = 45.0) -> dict[str, Any]:
    """A mandible region for the user to check when the CT does not separate the jaw
    (module docstring).

    Parameters
    ----------
    landmarks : dict name -> {"position": [x, y, z], ...} or [x, y, z]
        Needs ``stomion``.
    theta_face : float
        World angle of the face direction, rad (0 = -y).
    skull : pipeline.model.Surface, optional
        The bone surface (``points``, ``triangles``): the bound behind the jaw is then
        found on it; else ``behind_stomion_mm``.

    Returns
    -------
    dict
        ``{"cut": [ {...}, ... ], "note": ..., "found": {...}}``, JSON-ready; several
        cuts are the union of their regions.
    """
    if "stomion" not in landmarks:
        raise InputError("a proposed mandible cut needs the stomion landmark")
    st = _position(landmarks["stomion"])
    back = np.array([-np.sin(theta_face), np.cos(theta_face), 0.0])  # posterior
    lat = np.array([back[1], -back[0], 0.0])  # the face's left (LPS +x at theta 0)
    fwd = [float(-c) for c in back]
    z_occ = float(st[2]) + above_stomion_mm
    found, why = (None, "no skull surface given") if skull is None else \
        _jaw_and_spine(skull, st, back, z_occ)

    def at(d: float, side: float = 0.0) -> list[float]:
        return [float(c) for c in d * back + side * lat]

    note = ("proposed by facefem: the bone below the occlusal level and in front of the "
            "spine; check it against the CT (e.g. in ParaView or 3D Slicer), edit the "
            "planes if needed and pass the file with --mandible-cut")
    record: dict[str, Any] = {"occlusal_level_above_stomion_mm": above_stomion_mm}
    if found is None:
        cuts = [_region("mandible_proposed", above_stomion_mm,
                        [(at(behind_stomion_mm), fwd)])]
        record.update(bound="fixed", behind_stomion_mm=behind_stomion_mm, reason=why)
        note += (f"; the bound behind the jaw is a fixed {behind_stomion_mm:g} mm behind the "
                 f"stomion ({why}): the rami behind it are left out, extend it if they are")
        return {"note": note, "found": record, "cut": cuts}
    jaw_d, jaw_s, sp_d, sp_s = found
    jaw_back = float(jaw_d.max())
    record["jaw_behind_stomion_mm"] = round(jaw_back, 1)
    if not len(sp_d) or float(sp_d.min()) - jaw_back >= MARGIN_MM:
        # the jaw ends in front of the spine (or no spine in view): one region
        spine_front = float(sp_d.min()) if len(sp_d) else None
        b = jaw_back + MARGIN_MM if spine_front is None else 0.5 * (jaw_back + spine_front)
        record.update(bound="between the jaw and the spine" if spine_front is not None
                      else "behind the jaw (no spine below the occlusal level)",
                      spine_behind_stomion_mm=None if spine_front is None
                      else round(spine_front, 1), behind_stomion_mm=round(b, 1))
        note += (f"; the jaw reaches {jaw_back:.0f} mm behind the stomion" +
                 ("" if spine_front is None else
                  f", the spine begins {spine_front:.0f} mm behind it") +
                 f": bound at {b:.0f} mm")
        return {"note": note, "found": record,
                "cut": [_region("mandible_proposed", above_stomion_mm, [(at(b), fwd)])]}
    # the rami reach behind the front of the spine: the body in front of it, and each
    # ramus lateral of the spine's width where the rami are
    spine_front = float(sp_d.min())
    b = spine_front - MARGIN_MM
    band = sp_d <= jaw_back + MARGIN_MM
    width = {+1: float(sp_s[band].max()) + MARGIN_MM, -1: float(-sp_s[band].min()) + MARGIN_MM}
    cuts = [_region("mandible_proposed_body", above_stomion_mm, [(at(b), fwd)])]
    left_out = int(np.count_nonzero(jaw_d > b))
    for sgn, name in ((+1, "l"), (-1, "r")):
        w = width[sgn]
        out = [float(sgn * c) for c in lat]  # away from the midline
        cuts.append(_region(f"mandible_proposed_ramus_{name}", above_stomion_mm,
                            [(at(b - MARGIN_MM, sgn * w), out),
                             (at(b - MARGIN_MM), [float(c) for c in back]),
                             (at(jaw_back + MARGIN_MM), fwd)]))
        left_out -= int(np.count_nonzero((jaw_d > b) & (sgn * jaw_s > w)))
    record.update(bound="the body in front of the spine, the rami beside it",
                  spine_behind_stomion_mm=round(spine_front, 1), behind_stomion_mm=round(b, 1),
                  spine_half_width_mm={"l": round(width[1] - MARGIN_MM, 1),
                                       "r": round(width[-1] - MARGIN_MM, 1)},
                  jaw_vertices_left_out=left_out)
    note += (f"; the rami reach {jaw_back:.0f} mm behind the stomion, behind the front of "
             f"the spine ({spine_front:.0f} mm): the body up to {b:.0f} mm and each ramus "
             f"lateral of the spine ({width[1]:.0f} mm left, {width[-1]:.0f} mm right of the "
             "stomion), three regions joined")
    if left_out:
        note += f"; {left_out} vertices of the jaw beside the spine are left out"
    return {"note": note, "found": record, "cut": cuts}
