"""Offscreen pictures of composed expressions (VTK rendering)."""

from __future__ import annotations

from ._render import save_window_png, shaded_mapper

__all__ = ["render_expressions"]


def render_expressions(lib, path, *, expressions=None, size=(1500, 1000), colour_mm=None):
    """Offscreen pictures of composed expressions, one panel each, coloured by |displacement|.

    Parameters
    ----------
    lib : pipeline.facs.AULibrary
        With render triangles.
    path : path-like
        Output ``.png`` (written atomically).
    expressions : list of (title, aus, emotions), optional
        Default: the rest face and the six emotions at full intensity.
    size : (int, int)
        Picture size in pixels.
    colour_mm : float, optional
        Displacement (mm) at the top of the colour scale; default the largest.

    Returns
    -------
    Path
    """

    import numpy as np
    import vtkmodules.vtkRenderingFreeType  # noqa: F401 - text actors
    import vtkmodules.vtkRenderingOpenGL2  # noqa: F401 - registers the OpenGL backend
    from vtkmodules.vtkCommonCore import vtkLookupTable
    from vtkmodules.vtkRenderingCore import (
        vtkActor,
        vtkRenderer,
        vtkRenderWindow,
        vtkTextActor,
    )

    from ..errors import InputError
    from ..facs import EMOTIONS
    from ..io import polydata_from_arrays

    if lib.triangles is None:
        raise InputError("render_expressions: the library has no render triangles")
    if expressions is None:
        expressions = [("rest", None, None)] + [(e, None, {e: 1.0}) for e in EMOTIONS
                                                 if e in lib.names]
    faces = []
    for title, aus, emotions in expressions:
        pts = lib.compose(aus, emotions).astype(float)
        faces.append((title, pts, np.linalg.norm(pts - lib.x0, axis=1)))
    top = colour_mm or max(float(f[2].max()) for f in faces) or 1.0
    n = len(faces)
    cols = min(4, n)
    rows = -(-n // cols)
    win = vtkRenderWindow()
    win.SetOffScreenRendering(1)
    win.SetSize(*size)
    centre = lib.x0.mean(0)
    # skin colour at rest, to deep red at ``top`` mm
    lut = vtkLookupTable()
    lut.SetNumberOfTableValues(256)
    for i in range(256):
        t = i / 255.0
        lut.SetTableValue(i, 0.90 - 0.35 * t, 0.76 - 0.70 * t, 0.66 - 0.56 * t, 1.0)
    lut.Build()
    for k in range(n, rows * cols):  # empty panels stay white
        r, c = divmod(k, cols)
        blank = vtkRenderer()
        blank.SetViewport(c / cols, 1 - (r + 1) / rows, (c + 1) / cols, 1 - r / rows)
        blank.SetBackground(1.0, 1.0, 1.0)
        win.AddRenderer(blank)
    for k, (title, pts, mag) in enumerate(faces):
        poly = polydata_from_arrays(pts, triangles=lib.triangles, point_data={"mm": mag})
        mapper = shaded_mapper(poly)
        mapper.SetScalarModeToUsePointFieldData()
        mapper.SelectColorArray("mm")
        mapper.SetLookupTable(lut)
        mapper.SetScalarRange(0.0, top)
        actor = vtkActor()
        actor.SetMapper(mapper)
        r, c = divmod(k, cols)
        ren = vtkRenderer()
        ren.SetViewport(c / cols, 1 - (r + 1) / rows, (c + 1) / cols, 1 - r / rows)
        ren.SetBackground(1.0, 1.0, 1.0)
        ren.AddActor(actor)
        text = vtkTextActor()
        text.SetInput(f"{title}  (max {mag.max():.1f} mm)")
        text.GetTextProperty().SetColor(0.1, 0.1, 0.1)
        text.GetTextProperty().SetFontSize(16)
        text.SetPosition(8, 8)
        ren.AddViewProp(text)
        cam = ren.GetActiveCamera()
        cam.SetFocalPoint(*centre)
        cam.SetPosition(*(centre + np.array([0.0, -600.0, 0.0])))  # LPS: the face looks to -y
        cam.SetViewUp(0.0, 0.0, 1.0)
        ren.ResetCamera()
        win.AddRenderer(ren)
    return save_window_png(win, path)
