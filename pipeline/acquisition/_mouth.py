"""The mouth as a slit in the face mesh: the lips split along the lip line.

A range scan sees the closed (or barely open) lips as one surface, so a
face mesh built from it ties the lower lip to the upper one: opening the
jaw would drag the upper lip down. The lips are separate flaps of tissue;
the seed's finite element surface represents that by a boundary between
them. :func:`split_mouth` cuts the reduced face mesh along the lip line,
from one mouth corner (cheilion) through the stomion to the other:

1. the lip line in (u, v): from corner to corner, per column of the range
   image the deepest point between the lips (the fissure) within
   ``search_mm`` of the polyline through the three landmarks, smoothed. The
   stomion only guides the search: as detected it lies on the lips' surface
   (the lower of the two lip crests), which on an open mouth or at coarse
   slices is a lip, not the fissure;
2. the cut: the shortest mesh-edge path from cheilion_r to cheilion_l, each
   edge weighted by its length times one plus the squared distance of its
   mid-point from the lip line (in mm, over ``tolerance_mm``);
3. the split: every vertex strictly inside the path gets a twin for the
   lower lip; the triangles along the path fall into two connected bands
   once the path edges are cut, and the band below the lip line takes the
   twins. The twin has the same 3-D position and point data; in (u, v) it
   moves ``gap_mm`` into the lower lip, so that (u, v) point location
   (springs, muscle forces) never confuses the two lips. The corners stay
   single vertices: the slit ends there.

The result is a planar (u, v) triangulation (checked by the caller,
:func:`reduce_face`) with an inner boundary along the slit: its edges are
free (natural boundary conditions), as the lips' margins are. Point data
``lip_margin`` marks the cut: 1 on the upper lip's margin, 2 on the lower
lip's, 0 elsewhere; field data ``mouth`` records the cut.
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components, dijkstra

from ..model import Surface
from ._face import FaceGrid

__all__ = ["split_mouth", "lip_line"]

_CORNERS = ("cheilion_r", "stomion", "cheilion_l")


def lip_line(anchors_uv: np.ndarray, grid: FaceGrid | None = None, *,
             search_mm: float = 4.0) -> tuple[np.ndarray, np.ndarray]:
    """The lip line v(u) between the mouth corners, as samples (u, v) in mm.

    Parameters
    ----------
    anchors_uv : (3, 2) ndarray
        (u, v) of cheilion_r, stomion, cheilion_l (u increasing).
    grid : FaceGrid, optional
        The range image; without it the line is the landmark polyline.
    search_mm : float
        Half height of the band around the polyline searched for the fissure.

    Returns
    -------
    u, v : (S,) ndarrays
        Increasing u from the right corner to the left one; the line ends at
        the two corners (and passes through the stomion only without a grid).
    """
    a = np.asarray(anchors_uv, float)
    if grid is None:
        return a[:, 0].copy(), a[:, 1].copy()
    u_cols = grid.mean_radius * grid.theta
    sel = np.flatnonzero((u_cols > a[0, 0]) & (u_cols < a[2, 0]))
    if len(sel) < 3:
        return a[:, 0].copy(), a[:, 1].copy()
    u = u_cols[sel]
    v_poly = np.interp(u, a[:, 0], a[:, 1])
    z = grid.z
    v = v_poly.copy()
    for i, j in enumerate(sel):
        band = np.flatnonzero(np.abs(z - v_poly[i]) <= search_mm)
        if len(band) >= 3:
            k = band[int(np.argmin(grid.range_mm[band, j]))]
            v[i] = z[k]
    v = ndimage.median_filter(v, size=5, mode="nearest")
    v = ndimage.uniform_filter1d(v, 3, mode="nearest")
    # pinned at the corners: the correction fades out towards each of them
    corr = v - v_poly
    corr *= np.clip(np.minimum(u - a[0, 0], a[2, 0] - u) / 3.0, 0.0, 1.0)
    uu = np.concatenate([[a[0, 0]], u, [a[2, 0]]])
    vv = np.concatenate([[a[0, 1]], v_poly + corr, [a[2, 1]]])
    order = np.argsort(uu, kind="stable")
    return uu[order], vv[order]


def split_mouth(
    mesh: Surface,
    grid: FaceGrid | None = None,
    *,
    tolerance_mm: float = 1.0,
    gap_mm: float = 0.02,
    warn: list | None = None,
) -> Surface:
    """Split the lips of a face mesh along the lip line (module docstring).

    Parameters
    ----------
    mesh : Surface
        Face mesh with ``uv`` and field data ``landmarks`` (name ->
        ``{"vertex": i, ...}``) holding stomion and both cheilions.
    grid : FaceGrid, optional
        The range image, to follow the fissure between the landmarks.
    tolerance_mm : float
        Distance from the lip line at which an edge costs twice its length.
    gap_mm : float
        How far the lower lip's twins move in (u, v).
    warn : list, optional
        Receives the reason when the mouth is not split.

    Returns
    -------
    Surface
        A new mesh (the input is not modified); the input itself when the
        landmarks are missing or the cut fails, with a warning.
    """
    warn = [] if warn is None else warn
    lms = mesh.field_data.get("landmarks", {})
    missing = [k for k in _CORNERS if k not in lms]
    if missing:
        warn.append(f"mouth not split (no {', '.join(missing)}): the lips stay joined, so "
                    "opening the jaw drags the upper lip")
        return mesh
    uv = mesh.uv
    ids = [int(lms[k]["vertex"]) for k in _CORNERS]
    anchors = uv[ids]
    if not anchors[0, 0] < anchors[1, 0] < anchors[2, 0]:
        warn.append("mouth not split: the mouth corners do not lie either side of the stomion")
        return mesh
    lu, lv = lip_line(anchors, grid)
    tris = np.asarray(mesh.triangles, np.int64)
    n = mesh.n_points
    e = np.concatenate([tris[:, [0, 1]], tris[:, [1, 2]], tris[:, [2, 0]]])
    e = np.unique(np.sort(e, axis=1), axis=0)
    mid = 0.5 * (uv[e[:, 0]] + uv[e[:, 1]])
    length = np.linalg.norm(uv[e[:, 0]] - uv[e[:, 1]], axis=1)
    inside_u = (mid[:, 0] >= lu[0]) & (mid[:, 0] <= lu[-1])
    dist = np.abs(mid[:, 1] - np.interp(mid[:, 0], lu, lv))
    weight = length * (1.0 + (dist / tolerance_mm) ** 2)
    weight = np.where(inside_u, weight, np.inf)
    ok = np.isfinite(weight)
    g = coo_matrix((weight[ok], (e[ok, 0], e[ok, 1])), shape=(n, n)).tocsr()
    _, pred = dijkstra(g, directed=False, indices=ids[0], return_predecessors=True)
    if pred[ids[2]] < 0:
        warn.append("mouth not split: no mesh path joins the mouth corners")
        return mesh
    path = [ids[2]]
    while path[-1] != ids[0]:
        path.append(int(pred[path[-1]]))
    path = path[::-1]
    if len(path) < 3:
        warn.append("mouth not split: the mouth corners are neighbours in the mesh")
        return mesh
    inner = np.array(path[1:-1], np.int64)
    pe = {tuple(sorted(p)) for p in zip(path[:-1], path[1:], strict=True)}
    is_inner = np.zeros(n, bool)
    is_inner[inner] = True
    band = np.flatnonzero(is_inner[tris].any(axis=1))
    # adjacency of the band's triangles across every edge but the path's
    pos = {int(t): i for i, t in enumerate(band)}
    edge_owner: dict[tuple[int, int], list[int]] = {}
    for t in band:
        for a, b in ((0, 1), (1, 2), (2, 0)):
            key = tuple(sorted((int(tris[t, a]), int(tris[t, b]))))
            if key not in pe:
                edge_owner.setdefault(key, []).append(pos[int(t)])
    pairs = np.array([o for o in edge_owner.values() if len(o) == 2], np.int64).reshape(-1, 2)
    adj = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])),
                     shape=(len(band), len(band)))
    n_comp, comp = connected_components(adj, directed=False)
    cen = uv[tris[band]].mean(axis=1)
    below = cen[:, 1] < np.interp(cen[:, 0], lu, lv)
    side = np.array([below[comp == c].mean() > 0.5 for c in range(n_comp)])
    lower = side[comp]
    if lower.all() or not lower.any():
        warn.append("mouth not split: the lip-line path does not separate the lips")
        return mesh
    twin = np.full(n, -1, np.int64)
    twin[inner] = n + np.arange(len(inner))
    new_tris = tris.copy()
    lt = band[lower]
    sub = new_tris[lt]
    hit = is_inner[sub]
    sub[hit] = twin[sub[hit]]
    new_tris[lt] = sub
    # every twin must be used by the lower band, every original still by the upper one
    used = np.zeros(n + len(inner), bool)
    used[new_tris.ravel()] = True
    if not used.all():
        warn.append("mouth not split: a lip-line vertex has triangles on one side only")
        return mesh
    pts = np.concatenate([mesh.points, mesh.points[inner]])
    pdata: dict[str, np.ndarray] = {}
    for k, arr in mesh.point_data.items():
        arr = np.asarray(arr)
        if k == "landmark_id":
            pdata[k] = np.concatenate([arr, np.full(len(inner), -1, arr.dtype)])
        else:
            pdata[k] = np.concatenate([arr, arr[inner]])
    # the twins move a little into the lower lip in (u, v): towards their fan's centroid
    new_uv = np.concatenate([uv, uv[inner]])
    tw = n + np.arange(len(inner))
    fan_sum = np.zeros((len(new_uv), 2))
    fan_cnt = np.zeros(len(new_uv))
    cen_l = new_uv[new_tris[lt]].mean(axis=1)
    for c in range(3):
        np.add.at(fan_sum, new_tris[lt, c], cen_l)
        np.add.at(fan_cnt, new_tris[lt, c], 1.0)
    d = fan_sum[tw] / fan_cnt[tw, None] - new_uv[tw]
    new_uv[tw] += gap_mm * d / np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-12)
    if "uv" in pdata:
        pdata["uv"] = new_uv
    if "u" in pdata:
        pdata["u"] = new_uv[:, 0].astype(np.asarray(pdata["u"]).dtype)
    if "v" in pdata:
        pdata["v"] = new_uv[:, 1].astype(np.asarray(pdata["v"]).dtype)
    margin = np.zeros(len(pts), np.int8)
    margin[inner] = 1
    margin[tw] = 2
    pdata["lip_margin"] = margin
    fdata = dict(mesh.field_data)
    length_3d = float(np.linalg.norm(np.diff(mesh.points[path], axis=0), axis=1).sum())
    fdata["mouth"] = {
        "split": True, "path_vertices": [int(i) for i in path], "n_twins": int(len(inner)),
        "length_mm": length_3d, "gap_uv_mm": float(gap_mm),
        "lip_line_uv": np.stack([lu, lv], axis=1).round(3).tolist(),
    }
    return Surface(pts, new_tris, point_data=pdata, field_data=fdata, name="face")

