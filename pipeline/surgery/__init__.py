"""Jaw rotation and craniofacial surgery simulation (seed paper sec. 6, figs. 10-11).

The skull surface is cut by planes into named bone segments
(:func:`cut_skull`; presets Le Fort I, bilateral sagittal split,
genioplasty in ``data/cuts.toml``, placed relative to landmarks), each
segment is moved by a rigid transform (:class:`pipeline.geometry.RigidTransform`), every
tissue spring whose anchor lies on a moved segment gets the target
displacement of that motion, and the FEM gives the post-operative face
(:func:`simulate_surgery`). A plan is a TOML/JSON file of cuts and moves
(:func:`load_plan`; presets ``mandibular_advancement_5mm``,
``lefort1_advancement``, ``jaw_rotation_15deg``). Muscles whose origin lies
on a moved segment move with it (:func:`move_muscles`), so the AU library
can be rebuilt on the post-operative face.

Units: mm and degrees, LPS world frame (+x left, +y posterior, +z
superior; advancement = -y); stiffness N/mm, forces N.

Typical use::

    from pipeline import model, surgery as S

    head = model.read_model("MODEL")                      # a model folder
    res = S.simulate_model(head, "mandibular_advancement_5mm")
    res.face_post, res.displacement, res.landmarks, res.ratios, res.warnings

or on arrays: ``S.simulate_surgery(face, skull_pts, skull_tris, skull_segment, tissue,
plan, condylar_axis=...)`` with a :class:`pipeline.model.Surface` face and a
:class:`pipeline.model.SoftTissue`. Writing a model folder's outputs:
:func:`run_surgery` (``facefem surgery MODEL PLAN -o OUT``).
The jaw part of AUs 25-27: :func:`jaw_rotation_anchor_displacements`.

Live surgery (:class:`LiveSurgery`): per movable segment six unit move fields
(1 mm along x, y, z; the linearised 1-degree rotations about x, y, z through
the segment's pivot), precomputed with one factorisation; any small move of
the segments is their linear combination (one matrix-vector product), the
exact solve and the plan file of the current moves one call away::

    live = S.LiveSurgery(head, ["lefort1", "bsso"])
    live.set_move("maxilla", translation_mm=(0, -4, 0), rotation_deg=(3, 0, 0))
    live.preview().face_post          # real time
    live.exact().face_post            # = facefem surgery MODEL PLAN with
    live.save_plan("plan.toml")       #   this plan
"""

# the demo's surgery step (``facefem demo``): importable, not part of __all__
from ._basis import (
    BASIS_FILE,
    SurgeryBasis,
    basis_of_model,
    build_surgery_basis,
    load_surgery_basis,
    write_model_basis,
)
from ._demo import run_surgery_demo as run_surgery_demo
from ._live import LINEAR_TOLERANCE_MM, UNIT_MOVES, LivePreview, LiveSurgery, SegmentMove
from ._outputs import landmark_table_csv, write_surgery_outputs
from ._plan import (
    LIMITS,
    PLAN_PRESETS,
    Move,
    RealisedPlan,
    SurgeryPlan,
    hinge_transform,
    load_plan,
    parse_plan,
    plan_text,
    realise_plan,
    write_plan,
)
from ._run import postop_model, read_surgery_model, run_surgery, simulate_model
from ._segments import (
    BASE_SEGMENTS,
    BONY_LANDMARKS,
    SkullSegments,
    cut_skull,
    load_cut_presets,
    preset_cuts,
    reference_points,
    segment_labels,
)
from ._simulate import (
    RATIO_PAIRS,
    SurgeryResult,
    expression_displacement,
    jaw_rotation,
    jaw_rotation_anchor_displacements,
    move_muscles,
    segment_collisions,
    simulate_surgery,
    spring_displacements,
)

__all__ = [
    "BASE_SEGMENTS", "BASIS_FILE", "BONY_LANDMARKS", "SurgeryBasis", "basis_of_model",
    "build_surgery_basis", "load_surgery_basis", "write_model_basis", "LIMITS",
    "LINEAR_TOLERANCE_MM", "LivePreview",
    "LiveSurgery", "Move", "PLAN_PRESETS", "RATIO_PAIRS", "RealisedPlan", "SegmentMove",
    "SkullSegments", "SurgeryPlan", "SurgeryResult", "UNIT_MOVES", "cut_skull",
    "expression_displacement", "hinge_transform", "jaw_rotation",
    "jaw_rotation_anchor_displacements", "landmark_table_csv", "load_cut_presets", "load_plan",
    "move_muscles", "parse_plan", "plan_text", "postop_model", "preset_cuts", "read_surgery_model",
    "realise_plan", "reference_points", "run_surgery", "segment_collisions", "segment_labels",
    "simulate_model", "simulate_surgery", "spring_displacements", "write_plan",
    "write_surgery_outputs",
]
