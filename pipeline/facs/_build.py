"""Building the AU library with the FEM engine (seed paper sec. 5).

One factorisation of K, one block solve for every muscle at full contraction
and every jaw opening (three columns each, x, y, z; :func:`solve_muscles`),
then the sparse sampling matrix S of the render mesh maps every DOF vector a_k
to render displacements dx_k = S a_k (eq. 23). The FEM is linear, so an AU
unit is its muscles' sampled fields times their contractions and an emotion
its units' combination: nothing is solved twice, and a calibration that scales
a muscle's force scales its column.
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from .._progress import Progress, report
from ..errors import InputError
from ..model import MANDIBLE, JawHinge
from ._actions import EMOTIONS, FACS, load_facs
from ._library import AULibrary

__all__ = ["JawModel", "MuscleSolutions", "unit_forces", "library_units", "solve_muscles",
           "build_au_library"]


@dataclass(frozen=True)
class JawModel:
    """How a jaw opening moves the tissue springs' bone ends.

    Attributes
    ----------
    anchors : (S, 3) ndarray
        Bone end of every spring of the FEM system, mm.
    on_mandible : (S,) bool ndarray
        Springs anchored on the mandible (they move with it).
    hinge : pipeline.model.JawHinge
        The condylar axis they turn about.
    """

    anchors: np.ndarray
    on_mandible: np.ndarray
    hinge: JawHinge

    @classmethod
    def from_tissue(cls, tissue, hinge: JawHinge, *, mandible_segment: int = MANDIBLE
                    ) -> JawModel:
        """From a :class:`pipeline.model.SoftTissue` (its ``anchor`` and ``segment``)."""
        return cls(np.asarray(tissue.anchor, float),
                   np.asarray(tissue.segment) == mandible_segment, hinge)

    def anchor_displacements(self, angle_deg: float) -> np.ndarray:
        """(S, 3) displacements of the anchors, mm, for a jaw opening of ``angle_deg``
        (positive opens the mouth: the chin moves down and back); the anchors off the
        mandible stay."""
        return self.hinge.displacements(self.anchors, angle_deg, self.on_mandible)


def _muscle_forces(names, muscles: dict, surface, *, fibres: dict | None = None, bones=None,
                   tangential: bool = True, muscle_fields: dict | None = None
                   ) -> dict[str, np.ndarray]:
    """Nodal force (N, 3) of every named muscle at full contraction (``muscle_fields``'
    when given, else computed)."""
    from ..muscles import make_fibres, muscle_forces

    given = muscle_fields or {}
    out = {}
    for mname in names:
        if mname in given:
            out[mname] = given[mname].forces
            continue
        m = muscles[mname]
        fib = None if fibres is None else fibres.get(mname)
        if fib is None and m.type == "linear":
            fib = make_fibres(m, surface, None if bones is None else bones.get(m.bone, mname))
        out[mname] = muscle_forces(m, surface, fibres=fib, tangential=tangential)
    return out


def unit_forces(units: dict, muscles: dict, surface, *, fibres: dict | None = None,
                bones=None, tangential: bool = True,
                muscle_fields: dict | None = None) -> dict[str, np.ndarray]:
    """Nodal force (N, 3) of every unit: sum of its muscles' forces times contraction.

    ``muscle_fields`` (from :func:`pipeline.muscles.muscle_fields`, same surface and
    ``tangential``) supplies the muscles' forces at full contraction instead of
    computing them again.
    """
    used = MuscleSolutions.needed(units)
    forces = _muscle_forces(used, muscles, surface, fibres=fibres, bones=bones,
                            tangential=tangential, muscle_fields=muscle_fields)
    out = {}
    for uname, u in units.items():
        f = np.zeros_like(surface.points)
        for mname, w in u["muscles"].items():
            f += w * forces[mname]
        out[uname] = f
    return out


def library_units(facs: FACS, muscles: Mapping, *, allow_missing: bool = False,
                  warn: list[str] | None = None) -> dict[str, dict]:
    """The AU units of the placed muscles (:meth:`FACS.unit_muscles`): with
    ``allow_missing`` the muscles that are not placed are left out (named in ``warn``)."""
    sides: dict[str, str] = {}
    for m in muscles.values():
        sides[m.base] = sides.get(m.base, "") + m.side
    return facs.unit_muscles(sides, missing="skip" if allow_missing else "error", warn=warn)


@dataclass
class MuscleSolutions:
    """The FEM solved once per muscle at full contraction and per jaw opening.

    The FEM is linear: a unit is its muscles' columns times their contractions (plus its
    jaw opening's), an emotion its units' combination, and a muscle whose force is
    scaled (the calibration) has its column scaled.

    Attributes
    ----------
    coeffs : (ndof, 3K) ndarray
        DOF vectors, column ``k``'s x, y, z at ``3k, 3k + 1, 3k + 2``.
    columns : dict name -> k
        Muscle names, and ``"jaw:<unit>"`` for a unit's jaw opening.
    """

    coeffs: np.ndarray
    columns: dict[str, int]

    @staticmethod
    def needed(units: Mapping[str, dict]) -> list[str]:
        """The muscle columns the units need, in their order of first use."""
        return list(dict.fromkeys(m for u in units.values() for m in u["muscles"]))

    def values(self, name: str, n: int) -> np.ndarray:
        """(n, 3) displacement at the mesh vertices (the value DOFs) of column ``name``."""
        k = self.columns[name]
        return self.coeffs[:n, 3 * k:3 * k + 3]

    def scale(self, gains: Mapping[str, float]) -> None:
        """Multiply the named columns by their gains, in place (one pass over the block)."""
        factor = np.ones(self.coeffs.shape[1])
        for name, g in gains.items():
            if name in self.columns:
                k = self.columns[name]
                factor[3 * k:3 * k + 3] = g
        self.coeffs *= factor

    def unit_weights(self, units: Mapping[str, dict], names: Sequence[str]) -> np.ndarray:
        """(K, U) weight of every column in every unit (its muscles' contractions, 1 for
        its jaw opening when solved)."""
        w = np.zeros((len(self.columns), len(names)))
        for j, n in enumerate(names):
            for mname, c in units[n]["muscles"].items():
                w[self.columns[mname], j] += c
            if f"jaw:{n}" in self.columns:
                w[self.columns[f"jaw:{n}"], j] += 1.0
        return w


def solve_muscles(basis, solver, surface, muscles: dict, units: Mapping[str, dict], *,
                  system=None, jaw: JawModel | None = None, bones=None,
                  fibres: dict | None = None, muscle_fields: dict | None = None,
                  progress: Progress | None = None) -> MuscleSolutions:
    """One block solve: every muscle the units use at full contraction, and every unit's
    jaw opening (with ``jaw`` and springs on the mandible). Arguments as for
    :func:`build_au_library`."""
    from .. import fem

    used = MuscleSolutions.needed(units)
    report(progress, 0.0, "muscle forces")
    forces = _muscle_forces(used, muscles, surface, fibres=fibres, bones=bones,
                            muscle_fields=muscle_fields)
    report(progress, 0.3, "load vectors")
    jaw_units = [n for n, u in units.items() if u["jaw_deg"]] \
        if jaw is not None and np.any(jaw.on_mandible) else []
    columns = {name: k for k, name in enumerate(used + [f"jaw:{n}" for n in jaw_units])}
    rhs = np.zeros((basis.ndof, 3 * len(columns)))
    if used:
        f_all = np.concatenate([forces[n] for n in used], axis=1)  # (N, 3M)
        if np.array_equal(surface.uv, basis.mesh.uv):
            # forces at the mesh vertices: the HCT basis is nodal there (the value DOF's
            # function is 1, every other 0), so P^T f is f on the value DOFs
            rhs[basis.value_dofs, :f_all.shape[1]] = f_all
        else:
            loaded = np.flatnonzero(np.any(f_all != 0, axis=1))  # zero rows add nothing
            rhs[:, :f_all.shape[1]] = fem.point_load_vector(basis, surface.uv[loaded],
                                                            f_all[loaded])
    for n in jaw_units:
        if system is None:
            raise InputError("build_au_library: a jaw model needs the FEM system (springs)")
        k = columns[f"jaw:{n}"]
        rhs[:, 3 * k:3 * k + 3] = fem.spring_rhs(system,
                                                 jaw.anchor_displacements(units[n]["jaw_deg"]))
    report(progress, 0.4, "FEM solve")
    # one factorisation, all columns; the solution overwrites the loads
    return MuscleSolutions(solver.solve(rhs, overwrite_rhs=True), columns)


def _combine(fields: np.ndarray, weights: np.ndarray, dtype) -> np.ndarray:
    """(J, R, 3) fields of ``dtype``: field j is sum_k weights[k, j] fields[:, k] of the
    (R, K, 3) columns, summed over its nonzero weights in column order (a unit has one to
    three muscles; the same sum whatever the BLAS threads)."""
    r, _, _ = fields.shape
    out = np.empty((weights.shape[1], r, 3), dtype)
    for j in range(weights.shape[1]):
        ks = np.flatnonzero(weights[:, j])
        if not len(ks):
            out[j] = 0.0
            continue
        acc = weights[ks[0], j] * fields[:, ks[0]]
        for k in ks[1:]:
            acc += weights[k, j] * fields[:, k]
        out[j] = acc
    return out


def _emotion_units(facs: FACS, emotion: str, units: list[str], allow_missing: bool,
                   skipped: list[str]) -> dict[str, float]:
    """Unit weights of an emotion; with ``allow_missing`` its AUs without fields are left out."""
    if not allow_missing:
        return facs.unit_weights(emotions={emotion: 1.0}, units=units)
    out: dict[str, float] = {}
    for key, v in facs.resolve_emotion(emotion).aus.items():
        try:
            part = facs.unit_weights({key: v}, units=units)
        except InputError:
            skipped.append(f"emotion {emotion}: AU {key} has no field (its muscles are not "
                           f"placed)")
            continue
        for k, x in part.items():
            out[k] = out.get(k, 0.0) + x
    return out


def build_au_library(basis, solver, surface, muscles: dict, *, facs: FACS | None = None,
                     level: int = 2, system=None, jaw: JawModel | None = None,
                     bones=None, fibres: dict | None = None, render_points=None,
                     emotions: Sequence[str] = EMOTIONS, keep_nodal: bool = True,
                     allow_missing: bool = False, muscle_fields: dict | None = None,
                     solutions: MuscleSolutions | None = None,
                     progress: Progress | None = None) -> AULibrary:
    """Solve every AU unit once and sample it on the render mesh.

    Parameters
    ----------
    basis : pipeline.fem.HCTBasis
        On the face's (u, v) triangulation; its vertices are ``surface``'s points.
    solver : pipeline.fem.Factorization
        The factorised stiffness matrix (with the tissue springs and the
        boundary conditions).
    surface : pipeline.model.Surface
        The face mesh (points in the basis' vertex order, with ``uv``).
    muscles : dict name -> Muscle
        Placed muscles.
    facs : FACS, optional
        Default :func:`load_facs`.
    level : int
        Render sub-grid level (each triangle -> level**2).
    system : pipeline.fem.FEMSystem, optional
        Needed with ``jaw`` (spring right-hand sides).
    jaw : JawModel, optional
        Without it (or without any spring on the mandible) the jaw part of AUs
        25-27 is left out (listed in ``meta["without_jaw"]``).
    bones : pipeline.muscles.BoneSurfaces, optional
        For fibre generation (origins snapped to bone).
    render_points : (R, 3) array_like, optional
        Rest positions of the render vertices; default: linear interpolation
        of the face points over the (u, v) triangles.
    emotions : sequence of str
        Emotions stored as extra fields.
    keep_nodal : bool
        Keep the FEM DOF vectors (float64, (K, ndof, 3), for
        :meth:`AULibrary.compose_nodal`); without them the library holds only
        the render fields (about a quarter of the memory).
    allow_missing : bool
        AUs may name muscles that are not placed (left out of a face the scan
        does not cover); they are listed in ``meta["skipped"]``. An AU with no
        muscle left has no field, and naming it is an error.
    muscle_fields : dict, optional
        The muscles' forces computed beforehand (:func:`pipeline.muscles.muscle_fields`).
    solutions : MuscleSolutions, optional
        The muscles and jaw openings solved beforehand (:func:`solve_muscles`, e.g. scaled
        by a calibration); solved here otherwise.

    Returns
    -------
    AULibrary
    """
    from .. import fem

    facs = load_facs() if facs is None else facs
    if surface.uv is None:
        raise InputError("build_au_library: the surface needs (u, v)")
    if surface.n_points != basis.mesh.n_vertices:
        raise InputError(f"surface has {surface.n_points} points, the FEM mesh "
                         f"{basis.mesh.n_vertices} vertices")
    if jaw is not None and system is None:
        raise InputError("build_au_library: a jaw model needs the FEM system (springs)")
    t0 = time.perf_counter()
    skipped: list[str] = []
    units = library_units(facs, muscles, allow_missing=allow_missing, warn=skipped)
    names = list(units)
    u = len(names)
    if solutions is None:
        solutions = solve_muscles(basis, solver, surface, muscles, units, system=system,
                                  jaw=jaw, bones=bones, fibres=fibres,
                                  muscle_fields=muscle_fields, progress=progress)
    elif not set(solutions.needed(units)) <= set(solutions.columns):
        raise InputError("build_au_library: the solutions lack "
                         f"{sorted(set(solutions.needed(units)) - set(solutions.columns))}")
    without_jaw = [n for n in names if units[n]["jaw_deg"] and
                   f"jaw:{n}" not in solutions.columns]
    t_solve = time.perf_counter()
    report(progress, 0.8, "sampling")
    render_uv, render_tris, smat = fem.sampling_matrix(basis, level)
    r = len(render_uv)
    if render_points is None:
        # the render vertices' triangles and barycentrics are known from the sub-grid:
        # no point location needed
        tri, bary, _ = fem.render_topology(basis, int(level))
        x0 = np.einsum("rk,rkd->rd", bary, surface.points[basis.mesh.tris[tri]])
        x0[: surface.n_points] = surface.points
    else:
        x0 = np.asarray(render_points, dtype=np.float64)
        if x0.shape != (r, 3):
            raise InputError(f"render_points must have shape ({r}, 3), got {x0.shape}")
    # every unit and emotion is a fixed combination of the solved columns (muscles at full
    # contraction, jaw openings): sample the columns once, then combine
    w_emo = np.zeros((len(emotions), u))
    index = {n: i for i, n in enumerate(names)}
    for k, e in enumerate(emotions):
        for n, v in _emotion_units(facs, e, names, allow_missing, skipped).items():
            w_emo[k, index[n]] += v
    w_unit = solutions.unit_weights(units, names)  # (K, U)
    weights = np.hstack([w_unit, w_unit @ w_emo.T])  # (K, U + E)
    sampled = (smat @ solutions.coeffs).reshape(r, -1, 3)  # (R, K, 3)
    stack = _combine(sampled, weights, np.float32)
    nodal = None
    if keep_nodal:
        nodal = _combine(solutions.coeffs.reshape(basis.ndof, -1, 3), weights, np.float64)
    t_end = time.perf_counter()
    report(progress, 1.0, "AU fields sampled")
    meta = {"units": {n: {"au": units[n]["au"], "side": units[n]["side"],
                          "muscles": units[n]["muscles"], "jaw_deg": units[n]["jaw_deg"]}
                      for n in names},
            "emotions": list(emotions), "level": int(level), "without_jaw": without_jaw,
            "skipped": skipped, "solved": list(solutions.columns),
            "timing_s": {"forces_rhs_solve": t_solve - t0, "sampling": t_end - t_solve,
                         "total": t_end - t0}}
    return AULibrary(names + list(emotions), x0, stack, triangles=render_tris, facs=facs,
                     nodal=nodal, uv=render_uv, meta=meta)
