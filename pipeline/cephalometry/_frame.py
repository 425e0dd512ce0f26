"""The head's midsagittal plane, found from the skull's symmetry, and the cephalometric frame.

The midsagittal plane is the plane of mirror symmetry of the skull surface: reflect
the skull's vertices in a trial plane, pair each reflected vertex with the nearest
vertex of the skull, and refit the plane to the pairs (the normal is the principal
direction of the pair differences, the plane passes through their midpoints);
repeat until it stops moving, discarding the pairs whose match is poor (the
asymmetric parts of a real head, a truncated field of view). It is not assumed to
be x = 0 or to be aligned with the scanner.

The frame on it (:class:`HeadFrame`) is the one a lateral cephalogram is read in:
``lateral`` the plane's normal towards the patient's left, ``superior`` the
soft-tissue facial line (nasion' to pogonion') made orthogonal to it, which in a
relaxed head is within a few degrees of the perpendicular to the Frankfort
horizontal, and ``anterior`` = ``lateral`` x ``superior``.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import InputError

__all__ = ["HeadFrame", "midsagittal_plane", "head_frame"]


@dataclass(frozen=True)
class HeadFrame:
    """An orthonormal frame on the midsagittal plane, LPS mm.

    Attributes
    ----------
    origin : (3,) ndarray
        A point of the midsagittal plane.
    lateral, anterior, superior : (3,) ndarray
        Unit vectors; ``lateral`` is the plane's normal, towards the patient's left.
    symmetry_rms : float
        RMS distance (mm) of the mirrored skull to the skull over the pairs kept.
    superior_from : str
        What gave the superior direction.
    """

    origin: np.ndarray
    lateral: np.ndarray
    anterior: np.ndarray
    superior: np.ndarray
    symmetry_rms: float = 0.0
    superior_from: str = ""

    @property
    def matrix(self) -> np.ndarray:
        """(3, 3) rows lateral, anterior, superior."""
        return np.stack([self.lateral, self.anterior, self.superior])

    def local(self, points) -> np.ndarray:
        """(N, 3) coordinates (lateral, anterior, superior) of world points."""
        return (np.asarray(points, float).reshape(-1, 3) - self.origin) @ self.matrix.T

    def world(self, local) -> np.ndarray:
        """(N, 3) world points of local coordinates (lateral, anterior, superior)."""
        return np.asarray(local, float).reshape(-1, 3) @ self.matrix + self.origin

    @classmethod
    def from_dict(cls, doc: Mapping[str, Any]) -> HeadFrame:
        """The frame of :meth:`to_dict` (a cached detection)."""
        return cls(origin=np.asarray(doc["origin"], float),
                   lateral=np.asarray(doc["lateral"], float),
                   anterior=np.asarray(doc["anterior"], float),
                   superior=np.asarray(doc["superior"], float),
                   symmetry_rms=float(doc.get("symmetry_rms_mm", 0.0)),
                   superior_from=str(doc.get("superior_from", "")))

    def to_dict(self) -> dict[str, Any]:
        return {"origin": self.origin.tolist(), "lateral": self.lateral.tolist(),
                "anterior": self.anterior.tolist(), "superior": self.superior.tolist(),
                "symmetry_rms_mm": float(self.symmetry_rms),
                "superior_from": self.superior_from}


def _unit(v) -> np.ndarray:
    v = np.asarray(v, float)
    return v / np.linalg.norm(v)


def midsagittal_plane(points, *, normal=(1.0, 0.0, 0.0), point=None, iterations: int = 40,
                      sample: int = 20000, tol_mm: float = 1e-3
                      ) -> tuple[np.ndarray, np.ndarray, float]:
    """The plane of mirror symmetry of a point set (module docstring).

    Parameters
    ----------
    points : (N, 3) array_like
        Skull vertices, mm.
    normal, point : (3,) array_like
        Starting plane (default: through the centroid, normal +x). The start must be
        within about 20 degrees and 15 mm of the symmetry plane.
    iterations : int
    sample : int
        At most this many vertices are used (a fixed, evenly spread subset).
    tol_mm : float
        Stop when no point of the head's extent moves more than this.

    Returns
    -------
    point : (3,) ndarray
        A point of the plane (the pairs' mean midpoint).
    normal : (3,) ndarray
        Unit normal, on the side of the starting normal.
    rms : float
        RMS mirror distance (mm) of the pairs kept.
    """
    from scipy.spatial import cKDTree

    p = np.asarray(points, float).reshape(-1, 3)
    if len(p) < 100 or not np.isfinite(p).all():
        raise InputError(f"the symmetry plane needs at least 100 finite skull points, got "
                         f"{len(p)}")
    if len(p) > sample:
        p = p[np.linspace(0, len(p) - 1, sample).astype(np.int64)]
    tree = cKDTree(p)
    n0 = _unit(normal)
    n = n0.copy()
    c = p.mean(0) if point is None else np.asarray(point, float).reshape(3)
    extent = float(np.linalg.norm(p.max(0) - p.min(0)))
    cut = 15.0
    rms = np.inf
    for _ in range(iterations):
        d = (p - c) @ n
        refl = p - 2.0 * d[:, None] * n
        dist, idx = tree.query(refl)
        q = p[idx]
        keep = dist < cut
        # pairs of a point with itself (on the plane) carry no direction; keep them for
        # the offset only
        diff = (p - q)[keep]
        mids = 0.5 * (p + q)[keep]
        if len(diff) < 50:
            raise InputError("the skull has no mirror symmetry near the starting plane "
                             "(too few mirrored pairs)")
        m = diff.T @ diff
        w, v = np.linalg.eigh(m)
        n_new = v[:, -1] * np.sign(v[:, -1] @ n0 or 1.0)
        c_new = mids.mean(0)
        move = np.linalg.norm(n_new - n) * extent + abs((c_new - c) @ n_new)
        n, c = n_new, c_new
        rms = float(np.sqrt(np.mean(dist[keep] ** 2)))
        cut = max(3.0 * float(np.median(dist[keep])), 2.0)
        if move < tol_mm:
            break
    return c, n, rms


def head_frame(skull_points, soft_landmarks: Mapping[str, Any] | None = None,
               condylar_axis: Mapping[str, Any] | None = None) -> HeadFrame:
    """The cephalometric frame of a head (module docstring).

    Parameters
    ----------
    skull_points : (N, 3) array_like
        Skull (and mandible) vertices, LPS mm.
    soft_landmarks : mapping name -> (3,), optional
        Paired landmarks (cheilion, canthi) start the plane's normal, midline ones
        its position; nasion and pogonion (or menton) give the superior direction.
    condylar_axis : mapping with "left", "right", optional
        Starts the normal when the face has no paired landmarks.

    Returns
    -------
    HeadFrame
    """
    soft = {str(k): np.asarray(v, float).reshape(3) for k, v in (soft_landmarks or {}).items()
            if v is not None}
    normal = np.array([1.0, 0.0, 0.0])
    pairs = [soft[f"{b}_l"] - soft[f"{b}_r"] for b in ("cheilion", "exocanthion", "endocanthion")
             if f"{b}_l" in soft and f"{b}_r" in soft]
    if pairs:
        normal = _unit(np.mean([_unit(v) for v in pairs], axis=0))
    elif condylar_axis is not None:
        normal = _unit(np.asarray(condylar_axis["left"], float)
                       - np.asarray(condylar_axis["right"], float))
    mid_names = [k for k in ("nasion", "pronasale", "subnasale", "labrale_superius", "stomion",
                             "labrale_inferius", "pogonion") if k in soft]
    p = np.asarray(skull_points, float).reshape(-1, 3)
    start = np.mean([soft[k] for k in mid_names], axis=0) if len(mid_names) >= 2 else None
    if start is not None:
        # start through the face's midline, at the skull's centroid height and depth
        start = p.mean(0) + ((start - p.mean(0)) @ normal) * normal
    origin, n, rms = midsagittal_plane(p, normal=normal, point=start)
    if n[0] < 0:  # towards the patient's left (+x in LPS)
        n = -n
    top = soft.get("nasion", soft.get("glabella"))
    bottom = soft.get("pogonion", soft.get("menton"))
    if top is not None and bottom is not None and np.linalg.norm(top - bottom) > 30.0:
        up, source = top - bottom, "soft-tissue nasion to pogonion"
        if "nasion" not in soft:
            source = source.replace("nasion", "glabella")
        if "pogonion" not in soft:
            source = source.replace("pogonion", "menton")
    else:
        up, source = np.array([0.0, 0.0, 1.0]), "the scanner's superior axis"
    up = up - (up @ n) * n
    if np.linalg.norm(up) < 1e-6:
        raise InputError("the superior direction lies along the midsagittal plane's normal")
    up = _unit(up)
    return HeadFrame(origin=origin, lateral=n, anterior=np.cross(n, up), superior=up,
                     symmetry_rms=rms, superior_from=source)
