"""Offscreen scenes of the head with pyvista over VTK: standard views, colour maps, bars.

One :class:`Scene` holds the layers (surfaces with a colour or a scalar map) and renders
them from any of the :data:`STANDARD_VIEWS`, always with the same orthographic camera
frame (focal point and scale from a reference point set, e.g. the pre-operative face)
and the same light kit, so that pictures before and after an operation compare pixel
for pixel. Images are RGB ``uint8`` arrays; :func:`png_bytes` and :func:`jpeg_bytes`
encode them.
"""

from __future__ import annotations

import io
import os
from dataclasses import dataclass

import numpy as np

__all__ = ["STANDARD_VIEWS", "Layer", "Scene", "View", "is_blank", "jpeg_bytes", "png_bytes",
           "skin_to_red", "view"]

SKIN = (0.87, 0.68, 0.58)
BONE = (0.93, 0.91, 0.82)


def skin_to_red():
    """A sequential colour map from the skin colour (0) through to deep red (1): an
    expression's displacement reads as the face flushing where it moves."""
    from matplotlib.colors import LinearSegmentedColormap

    return LinearSegmentedColormap.from_list(
        "facefem_skin", [(0.90, 0.76, 0.66), (0.84, 0.47, 0.35), (0.55, 0.06, 0.10)])


@dataclass(frozen=True)
class View:
    """A camera direction in LPS: ``direction`` from the focal point towards the camera."""

    name: str
    title: str
    direction: tuple[float, float, float]
    up: tuple[float, float, float]


_S = float(np.sqrt(0.5))
#: The standard clinical views (LPS: the face looks to -y, +x is the patient's left).
STANDARD_VIEWS = (
    View("frontal", "Frontal", (0.0, -1.0, 0.0), (0.0, 0.0, 1.0)),
    View("right_profile", "Right profile", (-1.0, 0.0, 0.0), (0.0, 0.0, 1.0)),
    View("left_profile", "Left profile", (1.0, 0.0, 0.0), (0.0, 0.0, 1.0)),
    View("three_quarter", "Right three-quarter", (-_S, -_S, 0.0), (0.0, 0.0, 1.0)),
    # from below and in front of the chin; the nose points up in the picture
    View("worms_eye", "Worm's-eye", (0.0, -0.45, -0.893), (0.0, -0.893, 0.45)),
)


def _label_format(clim) -> str:
    """Colour-bar labels with enough decimals that its five labels differ."""
    span = 2.0 if clim is None else abs(float(clim[1]) - float(clim[0]))
    return "%.1f" if span >= 2.0 else "%.2f" if span >= 0.2 else "%.3f"


def view(name: str) -> View:
    """The standard view called ``name``."""
    for v in STANDARD_VIEWS:
        if v.name == name:
            return v
    raise KeyError(f"no standard view {name!r}; choose from "
                   f"{', '.join(v.name for v in STANDARD_VIEWS)}")


@dataclass
class Layer:
    """One surface of a scene: a plain colour, or ``scalars`` per point through ``cmap``
    over ``clim`` (with a colour bar titled ``bar_title`` when given)."""

    points: np.ndarray
    triangles: np.ndarray
    color: tuple[float, float, float] = SKIN
    opacity: float = 1.0
    scalars: np.ndarray | None = None
    cmap: object = "viridis"
    clim: tuple[float, float] | None = None
    bar_title: str | None = None
    #: colours of point labels: interpolated between points as colours, not as values (a
    #: value between two labels would show a third label's colour)
    categorical: bool = False


def _offscreen_window() -> None:
    # without an X display VTK's default window would try X first and warn; EGL is the
    # wheel's offscreen path (ParaView's own VTK is never used here)
    if not os.environ.get("DISPLAY"):
        os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")


class Scene:
    """Layers rendered offscreen from standard views with a fixed camera frame.

    Parameters
    ----------
    frame : (N, 3) array_like
        Points that fix the focal point (their bounding-box centre) and the scale: the
        same in every view, their largest extent over the standard views fills ``fill``
        of the picture.
    size : (int, int)
        Picture width and height in pixels.
    fill : float
        Fraction of the picture the frame spans.
    fit : sequence of View
        The views whose extents of the frame set the scale (default every standard view,
        so that one scale serves them all).
    """

    def __init__(self, frame, *, size: tuple[int, int] = (360, 400), fill: float = 0.92,
                 fit=STANDARD_VIEWS):
        frame = np.asarray(frame, float).reshape(-1, 3)
        lo, hi = frame.min(0), frame.max(0)
        self.centre = 0.5 * (lo + hi)
        self.radius = 0.5 * float(np.linalg.norm(hi - lo)) or 1.0
        self.size = (int(size[0]), int(size[1]))
        # half the picture height (world units) that holds the frame in every view
        aspect = self.size[0] / self.size[1]
        half = 1e-6
        q = frame - self.centre
        for v in fit:
            d = np.asarray(v.direction, float) / np.linalg.norm(v.direction)
            up = np.asarray(v.up, float) - np.dot(v.up, d) * d
            up /= np.linalg.norm(up)
            right = np.cross(d, up)
            half = max(half, float(np.abs(q @ up).max()),
                       float(np.abs(q @ right).max()) / aspect)
        self.half_height = half
        self.fill = float(fill)
        self.layers: list[Layer] = []

    def add(self, layer: Layer) -> Scene:
        self.layers.append(layer)
        return self

    # one plotter for every render of the scene: building one costs more than a render
    def _plotter(self):
        if getattr(self, "_pl", None) is not None:
            return self._pl
        _offscreen_window()
        import pyvista as pv

        pl = pv.Plotter(off_screen=True, window_size=list(self.size), lighting="light kit")
        pl.set_background("white")
        # translucent layers: VTK's default order-independent transparency (pyvista's depth
        # peeling draws nothing of them under EGL with llvmpipe)
        self._meshes, self._actors = [], []
        bar_done = False
        for layer in self.layers:
            mesh = pv.PolyData.from_regular_faces(np.asarray(layer.points, float),
                                                  np.asarray(layer.triangles, np.int64))
            _set_normals(mesh, layer)
            kw: dict = {"smooth_shading": False, "opacity": layer.opacity,
                        "specular": 0.15, "diffuse": 0.85, "ambient": 0.12}
            if layer.scalars is not None:
                mesh.point_data["value"] = np.asarray(layer.scalars, float)
                show_bar = bool(layer.bar_title) and not bar_done
                kw.update(scalars="value", cmap=layer.cmap, clim=layer.clim,
                          show_scalar_bar=show_bar,
                          interpolate_before_map=not layer.categorical)
                if show_bar:
                    kw["scalar_bar_args"] = {
                        "title": layer.bar_title, "vertical": True, "color": "black",
                        "position_x": 0.80, "position_y": 0.12, "width": 0.1,
                        "height": 0.76, "title_font_size": 14, "label_font_size": 12,
                        "n_labels": 5, "fmt": _label_format(layer.clim),
                        "font_family": "arial"}
                    bar_done = True
            else:
                kw["color"] = layer.color
            actor = pl.add_mesh(mesh, **kw)
            actor.prop.interpolation = "gouraud"  # shaded with the point normals set here
            self._actors.append(actor)
            self._meshes.append(mesh)
        self._pl = pl
        return pl

    def update(self, index: int = 0, *, points=None, scalars=None, color=None) -> Scene:
        """Change layer ``index`` in place (its triangles stay): new points, new scalars
        (the colour range stays), or a new plain colour; the next render shows it."""
        layer = self.layers[index]
        if points is not None:
            layer.points = np.asarray(points, float)
        if scalars is not None:
            layer.scalars = np.asarray(scalars, float)
        if color is not None:
            layer.color = tuple(color)
        if getattr(self, "_pl", None) is not None:
            mesh = self._meshes[index]
            if points is not None:
                mesh.points = layer.points
                _set_normals(mesh, layer)
            if scalars is not None:
                mesh.point_data["value"] = layer.scalars
            if color is not None:
                self._actors[index].prop.color = layer.color
        return self

    def render(self, views=STANDARD_VIEWS) -> dict[str, np.ndarray]:
        """One RGB picture per view (name -> (H, W, 3) uint8)."""
        pl = self._plotter()
        out = {}
        for v in views:
            d = np.asarray(v.direction, float)
            d /= np.linalg.norm(d)
            pl.camera_position = [tuple(self.centre + 4.0 * self.radius * d),
                                  tuple(self.centre), tuple(v.up)]
            cam = pl.camera
            cam.parallel_projection = True
            cam.parallel_scale = self.half_height / self.fill
            pl.renderer.ResetCameraClippingRange()
            pl.render()  # screenshot() alone returns the cached first image
            out[v.name] = np.asarray(pl.screenshot(return_img=True))[..., :3].copy()
        return out

    def close(self) -> None:
        if getattr(self, "_pl", None) is not None:
            self._pl.close()
            self._pl = None

    def __enter__(self) -> Scene:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _set_normals(mesh, layer: Layer) -> None:
    """Area-weighted point normals of the layer's points (smooth shading that follows
    every :meth:`Scene.update` of the points)."""
    from vtkmodules.util.numpy_support import numpy_to_vtk

    from ..geometry import vertex_normals

    n = vertex_normals(np.asarray(layer.points, float), np.asarray(layer.triangles, np.int64),
                       degenerate="zero")
    arr = numpy_to_vtk(np.ascontiguousarray(n, dtype=np.float32), deep=True)
    arr.SetName("Normals")
    mesh.GetPointData().SetNormals(arr)
    mesh.Modified()


def png_bytes(image: np.ndarray) -> bytes:
    """PNG encoding of an RGB(A) ``uint8`` image."""
    from PIL import Image

    buf = io.BytesIO()
    Image.fromarray(np.ascontiguousarray(image)).save(buf, format="PNG", optimize=False)
    return buf.getvalue()


def jpeg_bytes(image: np.ndarray, *, quality: int = 92) -> bytes:
    """JPEG encoding of an RGB ``uint8`` render (a shaded surface compresses 3-4 times
    better than as PNG, and a PDF embeds it as it is)."""
    from PIL import Image

    buf = io.BytesIO()
    Image.fromarray(np.ascontiguousarray(image[..., :3])).save(buf, format="JPEG",
                                                                 quality=int(quality))
    return buf.getvalue()


def is_blank(image: np.ndarray, *, min_std: float = 2.0) -> bool:
    """True when an image is (nearly) one colour: a render that showed nothing."""
    return float(np.asarray(image, float).std()) < min_std
