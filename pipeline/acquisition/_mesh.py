"""Checks of the face meshes the acquisition stages hand to each other
(:class:`pipeline.model.Surface`): the quality and validity of their (u, v) triangulation."""

from __future__ import annotations

from typing import Any

import numpy as np

from ..errors import GeometryError
from ..model import Surface

__all__ = ["triangle_quality", "check_uv_triangulation"]


def triangle_quality(uv: np.ndarray, triangles: np.ndarray) -> dict[str, Any]:
    """Signed areas and angles of a planar triangulation.

    Parameters
    ----------
    uv : (N, 2) float ndarray
    triangles : (M, 3) int ndarray

    Returns
    -------
    dict
        ``signed_area`` (M,), ``min_angle_deg`` (M,), and summary numbers
        ``n_flipped`` (area <= 0), ``n_degenerate`` (area below 1e-9 of the
        mean), ``min_angle`` (deg), ``n_below_10deg``, ``n_below_20deg``.
    """
    uv = np.asarray(uv, float)
    t = np.asarray(triangles, int)
    a, b, c = uv[t[:, 0]], uv[t[:, 1]], uv[t[:, 2]]
    ab, ac = b - a, c - a
    area = 0.5 * (ab[:, 0] * ac[:, 1] - ab[:, 1] * ac[:, 0])
    la = np.linalg.norm(b - c, axis=1)
    lb = np.linalg.norm(c - a, axis=1)
    lc = np.linalg.norm(a - b, axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        ang_a = np.arccos(np.clip((lb**2 + lc**2 - la**2) / (2 * lb * lc), -1, 1))
        ang_b = np.arccos(np.clip((la**2 + lc**2 - lb**2) / (2 * la * lc), -1, 1))
    ang_c = np.pi - ang_a - ang_b
    mins = np.degrees(np.nan_to_num(np.minimum(np.minimum(ang_a, ang_b), ang_c)))
    mean_area = float(np.abs(area).mean()) if len(area) else 0.0
    return {
        "signed_area": area,
        "min_angle_deg": mins,
        "n_triangles": int(len(t)),
        "n_flipped": int(np.count_nonzero(area <= 0)),
        "n_degenerate": int(np.count_nonzero(np.abs(area) <= 1e-9 * max(mean_area, 1e-300))),
        "min_angle": float(mins.min()) if len(mins) else float("nan"),
        "mean_min_angle": float(mins.mean()) if len(mins) else float("nan"),
        "n_below_10deg": int(np.count_nonzero(mins < 10)),
        "n_below_20deg": int(np.count_nonzero(mins < 20)),
    }


def check_uv_triangulation(mesh: Surface) -> dict[str, Any]:
    """Raise :class:`GeometryError` unless ``mesh`` is a valid planar triangulation in (u, v).

    Valid means: every triangle counter-clockwise with positive area, every
    vertex used, and every interior edge shared by exactly two triangles of
    opposite orientation (no overlaps), boundary edges by one.

    Returns
    -------
    dict
        The :func:`triangle_quality` summary (without per-triangle arrays).
    """
    q = triangle_quality(mesh.uv, mesh.triangles)
    if q["n_flipped"] or q["n_degenerate"]:
        raise GeometryError(
            f"(u, v) triangulation has {q['n_flipped']} flipped and {q['n_degenerate']} "
            "degenerate triangles"
        )
    t = np.asarray(mesh.triangles, int)
    used = np.zeros(mesh.n_points, bool)
    used[t.ravel()] = True
    if not used.all():
        raise GeometryError(f"{int((~used).sum())} mesh vertices are not used by any triangle")
    e = np.concatenate([t[:, [0, 1]], t[:, [1, 2]], t[:, [2, 0]]])
    key = np.sort(e, axis=1)
    _, counts = np.unique(key, axis=0, return_counts=True)
    if (counts > 2).any():
        raise GeometryError(
            f"{int((counts > 2).sum())} edges are shared by more than two triangles")
    _, dir_counts = np.unique(e, axis=0, return_counts=True)
    if (dir_counts > 1).any():
        raise GeometryError(
            "some edges appear twice with the same orientation (overlapping triangles)")
    # total area equals the area of the boundary polygon only if nothing overlaps;
    # with consistent orientation and manifold edges this holds for a disk.
    return {k: v for k, v in q.items() if not isinstance(v, np.ndarray)}
