"""Tissue model: skin-to-skull springs with CT-derived stiffness, surface tensors, boundary maps.

Seed paper sec. 4.2-4.3. The face nodes are projected onto the skull; main
and strut springs join them to the skull; each spring's stiffness is the
series integral of the tissue moduli along it (eq. 18-19,
k = A / sum_i l_i / E_i); the surface tensors alpha, beta and the rigid
region are painted maps in (u, v) or anatomical defaults.

Units: lengths mm, areas mm^2, moduli kPa (tables) = 1e-3 N/mm^2,
stiffness N/mm, alpha N/mm, beta N mm -- those of :mod:`pipeline.fem`.

Typical use::

    from pipeline import tissue, fem

    model = tissue.build_tissue_model(face, skull, labels)      # TissueModel
    mesh = fem.TriMesh(uv, tris)
    basis = fem.HCTBasis(mesh)
    system = fem.assemble(basis, alpha=model.alpha, beta=model.beta,
                          springs=model.fem_springs())
    solver = fem.factorize(system, essential=fem.essential_dofs(basis, model.boundary))
    d = model.anchor_displacements({1: jaw_motion})               # (S, 3) moved bone
    coeffs = solver.solve(fem.spring_rhs(system, d))

On a model folder: :func:`run_tissue` (``facefem tissue MODEL``).
"""

from ._maps import (
    MAP_NAMES,
    MAP_RANGES,
    UVCanvas,
    default_maps,
    image_from_element_values,
    image_from_vertex_values,
    locate_pixels,
    map_values_at,
    maps_from_vtp,
    pixel_to_uv,
    read_map_image,
    skin_tensors,
    uv_to_pixel,
    write_colour_png,
    write_map_png,
)
from ._model import (
    FLAG_AIR,
    FLAG_REPAIRED,
    FLAG_RIGID,
    FLAG_TEMPLATE,
    MAIN,
    STRUT,
    TissueModel,
    build_tissue_model,
)
from ._output import face_with_maps, springs_polydata, stiffness_image, summary, write_stiffness_png
from ._run import describe_result, find_model_files, run_tissue
from ._stiffness import (
    fill_air,
    fill_air_fractions,
    fraction_lengths,
    run_lengths,
    sample_classes,
    sample_fractions,
    series_stiffness,
    template_run_lengths,
)
from ._surface import as_surface
from ._table import (
    DEFAULT_LABELS,
    DEFAULT_MODULI_KPA,
    DEFAULT_TEMPLATE_THICKNESS_MM,
    REQUIRED_CLASSES,
    TissueTable,
    default_tissue_table,
    load_tissue_table,
)

__all__ = [
    "DEFAULT_LABELS", "DEFAULT_MODULI_KPA", "DEFAULT_TEMPLATE_THICKNESS_MM", "FLAG_AIR",
    "FLAG_REPAIRED", "FLAG_RIGID", "FLAG_TEMPLATE", "MAIN", "MAP_NAMES", "MAP_RANGES",
    "REQUIRED_CLASSES", "STRUT", "TissueModel", "TissueTable",
    "UVCanvas", "as_surface", "build_tissue_model", "default_maps", "default_tissue_table",
    "describe_result",
    "face_with_maps", "fill_air", "fill_air_fractions", "find_model_files", "fraction_lengths",
    "image_from_element_values", "image_from_vertex_values", "load_tissue_table", "locate_pixels",
    "map_values_at", "maps_from_vtp", "pixel_to_uv", "read_map_image", "run_lengths", "run_tissue",
    "sample_classes", "sample_fractions", "series_stiffness", "skin_tensors", "springs_polydata",
    "stiffness_image", "summary", "template_run_lengths", "uv_to_pixel",
    "write_colour_png", "write_map_png", "write_stiffness_png",
]
