"""The picture of uncertainty bands (``facefem uncertainty``): the 90 % band of the
post-operative face (front and right profile) and of its smile, with colour bars and the
per-unit table."""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from ._comparison import panel_sheet
from ._expressions import _font
from ._render import save_png
from ._scene import Layer, Scene, view

__all__ = ["render_uncertainty"]


def render_uncertainty(points, triangles, postop_band, path: str | os.PathLike, *,
                       smile_band=None, table: Mapping[str, Mapping] | None = None,
                       smile_table: Mapping[str, Mapping] | None = None, title: str = "",
                       panel: tuple[int, int] = (420, 470)) -> Path:
    """Panels of the 90 % band (mm) on the face and a table of the units.

    Parameters
    ----------
    points : (N, 3) array_like
        The nominal post-operative face, LPS mm.
    triangles : (T, 3) int array_like
    postop_band, smile_band : (N,) array_like
        The 90 % band of the post-operative face and (optional) of its smile, mm.
    table, smile_table : mapping unit -> numbers, optional
        ``band90_mean_mm``, ``band90_max_mm``, ``std_max_mm`` per unit.
    """

    pts = np.asarray(points, float)
    tris = np.asarray(triangles, np.int64)
    front, side = view("frontal"), view("right_profile")
    panels = []

    def clim(band):
        b = np.asarray(band, float)
        return max(float(np.percentile(b, 99)), 0.1)

    with Scene(pts, size=panel, fit=[front, side], fill=0.86) as sc:
        c = clim(postop_band)
        sc.add(Layer(pts, tris, scalars=np.asarray(postop_band, float), cmap="magma_r",
                     clim=(0.0, c), bar_title="band (mm)"))
        imgs = sc.render([front, side])
        panels.append(("post-operative face, 90 % band, frontal", imgs["frontal"]))
        panels.append(("post-operative face, right profile", imgs["right_profile"]))
    if smile_band is not None:
        with Scene(pts, size=panel, fit=[front, side], fill=0.86) as sc:
            sc.add(Layer(pts, tris, scalars=np.asarray(smile_band, float), cmap="magma_r",
                         clim=(0.0, clim(smile_band)), bar_title="band (mm)"))
            panels.append(("post-operative smile, 90 % band", sc.render([front])["frontal"]))

    small = _font(14)
    head, row_h = 34, 20
    rows = list((table or {}).items())
    table_h = (len(rows) + 2) * row_h + 10 if rows else 0
    canvas, draw = panel_sheet(panels, panel, title, table_h, head=head)
    if rows:
        cols = [("unit", 10), ("face: band mean", 150), ("band max", 290), ("SD max", 390),
                ("smile: band mean", 500), ("band max", 650)]
        y = head + panel[1] + 26 + 6
        for name, cx in cols:
            draw.text((cx, y), name, fill=(20, 20, 20), font=small)
        draw.text((760, y), "mm; band: 5th-95th percentile along the normal",
                  fill=(90, 90, 90), font=small)
        for r, (name, s) in enumerate(rows, start=1):
            sm = (smile_table or {}).get(name, {})
            vals = [name.replace("_", " "), f"{s['band90_mean_mm']:.2f}",
                    f"{s['band90_max_mm']:.2f}", f"{s['std_max_mm']:.2f}",
                    f"{sm['band90_mean_mm']:.2f}" if sm else "-",
                    f"{sm['band90_max_mm']:.2f}" if sm else "-"]
            for (_, cx), text in zip(cols, vals, strict=True):
                draw.text((cx, y + r * row_h), text, fill=(40, 40, 40), font=small)
    return save_png(np.asarray(canvas), path)
