"""Triangle-surface inputs of the tissue model and their per-vertex geometry.

A surface can be given as a ``vtkPolyData``, as the dict of
:func:`pipeline.io.polydata_to_arrays`, or as any object with ``points``,
``triangles``, ``point_data`` (and optionally ``field_data``) attributes
(e.g. ``pipeline.acquisition``'s ``SurfaceMesh``). It is normalised once to
:class:`Surface`.
"""

from __future__ import annotations

import dataclasses
import json
from typing import Any

import numpy as np

from ..errors import InputError

__all__ = ["Surface", "as_surface", "vertex_neighbours", "boundary_vertices"]


@dataclasses.dataclass
class Surface:
    """A triangle surface: (N, 3) points (LPS mm), (T, 3) triangles, named arrays."""

    points: np.ndarray
    triangles: np.ndarray
    point_data: dict[str, np.ndarray]
    field_data: dict[str, Any]
    cell_data: dict[str, np.ndarray] = dataclasses.field(default_factory=dict)

    @property
    def n_points(self) -> int:
        return int(len(self.points))

    def uv(self, name: str = "face") -> np.ndarray:
        """(N, 2) parameter coordinates from point data ``u``, ``v`` (or ``uv``), mm."""
        pd = self.point_data
        if "u" in pd and "v" in pd:
            uv = np.stack([np.asarray(pd["u"], float).reshape(-1),
                           np.asarray(pd["v"], float).reshape(-1)], axis=1)
        elif "uv" in pd and np.asarray(pd["uv"]).ndim == 2:
            uv = np.asarray(pd["uv"], float)[:, :2]
        else:
            raise InputError(f"{name} mesh has no point data 'u' and 'v' (the (u, v) "
                             "parametrisation, mm); it must come from the acquisition stage")
        if uv.shape != (self.n_points, 2) or not np.isfinite(uv).all():
            raise InputError(f"{name} mesh: (u, v) must be finite, one pair per point")
        return uv


def _field_data_of(poly: Any) -> dict[str, Any]:
    out: dict[str, Any] = {}
    fd = poly.GetFieldData()
    for i in range(fd.GetNumberOfArrays()):
        arr = fd.GetAbstractArray(i)
        name = arr.GetName() if arr is not None else None
        if not name or arr.GetNumberOfValues() == 0:
            continue
        if arr.IsA("vtkStringArray"):
            try:
                out[name] = json.loads(arr.GetValue(0))
            except (json.JSONDecodeError, TypeError):
                out[name] = arr.GetValue(0)
    return out


def as_surface(obj: Any, name: str) -> Surface:
    """Normalise a surface input (see module docstring); ``name`` is used in messages.

    Raises
    ------
    InputError
        Not a surface, no triangles, bad shapes or non-finite points.
    """
    if isinstance(obj, Surface):
        return obj
    if hasattr(obj, "GetPoints"):
        from ..io import polydata_to_arrays

        d = polydata_to_arrays(obj)
        n_verts = obj.GetNumberOfVerts() + obj.GetNumberOfLines()
        cd = {k: np.asarray(v)[n_verts:] for k, v in d["cell_data"].items()
              if len(v) == n_verts + len(d["triangles"])}
        surf = Surface(d["points"], d["triangles"], dict(d["point_data"]), _field_data_of(obj), cd)
    elif isinstance(obj, dict) and "points" in obj:
        tris = obj.get("triangles", np.zeros((0, 3)))
        surf = Surface(np.asarray(obj["points"]), np.asarray(tris),
                       dict(obj.get("point_data", {})), dict(obj.get("field_data", {})),
                       dict(obj.get("cell_data", {})))
    elif hasattr(obj, "points") and hasattr(obj, "triangles"):
        surf = Surface(np.asarray(obj.points), np.asarray(obj.triangles),
                       dict(getattr(obj, "point_data", {}) or {}),
                       dict(getattr(obj, "field_data", {}) or {}))
    else:
        raise InputError(f"{name}: expected a vtkPolyData, a dict of arrays or a mesh object, "
                         f"got {type(obj).__name__}")
    pts = np.asarray(surf.points, dtype=float)
    tris = np.asarray(surf.triangles)
    if pts.ndim != 2 or pts.shape[1] != 3 or len(pts) < 3:
        raise InputError(f"{name}: points must have shape (N, 3) with N >= 3, got {pts.shape}")
    if not np.isfinite(pts).all():
        raise InputError(f"{name}: points contain NaN or inf")
    if tris.ndim != 2 or tris.shape[1] != 3 or len(tris) == 0:
        raise InputError(f"{name}: needs triangles of shape (T, 3), got {tris.shape}")
    tris = tris.astype(np.int64)
    if tris.min() < 0 or tris.max() >= len(pts):
        raise InputError(f"{name}: triangle indices outside 0..{len(pts) - 1}")
    surf.points, surf.triangles = pts, tris
    return surf


def vertex_neighbours(n: int, tris: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unique undirected mesh edges as two (2E,) arrays (i, j), both directions, sorted by i."""
    e = np.concatenate([tris[:, [0, 1]], tris[:, [1, 2]], tris[:, [2, 0]]])
    e = np.sort(e, axis=1)
    e = np.unique(e, axis=0)
    i = np.concatenate([e[:, 0], e[:, 1]])
    j = np.concatenate([e[:, 1], e[:, 0]])
    order = np.lexsort((j, i))
    return i[order], j[order]


def boundary_vertices(tris: np.ndarray, n: int, uv: np.ndarray | None = None) -> np.ndarray:
    """(N,) bool: vertices on an edge used by exactly one triangle.

    With ``uv``, only the outer boundary: the boundary loop whose (u, v)
    bounding box is largest; inner boundaries (the mouth slit between the
    lips) are left out.
    """
    e = np.sort(np.concatenate([tris[:, [0, 1]], tris[:, [1, 2]], tris[:, [2, 0]]]), axis=1)
    uniq, count = np.unique(e, axis=0, return_counts=True)
    be = uniq[count == 1]
    out = np.zeros(n, bool)
    if uv is None or len(be) == 0:
        out[be.ravel()] = True
        return out
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    g = coo_matrix((np.ones(len(be)), (be[:, 0], be[:, 1])), shape=(n, n))
    _, lab = connected_components(g, directed=False)
    verts = np.unique(be)
    loops = lab[verts]
    uv = np.asarray(uv, float)
    ext = {int(c): float(np.ptp(uv[verts[loops == c]], axis=0).prod()) for c in np.unique(loops)}
    outer = max(ext, key=ext.get)
    out[verts[loops == outer]] = True
    return out
