"""The FEM of a face model: assembled and factorised once, solved for many loads.

Seed paper sec. 4: the face is a C1 (Hsieh-Clough-Tocher) surface over its
(u, v) plane with membrane (``alpha``) and thin-plate (``beta``) energy, tied
to the bone by the tissue springs; the rigid boundary nodes are held by
essential conditions (value and gradient). The springs are linear and
isotropic, so one factorisation of K serves x, y and z and every load: the AU
library's muscle forces and jaw openings, and surgery's moved spring ends.
"""

from __future__ import annotations

import numpy as np

from .. import fem
from ..errors import InputError
from ._surface import Surface
from ._tissue import SoftTissue

__all__ = ["FaceSolver"]


class FaceSolver:
    """The factored FEM system of a face with its springs (factor once, many loads).

    Parameters
    ----------
    face : Surface
        The face, with (u, v) (a valid planar triangulation).
    tissue : SoftTissue
    use_boundary : bool
        Clamp ``tissue.boundary`` (value and gradient); without any boundary
        node the springs alone hold the face.

    Attributes
    ----------
    mesh, basis, system, factor
        The :mod:`pipeline.fem` objects (:class:`~pipeline.fem.TriMesh`,
        :class:`~pipeline.fem.HCTBasis`, the assembled system, its factorisation).
    boundary : (N,) bool ndarray
        The clamped nodes.
    """

    def __init__(self, face: Surface, tissue: SoftTissue, *, use_boundary: bool = True):
        uv = face.require_uv()
        self.face, self.tissue = face, tissue
        self.mesh = fem.TriMesh(uv, face.triangles)
        self.basis = fem.HCTBasis(self.mesh)
        self.system = fem.assemble(self.basis, alpha=tissue.alpha, beta=tissue.beta,
                                   springs=tissue.fem_springs())
        mask = np.zeros(face.n_points, bool)
        if use_boundary and tissue.boundary is not None:
            mask = np.asarray(tissue.boundary, bool).reshape(-1)
            if mask.shape != (face.n_points,):
                raise InputError(f"boundary must have shape ({face.n_points},), got "
                                 f"{mask.shape}")
        self.boundary = mask
        fixed = fem.essential_dofs(self.basis, mask) if mask.any() else np.zeros(0, np.int64)
        self.factor = fem.factorize(self.system, essential=fixed)

    @property
    def ndof(self) -> int:
        return int(self.system.ndof)

    def solve_springs(self, d: np.ndarray) -> np.ndarray:
        """DOF vectors (ndof, 3) for spring target displacements d (S, 3), mm."""
        return self.factor.solve(fem.spring_rhs(self.system, d))

    solve = solve_springs

    def solve_forces(self, forces: np.ndarray) -> np.ndarray:
        """DOF vectors (ndof, 3) for nodal forces (N, 3) at the face vertices, N."""
        return self.factor.solve(fem.point_load_vector(self.basis, self.face.require_uv(),
                                                       forces))

    def vertex_values(self, coeffs: np.ndarray) -> np.ndarray:
        """(N, 3) displacement at the mesh vertices (the value DOFs)."""
        return np.asarray(coeffs)[: self.mesh.n_vertices]

    def evaluate(self, coeffs: np.ndarray, uv) -> np.ndarray:
        """The C1 field of ``coeffs`` at (Q, 2) points of the (u, v) plane."""
        return fem.evaluate(self.basis, coeffs, np.asarray(uv, float).reshape(-1, 2))
