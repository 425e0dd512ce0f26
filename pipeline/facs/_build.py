"""Building the AU library with the FEM engine (seed paper sec. 5).

One factorisation of K, one block solve for all AU units (three columns
each, x, y, z), then the sparse sampling matrix S of the render mesh maps
every DOF vector a_k to render displacements dx_k = S a_k (eq. 23).
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .._progress import Progress, report
from ..errors import InputError
from ..model import MANDIBLE, JawHinge
from ._actions import EMOTIONS, FACS, load_facs
from ._library import AULibrary

__all__ = ["JawModel", "unit_forces", "build_au_library"]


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


def unit_forces(units: dict, muscles: dict, surface, *, fibres: dict | None = None,
                bones=None, tangential: bool = True,
                muscle_fields: dict | None = None) -> dict[str, np.ndarray]:
    """Nodal force (N, 3) of every unit: sum of its muscles' forces times contraction.

    ``muscle_fields`` (from :func:`pipeline.muscles.muscle_fields`, same surface and
    ``tangential``) supplies the muscles' forces at full contraction instead of
    computing them again.
    """
    from ..muscles import make_fibres, muscle_forces

    cache: dict[str, np.ndarray] = {n: v.forces for n, v in (muscle_fields or {}).items()}
    out = {}
    for uname, u in units.items():
        f = np.zeros_like(surface.points)
        for mname, w in u["muscles"].items():
            if mname not in cache:
                m = muscles[mname]
                fib = None if fibres is None else fibres.get(mname)
                if fib is None and m.type == "linear":
                    fib = make_fibres(m, surface,
                                      None if bones is None else bones.get(m.bone, mname))
                cache[mname] = muscle_forces(m, surface, fibres=fib, tangential=tangential)
            f += w * cache[mname]
        out[uname] = f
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
    sides: dict[str, str] = {}
    for m in muscles.values():
        sides[m.base] = sides.get(m.base, "") + m.side
    skipped: list[str] = []
    units = facs.unit_muscles(sides, missing="skip" if allow_missing else "error", warn=skipped)
    names = list(units)
    u = len(names)
    report(progress, 0.0, "muscle forces")
    forces = unit_forces(units, muscles, surface, fibres=fibres, bones=bones,
                         muscle_fields=muscle_fields)
    t_forces = time.perf_counter()
    report(progress, 0.3, "load vectors")
    f_all = np.concatenate([forces[n] for n in names], axis=1)  # (N, 3U)
    if np.array_equal(surface.uv, basis.mesh.uv):
        # forces at the mesh vertices: the HCT basis is nodal there (the value DOF's
        # function is 1, every other 0), so P^T f is f on the value DOFs
        rhs = np.zeros((basis.ndof, 3 * u))
        rhs[basis.value_dofs] = f_all
    else:
        loaded = np.flatnonzero(np.any(f_all != 0, axis=1))  # zero rows add nothing
        rhs = fem.point_load_vector(basis, surface.uv[loaded], f_all[loaded])
    without_jaw = []
    for i, n in enumerate(names):
        if units[n]["jaw_deg"]:
            if jaw is None or not np.any(jaw.on_mandible):
                without_jaw.append(n)
            else:
                d = jaw.anchor_displacements(units[n]["jaw_deg"])
                rhs[:, 3 * i:3 * i + 3] += fem.spring_rhs(system, d)
    t_rhs = time.perf_counter()
    report(progress, 0.4, "FEM solve")
    coeffs = solver.solve(rhs)  # (ndof, 3U): one factorisation, all units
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
    # emotions are fixed combinations of the units (E, U): combine the solved DOF
    # vectors (one small matrix product) instead of solving again
    w_emo = np.zeros((len(emotions), u))
    index = {n: i for i, n in enumerate(names)}
    for k, e in enumerate(emotions):
        for n, v in _emotion_units(facs, e, names, allow_missing, skipped).items():
            w_emo[k, index[n]] += v
    coeffs_emo = coeffs @ np.kron(w_emo.T, np.eye(3))  # (ndof, 3E), xyz interleaved
    stack = np.empty((u + len(emotions), r, 3), dtype=np.float32)
    stack[:u] = (smat @ coeffs).reshape(r, u, 3).transpose(1, 0, 2)
    stack[u:] = (smat @ coeffs_emo).reshape(r, -1, 3).transpose(1, 0, 2)
    nodal = None
    if keep_nodal:
        nodal = np.empty((u + len(emotions), basis.ndof, 3))
        nodal[:u] = coeffs.reshape(basis.ndof, u, 3).transpose(1, 0, 2)
        nodal[u:] = coeffs_emo.reshape(basis.ndof, -1, 3).transpose(1, 0, 2)
    t_end = time.perf_counter()
    report(progress, 1.0, "AU fields sampled")
    meta = {"units": {n: {"au": units[n]["au"], "side": units[n]["side"],
                          "muscles": units[n]["muscles"], "jaw_deg": units[n]["jaw_deg"]}
                      for n in names},
            "emotions": list(emotions), "level": int(level), "without_jaw": without_jaw,
            "skipped": skipped,
            "timing_s": {"forces": t_forces - t0, "forces_rhs": t_rhs - t0,
                         "solve": t_solve - t_rhs, "sampling": t_end - t_solve,
                         "total": t_end - t0}}
    return AULibrary(names + list(emotions), x0, stack, triangles=render_tris, facs=facs,
                     nodal=nodal, uv=render_uv, meta=meta)
