"""The picture of a fit to landmarks (``facefem fit MODEL LANDMARKS``): the fitted face
coloured by how far the fit moves it, with a colour bar, and the landmarks' residuals.

A fit to a surface is drawn as a comparison (:func:`render_comparison` of the fitted
face against the target); landmarks give no distance per vertex, so this shows what
the fitted weights do and how close each landmark came.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from ._expressions import _font
from ._render import save_png
from ._scene import Layer, Scene, view

__all__ = ["render_fit_landmarks"]


def render_fit_landmarks(points, triangles, displacement, path: str | os.PathLike, *,
                         residuals: Mapping[str, Mapping[str, float]] | None = None,
                         title: str = "", panel: tuple[int, int] = (420, 470)) -> Path:
    """Two panels (frontal, right profile) of the fitted face coloured by |displacement|
    and a table of the landmarks' distances to the target before and after the fit.

    Parameters
    ----------
    points : (N, 3) array_like
        The fitted face, LPS mm.
    triangles : (T, 3) int array_like
    displacement : (N, 3) array_like
        Fitted minus rest, mm.
    path : path-like
        Output ``.png`` (atomic).
    residuals : mapping landmark -> {"before_mm", "after_mm"}, optional
    title : str
    panel : (int, int)
        Size of one panel, pixels.
    """
    from PIL import Image, ImageDraw

    pts = np.asarray(points, float)
    mag = np.linalg.norm(np.asarray(displacement, float), axis=1)
    top = max(float(np.percentile(mag, 99.5)) if len(mag) else 0.0, 1.0)
    front, side = view("frontal"), view("right_profile")
    with Scene(pts, size=panel, fit=[front, side], fill=0.86) as sc:
        sc.add(Layer(pts, np.asarray(triangles, np.int64), scalars=mag, cmap="magma_r",
                     clim=(0.0, top), bar_title="|d| (mm)"))
        imgs = sc.render([front, side])
    font, small = _font(17), _font(14)
    head, row_h = 34, 20
    rows = list((residuals or {}).items())
    per_col = max(1, -(-len(rows) // 2))
    table_h = (per_col + 1) * row_h + 10 if rows else 0
    w, h = 2 * panel[0], head + panel[1] + 26 + table_h
    canvas = Image.new("RGB", (w, h), "white")
    draw = ImageDraw.Draw(canvas)
    draw.text((10, 8), title, fill=(20, 20, 20), font=font)
    for k, (cap, name) in enumerate((("fitted face: motion from rest, frontal", "frontal"),
                                     ("right profile", "right_profile"))):
        canvas.paste(Image.fromarray(imgs[name]), (k * panel[0], head))
        draw.text((k * panel[0] + 10, head + panel[1] + 4), cap, fill=(40, 40, 40),
                  font=small)
    y0 = head + panel[1] + 26
    for c in range(2 if rows else 0):
        x = 10 + c * panel[0]
        draw.text((x, y0), "landmark", fill=(20, 20, 20), font=small)
        draw.text((x + 190, y0), "before (mm)", fill=(20, 20, 20), font=small)
        draw.text((x + 300, y0), "after (mm)", fill=(20, 20, 20), font=small)
    for i, (name, r) in enumerate(rows):
        x, y = 10 + (i // per_col) * panel[0], y0 + (i % per_col + 1) * row_h
        b, a = r.get("before_mm"), r.get("after_mm")
        draw.text((x, y), name.replace("_", " "), fill=(40, 40, 40), font=small)
        draw.text((x + 190, y), "-" if b is None else f"{b:.2f}", fill=(40, 40, 40), font=small)
        draw.text((x + 300, y), "-" if a is None else f"{a:.2f}", fill=(40, 40, 40), font=small)
    return save_png(np.asarray(canvas), path)
