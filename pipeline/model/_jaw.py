"""The jaw's hinge: the condylar axis of a head model."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from ..errors import InputError
from ._head import MANDIBLE

__all__ = ["detect_condyles", "check_condylar_axis"]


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
