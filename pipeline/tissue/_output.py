"""Outputs of the tissue stage: ``springs.vtp``, the maps on ``face.vtp``, a stiffness picture.

``springs.vtp`` holds one line cell per spring from its face node (point
``s``) to its anchor (point ``S + s``). Cell data: ``k`` (N/mm),
``rest_length`` (mm), ``area`` (mm^2), ``segment``, ``kind`` (0 main,
1 strut), ``node`` (face node index), ``flags``, ``projection``,
``rigid`` (uint8), ``composition`` (S x C run lengths, mm) and one array
``l_<class>`` (mm) per tissue class. Field data ``tissue`` (JSON): the
classes, the tissue table, the counts and the parameters.

On ``face.vtp``: point data ``boundary`` (uint8, 1 = rigid),
``tissue_stiffness`` (summed k of the node's springs, N/mm),
``main_stiffness`` (N/mm), ``stiffness_per_area`` (main k / A, N/mm^3:
the elastic-foundation modulus, independent of the mesh size),
``tissue_depth`` (main rest length, mm; NaN
where a node has no main spring), ``node_area`` (mm^2),
``anchor_segment`` (-1 where none); cell data ``alpha`` (N/mm) and
``beta`` (N mm) on the triangles (0 on vertex or line cells, which VTK
orders first); field data ``tissue`` (JSON summary).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

from ..io import polydata_from_arrays, set_field_json
from ..model import Surface
from ._maps import UVCanvas, image_from_vertex_values, write_colour_png
from ._model import FLAG_RIGID, MAIN, TissueModel

__all__ = ["springs_polydata", "face_with_maps", "stiffness_image", "write_stiffness_png",
           "summary"]


def summary(model: TissueModel) -> dict[str, Any]:
    """JSON-serialisable summary: counts, table, parameters, stiffness range."""
    k = model.k
    return {
        "classes": list(model.classes),
        "table": model.table.to_json(),
        "counts": dict(model.counts),
        "parameters": model.parameters,
        "k_min_n_per_mm": float(k.min()) if len(k) else None,
        "k_max_n_per_mm": float(k.max()) if len(k) else None,
        "rigid_nodes": int(model.boundary.sum()),
    }


def springs_polydata(model: TissueModel):
    """``vtkPolyData`` of the springs (module docstring for the arrays)."""
    s = model.n_springs
    points = np.concatenate([model.point, model.anchor]) if s else np.zeros((0, 3))
    lines = np.stack([np.arange(s), s + np.arange(s)], axis=1)
    cd = {
        "k": model.k, "rest_length": model.rest_length, "area": model.area,
        "segment": model.segment.astype(np.int32), "kind": model.kind.astype(np.int32),
        "node": model.node.astype(np.int64), "flags": model.flags.astype(np.int32),
        "projection": model.projection.astype(np.int32),
        "rigid": ((model.flags & FLAG_RIGID) > 0).astype(np.uint8),
        "composition": model.composition,
    }
    for i, name in enumerate(model.classes):
        cd[f"l_{name}"] = model.composition[:, i].copy()
    if s == 0:
        # polydata_from_arrays needs points; an empty spring set is still a valid file
        from vtkmodules.vtkCommonDataModel import vtkPolyData

        poly = vtkPolyData()
    else:
        poly = polydata_from_arrays(points, lines=lines, cell_data=cd)
    set_field_json(poly, "tissue", summary(model))
    return poly


def face_with_maps(face_poly: Any, model: TissueModel):
    """A new ``vtkPolyData``: ``face_poly`` plus the maps and node arrays (input unchanged)."""
    from ..io import to_vtk_array

    out = face_poly.NewInstance()
    out.DeepCopy(face_poly)
    pd, cd = out.GetPointData(), out.GetCellData()
    main = model.main_of_node()
    node_arrays = {
        "boundary": model.boundary.astype(np.uint8),
        "tissue_stiffness": model.node_stiffness(),
        "main_stiffness": model.node_values(model.k),
        "stiffness_per_area": model.node_values(model.k / model.area),
        "tissue_depth": model.node_values(model.rest_length),
        "node_area": model.node_area,
        "anchor_segment": np.where(main >= 0, model.segment[np.maximum(main, 0)],
                                   -1).astype(np.int32),
    }
    for name, vals in node_arrays.items():
        pd.RemoveArray(name)
        pd.AddArray(to_vtk_array(np.asarray(vals), name))
    n_other = out.GetNumberOfVerts() + out.GetNumberOfLines()
    for name, vals in (("alpha", model.alpha), ("beta", model.beta)):
        full = np.concatenate([np.zeros(n_other), np.asarray(vals, float)])
        cd.RemoveArray(name)
        cd.AddArray(to_vtk_array(full, name))
    set_field_json(out, "tissue", summary(model))
    return out


def stiffness_image(model: TissueModel, face: Surface, canvas: UVCanvas) -> np.ndarray:
    """(H, W) main-spring stiffness per skin area k / A over (u, v), N/mm^3.

    Linear on the mesh's triangles, NaN off it; nodes without a main spring
    take the smallest value. k / A (not k) so that the picture shows the
    tissue, not the local mesh size.
    """
    k = model.node_values(model.k / model.area)
    fill = np.nan_to_num(k, nan=float(np.nanmin(k)) if np.isfinite(k).any() else 0.0)
    img = image_from_vertex_values(face.require_uv(), face.triangles, fill, canvas)
    return img


def write_stiffness_png(path: str | os.PathLike, model: TissueModel, face: Surface,
                        canvas: UVCanvas) -> Path:
    """Write the picture of the main-spring stiffness per area over (u, v) (colour PNG).

    Colour ramp on log10(k / A): dark blue at the 1st percentile of the main
    springs (softest) to yellow at the 99th and above; transparent off the
    mesh. The soft-tissue stiffness spans orders of magnitude (fat to thin
    tissue over bone), hence the log scale.
    """
    img = stiffness_image(model, face, canvas)
    main = model.kind == MAIN
    k = model.k[main] / model.area[main]
    with np.errstate(divide="ignore", invalid="ignore"):
        logimg = np.log10(img)
    rng = (float(np.log10(np.percentile(k, 1))), float(np.log10(np.percentile(k, 99)))) \
        if len(k) else None
    return write_colour_png(path, logimg, value_range=rng)
