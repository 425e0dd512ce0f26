"""Force-vector preview and activation area of muscles as poly data (seed sec. 6)."""

from __future__ import annotations

import os

import numpy as np

from ..model import Surface
from ._definitions import Muscle
from ._model import Fibres, MuscleField, make_fibres, muscle_forces

__all__ = ["muscle_preview_arrays", "write_muscle_preview"]


def _ring(m: Muscle, n: int = 48) -> np.ndarray:
    th = np.linspace(0, 2 * np.pi, n, endpoint=False)
    if m.half:
        sgn = 1.0 if m.side == "l" else -1.0
        th = np.linspace(-0.5 * np.pi, 0.5 * np.pi, n // 2 + 1)
        e1 = m.axes[0] * (1.0 if sgn * m.axes[0][0] >= 0 else -1.0)
        pts = m.centre + np.cos(th)[:, None] * m.semi_axes[0] * e1 \
            + np.sin(th)[:, None] * m.semi_axes[1] * m.axes[1]
        return pts
    return m.centre + np.cos(th)[:, None] * m.semi_axes[0] * m.axes[0] \
        + np.sin(th)[:, None] * m.semi_axes[1] * m.axes[1]


def muscle_preview_arrays(muscles: dict[str, Muscle], surface: Surface, *,
                          activations: dict[str, float] | None = None, skull=None,
                          fibres: dict[str, Fibres] | None = None,
                          tangential: bool = True,
                          fields: dict[str, MuscleField] | None = None) -> dict:
    """Arrays of a preview: the skin with forces and activation areas, plus fibre lines.

    Parameters
    ----------
    muscles : dict name -> Muscle
    surface : Surface
    activations : dict name -> float, optional
        Contractions (default 1 for every muscle).
    skull : BoneSurfaces, optional
        For fibre generation (origin snap).
    fibres : dict name -> Fibres, optional
        Precomputed fibres.
    fields : dict name -> MuscleField, optional
        Precomputed fibres, forces and areas (:func:`muscle_fields`, same
        ``tangential``); used instead of computing them again.

    Returns
    -------
    dict
        Keyword arguments of :func:`pipeline.io.polydata_from_arrays`: ``points``
        (skin nodes, then fibre ends / ring points), ``triangles``, ``lines``
        (fibres and sphincter rings), ``point_data`` with ``force`` (N, 3) N,
        ``activation`` (max over the muscles' areas, [0, 1]),
        ``activation_<muscle>`` per muscle, and ``muscle_id`` (-1 on the skin);
        ``field_data`` ``muscles`` (names in id order).
    """
    acts = {n: 1.0 for n in muscles} if activations is None else dict(activations)
    n = surface.n_points
    force = np.zeros((n, 3))
    area = np.zeros(n)
    per: dict[str, np.ndarray] = {}
    extra_pts, lines, ids = [], [], []
    offset = n
    names = list(acts)
    for k, name in enumerate(names):
        m = muscles[name]
        field = (fields or {}).get(name)
        fib = None
        if m.type == "linear":
            fib = field.fibres if field is not None else (fibres or {}).get(name) or \
                make_fibres(m, surface, None if skull is None else skull.get(m.bone, name))
            seg = np.stack([fib.origins, fib.insertions], 1).reshape(-1, 3)
            extra_pts.append(seg)
            lines.append(offset + np.arange(len(seg)).reshape(-1, 2))
        else:
            ring = _ring(m)
            extra_pts.append(ring)
            idx = offset + np.arange(len(ring))
            closed = not m.half
            nxt = np.roll(idx, -1) if closed else idx[1:]
            lines.append(np.stack([idx[: len(nxt)], nxt], 1))
        ids.append(np.full(len(extra_pts[-1]), k))
        offset += len(extra_pts[-1])
        if field is not None:
            f, w = float(acts[name]) * field.forces, field.area
        else:
            f, w = muscle_forces(m, surface, fibres=fib, tangential=tangential,
                                 activation=float(acts[name]), return_weights=True)
        force += f
        area = np.maximum(area, w)
        per[f"activation_{name}"] = w
    pts = np.concatenate([surface.points, *extra_pts]) if extra_pts else surface.points
    total = len(pts)

    def pad(a):
        a = np.asarray(a, dtype=np.float64)
        return np.concatenate([a, np.zeros((total - n,) + a.shape[1:])])

    pd = {"force": pad(force), "activation": pad(area)}
    pd.update({k: pad(v) for k, v in per.items()})
    pd["muscle_id"] = np.concatenate([np.full(n, -1), *ids]).astype(np.int32)
    return {"points": pts, "triangles": surface.surface_triangles,
            "lines": np.concatenate(lines) if lines else None,
            "point_data": pd, "field_data": {"muscles": names}}


def write_muscle_preview(path: str | os.PathLike, muscles: dict[str, Muscle],
                         surface: Surface, **kw):
    """Write :func:`muscle_preview_arrays` as a ``.vtp`` (ParaView: Glyph on ``force``,
    colour by ``activation``)."""
    from ..io import write_vtp

    a = muscle_preview_arrays(muscles, surface, **kw)
    pts = a.pop("points")
    return write_vtp(pts, path, **a)
