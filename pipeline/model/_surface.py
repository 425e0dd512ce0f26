"""The one triangle-surface type of the model: face, skull and any mesh a stage hands on.

A :class:`Surface` holds (N, 3) points in LPS mm, (T, 3) triangles and named
arrays as VTK has them (point, cell and field data). What the stages need of
a surface is derived from them once and cached:

- ``uv``: the (u, v) parametrisation of a face (point data ``u``, ``v`` or
  ``uv``; mm), the plane of the FEM;
- ``landmarks``: the soft-tissue landmarks (field data ``landmarks``: name ->
  [x, y, z] or {"position": [x, y, z], ...});
- ``normals``, ``areas``: unit vertex normals and lumped nodal areas;
- :meth:`Surface.closest`: closest surface point, its distance, normal and
  (u, v).

Zero-area triangles (marching cubes collapses pinched voxel configurations
to a point) carry no surface: they stay in ``triangles`` (so meshes written
back are the meshes read), but no normal, area or closest point comes from
them (``surface_triangles``). Assigning ``points`` or ``triangles`` clears
what was derived from them.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from .. import geometry
from ..errors import InputError

__all__ = ["Surface", "landmarks_from_field"]


def landmarks_from_field(fd: Any) -> dict[str, np.ndarray]:
    """Landmarks from a field-data document: ``{name: [x, y, z]}`` or
    ``{name: {"position": [x, y, z], ...}}``; entries that are not three finite
    numbers are left out."""
    out: dict[str, np.ndarray] = {}
    if isinstance(fd, Mapping):
        for k, v in fd.items():
            pos = v.get("position") if isinstance(v, Mapping) else v
            try:
                arr = np.asarray(pos, float).reshape(-1) if pos is not None else np.zeros(0)
            except (TypeError, ValueError):
                continue
            if arr.size == 3 and np.isfinite(arr).all():
                out[str(k)] = arr
    return out


class Surface:
    """A triangulated surface with named arrays (module docstring).

    Parameters
    ----------
    points : (N, 3) array_like
        Vertex positions, LPS mm.
    triangles : (T, 3) array_like of int
        Vertex indices; on a face counter-clockwise in (u, v), i.e. an outward
        normal in 3-D. May be empty (a point set).
    uv : (N, 2) array_like, optional
        Surface parameters, mm; otherwise taken from point data ``u``/``v``
        (or ``uv``) when there.
    normals : (N, 3) array_like, optional
        Unit vertex normals; otherwise point data ``Normals`` when there, else
        computed from the triangles.
    landmarks : mapping name -> (3,) array_like, optional
        Otherwise field data ``landmarks`` when there.
    point_data, cell_data, field_data : dict, optional
        Named arrays (field data: JSON-serialisable documents).
    name : str
        Used in error messages.

    Raises
    ------
    InputError
        Points not a finite (N, 3) array, triangles not an integer (T, 3) array
        within 0..N-1, or uv/normals of the wrong shape.
    """

    def __init__(self, points, triangles, uv=None, *, normals=None, landmarks=None,
                 point_data: Mapping | None = None, cell_data: Mapping | None = None,
                 field_data: Mapping | None = None, name: str = "surface"):
        self.name = name
        self.point_data: dict[str, np.ndarray] = dict(point_data or {})
        self.cell_data: dict[str, np.ndarray] = dict(cell_data or {})
        self.field_data: dict[str, Any] = dict(field_data or {})
        self._cache: dict[str, Any] = {}
        self.points = points
        self.triangles = triangles
        self._uv = None
        if uv is not None:
            self._uv = self._check_pairs(uv, 2, "uv")
        self._normals = None
        if normals is not None:
            n = self._check_pairs(normals, 3, "normals")
            norm = np.linalg.norm(n, axis=1, keepdims=True)
            if np.any(norm < 1e-12):
                raise InputError(f"{name}: normals must be non-zero")
            self._normals = n / norm
        self._landmarks = None
        if landmarks is not None:
            self._landmarks = {str(k): np.asarray(v, float).reshape(3)
                               for k, v in dict(landmarks).items()}

    # --- the geometry (validated on assignment; derived values cleared) ---------------
    @property
    def points(self) -> np.ndarray:
        return self._points

    @points.setter
    def points(self, value) -> None:
        p = np.asarray(value, dtype=np.float64)
        if p.ndim != 2 or p.shape[1] != 3 or len(p) == 0:
            raise InputError(f"{self.name} points must have shape (N, 3) with N > 0, "
                             f"got {p.shape}")
        if not np.isfinite(p).all():
            raise InputError(f"{self.name} points contain NaN or inf")
        self._points = p
        self._cache.clear()

    @property
    def triangles(self) -> np.ndarray:
        return self._triangles

    @triangles.setter
    def triangles(self, value) -> None:
        t = np.asarray(value)
        if t.size == 0 and t.ndim in (1, 2):  # a surface may have no triangles (yet)
            t = np.zeros((0, 3), np.int64)
        if t.ndim != 2 or t.shape[1] != 3 or t.dtype.kind not in "iu":
            raise InputError(f"{self.name} triangles must be a (T, 3) integer array, "
                             f"got shape {t.shape} dtype {t.dtype}")
        t = t.astype(np.int64)
        if len(t) and (t.min() < 0 or t.max() >= len(self._points)):
            raise InputError(f"{self.name} triangles refer to vertices outside "
                             f"0..{len(self._points) - 1}")
        self._triangles = t
        self._cache.clear()

    def _check_pairs(self, value, width: int, what: str) -> np.ndarray:
        a = np.asarray(value, dtype=np.float64)
        if a.shape != (len(self._points), width) or not np.isfinite(a).all():
            raise InputError(f"{self.name}: {what} must be a finite ({len(self._points)}, "
                             f"{width}) array, got shape {a.shape}")
        return a

    def _cached(self, key: str, make):
        if key not in self._cache:
            self._cache[key] = make()
        return self._cache[key]

    @property
    def n_points(self) -> int:
        return int(len(self._points))

    @property
    def n_triangles(self) -> int:
        return int(len(self._triangles))

    # --- what is derived -----------------------------------------------------------
    @property
    def uv(self) -> np.ndarray | None:
        """(N, 2) surface parameters (u, v), mm, or None when the surface has none (read
        from point data each time: stages edit point data in place)."""
        if self._uv is not None:
            return self._uv
        pd = self.point_data
        if "u" in pd and "v" in pd:
            return self._check_pairs(np.stack([np.asarray(pd["u"], float).reshape(-1),
                                               np.asarray(pd["v"], float).reshape(-1)], axis=1),
                                     2, "(u, v)")
        if "uv" in pd and np.ndim(pd["uv"]) == 2:
            return self._check_pairs(np.asarray(pd["uv"], float)[:, :2], 2, "(u, v)")
        return None

    def require_uv(self) -> np.ndarray:
        """``uv``, or an InputError saying the mesh needs the acquisition's (u, v)."""
        uv = self.uv
        if uv is None:
            raise InputError(f"{self.name} mesh has no point data 'u' and 'v' (the (u, v) "
                             "parametrisation, mm); it must come from the acquisition stage")
        return uv

    @property
    def landmarks(self) -> dict[str, np.ndarray]:
        """Landmarks name -> (3,) LPS mm (field data ``landmarks`` unless set)."""
        if self._landmarks is None:
            return landmarks_from_field(self.field_data.get("landmarks"))
        return self._landmarks

    @landmarks.setter
    def landmarks(self, value: Mapping) -> None:
        self._landmarks = {str(k): np.asarray(v, float).reshape(3) for k, v in value.items()}

    @property
    def surface_triangles(self) -> np.ndarray:
        """The triangles with area (all of them when none or all are degenerate)."""
        def make():
            t = self._triangles
            a = np.linalg.norm(geometry.triangle_cross(self._points, t), axis=1)
            return t[a > 0] if np.any(a == 0) and np.any(a > 0) else t
        return self._cached("surface_triangles", make)

    @property
    def normals(self) -> np.ndarray:
        """(N, 3) unit vertex normals (given, point data ``Normals``, or computed)."""
        if self._normals is not None:
            return self._normals
        for key in ("Normals", "normals"):
            arr = self.point_data.get(key)
            if arr is not None and np.shape(arr) == self._points.shape:
                return self._cached("normals", lambda a=arr: self._check_normals(a))
        return self._cached("normals", lambda: geometry.vertex_normals(
            self._points, self.surface_triangles, degenerate="neighbours"))

    def _check_normals(self, arr) -> np.ndarray:
        n = np.asarray(arr, float)
        norm = np.linalg.norm(n, axis=1, keepdims=True)
        if not np.isfinite(n).all() or np.any(norm < 1e-12):
            raise InputError(f"{self.name}: point data 'Normals' must be finite and non-zero")
        return n / norm

    @property
    def areas(self) -> np.ndarray:
        """(N,) lumped nodal areas (a third of each adjacent triangle), mm^2."""
        return self._cached("areas", lambda: geometry.vertex_areas(
            self._points, self.surface_triangles))

    def closest(self, queries):
        """Closest surface points of (Q, 3) queries.

        Returns
        -------
        points : (Q, 3) ndarray
        distance : (Q,) ndarray, mm
        normals : (Q, 3) ndarray
            Interpolated unit normals there.
        uv : (Q, 2) ndarray or None
            (u, v) there by barycentric interpolation (None without uv).
        """
        cp, tri, bary, dist = self.closest_triangles(queries)
        idx = self.surface_triangles[tri]
        n = np.einsum("qk,qkd->qd", bary, self.normals[idx])
        n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)
        uv = self.uv
        uv = None if uv is None else np.einsum("qk,qkd->qd", bary, uv[idx])
        return cp, dist, n, uv

    def closest_triangles(self, queries):
        """Closest points of (Q, 3) queries (:class:`pipeline.geometry.TriangleLocator`,
        exact): ``(points, triangle, bary, distance)``, the triangle an index into
        ``surface_triangles``."""
        locator = self._cached("locator", lambda: geometry.TriangleLocator(
            self._points, self.surface_triangles))
        return locator.closest(queries)

    @classmethod
    def from_polydata(cls, poly, name: str = "surface") -> Surface:
        """From a ``vtkPolyData``: its triangles and every point, cell (per triangle) and
        field (JSON-decoded) array; (u, v), normals and landmarks come from them."""
        from ..io import field_data, polydata_to_arrays

        a = polydata_to_arrays(poly)
        n_tri = len(a["triangles"])
        n_other = poly.GetNumberOfCells() - n_tri
        cd = {k: np.asarray(v)[n_other:] for k, v in a["cell_data"].items()
              if len(v) == n_other + n_tri}
        return cls(a["points"], a["triangles"], point_data=dict(a["point_data"]),
                   cell_data=cd, field_data=field_data(poly), name=name)

    def write(self, path):
        """Write as ``.vtp`` (:func:`pipeline.io.write_vtp`, atomic): points, triangles and the
        named arrays as they are."""
        from ..io import write_vtp

        arrays = {"triangles": self._triangles, "point_data": self.point_data,
                  "field_data": self.field_data}
        if self.cell_data:
            arrays["cell_data"] = self.cell_data
        return write_vtp(self._points, path, **arrays)

    def with_points(self, points) -> Surface:
        """The same surface (triangles, uv, arrays; not the derived normals) at new points."""
        return Surface(points, self._triangles, self._uv, landmarks=self._landmarks,
                       point_data=self.point_data, cell_data=self.cell_data,
                       field_data=self.field_data, name=self.name)

    def __repr__(self) -> str:
        return (f"Surface({self.name!r}, {self.n_points} points, {self.n_triangles} triangles"
                f"{', uv' if self.uv is not None else ''}"
                f"{f', {len(self.landmarks)} landmarks' if self.landmarks else ''})")
