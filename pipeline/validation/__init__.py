"""Validation: a predicted face measured against a real outcome.

:func:`compare_surfaces` aligns a predicted FaceFEM face onto a target surface (a
post-operative 3-D photograph, a scan) on the regions surgery does not move (forehead,
nose bridge; trimmed point-to-plane ICP, :func:`icp`), then gives the signed distance of
every predicted vertex to the target (:func:`signed_distance`) and the numbers the
soft-tissue prediction literature reports per aesthetic unit (:func:`aesthetic_units`,
:func:`distance_statistics`). :func:`run_compare` reads the two files and writes the
comparison (``facefem compare PREDICTED TARGET -o OUT``). :func:`uncertainty_bands`
samples the tissue parameters within their literature ranges and gives the bands of a
surgery plan's post-operative face and smile (``facefem uncertainty MODEL PLAN``).
numpy and scipy only; the files go through :mod:`pipeline.io`, the picture is drawn by
:mod:`pipeline.pictures`.
"""

from ._align import Alignment, icp, kabsch
from ._compare import Comparison, compare_surfaces
from ._distance import border_edges, signed_distance
from ._run import COMPARE_FILES, read_predicted, run_compare
from ._statistics import distance_statistics
from ._uncertainty import RANGES, SOURCES, UncertaintyResult, parse_range, uncertainty_bands
from ._uncertainty_run import UNCERTAINTY_FILES, face_units, run_uncertainty
from ._units import REQUIRED_LANDMARKS, UNIT_CODES, UNITS, aesthetic_units

__all__ = ["Alignment", "COMPARE_FILES", "Comparison", "RANGES", "REQUIRED_LANDMARKS", "SOURCES",
           "UNCERTAINTY_FILES", "UNITS", "UncertaintyResult", "face_units", "parse_range",
           "run_uncertainty", "uncertainty_bands",
           "UNIT_CODES", "aesthetic_units", "border_edges", "compare_surfaces",
           "distance_statistics", "icp", "kabsch", "read_predicted", "run_compare",
           "signed_distance"]
