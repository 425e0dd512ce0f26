"""Applying a surgery plan: moved segments, moved spring anchors, the FEM, the post-op face.

Seed paper sec. 6: the jaw (or any bone segment) is moved by manipulating
the skull geometry; the springs tying the face to the moved bone pull the
face along. With the FEM energy of :mod:`pipeline.fem`

    E(a) = 1/2 a^T K a - a^T P^T diag(k) d,

each spring s on a segment moved by the rigid motion T contributes the
target displacement d_s. Two spring models are available
(``spring_target``):

- ``"node"`` (default): the tissue column rides with its bone, so the rest
  vector of the spring rotates with it and the node's unloaded position is
  T(p_s): d_s = T(p_s) - p_s at the spring's skin end p_s. A segment moved
  with infinitely stiff springs carries its skin rigidly.
- ``"anchor"``: the spring's rest vector stays fixed in space and only its
  bone end moves: d_s = T(q_s) - q_s at the anchor q_s (the literal "far end
  moves by d_s"). For pure translations both are the same.

Rigid motion of the whole head: the membrane and plate energies of the seed
paper penalise displacement gradients, not strain, so they are not
invariant under rotation. The motion of the *reference segment* (the
cranium, ``"skull"``) T_ref is therefore applied exactly, and the FEM
solves for the motion relative to it (d_s from T_ref^-1 o T_seg; the rigid
boundary region is held fixed to the cranium):

    x_post = T_ref(x0 + a).

So zero movement gives zero displacement, and moving every segment by the
same rigid motion moves the face rigidly (to round-off), with or without
boundary conditions.

Collisions: after the move, probe points 1 mm inside every moved segment
(vertices pushed in along the inward normal) are mapped into the rest
frame of every other segment, and tested for lying inside that segment's
bone (nearest-vertex normal test, confirmed by a rise of one in the
winding number of the bone surface between before and after the move:
where the bones touch, the other bone's part of their common surface is
open and its winding number fractional) and region (its cuts). Probes that were within 3 mm
of the other segment before the move (the faces of a cut, teeth in
occlusion, a condyle in its fossa at the mesh resolution) are not tested,
so contacts that exist before surgery raise nothing, and overlaps of moves
shorter than about 3 mm and overlaps shallower than 1 mm (the mesh
resolution) go unreported. A segment intersecting another
gives a recorded warning or, with ``on_collision="error"``, an InputError.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .. import geometry
from ..errors import GeometryError, InputError
from ..geometry import RigidTransform
from ..model import FaceSolver, JawHinge, SoftTissue, Surface
from ._plan import LIMITS, RealisedPlan, SurgeryPlan, hinge_transform, realise_plan
from ._segments import BASE_SEGMENTS, SkullSegments

__all__ = ["SurgeryResult", "simulate_surgery",
           "spring_displacements", "jaw_rotation_anchor_displacements", "segment_collisions",
           "move_muscles", "RATIO_PAIRS"]

#: Soft-tissue / bony landmark pairs of the movement-ratio table.
RATIO_PAIRS = (("pogonion", "bony_pogonion"), ("labrale_inferius", "lower_incisor"),
               ("subnasale", "a_point"), ("labrale_superius", "upper_incisor"))
#: Below this bony movement (mm) along an axis a ratio is undefined.
MIN_BONE_MOVE_MM = 0.1


def _outward(points, triangles, centre) -> np.ndarray:
    """Vertex normals (zero where unused or degenerate) flipped as a whole so that most point
    away from ``centre``."""
    n = geometry.vertex_normals(points, triangles, degenerate="zero")
    if np.sum(np.einsum("ij,ij->i", n, np.asarray(points) - centre)) < 0:
        n = -n
    return n


def spring_displacements(tissue: SoftTissue, spring_segment: np.ndarray,
                         transforms: list[RigidTransform], *, target: str = "node",
                         reference: RigidTransform | None = None) -> np.ndarray:
    """(S, 3) target displacements d_s of the springs, mm (module docstring).

    Parameters
    ----------
    tissue : pipeline.model.SoftTissue
    spring_segment : (S,) array of int
        Segment id of each spring's anchor (index into ``transforms``).
    transforms : list of RigidTransform
        Motion of every segment.
    target : {"node", "anchor"}
    reference : RigidTransform, optional
        Motion of the reference frame; d_s is taken for T_ref^-1 o T_seg.
    """
    if target not in ("node", "anchor"):
        raise InputError(f"target must be 'node' or 'anchor', got {target!r}")
    seg = np.asarray(spring_segment).astype(np.int64)
    pts = tissue.point if target == "node" else tissue.anchor
    inv = None if reference is None else reference.inverse()
    d = np.zeros_like(pts)
    for sid in np.unique(seg):
        tr = transforms[int(sid)]
        if inv is not None:
            tr = inv.compose(tr)
        if tr.is_identity():
            continue
        m = seg == sid
        d[m] = tr.displacement(pts[m])
    return d


def jaw_rotation_anchor_displacements(anchors, segment_ids, axis_point_a, axis_point_b,
                                      angle_deg: float, *, jaw_segments=(1,)) -> np.ndarray:
    """Displacements (S, 3) of spring ends on the jaw rotated about the condylar axis.

    Parameters
    ----------
    anchors : (S, 3) array_like
        Spring points that ride on the bone, LPS mm: the anchors (the FEM's
        "far end", ``spring_target="anchor"``) or the skin ends p_s for the
        carried-tissue model (``"node"``, the default of the surgery stage).
    segment_ids : (S,) array_like of int
        Segment of each spring's anchor.
    axis_point_a, axis_point_b : (3,) array_like
        Two points of the hinge axis; the right-hand rule about a -> b. With
        a = right condyle, b = left condyle a positive angle opens the mouth.
    angle_deg : float
        Rotation angle, degrees.
    jaw_segments : iterable of int
        Segment ids that rotate (default (1,), the mandible); the rest get 0.

    Returns
    -------
    (S, 3) ndarray
        T(x) - x on the jaw, 0 elsewhere (mm).

    Notes
    -----
    The rotation is nonlinear in the angle; the AU library superposes fields
    linearly (seed eq. 20-23), so the field of a unit activation of an AU with
    jaw opening theta is the solve with these displacements at the nominal
    angle theta, and an activation w scales it to w times that (exact to first
    order in the angle; at 15 degrees the chord of the exact rotation differs
    from the scaled one by 1 - sin(w theta)/(w sin theta) relative).
    """
    a = np.asarray(anchors, float)
    if a.ndim != 2 or a.shape[1] != 3:
        raise InputError(f"anchors must have shape (S, 3), got {a.shape}")
    seg = np.asarray(segment_ids).reshape(-1)
    if seg.shape != (len(a),):
        raise InputError(f"segment_ids must have shape ({len(a)},), got {np.shape(segment_ids)}")
    hinge = JawHinge(right=np.asarray(axis_point_a, float), left=np.asarray(axis_point_b, float))
    return hinge.displacements(a, angle_deg, np.isin(seg, np.asarray(list(jaw_segments))))


def segment_collisions(skull: SkullSegments, transforms: list[RigidTransform], *,
                       probe_depth_mm: float = 1.0, tolerance_mm: float = 1.0,
                       max_probes: int = 8000, max_exact: int = 64, contact_mm: float = 3.0,
                       seed: int = 0, bound_by_move: bool = True) -> list[dict]:
    """Pairs of segments that intersect after their moves (module docstring for the test).

    The closest-point search, the costly part, runs only for probes in the other
    segment's region and, when the two are different bones (closed surfaces), only for
    probes that can be inside it: one that starts ``contact_mm`` or more outside and
    moves by |d| is at most |d| - ``contact_mm`` deep (``bound_by_move``). With every
    candidate confirmed (``max_exact`` large) the result is the full search's exactly;
    with ``max_exact`` exact checks per pair it is at least as good: the full search
    (False) can spend them on probes that cannot be inside and miss a pair.

    Returns
    -------
    list of dict
        ``segment``, ``other``, ``points`` (probes found inside; at most
        ``max_exact`` candidates, the deepest, get the exact winding-number
        test), ``depth_mm`` (largest depth below the other's surface), for
        every pair with a probe more than ``tolerance_mm`` inside the other
        segment. Probes within ``contact_mm`` of the other segment before the
        move are not tested, so overlaps from moves shorter than about
        ``contact_mm`` go unreported. At most ``max_probes`` probes per
        segment (a seeded random sample).
    """
    p = skull.points
    seg = skull.vertex_segment
    tris = skull.triangles
    normals = np.zeros_like(p)
    face_n = np.zeros((len(tris), 3))
    for b in np.unique(skull.base):
        sel = skull.base[tris[:, 0]] == b
        if sel.any():
            nb = geometry.vertex_normals(p, tris[sel], degenerate="zero")
            vm = skull.base == b
            flip = np.sum(np.einsum("ij,ij->i", nb[vm], p[vm] - p[vm].mean(0))) < 0
            normals[vm] = -nb[vm] if flip else nb[vm]
            fn = geometry.triangle_cross(p, tris[sel])
            fn /= np.maximum(np.linalg.norm(fn, axis=1, keepdims=True), 1e-30)
            face_n[sel] = -fn if flip else fn
    rng = np.random.default_rng(seed)
    present = [i for i in range(len(skull.names)) if (seg == i).any()]
    seg_tris = {i: np.flatnonzero(skull.triangle_segment == i) for i in present}
    base_tris = {int(b): tris[skull.base[tris[:, 0]] == b] for b in np.unique(skull.base)}
    idx_of = {i: np.flatnonzero(seg == i) for i in present}
    # longest centroid-to-vertex distance of a segment's triangles bounds |centroid - surface|
    edge = {i: float(np.linalg.norm(p[tris[seg_tris[i]]] - p[tris[seg_tris[i]]].mean(
        1, keepdims=True), axis=2).max()) if len(seg_tris[i]) else 0.0 for i in present}
    out = []

    from scipy.spatial import cKDTree

    cent_tree = {i: cKDTree(p[tris[seg_tris[i]]].mean(1)) for i in present if len(seg_tris[i])}
    locator: dict[int, geometry.TriangleLocator] = {}  # built when first asked

    def surface(z, j):
        """Closest point on segment j's triangles: distance and signed offset (- inside)."""
        if j not in locator:
            locator[j] = geometry.TriangleLocator(p, tris[seg_tris[j]])
        q, t, _, dist = locator[j].closest(z)
        return dist, np.einsum("ij,ij->i", z - q, face_n[seg_tris[j]][t])

    def inside(z, j, z_before, reach=None):
        # cheap test (closest triangle seen from its inner side), confirmed by the
        # winding number of the base bone's surface (edges and creases fool the cheap
        # test): it must have risen by one from before the move. A skull and mandible
        # that touch (teeth in occlusion) form one surface, so the other bone's part of it
        # has a hole there and its winding number is fractional (~0.5 at the joint) on
        # both sides; across a sheet of the surface it still jumps by exactly one. (Not
        # for segments of one bone: their probes start inside the same closed surface.)
        # the closest-point search only where the point lies in j's region (the cheap
        # test needs both; a far point's search is the costly one: its ball holds all of j)
        keep = skull.segment_of(z, np.full(len(z), skull.base[idx_of[j][0]])) == j
        if reach is not None:
            # a probe that started outside another bone's closed surface, at least
            # contact_mm from it, and moved |d| can be at most |d| - contact_mm deep in it
            # (its straight path crosses the surface): farther from it, it is not inside
            keep &= cent_tree[j].query(z)[0] - edge[j] <= reach + 1e-9
        region = np.flatnonzero(keep)
        dist, s = np.full(len(z), np.inf), np.full(len(z), np.inf)
        if len(region):
            dist[region], s[region] = surface(z[region], j)
        cand = s < -tolerance_mm
        ci = np.flatnonzero(cand)
        if len(ci) > max_exact:
            # the exact test costs (points x triangles): confirm the deepest candidates
            keep = ci[np.argsort(s[ci])[:max_exact]]
            cand[np.setdiff1d(ci, keep)] = False
            ci = keep
        if len(ci):
            bt = base_tris[int(skull.base[idx_of[j][0]])]
            w = geometry.winding_number(p, bt, z[ci])
            if z_before is not None:
                w = w - geometry.winding_number(p, bt, z_before[ci])
            cand[ci[np.abs(w) < 0.5]] = False
        return cand, dist

    for i in present:
        vi = idx_of[i]
        if len(vi) > max_probes:
            vi = np.sort(rng.choice(vi, max_probes, replace=False))
        ok = np.linalg.norm(normals[vi], axis=1) > 0
        probes = p[vi[ok]] - probe_depth_mm * normals[vi[ok]]
        for j in present:
            if j == i or len(seg_tris[j]) == 0:
                continue
            rel = transforms[j].inverse().compose(transforms[i])
            if rel.is_identity(tol=1e-9):
                continue
            # probes near the other segment before the move (the faces of a cut, teeth
            # in occlusion, a condyle in its fossa at the mesh resolution) do not count
            dv, _ = cent_tree[j].query(probes)
            far = dv > contact_mm + edge[j]  # surely farther than contact_mm from the surface
            close = np.flatnonzero(~far)
            if len(close):
                far[close] = surface(probes[close], j)[0] > contact_mm
            bi, bj = int(skull.base[idx_of[i][0]]), int(skull.base[idx_of[j][0]])
            if bi == bj:
                # a probe pushed across a cut into the other segment's region, next to
                # the cut triangles (left out of both segments' surfaces)
                far &= skull.segment_of(probes, np.full(len(probes), bj)) != j
            if not far.any():
                continue
            moved = rel.apply(probes[far])
            reach = (np.linalg.norm(moved - probes[far], axis=1) - contact_mm
                     if bi != bj and bound_by_move else None)
            after, depth = inside(moved, j, probes[far] if bi != bj else None, reach)
            if after.any():
                out.append({"segment": skull.names[i], "other": skull.names[j],
                            "points": int(after.sum()), "depth_mm": float(depth[after].max())})
    return out


def move_muscles(muscles: Mapping[str, Any], skull: SkullSegments,
                 transforms: list[RigidTransform], face_points, face_displacement
                 ) -> tuple[dict[str, Any], list[dict]]:
    """Muscles after surgery: origins ride with their bone segment, skin points with the skin.

    Parameters
    ----------
    muscles : mapping name -> pipeline.muscles.Muscle
        ``origin`` on bone ``bone`` ("skull"/"mandible"), ``insertion`` and a
        sphincter's ``centre`` on or near the skin.
    skull : SkullSegments
    transforms : list of RigidTransform
        Per segment id.
    face_points, face_displacement : (N, 3) array_like
        Pre-op face vertices and their surgical displacement; a skin point
        moves with its nearest face vertex.

    Returns
    -------
    moved : dict name -> Muscle
        New objects (``dataclasses.replace``); inputs untouched.
    table : list of dict
        name, origin segment, origin and insertion displacement (mm).
    """
    from scipy.spatial import cKDTree

    fp = np.asarray(face_points, float)
    fd = np.asarray(face_displacement, float)
    tree = cKDTree(fp)
    base_id = {v: k for k, v in BASE_SEGMENTS.items()}
    moved, table = {}, []

    def skin_move(q):
        _, k = tree.query(np.asarray(q, float).reshape(1, 3))
        return np.asarray(q, float) + fd[int(k[0])]

    for name, m in muscles.items():
        changes: dict[str, Any] = {}
        row: dict[str, Any] = {"muscle": name, "origin_segment": None,
                               "origin_displacement_mm": 0.0, "insertion_displacement_mm": 0.0}
        origin = getattr(m, "origin", None)
        if origin is not None:
            bone = getattr(m, "bone", "skull")
            if bone not in base_id:
                raise InputError(f"muscle {name}: bone {bone!r} is not among "
                                 f"{list(base_id)}")
            sid = int(skull.segment_of(np.asarray(origin, float).reshape(1, 3),
                                       [base_id[bone]])[0])
            new_o = transforms[sid].apply(np.asarray(origin, float))
            changes["origin"] = new_o
            row["origin_segment"] = skull.names[sid]
            row["origin_displacement_mm"] = float(np.linalg.norm(new_o - origin))
        for key in ("insertion", "centre"):
            q = getattr(m, key, None)
            if q is not None:
                changes[key] = skin_move(q)
                if key == "insertion":
                    row["insertion_displacement_mm"] = float(np.linalg.norm(changes[key] - q))
        moved[name] = dataclasses.replace(m, **changes) if changes else m
        table.append(row)
    return moved, table


@dataclass
class SurgeryResult:
    """Everything a surgery simulation produces (arrays in LPS mm).

    Attributes
    ----------
    realised : RealisedPlan
    face_pre, face_post : (N, 3) ndarray
    displacement : (N, 3) ndarray
        face_post - face_pre.
    normal_displacement : (N,) ndarray
        displacement . outward pre-op normal (+ = outwards), mm.
    normals : (N, 3) ndarray
    skull_pre, skull_post : (P, 3) ndarray
    skull_triangles_post : (T', 3) ndarray
        Skull triangles without the cut triangles.
    spring_segment : (S,) ndarray of int
    spring_target_displacement : (S, 3) ndarray
        d_s (relative to the reference frame), mm.
    spring_load : (N, 3) ndarray
        Sum over a node's springs of k_s d_s, N (the force vectors of the
        moved bone on the face before it follows; seed fig. 11 left).
    coeffs : (ndof, 3) ndarray
        FEM DOF vectors of the relative displacement a.
    landmarks : list of dict
        One row per soft and bony landmark (pre, post, displacement).
    ratios : list of dict
        Soft-tissue / bone movement ratios (:data:`RATIO_PAIRS`).
    collisions : list of dict
    warnings : list of str
    muscles_post : dict or None
    muscle_table : list of dict
    """

    realised: RealisedPlan
    face_pre: np.ndarray
    face_post: np.ndarray
    displacement: np.ndarray
    normal_displacement: np.ndarray
    normals: np.ndarray
    skull_pre: np.ndarray
    skull_post: np.ndarray
    skull_triangles_post: np.ndarray
    spring_segment: np.ndarray
    spring_target_displacement: np.ndarray
    spring_load: np.ndarray
    coeffs: np.ndarray
    landmarks: list[dict]
    ratios: list[dict]
    collisions: list[dict]
    warnings: list[str]
    muscles_post: dict | None = None
    muscle_table: list[dict] = field(default_factory=list)
    solver: FaceSolver | None = None
    reference_segment: str = "skull"
    face_triangles: np.ndarray | None = None
    cephalometry: list[dict] = field(default_factory=list)
    solved_by: str = "factorisation"

    @property
    def skull(self) -> SkullSegments:
        return self.realised.skull

    def summary(self) -> dict:
        tot = np.linalg.norm(self.displacement, axis=1)
        return {"plan": self.realised.plan.name, "segments": self.skull.counts(),
                "moves": self.realised.moves, "warnings": list(self.warnings),
                "collisions": self.collisions,
                "max_face_displacement_mm": float(tot.max()) if len(tot) else 0.0,
                "normal_displacement_range_mm": [float(self.normal_displacement.min()),
                                                 float(self.normal_displacement.max())]
                if len(tot) else [0.0, 0.0],
                "reference_segment": self.reference_segment,
                "spring_target": self.realised.plan.spring_target,
                "solved_by": self.solved_by,
                "cuts": [c.to_json() for c in self.skull.cuts], "cut_info": self.skull.info,
                "reference_points": {k: np.asarray(v).tolist()
                                     for k, v in self.realised.refs.items()}}


def _profile_rows(face: Surface, x0, x_post, rows, frame, warnings) -> list[dict]:
    """Rows of the soft-tissue profile points (:func:`pipeline.cephalometry.
    soft_profile_points`), measured on the pre- and the post-operative face (kind
    ``soft_profile``: re-measured on each, as on two photographs, not followed)."""
    from ..cephalometry import soft_profile_points

    if frame is None:
        return []
    soft = [r for r in rows if r["kind"] == "soft"]
    pre, miss = soft_profile_points(x0, face.triangles, frame,
                                    {r["landmark"]: r["pre_mm"] for r in soft})
    post, _ = soft_profile_points(x_post, face.triangles, frame,
                                  {r["landmark"]: r["post_mm"] for r in soft})
    out = []
    for n, p in pre.items():
        if n not in post:
            continue
        q = post[n]
        out.append({"landmark": n, "kind": "soft_profile", "segment": None,
                    "pre_mm": p.tolist(), "post_mm": q.tolist(),
                    "displacement_mm": (q - p).tolist(), "total_mm": float(np.linalg.norm(q - p)),
                    "distance_to_face_mm": 0.0})
    warnings.extend(f"note: soft-tissue point {n!r} not found: {why}" for n, why in miss.items())
    return out


def cephalometry_rows(by_name: Mapping[str, dict], frame) -> list[dict]:
    """Cephalometric measures before and after (:func:`pipeline.cephalometry.measures_table`
    rows) from the landmark table's pre- and post-operative points, in the pre-operative
    head frame (the post-operative head superimposed on the unmoved skull)."""
    from ..cephalometry import cephalometric_measures, measures_table

    if frame is None:
        return []
    kw = {"lateral": frame.lateral, "anterior": frame.anterior, "superior": frame.superior}
    pre = {n: r["pre_mm"] for n, r in by_name.items()}
    post = {n: r["post_mm"] for n, r in by_name.items()}
    return measures_table(cephalometric_measures(pre, **kw), cephalometric_measures(post, **kw))


def _ratio_rows(rows_by_name: Mapping[str, dict]) -> tuple[list[dict], list[str]]:
    out, notes = [], []
    for soft, bone in RATIO_PAIRS:
        rs, rb = rows_by_name.get(soft), rows_by_name.get(bone)
        if rs is None or rb is None:
            missing = soft if rs is None else bone
            notes.append(f"ratio {soft}/{bone}: landmark {missing!r} not available")
            continue
        ds, db = np.asarray(rs["displacement_mm"]), np.asarray(rb["displacement_mm"])
        row: dict[str, Any] = {"soft": soft, "bone": bone, "bone_segment": rb["segment"]}
        # anterior = -y, superior = +z (LPS)
        for key, comp, sign in (("sagittal", 1, -1.0), ("vertical", 2, 1.0)):
            s, b = sign * ds[comp], sign * db[comp]
            row[f"soft_{key}_mm"] = float(s)
            row[f"bone_{key}_mm"] = float(b)
            row[f"ratio_{key}"] = float(s / b) if abs(b) >= MIN_BONE_MOVE_MM else None
        ns, nb = float(np.linalg.norm(ds)), float(np.linalg.norm(db))
        row["ratio_total"] = ns / nb if nb >= MIN_BONE_MOVE_MM else None
        out.append(row)
    return out, notes


def landmark_uv(face: Surface) -> tuple[list[str], np.ndarray, np.ndarray, np.ndarray]:
    """The face's soft-tissue landmarks on its surface, where the FEM field is evaluated.

    Returns
    -------
    names : list of str
    points : (Q, 3) ndarray
        The landmarks, LPS mm.
    uv : (Q, 2) ndarray
        (u, v) of their closest points on the face, mm.
    distance : (Q,) ndarray
        Their distance from the face, mm.
    """
    names = list(face.landmarks)
    if not names:
        return [], np.zeros((0, 3)), np.zeros((0, 2)), np.zeros(0)
    q = np.array([face.landmarks[n] for n in names])
    _, tri, bary, dist = geometry.TriangleLocator(face.points, face.triangles).closest(q)
    uv = np.einsum("qk,qkj->qj", bary, face.uv[face.triangles[tri]])
    return names, q, uv, dist


def simulate_surgery(face: Surface, skull_points, skull_triangles, skull_segment,
                     tissue: SoftTissue, plan: SurgeryPlan | RealisedPlan, *,
                     condylar_axis: Mapping[str, Any] | None = None,
                     muscles: Mapping[str, Any] | None = None,
                     solver: FaceSolver | None = None, use_boundary: bool = True,
                     reference_segment: str = "skull", check_collisions: bool = True,
                     basis=None) -> SurgeryResult:
    """Run a surgery plan on a face model (module docstring for the method).

    Parameters
    ----------
    face : pipeline.model.Surface
        The face, with (u, v) and landmarks.
    skull_points : (P, 3) array_like
    skull_triangles : (T, 3) array_like of int
    skull_segment : (P,) array_like of int or None
        Base segment (0 skull, 1 mandible).
    tissue : pipeline.model.SoftTissue
    plan : SurgeryPlan or RealisedPlan
    condylar_axis : mapping with "left", "right", optional
        Hinge axis (presets and hinge moves need it).
    muscles : mapping name -> Muscle, optional
        Moved with their segments (:func:`move_muscles`).
    solver : FaceSolver, optional
        Reuse a factorisation (same face and tissue).
    use_boundary : bool
        Clamp ``tissue.boundary``.
    reference_segment : str
        Segment whose motion is applied exactly (the cranium).
    check_collisions : bool
    basis : pipeline.surgery.SurgeryBasis, optional
        Built on this face, skull and tissue (:mod:`._basis`): a plan whose segments are
        unions of its regions is composed from it exactly, without a factorisation
        (``solved_by = "surgery basis"``); with ``solver`` given, or boundary conditions
        off, or another spring model, it is not used.

    Returns
    -------
    SurgeryResult

    Raises
    ------
    InputError
        Invalid plan for this head (see :func:`realise_plan`); a collision
        with ``on_collision = "error"``.
    """
    if basis is not None and (solver is not None or not use_boundary):
        basis = None
    realised = plan if isinstance(plan, RealisedPlan) else realise_plan(
        plan, skull_points, skull_triangles, skull_segment, condylar_axis=condylar_axis,
        soft_landmarks=face.landmarks, hard_landmarks=None if basis is None else basis.hard())
    skull = realised.skull
    warnings = list(realised.warnings)
    transforms = realised.segment_transforms()
    ref_id = skull.id_of(reference_segment, what="reference segment")
    t_ref = transforms[ref_id]

    collisions = segment_collisions(skull, transforms) if check_collisions else []
    for c in collisions:
        msg = (f"segment {c['segment']!r} intersects segment {c['other']!r} after the move "
               f"({c['points']} probe points inside, up to {c['depth_mm']:.1f} mm)")
        if realised.plan.on_collision == "error":
            raise InputError(f"{realised.plan.source}: {msg}")
        warnings.append(msg)

    spring_seg = skull.segment_of(tissue.anchor, tissue.segment) if len(tissue.k) else \
        np.zeros(0, np.int64)
    d = spring_displacements(tissue, spring_seg, transforms,
                             target=realised.plan.spring_target, reference=t_ref)
    grouping = None
    if basis is not None and realised.plan.spring_target == basis.spring_target:
        grouping = basis.grouping(spring_seg)
    if grouping is not None:
        coeffs = basis.compose(grouping, transforms, t_ref)
        a = coeffs[:face.n_points]
    else:
        if solver is None:
            solver = FaceSolver(face, tissue, use_boundary=use_boundary)
        coeffs = solver.solve(d)
        a = solver.vertex_values(coeffs)
    x0 = face.points
    x_post = t_ref.apply(x0 + a)
    disp = x_post - x0
    if not np.all(np.isfinite(disp)):
        raise GeometryError("the post-operative face has non-finite points (solver failure)")
    normals = _outward(x0, face.triangles, skull.points.mean(0))
    normal_disp = np.einsum("ij,ij->i", disp, normals)

    load = np.zeros_like(x0)
    if tissue.node is not None and len(tissue.k):
        np.add.at(load, tissue.node, tissue.k[:, None] * d)

    skull_post = skull.points.copy()
    for sid, tr in enumerate(transforms):
        m = skull.vertex_segment == sid
        if m.any() and not tr.is_identity():
            skull_post[m] = tr.apply(skull.points[m])
    tri_post = skull.triangles[skull.triangle_segment >= 0]

    # landmark table: soft landmarks follow the C1 FEM field at their (u, v)
    rows = []
    names, q, uv, dist = landmark_uv(face)
    if names:
        if grouping is not None and tuple(names) == basis.landmark_names:
            a_l = basis.landmarks(grouping, transforms, t_ref)
        else:
            if solver is None:
                solver = FaceSolver(face, tissue, use_boundary=use_boundary)
            a_l = np.asarray(solver.evaluate(coeffs, uv)).reshape(-1, 3)
        post = t_ref.apply(q + a_l)
        for i, n in enumerate(names):
            rows.append({"landmark": n, "kind": "soft", "segment": None,
                         "pre_mm": q[i].tolist(), "post_mm": post[i].tolist(),
                         "displacement_mm": (post[i] - q[i]).tolist(),
                         "total_mm": float(np.linalg.norm(post[i] - q[i])),
                         "distance_to_face_mm": float(dist[i])})
    from ._segments import BONY_LANDMARKS

    for n in BONY_LANDMARKS:
        if n not in realised.refs:
            continue
        pt = np.asarray(realised.refs[n], float)
        # condylion is the top of the condyle's surface, nearer the fossa's vertices than
        # the condyle's own at a coarse mesh: it belongs to the mandible when there is one
        base = [1] if n.startswith("condylion") and (skull.base == 1).any() else None
        sid = int(skull.segment_of(pt[None], base)[0])
        post = transforms[sid].apply(pt)
        rows.append({"landmark": n, "kind": "bone", "segment": skull.names[sid],
                     "pre_mm": pt.tolist(), "post_mm": post.tolist(),
                     "displacement_mm": (post - pt).tolist(),
                     "total_mm": float(np.linalg.norm(post - pt)), "distance_to_face_mm": None})
    rows += _profile_rows(face, x0, x_post, rows, realised.frame, warnings)
    by_name = {r["landmark"]: r for r in rows}
    ratios, notes = _ratio_rows(by_name)
    ceph = cephalometry_rows(by_name, realised.frame)
    warnings += [f"note: {n}" for n in notes]

    muscles_post, mtable = None, []
    if muscles is not None:
        muscles_post, mtable = move_muscles(muscles, skull, transforms, x0, disp)
    return SurgeryResult(realised=realised, face_pre=x0, face_post=x_post, displacement=disp,
                         normal_displacement=normal_disp, normals=normals,
                         skull_pre=skull.points, skull_post=skull_post,
                         skull_triangles_post=tri_post, spring_segment=spring_seg,
                         spring_target_displacement=d, spring_load=load, coeffs=coeffs,
                         landmarks=rows, ratios=ratios, collisions=collisions,
                         warnings=warnings, muscles_post=muscles_post, muscle_table=mtable,
                         solver=solver, reference_segment=reference_segment,
                         face_triangles=face.triangles, cephalometry=ceph,
                         solved_by="factorisation" if grouping is None else "surgery basis")


def jaw_rotation(face: Surface, skull_points, skull_triangles, skull_segment,
                 tissue: SoftTissue, condylar_axis: Mapping[str, Any], angle_deg: float,
                 **kwargs) -> SurgeryResult:
    """The seed paper's jaw rotation (sec. 6, figs. 10-11): the mandible about the condyles.

    A plan with the single move ``hinge_deg = angle_deg`` on the segment
    "mandible"; keywords go to :func:`simulate_surgery`.
    """
    from ._plan import parse_plan

    plan = parse_plan({"name": f"jaw_rotation_{angle_deg:g}deg",
                       "move": [{"segment": "mandible", "hinge_deg": float(angle_deg)}]},
                      source="jaw rotation")
    return simulate_surgery(face, skull_points, skull_triangles, skull_segment, tissue, plan,
                            condylar_axis=condylar_axis, **kwargs)


__all__ += ["jaw_rotation", "hinge_transform", "LIMITS"]


def expression_displacement(solver: FaceSolver, face_points, muscles: Mapping[str, Any],
                            activations: Mapping[str, float]) -> np.ndarray:
    """(N, 3) face displacement of a muscle activation, mm, on a given face geometry.

    The stiffness (the solver's factorisation) is the same before and after
    surgery: the springs keep their stiffness and (u, v) attachment; what
    changes is where the skin and the muscle ends are, hence the forces
    (seed eq. 9-10, :func:`pipeline.muscles.muscle_forces`). Pass the pre-op
    face and muscles, or ``result.face_post`` and ``result.muscles_post``.

    Parameters
    ----------
    solver : FaceSolver
    face_points : (N, 3) array_like
        Face vertices (mm) in the mesh order of the solver.
    muscles : mapping name -> Muscle
    activations : mapping muscle name -> contraction (0..1)
    """
    from ..muscles import muscle_forces

    pts = np.asarray(face_points, float)
    if pts.shape != solver.face.points.shape:
        raise InputError(f"face_points must have shape {solver.face.points.shape}, got "
                         f"{pts.shape}")
    surf = Surface(pts, solver.face.triangles, solver.face.uv)
    f = np.zeros_like(pts)
    for name, w in activations.items():
        if name not in muscles:
            from ..geometry import suggest

            raise InputError(f"unknown muscle {name!r}{suggest(name, list(muscles))}")
        f += float(w) * muscle_forces(muscles[name], surf)
    return solver.vertex_values(solver.solve_forces(f))


__all__ += ["expression_displacement"]
