"""Pictures: offscreen renders of the face, the skull and expressions, and plots.

:class:`Scene` (pyvista over VTK) renders surfaces from the :data:`STANDARD_VIEWS` with
one camera frame and light kit; :func:`profile_overlay_png` (matplotlib) draws profiles;
:func:`render_comparison` draws a comparison's units and signed distance (and a fit to a
surface), :func:`render_fit_landmarks` a fit to landmarks.
Drawn only by the chain, the report and the command line (the layer above the stages),
never by a stage itself; the VTK adapters re-export them for ParaView users.
"""

from ._comparison import render_comparison
from ._expressions import render_expressions
from ._fit import render_fit_landmarks
from ._plots import profile_overlay_png
from ._render import render_face_and_skull, save_png, save_window_png
from ._scene import (
    BONE,
    SKIN,
    STANDARD_VIEWS,
    Layer,
    Scene,
    View,
    is_blank,
    jpeg_bytes,
    png_bytes,
    skin_to_red,
    view,
)
from ._uncertainty import render_uncertainty

__all__ = ["BONE", "SKIN", "STANDARD_VIEWS", "Layer", "Scene", "View", "is_blank",
           "jpeg_bytes", "png_bytes", "profile_overlay_png", "render_comparison",
           "render_uncertainty", "render_expressions", "render_face_and_skull",
           "render_fit_landmarks", "save_png",
           "save_window_png", "skin_to_red", "view"]
