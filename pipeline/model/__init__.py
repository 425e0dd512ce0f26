"""The head model: its parts, its folder format and the FEM of its face.

- :class:`Surface`: the one triangle-surface type (points, triangles, (u, v),
  landmarks, named arrays; normals, areas and closest points derived once);
- :class:`SoftTissue`: the springs from skin to bone and the surface tensors;
- :class:`HeadModel`: face, skull, soft tissue, muscles, the condylar axis and
  the AU library, as a model folder holds them;
- :func:`read_model` / :func:`write_model`: the only code that knows the
  folder's layout (:data:`FILES`);
- :class:`FaceSolver`: the face's FEM, assembled and factorised once, used by
  the AU library and by surgery;
- :class:`JawHinge`: the jaw's hinge (the condylar axis) and the rotation about it;
  :func:`detect_condyles` finds it on the mandible mesh, :func:`trace_condyles` up the
  rami of a mandible cut below the condyles.
"""

from ._condyle_trace import trace_condyles
from ._folder import (
    FILES,
    MANIFEST,
    find_condylar_axis,
    manifest_of,
    model_files,
    model_folder_of,
    model_from_polydata,
    read_model,
    write_manifest,
    write_model,
)
from ._head import MANDIBLE, SKULL, HeadModel
from ._jaw import JawHinge, check_condylar_axis, detect_condyles, read_condylar_axis
from ._landmarks import model_landmarks
from ._solver import FaceSolver
from ._surface import Surface, landmarks_from_field
from ._tissue import SoftTissue

__all__ = [
    "MANIFEST", "manifest_of", "model_folder_of", "write_manifest", "FILES", "FaceSolver",
    "HeadModel", "JawHinge", "MANDIBLE", "SKULL", "SoftTissue", "Surface", "check_condylar_axis",
    "detect_condyles", "trace_condyles", "find_condylar_axis", "landmarks_from_field",
    "model_files", "model_landmarks",
    "model_from_polydata", "read_condylar_axis", "read_model", "write_model",
]
