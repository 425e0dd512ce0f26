"""FACS action units, emotions, the AU library and expression composition.

Seed paper sec. 3.2 (FACS), 5 (precomputed facial actions, eq. 20-23) and 6
(the emotion editor).

* :func:`load_facs` — the AU table (standard FACS numbers; the mapping from the
  seed's Table 1 is documented in ``data/facs.toml``) and the six emotions
  (EMFACS prototypes), extended by user files.
* :func:`parse_weight_args` — ``"12=0.8"`` style command-line weights.
* :func:`build_au_library` — one FEM factorisation, every muscle and jaw opening
  solved once (:func:`solve_muscles`, :class:`MuscleSolutions`), sampled on the render
  mesh; the AU units and emotions are their combinations.
* :class:`AULibrary` — ``compose(aus, emotions)`` = x0 + sum w_k dx_k as one
  float32 BLAS matrix-vector product; ``save``/``load`` (memory-mappable
  binary), ``write_vtp`` (one point array per AU), ``write_emotions`` (.pvd).
* :func:`au_library_for` — the stage over model parts: muscles placed, the library
  built with a :class:`pipeline.model.FaceSolver`; :func:`write_au_outputs` writes it;
  :func:`run_au_library` — the model-folder stage of ``facefem run`` (reads, runs,
  writes); :func:`express` — ``facefem express``.
* :func:`calibrate_muscles` — the muscle forces of a face set so that its AUs at
  intensity 1.0 reach published 3-D measurements (``data/calibration.toml``).
"""

from ._actions import EMOTIONS, FACS, ActionUnit, Emotion, load_facs, parse_weight_args
from ._build import (
    JawModel,
    MuscleSolutions,
    build_au_library,
    library_units,
    solve_muscles,
    unit_forces,
)
from ._calibration import (
    MARKER_MM,
    Measure,
    calibrate_muscles,
    load_calibration,
    marker,
    muscle_gains,
    skin_points,
)
from ._expression_file import read_expression_file, write_expression_file
from ._library import MAGIC, AULibrary
from ._run import (
    LIBRARY_FILE,
    au_library_for,
    express,
    landmark_table,
    model_au_library,
    read_model_with_library,
    run_au_library,
    write_au_outputs,
)

__all__ = [
    "EMOTIONS", "FACS", "LIBRARY_FILE", "MAGIC", "AULibrary", "ActionUnit", "Emotion", "JawModel",
    "MARKER_MM", "Measure", "au_library_for", "calibrate_muscles", "load_calibration", "marker",
    "skin_points", "build_au_library", "express", "landmark_table", "load_facs",
    "model_au_library", "parse_weight_args", "read_expression_file", "read_model_with_library",
    "write_expression_file",
    "run_au_library", "unit_forces", "write_au_outputs", "MuscleSolutions", "library_units",
    "solve_muscles", "muscle_gains",
]
