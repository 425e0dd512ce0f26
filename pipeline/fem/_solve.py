"""Essential boundary conditions and the sparse direct solver.

Essential DOFs c are eliminated (partitioning, no penalty): with free DOFs f,

    K_ff a_f = F_f - K_fc a_c,

K_ff is factored once (Cholesky) and reused for every right-hand side: the
120 of 40 action units x 3 components, the moved-bone cases, etc.

Backends, in the order ``method="auto"`` tries them: CHOLMOD's supernodal
Cholesky through scikit-sparse ("cholmod"), CHOLMOD's simplicial Cholesky
through cholespy ("cholespy"), SuperLU from scipy ("scipy-splu"). The first two
are optional and imported here only; SuperLU is always there (ParaView's Python
has neither of the others). The choice is measured on the FEM's own matrices
(``benchmarks/fem.py``, ``benchmarks/RESULTS.md`` section "FEM").
"""

from __future__ import annotations

import time

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from ..errors import InputError, SolverError
from ._assembly import FEMSystem, evaluation_matrix
from ._hct import HCTBasis

__all__ = ["essential_dofs", "factorize", "Factorization"]

_COMPONENTS = ("value", "du", "dv", "normal")
_METHODS = ("auto", "cholmod", "cholespy", "scipy")
# CHOLMOD's fill-reducing ordering, measured on K_ff (benchmarks/fem.py) at 80k vertices:
# METIS leaves 28 % fewer factor entries than AMD, but its analysis takes 3.0-3.4 s against
# 0.6-0.85 s, more than it saves in the numeric factor (2.5-2.9 s vs 3.7 s) and 120 solves
# (3.4 s vs 3.5-3.7 s): AMD 7.8-8.1 s in all, METIS 8.8-9.5 s; at 20k 1.7-1.9 s vs 1.8-2.7 s.
# CHOLMOD's "default" tries METIS too on large problems and pays both analyses.
_CHOLMOD_ORDERING = "amd"


def _import_cholmod():
    """scikit-sparse's CHOLMOD wrapper, or None when it is not installed or does not load."""
    try:
        from sksparse import cholmod
    except ImportError:
        return None
    return cholmod


def essential_dofs(basis: HCTBasis, vertex_mask, *, components=_COMPONENTS) -> np.ndarray:
    """The essential DOF set of a region given by a vertex mask.

    Parameters
    ----------
    basis : HCTBasis
    vertex_mask : (N,) array_like of bool
        Vertices of the fixed region (e.g. painted rigid parts, the mesh border).
    components : iterable of {"value", "du", "dv", "normal"}
        Which DOFs to fix: the value a, a_u, a_v at the masked vertices, and the
        edge normal derivative of every edge with both ends masked. All four
        (the default) clamp the region: a and grad a prescribed on it.

    Returns
    -------
    (C,) ndarray of int64
        Sorted DOF indices.

    Notes
    -----
    A simply supported straight edge u = const is ``value`` plus ``dv`` on
    its vertices (the tangential derivative of a = 0 along the edge is 0);
    for v = const edges use ``du``. Edge normal DOFs stay free there.
    """
    mask = np.asarray(vertex_mask)
    n = basis.mesh.n_vertices
    if mask.shape != (n,) or mask.dtype != bool:
        raise InputError(f"vertex_mask must be a boolean array of shape ({n},), got "
                         f"{mask.dtype} {mask.shape}")
    comps = set(components)
    unknown = comps - set(_COMPONENTS)
    if unknown:
        raise InputError(f"components must be among {_COMPONENTS}, got {sorted(unknown)}")
    v = np.flatnonzero(mask)
    parts = []
    if "value" in comps:
        parts.append(v)
    if "du" in comps:
        parts.append(n + v)
    if "dv" in comps:
        parts.append(2 * n + v)
    if "normal" in comps:
        # The region is the union of the triangles with all three vertices masked
        # (plus masked border edges): an edge's normal DOF is fixed when both ends
        # are masked and it bounds such a triangle or the mesh. A chord between
        # two masked vertices across free triangles stays free.
        mesh = basis.mesh
        e = mesh.edges
        inside = mask[mesh.tris].all(axis=1)
        bounds_region = np.zeros(mesh.n_edges, dtype=bool)
        bounds_region[mesh.tri_edges[inside].ravel()] = True
        bounds_region[mesh.boundary_edges] = True
        parts.append(3 * n + np.flatnonzero(mask[e[:, 0]] & mask[e[:, 1]] & bounds_region))
    return np.unique(np.concatenate(parts)) if parts else np.zeros(0, dtype=np.int64)


def _check_anchored(system: FEMSystem, fixed: np.ndarray) -> None:
    """Every connected part of the mesh needs an essential DOF or a spring.

    Without either, constants (and, for the plate, linear functions) cost no
    energy on that part and K_ff is singular.
    """
    basis = system.basis
    mesh = basis.mesh
    count, label = mesh.components()
    n = mesh.n_vertices
    anchored = np.zeros(count, dtype=bool)
    fixed_vertex = fixed[fixed < 3 * n] % n
    anchored[label[fixed_vertex]] = True
    fixed_edge = fixed[fixed >= 3 * n] - 3 * n
    anchored[label[mesh.edges[fixed_edge, 0]]] = True
    if system.springs is not None and len(system.springs.k):
        # a spring anchors the part its evaluation row touches (all of one triangle's DOFs,
        # or one vertex's value DOF): read the part off the row's first DOF, no search
        p = system.spring_matrix
        if p is None:
            p = evaluation_matrix(basis, system.springs.points_uv)
        p = p.tocsr()
        rows = np.flatnonzero((system.springs.k > 0) & (np.diff(p.indptr) > 0))
        dof = p.indices[p.indptr[rows]].astype(np.int64)
        at_vertex = dof < 3 * n
        anchored[label[dof[at_vertex] % n]] = True
        anchored[label[mesh.edges[dof[~at_vertex] - 3 * n, 0]]] = True
    if not anchored.all():
        c = int(np.flatnonzero(~anchored)[0])
        v = int(np.flatnonzero(label == c)[0])
        raise SolverError(
            f"the system is singular: connected part {c} of the mesh (containing vertex {v}) "
            "has no essential boundary condition and no spring anchoring it"
        )


class Factorization:
    """A factored stiffness matrix with essential DOFs eliminated.

    Use :meth:`solve` for any number of right-hand sides (one blocked solve
    for an (ndof, m) block). Attributes ``method`` ("cholmod", "cholespy" or
    "scipy-splu": the backend that factored), ``factor_seconds``, ``free``
    (free DOF indices) and ``fixed`` (essential DOF indices).
    """

    def __init__(self, system: FEMSystem, fixed: np.ndarray, method: str) -> None:
        self.system = system
        self.ndof = system.ndof
        self.fixed = fixed
        free = np.ones(self.ndof, dtype=bool)
        free[fixed] = False
        self.free = np.flatnonzero(free)
        rows = system.matrix[self.free]
        self._k_ff = rows[:, self.free].tocsr()
        self._k_fc = rows[:, fixed].tocsr()
        t0 = time.perf_counter()
        self.method = self._factor(method)
        self.factor_seconds = time.perf_counter() - t0
        self._probe()

    def _factor(self, method: str) -> str:
        a = self._k_ff
        n = a.shape[0]
        if method in ("auto", "cholmod"):
            cholmod = _import_cholmod()
            if cholmod is None and method == "cholmod":
                raise InputError("method='cholmod' but scikit-sparse (sksparse.cholmod) is not "
                                 "installed; it builds against SuiteSparse (Debian: "
                                 "libsuitesparse-dev): pip install 'scikit-sparse>=0.4.16' "
                                 "(<0.5 with SuiteSparse 5, as on Debian 12)")
            if cholmod is not None:
                self._cholmod = self._factor_cholmod(cholmod, a)
                return "cholmod"
        if method in ("auto", "cholespy"):
            try:
                from cholespy import CholeskySolverD, MatrixType
            except ImportError:
                if method == "cholespy":
                    raise InputError("method='cholespy' but cholespy is not installed") from None
            else:
                low = sp.tril(a).tocoo()
                try:
                    self._chol = CholeskySolverD(
                        n, low.row.astype(np.int32), low.col.astype(np.int32),
                        low.data.astype(np.float64), MatrixType.COO)
                except ValueError as exc:
                    raise SolverError(f"the stiffness matrix is not positive definite ({exc}); "
                                      "check the boundary conditions and springs") from None
                return "cholespy"
        # SuperLU with symmetric mode and no pivoting is an LDL^T-like factorization
        # of the SPD matrix; a non-positive pivot means the matrix is not SPD.
        try:
            self._lu = spla.splu(a.tocsc(), permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                                 options={"SymmetricMode": True})
        except RuntimeError as exc:
            raise SolverError(f"the stiffness matrix is singular ({exc})") from None
        d = self._lu.U.diagonal()
        if np.any(d <= 1e-13 * np.abs(d).max()):
            raise SolverError("the stiffness matrix is not positive definite (a pivot <= 0); "
                              "check the boundary conditions and springs")
        return "scipy-splu"

    @staticmethod
    def _factor_cholmod(cholmod, a: sp.csr_matrix):
        """Supernodal LL^T of the SPD matrix a (CHOLMOD reads its lower triangle)."""
        n = a.shape[0]
        # The CSR arrays of a are the CSC arrays of a^T = a (symmetric up to rounding in
        # the assembly sums): no copy. Sorted indices of the width CHOLMOD's int or long
        # version takes, else scikit-sparse converts them (and warns).
        small = a.nnz < np.iinfo(np.int32).max
        itype = np.int32 if small else np.int64
        a.sort_indices()
        csc = sp.csc_matrix((a.data, a.indices.astype(itype, copy=False),
                             a.indptr.astype(itype, copy=False)), shape=(n, n))
        try:
            return cholmod.cholesky(csc, mode="supernodal", ordering_method=_CHOLMOD_ORDERING,
                                    use_long=not small)
        except cholmod.CholmodNotPositiveDefiniteError as exc:
            raise SolverError(f"the stiffness matrix is not positive definite ({exc}); "
                              "check the boundary conditions and springs") from None
        except cholmod.CholmodError as exc:
            raise SolverError(f"CHOLMOD could not factor the stiffness matrix ({exc})") from None

    def _solve_free(self, b: np.ndarray) -> np.ndarray:
        if self.method == "cholmod":
            # one call for all columns: CHOLMOD's supernodal solve works on the whole
            # (n, m) block per supernode (BLAS-3 triangular solves and products)
            return self._cholmod.solve_A(np.asfortranarray(b, dtype=np.float64))
        b = np.ascontiguousarray(b, dtype=np.float64)
        if self.method == "cholespy":
            x = np.zeros_like(b)
            self._chol.solve(b, x)
            return x
        return self._lu.solve(b)

    def _probe(self) -> None:
        """Catch a numerically singular factor (rounding hid a zero pivot)."""
        n = self._k_ff.shape[0]
        if n == 0:
            return
        r = np.random.default_rng(12345).standard_normal((n, 1))
        x = self._solve_free(self._k_ff @ r)
        err = np.linalg.norm(x - r) / np.linalg.norm(r)
        if not np.isfinite(err) or err > 1e-2:
            raise SolverError(
                f"the stiffness matrix is numerically singular (solve of K r returns r with "
                f"relative error {err:.3g}); check the boundary conditions and springs"
            )

    def solve(self, rhs, prescribed=None, *, overwrite_rhs: bool = False) -> np.ndarray:
        """Solve K a = rhs with the essential DOFs set to ``prescribed``.

        Parameters
        ----------
        rhs : (ndof,) or (ndof, m) array_like of float
            Load vectors (entries at essential DOFs are ignored: they become reactions).
        prescribed : None, float, (C,) or (C, m) array_like
            Values of the essential DOFs (in the order of ``fixed``); zero by default.
        overwrite_rhs : bool
            Write the solution into ``rhs`` when it is a C-ordered float64 ndarray (and
            return it): no second array of its size (the AU library's block is 150 MB).

        Returns
        -------
        (ndof,) or (ndof, m) ndarray
            DOF vectors (see :class:`HCTBasis` for the layout).
        """
        b = np.asarray(rhs, dtype=np.float64)
        vector = b.ndim == 1
        if vector:
            b = b[:, None]
        if b.ndim != 2 or b.shape[0] != self.ndof:
            raise InputError(f"rhs must have shape ({self.ndof},) or ({self.ndof}, m), "
                             f"got {np.shape(rhs)}")
        if not np.all(np.isfinite(b)):
            raise InputError("rhs must be finite")
        m = b.shape[1]
        kg = None
        if prescribed is not None and len(self.fixed):
            g = np.asarray(prescribed, dtype=np.float64)
            if g.ndim == 0:
                g = np.full((len(self.fixed), m), float(g))
            elif g.ndim == 1:
                g = np.repeat(g[:, None], m, axis=1)
            if g.shape != (len(self.fixed), m):
                raise InputError(f"prescribed must have shape ({len(self.fixed)},) or "
                                 f"({len(self.fixed)}, {m}), got {np.shape(prescribed)}")
            kg = self._k_fc @ g
        if self.method == "cholmod":
            bf = _rows_column_major(b, self.free, kg)
        else:
            bf = b[self.free] if kg is None else b[self.free] - kg
        in_place = overwrite_rhs and (b is rhs or b.base is rhs) and b.flags.c_contiguous
        out = b if in_place else np.empty((self.ndof, m))
        out[self.fixed] = 0.0 if kg is None else g
        out[self.free] = self._solve_free(bf)
        return out[:, 0] if vector else out


def _rows_column_major(b: np.ndarray, rows: np.ndarray, minus=None, *, block: int = 2048):
    """``b[rows] - minus`` as a column-major (len(rows), m) array, in blocks of rows.

    CHOLMOD takes column-major right-hand sides. Gathering row blocks that fit in cache and
    transposing each is 5x faster than ``np.asfortranarray(b[rows])`` (measured 0.19 s vs
    1.06 s for 475k x 120, the FEM at 80k vertices).
    """
    out = np.empty((len(rows), b.shape[1]), order="F")
    for start in range(0, len(rows), block):
        sl = slice(start, start + block)
        out[sl] = b[rows[sl]] if minus is None else b[rows[sl]] - minus[sl]
    return out


def factorize(system: FEMSystem, *, essential=None, method: str = "auto") -> Factorization:
    """Eliminate the essential DOFs and factor the stiffness matrix once.

    Parameters
    ----------
    system : FEMSystem
        From :func:`assemble`.
    essential : (C,) array_like of int, optional
        Essential DOF indices (see :func:`essential_dofs`); none by default.
    method : {"auto", "cholmod", "cholespy", "scipy"}
        "cholmod": CHOLMOD's supernodal Cholesky (scikit-sparse); "cholespy":
        CHOLMOD's simplicial Cholesky (cholespy); "scipy": SuperLU. "auto" takes
        the first of these that is installed. An explicit method that is not
        installed raises :class:`InputError`.

    Raises
    ------
    SolverError
        The reduced matrix is singular: a connected part without boundary
        condition or spring, or too few constraints (e.g. a plate held by one spring).
    """
    if not isinstance(system, FEMSystem):
        raise InputError(f"system must be an FEMSystem, got {type(system).__name__}")
    if method not in _METHODS:
        raise InputError(f"method must be one of {', '.join(map(repr, _METHODS))}, "
                         f"got {method!r}")
    fixed = np.zeros(0, dtype=np.int64) if essential is None else np.asarray(essential)
    if fixed.ndim != 1 or (fixed.size and not np.issubdtype(fixed.dtype, np.integer)):
        raise InputError(f"essential must be a 1-D integer array, got {fixed.dtype} {fixed.shape}")
    fixed = np.unique(fixed.astype(np.int64))
    if fixed.size and (fixed[0] < 0 or fixed[-1] >= system.ndof):
        raise InputError(f"essential DOF indices must lie in [0, {system.ndof - 1}]")
    _check_anchored(system, fixed)
    return Factorization(system, fixed, method)
