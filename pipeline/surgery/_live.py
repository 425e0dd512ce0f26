"""Live surgery: the exact post-operative face in real time from unit solves (issue #13).

A head model is cut into bone segments once (a plan's osteotomies and cuts).
Each movable segment g gets six *unit move fields* U_{g,0..5}: the face's
vertex displacement (N, 3), and the soft-tissue landmarks' (by the C1 field
at their (u, v), as :func:`simulate_surgery` evaluates them), when segment g
alone makes one unit move, the reference segment (the cranium, ``"skull"``)
held fixed:

- U_{g,i}, i = 0, 1, 2: a translation by 1 mm along x, y, z (LPS);
- U_{g,3+i}: the *linearised* rotation of 1 degree about the axis i through
  the segment's pivot c_g: a bone point x moves by (pi/180) e_i x (x - c_g).
  The linearised unit (the derivative of the rotation at zero, per degree)
  makes the preview's error purely second order in the angle; a true
  1-degree rotation scaled up would add a first-order-sized term in
  (1 - cos 1 deg) and break the quadratic law.

Pivots (:attr:`LiveSurgery.pivots`): the condylar midpoint for the whole
mandible (the jaw hinge: the condylar axis runs through it, so an opening is
a rotation about the pivot), the vertex centroid of the segment otherwise
(the plan's default ``centre``; about the centroid the rotation moves the
bone least, which keeps the linearisation error small). ``pivots=`` sets
others (a point or a reference point name such as ``"upper_incisor"``).

Composition. A segment's move is a translation t (mm), rotations r (degrees
about x, y, z through the pivot, applied in the order x, y, z) and a jaw
opening h (degrees about the condylar axis, before the rest), exactly the
plan moves ``{hinge_deg = h}`` then ``{translation_mm = t, rotation_deg = r,
centre = c, order = "xyz"}``. To first order the springs' targets move by
t + (pi/180) (r + h e_h) x (p - c) + (pi/180) h e_h x (c - m) (e_h, m the
hinge's direction and midpoint), and the springs are linear, so

    a = sum_g  w_g . U_g,   w_g = (t + (pi/180) h e_h x (c - m), r + h e_h),

one matrix-vector product over the stacked fields (:meth:`LiveSurgery.compose`).

Precompute: the stiffness is the same for x, y and z, so the six vector
right-hand sides of a segment are four scalar ones, d_s = 1 and d_s =
(p_s - c)_j on the segment's springs (U_{g,i} = e_i phi, U_{g,3+i} =
(pi/180) e_i x psi); all segments' are solved as one block with the
model's :class:`pipeline.model.FaceSolver` (one factorisation, shared
with :meth:`LiveSurgery.exact`).

Exact composition (:meth:`LiveSurgery.preview`). The same four scalar solves give
the exact face of any rigid motion, not only the first-order one: a spring on
segment g moved by T(x) = R x + t' (relative to the cranium) has the target
displacement T(p) - p = (R - I)(p - c) + (T(c) - c), so

    a = sum_g  psi_g (R_g - I)^T + phi_g (T_g(c_g) - c_g)^T,

a (N, 4G) by (4G, 3) product with R_g and T_g the exact transforms of the moves
(:meth:`LiveSurgery.transforms`, hinge included). The preview is therefore the
full solve to round-off at any angle (tested at 15 and 30 degrees); there is no
linear range to stay within (:mod:`._basis` uses the same identity for
``facefem surgery``).

The linear unit fields (:attr:`LiveSurgery.fields`, :meth:`LiveSurgery.compose` of
:meth:`LiveSurgery.coefficients`) stay for scripts that want one matrix-vector
product of slider values. Their error: a translation enters the spring targets
exactly; a rotation R by angles summing to theta (radians, with the opening)
misses the exact targets by |(R - I - theta K)(p - c)| <= (e^theta - 1 - theta)
|p - c| (about theta^2 / 2 |p - c|: quadratic), largest at the segment's spring
farthest from the pivot (the lever, rho_g; :meth:`LiveSurgery.error_bound_mm`);
the *linear range* (:attr:`LiveSurgery.linear_range_deg`) is the rotation at
which that bound reaches :data:`LINEAR_TOLERANCE_MM`. Measured on the demo's
20k-vertex face (benchmarks/live_surgery.py): at 5 degrees their error is
0.05-0.18 mm for the osteotomy segments and 0.39 mm for the jaw's opening.

Exact: :meth:`LiveSurgery.exact` runs :func:`simulate_model` with the plan
of the current moves (:meth:`LiveSurgery.plan_document`; cuts included),
reusing the factorisation: the same face as ``facefem surgery MODEL PLAN``
with that plan written out by :meth:`LiveSurgery.save_plan`.

Collisions: the bones move rigidly and exactly in the preview too, so
:meth:`LiveSurgery.collisions` (:func:`segment_collisions` on the current
moves) is what the exact solve reports; it costs seconds (winding numbers),
so the preview does not run it by itself.
"""

from __future__ import annotations

import os
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..errors import InputError
from ..geometry import RigidTransform, resolve_point, suggest
from ..model import FaceSolver, HeadModel
from ._plan import (
    SurgeryPlan,
    _parse_move,
    load_plan,
    parse_plan,
    place_moves,
    realise_plan,
    write_plan,
)
from ._run import read_surgery_model, simulate_model
from ._segments import load_cut_presets
from ._simulate import SurgeryResult, landmark_uv, segment_collisions

__all__ = ["LiveSurgery", "SegmentMove", "LivePreview", "LINEAR_TOLERANCE_MM",
           "REFERENCE_SEGMENT", "UNIT_MOVES"]

#: The linear unit fields' accepted error, mm: a segment's linear range is the rotation at
#: which the bound on the error of its springs' targets reaches this (module docstring).
LINEAR_TOLERANCE_MM = 0.5
#: The segment held fixed; every move is relative to it.
REFERENCE_SEGMENT = "skull"
#: The unit moves of a segment, in the order of its fields.
UNIT_MOVES = ("tx_mm", "ty_mm", "tz_mm", "rx_deg", "ry_deg", "rz_deg")

_DEG = np.pi / 180.0
_PLAN_KEYS = ("osteotomies", "cut", "bony_landmarks", "condylar_axis", "on_collision",
              "spring_target")


def _excess(theta: float) -> float:
    """e^theta - 1 - theta: the bound of the second- and higher-order part of a rotation."""
    return float(np.expm1(theta) - theta)


def _angle_for(excess: float) -> float:
    """The theta >= 0 with e^theta - 1 - theta = excess (bisection; monotone)."""
    lo, hi = 0.0, 1.0
    while _excess(hi) < excess:
        hi *= 2.0
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if _excess(mid) < excess else (lo, mid)
    return 0.5 * (lo + hi)


@dataclass(frozen=True)
class SegmentMove:
    """One segment's live move (module docstring for how it composes).

    Attributes
    ----------
    translation_mm : (3,) tuple of float
        LPS mm (advancement = -y).
    rotation_deg : (3,) tuple of float
        Degrees about x, y, z through the segment's pivot, applied in that order.
    hinge_deg : float
        Opening about the condylar axis (positive opens the mouth), applied first.
    """

    translation_mm: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rotation_deg: tuple[float, float, float] = (0.0, 0.0, 0.0)
    hinge_deg: float = 0.0

    def __post_init__(self) -> None:
        for name in ("translation_mm", "rotation_deg"):
            v = np.asarray(getattr(self, name), dtype=float) if _numeric(getattr(self, name)) \
                else None
            if v is None or v.shape != (3,) or not np.all(np.isfinite(v)):
                raise InputError(f"{name} must be 3 finite numbers, got "
                                 f"{getattr(self, name)!r}")
            object.__setattr__(self, name, tuple(float(x) for x in v))
        h = self.hinge_deg
        if isinstance(h, bool) or not isinstance(h, int | float | np.number) or \
                not np.isfinite(h):
            raise InputError(f"hinge_deg must be a finite number, got {h!r}")
        object.__setattr__(self, "hinge_deg", float(h))

    @property
    def is_zero(self) -> bool:
        return not (any(self.translation_mm) or any(self.rotation_deg) or self.hinge_deg)


def _numeric(value: Any) -> bool:
    if isinstance(value, str | bytes | Mapping):
        return False
    try:
        arr = np.asarray(value)
    except (TypeError, ValueError):
        return False
    return arr.dtype.kind in "iuf"


@dataclass
class LivePreview:
    """A live preview of the current moves (arrays in LPS mm).

    Attributes
    ----------
    face_pre, face_post : (N, 3) ndarray
    displacement : (N, 3) ndarray
        face_post - face_pre, composed exactly from the unit solves.
    landmark_names : tuple of str
        The face's soft-tissue landmarks.
    landmarks_pre, landmarks_post : (Q, 3) ndarray
    coefficients : (6 G,) ndarray
        The weights of the unit fields (:attr:`LiveSurgery.fields`).
    transforms : dict segment name -> RigidTransform
        Every segment's exact rigid motion (the bone is not linearised).
    error_bound_mm : dict segment name -> float
        0 for every segment: the preview is exact (kept for scripts that read it; the
        linear unit fields' bound is :meth:`LiveSurgery.error_bound_mm`).
    warnings : list of str
        Moves beyond the anatomical ranges (as the exact solve records them).
    """

    face_pre: np.ndarray
    face_post: np.ndarray
    displacement: np.ndarray
    landmark_names: tuple[str, ...]
    landmarks_pre: np.ndarray
    landmarks_post: np.ndarray
    coefficients: np.ndarray
    transforms: dict[str, RigidTransform]
    error_bound_mm: dict[str, float]
    warnings: list[str] = field(default_factory=list)

    @property
    def landmark_displacement(self) -> np.ndarray:
        """(Q, 3) landmarks_post - landmarks_pre, mm."""
        return self.landmarks_post - self.landmarks_pre


def _cut_plan(cuts: Any) -> SurgeryPlan:
    """The plan whose cuts define the segments (its moves are not used)."""
    if isinstance(cuts, SurgeryPlan):
        return cuts
    presets = load_cut_presets()
    if isinstance(cuts, str) and cuts in presets:
        cuts = [cuts]
    if isinstance(cuts, Mapping):
        if set(cuts) <= {"preset", "segment"}:
            cuts = [cuts]
        else:
            return parse_plan(cuts, source="live surgery cuts")
    if isinstance(cuts, str | os.PathLike):
        return load_plan(cuts)
    if isinstance(cuts, Sequence):
        return parse_plan({"name": "live_surgery", "osteotomies": list(cuts)},
                          source="live surgery cuts")
    raise InputError(f"cuts must be a plan (SurgeryPlan, file, preset name or mapping) or "
                     f"osteotomy presets {sorted(presets)}, got {type(cuts).__name__}")


class LiveSurgery:
    """A live surgery session on one head model (module docstring for the method).

    Parameters
    ----------
    model : HeadModel or path-like
        With a skull and soft tissue (a model folder is read as ``facefem surgery``
        reads it).
    cuts : SurgeryPlan, path, preset name, mapping or sequence
        What cuts the skull: a plan (its osteotomies, ``[[cut]]`` tables, bony
        landmarks, condylar axis, ``spring_target`` and ``on_collision``; its
        moves are not applied), or osteotomy presets (``"lefort1"``,
        ``["lefort1", "bsso"]``, ``{"preset": "genioplasty", "segment":
        "mandible_body"}``). Default: no cuts (the mandible moves as a whole).
    segments : sequence of str, optional
        The movable segments (default: every segment but the cranium).
    pivots : mapping name -> point, optional
        Pivots other than the default: [x, y, z] (LPS mm), a reference point name
        or a plan point spec (``{landmark = ..., offset_mm = ...}``).
    solver : FaceSolver, optional
        The model's factorisation (same face, tissue and ``use_boundary``).
    use_boundary : bool
        Clamp the rigid boundary region (as ``facefem surgery`` does by default).

    Attributes
    ----------
    model : HeadModel
    segments : tuple of str
        The movable segments; field g of :attr:`fields` is segment g's.
    pivots : dict name -> (3,) ndarray
    lever_mm : dict name -> float
        Largest distance from the pivot of a spring on the segment (rho_g).
    linear_range_deg : dict name -> float
        Rotation about the pivot at which the error bound reaches
        :data:`LINEAR_TOLERANCE_MM`.
    fields : (G, 6, N, 3) ndarray
        The unit move fields (order :data:`UNIT_MOVES`), mm per mm or per degree.
    landmark_fields : (G, 6, Q, 3) ndarray
        The same at the landmarks.
    landmark_names : tuple of str
    solver : FaceSolver
    precompute_seconds : float
        The unit fields: right-hand sides, the block solve and sampling (the
        factorisation is ``solver.factor.factor_seconds``).
    warnings : list of str
        What reading the model and cutting the skull noted.

    Raises
    ------
    InputError
        A model without skull or springs, invalid cuts, unknown or fixed segments.
    """

    def __init__(self, model: HeadModel | str | os.PathLike, cuts: Any = (), *,
                 segments: Sequence[str] | None = None,
                 pivots: Mapping[str, Any] | None = None, solver: FaceSolver | None = None,
                 use_boundary: bool = True):
        self.cut_plan = _cut_plan(cuts)
        if not isinstance(model, HeadModel):
            model = read_surgery_model(model, self.cut_plan)
        if model.skull is None or model.tissue is None:
            raise InputError("live surgery needs a head model with a skull and soft tissue "
                             "(springs)")
        self.model, self.use_boundary = model, bool(use_boundary)
        face, tissue = model.face, model.tissue
        basis = None  # the model's surgery basis: its unit solves, no factorisation
        if solver is None and self.use_boundary and self.cut_plan.spring_target == "node":
            from ._basis import basis_of_model

            basis, _ = basis_of_model(model)
        self._realised = realise_plan(self.cut_plan, model.skull.points, model.skull.triangles,
                                      model.skull_segment, condylar_axis=model.condylar_axis,
                                      soft_landmarks=face.landmarks,
                                      hard_landmarks=None if basis is None else basis.hard())
        self.skull = self._realised.skull
        self.refs = self._realised.refs
        self.warnings = list(model.warnings) + list(self._realised.warnings)
        present = self.skull.present_names()
        if REFERENCE_SEGMENT not in present:
            raise InputError(f"the cuts leave no {REFERENCE_SEGMENT!r} (the cranium, held fixed)")
        movable = [n for n in present if n != REFERENCE_SEGMENT]
        if segments is None:
            chosen = movable
        else:
            if isinstance(segments, str):
                segments = [segments]
            chosen = []
            for n in segments:
                self._check_segment(n, movable)
                if n not in chosen:
                    chosen.append(n)
        self.segments: tuple[str, ...] = tuple(chosen)
        self.pivots = self._pivots(pivots or {})
        self._axis = None
        if "condyle_l" in self.refs and "condyle_r" in self.refs:
            self._axis = {"left": self.refs["condyle_l"].tolist(),
                          "right": self.refs["condyle_r"].tolist()}

        t0 = time.perf_counter()
        target = self.cut_plan.spring_target
        p = tissue.point if target == "node" else tissue.anchor
        spring_seg = self.skull.segment_of(tissue.anchor, tissue.segment) if len(tissue.k) \
            else np.zeros(0, np.int64)
        grouping = None if basis is None else basis.grouping(spring_seg)
        self.solver = solver
        if solver is None and grouping is None:
            self.solver = FaceSolver(face, tissue, use_boundary=use_boundary)
        self.from_basis = grouping is not None
        g_n = len(self.segments)
        rhs = np.zeros((len(tissue.k), 4 * g_n))
        self.lever_mm: dict[str, float] = {}
        self._hinge_lever: dict[str, float] = {}
        mid = self.refs.get("condylar_mid")
        for g, name in enumerate(self.segments):
            on = spring_seg == self.skull.names.index(name)
            rel = p[on] - self.pivots[name]
            rhs[on, 4 * g] = 1.0
            rhs[on, 4 * g + 1: 4 * g + 4] = rel
            self.lever_mm[name] = float(np.linalg.norm(rel, axis=1).max()) if len(rel) else 0.0
            self._hinge_lever[name] = float(np.linalg.norm(p[on] - mid, axis=1).max()) \
                if len(rel) and mid is not None else 0.0
        self.landmark_names, self._lm_pre, lm_uv, _ = landmark_uv(face)
        self.landmark_names = tuple(self.landmark_names)
        if grouping is not None:
            scalar = _from_basis(basis, grouping, [self.skull.names.index(n)
                                                   for n in self.segments],
                                 [self.pivots[n] for n in self.segments], face.n_points)
        else:
            coeffs = self.solver.solve_springs(rhs) if g_n else np.zeros((self.solver.ndof, 0))
            scalar = {"face": self.solver.vertex_values(coeffs),
                      "landmarks": np.asarray(self.solver.evaluate(coeffs, lm_uv)).reshape(
                          len(lm_uv), 4 * g_n) if len(lm_uv) else np.zeros((0, 4 * g_n))}
        eye = np.eye(3)
        out = {}
        for key, vals in scalar.items():
            f = np.zeros((g_n, 6, len(vals), 3))
            for g in range(g_n):
                phi, psi = vals[:, 4 * g], vals[:, 4 * g + 1: 4 * g + 4]
                for i in range(3):
                    f[g, i, :, i] = phi
                    f[g, 3 + i] = _DEG * np.cross(eye[i], psi)
            out[key] = f
        self.fields, self.landmark_fields = out["face"], out["landmarks"]
        self._scalar = scalar  # phi, psi per segment: the exact composition (module docstring)
        self._stack = self.fields.reshape(6 * g_n, 3 * face.n_points)
        self._lm_stack = self.landmark_fields.reshape(6 * g_n, 3 * len(self.landmark_names))
        self.precompute_seconds = time.perf_counter() - t0
        self.linear_range_deg = {n: float(np.degrees(_angle_for(
            LINEAR_TOLERANCE_MM / self.lever_mm[n]))) if self.lever_mm[n] > 0 else float("inf")
            for n in self.segments}
        self._moves: dict[str, SegmentMove] = {}

    # -- setup --------------------------------------------------------------------------
    def _check_segment(self, name: Any, movable: Sequence[str]) -> None:
        """InputError naming ``name`` unless it is one of ``movable``."""
        where = "live surgery"
        if not isinstance(name, str):
            raise InputError(f"{where}: a segment must be a name, got {name!r}")
        if name == REFERENCE_SEGMENT:
            raise InputError(f"{where}: segment {name!r} is the cranium, held fixed (every "
                             f"move is relative to it); movable segments: {list(movable)}")
        if name in movable:
            return
        osteo = [o["preset"] for o in self.cut_plan.osteotomies]
        if name in self.skull.present_names():
            raise InputError(f"{where}: segment {name!r} is not one of this session's segments "
                             f"{list(movable)} (give it in segments=)")
        if name in self.skull.names:
            raise InputError(f"{where}: segment {name!r} has no bone left after the cuts "
                             f"(osteotomies {osteo}); movable segments: {list(movable)}")
        makers = sorted(p for p, specs in load_cut_presets().items()
                        if any(name in (c.get("positive"), c.get("negative")) for c in specs))
        if makers:
            raise InputError(f"{where}: segment {name!r} is not made by the plan's cuts "
                             f"(osteotomies {osteo}; the preset {makers[0]!r} makes it); "
                             f"movable segments: {list(movable)}")
        raise InputError(f"{where}: unknown segment {name!r}{suggest(name, list(movable))}; "
                         f"movable segments: {list(movable)}")

    def _pivots(self, given: Mapping[str, Any]) -> dict[str, np.ndarray]:
        for n in given:
            if n not in self.segments:
                self._check_segment(n, self.segments)
        out = {}
        for n in self.segments:
            if n in given:
                spec = given[n]
                spec = {"landmark": spec} if isinstance(spec, str) else spec
                out[n] = resolve_point(spec, self.refs, what=f"pivot of segment {n!r}")
            elif n == "mandible" and "condylar_mid" in self.refs:
                out[n] = np.asarray(self.refs["condylar_mid"], float)
            else:
                sid = self.skull.names.index(n)
                out[n] = self.skull.points[self.skull.vertex_segment == sid].mean(0)
        return out

    def __repr__(self) -> str:
        return (f"LiveSurgery({len(self.segments)} segments {list(self.segments)}, "
                f"{self.model.face.n_points} face vertices, "
                f"{sum(not m.is_zero for m in self._moves.values())} moved)")

    # -- the moves ----------------------------------------------------------------------
    def set_move(self, segment: str, *, translation_mm=(0.0, 0.0, 0.0),
                 rotation_deg=(0.0, 0.0, 0.0), hinge_deg: float = 0.0) -> SegmentMove:
        """Set (replace) a segment's move (:class:`SegmentMove`); returns it.

        Raises
        ------
        InputError
            Unknown segment, one the cuts do not make, the cranium, non-finite
            numbers, or an opening without a condylar axis.
        """
        self._check_segment(segment, self.segments)
        mv = SegmentMove(translation_mm, rotation_deg, hinge_deg)
        if mv.hinge_deg and self._axis is None:
            raise InputError(f"live surgery: segment {segment!r}: hinge_deg needs the condylar "
                             "axis (the model has none)")
        self._moves[segment] = mv
        return mv

    def reset(self, segment: str | None = None) -> None:
        """Zero one segment's move, or every move."""
        if segment is None:
            self._moves.clear()
        else:
            self._check_segment(segment, self.segments)
            self._moves.pop(segment, None)

    @property
    def moves(self) -> dict[str, SegmentMove]:
        """The current move of every segment."""
        return {n: self._moves.get(n, SegmentMove()) for n in self.segments}

    def coefficients(self) -> np.ndarray:
        """(6 G,) weights of the unit fields for the current moves (module docstring)."""
        w = np.zeros((len(self.segments), 6))
        for g, n in enumerate(self.segments):
            mv = self._moves.get(n)
            if mv is None:
                continue
            t, r = np.array(mv.translation_mm), np.array(mv.rotation_deg)
            if mv.hinge_deg:
                right, left = (np.asarray(self._axis[k], float) for k in ("right", "left"))
                e = (left - right) / np.linalg.norm(left - right)
                r = r + mv.hinge_deg * e
                t = t + _DEG * mv.hinge_deg * np.cross(e, self.pivots[n] - 0.5 * (left + right))
            w[g, :3], w[g, 3:] = t, r
        return w.reshape(-1)

    # -- preview ------------------------------------------------------------------------
    def compose(self, coefficients, out: np.ndarray | None = None) -> np.ndarray:
        """The face displacement (N, 3) of unit-field weights: one matrix-vector product.

        Parameters
        ----------
        coefficients : (6 G,) array_like
            :meth:`coefficients` (mm and degrees).
        out : (N, 3) float64 C-contiguous ndarray, optional
            Written in place (no allocation: the real-time path).
        """
        w = np.asarray(coefficients, dtype=np.float64).reshape(-1)
        if w.shape != (self._stack.shape[0],):
            raise InputError(f"coefficients must have shape ({self._stack.shape[0]},), got "
                             f"{np.shape(coefficients)}")
        n = self.model.face.n_points
        if out is None:
            return (w @ self._stack).reshape(n, 3)
        if out.shape != (n, 3) or out.dtype != np.float64 or not out.flags.c_contiguous:
            raise InputError(f"out must be a C-contiguous float64 ({n}, 3) array")
        np.dot(w, self._stack, out=out.reshape(-1))
        return out

    def transforms(self) -> dict[str, RigidTransform]:
        """The exact rigid motion of every segment (the cranium's is the identity)."""
        return self._placed()[0]

    def _plan_moves(self) -> list[dict]:
        out = []
        for n in self.segments:
            mv = self._moves.get(n)
            if mv is None or mv.is_zero:
                continue
            if mv.hinge_deg:
                out.append({"segment": n, "hinge_deg": mv.hinge_deg})
            if any(mv.translation_mm) or any(mv.rotation_deg):
                out.append({"segment": n, "translation_mm": list(mv.translation_mm),
                            "rotation_deg": list(mv.rotation_deg),
                            "centre": self.pivots[n].tolist(), "order": "xyz"})
        return out

    def _placed(self) -> tuple[dict[str, RigidTransform], list[str]]:
        moves = [_parse_move(i, m) for i, m in enumerate(self._plan_moves())]
        tr, _, warnings = place_moves(moves, self.skull, self.refs, self._axis)
        return tr, warnings

    def exact_displacement(self, transforms: Mapping[str, RigidTransform] | None = None
                           ) -> tuple[np.ndarray, np.ndarray]:
        """The face's and the landmarks' displacement (N, 3), (Q, 3) of rigid segment
        motions, exactly (module docstring, *Exact composition*); default the current moves.
        """
        from ._basis import rigid_weights

        if transforms is None:
            transforms = self._placed()[0]
        w = rigid_weights([transforms.get(n) for n in self.segments],
                          [self.pivots[n] for n in self.segments])
        return self._scalar["face"] @ w, self._scalar["landmarks"] @ w

    def error_bound_mm(self) -> dict[str, float]:
        """Per segment, the bound on the error of the linear unit-field composition
        (:meth:`compose` of :meth:`coefficients`) in its springs' targets, mm; the
        preview itself is exact."""
        out = {}
        for n in self.segments:
            mv = self._moves.get(n)
            if mv is None:
                out[n] = 0.0
                continue
            theta = _DEG * (float(np.abs(mv.rotation_deg).sum()) + abs(mv.hinge_deg))
            lever = max(self.lever_mm[n], self._hinge_lever[n] if mv.hinge_deg else 0.0)
            out[n] = lever * _excess(theta)
        return out

    def preview(self) -> LivePreview:
        """The post-operative face of the current moves, composed exactly from the unit
        solves (the same face as :meth:`exact` to round-off, at any angle)."""
        w = self.coefficients()
        transforms, warnings = self._placed()
        disp, lm = self.exact_displacement(transforms)
        x0 = self.model.face.points
        if not len(self.landmark_names):
            lm = np.zeros((0, 3))
        return LivePreview(face_pre=x0, face_post=x0 + disp, displacement=disp,
                           landmark_names=self.landmark_names, landmarks_pre=self._lm_pre,
                           landmarks_post=self._lm_pre + lm, coefficients=w,
                           transforms=transforms,
                           error_bound_mm={n: 0.0 for n in self.segments}, warnings=warnings)

    def collisions(self) -> list[dict]:
        """Segments intersecting after the current moves (:func:`segment_collisions`; the
        exact solve reports the same; seconds, not real time)."""
        tr = self.transforms()
        return segment_collisions(self.skull, [tr[n] for n in self.skull.names])

    # -- exact and plan out -------------------------------------------------------------
    def plan_document(self, *, name: str = "live_surgery") -> dict:
        """The current moves as a plan mapping (with the cuts) that :func:`parse_plan`
        reads and :func:`write_plan` writes; numbers as they are (no rounding)."""
        raw = self.cut_plan.raw
        doc: dict[str, Any] = {"name": name, "description": "live surgery: " + (", ".join(
            f"{n} {_describe(self._moves[n])}" for n in self.segments
            if n in self._moves and not self._moves[n].is_zero) or "no moves")}
        for key in _PLAN_KEYS:
            if key == "osteotomies":
                doc[key] = [o["preset"] if set(o) == {"preset"} else dict(o)
                            for o in self.cut_plan.osteotomies]
            elif key == "cut":
                if self.cut_plan.cuts:
                    doc[key] = [dict(c) for c in self.cut_plan.cuts]
            elif key == "bony_landmarks":
                if self.cut_plan.bony_landmarks:
                    doc[key] = dict(self.cut_plan.bony_landmarks)
            elif key in raw or key in ("on_collision", "spring_target"):
                doc[key] = getattr(self.cut_plan, key)
        doc["move"] = self._plan_moves()
        return doc

    def plan(self, *, name: str = "live_surgery") -> SurgeryPlan:
        """:meth:`plan_document` parsed (what :meth:`exact` runs)."""
        return parse_plan(self.plan_document(name=name), source="live surgery")

    def save_plan(self, path: str | os.PathLike, *, name: str = "live_surgery"):
        """Write the current moves as a plan file (``.toml`` or ``.json``, atomically) that
        ``facefem surgery MODEL PLAN -o OUT`` runs; returns the path."""
        return write_plan(self.plan_document(name=name), path)

    def exact(self, *, check_collisions: bool = True) -> SurgeryResult:
        """The full surgery solve of the current moves (:func:`simulate_model` with
        :meth:`plan`), reusing the factorisation; collisions as ``facefem surgery``
        reports them."""
        return simulate_model(self.model, self.plan(), use_boundary=self.use_boundary,
                              solver=self.solver, check_collisions=check_collisions)


def _from_basis(basis, grouping: Mapping[int, int], segment_ids: Sequence[int],
                pivots: Sequence[np.ndarray], n_vertices: int) -> dict[str, np.ndarray]:
    """The sessions's scalar fields (phi_g, psi_g about the pivot c_g) from the surgery
    basis's regions r of each segment: phi_g = sum phi_r, psi_g = sum psi_r + phi_r (c_r -
    c_g)^T, since p - c_g = (p - c_r) + (c_r - c_g)."""
    out = {}
    for key, vals in (("face", basis.coeffs[:n_vertices]), ("landmarks",
                                                            basis.landmark_values)):
        f = np.zeros((len(vals), 4 * len(segment_ids)))
        for g, (sid, c) in enumerate(zip(segment_ids, pivots, strict=True)):
            for r, gid in grouping.items():
                if gid != sid:
                    continue
                phi = vals[:, 4 * r]
                f[:, 4 * g] += phi
                f[:, 4 * g + 1: 4 * g + 4] += vals[:, 4 * r + 1: 4 * r + 4] + np.outer(
                    phi, basis.centre[r] - c)
        out[key] = f
    return out


def _describe(mv: SegmentMove) -> str:
    parts = []
    if mv.hinge_deg:
        parts.append(f"hinge {mv.hinge_deg:g} deg")
    if any(mv.translation_mm):
        parts.append("translation [" + ", ".join(f"{v:g}" for v in mv.translation_mm) + "] mm")
    if any(mv.rotation_deg):
        parts.append("rotation [" + ", ".join(f"{v:g}" for v in mv.rotation_deg) + "] deg")
    return " + ".join(parts)

