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

The inverse: :func:`fit_weights` gives the AU (or emotion) weights in [0, 1] and the
pose that best explain a target's landmarks, surface or both (bounded least squares on
the AU basis, symmetric point-to-plane pairs re-paired each round), on the variables
the target can tell apart (:func:`separable_set`: the others folded into them, and
said so); :func:`run_fit` reads a model and a target and writes the expression file,
the residual map and the numbers (``facefem fit MODEL TARGET -o OUT``). numpy and
scipy only; the files go through :mod:`pipeline.io`, the pictures are drawn by
:mod:`pipeline.pictures`.
"""

from ._align import Alignment, icp, kabsch
from ._compare import Comparison, compare_surfaces
from ._distance import border_edges, signed_distance
from ._fit import PREFERENCE, FitBasis, FitResult, fit_basis, fit_weights
from ._fit_run import FIT_FILES, run_fit
from ._identifiability import Identifiability, separable_set
from ._run import COMPARE_FILES, read_predicted, run_compare
from ._statistics import distance_statistics
from ._uncertainty import RANGES, SOURCES, UncertaintyResult, parse_range, uncertainty_bands
from ._uncertainty_run import UNCERTAINTY_FILES, face_units, run_uncertainty
from ._units import REQUIRED_LANDMARKS, UNIT_CODES, UNITS, aesthetic_units

__all__ = ["Alignment", "COMPARE_FILES", "Comparison", "FIT_FILES", "FitBasis", "FitResult",
           "Identifiability", "PREFERENCE", "RANGES", "REQUIRED_LANDMARKS", "SOURCES",
           "UNCERTAINTY_FILES", "UNITS", "UNIT_CODES", "UncertaintyResult", "aesthetic_units",
           "border_edges", "compare_surfaces", "distance_statistics", "face_units",
           "fit_basis", "fit_weights", "icp", "kabsch", "parse_range", "read_predicted",
           "run_compare", "run_fit", "run_uncertainty", "separable_set", "signed_distance",
           "uncertainty_bands"]
