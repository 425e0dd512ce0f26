"""A predicted face against a target surface: alignment, signed distance, unit numbers.

:func:`compare_surfaces` (numpy and scipy only):

1. the aesthetic units and the stable region on the predicted face, from its landmarks
   in its (u, v) (:func:`pipeline.validation.aesthetic_units`);
2. the start: when both surfaces carry at least three common landmarks not on a line,
   their Kabsch fit (the upper-face ones, glabella, nasion, canthi and pronasale, when
   three of them are there; else all common ones); otherwise both the identity and the
   translation of the predicted face's centroid onto the target's;
3. trimmed point-to-plane ICP of the stable region onto the target
   (:func:`pipeline.validation.icp`) from each start; the run whose stable points end
   closest to the target (median distance to the nearest target vertex) is kept;
4. the signed distance of every predicted vertex to the target's triangles
   (:func:`pipeline.validation.signed_distance`: + outside the target; NaN where the
   target does not reach). The target's normals are turned round when they point into
   the head (median of n_pred . n_target over the stable region < 0);
5. the checks: the median |d| over the stable region is at most
   ``max_stable_median_mm`` and at least ``min_coverage`` of its vertices have a
   distance (else the surfaces do not overlap); every unit has at least ``min_points``
   vertices with a distance, covering at least ``min_coverage`` of the unit, and at
   least ``min_points`` target vertices whose nearest predicted vertex, within
   ``near_mm``, lies in it;
6. the numbers per unit and over all units (:func:`distance_statistics`).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.spatial import cKDTree

from .._progress import Progress, report
from ..errors import InputError
from ..geometry import RigidTransform, vertex_normals
from ._align import Alignment, icp, kabsch
from ._distance import border_edges, signed_distance
from ._statistics import distance_statistics
from ._units import UNIT_CODES, UNITS, aesthetic_units

__all__ = ["Comparison", "align_region", "compare_surfaces"]

#: Landmarks surgery does not move (used first for the start of the alignment).
UPPER_FACE_LANDMARKS = ("glabella", "nasion", "endocanthion_l", "endocanthion_r",
                        "exocanthion_l", "exocanthion_r", "pronasale")


def align_region(points, target_points, target_triangles, landmarks: Mapping[str, Any],
                 target_landmarks: Mapping[str, Any], *, trim: float = 0.9,
                 target_normals=None, centroid_of=None) -> tuple[str, Alignment]:
    """Steps 2 and 3 of :func:`compare_surfaces`: the starts and the ICP of a region.

    Parameters
    ----------
    points : (S, 3) array_like
        The region to align (mm), e.g. the predicted face's stable region.
    target_points, target_triangles : (T, 3) array_like
        The target surface.
    landmarks, target_landmarks : mapping name -> (3,)
        Of the surface the region belongs to, and of the target.
    trim : float
        The ICP's kept fraction of pairs.
    target_normals : (T, 3) array_like, optional
        Default: from the triangles.
    centroid_of : (N, 3) array_like, optional
        Points whose centroid the "centroids" start moves onto the target's (default
        ``points``).

    Returns
    -------
    (start, Alignment)
        The start's name and the ICP run (source -> target) that ends closest.
    """
    p = np.asarray(points, float)
    tp = np.asarray(target_points, float)
    tt = np.asarray(target_triangles, np.int64)
    tn = vertex_normals(tp, tt, degenerate="zero") if target_normals is None else \
        np.asarray(target_normals, float)
    border = np.zeros(len(tp), bool)
    border[border_edges(tt).ravel()] = True
    c = np.asarray(p if centroid_of is None else centroid_of, float).mean(0)
    starts = [("identity", RigidTransform.identity()),
              ("centroids", RigidTransform(np.eye(3), tp.mean(0) - c))]
    common = [k for k in sorted(landmarks) if k in target_landmarks]
    upper = [k for k in common if k in UPPER_FACE_LANDMARKS]
    for use in (upper, common):
        if len(use) >= 3:
            try:
                fit = kabsch([landmarks[k] for k in use], [target_landmarks[k] for k in use])
            except InputError:  # collinear: try the next set
                continue
            starts = [(f"landmarks ({', '.join(use)})", fit)]  # the landmarks decide
            break
    runs = [(name, icp(p, tp, tn, initial=t0, border=border, trim=trim)) for name, t0 in starts]
    return min(runs, key=lambda r: r[1].median_mm)


@dataclass
class Comparison:
    """What :func:`compare_surfaces` found (arrays per predicted vertex).

    Attributes
    ----------
    signed_distance : (N,) ndarray
        mm, + where the prediction lies outside the target; NaN where the target does
        not reach.
    unit : (N,) int ndarray
        0 none, 1..7 the codes of :data:`UNITS`.
    stable : (N,) bool ndarray
        The vertices the alignment used.
    target_to_predicted : RigidTransform
        Maps target coordinates onto the predicted face's (LPS mm).
    alignment : Alignment
        The ICP run (its transform: predicted -> target).
    start : str
        "identity", "centroids" or "landmarks (name, ...)".
    units : dict name -> dict
        :func:`distance_statistics` of each unit, with ``target_points`` and
        ``coverage_pct``.
    overall : dict
        The same over all units' vertices.
    stable_median_mm : float
        Median |d| over the stable region after the alignment.
    target_normals_flipped : bool
    settings : dict
        The thresholds used.
    warnings : list of str
        The ICP did not converge; the stable region leaves a motion weakly determined
        (conditioning below 1e-3: e.g. a scan that ends at the brows).
    """

    signed_distance: np.ndarray
    unit: np.ndarray
    stable: np.ndarray
    target_to_predicted: RigidTransform
    alignment: Alignment
    start: str
    units: dict[str, dict[str, Any]]
    overall: dict[str, Any]
    stable_median_mm: float
    target_normals_flipped: bool
    settings: dict[str, Any] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)

    def to_json(self) -> dict[str, Any]:
        """A JSON-ready document: the transform, the start, the alignment's run, the
        per-unit table, the overall numbers and the settings."""
        a = self.alignment
        return {
            "transform_target_to_predicted": self.target_to_predicted.to_json(),
            "start": self.start,
            "alignment": {"method": "trimmed point-to-plane ICP on the stable region "
                                    "(forehead, nose bridge)",
                          "iterations": a.iterations, "converged": a.converged,
                          "rms_mm": a.rms_mm, "pairs": a.pairs,
                          "conditioning": a.conditioning,
                          "stable_points": int(self.stable.sum()),
                          "stable_median_abs_mm": self.stable_median_mm},
            "target_normals_flipped": self.target_normals_flipped,
            "sign": "+ where the predicted face lies outside the target surface",
            "unit_codes": {"none": 0, **UNIT_CODES},
            "units": self.units,
            "overall": self.overall,
            "settings": self.settings,
            "warnings": self.warnings,
        }


def _as_surface_arrays(surface, what: str):
    pts = np.asarray(surface.points, float)
    tris = np.asarray(surface.triangles, np.int64)
    if len(pts) < 3 or len(tris) == 0:
        raise InputError(f"the {what} surface is empty ({len(pts)} points, {len(tris)} "
                         "triangles)")
    return pts, tris


def compare_surfaces(predicted, target, *, landmarks: Mapping[str, Any] | None = None,
                     lip_line_uv=None, max_stable_median_mm: float = 3.0,
                     min_coverage: float = 0.5, min_points: int = 20, near_mm: float = 5.0,
                     trim: float = 0.9, border_tol_mm: float = 0.5,
                     progress: Progress | None = None) -> Comparison:
    """Compare a predicted face with a target surface (module docstring).

    Parameters
    ----------
    predicted : pipeline.model.Surface
        A FaceFEM face: triangles, (u, v) and landmarks (LPS mm).
    target : pipeline.model.Surface
        Any triangle surface (mm), e.g. a post-operative 3-D photograph; its landmarks,
        when it has some, start the alignment.
    landmarks : mapping name -> (3,), optional
        Landmarks of the predicted face (mm), replacing or adding to its own.
    lip_line_uv : (L, 2) array_like, optional
        The lip line in (u, v) (default: the face's field data ``mouth``, else the
        stomion's height).
    max_stable_median_mm : float
        Largest median |d| over the stable region that counts as overlapping, mm.
    min_coverage : float in (0, 1]
        Least share of a unit's (and of the stable region's) vertices with a distance.
    min_points : int
        Least number of measured vertices, and of target vertices near, per unit.
    near_mm : float
        Radius of "near" for the target vertices of a unit, mm.
    trim : float
        The ICP's kept fraction of pairs.
    border_tol_mm : float
        See :func:`signed_distance`.
    progress : callable(fraction, message), optional

    Returns
    -------
    Comparison

    Raises
    ------
    InputError
        An empty surface; a face without (u, v); the surfaces do not overlap after the
        alignment; a unit with too few points (the message names the unit and the
        threshold).
    LandmarkError
        The units' landmarks are missing or out of order.
    """
    for name, value, lo, hi in (("min_coverage", min_coverage, 0.0, 1.0),
                                ("trim", trim, 0.0, 1.0)):
        if not lo < float(value) <= hi:
            raise InputError(f"{name} must be in ({lo:g}, {hi:g}], got {value!r}")
    for name, value in (("max_stable_median_mm", max_stable_median_mm), ("near_mm", near_mm),
                        ("border_tol_mm", border_tol_mm)):
        if not float(value) > 0:
            raise InputError(f"{name} must be > 0 mm, got {value!r}")
    if int(min_points) < 1:
        raise InputError(f"min_points must be >= 1, got {min_points!r}")
    settings = {"max_stable_median_mm": max_stable_median_mm, "min_coverage": min_coverage,
                "min_points": int(min_points), "near_mm": near_mm, "trim": trim,
                "border_tol_mm": border_tol_mm}
    pp, pt = _as_surface_arrays(predicted, "predicted")
    tp, tt = _as_surface_arrays(target, "target")
    uv = predicted.require_uv()

    # 1. units
    report(progress, 0.05, "aesthetic units")
    lms = {k: np.asarray(v, float).reshape(3) for k, v in predicted.landmarks.items()}
    lms.update({str(k): np.asarray(v, float).reshape(3) for k, v in (landmarks or {}).items()})
    names = sorted(lms)
    lm_uv = {}
    if names:
        _, _, _, luv = predicted.closest(np.array([lms[k] for k in names]))
        lm_uv = dict(zip(names, luv, strict=True))
    if lip_line_uv is None:
        mouth = predicted.field_data.get("mouth")
        if isinstance(mouth, Mapping) and mouth.get("lip_line_uv") is not None:
            lip_line_uv = mouth["lip_line_uv"]
    unit, stable = aesthetic_units(uv, lm_uv, lip_line_uv=lip_line_uv)
    if stable.sum() < max(3 * int(min_points), 30):
        raise InputError(f"the predicted face has only {int(stable.sum())} vertices in its "
                         f"stable region (forehead, nose bridge); the alignment needs at least "
                         f"{max(3 * int(min_points), 30)}")

    # 2.-3. the starts and the ICP of the stable region
    report(progress, 0.15, "aligning the stable region (forehead, nose bridge)")
    tn = vertex_normals(tp, tt, degenerate="zero")
    start, al = align_region(pp[stable], tp, tt, lms, target.landmarks, trim=trim,
                             target_normals=tn, centroid_of=pp)
    move = al.transform

    # 4. signed distance (target normals outwards, as the predicted face's)
    report(progress, 0.55, "signed distance to the target")
    x = move.apply(pp)
    pn = predicted.normals @ move.rotation.T
    _, j = cKDTree(tp).query(x[stable])
    flipped = bool(np.median(np.einsum("ij,ij->i", pn[stable], tn[j])) < 0)
    if flipped:
        tn = -tn
    d, _ = signed_distance(x, tp, tt, target_normals=tn, border_tol_mm=border_tol_mm)

    # 5. checks
    report(progress, 0.85, "unit statistics")
    ds = d[stable]
    cov = float(np.isfinite(ds).mean())
    med = float(np.nanmedian(np.abs(ds))) if np.isfinite(ds).any() else float("inf")
    if cov < min_coverage or not med <= max_stable_median_mm:
        raise InputError(
            f"the surfaces do not overlap after alignment: over the stable region (forehead, "
            f"nose bridge) the median distance is {med:.2f} mm (at most "
            f"{max_stable_median_mm:g} mm allowed) and {100 * cov:.0f} % of it meets the target "
            f"(at least {100 * min_coverage:.0f} % needed); check that both are the same "
            "head in mm, or give landmarks on both to start the alignment")
    tree = cKDTree(x)
    dist_t, nearest = tree.query(tp)
    t_unit = np.where(dist_t <= near_mm, unit[nearest], 0)
    units: dict[str, dict[str, Any]] = {}
    for name in UNITS:
        sel = unit == UNIT_CODES[name]
        st = distance_statistics(d[sel])
        n_all = int(sel.sum())
        st["target_points"] = int((t_unit == UNIT_CODES[name]).sum())
        st["coverage_pct"] = 100.0 * st["points"] / n_all if n_all else 0.0
        if n_all < min_points:
            raise InputError(f"the predicted face has only {n_all} vertices in the {name} unit "
                             f"(at least {min_points} needed): its mesh does not reach there")
        if st["points"] < min_points or st["coverage_pct"] < 100 * min_coverage:
            raise InputError(f"the target does not cover the {name} unit: {st['points']} of its "
                             f"{n_all} vertices ({st['coverage_pct']:.0f} %) meet the target (at "
                             f"least {min_points} and {100 * min_coverage:.0f} % needed)")
        if st["target_points"] < min_points:
            raise InputError(f"the target has only {st['target_points']} points near the {name} "
                             f"unit (within {near_mm:g} mm; at least {min_points} needed); if it "
                             "does cover that unit, the alignment went wrong: give landmarks "
                             "on both surfaces")
        units[name] = st
    overall = distance_statistics(d[unit > 0])
    warnings = []
    if not al.converged:
        warnings.append(f"the alignment did not converge in {al.iterations} ICP iterations")
    if al.conditioning < 1e-3:
        warnings.append(f"the stable region (forehead, nose bridge) leaves the alignment weakly "
                        f"determined along one motion (conditioning {al.conditioning:.1e}): "
                        "check the alignment in compare.vtp")
    report(progress, 1.0, "compared")
    return Comparison(d, unit, stable, move.inverse(), al, start, units, overall, med, flipped,
                      settings, warnings)
