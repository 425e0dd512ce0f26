"""Rigid transforms x' = R x + t (LPS mm) and the one rotation about an axis.

Every rotation in the pipeline is :func:`rotation_about_axis` (Rodrigues'
formula, degrees, right-hand rule). Constructors of :class:`RigidTransform`
follow how a surgeon states a move: a translation in mm plus rotations in
degrees about a stated centre in a stated axis order
(:meth:`RigidTransform.from_translation_rotation`), a rotation about a line
such as the condylar hinge axis, through two points
(:meth:`RigidTransform.about_axis`) or a point and a direction
(:meth:`RigidTransform.about_line`), or a 4x4 / 3x3 + t matrix, which is
checked to be rigid (:meth:`RigidTransform.from_matrix`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from ._checks import vec3

__all__ = ["RigidTransform", "rotation_about_axis", "check_rigid"]

#: Default tolerance of the rigidity check: max |R^T R - I| and |det R - 1|.
RIGID_TOL = 1e-6


def rotation_about_axis(direction, angle_deg: float) -> np.ndarray:
    """Rotation matrix (3, 3) about a direction by the right-hand rule (Rodrigues).

    Parameters
    ----------
    direction : (3,) array_like
        Axis direction (any non-zero length).
    angle_deg : float
        Angle in degrees; positive = counter-clockwise looking against ``direction``.
    """
    d = vec3(direction, "axis direction")
    n = float(np.linalg.norm(d))
    if n < 1e-12:
        raise InputError(f"axis direction must be non-zero, got {direction!r}")
    if not np.isfinite(angle_deg):
        raise InputError(f"angle_deg must be finite, got {angle_deg!r}")
    k = d / n
    a = np.deg2rad(float(angle_deg))
    kx = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + np.sin(a) * kx + (1.0 - np.cos(a)) * (kx @ kx)


def check_rigid(rotation, *, name: str = "transform", tol: float = RIGID_TOL) -> np.ndarray:
    """Validate that a (3, 3) matrix is a proper rotation; return it as float64.

    Raises
    ------
    InputError
        Not finite, not orthonormal (max |R^T R - I| > ``tol``, e.g. a scaling
        or shear) or a reflection (det R = -1); the message names ``name``.
    """
    r = np.asarray(rotation, dtype=np.float64)
    if r.shape != (3, 3) or not np.all(np.isfinite(r)):
        raise InputError(f"{name}: rotation must be a finite 3x3 matrix, got shape {r.shape}")
    err = float(np.abs(r.T @ r - np.eye(3)).max())
    if err > tol:
        sv = np.linalg.svd(r, compute_uv=False)
        raise InputError(f"{name}: the move is not a rigid transform (R^T R differs from I by "
                         f"{err:.3g} > {tol:g}; singular values {np.round(sv, 6).tolist()}: "
                         "scaling or shear)")
    det = float(np.linalg.det(r))
    if abs(det - 1.0) > max(tol, 1e-9):
        raise InputError(f"{name}: the move is not a rigid transform (det R = {det:.6g}: a "
                         "reflection)")
    return r


@dataclass(frozen=True)
class RigidTransform:
    """A rigid motion x' = R x + t.

    Attributes
    ----------
    rotation : (3, 3) ndarray
        Proper rotation (orthonormal, det +1).
    translation : (3,) ndarray
        mm.
    """

    rotation: np.ndarray
    translation: np.ndarray

    def __post_init__(self) -> None:
        r = check_rigid(self.rotation)
        t = vec3(self.translation, "translation")
        r.setflags(write=False)
        t.setflags(write=False)
        object.__setattr__(self, "rotation", r)
        object.__setattr__(self, "translation", t)

    # -- constructors -------------------------------------------------------
    @classmethod
    def identity(cls) -> RigidTransform:
        return cls(np.eye(3), np.zeros(3))

    @classmethod
    def from_matrix(cls, matrix, *, name: str = "transform", tol: float = RIGID_TOL,
                    translation=None) -> RigidTransform:
        """From a 4x4 homogeneous matrix, or a 3x3 rotation plus ``translation``.

        Parameters
        ----------
        matrix : (4, 4) or (3, 3) array_like
            Last row of a 4x4 must be (0, 0, 0, 1).
        name : str
            Names the segment in error messages.
        translation : (3,) array_like, optional
            With a 3x3 matrix (mm); default zero.

        Raises
        ------
        InputError
            Wrong shape, non-finite, bottom row not (0, 0, 0, 1), not rigid.
        """
        m = np.asarray(matrix, dtype=np.float64)
        if m.shape == (4, 4):
            if not np.all(np.isfinite(m)):
                raise InputError(f"{name}: matrix has non-finite entries")
            if np.abs(m[3] - [0, 0, 0, 1]).max() > tol:
                raise InputError(f"{name}: the move is not a rigid transform (4x4 bottom row "
                                 f"{m[3].tolist()}, expected [0, 0, 0, 1])")
            if translation is not None:
                raise InputError(f"{name}: give a translation with a 3x3 matrix only")
            return cls(check_rigid(m[:3, :3], name=name, tol=tol), m[:3, 3])
        if m.shape == (3, 3):
            t = np.zeros(3) if translation is None else vec3(translation, f"{name}: translation")
            return cls(check_rigid(m, name=name, tol=tol), t)
        raise InputError(f"{name}: matrix must be 4x4 or 3x3, got shape {m.shape}")

    @classmethod
    def from_translation_rotation(cls, translation_mm=(0.0, 0.0, 0.0),
                                  rotation_deg=(0.0, 0.0, 0.0), *, centre=(0.0, 0.0, 0.0),
                                  order: str = "xyz") -> RigidTransform:
        """Rotations about world axes through ``centre``, then a translation.

        x' = R (x - c) + c + t with R = R_{order[2]} R_{order[1]} R_{order[0]}: the
        rotations are applied one after the other about the fixed world (LPS)
        axes through the centre, in the order given (extrinsic), each by the
        right-hand rule (about +x = patient's left: the chin moves down and back
        for a positive angle; about +z: the face turns to the patient's left).

        Parameters
        ----------
        translation_mm : (3,) array_like
            t in LPS mm (advancement = -y).
        rotation_deg : (3,) array_like
            Angles about x, y, z in degrees (indexed by axis, not by order).
        centre : (3,) array_like
            Centre of rotation c, mm.
        order : str
            A permutation of "xyz".
        """
        t = vec3(translation_mm, "translation_mm")
        ang = vec3(rotation_deg, "rotation_deg")
        c = vec3(centre, "centre")
        if not isinstance(order, str) or sorted(order.lower()) != ["x", "y", "z"]:
            raise InputError(f"order must be a permutation of 'xyz', got {order!r}")
        r = np.eye(3)
        for ax in order.lower():
            i = "xyz".index(ax)
            r = rotation_about_axis(np.eye(3)[i], ang[i]) @ r
        return cls(r, c - r @ c + t)

    @classmethod
    def about_axis(cls, point_a, point_b, angle_deg: float) -> RigidTransform:
        """Rotation by ``angle_deg`` about the line through a and b (right-hand rule, a -> b).

        With a = right condyle and b = left condyle (direction +x in LPS), a
        positive angle opens the jaw (the chin moves down and back).
        """
        a = vec3(point_a, "axis point a")
        b = vec3(point_b, "axis point b")
        if np.linalg.norm(b - a) < 1e-9:
            raise InputError(f"axis points must differ, got a = b = {a.tolist()}")
        return cls.about_line(a, b - a, angle_deg)

    @classmethod
    def about_line(cls, point, direction, angle_deg: float) -> RigidTransform:
        """Rotation by ``angle_deg`` about the line through ``point`` along ``direction``.

        x' = R (x - p) + p with R = :func:`rotation_about_axis` (direction, angle).

        Parameters
        ----------
        point : (3,) array_like
            A point of the axis, mm.
        direction : (3,) array_like
            Axis direction (any non-zero length); the right-hand rule about it.
        angle_deg : float
            Degrees.
        """
        p = vec3(point, "axis point")
        r = rotation_about_axis(direction, angle_deg)
        return cls(r, p - r @ p)

    # -- algebra ------------------------------------------------------------
    def apply(self, points) -> np.ndarray:
        """Transformed points, (M, 3) -> (M, 3) (or (3,) -> (3,))."""
        p = np.asarray(points, dtype=np.float64)
        if p.shape[-1:] != (3,):
            raise InputError(f"points must have shape (M, 3), got {p.shape}")
        return p @ self.rotation.T + self.translation

    def displacement(self, points) -> np.ndarray:
        """x' - x at the points, (M, 3) mm."""
        p = np.asarray(points, dtype=np.float64)
        return self.apply(p) - p

    def compose(self, other: RigidTransform) -> RigidTransform:
        """self o other: apply ``other`` first, then ``self``."""
        return RigidTransform(self.rotation @ other.rotation,
                              self.rotation @ other.translation + self.translation)

    def inverse(self) -> RigidTransform:
        rt = self.rotation.T
        return RigidTransform(rt, -rt @ self.translation)

    def as_matrix(self) -> np.ndarray:
        """(4, 4) homogeneous matrix."""
        m = np.eye(4)
        m[:3, :3] = self.rotation
        m[:3, 3] = self.translation
        return m

    @property
    def angle_deg(self) -> float:
        """Rotation angle in degrees, in [0, 180]."""
        c = (np.trace(self.rotation) - 1.0) / 2.0
        return float(np.degrees(np.arccos(np.clip(c, -1.0, 1.0))))

    def is_identity(self, *, tol: float = 1e-12) -> bool:
        return bool(np.abs(self.rotation - np.eye(3)).max() <= tol
                    and np.abs(self.translation).max() <= tol)

    def max_displacement(self, points) -> float:
        """Largest |x' - x| over the points, mm (0 for no points)."""
        p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        if len(p) == 0:
            return 0.0
        return float(np.linalg.norm(self.displacement(p), axis=1).max())

    def to_json(self) -> dict:
        return {"matrix": self.as_matrix().tolist(), "angle_deg": self.angle_deg,
                "translation_mm": self.translation.tolist()}
