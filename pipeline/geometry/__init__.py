"""Geometry shared by the stages, each helper once.

Half-spaces and cut regions; triangle-mesh normals and areas; the closest
point on triangles and the triangle locator (closest points, rays);
barycentric coordinates; the winding number; plane sections; rigid transforms and the
rotation about an axis. Only numpy, scipy and :mod:`pipeline.errors` below it.
"""

from ._barycentric import barycentric
from ._closest import closest_on_triangles
from ._cuts import (
    Cut,
    CutUnion,
    HalfSpace,
    cut_from_json,
    cut_from_spec,
    cuts_from_specs,
    resolve_direction,
    resolve_point,
    suggest,
)
from ._locator import ClosestPoints, TriangleLocator
from ._normals import triangle_cross, vertex_areas, vertex_normals
from ._rigid import RigidTransform, check_rigid, rotation_about_axis
from ._sections import plane_section, section_pieces
from ._winding import winding_number

__all__ = ["ClosestPoints", "Cut", "CutUnion", "HalfSpace", "RigidTransform", "TriangleLocator",
           "barycentric", "check_rigid", "closest_on_triangles", "cut_from_json",
           "cut_from_spec", "cuts_from_specs", "plane_section", "section_pieces",
           "resolve_direction", "resolve_point",
           "rotation_about_axis", "suggest", "triangle_cross", "vertex_areas", "vertex_normals",
           "winding_number"]
