"""Assembly of the membrane + thin-plate stiffness, springs and loads.

The discrete energy (seed paper sec. 3.3, eq. 12-13 with the spring term of
sec. 4.3) of the DOF vector a, per displacement component, is

    E(a) = 1/2 a^T (K_m + K_p + K_s) a - a^T (F + F_s)

    K_m = sum_T alpha_T  int_T grad(phi_i) . grad(phi_j)                           (membrane)
    K_p = sum_T beta_T   int_T phi_i,uu phi_j,uu + 2 phi_i,uv phi_j,uv + phi_i,vv phi_j,vv
    K_s = P^T diag(k) P,   F_s = P^T diag(k) d                                       (springs)

with P the (S, ndof) evaluation matrix at the spring points. The integrals use
the 6-point degree-4 Gauss rule on each Clough-Tocher sub-triangle of the
reference triangle (the membrane integrand is quartic and the plate integrand
quadratic on each sub-triangle, so both are integrated exactly), mapped to
every element by its Jacobian and DOF transformation (:func:`element_matrices`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from ..errors import InputError
from ._hct import HCTBasis
from ._quadrature import triangle_rule

__all__ = [
    "Springs",
    "FEMSystem",
    "assemble",
    "evaluation_matrix",
    "point_load_vector",
    "area_load_vector",
    "spring_rhs",
]

# Elements per vectorised batch: bounds the (T, 3, Q, 6, 12) temporaries to ~100 MB.
_CHUNK = 8192


def _per_element(name: str, value, count: int) -> np.ndarray:
    arr = np.asarray(value, dtype=np.float64)
    if arr.ndim == 0:
        arr = np.full(count, float(arr))
    if arr.shape != (count,):
        raise InputError(f"{name} must be a scalar or have shape ({count},), got {arr.shape}")
    bad = ~np.isfinite(arr) | (arr < 0)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise InputError(f"{name} must be finite and >= 0, got {float(arr[i])!r} at index {i}")
    return arr


@dataclass(frozen=True)
class Springs:
    """Linear isotropic springs tying surface points to anchors.

    Parameters
    ----------
    points_uv : (S, 2) array_like of float
        Where each spring is attached, in (u, v) (mm); any point of the mesh,
        not only vertices.
    k : (S,) array_like of float or float
        Stiffness of each spring (N/mm), finite and >= 0.
    """

    points_uv: np.ndarray
    k: np.ndarray

    def __post_init__(self) -> None:
        pts = np.asarray(self.points_uv, dtype=np.float64)
        if pts.ndim != 2 or pts.shape[1] != 2:
            raise InputError(f"Springs.points_uv must have shape (S, 2), got {pts.shape}")
        object.__setattr__(self, "points_uv", pts)
        object.__setattr__(self, "k", _per_element("Springs.k", self.k, pts.shape[0]))


@dataclass
class FEMSystem:
    """An assembled stiffness matrix and what is needed to build right-hand sides.

    Attributes
    ----------
    basis : HCTBasis
    matrix : (ndof, ndof) scipy.sparse.csr_matrix
        K = K_m + K_p + K_s, symmetric positive semi-definite.
    springs : Springs or None
    spring_matrix : (S, ndof) csr_matrix or None
        Evaluation matrix P at the spring points.
    """

    basis: HCTBasis
    matrix: sp.csr_matrix
    springs: Springs | None = None
    spring_matrix: sp.csr_matrix | None = None

    @property
    def ndof(self) -> int:
        return self.basis.ndof


def _reference_grams() -> tuple[np.ndarray, np.ndarray]:
    """Reference-element integrals of products of shape-function derivatives.

    Returns ``first`` (2, 2, 12, 12) with first[a, b] = int phi_,a phi_,b^T and
    ``second`` (2, 2, 2, 2, 12, 12) with second[a, b, c, d] = int phi_,ab phi_,cd^T
    over the reference triangle (derivatives in xi), summed over the three
    sub-triangles; degree-4 Gauss rule per sub-triangle, exact (quartic and
    quadratic integrands).
    """
    bary, w = triangle_rule(4)
    dummy = HCTBasis.__new__(HCTBasis)
    table = dummy.reference_table(bary, 2)  # (3, 6, Q, 12)
    area = 0.5 / 3.0  # reference triangle area / 3 per sub-triangle
    wq = area * w
    grad_row = {0: 1, 1: 2}
    hess_row = {(0, 0): 3, (0, 1): 4, (1, 0): 4, (1, 1): 5}
    first = np.zeros((2, 2, 12, 12))
    for a in range(2):
        for b in range(2):
            first[a, b] = np.einsum("kqi,q,kqj->ij", table[:, grad_row[a]], wq,
                                    table[:, grad_row[b]])
    second = np.zeros((2, 2, 2, 2, 12, 12))
    for (a, b), ra in hess_row.items():
        for (c, d), rc in hess_row.items():
            second[a, b, c, d] = np.einsum("kqi,q,kqj->ij", table[:, ra], wq, table[:, rc])
    return first, second


_FIRST, _SECOND = _reference_grams()


def element_matrices(basis: HCTBasis, alpha: np.ndarray, beta: np.ndarray,
                     elements: slice = slice(None)) -> np.ndarray:
    """Element stiffness matrices (T', 12, 12) for per-element alpha, beta (T',).

    With u = c + J xi, S = J^{-1} J^{-T} and the reference integrals of
    :func:`_reference_grams` (in reference DOFs),

        int grad(phi_i) . grad(phi_j) du = |J| sum_ab S_ab first[a, b]
        int H(phi_i) : H(phi_j) du       = |J| sum_abcd S_bc S_da second[a, b, c, d]

    (H_u = J^{-T} H_xi J^{-1}, so H_u(p) : H_u(q) = tr(H_p S H_q S)), and then
    K_e = V^T K_ref V with the DOF transformation V.
    """
    inv_t = basis.inv_jacobian_t[elements]
    s = np.matmul(inv_t.transpose(0, 2, 1), inv_t)  # J^{-1} J^{-T}, (T', 2, 2)
    det = 2.0 * basis.mesh.areas[elements]
    t = s.shape[0]
    w_first = s.reshape(t, 4) * (alpha * det)[:, None]
    # weight of second[a, b, c, d] is S_bc S_da
    w_second = np.einsum("tbc,tda->tabcd", s, s).reshape(t, 16) * (beta * det)[:, None]
    k_ref = w_first @ _FIRST.reshape(4, 144) + w_second @ _SECOND.reshape(16, 144)
    v = basis.transformation[elements]
    return np.matmul(v.transpose(0, 2, 1), np.matmul(k_ref.reshape(t, 12, 12), v))


def assemble(basis: HCTBasis, *, alpha=0.0, beta=0.0, springs: Springs | None = None) -> FEMSystem:
    """Assemble the stiffness matrix of membrane, plate and springs.

    Parameters
    ----------
    basis : HCTBasis
    alpha : float or (T,) array_like
        Membrane (stretching) stiffness per triangle (N/mm), finite, >= 0.
    beta : float or (T,) array_like
        Plate (bending) stiffness per triangle (N mm), finite, >= 0.
    springs : Springs, optional
        Springs to fixed or moving anchors; their anchor displacements enter
        the right-hand side through :func:`spring_rhs`.

    Returns
    -------
    FEMSystem
        The same matrix serves the x, y and z components.
    """
    if not isinstance(basis, HCTBasis):
        raise InputError(f"basis must be an HCTBasis, got {type(basis).__name__}")
    nt = basis.mesh.n_triangles
    alpha = _per_element("alpha", alpha, nt)
    beta = _per_element("beta", beta, nt)
    if springs is not None and not isinstance(springs, Springs):
        raise InputError("springs must be a Springs instance or None, "
                         f"got {type(springs).__name__}")
    data = np.empty((nt, 12, 12))
    for start in range(0, nt, _CHUNK):
        sl = slice(start, min(start + _CHUNK, nt))
        data[sl] = element_matrices(basis, alpha[sl], beta[sl], sl)
    n = basis.ndof
    # 32-bit indices when they fit: what scipy stores anyway (it would convert 64-bit ones,
    # a copy), and half the memory traffic of the COO -> CSR sum (1.3 s -> 0.6 s at 80k).
    dofs = basis.element_dofs.astype(np.int32 if n < np.iinfo(np.int32).max else np.int64)
    rows = np.broadcast_to(dofs[:, :, None], (nt, 12, 12)).ravel()
    cols = np.broadcast_to(dofs[:, None, :], (nt, 12, 12)).ravel()
    k = sp.coo_matrix((data.ravel(), (rows, cols)), shape=(n, n)).tocsr()
    p = None
    if springs is not None and len(springs.k):
        p = evaluation_matrix(basis, springs.points_uv)
        k = (k + p.T @ sp.diags(springs.k) @ p).tocsr()
    k.sum_duplicates()
    return FEMSystem(basis=basis, matrix=k, springs=springs, spring_matrix=p)


def evaluation_matrix(basis: HCTBasis, points_uv, *, derivative: int = 0) -> sp.csr_matrix:
    """Sparse matrix (Q, ndof) mapping a DOF vector to values at points.

    Parameters
    ----------
    points_uv : (Q, 2) array_like of float
        Points in (u, v), anywhere in the mesh (located by :meth:`TriMesh.locate`).
    derivative : int
        Row of ``DERIVATIVE_NAMES`` to evaluate: 0 a, 1 a_u, 2 a_v, 3 a_uu, 4 a_uv, 5 a_vv.
    """
    if derivative not in range(6):
        raise InputError(f"derivative must be in 0..5, got {derivative}")
    pts = np.asarray(points_uv, dtype=np.float64)
    if derivative == 0 and pts.ndim == 2 and pts.shape[1] == 2 and len(pts):
        # at a mesh vertex the HCT basis is nodal: its value DOF's function is 1, every
        # other function 0 (the tissue springs sit on the vertices: no search, no
        # evaluation, and K gains a diagonal instead of 12 x 12 blocks of round-off)
        vertex = _vertex_at(basis.mesh.uv, pts)
        on = vertex >= 0
        if on.any():
            rows = [np.flatnonzero(on)]
            cols = [basis.value_dofs[vertex[on]]]
            vals = [np.ones(int(on.sum()))]
            off = np.flatnonzero(~on)
            if len(off):
                rest = evaluation_matrix(basis, pts[off]).tocoo()
                rows.append(off[rest.row])
                cols.append(rest.col)
                vals.append(rest.data)
            return sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows),
                                                         np.concatenate(cols))),
                                 shape=(len(pts), basis.ndof))
    tri, bary = basis.mesh.locate(points_uv)
    order = 0 if derivative == 0 else (1 if derivative < 3 else 2)
    vals = basis.eval_local(tri, bary, order)[:, derivative]
    q = len(tri)
    rows = np.repeat(np.arange(q), 12)
    return sp.csr_matrix((vals.ravel(), (rows, basis.element_dofs[tri].ravel())),
                         shape=(q, basis.ndof))


def _vertex_at(uv: np.ndarray, points: np.ndarray) -> np.ndarray:
    """(Q,) index of the mesh vertex at exactly each point's (u, v), -1 where none is."""
    key = np.ascontiguousarray(uv, dtype=np.float64).view(np.complex128).ravel()
    q = np.ascontiguousarray(points, dtype=np.float64).view(np.complex128).ravel()
    order = np.argsort(key, kind="stable")
    pos = np.minimum(np.searchsorted(key[order], q), len(key) - 1)
    found = order[pos]
    return np.where(key[found] == q, found, -1)


def _as_columns(name: str, values, count: int) -> tuple[np.ndarray, bool]:
    arr = np.asarray(values, dtype=np.float64)
    vector = arr.ndim == 1
    if vector:
        arr = arr[:, None]
    if arr.ndim != 2 or arr.shape[0] != count:
        raise InputError(f"{name} must have shape ({count},) or ({count}, m), "
                         f"got {np.shape(values)}")
    if not np.all(np.isfinite(arr)):
        raise InputError(f"{name} must be finite")
    return arr, vector


def point_load_vector(basis: HCTBasis, points_uv, forces) -> np.ndarray:
    """Load vector of point forces at arbitrary surface points.

    Parameters
    ----------
    points_uv : (P, 2) array_like of float
        Where the forces act, in (u, v) (mm).
    forces : (P,) or (P, m) array_like of float
        Force per point (N), one column per component / load case.

    Returns
    -------
    (ndof,) or (ndof, m) ndarray
        F = P^T f, the work-conjugate of the DOFs.
    """
    pts = np.asarray(points_uv, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 2:
        raise InputError(f"points_uv must have shape (P, 2), got {pts.shape}")
    f, vector = _as_columns("forces", forces, pts.shape[0])
    out = evaluation_matrix(basis, pts).T @ f
    return out[:, 0] if vector else out


def area_load_vector(basis: HCTBasis, q, *, degree: int = 8) -> np.ndarray:
    """Load vector of a distributed load q(u, v) (force per area).

    Parameters
    ----------
    q : float or callable
        A constant (N/mm^2) or ``q(u, v) -> (Q,) or (Q, m)`` at arrays of points.
    degree : int
        Degree of the Gauss rule on each sub-triangle (exact for polynomial q of
        degree ``degree - 3``).

    Returns
    -------
    (ndof,) or (ndof, m) ndarray
    """
    bary, w = triangle_rule(degree)
    mesh = basis.mesh
    nt = mesh.n_triangles
    out = None
    vector = True
    for start in range(0, nt, _CHUNK):
        sl = slice(start, min(start + _CHUNK, nt))
        phi = basis.eval_subtriangles(bary, 0, sl)[:, :, 0]  # (T', 3, Q, 12)
        p = mesh.uv[mesh.tris[sl]]
        c = basis.centroid[sl]
        # physical points of the quadrature nodes of every sub-triangle
        pts = np.stack([
            bary[None, :, 0, None] * c[:, None] + bary[None, :, 1, None] * p[:, None, (k + 1) % 3]
            + bary[None, :, 2, None] * p[:, None, (k + 2) % 3] for k in range(3)], axis=1)
        if callable(q):
            vals = np.asarray(q(pts[..., 0].ravel(), pts[..., 1].ravel()), dtype=float)
        else:
            vals = np.full(pts[..., 0].size, float(q))
        if vals.ndim == 1:
            vals = vals[:, None]
        else:
            vector = False
        vals = vals.reshape(pts.shape[0], 3, len(w), -1)
        wa = (mesh.areas[sl] / 3.0)[:, None, None] * w[None, None, :]
        fe = np.einsum("tkq,tkqj,tkqm->tjm", wa, phi, vals)
        if out is None:
            out = np.zeros((basis.ndof, fe.shape[2]))
        for m in range(fe.shape[2]):
            out[:, m] += np.bincount(basis.element_dofs[sl].ravel(), fe[:, :, m].ravel(),
                                     minlength=basis.ndof)
    return out[:, 0] if vector else out


def spring_rhs(system: FEMSystem, d) -> np.ndarray:
    """Right-hand side of moved spring anchors.

    Parameters
    ----------
    system : FEMSystem
        Assembled with the springs.
    d : (S,) or (S, m) array_like of float
        Displacement of each spring's far end (mm), e.g. (S, 3) for x, y, z of
        a moved bone segment; zero rows for anchors on fixed bone.

    Returns
    -------
    (ndof,) or (ndof, m) ndarray
        F_s = P^T diag(k) d.
    """
    if system.springs is None or system.spring_matrix is None:
        raise InputError("the system was assembled without springs")
    arr, vector = _as_columns("d", d, len(system.springs.k))
    out = system.spring_matrix.T @ (system.springs.k[:, None] * arr)
    return out[:, 0] if vector else out
