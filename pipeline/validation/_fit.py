"""Inverse fitting: the AU (or emotion) weights in [0, 1] that best explain a target face.

The AU library is a linear basis of the face's motion (seed eq. 23): with weights w
the render vertices are x(w) = x0 + sum_k w_k F_k. The target is a set of landmark
positions (a 3-D photograph marked in 3D Slicer), a surface (a scan of the patient
smiling: no correspondence to the model's vertices), or both, in a frame of its own:
G, a rigid motion, takes it into the model's. :func:`fit_weights` minimises

    E(w, G) = 1 / (2 s^2) sum_v (n_v . (x_v(w) - c_v))^2           forward pairs
            + 1 / (2 s^2) sum_j (m_j . (y_j(w) - G q_j))^2          backward pairs
            + 1 / l^2     sum_l |x_l(w) - G p_l|^2                   landmarks

(s, l: the noise of the target's surface and of its landmarks, ``surface_sd_mm`` and
``landmark_sd_mm``; the forward and backward pairs see the same surface noise, so each
counts half; with both right, E is the negative log-likelihood up to a constant and a
weight's standard deviation follows from it), over w in the bounds of the separable
variables (:func:`separable_set`) and, with ``rigid``, over G (started from ``initial``,
e.g. the comparison's alignment on the stable regions). The forward pairs are
point-to-plane (Chen & Medioni 1992): each sampled render vertex x_v(w) against its
closest point c_v on the target's triangles (G applied), along the prediction's own
normal n_v (a noisy target's triangle normals scatter by tens of degrees; at the
solution the two agree). The backward pairs go the other way: each sampled target point
G q_j against its closest point y_j(w) on the predicted face, barycentric in the render
vertices and so linear in w, along the prediction's normal m_j there; they pull the
prediction onto the target's features (a mouth corner the forward pairs would slide
past), and the two together do not let the prediction shrink into the target or cover
only part of it. Pairs whose closest point lies on the other surface's border (the
target or the model ends there) or farther than ``max_distance_mm`` are left out. The
landmarks (model landmark x_l(w), barycentric on the render mesh; target landmark p_l)
carry what a surface cannot see: motion along the skin.

Each round pairs with the current prediction and pose, linearises the rigid
correction (a small rotation omega about the target's centroid and a translation t)
and solves the bounded linear least-squares problem in (w, omega, t) exactly
(:func:`scipy.optimize.lsq_linear`, BVLS): an ICP in the weights, i.e. Gauss-Newton on
E, whose point-to-plane rows are the exact first-order change of the distance to the
target surface. It stops when a round changes no weight by more than ``tol_weight``
and moves no model vertex by more than ``tol_mm``, or when a round comes back to the
weights of the round before it (closest-point pairs flipping between two sets: their
mean is taken), or after ``max_iter`` rounds. No regularisation: every separable
weight is determined to ``max_sd`` by construction, and a Tikhonov term would shrink
the weakly seen weights (sliding motions) towards 0.

Variables are the FACS AUs of the library, in :data:`PREFERENCE` order: one per AU,
both sides together (an expression file's ``"12"``), or with ``sided`` left and right
apart (``"12L"``, ``"12R"``) where the AU has no midline unit. AUs that exist only
on one side (AU46, the wink) are fitted with ``sided`` only. With
``kind="emotions"`` the variables are the library's emotions instead (each a fixed
mix of AUs: the two kinds are not fitted together, the weights would not be unique).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .._progress import Progress, report
from ..errors import InputError, LandmarkError
from ..geometry import RigidTransform, TriangleLocator, rotation_about_axis, vertex_normals
from ._distance import border_edges
from ._identifiability import Identifiability, separable_set

__all__ = ["FitBasis", "FitResult", "PREFERENCE", "fit_basis", "fit_weights"]

#: The order in which AUs enter the fit: the six emotions' AUs first (by how many use
#: them), then the single-muscle AUs, then the composite ones. Where the data cannot tell
#: AUs apart, the earlier one is kept: a smile is fitted as AU12, not as AU13 + AU14
#: (:mod:`._identifiability`); AU25 (lips part: 0.5 lower-lip depressor - 0.3 mentalis +
#: 2 degrees of jaw) comes after AU16, AU17 and AU26, which it is made of.
PREFERENCE = ("12", "6", "1", "4", "5", "2", "7", "15", "26", "9", "16", "20", "23", "27",
              "10", "17", "14", "13", "11", "18", "25", "22", "24", "28", "43", "45", "46",
              "8", "38", "39", "41", "42", "44")


@dataclass
class FitBasis:
    """The fit's variables and their fields.

    Attributes
    ----------
    kind : {"aus", "emotions"}
    names : list of str
        ``"12"``, ``"12L"`` or emotion names, in order of preference.
    fields : (K, R, 3) float64 ndarray
        The displacement of the render vertices per unit weight, mm.
    left_out : dict name -> str
        Variables of the library not fitted, and why.
    """

    kind: str
    names: list[str]
    fields: np.ndarray
    left_out: dict[str, str] = field(default_factory=dict)


def fit_basis(library, *, kind: str = "aus", sided: bool = False) -> FitBasis:
    """The fit's variables of an AU library (module docstring).

    Parameters
    ----------
    library : pipeline.facs.AULibrary
        With its FACS table.
    kind : {"aus", "emotions"}
    sided : bool
        Left and right apart where the AU has no midline unit.

    Raises
    ------
    InputError
        An unknown ``kind``; a library without its FACS table or without any field.
    """
    if kind not in ("aus", "emotions"):
        raise InputError(f"kind must be 'aus' or 'emotions', got {kind!r}")
    facs = library.facs
    if facs is None:
        raise InputError("the AU library has no FACS table: rebuild it with facefem library")
    have = set(library.names)
    names: list[str] = []
    fields: list[np.ndarray] = []
    left_out: dict[str, str] = {}
    if kind == "emotions":
        for e in facs.emotions:
            if e in have:
                names.append(e)
                fields.append(np.asarray(library.field(e), np.float64))
    else:
        rank = {c: i for i, c in enumerate(PREFERENCE)}
        order = list(facs.aus)
        for code in sorted(facs.aus, key=lambda c: (rank.get(c, len(rank)), order.index(c))):
            au = facs.aus[code]
            sides = [s for s in ("L", "R") if f"AU{code}{s}" in have]
            central = f"AU{code}" in have
            if not sides and not central:
                left_out[code] = "no field in the library (its muscles are not placed)"
                continue
            if au.unilateral == "only" and not sided:
                left_out[code] = "one-sided only (a wink): fitted with sided=True (--sided)"
                continue
            if au.unilateral == "only" or (sided and sides and not central):
                for s in sides:
                    names.append(f"{code}{s}")
                    fields.append(np.asarray(library.field(f"AU{code}{s}"), np.float64))
            else:
                units = [f"AU{code}{s}" for s in sides] + ([f"AU{code}"] if central else [])
                names.append(code)
                fields.append(sum(np.asarray(library.field(u), np.float64) for u in units))
    if not names:
        raise InputError(f"the AU library has no {'emotion' if kind == 'emotions' else 'AU'} "
                         "field to fit")
    return FitBasis(kind, names, np.asarray(fields, np.float64), left_out)


@dataclass
class FitResult:
    """What :func:`fit_weights` found.

    Attributes
    ----------
    kind : {"aus", "emotions"}
    weights : dict name -> float
        Every variable's weight in [0, 1] (folded and unseen ones 0).
    identifiability : Identifiability
        Which variables the target could tell apart (on the first round's rows).
    transform : RigidTransform
        Target -> model frame (LPS mm).
    rms_before_mm, rms_mm : dict block -> float
        RMS residual per kind of row (``forward``, ``backward``: point-to-plane, mm;
        ``landmarks``: landmark distance, mm) with all weights 0 and with the fitted
        weights, both in the final pose.
    landmarks : dict name -> dict
        Per landmark: ``before_mm``, ``after_mm`` (distance to the target's), ``used``.
    iterations : int
    converged : bool
    standard_error : dict separable name -> float
        sd_per_mm x the RMS of the final residual rows: the weight's standard deviation
        for independent noise of that size (module :mod:`._identifiability`).
    notes : list of str
    settings : dict
    """

    kind: str
    weights: dict[str, float]
    identifiability: Identifiability
    transform: RigidTransform
    rms_before_mm: dict[str, float]
    rms_mm: dict[str, float]
    landmarks: dict[str, dict[str, Any]]
    iterations: int
    converged: bool
    standard_error: dict[str, float] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)
    settings: dict[str, Any] = field(default_factory=dict)

    def expression(self, *, min_weight: float = 1e-3) -> dict[str, dict[str, float]]:
        """The weights as an expression file's tables (``facefem express`` reads them):
        weights of at least ``min_weight``, rounded to 4 decimals."""
        table = {k: round(float(v), 4) for k, v in self.weights.items() if v >= min_weight}
        return {"aus": table, "emotions": {}} if self.kind == "aus" else \
            {"aus": {}, "emotions": table}


# --- the rows -------------------------------------------------------------------------

@dataclass
class _Rows:
    """One block of rows: weight columns, rigid columns (omega, t), right-hand side, and
    the rows' scale 1 / (their noise standard deviation, mm)."""

    a: np.ndarray
    r: np.ndarray
    b: np.ndarray
    scale: float


def _cross_matrix(d: np.ndarray) -> np.ndarray:
    """(N, 3, 3) [d]_x with [d]_x v = d x v."""
    z = np.zeros(len(d))
    return np.stack([np.stack([z, -d[:, 2], d[:, 1]], 1),
                     np.stack([d[:, 2], z, -d[:, 0]], 1),
                     np.stack([-d[:, 1], d[:, 0], z], 1)], 1)


def _plane_rows(cols, x0, c, n, centre, scale: float) -> _Rows:
    """Rows n . (x0 + cols w - c - omega x (c - o) - t) = 0 of (M,) pairs.

    cols : (M, 3, K) the fields at the paired model points; x0, c, n : (M, 3)."""
    a = np.einsum("mjk,mj->mk", cols, n)
    r = np.hstack([-np.cross(c - centre, n), -n])
    b = np.einsum("mj,mj->m", c - x0, n)
    return _Rows(a, r, b, float(scale))


def _point_rows(cols, x0, c, centre, scale: float) -> _Rows:
    """Rows x0 + cols w - c - omega x (c - o) - t = 0, three per point of (M,).

    cols : (M, 3, K); x0, c : (M, 3)."""
    m = len(c)
    a = cols.reshape(3 * m, -1)
    rot = _cross_matrix(c - centre)  # -omega x d = [d]_x omega
    r = np.concatenate([rot, np.broadcast_to(-np.eye(3), (m, 3, 3))], axis=2).reshape(3 * m, 6)
    b = (c - x0).reshape(-1)
    return _Rows(a, r, b, float(scale))


def _at(fields_t, tri, bary) -> np.ndarray:
    """(M, 3, K) the fields (R, 3, K) at barycentric points of triangles (M, 3)."""
    return sum(bary[:, i, None, None] * fields_t[tri[:, i]] for i in range(3))


def _border_triangles(triangles: np.ndarray) -> np.ndarray:
    """(T,) True for the triangles with a vertex on the mesh's border."""
    t = np.asarray(triangles, np.int64)
    on = np.zeros(int(t.max()) + 1 if len(t) else 0, bool)
    on[border_edges(t).ravel()] = True
    return on[t].any(axis=1)


class _Target:
    """The target surface in its own frame: locator, border, the sampled points."""

    def __init__(self, points, triangles, *, max_points: int, rng):
        self.points = np.asarray(points, float)
        self.triangles = np.asarray(triangles, np.int64)
        self.locator = TriangleLocator(self.points, self.triangles)
        self.border = _border_triangles(self.triangles)
        used = np.unique(self.triangles)
        self.sample = used if len(used) <= max_points else \
            np.sort(rng.choice(used, max_points, replace=False))

    def forward(self, g: RigidTransform, x, max_distance_mm: float):
        """Closest target points (model frame) of model points x: (points, ok)."""
        cp = self.locator.closest(g.inverse().apply(x))
        ok = (cp.distance <= max_distance_mm) & ~self.border[cp.triangle]
        return g.apply(cp.points), ok, cp.distance


def fit_weights(library, *, basis: FitBasis | None = None, surface=None,
                landmarks: Mapping[str, Any] | None = None,
                model_landmarks: Mapping[str, Any] | None = None,
                initial: RigidTransform | None = None, rigid: bool = True,
                surface_sd_mm: float = 0.3, landmark_sd_mm: float = 1.0, max_sd: float = 0.05,
                forward: bool = True, backward: bool = True,
                max_distance_mm: float = 10.0, max_points: int = 20000,
                max_iter: int = 30, tol_weight: float = 2e-3, tol_mm: float = 1e-2,
                rtol: float = 0.1, min_motion_mm: float = 0.1, seed: int = 0,
                progress: Progress | None = None) -> FitResult:
    """Weights (and the target's pose) that best explain a target (module docstring).

    Parameters
    ----------
    library : pipeline.facs.AULibrary
        With render triangles (for a surface target) and its FACS table.
    basis : FitBasis, optional
        The variables (default :func:`fit_basis` of the library: AUs, both sides).
    surface : (points (P, 3), triangles (T, 3)), optional
        The target surface in its own frame, mm.
    landmarks : mapping name -> (3,), optional
        The target's landmarks in the same frame, mm.
    model_landmarks : mapping name -> (3,)
        The model face's landmarks (rest, mm); needed with ``landmarks``.
    initial : RigidTransform, optional
        Target -> model to start from (default the identity).
    rigid : bool
        Solve for the pose too (else it stays ``initial``).
    surface_sd_mm, landmark_sd_mm : float > 0
        The noise of the target's surface (along its normal) and of its landmarks (each
        coordinate), mm: the rows are weighted by their inverse (module docstring), and
        the separable set is what they determine to ``max_sd``.
    max_sd : float > 0
        The largest standard deviation of a separable weight (:func:`separable_set`).
    forward, backward : bool
        Use the forward (model -> target) and the backward (target -> model) pairs.
    max_distance_mm : float
        Pairs farther apart are left out, mm.
    max_points : int
        At most this many render vertices (forward) and target points (backward) are
        sampled (at random, ``seed``); a weight's noise falls as 1 / sqrt(points).
    max_iter, tol_weight, tol_mm
        The rounds' stopping rule (module docstring).
    rtol, min_motion_mm : float
        Of :func:`separable_set`.
    progress : callable(fraction, message), optional

    Returns
    -------
    FitResult

    Raises
    ------
    InputError
        Neither surface nor landmarks; no pair within ``max_distance_mm`` (the target is
        not aligned with the model, or another face).
    LandmarkError
        Landmarks without the model's, or fewer than 3 in common.
    """
    if surface is None and not landmarks:
        raise InputError("the fit needs a target surface or target landmarks")
    for name, v in (("max_distance_mm", max_distance_mm), ("tol_mm", tol_mm),
                    ("tol_weight", tol_weight)):
        if not float(v) > 0:
            raise InputError(f"{name} must be > 0, got {v!r}")
    for name, v in (("surface_sd_mm", surface_sd_mm), ("landmark_sd_mm", landmark_sd_mm),
                    ("max_sd", max_sd)):
        if not (np.isfinite(float(v)) and float(v) > 0):
            raise InputError(f"{name} must be a finite number > 0, got {v!r}")
    # forward and backward pairs see the same target noise: each counts half
    s_surf = 1.0 / (float(surface_sd_mm) * (np.sqrt(2.0) if forward and backward else 1.0))
    s_lm = 1.0 / float(landmark_sd_mm)
    if int(max_iter) < 1 or int(max_points) < 10:
        raise InputError(f"max_iter must be >= 1 and max_points >= 10, got {max_iter!r} and "
                         f"{max_points!r}")
    if surface is not None and not (forward or backward):
        raise InputError("a surface fit needs the forward or the backward pairs")
    basis = basis or fit_basis(library)
    fields_t = np.ascontiguousarray(np.transpose(basis.fields, (1, 2, 0)))  # (R, 3, K)
    x0 = np.asarray(library.x0, float)
    tris = None if library.triangles is None else np.asarray(library.triangles, np.int64)
    rng = np.random.default_rng(seed)
    g = initial or RigidTransform.identity()
    max_distance_mm = float(max_distance_mm)

    tgt = lm = fwd_idx = model_border = None
    if surface is not None:
        if tris is None:
            raise InputError("a surface fit needs the library's render triangles")
        tgt = _Target(surface[0], surface[1], max_points=int(max_points), rng=rng)
        used = np.unique(tris)
        fwd_idx = used if len(used) <= max_points else \
            np.sort(rng.choice(used, int(max_points), replace=False))
        model_border = _border_triangles(tris)
    if landmarks:
        lm = _landmark_pairs(x0, tris, model_landmarks, landmarks)

    # the separable set, on what the target covers of the rest face: the normal motion
    # of the covered vertices, the landmarks' 3-D motion (independent of the target's
    # expression, so the same target always gets the same set)
    blocks: dict[str, _Rows] = {}
    if tgt is not None:
        c, ok, _ = tgt.forward(g, x0[fwd_idx], max_distance_mm)
        if not ok.any():
            raise InputError(f"no point of the model face lies within {max_distance_mm:g} mm "
                             "of the target surface: the target is not aligned with the model "
                             "(give landmarks on both) or is another face")
        vi = fwd_idx[ok]
        n0 = vertex_normals(x0, tris, degenerate="zero")
        # the covered vertices stand for the target's sampled points, each seen once
        n_tgt = len(tgt.sample) if backward else len(vi)
        blocks["surface"] = _plane_rows(fields_t[vi], x0[vi], x0[vi], n0[vi], x0[vi].mean(0),
                                        np.sqrt(n_tgt / len(vi)) / float(surface_sd_mm))
    if lm is not None:
        c = g.apply(lm["target"])
        blocks["landmarks"] = _point_rows(_at(fields_t, lm["tri"], lm["bary"]), lm["x0"], c,
                                          c.mean(0), s_lm)
    A, R, _ = _stack(blocks)
    ident = separable_set(A, basis.names, nuisance=R if rigid else None,
                          motion_mm=_motion(blocks), max_sd=max_sd, rtol=rtol,
                          min_motion_mm=min_motion_mm)
    index = {n: i for i, n in enumerate(basis.names)}
    sep = np.array([index[n] for n in ident.separable], np.int64)
    lo, hi = ident.bounds()
    z = np.zeros(len(sep))
    report(progress, 0.05, f"{len(sep)} of {len(basis.names)} variables separable")

    converged, it, last, z_before = False, 0, None, None
    for it in range(1, int(max_iter) + 1):
        if not len(sep):
            break
        cols = _columns(fields_t, basis.names, ident, sep, z)  # (R, 3, S)
        x = x0 + cols @ z
        blocks, centre = _blocks(x, x0, cols, tris, g, tgt, lm, forward=forward,
                                 backward=backward,
                                 fwd_idx=fwd_idx, model_border=model_border,
                                 max_distance_mm=max_distance_mm, s_surf=s_surf, s_lm=s_lm)
        A, R, bb = _stack(blocks)
        sol = _solve(A, R if rigid else None, bb, lo, hi)
        last = (A, R if rigid else None, bb, sol)
        z_new, step = sol[:len(sep)], sol[len(sep):]
        dz = float(np.max(np.abs(z_new - z)))
        # closest-point pairs can flip between two sets: a 2-cycle, averaged
        cycle = z_before is not None and float(np.max(np.abs(z_new - z_before))) <= tol_weight \
            and dz > tol_weight
        z_before, z = z, (0.5 * (z + z_new) if cycle else z_new)
        moved = 0.0
        if rigid:
            omega, t = step[:3], step[3:]
            ang = float(np.linalg.norm(omega))
            rot = rotation_about_axis(omega, np.degrees(ang)) if ang > 1e-12 else np.eye(3)
            move = RigidTransform(rot, centre + t - rot @ centre)
            g = move.compose(g)
            moved = move.max_displacement(x0)
        report(progress, 0.05 + 0.9 * it / int(max_iter),
               f"fit round {it}: weights change {dz:.4f}, pose {moved:.3f} mm")
        if (dz <= tol_weight or cycle) and moved <= tol_mm:
            converged = True
            break

    weights = ident.weights(z) if len(sep) else dict.fromkeys(basis.names, 0.0)
    # the residuals with these weights and this pose, and with all weights 0
    w_all = np.array([weights[n] for n in basis.names])
    fitted = x0 + np.tensordot(w_all, basis.fields, axes=1)
    rms_before, rms_after, lm_table = {}, {}, {}
    for key, x, out in (("before", x0, rms_before), ("after", fitted, rms_after)):
        out.update(_residuals(x, tris, g, tgt, lm, fwd_idx, model_border, max_distance_mm,
                              lm_table, key))
    notes = ident.notes("this target")
    notes += _bound_notes(ident, z, hi, basis.kind) if len(sep) else []
    notes += [f"{_label(k, basis.kind)} not fitted: {why}" for k, why in basis.left_out.items()]
    if not converged and len(sep):
        notes.append(f"the fit did not converge in {max_iter} rounds")
    settings = {"rigid": rigid, "surface_sd_mm": float(surface_sd_mm),
                "landmark_sd_mm": float(landmark_sd_mm), "max_sd": float(max_sd),
                "forward": forward,
                "backward": backward, "max_distance_mm": max_distance_mm,
                "max_points": int(max_points), "max_iter": int(max_iter),
                "tol_weight": tol_weight, "tol_mm": tol_mm, "rtol": rtol,
                "min_motion_mm": min_motion_mm, "seed": seed}
    return FitResult(kind=basis.kind, weights=weights, identifiability=ident, transform=g,
                     rms_before_mm=rms_before, rms_mm=rms_after, landmarks=lm_table,
                     iterations=it, converged=converged,
                     standard_error=_standard_errors(ident, last), notes=notes,
                     settings=settings)


def _label(name: str, kind: str) -> str:
    return f"AU{name}" if kind == "aus" else name


def _bound_notes(ident, z, hi, kind: str) -> list[str]:
    """A note per separable variable that came back at its upper bound: the target may
    hold more of it than weight 1 (e.g. two AUs that fold into it, active together), which
    no weights in the bounds reproduce; the rest then leaks into the other weights."""
    out = []
    for n, v, h in zip(ident.separable, z, hi, strict=True):
        if v < h - 1e-6:
            continue
        a = _label(n, kind)
        into = [f"{_label(m, kind)} folds into it as {f['into'][n]:.2f} x {a}"
                for m, f in ident.folded.items()
                if f["representable"] and f["into"].get(n, 0.0) >= 0.05]
        out.append(f"{a} came back at its upper bound {h:g}: the target may move more than "
                   f"a full {a}" + (f" ({'; '.join(into)}: together they can exceed it)"
                                    if into else "")
                   + ", which no weights in [0, 1] reproduce; what is left over may bias the "
                     "other weights")
    return out


def _landmark_pairs(x0, tris, model_landmarks, landmarks) -> dict[str, Any]:
    """The landmarks both have: the model's on the render mesh (triangle, barycentric;
    the nearest vertex without triangles) and the target's."""
    if not model_landmarks:
        raise LandmarkError("target landmarks need the model's landmarks (field data "
                            "'landmarks' of its face.vtp)")
    names = [k for k in model_landmarks if k in landmarks]
    if len(names) < 3:
        raise LandmarkError(f"the target and the model have {len(names)} landmarks in "
                            "common; the fit needs at least 3")
    pm = np.array([np.asarray(model_landmarks[k], float).reshape(3) for k in names])
    pt = np.array([np.asarray(landmarks[k], float).reshape(3) for k in names])
    if tris is not None:
        cp = TriangleLocator(x0, tris).closest(pm)
        tri, bary = tris[cp.triangle], cp.bary
    else:
        from scipy.spatial import cKDTree

        j = cKDTree(x0).query(pm)[1]
        tri, bary = np.stack([j, j, j], 1), np.tile([1.0, 0.0, 0.0], (len(j), 1))
    return {"names": names, "tri": tri, "bary": bary, "target": pt,
            "x0": np.einsum("lk,lkd->ld", bary, x0[tri])}


def _blocks(x, x0, cols, tris, g, tgt, lm, *, forward, backward, fwd_idx, model_border,
            max_distance_mm, s_surf, s_lm) -> tuple[dict[str, _Rows], np.ndarray]:
    """The rows of one round at the prediction x (fields ``cols`` (R, 3, S)) and the
    rotation centre o of the pose's correction (the target's centroid, model frame)."""
    blocks: dict[str, _Rows] = {}
    if tgt is not None:
        normals = vertex_normals(x, tris, degenerate="zero")
        tp = g.apply(tgt.points[tgt.sample])
        centre = tp.mean(0)
        if forward:
            c, ok, _ = tgt.forward(g, x[fwd_idx], max_distance_mm)
            vi = fwd_idx[ok]
            if len(vi):
                blocks["forward"] = _plane_rows(cols[vi], x0[vi], c[ok], normals[vi], centre,
                                                s_surf)
        if backward:
            bp = TriangleLocator(x, tris).closest(tp)
            ok = (bp.distance <= max_distance_mm) & ~model_border[bp.triangle]
            if ok.any():
                t3, w3 = tris[bp.triangle[ok]], bp.bary[ok]
                m = np.einsum("mi,mij->mj", w3, normals[t3])
                m /= np.maximum(np.linalg.norm(m, axis=1, keepdims=True), 1e-12)
                y0 = np.einsum("mi,mij->mj", w3, x0[t3])
                blocks["backward"] = _plane_rows(_at(cols, t3, w3), y0, tp[ok], m, centre,
                                                 s_surf)
        if not blocks:
            raise InputError(f"no point of the model face lies within {max_distance_mm:g} mm "
                             "of the target surface: the target is not aligned with the "
                             "model (give landmarks on both) or is another face")
    if lm is not None:
        c = g.apply(lm["target"])
        if tgt is None:
            centre = c.mean(0)
        blocks["landmarks"] = _point_rows(_at(cols, lm["tri"], lm["bary"]), lm["x0"], c,
                                          centre, s_lm)
    return blocks, centre


def _stack(blocks) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    use = [blk for blk in blocks.values() if blk.scale > 0]
    return (np.vstack([blk.a * blk.scale for blk in use]),
            np.vstack([blk.r * blk.scale for blk in use]),
            np.concatenate([blk.b * blk.scale for blk in use]))


def _standard_errors(ident: Identifiability, last) -> dict[str, float]:
    """The weights' standard deviations from the last round's residual rows, for
    independent rows (the heteroscedasticity-consistent 'sandwich' (D^T D)^-1 D^T
    diag(e^2) D (D^T D)^-1 over the weights and the pose, D the weighted design)."""
    if last is None:
        return {}
    A, R, b, sol = last
    d = A if R is None else np.hstack([A, R])
    e = b - d @ sol
    scale = np.linalg.norm(d, axis=0)
    scale[scale == 0] = 1.0
    dn = d / scale
    inv = np.linalg.pinv(dn.T @ dn)
    de = dn * e[:, None]
    cov = inv @ (de.T @ de) @ inv
    sd = np.sqrt(np.maximum(np.diag(cov), 0.0))[:A.shape[1]] / scale[:A.shape[1]]
    return {n: float(v) for n, v in zip(ident.separable, sd, strict=True)}


def _columns(fields_t, names, ident: Identifiability, sep, z) -> np.ndarray:
    """(R, 3, S) the separable variables' fields at values z: an opposite's field over
    -s where the value is negative (z times it is then the opposite AU at -z / s)."""
    cols = fields_t[:, :, sep]
    neg = [i for i, (n, v) in enumerate(zip(ident.separable, z, strict=True))
           if v < 0 and n in ident.opposite]
    if neg:
        cols = cols.copy()
        index = {n: i for i, n in enumerate(names)}
        for i in neg:
            o, s = ident.opposite[ident.separable[i]]
            cols[:, :, i] = -fields_t[:, :, index[o]] / s
    return cols


def _motion(blocks: Mapping[str, _Rows]) -> np.ndarray:
    """The largest motion of each variable over the rows, mm (landmarks: 3-D)."""
    out = []
    for name, blk in blocks.items():
        if name == "landmarks":
            out.append(np.linalg.norm(blk.a.reshape(-1, 3, blk.a.shape[1]), axis=1).max(axis=0))
        elif len(blk.a):
            out.append(np.abs(blk.a).max(axis=0))
    return np.max(out, axis=0)


def _rms(v) -> float:
    v = np.asarray(v, float)
    return float(np.sqrt(np.mean(v ** 2))) if v.size else float("nan")


def _solve(A, R, b, lo, hi) -> np.ndarray:
    """The bounded least-squares solution of [A R] [z; s] = b, lo <= z <= hi, s free; the
    columns scaled to unit norm first (rotations and weights differ by 10^2-10^3)."""
    from scipy.optimize import lsq_linear

    m = A if R is None else np.hstack([A, R])
    scale = np.linalg.norm(m, axis=0)
    scale[scale == 0] = 1.0
    lo_all = np.concatenate([lo, np.full(0 if R is None else R.shape[1], -np.inf)])
    hi_all = np.concatenate([hi, np.full(0 if R is None else R.shape[1], np.inf)])
    res = lsq_linear(m / scale, b, bounds=(lo_all * scale, hi_all * scale), method="bvls",
                     tol=1e-12, max_iter=500)
    return res.x / scale


def _residuals(x, tris, g, tgt, lm, fwd_idx, model_border, max_distance_mm, table, key
               ) -> dict[str, float]:
    """RMS distance per kind of row at the points x in the pose g (forward, backward:
    to the other surface, mm, over at most 5000 of the pairs' points; landmarks: 3-D);
    the landmarks' distances into ``table``."""
    out = {}
    if tgt is not None:
        _, ok, dist = tgt.forward(g, x[fwd_idx[::max(1, len(fwd_idx) // 5000)]],
                                  max_distance_mm)
        out["forward"] = _rms(dist[ok])
        sample = tgt.sample[::max(1, len(tgt.sample) // 5000)]
        bp = TriangleLocator(x, tris).closest(g.apply(tgt.points[sample]))
        okb = (bp.distance <= max_distance_mm) & ~model_border[bp.triangle]
        out["backward"] = _rms(bp.distance[okb])
    if lm is not None:
        y = np.einsum("lk,lkd->ld", lm["bary"], x[lm["tri"]])
        d = np.linalg.norm(y - g.apply(lm["target"]), axis=1)
        out["landmarks"] = _rms(d)
        for n, v in zip(lm["names"], d, strict=True):
            table.setdefault(n, {})[f"{key}_mm"] = float(v)
    return out
