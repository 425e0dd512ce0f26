"""Intensity refinement of the cryosection -> CT registration (seed paper section
4.1, "registering of the cryosections and the computer tomographies"), after the
fiducial fit of :mod:`._registration`.

:func:`refine_mutual_information` starts from the fiducial fit and maximises
the Mattes mutual information between the CT and one channel of the
cryosection (Mattes et al. 2003, "PET-CT image registration in the chest
using free-form deformations", IEEE TMI 22(1); ITK's v4 registration
framework, Avants et al. 2014, Front. Neuroinform. 8:44), multi-resolution,
with a rigid, similarity or affine correction. ITK is imported lazily.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Sequence
from typing import Any

import numpy as np

from ..errors import InputError
from ..io import Volume
from ._registration import RegistrationResult

__all__ = ["MI_KINDS", "MIRefinement", "refine_mutual_information"]

#: Refinement transform kinds and the ITK transform optimised for each.
MI_KINDS = ("rigid", "similarity", "affine")

#: Rec. ITU-R BT.601 luma weights, for ``channel="luminance"``.
_LUMA = np.array([0.299, 0.587, 0.114])

#: Guard rail: below this mutual information (ITK's Mattes value, about nats) the two
#: images are unrelated (noise against a CT gives ~3e-4, the phantom's CT and cryosection ~0.7).
_MIN_MI = 0.01

#: At most this many fixed voxels enter the dense before/after metric evaluation.
_EVAL_VOXELS = 1_000_000


@dataclasses.dataclass
class MIRefinement(RegistrationResult):
    """A cryo -> CT transform refined by mutual information, with its diagnostics.

    The inherited fields describe the *returned* transform: the refined one
    when ``accepted``, else the initial (fiducial) one. ``residuals_mm`` are
    the fiducial residuals of that transform (empty without fiducials).

    Attributes
    ----------
    accepted : bool
        False when a guard rail rejected the refinement (see ``warnings``).
    initial_matrix : (4, 4) ndarray
        The starting (fiducial) moving -> fixed transform.
    initial_residuals_mm : (N,) ndarray
        Fiducial residuals of ``initial_matrix``, mm.
    candidate_matrix : (4, 4) ndarray
        What the optimiser found (equal to ``matrix`` when accepted).
    candidate_residuals_mm : (N,) ndarray
        Fiducial residuals of ``candidate_matrix``, mm.
    metric_initial, metric_final : float
        Mattes mutual information metric (ITK's sign: negative MI, lower is
        better) of the initial and candidate transforms, evaluated densely on
        the same (at most ~1e6 voxel) subgrid of the fixed volume.
    iterations : list of int
        Optimiser iterations per resolution level.
    stop_condition : str
        ITK's stop description of the last level.
    moved_mm : float
        Max over the corners of the fixed volume's foreground box of
        ``|candidate(p) - initial(p)|`` mapped to the fixed frame, mm (for an
        affine difference the max over the box is at a corner).
    moved_fiducials_mm : float
        The same over the fixed-frame fiducials (NaN without fiducials).
    max_shift_mm : float
        The ``moved_mm`` limit above which the refinement is rejected.
    seconds : float
        Wall time of the refinement.
    """

    accepted: bool = True
    initial_matrix: np.ndarray = dataclasses.field(default_factory=lambda: np.eye(4))
    initial_residuals_mm: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0))
    candidate_matrix: np.ndarray = dataclasses.field(default_factory=lambda: np.eye(4))
    candidate_residuals_mm: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0))
    metric_initial: float = math.nan
    metric_final: float = math.nan
    iterations: list[int] = dataclasses.field(default_factory=list)
    stop_condition: str = ""
    moved_mm: float = math.nan
    moved_fiducials_mm: float = math.nan
    max_shift_mm: float = math.nan
    seconds: float = 0.0

    def to_json(self) -> dict[str, Any]:
        out = super().to_json()

        def _res(r: np.ndarray) -> dict[str, float]:
            return {n: float(v) for n, v in zip(self.names, r, strict=False)}

        def _num(v: float) -> float | None:
            return float(v) if math.isfinite(v) else None

        out["refinement"] = {
            "method": "mattes_mutual_information",
            "accepted": bool(self.accepted),
            "initial_matrix": np.asarray(self.initial_matrix).tolist(),
            "initial_residuals_mm": _res(self.initial_residuals_mm),
            "candidate_matrix": np.asarray(self.candidate_matrix).tolist(),
            "candidate_residuals_mm": _res(self.candidate_residuals_mm),
            "metric_initial": _num(self.metric_initial),
            "metric_final": _num(self.metric_final),
            "iterations": list(self.iterations),
            "stop_condition": self.stop_condition,
            "moved_mm": _num(self.moved_mm),
            "moved_fiducials_mm": _num(self.moved_fiducials_mm),
            "max_shift_mm": _num(self.max_shift_mm),
            "seconds": float(self.seconds),
        }
        return out


def _import_itk_registration():
    """Import ITK and check its v4 registration classes; one-line InputError if missing."""
    try:
        import itk

        for name in ("ImageRegistrationMethodv4", "MattesMutualInformationImageToImageMetricv4",
                     "RegularStepGradientDescentOptimizerv4",
                     "RegistrationParameterScalesFromPhysicalShift", "Similarity3DTransform"):
            getattr(itk, name)
    except (ImportError, AttributeError) as exc:
        raise InputError(
            "mutual-information refinement needs ITK's registration module "
            "(pip install itk-registration)"
        ) from exc
    return itk


def _itk_image(itk: Any, volume: Volume, array: np.ndarray, *, stride: int = 1) -> Any:
    """A float32 ``itk.Image`` of ``array`` (Z, Y, X) on ``volume``'s grid.

    ``stride`` subsamples every axis (voxel 0 stays put, spacing grows). The
    array is copied: ITK must not see the read-only Volume buffer.
    """
    a = np.array(array[::stride, ::stride, ::stride], dtype=np.float32, order="C")
    img = itk.image_from_array(a)
    img.SetSpacing([float(s) * stride for s in volume.spacing])
    img.SetOrigin([float(o) for o in volume.origin])
    # ITK's direction matrix has the same meaning as ours: columns = index axes in LPS
    img.SetDirection(itk.matrix_from_array(np.array(volume.direction, dtype=np.float64)))
    return img


def _itk_affine(itk: Any, matrix: np.ndarray) -> Any:
    """``itk.AffineTransform`` computing ``x -> matrix[:3, :3] x + matrix[:3, 3]``."""
    t = itk.AffineTransform[itk.D, 3].New()
    t.SetMatrix(itk.matrix_from_array(np.array(matrix[:3, :3], dtype=np.float64)))
    t.SetTranslation([float(v) for v in matrix[:3, 3]])
    return t


def _itk_matrix(itk: Any, transform: Any) -> np.ndarray:
    """(4, 4) homogeneous matrix of a matrix-offset ITK transform."""
    m = np.eye(4)
    m[:3, :3] = itk.array_from_matrix(transform.GetMatrix())
    m[:3, 3] = [float(v) for v in transform.GetOffset()]
    return m


def _moving_channel(moving: Volume, channel: int | str) -> np.ndarray:
    arr = np.asarray(moving.array)
    if arr.ndim == 3:
        return arr
    if channel == "luminance":
        if arr.shape[3] >= 3:
            return arr[..., :3].astype(np.float32) @ _LUMA.astype(np.float32)
        return arr.astype(np.float32).mean(axis=3)
    return arr[..., int(channel)]


def _foreground_corners(fixed: np.ndarray, volume: Volume, stride: int) -> np.ndarray:
    """(8, 3) fixed-frame corners of the box of voxels above Otsu's threshold (the head)."""
    from skimage.filters import threshold_otsu

    sub = np.asarray(fixed)[::stride, ::stride, ::stride]
    mask = sub > threshold_otsu(sub) if sub.max() > sub.min() else np.ones(sub.shape, bool)
    kji = np.argwhere(mask)
    lo, hi = kji.min(0) * stride, kji.max(0) * stride
    ijk = np.array([[i, j, k] for i in (lo[2], hi[2]) for j in (lo[1], hi[1])
                    for k in (lo[0], hi[0])], float)
    return volume.index_to_world(ijk)


def _max_shift(a: np.ndarray, b: np.ndarray, pts: np.ndarray) -> float:
    """max_p |a(p) - b(p)| over (N, 3) points for (4, 4) maps a, b."""
    d = pts @ (a[:3, :3] - b[:3, :3]).T + (a[:3, 3] - b[:3, 3])
    return float(np.linalg.norm(d, axis=1).max())


def _decompose(a: np.ndarray) -> tuple[float, np.ndarray]:
    """Scale and rotation factor of a linear map (polar decomposition)."""
    u, _, vt = np.linalg.svd(a)
    rot = u @ vt
    if np.linalg.det(rot) < 0:  # mirrored map: report the proper rotation nearest to it
        u[:, -1] *= -1
        rot = u @ vt
    s = float(abs(np.linalg.det(a)) ** (1 / 3))
    return s, rot


def _check_refine_options(
    fixed: Volume, moving: Volume, kind: str, channel: int | str,
    shrink_factors: Sequence[int], smoothing_sigmas: Sequence[float] | None,
    sampling: float, iterations: int, bins: int, step_mm: float | None,
    min_step_mm: float | None, relaxation: float, max_shift_mm: float | None,
) -> tuple[list[int], list[float]]:
    if not isinstance(fixed, Volume) or not isinstance(moving, Volume):
        raise InputError("fixed and moving must be Volume objects; got "
                         f"{type(fixed).__name__} and {type(moving).__name__}")
    if fixed.array.ndim != 3:
        raise InputError(f"fixed must be a scalar (Z, Y, X) volume; got shape {fixed.array.shape}")
    if kind not in MI_KINDS:
        raise InputError(f"kind must be one of {MI_KINDS}; got {kind!r}")
    if moving.array.ndim == 4:
        nc = moving.array.shape[3]
        ok = channel == "luminance" or (
            isinstance(channel, (int, np.integer)) and not isinstance(channel, bool)
            and 0 <= int(channel) < nc)
        if not ok:
            raise InputError(
                f"channel must be 'luminance' or an index 0..{nc - 1}; got {channel!r}")
    try:
        shrink = [int(f) for f in shrink_factors]
    except (TypeError, ValueError) as exc:
        raise InputError(f"shrink_factors must be a sequence of integers; got "
                         f"{shrink_factors!r}") from exc
    if not shrink or any(f < 1 or f != g for f, g in zip(shrink, shrink_factors, strict=True)):
        raise InputError(f"shrink_factors must be integers >= 1; got {shrink_factors!r}")
    smallest = min(fixed.shape)
    if max(shrink) > smallest // 4:
        raise InputError(
            f"shrink_factors must leave at least 4 voxels per axis of the {fixed.shape} fixed "
            f"grid (max {max(1, smallest // 4)}); got {shrink_factors!r}")
    if smoothing_sigmas is None:
        sigmas = [f / 2.0 if f > 1 else 0.0 for f in shrink]
    else:
        try:
            sigmas = [float(s) for s in smoothing_sigmas]
        except (TypeError, ValueError) as exc:
            raise InputError(f"smoothing_sigmas must be numbers; got {smoothing_sigmas!r}") from exc
        if len(sigmas) != len(shrink) or not all(math.isfinite(s) and s >= 0 for s in sigmas):
            raise InputError(
                f"smoothing_sigmas must be {len(shrink)} numbers >= 0 (one per level of "
                f"shrink_factors); got {smoothing_sigmas!r}")
    if not (isinstance(sampling, (int, float)) and 0 < sampling <= 1):
        raise InputError(f"sampling must be a fraction in (0, 1]; got {sampling!r}")
    if not (isinstance(iterations, (int, np.integer)) and iterations >= 1):
        raise InputError(f"iterations must be an integer >= 1; got {iterations!r}")
    if not (isinstance(bins, (int, np.integer)) and bins >= 5):
        raise InputError(f"bins must be an integer >= 5 (ITK's Mattes minimum); got {bins!r}")
    for name, val in (("step_mm", step_mm), ("min_step_mm", min_step_mm),
                      ("max_shift_mm", max_shift_mm)):
        if val is not None and not (isinstance(val, (int, float)) and math.isfinite(val)
                                    and val > 0):
            raise InputError(f"{name} must be a positive number of mm; got {val!r}")
    if step_mm is not None and min_step_mm is not None and min_step_mm >= step_mm:
        raise InputError(
            f"min_step_mm must be smaller than step_mm ({step_mm!r}); got {min_step_mm!r}")
    if not (isinstance(relaxation, (int, float)) and 0 < relaxation < 1):
        raise InputError(f"relaxation must be in (0, 1); got {relaxation!r}")
    return shrink, sigmas


def refine_mutual_information(
    fixed: Volume,
    moving: Volume,
    initial: RegistrationResult | np.ndarray,
    *,
    fixed_points: np.ndarray | None = None,
    moving_points: np.ndarray | None = None,
    kind: str = "similarity",
    channel: int | str = "luminance",
    shrink_factors: Sequence[int] = (4, 2, 1),
    smoothing_sigmas: Sequence[float] | None = None,
    sampling: float = 0.2,
    iterations: int = 200,
    bins: int = 32,
    step_mm: float | None = None,
    min_step_mm: float | None = None,
    relaxation: float = 0.5,
    max_shift_mm: float | None = None,
    seed: int = 0,
) -> MIRefinement:
    """Refine a moving -> fixed (cryo -> CT) transform by Mattes mutual information.

    ITK's v4 framework (``ImageRegistrationMethodv4``) with the fixed CT,
    one channel of the moving cryosection, and the initial (fiducial) map as
    the moving initial transform. It optimises a correction ``C`` acting in
    the fixed frame, centred on the fixed volume's foreground box, starting
    at the identity: ITK maps fixed points to moving points,
    ``p_moving = M0^-1 (C(p_fixed))``, so the result is
    ``M = C^-1 M0`` (``p_fixed = M p_moving``). Regular-step gradient descent
    with parameter scales from physical shifts; the first step of every level
    moves the image by ``step_mm``; a level stops when the step falls below
    ``min_step_mm``, after ``iterations`` or at ITK's gradient tolerance.

    Parameters
    ----------
    fixed : Volume
        Scalar (Z, Y, X) volume, e.g. the CT.
    moving : Volume
        (Z, Y, X) or colour (Z, Y, X, C) volume, e.g. the cryosection.
    initial : RegistrationResult or (4, 4) ndarray
        Starting moving -> fixed map (world mm), e.g. from :func:`register_points`.
    fixed_points, moving_points : (N, 3) float ndarray, optional
        Fiducials in the fixed and moving frames (mm), to report residuals
        of the initial and refined transforms. Both or neither.
    kind : {"rigid", "similarity", "affine"}
        Correction optimised (Euler3D, Similarity3D, Affine). "rigid" keeps the
        initial scale.
    channel : int or "luminance"
        Channel of a colour moving volume (BT.601 luma by default).
    shrink_factors : sequence of int
        Fixed-grid shrink factor per resolution level, coarse to fine.
    smoothing_sigmas : sequence of float, optional
        Gaussian sigma per level in voxels of the full-resolution fixed grid
        (largest spacing); default ``shrink / 2`` (0 at shrink 1).
    sampling : float
        Number of random metric samples per level as a fraction of the
        level's fixed voxels, (0, 1].
    iterations : int
        Maximum optimiser iterations per level.
    bins : int
        Histogram bins of the Mattes metric (>= 5).
    step_mm : float, optional
        Largest physical shift of the first step of each level; default the
        largest fixed voxel size.
    min_step_mm : float, optional
        Convergence: stop a level when the step is shorter; default
        ``step_mm / 100``.
    relaxation : float
        Step reduction factor when the gradient direction reverses, (0, 1).
    max_shift_mm : float, optional
        Guard rail: reject the refinement (keep ``initial``, add a warning)
        when it moves any point of the fixed foreground box by more than
        this; default ``2 * fiducial RMS + 3 * largest fixed voxel size``.
    seed : int
        Seed of ITK's random sampling (reproducible results).

    Returns
    -------
    MIRefinement
        The refined map, or the initial one with a warning when ITK failed
        (e.g. the image left the moving volume), the refinement moved points
        further than ``max_shift_mm``, the final mutual information is below
        0.01 (unrelated images), or the metric did not improve on the initial
        map (both evaluated densely on the same fixed subgrid).

    Raises
    ------
    InputError
        For invalid parameters (the message names the parameter) or when
        ITK's registration module is missing.
    """
    t_start = time.perf_counter()
    shrink, sigmas = _check_refine_options(
        fixed, moving, kind, channel, shrink_factors, smoothing_sigmas, sampling, iterations,
        bins, step_mm, min_step_mm, relaxation, max_shift_mm)
    if isinstance(initial, RegistrationResult):
        m0 = np.asarray(initial.matrix, float)
        kind0, names, warn0 = initial.kind, list(initial.names), list(initial.warnings)
    else:
        m0 = np.asarray(initial, float)
        names, warn0 = [], []
    if m0.shape != (4, 4) or not np.isfinite(m0).all() or abs(np.linalg.det(m0[:3, :3])) < 1e-12:
        raise InputError(f"initial must be a finite invertible 4x4 matrix; got {m0!r}")
    if not isinstance(initial, RegistrationResult):
        gram = m0[:3, :3].T @ m0[:3, :3]
        kind0 = "similarity" if np.allclose(gram, np.eye(3) * gram.trace() / 3,
                                            rtol=0, atol=1e-9 * gram.trace()) else "affine"
    if (fixed_points is None) != (moving_points is None):
        raise InputError("fixed_points and moving_points must be given together")
    if fixed_points is not None:
        fp, mp = np.asarray(fixed_points, float), np.asarray(moving_points, float)
        if fp.ndim != 2 or fp.shape[1] != 3 or fp.shape != mp.shape:
            raise InputError(
                "fixed_points and moving_points must be (N, 3) arrays of the same shape; got "
                f"{fp.shape} and {mp.shape}")
        if len(names) != len(fp):
            names = [f"F{i + 1}" for i in range(len(fp))]
    else:
        fp = mp = np.zeros((0, 3))
        names = []
    itk = _import_itk_registration()

    step = float(step_mm) if step_mm is not None else float(max(fixed.spacing))
    min_step = float(min_step_mm) if min_step_mm is not None else step / 100.0
    fixed_arr = np.asarray(fixed.array)
    eval_stride = max(1, math.ceil((fixed_arr.size / _EVAL_VOXELS) ** (1 / 3)))
    corners = _foreground_corners(fixed_arr, fixed, eval_stride)
    centre = corners.mean(0)

    image_f = itk.Image[itk.F, 3]
    fixed_img = _itk_image(itk, fixed, fixed_arr)
    moving_img = _itk_image(itk, moving, _moving_channel(moving, channel))
    eval_img = fixed_img if eval_stride == 1 else _itk_image(itk, fixed, fixed_arr,
                                                              stride=eval_stride)
    metric_type = itk.MattesMutualInformationImageToImageMetricv4[image_f, image_f]

    def metric_at(matrix: np.ndarray) -> float:
        m = metric_type.New()
        m.SetNumberOfHistogramBins(int(bins))
        m.SetFixedImage(eval_img)
        m.SetMovingImage(moving_img)
        m.SetMovingTransform(_itk_affine(itk, np.linalg.inv(matrix)))
        m.SetVirtualDomainFromImage(eval_img)
        m.Initialize()
        return float(m.GetValue())

    if kind == "rigid":
        corr = itk.Euler3DTransform[itk.D].New()
    elif kind == "similarity":
        corr = itk.Similarity3DTransform[itk.D].New()
    else:
        corr = itk.AffineTransform[itk.D, 3].New()
    corr.SetIdentity()
    corr.SetCenter([float(c) for c in centre])

    metric = metric_type.New()
    metric.SetNumberOfHistogramBins(int(bins))
    optimizer = itk.RegularStepGradientDescentOptimizerv4[itk.D].New()
    scales = itk.RegistrationParameterScalesFromPhysicalShift[metric_type].New()
    scales.SetMetric(metric)
    optimizer.SetScalesEstimator(scales)
    # learning rate re-estimated at the first iteration of every level so that
    # the first step shifts the image by step_mm (ITK: MaximumStepSizeInPhysicalUnits)
    optimizer.SetDoEstimateLearningRateOnce(True)
    optimizer.SetMaximumStepSizeInPhysicalUnits(step)
    optimizer.SetLearningRate(1.0)
    optimizer.SetMinimumStepLength(0.0)
    optimizer.SetRelaxationFactor(float(relaxation))
    optimizer.SetNumberOfIterations(int(iterations))
    optimizer.ReturnBestParametersAndValueOn()

    reg = itk.ImageRegistrationMethodv4[image_f, image_f].New()
    reg.SetFixedImage(fixed_img)
    reg.SetMovingImage(moving_img)
    reg.SetMetric(metric)
    reg.SetOptimizer(optimizer)
    reg.SetMovingInitialTransform(_itk_affine(itk, np.linalg.inv(m0)))
    reg.SetInitialTransform(corr)
    reg.InPlaceOn()
    reg.SetNumberOfLevels(len(shrink))
    reg.SetShrinkFactorsPerLevel(shrink)
    reg.SmoothingSigmasAreSpecifiedInPhysicalUnitsOn()
    reg.SetSmoothingSigmasPerLevel([s * float(max(fixed.spacing)) for s in sigmas])
    # random samples (jittered off the voxel centres) even at sampling=1: grid-aligned
    # samples give MI interpolation artefacts (Pluim et al. 2000, Comput. Vis. Image Underst.
    # 77(2)); on the small phantom dense grid sampling stalled 2.5 mm off, random 0.4 mm
    reg.SetMetricSamplingStrategy(
        itk.ImageRegistrationMethodv4Enums.MetricSamplingStrategy_RANDOM)
    reg.SetMetricSamplingPercentage(float(sampling))
    reg.MetricSamplingReinitializeSeed(int(seed))

    per_level: list[int] = []

    def on_level() -> None:
        per_level.append(0)

    def on_iteration() -> None:
        if not per_level:
            per_level.append(0)
        if per_level[-1] == 0:
            # the learning rate was just estimated (first step = step_mm): express the
            # physical convergence threshold in the optimiser's step units
            optimizer.SetMinimumStepLength(optimizer.GetLearningRate() * min_step / step)
        per_level[-1] += 1

    level_cmd = itk.PyCommand.New()
    level_cmd.SetCommandCallable(on_level)
    reg.AddObserver(itk.MultiResolutionIterationEvent(), level_cmd)
    iter_cmd = itk.PyCommand.New()
    iter_cmd.SetCommandCallable(on_iteration)
    optimizer.AddObserver(itk.IterationEvent(), iter_cmd)

    warn = list(warn0)
    failure = None
    try:
        reg.Update()
    except RuntimeError as exc:  # ITK exceptions, e.g. samples mapped outside the moving image
        lines = [ln.strip() for ln in str(exc).splitlines() if ln.strip()]
        failure = lines[-1] if lines else type(exc).__name__
    cand = m0.copy() if failure else np.linalg.inv(_itk_matrix(itk, corr)) @ m0

    def residuals(m: np.ndarray) -> np.ndarray:
        return np.linalg.norm(mp @ m[:3, :3].T + m[:3, 3] - fp, axis=1)

    res0, res1 = residuals(m0), residuals(cand)
    rms0 = float(np.sqrt(np.mean(res0**2))) if len(res0) else 0.0
    limit = (float(max_shift_mm) if max_shift_mm is not None
             else 2.0 * rms0 + 3.0 * float(max(fixed.spacing)))
    # both maps land in the fixed frame: compare them on fixed-frame points p = M0(q)
    rel = cand @ np.linalg.inv(m0)
    moved = _max_shift(rel, np.eye(4), corners)
    moved_fid = _max_shift(rel, np.eye(4), fp) if len(fp) else math.nan
    val0 = metric_at(m0)
    val1 = val0 if failure else metric_at(cand)

    accepted = False
    if failure:
        warn.append(f"mutual-information refinement failed in ITK ({failure}); "
                    "kept the fiducial transform")
    elif moved > limit:
        warn.append(
            f"mutual-information refinement moved points by {moved:.2f} mm (> max_shift_mm "
            f"{limit:.2f} mm): probably diverged; kept the fiducial transform")
    elif -val1 < _MIN_MI:
        warn.append(
            f"mutual-information refinement ended at a mutual information of {-val1:.3g} "
            f"(< {_MIN_MI:g}): the moving channel shares almost no information with the fixed "
            "volume; kept the fiducial transform")
    elif not val1 < val0:
        warn.append(
            f"mutual-information refinement did not improve the metric ({val0:.5g} -> "
            f"{val1:.5g}); kept the fiducial transform")
    else:
        accepted = True
    out = cand if accepted else m0
    out_kind = "affine" if "affine" in (kind, kind0) else "similarity"
    if isinstance(initial, RegistrationResult) and not accepted:
        out_kind = initial.kind
    s, rot = _decompose(out[:3, :3])
    return MIRefinement(
        matrix=out, kind=out_kind, scale=s, rotation=rot, translation=out[:3, 3].copy(),
        residuals_mm=res1 if accepted else res0, names=names, warnings=warn,
        accepted=accepted, initial_matrix=m0, initial_residuals_mm=res0,
        candidate_matrix=cand, candidate_residuals_mm=res1, metric_initial=val0,
        metric_final=val1, iterations=per_level, stop_condition=str(
            optimizer.GetStopConditionDescription()).strip(),
        moved_mm=moved, moved_fiducials_mm=moved_fid, max_shift_mm=limit,
        seconds=time.perf_counter() - t_start,
    )
