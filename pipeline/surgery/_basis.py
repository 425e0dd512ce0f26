"""The surgery basis: the exact post-operative face of any rigid moves of the preset
osteotomies' segments, without assembling or factorising anything (issue #18).

Linearity. The surgery's FEM is linear in the springs' target displacements d_s
(:mod:`._simulate`), the stiffness is the same for x, y and z, and a segment moves
rigidly: relative to the cranium, T(x) = R x + t. A spring on it gets
d_s = T(p_s) - p_s = (R - I)(p_s - c) + (T(c) - c) for any point c. So for a *region*
r of the skull (the springs whose anchors are on it), four scalar solves

    phi_r = K^-1 S 1_r,      psi_{r,j} = K^-1 S (p - c_r)_j 1_r   (j = x, y, z)

(c_r the centroid of the region's spring points) give the FEM coefficients of any
rigid motion of r exactly, not linearised:

    a = sum_r  psi_r (R_r - I)^T + phi_r (T_r(c_r) - c_r)^T.

Regions: the springs grouped by the segment their bone falls into under each preset
osteotomy of :data:`REGION_PRESETS` alone (Le Fort I, genioplasty, BSSO): a spring's
segment under any mix of the presets, in any order, follows from which side of each
cut it is on. Named by the presets' segments (``maxilla``, ``mandible_body``,
``chin/mandible_body``, ``chin/ramus_l`` where a small mandible puts the chin cut
behind the BSSO plane, ...). A plan whose segments are unions of regions -- every
preset plan, any mix of the presets with any moves, hinge rotations and plain jaw
moves -- is composed from the basis: each region's springs must all fall into one of
the plan's segments (checked spring by spring, so the result is the full solve's to
round-off). Any other plan (its own cuts through a region, presets placed at given
bony landmarks, ``spring_target = "anchor"``, no boundary conditions) is solved in
full.

The basis also keeps the hard-tissue landmarks it detected (the presets' cuts are
placed by them), so a plan on a model with a basis does not detect them again.

Stored in ``MODEL/surgery_basis.npz`` (numpy's format, no pickles) by the AU-library
stage, which has the face's factorisation at hand, with a SHA-256 digest of what it
depends on (face mesh, (u, v), tissue maps and boundary, springs, skull and its
segments, landmarks, condylar axis): after a stage rewrites one of them, the basis
no longer matches and the surgery solves in full (and says so).
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import zipfile
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import InputError, ReadError
from ..geometry import RigidTransform
from ..model import FILES, FaceSolver, SoftTissue, Surface

__all__ = ["BASIS_FILE", "REGION_PRESETS", "SurgeryBasis", "basis_of_model", "rigid_weights",
           "build_surgery_basis", "load_surgery_basis", "model_basis_digest", "model_digest",
           "write_model_basis"]

#: The basis's file in a model folder.
BASIS_FILE = FILES["surgery_basis"]
#: The preset osteotomies whose segments are the basis's regions, in the order they cut.
REGION_PRESETS = ("lefort1", "genioplasty", "bsso")
#: Bumped when what the file holds or how it is computed changes.
VERSION = 1


def model_digest(face: Surface, tissue: SoftTissue, skull_points, skull_triangles,
                 skull_segment, condylar_axis: Mapping[str, Any] | None) -> str:
    """SHA-256 over every part of a model the basis depends on (module docstring)."""
    h = hashlib.sha256(f"facefem surgery basis {VERSION}".encode())

    def add(name: str, a: Any) -> None:
        arr = np.asarray(a)
        arr = np.ascontiguousarray(arr, dtype=np.float64 if arr.dtype.kind == "f" else np.int64)
        h.update(f"{name}{arr.shape}".encode())
        h.update(arr.tobytes())

    add("face", face.points)
    add("triangles", face.triangles)
    add("uv", face.require_uv())
    add("alpha", np.atleast_1d(np.asarray(tissue.alpha, float)))
    add("beta", np.atleast_1d(np.asarray(tissue.beta, float)))
    add("boundary", np.zeros(0) if tissue.boundary is None
        else np.asarray(tissue.boundary, float))
    for key in ("anchor", "point", "point_uv", "k", "segment"):
        add(key, getattr(tissue, key))
    add("node", np.zeros(0) if tissue.node is None else tissue.node)
    add("skull", skull_points)
    add("skull_triangles", skull_triangles)
    add("skull_segment", np.zeros(0) if skull_segment is None else
        np.asarray(skull_segment, float))
    lm = face.landmarks
    h.update(json.dumps({k: np.asarray(v, float).tolist() for k, v in sorted(lm.items())}
                        ).encode())
    h.update(json.dumps(None if condylar_axis is None else
                        {k: np.asarray(condylar_axis[k], float).tolist()
                         for k in ("left", "right")}).encode())
    return h.hexdigest()


@dataclass
class SurgeryBasis:
    """Per region of the skull, the four scalar FEM solves of the module docstring.

    Attributes
    ----------
    digest : str
        :func:`model_digest` of the model it was built on.
    region_names : tuple of str
        The regions (segments of the skull cut by :data:`REGION_PRESETS`).
    spring_region : (S,) ndarray of int
        Region of every spring (index into ``region_names``).
    centre : (R, 3) ndarray
        c_r, mm.
    coeffs : (ndof, 4 R) ndarray
        FEM coefficients of phi_r (column 4 r) and psi_{r,j} (4 r + 1 + j).
    n_vertices : int
        The face's vertex count (the value DOFs come first).
    landmark_names : tuple of str
    landmark_values : (Q, 4 R) ndarray
        The same fields at the soft-tissue landmarks' (u, v).
    hard_landmarks : dict
        :meth:`pipeline.cephalometry.HardLandmarks.to_dict` of the detection.
    presets : tuple of str
        The presets that cut the regions (those the model allows).
    spring_target : str
        ``"node"``: the spring model the fields are for.
    """

    digest: str
    region_names: tuple[str, ...]
    spring_region: np.ndarray
    centre: np.ndarray
    coeffs: np.ndarray
    n_vertices: int
    landmark_names: tuple[str, ...]
    landmark_values: np.ndarray
    hard_landmarks: dict
    presets: tuple[str, ...]
    spring_target: str = "node"

    def hard(self):
        """The cached :class:`pipeline.cephalometry.HardLandmarks`."""
        from ..cephalometry import HardLandmarks

        return HardLandmarks.from_dict(self.hard_landmarks)

    def grouping(self, spring_segment: np.ndarray) -> dict[int, int] | None:
        """Region -> plan segment, or None when a region's springs fall into two segments
        (the plan cuts through a region: the basis cannot compose it)."""
        seg = np.asarray(spring_segment, np.int64)
        if seg.shape != self.spring_region.shape:
            return None
        out = {}
        for r in range(len(self.region_names)):
            on = np.unique(seg[self.spring_region == r])
            if len(on) > 1:
                return None
            if len(on):
                out[r] = int(on[0])
        return out

    def compose(self, grouping: Mapping[int, int], transforms: list[RigidTransform],
                reference: RigidTransform) -> np.ndarray:
        """FEM coefficients (ndof, 3) of the plan's segment motions (module docstring).

        ``transforms[g]`` moves plan segment g; d_s is taken for T_ref^-1 o T_g, as
        :func:`._simulate.spring_displacements` does.
        """
        return self.coeffs @ self._weights(grouping, transforms, reference)

    def landmarks(self, grouping: Mapping[int, int], transforms: list[RigidTransform],
                  reference: RigidTransform) -> np.ndarray:
        """(Q, 3) displacement of the soft-tissue landmarks (the C1 field at their (u, v))."""
        return self.landmark_values @ self._weights(grouping, transforms, reference)

    def _weights(self, grouping, transforms, reference) -> np.ndarray:
        """(4 R, 3) weights of the regions' fields for T_ref^-1 o T_g (:func:`rigid_weights`)."""
        inv = reference.inverse()
        moves = [None] * len(self.region_names)
        for r, g in grouping.items():
            moves[r] = inv.compose(transforms[g])
        return rigid_weights(moves, self.centre)

    # -- file ---------------------------------------------------------------------------
    def save(self, path: str | os.PathLike) -> Path:
        """Write the basis (numpy ``.npz``, atomically)."""
        from ..io import write_bytes_atomic

        buf = io.BytesIO()
        meta = {"version": VERSION, "digest": self.digest, "regions": list(self.region_names),
                "landmarks": list(self.landmark_names), "hard_landmarks": self.hard_landmarks,
                "presets": list(self.presets), "spring_target": self.spring_target,
                "n_vertices": int(self.n_vertices)}
        arrays = {"meta": np.array(json.dumps(meta)), "spring_region": self.spring_region,
                  "centre": self.centre, "coeffs": self.coeffs,
                  "landmark_values": self.landmark_values}
        # numpy's .npz layout, written with a fixed time stamp: the same basis, the same bytes
        with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_STORED) as zf:
            for name, arr in arrays.items():
                info = zipfile.ZipInfo(f"{name}.npy", date_time=(1980, 1, 1, 0, 0, 0))
                with zf.open(info, "w", force_zip64=True) as f:
                    np.lib.format.write_array(f, np.asanyarray(arr), allow_pickle=False)
        return write_bytes_atomic(path, buf.getvalue())


def rigid_weights(transforms, centres) -> np.ndarray:
    """(4 G, 3) weights of the scalar fields phi_g, psi_{g,j} (about the centres c_g) for
    rigid motions T_g (None or identity: no motion): the rows T_g(c_g) - c_g and (R_g - I)^T
    (module docstring); the fields times these are the exact displacement."""
    w = np.zeros((4 * len(transforms), 3))
    for g, tr in enumerate(transforms):
        if tr is None or tr.is_identity():
            continue
        c = np.asarray(centres[g], float)
        w[4 * g] = tr.apply(c[None])[0] - c
        w[4 * g + 1: 4 * g + 4] = (tr.rotation - np.eye(3)).T
    return w


def load_surgery_basis(path: str | os.PathLike) -> SurgeryBasis:
    """Read a basis written by :meth:`SurgeryBasis.save`.

    Raises
    ------
    ReadError
        Not a basis file of this version, or inconsistent arrays.
    """
    p = Path(path)
    try:
        with open(p, "rb") as f, np.load(f, allow_pickle=False) as z:
            meta = json.loads(str(z["meta"][()]))
            arrays = {k: np.array(z[k]) for k in ("spring_region", "centre", "coeffs",
                                                  "landmark_values")}
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile) as e:
        raise ReadError(f"{p}: not a FaceFEM surgery basis ({e})") from None
    try:
        if meta.get("version") != VERSION:
            raise ValueError(f"version {meta.get('version')!r}, expected {VERSION}")
        regions = tuple(str(n) for n in meta["regions"])
        r = len(regions)
        if (arrays["coeffs"].ndim != 2 or arrays["coeffs"].shape[1] != 4 * r
                or arrays["centre"].shape != (r, 3)
                or arrays["landmark_values"].shape[1:] != (4 * r,)
                or arrays["spring_region"].ndim != 1
                or len(arrays["landmark_values"]) != len(meta["landmarks"])
                or not 0 < int(meta["n_vertices"]) <= len(arrays["coeffs"])):
            raise ValueError("array shapes do not fit together")
        return SurgeryBasis(digest=str(meta["digest"]), region_names=regions,
                            spring_region=arrays["spring_region"].astype(np.int64),
                            centre=arrays["centre"].astype(float),
                            coeffs=arrays["coeffs"].astype(float),
                            n_vertices=int(meta["n_vertices"]),
                            landmark_names=tuple(meta["landmarks"]),
                            landmark_values=arrays["landmark_values"].astype(float),
                            hard_landmarks=dict(meta["hard_landmarks"]),
                            presets=tuple(meta["presets"]),
                            spring_target=str(meta["spring_target"]))
    except (ValueError, KeyError, TypeError) as e:
        raise ReadError(f"{p}: not a usable FaceFEM surgery basis ({e})") from None


def build_surgery_basis(face: Surface, skull_points, skull_triangles, skull_segment,
                        tissue: SoftTissue, *, condylar_axis: Mapping[str, Any] | None = None,
                        solver: FaceSolver | None = None) -> tuple[SurgeryBasis, list[str]]:
    """The basis of a head model (module docstring).

    ``solver`` is the face's factorisation with its boundary conditions (the AU
    library's); by default one is built. Presets the model does not allow (BSSO and
    the genioplasty without a mandible segment; Le Fort I where its segment would hold
    both jaws) are left out, and named in the notes.

    Returns
    -------
    basis : SurgeryBasis
    notes : list of str
    """
    from ._plan import parse_plan, realise_plan
    from ._simulate import landmark_uv

    if not len(tissue.k):
        raise InputError("the surgery basis needs tissue springs")
    notes: list[str] = []
    presets = list(REGION_PRESETS)
    hard = _detect(face, skull_points, skull_triangles, skull_segment, condylar_axis)

    def realise(chosen):
        plan = parse_plan({"name": "surgery_basis", "osteotomies": list(chosen)})
        return realise_plan(plan, skull_points, skull_triangles, skull_segment,
                            condylar_axis=condylar_axis, soft_landmarks=face.landmarks,
                            hard_landmarks=hard)

    # a spring's segment under any mix of the presets follows from its segment under each
    # preset alone (which side of each cut its bone is on): the regions are those classes
    labels, kept = [], []
    for name in presets:
        try:
            sk = realise([name]).skull
        except InputError as e:
            notes.append(f"surgery basis without the {name} preset: {e}")
            continue
        kept.append(name)
        labels.append(np.array(sk.names)[sk.segment_of(tissue.anchor, tissue.segment)])
    presets = kept
    if not labels:
        sk = realise([]).skull
        labels.append(np.array(sk.names)[sk.segment_of(tissue.anchor, tissue.segment)])
    classes, region = np.unique(np.stack(labels, 1), axis=0, return_inverse=True)
    region = region.reshape(-1).astype(np.int64)
    names = tuple(_region_name(row) for row in classes)
    p = tissue.point
    centre = np.zeros((len(names), 3))
    rhs = np.zeros((len(tissue.k), 4 * len(names)))
    for r in range(len(names)):
        on = region == r
        if not on.any():
            continue
        centre[r] = p[on].mean(0)
        rhs[on, 4 * r] = 1.0
        rhs[on, 4 * r + 1: 4 * r + 4] = p[on] - centre[r]
    if solver is None:
        solver = FaceSolver(face, tissue)
    coeffs = solver.solve_springs(rhs)
    lm_names, _, lm_uv, _ = landmark_uv(face)
    lm_vals = (np.asarray(solver.evaluate(coeffs, lm_uv)).reshape(len(lm_uv), -1)
               if len(lm_uv) else np.zeros((0, 4 * len(names))))
    basis = SurgeryBasis(
        digest=model_digest(face, tissue, skull_points, skull_triangles, skull_segment,
                            condylar_axis),
        region_names=names, spring_region=region, centre=centre, coeffs=coeffs,
        n_vertices=face.n_points, landmark_names=tuple(lm_names), landmark_values=lm_vals,
        hard_landmarks=hard.to_dict(), presets=tuple(presets))
    return basis, notes


def _region_name(row) -> str:
    """``chin/ramus_l`` for the bone that the genioplasty gives the chin and the BSSO the
    left ramus; the base segment's name where no preset cuts it."""
    base = {"skull", "mandible"}
    cut = list(dict.fromkeys(str(n) for n in row if str(n) not in base))
    return "/".join(cut) if cut else str(row[0])


def _detect(face, skull_points, skull_triangles, skull_segment, condylar_axis):
    from ..cephalometry import detect_hard_landmarks

    return detect_hard_landmarks(skull_points, skull_triangles, skull_segment,
                                 soft_landmarks=face.landmarks, condylar_axis=condylar_axis)


def model_basis_digest(model) -> str:
    """:func:`model_digest` of a :class:`pipeline.model.HeadModel`."""
    return model_digest(model.face, model.tissue, model.skull.points, model.skull.triangles,
                        model.skull_segment, model.condylar_axis)


def basis_of_model(model, folder: str | os.PathLike | None = None
                   ) -> tuple[SurgeryBasis | None, str | None]:
    """The surgery basis stored with a model (``folder``, default the face's folder), if
    it was built on this model as it is now.

    Returns
    -------
    basis : SurgeryBasis or None
    note : str or None
        Why a basis that is there is not used (unreadable, or the model changed).
    """
    if folder is None:
        face_file = model.files.get("face")
        if face_file is None:
            return None, None
        folder = Path(face_file).parent
    path = Path(folder) / BASIS_FILE
    if not path.is_file() or model.skull is None or model.tissue is None:
        return None, None
    try:
        basis = load_surgery_basis(path)
    except ReadError as e:
        return None, f"{e}; solved in full"
    if basis.digest != model_basis_digest(model):
        return None, (f"{BASIS_FILE} was built on another state of the model (a stage "
                      "rewrote a part since); solved in full (facefem library MODEL "
                      "rebuilds it)")
    return basis, None


def write_model_basis(model, folder: str | os.PathLike, *, solver: FaceSolver | None = None
                      ) -> tuple[Path, list[str]]:
    """Build the basis of a head model and write it into its folder."""
    basis, notes = build_surgery_basis(model.face, model.skull.points, model.skull.triangles,
                                       model.skull_segment, model.tissue,
                                       condylar_axis=model.condylar_axis, solver=solver)
    return basis.save(Path(folder) / BASIS_FILE), notes
