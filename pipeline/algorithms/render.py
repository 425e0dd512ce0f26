"""Offscreen pictures, re-exported from :mod:`pipeline.pictures` for the adapter layer."""

from ..pictures import render_face_and_skull, save_window_png

__all__ = ["render_face_and_skull", "save_window_png"]
