"""Muscle force fields on the skin (seed paper sec. 3.1, eq. 1-10).

The seed follows Lee, Terzopoulos & Waters (1995), which builds on Waters
(1987). Its formulas for the two weights are garbled in the text; this is
the reading implemented here.

Linear muscle, one fibre from origin o (bone) to attachment a (skin),
length L, unit direction d = (a - o) / L. The muscular normal is the mean
of the surface normals at the two ends, n_j = (n_A + n_U) / |n_A + n_U|
(seed's n_j), and e = d x n_j / |d x n_j| is the fibre's lateral direction.
For a surface point x:

    eps   = (x - o) . d / L                 longitudinal coordinate: 0 at o, 1 at a
    rho   = |(x - o) . e|                   latitudinal distance, mm
    gamma = rho / h                         h: the fibre's half-width, mm

    Theta1(eps) = sin(pi/2 eps) ** kappa                  0 <= eps <= 1     (seed eq. 7)
                = cos(pi/2 (eps - 1) / tau)               1 < eps < 1 + tau (Waters' fall-off)
                = 0                                       otherwise
    Theta2(gamma) = cos(pi/2 gamma)  for gamma < 1, else 0                    (seed eq. 8)

What survives of eq. 7 in the text is a pi/2 factor multiplying eps and
the exponent kappa; with the properties the seed states -- Theta1 grows
with eps (0 at the origin, 1 at the attachment), a smaller kappa spreads the
influence further along the fibre, Theta2 falls with the latitude distance
and vanishes at the width -- we read it as sin^kappa(pi eps / 2), and eq. 8
as Waters' angular fall-off cos(pi gamma / 2) with the angle replaced by the
lateral distance over the half-width (the seed's gamma in [0, 1]). The
cosine tail beyond the attachment (tau L = ``tail`` mm, default half the
width) is Waters' radial fall-off between R_s and R_f, so the force field is
continuous instead of stopping dead at the insertion line, and vanishes
outside a bounded area (compact support).

Force (seed eq. 9, 10): f_i = sum_j F_j w_ji u_ji with u_ji the unit
direction from x_i towards the fibre origin (projected onto the skin's
tangent plane when ``tangential``) and w_ji = A_i Theta1 Theta2 / sum_k A_k
Theta1 Theta2 (A_i the nodal area). The normalisation is our addition: it
makes F_j the fibre's total force in N independently of the mesh
resolution (eq. 9 has none, so its forces scale with the node density).
A muscle of force F has ``fibres`` fibres of F / fibres each. A node right
above the origin has no tangential direction towards it and takes nothing.

Points whose normal faces away from the insertion's normal (n_i . n_A <= 0),
or further than ``depth`` (20 mm) from the fibre's plane along n_j, take no
force: a muscle on the face does not pull the far side of a fold.

Sphincter (orbicularis oris / oculi; Waters 1987's elliptical sphincter):
centre c, unit axes e1, e2 with semi-axes (a, b), plane normal e3. For
p = x - c, r = sqrt((p.e1 / a)^2 + (p.e2 / b)^2) and the same
Theta1(r) (r plays eps: strongest on the ring r = 1, zero at the centre,
cosine tail to 1 + tau, tau = ``tail`` default 0.35); points further than
max(a, b) from the ellipse's plane take none. The force points to the
centre within the ellipse's plane, -(p.e1 e1 + p.e2 e2) / |...|, and is
normalised like a linear fibre.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import GeometryError, InputError
from ..model import Surface
from ._definitions import Muscle

__all__ = ["theta1", "theta2", "Fibres", "make_fibres", "make_fibres_many", "fibre_weights",
           "muscle_forces", "muscle_set_forces", "activation_area", "sphincter_weights",
           "muscle_point_loads", "MuscleField", "muscle_fields"]


def theta1(eps, kappa: float, tau: float) -> np.ndarray:
    """Longitudinal weight Theta1(eps) (seed eq. 7, see the module docstring).

    Parameters
    ----------
    eps : array_like
        Longitudinal coordinate (0 origin, 1 attachment).
    kappa : float
        Exponent (> 0).
    tau : float or array_like
        Length of the fall-off tail beyond eps = 1, in units of the fibre length
        (> 0); an array broadcasts against ``eps`` (one tail per fibre).
    """
    e = np.asarray(eps, dtype=np.float64)
    out = np.zeros_like(e)
    inner = (e >= 0) & (e <= 1)
    out[inner] = np.sin(0.5 * np.pi * e[inner]) ** kappa
    tau = np.broadcast_to(np.asarray(tau, dtype=np.float64), e.shape)
    tail = (e > 1) & (e < 1 + tau)
    out[tail] = np.cos(0.5 * np.pi * (e[tail] - 1) / tau[tail])
    return out


def theta2(gamma) -> np.ndarray:
    """Latitudinal weight Theta2(gamma) = cos(pi gamma / 2) on gamma < 1, else 0 (seed eq. 8)."""
    g = np.abs(np.asarray(gamma, dtype=np.float64))
    return np.where(g < 1, np.cos(0.5 * np.pi * np.minimum(g, 1)), 0.0)


@dataclass(frozen=True)
class Fibres:
    """The fibres of one linear muscle.

    Attributes
    ----------
    origins, insertions : (F, 3) ndarray
        Fibre ends, mm (origins on the bone, insertions on the skin when snapped).
    half_width : float
        Each fibre's latitudinal half-width h, mm.
    normals : (F, 3) ndarray
        Muscular normals n_j.
    insertion_normals : (F, 3) ndarray
        Skin normals n_A at the insertions.
    """

    origins: np.ndarray
    insertions: np.ndarray
    half_width: float
    normals: np.ndarray
    insertion_normals: np.ndarray

    @property
    def n(self) -> int:
        return len(self.origins)


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-12)


def _perp(d: np.ndarray, n: np.ndarray) -> np.ndarray:
    """The part of n perpendicular to d, made unit; falls back to any perpendicular."""
    p = n - (n @ d) * d
    if np.linalg.norm(p) < 1e-6:
        p = np.cross(d, [1.0, 0, 0]) if abs(d[0]) < 0.9 else np.cross(d, [0, 0, 1.0])
    return _unit(p)


def make_fibres(muscle: Muscle, face: Surface | None = None, skull=None, *,
                origin_spread: float = 0.5, max_snap_mm: float = 10.0) -> Fibres:
    """Generate the fibres of a linear muscle around its central fibre (seed sec. 3.1).

    The insertions are spread evenly over +-width/4 along the lateral direction
    e at the insertion, and each fibre's half-width is width/4, so the fibres
    cover an activation area of full width ``width``; the origins are spread
    over ``origin_spread`` of that. With a face, insertions are snapped to the
    skin; with a skull (a :class:`Surface`-like object with ``closest``, or
    None) origins are snapped to the bone.

    Parameters
    ----------
    muscle : Muscle
        A linear muscle.
    face : Surface, optional
        Skin; gives n_A and the insertion snap.
    skull : Surface, optional
        Bone surface of the origin; gives n_U and the origin snap.
    origin_spread : float
        Width of the origin fan relative to the insertion's (0..1].
    max_snap_mm : float
        The central insertion (origin) must lie within this distance of the
        face (bone).

    Returns
    -------
    Fibres

    Raises
    ------
    GeometryError
        The insertion is not on the face or the origin not on the bone.
    """
    return make_fibres_many({muscle.name: muscle}, face, {muscle.name: skull},
                            origin_spread=origin_spread, max_snap_mm=max_snap_mm)[muscle.name]


def _closest_by_surface(queries: dict, surfaces: dict) -> dict:
    """``surface.closest`` of every key's (k, 3) query points, one call per distinct
    surface (a query's result does not depend on the others asked with it): key ->
    (points, distance, normals)."""
    groups: dict[int, list] = {}
    for key in queries:
        if surfaces.get(key) is not None:
            groups.setdefault(id(surfaces[key]), []).append(key)
    out = {}
    for keys in groups.values():
        qs = [np.asarray(queries[k], dtype=np.float64).reshape(-1, 3) for k in keys]
        cp, dist, nn, _ = surfaces[keys[0]].closest(np.concatenate(qs))
        at = np.cumsum([0] + [len(q) for q in qs])
        for k, i, j in zip(keys, at[:-1], at[1:], strict=True):
            out[k] = (cp[i:j], dist[i:j], nn[i:j])
    return out


def make_fibres_many(muscles: dict, face: Surface | None = None, bones: dict | None = None,
                     *, origin_spread: float = 0.5, max_snap_mm: float = 10.0
                     ) -> dict[str, Fibres]:
    """:func:`make_fibres` of many linear muscles, the closest-point searches of all of
    them asked at once (two per surface instead of four per muscle).

    Parameters
    ----------
    muscles : dict name -> Muscle
        Linear muscles.
    face : Surface, optional
    bones : dict name -> Surface or None, optional
        Each muscle's bone surface (its origin snaps to it).
    origin_spread, max_snap_mm : float
        As :func:`make_fibres`.

    Raises
    ------
    GeometryError
        The first muscle (in order) whose insertion is not on the face or whose origin
        is not on its bone; the same as :func:`make_fibres` one muscle after the other.
    """
    for m in muscles.values():
        if m.type != "linear":
            raise InputError(f"make_fibres: {m.name} is a {m.type}, not a linear muscle")
    if not 0 < origin_spread <= 1:
        raise InputError(f"origin_spread must be in (0, 1], got {origin_spread!r}")
    bones = bones or {}
    faces = dict.fromkeys(muscles, face)
    # the central fibre: the skin normal at the insertion, the bone normal at the origin
    at_ins = _closest_by_surface({n: m.insertion for n, m in muscles.items()}, faces)
    at_ori = _closest_by_surface({n: m.origin for n, m in muscles.items()}, bones)
    plan = {}
    for name, m in muscles.items():
        o, a = m.origin, m.insertion
        d = _unit(a - o)
        n_a = _perp(d, np.array([0.0, -1.0, 0.0]))  # anterior, without a face
        if name in at_ins:
            _, dist, nn = at_ins[name]
            if dist[0] > max_snap_mm:
                raise GeometryError(f"muscle {m.name}: insertion {np.round(a, 1).tolist()} "
                                    f"is {dist[0]:.1f} mm from the skin: not on the face")
            n_a = nn[0]
        n_u = n_a
        if name in at_ori:
            _, dist, nn = at_ori[name]
            if dist[0] > max_snap_mm:
                raise GeometryError(f"muscle {m.name}: origin {np.round(o, 1).tolist()} "
                                    f"is {dist[0]:.1f} mm from the {m.bone}: not on bone")
            # a bone mesh wound inwards would cancel n_A; only its line matters here
            n_u = nn[0] if nn[0] @ n_a >= 0 else -nn[0]
        n_j = _unit(n_a + n_u) if np.linalg.norm(n_a + n_u) > 1e-6 else n_a
        e = _unit(np.cross(d, _perp(d, n_j)))
        k = m.fibres
        t = np.linspace(-0.25, 0.25, k) * m.width if k > 1 else np.zeros(1)
        h = 0.25 * m.width if k > 1 else 0.5 * m.width
        plan[name] = (a[None] + t[:, None] * e[None],
                      o[None] + origin_spread * t[:, None] * e[None],
                      np.repeat(n_a[None], k, 0), np.repeat(n_u[None], k, 0), h)
    # every fibre's ends snapped to the skin and the bone
    ins_s = _closest_by_surface({n: p[0] for n, p in plan.items()}, faces)
    ori_s = _closest_by_surface({n: p[1] for n, p in plan.items()}, bones)
    out = {}
    for name, (ins, ori, ins_n, org_n, h) in plan.items():
        if name in ins_s:
            ins, _, ins_n = ins_s[name]
        if name in ori_s:
            ori, _, org_n = ori_s[name]
            org_n = np.where((np.sum(org_n * ins_n, 1) >= 0)[:, None], org_n, -org_n)
        normals = _unit(ins_n + org_n)
        out[name] = Fibres(ori, ins, float(h), normals, ins_n)
    return out


def _perp_rows(d: np.ndarray, n: np.ndarray) -> np.ndarray:
    """:func:`_perp` of every row of (F, 3) ``d`` and ``n``."""
    p = n - np.sum(n * d, axis=1, keepdims=True) * d
    bad = np.linalg.norm(p, axis=1) < 1e-6
    if bad.any():
        p[bad] = [_perp(di, ni) for di, ni in zip(d[bad], n[bad], strict=True)]
    return _unit(p)


def fibre_weights(fibres: Fibres, muscle: Muscle, points: np.ndarray,
                  normals: np.ndarray | None = None) -> np.ndarray:
    """Theta1(eps) Theta2(gamma) of every fibre at every point, (F, N).

    All fibres at once: one matrix product gives every point's longitudinal,
    lateral and normal coordinate in every fibre's frame, and the weights are
    evaluated only where they can be non-zero.
    """
    p = np.asarray(points, dtype=np.float64)
    out = np.zeros((fibres.n, len(p)))
    length = np.linalg.norm(fibres.insertions - fibres.origins, axis=1)
    ok = np.flatnonzero(length >= 1e-9)  # a zero-length fibre pulls nowhere
    if len(ok) == 0 or len(p) == 0:
        return out
    o, length = fibres.origins[ok], length[ok]
    d = (fibres.insertions[ok] - o) / length[:, None]
    nj = _perp_rows(d, fibres.normals[ok])
    e = _unit(np.cross(d, nj))
    f = len(ok)
    frames = np.concatenate([d, e, nj])  # (3F, 3)
    # (x - o) . v = x . v - o . v for the three frame vectors v of each fibre
    proj = frames @ p.T - np.sum(frames * np.tile(o, (3, 1)), axis=1)[:, None]
    eps, lat, nor = proj[:f] / length[:, None], proj[f:2 * f], proj[2 * f:]
    tail = (muscle.tail if muscle.tail is not None else 0.5 * muscle.width) / length
    inside = (eps >= 0) & (eps < 1 + tail[:, None]) & (np.abs(lat) < fibres.half_width) \
        & (np.abs(nor) <= muscle.depth)
    if normals is not None:
        # a point facing away from the insertion lies on the far side of a fold
        inside &= fibres.insertion_normals[ok] @ np.asarray(normals, dtype=np.float64).T > 0
    fi, ni = np.nonzero(inside)
    w = np.zeros((f, len(p)))
    w[fi, ni] = theta1(eps[fi, ni], muscle.strength, tail[fi]) * theta2(
        lat[fi, ni] / fibres.half_width)
    out[ok] = w
    return out


def sphincter_weights(muscle: Muscle, points: np.ndarray,
                      normals: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Weight Theta1(r) (N,) and unit in-plane direction to the centre (N, 3) of a sphincter."""
    if muscle.type != "sphincter":
        raise InputError(f"{muscle.name} is not a sphincter")
    p = np.asarray(points, dtype=np.float64) - muscle.centre
    e1, e2 = muscle.axes
    e3 = _unit(np.cross(e1, e2))
    a, b = muscle.semi_axes
    x1, x2, x3 = p @ e1, p @ e2, p @ e3
    r = np.sqrt((x1 / a) ** 2 + (x2 / b) ** 2)
    tau = muscle.tail if muscle.tail is not None else 0.35
    w = theta1(r, muscle.strength, tau)
    w = np.where(np.abs(x3) <= max(a, b), w, 0.0)
    if muscle.half:
        sgn = 1.0 if muscle.side == "l" else -1.0
        # the half on the muscle's side of the centre, measured along world x
        # (midline nodes belong to both halves, whatever the rounding of a placed centre)
        w = np.where(sgn * p[:, 0] >= -1e-6, w, 0.0)
    if normals is not None and np.any(w > 0):
        facing = np.sign(np.sum(w * (normals @ e3))) or 1.0
        w = np.where(facing * (normals @ e3) > 0, w, 0.0)
    direction = -_unit(x1[:, None] * e1 + x2[:, None] * e2)
    return w, direction


def _tangential(u: np.ndarray, normals: np.ndarray) -> np.ndarray:
    t = u - np.sum(u * normals, axis=1, keepdims=True) * normals
    return _unit(t)


def muscle_forces(muscle: Muscle, surface: Surface, *, fibres: Fibres | None = None,
                  skull=None, tangential: bool = True, activation: float = 1.0,
                  return_weights: bool = False):
    """Nodal force vectors of one muscle on the skin (seed eq. 9, 10).

    Parameters
    ----------
    muscle : Muscle
    surface : Surface
        The nodes the forces act on (normally the FEM mesh vertices).
    fibres : Fibres, optional
        Precomputed fibres (linear muscles); generated with ``surface`` and
        ``skull`` if omitted.
    skull : Surface, optional
        Bone surface for the origin snap when fibres are generated.
    tangential : bool
        Project the pull onto the skin's tangent planes (the muscle slides
        under the skin; the normal part would only press the skin onto the bone).
    activation : float
        Contraction level; forces scale linearly with it.
    return_weights : bool
        Also return the activation area: sum over fibres of Theta1 Theta2,
        scaled to a maximum of 1, (N,).

    Returns
    -------
    forces : (N, 3) ndarray
        N. Each fibre's nodal forces have magnitudes summing to
        ``activation * muscle.force / fibres`` (sphincter: the muscle's to
        ``activation * muscle.force``); where fibres overlap they add as vectors.

    Raises
    ------
    GeometryError
        No surface node lies in the muscle's activation area (its insertion
        is not on this face).
    """
    if not np.isfinite(activation):
        raise InputError(f"activation of {muscle.name} must be finite, got {activation!r}")
    pts, nrm, area = surface.points, surface.normals, surface.areas
    forces = np.zeros_like(pts)
    if muscle.type == "linear":
        fib = fibres if fibres is not None else make_fibres(muscle, surface, skull)
        # only nodes within reach of some fibre can have weight: a bounding sphere
        ends = np.concatenate([fib.origins, fib.insertions])
        centre = ends.mean(axis=0)
        tail = muscle.tail if muscle.tail is not None else 0.5 * muscle.width
        reach = np.linalg.norm(ends - centre, axis=1).max() + tail + fib.half_width \
            + muscle.depth
        near = np.flatnonzero(np.sum((pts - centre) ** 2, axis=1) <= reach * reach)
        w = fibre_weights(fib, muscle, pts[near], nrm[near]) * area[near][None]  # (F, P)
        total = w.sum(axis=1)
        if not np.any(total > 0):
            raise GeometryError(f"muscle {muscle.name}: no skin node lies in its activation "
                                f"area (is its insertion on the face?)")
        share = muscle.force / fib.n
        # only the (fibre, node) pairs with weight: their pull directions, all fibres at once
        j, i = np.nonzero(w > 0)
        u = _unit(fib.origins[j] - pts[near[i]])
        if tangential:
            u = _tangential(u, nrm[near[i]])
        coef = share * w[j, i] / total[j]
        for k in range(3):
            forces[:, k] = np.bincount(near[i], coef * u[:, k], minlength=len(pts))
        weights = np.zeros(len(pts))
        weights[near] = w.sum(axis=0) / np.maximum(area[near], 1e-300)
    else:
        wr, u = sphincter_weights(muscle, pts, nrm)
        w = wr * area
        if not np.any(w > 0):
            raise GeometryError(f"sphincter {muscle.name}: no skin node lies in its ellipse "
                                f"(is its centre on the face?)")
        if tangential:
            u = _tangential(u, nrm)
        forces = (muscle.force * w / w.sum())[:, None] * u
        weights = wr
    forces *= activation
    if return_weights:
        peak = weights.max()
        return forces, (weights / peak if peak > 0 else weights)
    return forces


def muscle_point_loads(muscle: Muscle, surface: Surface, **kw):
    """A muscle's forces as FEM point loads: (u, v) of the loaded nodes and their forces.

    Parameters
    ----------
    muscle, surface, **kw
        As :func:`muscle_forces`; ``surface`` needs ``uv``.

    Returns
    -------
    points_uv : (P, 2) ndarray
        mm, the nodes with a non-zero force.
    forces : (P, 3) ndarray
        N; ``pipeline.fem.point_load_vector(basis, points_uv, forces)`` is the load vector.
    """
    if surface.uv is None:
        raise InputError("muscle_point_loads: the surface has no (u, v)")
    f = muscle_forces(muscle, surface, **kw)
    nz = np.flatnonzero(np.any(f != 0, axis=1))
    return surface.uv[nz], f[nz]


def activation_area(muscle: Muscle, surface: Surface, **kw) -> np.ndarray:
    """The activation area (N,) in [0, 1] of a muscle (sum of its fibres' weights)."""
    return muscle_forces(muscle, surface, return_weights=True, **kw)[1]


def muscle_set_forces(muscles, activations: dict[str, float], surface: Surface, *,
                      fibres: dict | None = None, skull=None, tangential: bool = True):
    """Sum of nodal forces of several muscles at given activations, (N, 3) N."""
    out = np.zeros_like(surface.points)
    for name, act in activations.items():
        if name not in muscles:
            raise InputError(f"unknown muscle {name!r}")
        if act == 0:
            continue
        fib = None if fibres is None else fibres.get(name)
        out += muscle_forces(muscles[name], surface, fibres=fib, skull=skull,
                             tangential=tangential, activation=float(act))
    return out


@dataclass(frozen=True)
class MuscleField:
    """One muscle's fibres, nodal forces at full contraction and activation area.

    Attributes
    ----------
    fibres : Fibres or None
        None for a sphincter.
    forces : (N, 3) ndarray
        :func:`muscle_forces` at ``activation=1``, N.
    area : (N,) ndarray
        :func:`activation_area`, in [0, 1].
    """

    fibres: Fibres | None
    forces: np.ndarray
    area: np.ndarray


def muscle_fields(muscles: dict, surface: Surface, *, skull=None,
                  fibres: dict | None = None, tangential: bool = True) -> dict[str, MuscleField]:
    """Fibres, forces and activation areas of every muscle, computed once.

    What both the AU library (forces) and the preview (forces, areas, fibre
    lines) need; forces scale linearly with the contraction.

    Parameters
    ----------
    muscles : dict name -> Muscle
    surface : Surface
    skull : BoneSurfaces, optional
        Origins of generated fibres are snapped to the muscle's bone
        (``skull.get(muscle.bone, name)``).
    fibres : dict name -> Fibres, optional
        Precomputed fibres.
    tangential : bool
        As :func:`muscle_forces`.

    Returns
    -------
    dict name -> MuscleField
    """
    given = fibres or {}
    todo = {n: m for n, m in muscles.items() if m.type == "linear" and given.get(n) is None}
    made = make_fibres_many(todo, surface, {n: None if skull is None else skull.get(m.bone, n)
                                            for n, m in todo.items()})
    out = {}
    for name, m in muscles.items():
        fib = given.get(name) if given.get(name) is not None else made.get(name)
        f, w = muscle_forces(m, surface, fibres=fib, tangential=tangential,
                             return_weights=True)
        out[name] = MuscleField(fib, f, w)
    return out
