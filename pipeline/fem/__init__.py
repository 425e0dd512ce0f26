"""FEM engine: C1 Hsieh-Clough-Tocher surface elements, springs, solvers, sampling.

Seed paper sec. 3.3 and 5. For a displacement field a(u, v), solved per
component (x, y, z) with one shared matrix, the engine minimises

    E(a) = 1/2 int [ alpha (a_u^2 + a_v^2) + beta (a_uu^2 + 2 a_uv^2 + a_vv^2) ] du dv
         + 1/2 sum_s k_s |a(p_s) - d_s|^2 - sum_i f_i . a(p_i)

over the HCT space on a planar triangulation in (u, v), with essential
conditions (value and/or gradient prescribed) on a region.

Units: (u, v) and displacements in mm, alpha in N/mm, beta in N mm, spring
stiffness k in N/mm, point forces in N, area loads in N/mm^2. Any consistent
unit system works; the engine does not convert.

Typical use (tissue, muscle and surgery code)::

    from pipeline import fem

    mesh = fem.TriMesh(uv, tris)                 # (N, 2) float, (T, 3) int, CCW
    basis = fem.HCTBasis(mesh)                   # ndof = 3 N + E
    springs = fem.Springs(points_uv, k)          # (S, 2), (S,)
    system = fem.assemble(basis, alpha=alpha, beta=beta, springs=springs)  # (T,) or scalar
    fixed = fem.essential_dofs(basis, rigid_vertex_mask)   # clamps value + gradient
    solver = fem.factorize(system, essential=fixed)        # factor once

    rhs = fem.point_load_vector(basis, force_points_uv, forces)   # (P, 2), (P, 3) -> (ndof, 3)
    rhs += fem.spring_rhs(system, anchor_displacements)           # (S, 3) moved bone
    coeffs = solver.solve(rhs)                                    # (ndof, 3), many columns OK

    disp_at_vertices = coeffs[:mesh.n_vertices]                   # (N, 3): a at mesh vertices
    vals = fem.evaluate(basis, coeffs, query_uv, derivatives=1)   # (Q, 3, 3): a, a_u, a_v
    render_uv, render_tris, disp = fem.sample(basis, coeffs, level=3)  # (R, 2), (9 T, 3), (R, 3)

DOF layout of a coefficient vector (see :class:`HCTBasis`): values at the
N vertices, then a_u at the vertices, a_v at the vertices, then the normal
derivative at each of the E edge midpoints, along the globally oriented
normal :meth:`HCTBasis.edge_normals`.

Shapes at a glance: ``TriMesh(uv (N, 2), tris (T, 3))``; ``alpha``, ``beta``
scalar or (T,); ``Springs(points_uv (S, 2), k (S,))``; ``point_load_vector(basis,
points_uv (P, 2), forces (P,) or (P, m)) -> (ndof,) or (ndof, m)``;
``area_load_vector(basis, q) -> (ndof,)``; ``spring_rhs(system, d (S,) or (S, m))``;
``essential_dofs(basis, vertex_mask (N,) bool, components=...) -> (C,)``;
``Factorization.solve(rhs (ndof, m), prescribed=(C, m) in the order of
Factorization.fixed) -> (ndof, m)``; ``evaluate(basis, coeffs, uv (Q, 2),
derivatives=0|1|2)`` -> (Q, m) or (Q, D, m) with rows ``DERIVATIVE_NAMES``;
``evaluation_matrix(basis, uv) -> (Q, ndof)`` sparse; ``sampling_matrix(basis, s)
-> (render_uv (R, 2), render_tris (T s^2, 3), (R, ndof) sparse)``.

Boundary conditions: ``essential_dofs(basis, mask)`` clamps the region (value
and gradient). A simply supported straight edge u = const is
``components=["value"]`` on its vertices plus ``["dv"]`` (the tangential
derivative), and ``["du"]`` for v = const edges; edge normal DOFs stay free.

Errors: :class:`pipeline.errors.GeometryError` for flipped/degenerate
triangles (the message names the triangle), :class:`pipeline.errors.InputError`
for bad shapes and non-finite or negative alpha, beta, k,
:class:`pipeline.errors.SolverError` for singular systems (a connected part
with no boundary condition and no spring, or too few constraints).

Iterative alternative (the seed paper's method): :func:`pcg` with an
:func:`incomplete_cholesky` preconditioner, applied to the reduced matrix
``K_ff`` (free DOFs). On this fourth-order problem plain IC(0) breaks down and
a diagonal shift is needed; PCG then needs thousands of iterations, so the
direct solver is the default (see ``benchmarks/RESULTS.md``, section FEM).
"""

from ._assembly import (
    FEMSystem,
    Springs,
    area_load_vector,
    assemble,
    element_matrices,
    evaluation_matrix,
    point_load_vector,
    spring_rhs,
)
from ._hct import DERIVATIVE_NAMES, HCTBasis
from ._iterative import PCGResult, incomplete_cholesky, incomplete_cholesky_reference, pcg
from ._mesh import TriMesh, square_mesh
from ._sampling import evaluate, render_topology, sample, sampling_matrix
from ._solve import Factorization, essential_dofs, factorize

__all__ = [
    "TriMesh",
    "square_mesh",
    "HCTBasis",
    "DERIVATIVE_NAMES",
    "Springs",
    "FEMSystem",
    "assemble",
    "element_matrices",
    "evaluation_matrix",
    "point_load_vector",
    "area_load_vector",
    "spring_rhs",
    "essential_dofs",
    "factorize",
    "Factorization",
    "evaluate",
    "sample",
    "sampling_matrix",
    "render_topology",
    "pcg",
    "PCGResult",
    "incomplete_cholesky",
    "incomplete_cholesky_reference",
]
