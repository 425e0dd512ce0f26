"""The condyles of a mandible cut below them, traced up its rami on the skull.

Where the jaw touches the skull in the CT (teeth in occlusion, condyles in their
fossae), the acquisition cuts the mandible off at the occlusal level (its proposed
cut): the body, the angles and the lower rami become the mandible segment, and the
upper rami with the condyles stay with the skull. The mandible's highest points are then
on the cut, tens of mm below and in front of the real hinge, and a hinge through them
turns the jaw too little and the wrong way.

:func:`trace_condyles` finds the hinge on the whole bone instead. Per side, from the
back of the ramus where the cut ends it (the mandible vertices within ``back_mm`` of the
side's most posterior one in the top 8 mm), it follows the condylar process upwards
through horizontal sections of the skull mesh, ``step_mm`` apart:

- at each height the section's closed outlines within ``reach_mm`` of the previous
  centre are the candidates; while the ramus is still joined to the body of the jaw
  (an outline wider than ``merged_mm``), the centre is that of the outline's part within
  ``reach_mm``; once the ramus stands free, the candidate nearest the previous centre is
  followed (above the sigmoid notch the condylar process, not the coronoid, since the
  trace starts at the ramus' back);
- it stops where the process meets the skull base, an outline wider than ``merged_mm``
  among the candidates (the head in its fossa: the joint space is a voxel or two and the
  head's section joins the fossa's where the head is widest, about its centre), or where
  no outline is left (the head's top standing free of the fossa).

The condyle's centre: at a meeting with the skull base, the mean outline centre of the
last 2.5 mm of the trace, at half a step above its top; at a free top, the mean of the
last 4 mm, 4 mm below the top (half the head's 8-10 mm front-to-back size).

Measured (phantom's analytic condyle centres; mandible cut 3 mm above the stomion): the
full phantom (1 mm voxels) within 1.0 mm, the small one (3 mm) within 3.7 mm, where
the head joins its fossa one voxel early. On the real scans the traced centres lie on
the condylar processes where they meet the skull base, a mirror pair 99-100 mm apart
(vhf_head, headsq; pictures checked, no measured reference).
"""

from __future__ import annotations

import numpy as np

from ..errors import InputError
from ..geometry import plane_section, section_pieces
from ._head import MANDIBLE

__all__ = ["trace_condyles"]


def _outlines(points: np.ndarray, triangles: np.ndarray, z_range: np.ndarray,
              z: float) -> list[np.ndarray]:
    """The connected pieces of the mesh's section by the plane at height ``z``: (M, 2)
    end points (x, y) of each piece's segments (``z_range``: each triangle's lowest and
    highest corner)."""
    t = triangles[(z_range[:, 0] <= z) & (z_range[:, 1] >= z)]
    segs = plane_section(points, t, z, axis=2)[:, :, :2]
    lab, count = section_pieces(segs)
    return [segs[lab == c].reshape(-1, 2) for c in range(count)]


def _width(q: np.ndarray) -> float:
    return float(np.linalg.norm(q.max(0) - q.min(0)))


def trace_condyles(skull_points, skull_triangles, base, *, step_mm: float = 1.0,
                   reach_mm: float = 10.0, merged_mm: float = 30.0, back_mm: float = 12.0,
                   max_rise_mm: float = 80.0) -> tuple[dict[str, list[float]], dict]:
    """Condyle centres of a mandible cut below them, traced up each ramus (module
    docstring).

    Parameters
    ----------
    skull_points : (P, 3) array_like
        The skull's vertices, LPS mm (z superior, y posterior).
    skull_triangles : (T, 3) array_like of int
    base : (P,) array_like of int
        The vertices' segment (1 the mandible).

    Returns
    -------
    axis : dict
        ``{"left": [x, y, z], "right": [x, y, z]}``.
    trace : dict
        Per side: ``stop`` ("skull base" or "free top"), ``from_z`` (where the trace
        started), ``rise_mm`` (how far it rose) and ``centres`` ((K, 3) the traced
        outline centres).

    Raises
    ------
    InputError
        No mandible vertices on a side, or no ramus to follow above the cut.
    """
    p = np.asarray(skull_points, float)
    t = np.asarray(skull_triangles, np.int64)
    seg = np.asarray(base).astype(np.int64).reshape(-1)
    m = p[seg == MANDIBLE]
    if len(m) < 10:
        raise InputError("cannot trace the condyles: the skull has no mandible vertices "
                         "(segment 1)")
    mid = np.median(m[:, 0])
    zt = p[t, 2]
    z_range = np.column_stack([zt.min(1), zt.max(1)])
    axis: dict[str, list[float]] = {}
    info: dict[str, dict] = {}
    for side, sel in (("left", m[:, 0] > mid + 10.0), ("right", m[:, 0] < mid - 10.0)):
        q = m[sel]
        if len(q) < 10:
            raise InputError(f"cannot trace the {side} condyle: no mandible vertices on "
                             "that side")
        band = q[q[:, 2] > q[:, 2].max() - 8.0]
        back = band[band[:, 1] > band[:, 1].max() - back_mm]
        z0 = float(back[:, 2].max())
        c = back[:, :2].mean(0)
        track: list[tuple[float, np.ndarray]] = []
        stop, free, z = "free top", False, z0 + step_mm
        while z < z0 + max_rise_mm:
            cand = [q2 for q2 in _outlines(p, t, z_range, z)
                    if np.linalg.norm(q2 - c, axis=1).min() < reach_mm]
            if not cand:
                break
            wide = [q2 for q2 in cand if _width(q2) > merged_mm]
            if wide and free:
                stop = "skull base"
                break
            if wide:  # the ramus still joined to the body of the jaw
                near = wide[0][np.linalg.norm(wide[0] - c, axis=1) < reach_mm]
            else:
                near = min(cand, key=lambda q2: float(np.linalg.norm(q2.mean(0) - c)))
                free = True
            c = near.mean(0)
            track.append((z, c.copy()))
            z += step_mm
        if not free:
            raise InputError(f"cannot trace the {side} condyle: no ramus standing free of "
                             f"the jaw's body above the mandible cut (at z = {z0:.1f} mm)")
        zs = np.array([a for a, _ in track])
        cs = np.array([b for _, b in track])
        top = float(zs.max())
        if stop == "skull base":
            keep, zc = zs > top - 2.5, top + 0.5 * step_mm
        else:
            keep, zc = zs > top - 4.0, top - 4.0
        axis[side] = [float(v) for v in cs[keep].mean(0)] + [float(zc)]
        info[side] = {"stop": stop, "from_z": z0, "rise_mm": top - z0,
                      "centres": np.column_stack([cs, zs])}
    return axis, info
