"""Disassembly and sampling: the solution at any (u, v) and the render mesh.

Seed paper sec. 3.3 (last two steps) and sec. 5 eq. 23: each patch is
sampled on a regular sub-grid, and the per-vertex displacements of that
subsampled surface are what the editor composes in real time.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from ..errors import InputError
from ._hct import HCTBasis

__all__ = ["evaluate", "render_topology", "sample", "sampling_matrix"]


def _coeff_columns(basis: HCTBasis, coeffs) -> tuple[np.ndarray, bool]:
    c = np.asarray(coeffs, dtype=np.float64)
    vector = c.ndim == 1
    if vector:
        c = c[:, None]
    if c.ndim != 2 or c.shape[0] != basis.ndof:
        raise InputError(f"coeffs must have shape ({basis.ndof},) or ({basis.ndof}, m), "
                         f"got {np.shape(coeffs)}")
    return c, vector


def evaluate(basis: HCTBasis, coeffs, uv, *, derivatives: int = 0) -> np.ndarray:
    """The FEM function and its derivatives at arbitrary points.

    Parameters
    ----------
    basis : HCTBasis
    coeffs : (ndof,) or (ndof, m) array_like
        DOF vector(s), e.g. (ndof, 3) for a displacement in x, y, z (mm).
    uv : (Q, 2) array_like
        Points in (u, v) inside the mesh (mm).
    derivatives : {0, 1, 2}
        0: values only; 1: also a_u, a_v; 2: also a_uu, a_uv, a_vv.

    Returns
    -------
    ndarray
        ``derivatives=0``: (Q,) or (Q, m). Otherwise (Q, D) or (Q, D, m) with
        D = 3 or 6 in the order (a, a_u, a_v, a_uu, a_uv, a_vv); derivatives per
        mm of u, v.
    """
    if derivatives not in (0, 1, 2):
        raise InputError(f"derivatives must be 0, 1 or 2, got {derivatives!r}")
    c, vector = _coeff_columns(basis, coeffs)
    tri, bary = basis.mesh.locate(uv)
    phi = basis.eval_local(tri, bary, derivatives)  # (Q, D, 12)
    out = np.einsum("qdj,qjm->qdm", phi, c[basis.element_dofs[tri]])
    if derivatives == 0:
        out = out[:, 0]
    if vector:
        out = out[..., 0]
    return out


def _lattice(level: int) -> np.ndarray:
    """Integer lattice (P, 2) of (i, j), i + j <= level, row-major in j then i."""
    return np.array([(i, j) for j in range(level + 1) for i in range(level + 1 - j)])


def render_topology(basis: HCTBasis, level: int):
    """Render points as (triangle, barycentric) and render triangles with shared vertices.

    Returns ``(tri, bary, render_tris)``: each render point's mesh triangle (R,) and
    barycentric coordinates there (R, 3), and the render triangles (level**2 per mesh
    triangle).

    Render vertex numbering: the N mesh vertices first (so render vertex i is
    mesh vertex i), then the ``level - 1`` interior points of each edge, then the
    interior points of each triangle.
    """
    mesh = basis.mesh
    n, ne, nt = mesh.n_vertices, mesh.n_edges, mesh.n_triangles
    lat = _lattice(level)
    i, j = lat[:, 0], lat[:, 1]
    bary = np.stack([level - i - j, i, j], axis=1) / level  # (P, 3)
    npts = len(lat)
    gid = np.empty((nt, npts), dtype=np.int64)
    nint = (level - 1) * (level - 2) // 2
    interior_count = 0
    for p in range(npts):
        b = np.stack([level - i[p] - j[p], i[p], j[p]])
        zero = np.flatnonzero(b == 0)
        if len(zero) == 2:  # a vertex
            gid[:, p] = mesh.tris[:, int(np.flatnonzero(b == level)[0])]
        elif len(zero) == 1:  # on the edge opposite local vertex zero[0]
            k = int(zero[0])
            va, vb = (k + 1) % 3, (k + 2) % 3
            ga, gb = mesh.tris[:, va], mesh.tris[:, vb]
            # Position along the edge counted from its lower global vertex, so both
            # triangles sharing the edge number its points alike.
            steps_from_a = b[vb]
            t = np.where(ga < gb, steps_from_a, level - steps_from_a)
            gid[:, p] = n + mesh.tri_edges[:, k] * (level - 1) + (t - 1)
        else:
            gid[:, p] = n + ne * (level - 1) + np.arange(nt) * nint + interior_count
            interior_count += 1
    index = {(int(a), int(b)): r for r, (a, b) in enumerate(lat)}
    sub = []
    for jj in range(level):
        for ii in range(level - jj):
            sub.append((index[(ii, jj)], index[(ii + 1, jj)], index[(ii, jj + 1)]))
            if ii + jj + 2 <= level:
                sub.append((index[(ii + 1, jj)], index[(ii + 1, jj + 1)], index[(ii, jj + 1)]))
    sub = np.array(sub)
    render_tris = gid[:, sub].reshape(-1, 3)
    r = n + ne * (level - 1) + nt * nint
    # One (triangle, lattice point) per render vertex.
    first = np.full(r, -1, dtype=np.int64)
    flat = gid.ravel()
    first[flat[::-1]] = np.arange(flat.size)[::-1]
    owner_tri = first // npts
    owner_pt = first % npts
    return owner_tri, bary[owner_pt], render_tris


def sampling_matrix(basis: HCTBasis, level: int):
    """The render mesh of sub-grid level s and the sparse map from DOFs to its vertices.

    Parameters
    ----------
    basis : HCTBasis
    level : int
        Sub-grid level s >= 1: each triangle becomes s**2 render triangles.

    Returns
    -------
    render_uv : (R, 2) ndarray
        Render vertices in (u, v); the first N are the mesh vertices.
        R = N + E (s - 1) + T (s - 1)(s - 2) / 2.
    render_tris : (T s**2, 3) ndarray of int64
        Counter-clockwise, sharing vertices along element edges (watertight).
    matrix : (R, ndof) scipy.sparse.csr_matrix
        Values at the render vertices = ``matrix @ coeffs``: precompute it once and
        apply it to every action unit (seed paper sec. 5, eq. 23).
    """
    if int(level) != level or level < 1:
        raise InputError(f"level must be an integer >= 1, got {level!r}")
    level = int(level)
    tri, bary, render_tris = render_topology(basis, level)
    mesh = basis.mesh
    render_uv = np.einsum("rk,rkd->rd", bary, mesh.uv[mesh.tris[tri]])
    render_uv[: mesh.n_vertices] = mesh.uv
    phi = basis.eval_local(tri, bary, 0)[:, 0]
    rows = np.repeat(np.arange(len(tri)), 12)
    mat = sp.csr_matrix((phi.ravel(), (rows, basis.element_dofs[tri].ravel())),
                        shape=(len(tri), basis.ndof))
    return render_uv, render_tris, mat


def sample(basis: HCTBasis, coeffs, level: int):
    """Sample the FEM function on the level-s sub-grid of every triangle.

    Parameters
    ----------
    basis : HCTBasis
    coeffs : (ndof,) or (ndof, m) array_like
    level : int
        Sub-grid level s >= 1.

    Returns
    -------
    render_uv : (R, 2) ndarray
    render_tris : (T s**2, 3) ndarray of int64
    values : (R,) or (R, m) ndarray
        E.g. per-vertex displacements (R, 3) in mm for coeffs (ndof, 3).
    """
    c, vector = _coeff_columns(basis, coeffs)
    render_uv, render_tris, mat = sampling_matrix(basis, level)
    values = mat @ c
    return render_uv, render_tris, (values[:, 0] if vector else values)
