"""The jaw's hinge: the condylar axis of a head model, and the rotation about it."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import InputError
from ..geometry import RigidTransform
from ..io import read_document
from ._head import MANDIBLE

__all__ = ["JawHinge", "detect_condyles", "check_condylar_axis", "read_condylar_axis"]


@dataclass(frozen=True)
class JawHinge:
    """The jaw's hinge (seed paper sec. 6): the line through both condyles.

    The axis runs from the right to the left condyle (+x in LPS), so by the
    right-hand rule a positive angle opens the mouth: the chin moves down and
    back. Surgery's hinge moves and the jaw part of AUs 25-27 both turn about it.

    Attributes
    ----------
    right, left : (3,) ndarray
        The condyle centres, LPS mm.
    """

    right: np.ndarray
    left: np.ndarray

    def __post_init__(self) -> None:
        r, lf = np.asarray(self.right, float).reshape(3), np.asarray(self.left, float).reshape(3)
        if not (np.isfinite(r).all() and np.isfinite(lf).all()) or np.allclose(r, lf):
            raise InputError("the jaw's hinge needs two distinct, finite condyle points")
        object.__setattr__(self, "right", r)
        object.__setattr__(self, "left", lf)

    @classmethod
    def from_axis(cls, axis: Mapping[str, Any], source: str = "the model") -> JawHinge:
        """From ``{"left": [x, y, z], "right": [x, y, z]}``."""
        a = check_condylar_axis(axis, source)
        return cls(right=np.asarray(a["right"], float), left=np.asarray(a["left"], float))

    def transform(self, angle_deg: float) -> RigidTransform:
        """The rigid motion of the mandible opened by ``angle_deg`` degrees."""
        return RigidTransform.about_axis(self.right, self.left, float(angle_deg))

    def displacements(self, points, angle_deg: float, moving=None) -> np.ndarray:
        """(P, 3) displacement T(x) - x of ``points`` turned about the hinge, mm; zero where
        ``moving`` (a (P,) bool mask, default all) is False."""
        p = np.asarray(points, float)
        if p.ndim != 2 or p.shape[1] != 3:
            raise InputError(f"points must have shape (P, 3), got {p.shape}")
        d = np.zeros_like(p)
        m = np.ones(len(p), bool) if moving is None else np.asarray(moving, bool).reshape(-1)
        if m.shape != (len(p),):
            raise InputError(f"moving must have shape ({len(p)},), got {m.shape}")
        d[m] = self.transform(angle_deg).displacement(p[m])
        return d


def detect_condyles(skull_points, base, *, top_mm: float = 6.0) -> dict[str, list[float]]:
    """Condyle centres from the mandible mesh: per side, the mean of the mandible
    vertices within ``top_mm`` of that side's highest mandible point (the
    condylar head; the coronoid process lies lower on a normal mandible).

    Raises
    ------
    InputError
        No mandible vertices on one side.
    """
    p = np.asarray(skull_points, float)
    m = p[np.asarray(base).astype(np.int64) == MANDIBLE]
    if len(m) < 10:
        raise InputError("cannot detect the condyles: the skull has no mandible vertices "
                         "(segment 1); give condylar_axis")
    mid = np.median(m[:, 0])
    out = {}
    for side, sel in (("left", m[:, 0] > mid + 10.0), ("right", m[:, 0] < mid - 10.0)):
        q = m[sel]
        if len(q) == 0:
            raise InputError(f"cannot detect the {side} condyle: no mandible vertices on that "
                             "side; give condylar_axis")
        top = q[:, 2].max()
        out[side] = [float(v) for v in q[q[:, 2] > top - top_mm].mean(0)]
    return out


def check_condylar_axis(axis: Any, source: str) -> dict[str, list[float]]:
    """``{"left": [x, y, z], "right": [x, y, z]}`` as floats, or an InputError naming
    ``source``."""
    if not isinstance(axis, Mapping) or not {"left", "right"} <= set(axis):
        raise InputError(f"condylar axis from {source} needs 'left' and 'right' points")
    try:
        out = {k: [float(v) for v in axis[k]] for k in ("left", "right")}
    except (TypeError, ValueError):
        raise InputError(f"condylar axis from {source}: 'left' and 'right' must be "
                         "[x, y, z] numbers") from None
    if any(len(p) != 3 for p in out.values()):
        raise InputError(f"condylar axis from {source}: 'left' and 'right' must be "
                         "three numbers each")
    return out


def read_condylar_axis(path) -> dict[str, list[float]]:
    """A condylar axis from a JSON file: ``{"left": [x,y,z], "right": [x,y,z]}``, or a file
    with such an entry under ``"condylar_axis"`` (e.g. the phantom's ``truth.json``).

    Raises
    ------
    ReadError, FormatError
        No such file, or not JSON.
    InputError
        No left/right points, points that are not three finite numbers, or condyles
        less than 20 mm apart.
    """
    doc = read_document(path, suffixes=(".json",))
    if isinstance(doc, Mapping) and isinstance(doc.get("condylar_axis"), Mapping):
        doc = doc["condylar_axis"]
    axis = check_condylar_axis(doc, str(path))
    if not all(np.isfinite(p).all() for p in axis.values()):
        raise InputError(f"condylar axis from {path}: points must be finite numbers")
    if np.linalg.norm(np.subtract(axis["left"], axis["right"])) < 20.0:
        raise InputError(f"{path}: the condyles are less than 20 mm apart; check the points")
    return axis
