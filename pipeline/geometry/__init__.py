"""Geometry shared by the stages: half-spaces and cut regions, triangle-mesh normals and
areas (more to come: closest points, rigid transforms)."""

from ._cuts import (
    Cut,
    HalfSpace,
    cut_from_spec,
    cuts_from_specs,
    resolve_direction,
    resolve_point,
    suggest,
)
from ._normals import triangle_cross, vertex_areas, vertex_normals

__all__ = ["Cut", "HalfSpace", "cut_from_spec", "cuts_from_specs", "resolve_direction",
           "resolve_point", "suggest", "triangle_cross", "vertex_areas", "vertex_normals"]
