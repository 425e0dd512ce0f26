"""Data acquisition (seed paper section 4): from volumes to the geometry the physics needs.

Stages (each a core function over numpy arrays / :class:`pipeline.io.Volume`):

- registration of the cryosection onto the CT from fiducials:
  :func:`register_points`, :func:`register_cryo`, :func:`resample_onto`, optionally
  refined by mutual information: :func:`refine_mutual_information`;
- Canny edges per slice: :func:`canny_edges`, :func:`detect_edges`;
- cylindrical range scan, face sector and landmarks: :func:`range_scan`,
  :func:`face_surface`, :func:`detect_landmarks`; on real scans the head above the
  neck (:func:`head_extent`, :func:`check_head`), the scanner's field of view
  (:func:`reconstructed_region`) and straps on the skin (:func:`remove_straps`);
- curvature-adaptive and regular mesh reduction in (u, v):
  :func:`reduce_face`, :func:`adaptive_reduction`, :func:`regular_reduction`,
  :func:`surface_deviation`, :func:`check_uv_triangulation`;
- skull isosurface and template skull: :func:`skull_surface`, :func:`fit_template_skull`;
  the user's mandible cut: :func:`read_mandible_cut`, :func:`mandible_cut_from_spec`,
  and the one proposed where the CT cannot separate the jaw: :func:`proposed_mandible_cut`;
- tissue segmentation: :func:`segment_tissues`;
- everything at once, writing a model folder: :func:`run_acquisition`,
  and the command-line entry points :func:`acquire`, :func:`register_command`,
  :func:`edges_command`, :func:`rangescan_command`, :func:`skull_command`,
  :func:`segment_command`.
"""

from ._edges import EdgeParameters, canny_edges, normalised_intensity
from ._face import FaceGrid, face_grid, grid_mesh, remove_straps
from ._fiducials import read_point_pairs, read_points
from ._landmarks import LANDMARK_NAMES, detect_landmarks
from ._mandible_proposal import proposed_mandible_cut
from ._mesh import check_uv_triangulation, triangle_quality
from ._mutual_information import MIRefinement, refine_mutual_information
from ._orient import to_lps_grid
from ._rangescan import (
    RangeImage,
    body_box,
    cast_rays,
    check_head,
    find_axis,
    find_face_direction,
    head_extent,
    head_mask,
    reconstructed_region,
    repair_range,
)
from ._reduction import (
    adaptive_reduction,
    regular_reduction,
    surface_deviation,
)
from ._registration import (
    RegistrationResult,
    check_point_geometry,
    fit_affine,
    fit_similarity,
    register_points,
    resample_onto,
)
from ._run import (
    AcquisitionResult,
    acquire,
    check_memory,
    run_acquisition,
    write_range_image,
)

# the command line's single-stage commands (``facefem edges`` ...): importable, not in __all__
from ._run import edges_command as edges_command
from ._run import rangescan_command as rangescan_command
from ._run import register_command as register_command
from ._run import segment_command as segment_command
from ._run import skull_command as skull_command
from ._segmentation import CLASS_LABELS, SegmentationParameters, SegmentationResult, segment_tissues
from ._skull import (
    SkullTemplate,
    fit_template_skull,
    mandible_cut_from_spec,
    phantom_template,
    read_mandible_cut,
    skull_surface,
)
from ._stages import (
    RangeScanParameters,
    RangeScanResult,
    detect_edges,
    face_surface,
    range_scan,
    reduce_face,
    register_cryo,
)

__all__ = [
    "mandible_cut_from_spec", "read_mandible_cut", "proposed_mandible_cut", "body_box",
    "check_head", "check_memory", "head_extent", "reconstructed_region", "remove_straps",
    "AcquisitionResult",
    "CLASS_LABELS", "EdgeParameters", "FaceGrid", "LANDMARK_NAMES", "MIRefinement", "RangeImage",
    "RangeScanParameters", "RangeScanResult", "RegistrationResult", "SegmentationParameters",
    "SegmentationResult", "SkullTemplate", "acquire", "adaptive_reduction", "canny_edges",
    "cast_rays", "check_point_geometry", "check_uv_triangulation", "detect_edges",
    "detect_landmarks", "face_grid", "face_surface", "find_axis", "find_face_direction",
    "fit_affine", "fit_similarity", "fit_template_skull", "grid_mesh", "head_mask",
    "normalised_intensity", "phantom_template", "range_scan", "read_point_pairs", "read_points",
    "reduce_face", "refine_mutual_information", "register_cryo", "register_points",
    "regular_reduction", "repair_range", "resample_onto", "run_acquisition", "segment_tissues",
    "skull_surface", "surface_deviation", "to_lps_grid", "triangle_quality", "write_range_image",
]
