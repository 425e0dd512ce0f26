"""Facial muscles: definitions, fibres, force fields and placement (seed paper sec. 3.1).

* :class:`Muscle`, :func:`load_muscle_file` — readable definition files (TOML/JSON).
* :func:`theta1`, :func:`theta2`, :func:`make_fibres`, :func:`muscle_forces` — the
  linear (Waters / Lee et al.) and elliptical sphincter force fields on skin nodes
  (seed eq. 1-10; see ``_model.py`` for the reconstruction of Theta1 and Theta2).
* :func:`place_muscles` — the template muscle set of Table 1 warped onto a face
  from landmarks (thin-plate spline), origins snapped to bone, insertions to skin.
* :func:`read_landmarks` — JSON, CSV, 3D Slicer ``.mrk.json``.
* :func:`write_muscle_preview` — force vectors and activation areas as ``.vtp``.

Typical use::

    from pipeline import muscles as M
    face = Surface(points, triangles, uv)   # pipeline.model.Surface: (N,3), (T,3), (N,2)
    bones = M.BoneSurfaces.from_arrays(bpts, btris, segment)
    placed = M.place_muscles(landmarks, face, bones)
    fibres = {n: M.make_fibres(m, face, bones.get(m.bone, n))
              for n, m in placed.items() if m.type == "linear"}
    f = M.muscle_forces(placed["zygomaticus_major_l"], face,
                        fibres=fibres["zygomaticus_major_l"])  # (N, 3) N
    uv, forces = face.uv, f     # point forces for pipeline.fem.point_load_vector
"""

from ._definitions import (
    BONES,
    MUSCLE_TYPES,
    Muscle,
    load_muscle_file,
    mirror_muscle,
    muscles_to_dict,
    parse_muscles,
    read_definition_file,
)
from ._landmark_files import check_landmarks, landmarks_from_polydata, read_landmarks
from ._model import (
    Fibres,
    MuscleField,
    activation_area,
    fibre_weights,
    make_fibres,
    make_fibres_many,
    muscle_fields,
    muscle_forces,
    muscle_point_loads,
    muscle_set_forces,
    sphincter_weights,
    theta1,
    theta2,
)
from ._placement import (
    PLACEMENT_LANDMARKS,
    BoneSurfaces,
    Template,
    check_attachments,
    load_template,
    place_muscles,
    tps_warp,
)
from ._preview import muscle_preview_arrays, write_muscle_preview

__all__ = [
    "BONES", "MUSCLE_TYPES", "PLACEMENT_LANDMARKS", "BoneSurfaces", "Fibres", "Muscle",
    "Template", "activation_area", "check_attachments", "check_landmarks",
    "fibre_weights", "landmarks_from_polydata", "load_muscle_file",
    "load_template", "make_fibres", "make_fibres_many", "mirror_muscle", "MuscleField",
    "muscle_fields",
    "muscle_forces", "muscle_point_loads", "muscle_preview_arrays",
    "muscle_set_forces", "muscles_to_dict", "parse_muscles", "place_muscles",
    "read_definition_file", "read_landmarks", "sphincter_weights", "theta1", "theta2",
    "tps_warp", "write_muscle_preview",
]
