"""Pictures: offscreen renders of the face, the skull and expressions (VTK rendering).

Drawn only by the chain and the command line (the layer above the stages), never by a
stage itself; the VTK adapters re-export them for ParaView users.
"""

from ._expressions import render_expressions
from ._render import render_face_and_skull, save_window_png

__all__ = ["render_expressions", "render_face_and_skull", "save_window_png"]
