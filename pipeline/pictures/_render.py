"""Offscreen pictures of the face and the skull (VTK rendering)."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["render_face_and_skull", "save_window_png"]


def shaded_mapper(poly: Any):
    """A mapper of ``poly`` with smooth point normals (no feature-edge splitting)."""
    from vtkmodules.vtkFiltersCore import vtkPolyDataNormals
    from vtkmodules.vtkRenderingCore import vtkPolyDataMapper

    from ..io import run_algorithm

    nf = vtkPolyDataNormals()
    nf.SetInputData(poly)
    nf.SplittingOff()
    mapper = vtkPolyDataMapper()
    mapper.SetInputData(run_algorithm(nf))
    return mapper


def _actor(mesh: Any, color: tuple[float, float, float], opacity: float = 1.0):
    from vtkmodules.vtkRenderingCore import vtkActor

    from ..io import polydata_from_arrays

    mapper = shaded_mapper(polydata_from_arrays(mesh.points, triangles=mesh.triangles))
    mapper.ScalarVisibilityOff()
    actor = vtkActor()
    actor.SetMapper(mapper)
    actor.GetProperty().SetColor(*color)
    actor.GetProperty().SetOpacity(opacity)
    return actor


def render_face_and_skull(
    face: Any, skull: Any, path: str | os.PathLike, *, size: tuple[int, int] = (1200, 600)
) -> Path:
    """Render the face (left: front view, semi-transparent over the skull) and the skull
    alone (right: three-quarter view from the patient's left) into a PNG, offscreen.

    Parameters
    ----------
    face, skull : pipeline.model.Surface
        World (LPS) meshes.
    path : path-like
        Output ``.png`` (written atomically).
    """
    import vtkmodules.vtkRenderingOpenGL2  # noqa: F401 - registers the OpenGL backend
    from vtkmodules.vtkRenderingCore import vtkRenderer, vtkRenderWindow


    win = vtkRenderWindow()
    win.SetOffScreenRendering(1)
    win.SetSize(*size)
    centre = np.asarray(face.points).mean(0)
    for i, view in enumerate(("front", "oblique")):
        ren = vtkRenderer()
        ren.SetViewport(0.5 * i, 0.0, 0.5 * (i + 1), 1.0)
        ren.SetBackground(1.0, 1.0, 1.0)
        if view == "front":
            ren.AddActor(_actor(skull, (0.93, 0.91, 0.82)))
            ren.AddActor(_actor(face, (0.87, 0.65, 0.55), 0.55))
        else:  # the skull alone
            ren.AddActor(_actor(skull, (0.93, 0.91, 0.82)))
        cam = ren.GetActiveCamera()
        cam.SetFocalPoint(*centre)
        # LPS: the face looks to -y, superior is +z
        d = np.array([0.0, -1.0, 0.0]) if view == "front" else np.array([0.7, -0.7, 0.15])
        cam.SetPosition(*(centre + 600.0 * d / np.linalg.norm(d)))
        cam.SetViewUp(0.0, 0.0, 1.0)
        ren.ResetCamera()
        win.AddRenderer(ren)
    return save_window_png(win, path)


def save_window_png(win, path) -> Path:
    """Render an offscreen ``vtkRenderWindow`` and write it as PNG (atomically); finalises it."""
    from vtkmodules.vtkIOImage import vtkPNGWriter
    from vtkmodules.vtkRenderingCore import vtkWindowToImageFilter

    from ..errors import OutputError
    from ..io import atomic_path, run_algorithm

    win.Render()
    grab = vtkWindowToImageFilter()
    grab.SetInput(win)
    grab.ReadFrontBufferOff()
    image = run_algorithm(grab)
    path = Path(path)
    with atomic_path(path) as tmp:
        w = vtkPNGWriter()
        w.SetFileName(str(tmp))
        w.SetInputData(image)
        w.Write()
    win.Finalize()
    if not path.is_file():
        raise OutputError(f"could not write {path}")
    return path
