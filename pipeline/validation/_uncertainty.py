"""Uncertainty bands: how much a prediction depends on the soft tissue's material parameters.

FaceFEM's prediction rests on material parameters that are known only as ranges: the
Young's moduli of the soft-tissue classes (the tissue table's skin, fat, muscle and other
soft tissue) and, on top of the series law, the springs' overall stiffness. This module
samples them within their ranges (:data:`RANGES`, sources below), solves the surgery plan
and the smile for every sample, and reports how far the post-operative face and the
post-operative smile move between samples.

Per sample theta (a Latin hypercube over the ranges, log-uniform within each range: the
parameters are positive and their ranges span factors; :func:`latin_hypercube`):

- the springs' stiffness by the tissue stage's series law (seed eq. 19) on the run lengths
  it stored in ``springs.vtp`` (``l_skin``, ``l_fat``, ``l_muscle``, ``l_soft``, ``area``),
  ``k_s = s * A_s / max(sum_c l_sc / E_c, c_min / max_c E_c)`` (s the spring scale;
  :func:`spring_stiffness`, which reproduces the stored ``k`` at the model's own moduli);
- the skin's membrane and plate tensors ``alpha``, ``beta`` in proportion to the skin
  modulus (a skin plate, :func:`pipeline.tissue._maps.skin_tensors`; painted maps scale
  with it);
- the face FEM assembled and factorised with them, the plan's spring targets (which do
  not depend on theta: the bones move the same) solved: the post-operative face x_i; and
  the smile (both zygomatici major at full contraction, as the surgery stage's smile) on
  that face: s_i.

Per vertex: the standard deviation sqrt(mean_i |x_i - mean(x)|^2) (mm), and the 90 % band,
the 5th to 95th percentile of (x_i - x_nominal) . n along the nominal face's outward
normal n (mm); the same for the smile's displacement. Per aesthetic unit
(:mod:`._units`): the mean and the maximum of both.

Sources of the ranges:

- fat 1.43-5.07 kPa: 3.25 +- 2 x 0.91 kPa (mean +- 2 SD of 169 samples), A. Samani,
  J. Zubovits, D. Plewes, Phys. Med. Biol. 52 (2007) 1565-1576 (the tissue table's
  source for fat).
- muscle 41.6-82.8 kPa: 62.2 +- 2 x 10.3 kPa, K. Isogai et al., J. Phys. Ther. Sci. 34
  (2022) 777-783 (the table's source for muscle).
- skin 17.5-70 kPa and other soft tissue 7.5-30 kPa: a factor of 2 either side of the
  table's values (35 kPa, C. Pailler-Mattei et al., Med. Eng. Phys. 30 (2008) 599-606,
  "of the order of tens of kPa"; 15 kPa, M. Chabanas et al., Med. Image Anal. 7 (2003)
  131-151, a single modelling value): an assumption standing in for a spread those
  sources do not give.
- spring scale 0.5-2: an assumption for what the series law leaves out (the tissue
  column's cross-section, the non-linearity of soft tissue at small strain).

Every range is an option (``ranges=``); a range of zero width fixes a parameter.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from .._progress import Progress, report
from ..errors import InputError

__all__ = ["PARAMETERS", "RANGES", "SOURCES", "UncertaintyResult", "band_statistics",
           "latin_hypercube", "parse_range", "spring_stiffness", "uncertainty_bands"]

#: The sampled parameters: the four soft-tissue moduli (kPa) and the spring scale.
PARAMETERS = ("skin", "fat", "muscle", "soft", "spring_scale")
#: Default (low, high) of each parameter (module docstring for the sources).
RANGES: dict[str, tuple[float, float]] = {
    "skin": (17.5, 70.0), "fat": (1.43, 5.07), "muscle": (41.6, 82.8), "soft": (7.5, 30.0),
    "spring_scale": (0.5, 2.0)}
#: Where each default range comes from (short form; module docstring).
SOURCES: dict[str, str] = {
    "skin": "35 kPa (Pailler-Mattei et al. 2008) x/÷ 2: assumed spread",
    "fat": "3.25 +- 2 x 0.91 kPa, mean +- 2 SD (Samani et al. 2007)",
    "muscle": "62.2 +- 2 x 10.3 kPa, mean +- 2 SD (Isogai et al. 2022)",
    "soft": "15 kPa (Chabanas et al. 2003) x/÷ 2: assumed spread",
    "spring_scale": "0.5-2: assumed (what the series law leaves out)"}
#: The smile whose band is given (the surgery stage's smile).
SMILE = {"zygomaticus_major_l": 1.0, "zygomaticus_major_r": 1.0}
_LENGTHS = ("l_skin", "l_fat", "l_muscle", "l_soft")


def parse_range(text: str) -> tuple[str, tuple[float, float]]:
    """``"fat=2:4.5"`` -> ("fat", (2.0, 4.5)); one clear error for anything else."""
    name, sep, rest = str(text).partition("=")
    name = name.strip()
    if not sep or name not in PARAMETERS:
        from ..geometry import suggest

        raise InputError(f"range {text!r}: expected NAME=LOW:HIGH with NAME one of "
                         f"{list(PARAMETERS)}{suggest(name, PARAMETERS) if sep else ''}")
    lo, sep2, hi = rest.partition(":")
    try:
        low, high = float(lo), float(hi if sep2 else lo)
    except ValueError:
        raise InputError(f"range {text!r}: LOW and HIGH must be numbers") from None
    return name, check_range(name, (low, high))


def check_range(name: str, rng) -> tuple[float, float]:
    """A (low, high) range of a parameter, checked: finite, positive, low <= high."""
    try:
        low, high = (float(v) for v in rng)
    except (TypeError, ValueError):
        raise InputError(f"range of {name}: expected (low, high), got {rng!r}") from None
    if not (np.isfinite(low) and np.isfinite(high)) or low <= 0:
        raise InputError(f"range of {name}: values must be finite and > 0, got {low:g}:{high:g}")
    if low > high:
        raise InputError(f"range of {name}: min {low:g} > max {high:g}")
    return low, high


def latin_hypercube(ranges: Mapping[str, tuple[float, float]], n: int, *, seed: int = 0
                    ) -> dict[str, np.ndarray]:
    """``n`` samples of every parameter, one in each of its ``n`` equal strata (in log),
    the strata of the parameters paired at random (:class:`scipy.stats.qmc.LatinHypercube`)."""
    from scipy.stats import qmc

    if int(n) < 2:
        raise InputError(f"samples must be at least 2, got {n!r}")
    names = list(ranges)
    u = qmc.LatinHypercube(d=len(names), seed=np.random.default_rng(seed)).random(int(n))
    out = {}
    for j, name in enumerate(names):
        lo, hi = check_range(name, ranges[name])
        out[name] = lo * (hi / lo) ** u[:, j] if hi > lo else np.full(int(n), lo)
    return out


def spring_stiffness(lengths: Mapping[str, np.ndarray], area: np.ndarray,
                     moduli_kpa: Mapping[str, float], *, min_compliance_mm: float,
                     scale: float = 1.0) -> np.ndarray:
    """(S,) spring stiffness, N/mm, of the series law at other moduli (module docstring)."""
    e = {c: 1e-3 * float(moduli_kpa[c]) for c in ("skin", "fat", "muscle", "soft")}
    compliance = sum(np.asarray(lengths[f"l_{c}"], float) / e[c] for c in e)
    c_min = float(min_compliance_mm) / max(e.values())
    return float(scale) * np.asarray(area, float) / np.maximum(compliance, c_min)


def band_statistics(samples: np.ndarray, nominal: np.ndarray, normals: np.ndarray
                    ) -> dict[str, np.ndarray]:
    """Per vertex: ``std_mm``, ``p05_mm``, ``p95_mm``, ``band90_mm`` of (M, N, 3) samples."""
    s = np.asarray(samples, float)
    mean = s.mean(0)
    std = np.sqrt(np.mean(np.sum((s - mean) ** 2, axis=2), axis=0))
    along = np.einsum("mnj,nj->mn", s - nominal[None], normals)
    p05, p95 = np.percentile(along, [5.0, 95.0], axis=0)
    return {"std_mm": std, "p05_mm": p05, "p95_mm": p95, "band90_mm": p95 - p05}


@dataclass
class UncertaintyResult:
    """What :func:`uncertainty_bands` found.

    Attributes
    ----------
    face_post, smile : (N, 3) ndarray
        The nominal post-operative face and its smile's displacement (the model's own
        parameters).
    postop, smile_band : dict name -> (N,) ndarray
        :func:`band_statistics` of the post-operative face and of the smile.
    samples : dict parameter -> (M,) ndarray
    ranges, nominal : dict parameter -> (low, high) / value
    seconds : dict
        ``per_sample`` (mean), ``factorisation`` (of the nominal model, for scale),
        ``total``.
    notes : list of str
    """

    face_post: np.ndarray
    smile: np.ndarray | None
    postop: dict[str, np.ndarray]
    smile_band: dict[str, np.ndarray] | None
    samples: dict[str, np.ndarray]
    ranges: dict[str, tuple[float, float]]
    nominal: dict[str, float]
    normals: np.ndarray
    seconds: dict[str, float] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)


def _spring_arrays(model) -> tuple[dict[str, np.ndarray], np.ndarray, float, dict]:
    """The springs' per-class run lengths and areas, the floor of the compliance and the
    model's moduli, checked against the stored stiffness."""
    from ..io import field_data, polydata_to_arrays

    src = model.sources.get("springs")
    cd = polydata_to_arrays(src)["cell_data"] if src is not None else {}
    missing = [k for k in (*_LENGTHS, "area") if k not in cd]
    if missing:
        raise InputError(f"springs.vtp has no {', '.join(missing)}: the uncertainty needs the "
                         "tissue stage's run lengths (rerun facefem tissue MODEL)")
    doc = field_data(src).get("tissue") or {}  # what the tissue stage recorded
    moduli = dict((doc.get("table") or {}).get("moduli_kpa") or {})
    c_min = (doc.get("parameters") or {}).get("min_compliance_mm")
    if set(moduli) < {"skin", "fat", "muscle", "soft"} or c_min is None:
        raise InputError("tissue.json does not give the moduli and min_compliance_mm the "
                         "springs were built with (rerun facefem tissue MODEL)")
    lengths = {k: np.asarray(cd[k], float) for k in _LENGTHS}
    k = spring_stiffness(lengths, cd["area"], moduli, min_compliance_mm=float(c_min))
    if k.shape != model.tissue.k.shape or not np.allclose(k, model.tissue.k, rtol=1e-9,
                                                          atol=0.0):
        raise InputError("the springs' stiffness in springs.vtp does not follow from their run "
                         "lengths and tissue.json's moduli (edited springs?); the uncertainty "
                         "cannot resample them")
    return lengths, np.asarray(cd["area"], float), float(c_min), moduli


def uncertainty_bands(model, plan, *, samples: int = 20, seed: int = 0,
                      ranges: Mapping[str, tuple[float, float]] | None = None,
                      progress: Progress | None = None) -> UncertaintyResult:
    """Sample the tissue parameters, solve ``plan`` and the smile per sample (module docstring).

    Parameters
    ----------
    model : pipeline.model.HeadModel
        With face, skull, springs (as the tissue stage wrote them) and, for the smile,
        placed muscles.
    plan : SurgeryPlan, preset name or path
    samples : int
        Latin hypercube size (at least 2).
    seed : int
    ranges : mapping parameter -> (low, high), optional
        Replace defaults of :data:`RANGES` (the others keep theirs).
    """
    from ..model import FaceSolver
    from ..muscles import parse_muscles
    from ..surgery import (
        expression_displacement,
        load_plan,
        realise_plan,
        simulate_surgery,
    )
    from ..surgery._basis import basis_of_model

    t0 = time.perf_counter()
    if model.skull is None or model.tissue is None:
        raise InputError("the uncertainty needs a head model with a skull and soft tissue")
    rng_all = dict(RANGES)
    for name, r in (ranges or {}).items():
        if name not in PARAMETERS:
            raise InputError(f"unknown parameter {name!r}; the parameters are "
                             f"{list(PARAMETERS)}")
        rng_all[name] = check_range(name, r)
    p = load_plan(plan) if isinstance(plan, str) else plan
    lengths, area, c_min, moduli = _spring_arrays(model)
    nominal = {**{c: float(moduli[c]) for c in ("skin", "fat", "muscle", "soft")},
               "spring_scale": 1.0}
    notes = [f"{n}: the model's value {nominal[n]:g} lies outside the range "
             f"{rng_all[n][0]:g}-{rng_all[n][1]:g}" for n in PARAMETERS
             if not rng_all[n][0] <= nominal[n] <= rng_all[n][1]]
    draws = latin_hypercube(rng_all, samples, seed=seed)
    muscles = None
    if model.muscles is not None:
        muscles = parse_muscles(model.muscles, source="muscles.json")
    acts = {m: a for m, a in SMILE.items() if muscles is not None and m in muscles}
    if not acts:
        notes.append("no placed zygomaticus major (build the AU library first): the smile's "
                     "band is not computed")
    basis, _ = basis_of_model(model)
    realised = realise_plan(p, model.skull.points, model.skull.triangles, model.skull_segment,
                            condylar_axis=model.condylar_axis,
                            soft_landmarks=model.face.landmarks,
                            hard_landmarks=None if basis is None else basis.hard())
    base = model.tissue.soft_tissue()
    alpha0, beta0 = np.asarray(base.alpha, float), np.asarray(base.beta, float)

    def solve(theta: Mapping[str, float]):
        k = spring_stiffness(lengths, area, theta, min_compliance_mm=c_min,
                             scale=theta["spring_scale"])
        f = theta["skin"] / nominal["skin"]
        tissue = dataclasses.replace(base, k=k, alpha=alpha0 * f, beta=beta0 * f)
        res = simulate_surgery(model.face, model.skull.points, model.skull.triangles,
                               model.skull_segment, tissue, realised,
                               condylar_axis=model.condylar_axis, muscles=muscles,
                               check_collisions=False)
        smile = (expression_displacement(res.solver, res.face_post, res.muscles_post, acts)
                 if acts else None)
        return res, smile

    report(progress, 0.0, "the nominal model")
    t = time.perf_counter()
    FaceSolver(model.face, model.tissue)  # the baseline: one assembly + factorisation
    t_factor = time.perf_counter() - t
    res0, smile0 = solve(nominal)
    from ..geometry import vertex_normals

    normals = vertex_normals(res0.face_post, model.face.triangles, degenerate="zero")
    centre = res0.face_post.mean(0)
    if np.sum(np.einsum("ij,ij->i", normals, res0.face_post - centre)) < 0:
        normals = -normals
    faces, smiles = [], []
    t = time.perf_counter()
    for i in range(int(samples)):
        theta = {n: float(draws[n][i]) for n in PARAMETERS}
        report(progress, 0.05 + 0.9 * i / samples, f"sample {i + 1} of {samples}")
        res, smile = solve(theta)
        faces.append(res.face_post)
        if smile is not None:
            smiles.append(smile)
    per_sample = (time.perf_counter() - t) / int(samples)
    post = band_statistics(np.stack(faces), res0.face_post, normals)
    sband = band_statistics(np.stack(smiles), smile0, normals) if smiles else None
    report(progress, 1.0, "bands")
    return UncertaintyResult(
        face_post=res0.face_post, smile=smile0, postop=post, smile_band=sband,
        samples=draws, ranges=rng_all, nominal=nominal, normals=normals,
        seconds={"per_sample": per_sample, "factorisation": t_factor,
                 "total": time.perf_counter() - t0}, notes=notes + [
            w for w in res0.warnings if not w.startswith("note:")])
