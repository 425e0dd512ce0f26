"""Triangle-surface inputs of the tissue model (as :class:`pipeline.model.Surface`) and
their per-vertex geometry.

A surface can be given as a ``vtkPolyData``, as the dict of
:func:`pipeline.io.polydata_to_arrays`, or as any object with ``points``,
``triangles``, ``point_data`` (and optionally ``field_data``) attributes
(e.g. a :class:`pipeline.model.Surface`). It is normalised once to
:class:`Surface`.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..errors import InputError
from ..model import Surface

__all__ = ["as_surface", "vertex_neighbours", "boundary_vertices"]


def as_surface(obj: Any, name: str) -> Surface:
    """Normalise a surface input (see module docstring); ``name`` is used in messages.

    Raises
    ------
    InputError
        Not a surface, no triangles, bad shapes or non-finite points.
    """
    if isinstance(obj, Surface):
        surf = obj
    elif hasattr(obj, "GetPoints"):
        surf = Surface.from_polydata(obj, name)
    elif isinstance(obj, dict) and "points" in obj:
        surf = Surface(obj["points"], obj.get("triangles", np.zeros((0, 3), np.int64)),
                       point_data=obj.get("point_data"), field_data=obj.get("field_data"),
                       cell_data=obj.get("cell_data"), name=name)
    elif hasattr(obj, "points") and hasattr(obj, "triangles"):
        surf = Surface(obj.points, obj.triangles, point_data=getattr(obj, "point_data", None),
                       field_data=getattr(obj, "field_data", None), name=name)
    else:
        raise InputError(f"{name}: expected a vtkPolyData, a dict of arrays or a mesh object, "
                         f"got {type(obj).__name__}")
    if surf.n_points < 3:
        raise InputError(f"{name}: points must have shape (N, 3) with N >= 3, got "
                         f"{surf.points.shape}")
    if surf.n_triangles == 0:
        raise InputError(f"{name}: needs triangles of shape (T, 3), got none")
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
