"""A mesh's section by a plane of the head frame, as a 2-D outline (anterior, superior).

A cephalometric landmark on the midline is a point of the outline of the bone in
the midsagittal plane, the picture a lateral cephalogram approximates; the same holds
in parasagittal planes for the orbital rim. :class:`Section` holds the segments
where the plane cuts a triangle mesh, in the frame's 2-D coordinates ``(a, s)``
(anterior, superior), and answers the questions the landmark definitions ask:
the most anterior outline point at each height (the anterior profile), the
outline's extreme points in a direction within a window, and its connected pieces.
"""

from __future__ import annotations

import numpy as np

from ..geometry import plane_section, section_pieces
from ._frame import HeadFrame

__all__ = ["Section"]


class Section:
    """The section of a triangle mesh by the plane ``lateral = offset`` of a frame.

    Parameters
    ----------
    points : (N, 3) array_like
        Mesh vertices, world mm.
    triangles : (T, 3) array_like of int
    frame : HeadFrame
    offset : float
        Lateral offset of the plane from the midsagittal plane, mm.
    """

    def __init__(self, points, triangles, frame: HeadFrame, offset: float = 0.0, *,
                 local=None):
        self.frame, self.offset = frame, float(offset)
        loc = frame.local(points) if local is None else local
        t = np.asarray(triangles, np.int64)
        if len(t):  # only the triangles that reach the plane (many planes per mesh)
            lat = loc[t, 0]
            t = t[(lat.min(1) <= self.offset) & (lat.max(1) >= self.offset)]
        segs = plane_section(loc, t, self.offset, axis=0)
        self.segments = segs[:, :, 1:]  # (K, 2, 2): (a, s) of both ends

    def __len__(self) -> int:
        return len(self.segments)

    @property
    def vertices(self) -> np.ndarray:
        """(2K, 2) segment end points (a, s); the outline's extremes lie among them."""
        return self.segments.reshape(-1, 2)

    def world(self, a_s) -> np.ndarray:
        """(3,) or (N, 3) world points of 2-D points on the plane."""
        q = np.atleast_2d(np.asarray(a_s, float))
        w = self.frame.world(np.column_stack([np.full(len(q), self.offset), q]))
        return w[0] if np.ndim(a_s) == 1 else w

    def crossings(self, s) -> list[np.ndarray]:
        """For each height of ``s``, the sorted ``a`` where the outline crosses it."""
        s = np.atleast_1d(np.asarray(s, float))
        a0, s0 = self.segments[:, 0, 0], self.segments[:, 0, 1]
        a1, s1 = self.segments[:, 1, 0], self.segments[:, 1, 1]
        lo, hi = np.minimum(s0, s1), np.maximum(s0, s1)
        out = []
        for h in s:
            m = (lo <= h) & (hi > h) & (hi > lo)
            t = (h - s0[m]) / (s1[m] - s0[m])
            out.append(np.sort(a0[m] + t * (a1[m] - a0[m])))
        return out

    def anterior_profile(self, s) -> np.ndarray:
        """Most anterior outline ``a`` at each height (NaN where the plane holds none)."""
        return np.array([c[-1] if len(c) else np.nan for c in self.crossings(s)])

    def window(self, *, a=(-np.inf, np.inf), s=(-np.inf, np.inf)) -> np.ndarray:
        """(M, 2) outline vertices inside a box."""
        v = self.vertices
        m = (v[:, 0] >= a[0]) & (v[:, 0] <= a[1]) & (v[:, 1] >= s[0]) & (v[:, 1] <= s[1])
        return v[m]

    def extreme(self, direction, *, tol: float = 0.25, **box) -> np.ndarray | None:
        """The outline's extreme point along ``direction`` (2-D) within a box, or None.

        A round outline has no sharp extreme: its vertices within ``tol`` mm of the
        farthest one spread over about ``sqrt(8 r tol)`` along it, and their mean (moved
        out to the farthest distance) is the extreme of the smooth curve, not of the
        facets.
        """
        v = self.window(**box)
        if len(v) == 0:
            return None
        d = np.asarray(direction, float)
        d = d / np.linalg.norm(d)
        h = v @ d
        near = v[h > h.max() - tol]
        c = near.mean(0)
        return c + (h.max() - c @ d) * d

    def pieces(self) -> list[Section]:
        """The outline's connected pieces (segments sharing end points), largest first."""
        if len(self.segments) == 0:
            return []
        seg_lab, ncomp = section_pieces(self.segments)
        out = []
        for c in range(ncomp):
            sub = Section.__new__(Section)
            sub.frame, sub.offset = self.frame, self.offset
            sub.segments = self.segments[seg_lab == c]
            out.append(sub)
        return sorted(out, key=len, reverse=True)

    def subset(self, pieces: list[Section]) -> Section:
        sub = Section.__new__(Section)
        sub.frame, sub.offset = self.frame, self.offset
        sub.segments = (np.concatenate([p.segments for p in pieces]) if pieces
                        else np.zeros((0, 2, 2)))
        return sub
