"""The soft tissue of a head model: springs from skin to bone and the surface tensors."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from .. import fem
from ..errors import InputError

__all__ = ["SoftTissue"]


@dataclass
class SoftTissue:
    """The soft tissue of a head model: the springs and the surface tensors the FEM needs.

    The one spring type of the core: the tissue stage builds it (its
    :class:`pipeline.tissue.TissueModel` adds how each spring was made), the
    model folder stores it in ``springs.vtp`` (and ``alpha``/``beta``/``boundary`` on
    ``face.vtp``), the AU library and surgery solve with it.

    Attributes
    ----------
    anchor : (S, 3) ndarray
        Bone end of each spring, LPS mm.
    point : (S, 3) ndarray
        Skin end (the face node), LPS mm.
    point_uv : (S, 2) ndarray
        Skin end in (u, v), mm.
    k : (S,) ndarray
        Stiffness, N/mm.
    segment : (S,) ndarray of int
        Base segment of the anchor (0 skull, 1 mandible).
    alpha, beta : float or (T,) ndarray
        Membrane (N/mm) and plate (N mm) stiffness.
    boundary : (N,) bool ndarray
        Rigid face nodes (essential BC: held fixed to the cranium).
    node : (S,) ndarray of int, optional
        Face node of each spring (for the force output).
    """

    anchor: np.ndarray
    point: np.ndarray
    point_uv: np.ndarray
    k: np.ndarray
    segment: np.ndarray
    alpha: Any = 0.0
    beta: Any = 0.0
    boundary: np.ndarray | None = None
    node: np.ndarray | None = None

    def __post_init__(self) -> None:
        a = np.asarray(self.anchor, float)
        s = len(a)
        if a.shape != (s, 3) or not np.all(np.isfinite(a)):
            raise InputError(f"anchor must be a finite (S, 3) array, got {a.shape}")
        for name, shape in (("point", (s, 3)), ("point_uv", (s, 2)), ("k", (s,)),
                            ("segment", (s,))):
            v = np.asarray(getattr(self, name))
            if v.shape != shape:
                raise InputError(f"{name} must have shape {shape}, got {v.shape}")
        self.anchor = a
        self.point = np.asarray(self.point, float)
        self.point_uv = np.asarray(self.point_uv, float)
        self.k = np.asarray(self.k, float)
        self.segment = np.asarray(self.segment).astype(np.int64)
        if self.node is not None:
            self.node = np.asarray(self.node).astype(np.int64)

    @property
    def n_springs(self) -> int:
        return int(len(self.k))

    def fem_springs(self):
        """The springs as the FEM's load: :class:`pipeline.fem.Springs` (attachment (u, v), k)."""
        return fem.Springs(self.point_uv, self.k)

    def soft_tissue(self) -> SoftTissue:
        """Just the springs and tensors (drops what a subclass adds)."""
        return SoftTissue(anchor=self.anchor, point=self.point, point_uv=self.point_uv, k=self.k,
                          segment=self.segment, alpha=self.alpha, beta=self.beta,
                          boundary=self.boundary, node=self.node)
