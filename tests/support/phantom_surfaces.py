"""Analytic phantom surfaces for the muscle and FACS tests (no CT, no acquisition).

The skin and the bones of ``sample_volumes``' HeadModel are ray-cast from a
vertical axis (the range scan's cylinder): u = R theta, v = z, a regular
(u, v) grid triangulated into a planar mesh.
"""

from __future__ import annotations

import numpy as np

AXIS_Y = -30.0
R_MEAN = 80.0


def _cast(field, theta, z, r_max=160.0, step=2.0, iters=12):
    """Outermost zero of field along rays from the axis; (n_z, n_th) radii (nan: no hit)."""
    from sample_volumes import _sdf as S

    th, zz = np.meshgrid(theta, z)
    d = np.stack([np.sin(th), -np.cos(th), np.zeros_like(th)], -1).reshape(-1, 3)
    base = np.stack([np.zeros_like(th), np.full_like(th, AXIS_Y), zz], -1).reshape(-1, 3)
    radii = np.arange(r_max, 0, -step)
    hit = np.full(len(d), np.nan)
    prev = None
    for r in radii:
        f = np.asarray(field(S.PointEvaluator(base + r * d)), float)
        if prev is not None:
            new = np.isnan(hit) & (prev > 0) & (f <= 0)
            hit[new] = r
        prev = f
    ok = ~np.isnan(hit)
    lo, hi = hit[ok].copy(), hit[ok] + step  # f(lo) <= 0 < f(hi)
    b, dd = base[ok], d[ok]
    for _ in range(iters):
        mid = 0.5 * (lo + hi)
        f = np.asarray(field(S.PointEvaluator(b + mid[:, None] * dd)), float)
        inside = f <= 0
        lo = np.where(inside, mid, lo)
        hi = np.where(inside, hi, mid)
    hit[ok] = 0.5 * (lo + hi)
    pts = base + hit[:, None] * d
    return hit.reshape(th.shape), pts.reshape(th.shape + (3,))


def grid_mesh(nz, nt):
    """Two triangles per grid cell, diagonals mirrored about the middle column, so the mesh
    of an x-symmetric surface is itself mirror-symmetric."""
    idx = np.arange(nz * nt).reshape(nz, nt)
    a, b = idx[:-1, :-1], idx[:-1, 1:]
    c, d = idx[1:, :-1], idx[1:, 1:]
    right = (np.arange(nt - 1) >= (nt - 1) // 2)[None, :].repeat(nz - 1, 0)
    t1 = np.where(right[..., None], np.stack([a, b, d], -1), np.stack([a, b, c], -1))
    t2 = np.where(right[..., None], np.stack([a, d, c], -1), np.stack([b, d, c], -1))
    return np.concatenate([t1.reshape(-1, 3), t2.reshape(-1, 3)])


def phantom_surfaces(asymmetry=0.0, n_theta=81, n_z=76, theta_deg=80.0, z_range=(-112.0, 40.0),
                     bone_z=(-112.0, 90.0)):
    """(face_points, face_tris, face_uv, bone_points, bone_tris, bone_segment, model)."""
    from sample_volumes._anatomy import HeadModel

    model = HeadModel(asymmetry=asymmetry)
    th = np.radians(np.linspace(-theta_deg, theta_deg, n_theta))
    z = np.linspace(*z_range, n_z)
    r, p = _cast(model.skin, th, z)
    if np.isnan(r).any():
        raise RuntimeError("phantom skin ray cast missed")
    if asymmetry == 0.0:
        # exact mirror symmetry (the float32 distance fields differ by ulps between sides,
        # which can move a grazing ray's hit): copy the left half (theta > 0) to the right
        half = n_theta // 2
        p[:, :half] = p[:, ::-1][:, :half] * [-1, 1, 1]
        p[:, half, 0] = 0.0
    tris = grid_mesh(n_z, n_theta)
    uv = np.stack(np.meshgrid(R_MEAN * th, z), -1).reshape(-1, 2)
    # faces in the grid are (z up, theta right); winding a,b,d gives normals ... fix below
    pts = p.reshape(-1, 3)
    n = np.cross(pts[tris[:, 1]] - pts[tris[:, 0]], pts[tris[:, 2]] - pts[tris[:, 0]])
    outward = np.sum(n * (pts[tris].mean(1) - [0, AXIS_Y, 0] * np.array([0, 1, 0])), 1)
    if np.median(outward) < 0:
        tris = tris[:, [0, 2, 1]]
    zb = np.linspace(*bone_z, int(n_z * (bone_z[1] - bone_z[0]) / (z_range[1] - z_range[0])))
    bones_p, bones_t, seg = [], [], []
    off = 0
    for label, field in ((0, model.skull), (1, model.mandible)):
        rb, pb = _cast(field, th, zb)
        ok = ~np.isnan(rb).ravel()
        bt = grid_mesh(len(zb), n_theta)
        bt = bt[ok[bt].all(1)]
        bp = pb.reshape(-1, 3)
        bp = np.where(ok[:, None], bp, 0.0)
        nb = np.cross(bp[bt[:, 1]] - bp[bt[:, 0]], bp[bt[:, 2]] - bp[bt[:, 0]])
        ctr = bp[bt].mean(1)
        radial = ctr - np.array([0.0, AXIS_Y, 0.0])
        radial[:, 2] = 0
        if np.median(np.sum(nb * radial, 1)) < 0:
            bt = bt[:, [0, 2, 1]]
        used = np.unique(bt)
        remap = -np.ones(len(bp), np.int64)
        remap[used] = np.arange(len(used)) + off
        bones_p.append(bp[used])
        bones_t.append(remap[bt])
        seg.append(np.full(len(used), label))
        off += len(used)
    return (pts, tris, uv, np.concatenate(bones_p), np.concatenate(bones_t),
            np.concatenate(seg), model)
