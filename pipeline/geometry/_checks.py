"""Validation of the small inputs the geometry takes: points and directions."""

from __future__ import annotations

from typing import Any

import numpy as np

from ..errors import InputError

__all__ = ["vec3"]


def vec3(value: Any, what: str) -> np.ndarray:
    """``value`` as a (3,) float64 array; an :class:`InputError` naming ``what`` otherwise."""
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise InputError(f"{what} must be 3 numbers, got {value!r}") from None
    if arr.shape != (3,) or not np.all(np.isfinite(arr)):
        raise InputError(f"{what} must be 3 finite numbers, got {value!r}")
    return arr
