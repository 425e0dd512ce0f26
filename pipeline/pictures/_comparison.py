"""The picture of a comparison (``facefem compare``): the aesthetic units and the signed
distance of the predicted face to the target, with a colour bar and the unit table."""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from ._expressions import _font
from ._render import save_png
from ._scene import Layer, Scene, view

__all__ = ["render_comparison"]

#: One colour per unit code (0 none ... 7 right cheek).
UNIT_COLOURS = ((0.80, 0.80, 0.80), (0.55, 0.71, 0.85), (0.99, 0.75, 0.44),
                (0.90, 0.45, 0.45), (0.70, 0.30, 0.55), (0.55, 0.78, 0.50),
                (0.98, 0.90, 0.55), (0.60, 0.85, 0.80))


def panel_sheet(panels, panel: tuple[int, int], title: str, below: int, *, head: int = 34):
    """A white sheet with the title, the rendered ``panels`` ((caption, image) pairs) side
    by side with their captions, and ``below`` pixels of room under them; (image, draw)."""
    from PIL import Image, ImageDraw

    font, small = _font(17), _font(14)
    canvas = Image.new("RGB", (panel[0] * len(panels), head + panel[1] + 26 + below), "white")
    draw = ImageDraw.Draw(canvas)
    draw.text((10, 8), title, fill=(20, 20, 20), font=font)
    for k, (cap, img) in enumerate(panels):
        canvas.paste(Image.fromarray(img), (k * panel[0], head))
        draw.text((k * panel[0] + 10, head + panel[1] + 4), cap, fill=(40, 40, 40), font=small)
    return canvas, draw


def render_comparison(points, triangles, signed_distance, unit, path: str | os.PathLike, *,
                      unit_names: Sequence[str], table: Mapping[str, Mapping] | None = None,
                      title: str = "", clim_mm: float | None = None,
                      panel: tuple[int, int] = (420, 470)) -> Path:
    """Three panels (units, distance from the front, distance from the right) and a table.

    Parameters
    ----------
    points : (N, 3) array_like
        The predicted face, LPS mm.
    triangles : (T, 3) int array_like
    signed_distance : (N,) array_like
        mm; NaN (no target) is drawn grey.
    unit : (N,) int array_like
        0 none, 1.. the units of ``unit_names``.
    path : path-like
        Output ``.png`` (atomic).
    unit_names : sequence of str
        The names of the codes 1, 2, ...
    table : mapping unit -> numbers, optional
        Rows under the panels: mean, RMS, 90th percentile, % < 1 / 2 mm, points.
    clim_mm : float, optional
        The colour scale is -clim..+clim (default: the 98th percentile of |d| in the units,
        at least 2 mm, the usual clinical threshold, so that a small difference looks small).
    """
    from matplotlib.colors import ListedColormap

    pts = np.asarray(points, float)
    tris = np.asarray(triangles, np.int64)
    d = np.asarray(signed_distance, float)
    u = np.asarray(unit, np.int64)
    if clim_mm is None:
        finite = np.abs(d[(u > 0) & np.isfinite(d)])
        clim_mm = max(float(np.percentile(finite, 98)) if len(finite) else 0.0, 2.0)
    front, side = view("frontal"), view("right_profile")
    panels = []
    n_units = len(unit_names)
    with Scene(pts, size=panel, fit=[front, side], fill=0.86) as sc:
        sc.add(Layer(pts, tris, scalars=u.astype(float),
                     cmap=ListedColormap(UNIT_COLOURS[:n_units + 1]), clim=(-0.5, n_units + 0.5),
                     categorical=True))
        panels.append(("aesthetic units", sc.render([front])["frontal"]))
    with Scene(pts, size=panel, fit=[front, side], fill=0.86) as sc:
        sc.add(Layer(pts, tris, scalars=d, cmap="RdBu_r", clim=(-clim_mm, clim_mm),
                     bar_title="d (mm)"))
        imgs = sc.render([front, side])
        panels.append(("signed distance, frontal", imgs["frontal"]))
        panels.append(("signed distance, right profile", imgs["right_profile"]))

    small = _font(14)
    head = 34
    rows = list((table or {}).items())
    row_h = 20
    legend_h = 24
    table_h = (len(rows) + 2) * row_h + 10 if rows else 0
    canvas, draw = panel_sheet(panels, panel, title, legend_h + table_h, head=head)
    # the units' colour key
    x, y = 10, head + panel[1] + 26
    for code, name in enumerate(unit_names, start=1):
        col = tuple(int(255 * c) for c in UNIT_COLOURS[code])
        draw.rectangle((x, y + 3, x + 14, y + 17), fill=col, outline=(90, 90, 90))
        label = name.replace("_", " ")
        draw.text((x + 19, y + 2), label, fill=(30, 30, 30), font=small)
        x += 30 + int(draw.textlength(label, font=small))
    draw.text((x + 10, y + 2), "grey in the distance panels: no target there",
              fill=(90, 90, 90), font=small)
    if rows:
        cols = [("unit", 10), ("mean", 170), ("RMS", 260), ("P90 |d|", 350), ("max |d|", 450),
                ("< 1 mm", 550), ("< 2 mm", 650), ("points", 750)]
        y = head + panel[1] + 26 + legend_h + 6
        for name, cx in cols:
            draw.text((cx, y), name + (" (mm)" if name in ("mean", "RMS") else ""),
                      fill=(20, 20, 20), font=small)
        for r, (name, s) in enumerate(rows, start=1):
            yy = y + r * row_h

            def f(key, fmt, s=s):
                v = s.get(key)
                return "-" if v is None else fmt.format(v)

            vals = [name.replace("_", " "), f("mean_mm", "{:+.2f}"), f("rms_mm", "{:.2f}"),
                    f("p90_abs_mm", "{:.2f}"), f("max_abs_mm", "{:.2f}"),
                    f("under_1mm_pct", "{:.0f} %"), f("under_2mm_pct", "{:.0f} %"),
                    f("points", "{:d}")]
            for (_, cx), text in zip(cols, vals, strict=True):
                draw.text((cx, yy), text, fill=(40, 40, 40), font=small)
    return save_png(np.asarray(canvas), path)
