"""A small synthetic head for the surgery tests (no acquisition or tissue stage needed).

Skull: cranium + maxilla (segment 0) and a mandible with rami and condyles
(segment 1), marching cubes of analytic signed distances at 2 mm. Face: a
cylinder sector (radius 85 mm about the z axis, the range scan's geometry)
with u = R theta, v = z, a regular (u, v) grid. Springs: one per face node
to its nearest bone vertex; k = 2 N/mm, alpha = 1 N/mm, beta = 5 N mm.

``phantom_model``: the small sample phantom through the real acquisition and
tissue stages, a model folder (once per session).
"""

from __future__ import annotations

import numpy as np
import pytest

CONDYLES = {"left": [45.0, -5.0, -25.0], "right": [-45.0, -5.0, -25.0]}
R_FACE = 85.0


def _ellipsoid(p, c, r):
    q = (p - np.asarray(c)) / np.asarray(r)
    return (np.linalg.norm(q, axis=-1) - 1.0) * min(r)


def _capsule(p, a, b, r):
    a, b = np.asarray(a, float), np.asarray(b, float)
    ab = b - a
    t = np.clip(((p - a) @ ab) / (ab @ ab), 0, 1)
    return np.linalg.norm(p - (a + t[..., None] * ab), axis=-1) - r


def skull_sdf(p):
    return np.minimum(_ellipsoid(p, (0, 0, 20), (60, 70, 55)),
                      _ellipsoid(p, (0, -55, -40), (30, 18, 12)))


def mandible_sdf(p):
    d = _ellipsoid(p, (0, -50, -75), (38, 22, 12))
    for s in (1, -1):
        d = np.minimum(d, _capsule(p, (s * 36, -32, -75), (s * 45, -5, -27), 5.0))
        d = np.minimum(d, _ellipsoid(p, (s * 45, -5, -25), (8, 5, 5)))
    return d


def make_skull(h=2.0):
    from skimage.measure import marching_cubes

    xs = np.arange(-75, 75 + h, h)
    ys = np.arange(-95, 80 + h, h)
    zs = np.arange(-100, 85 + h, h)
    grid = np.stack(np.meshgrid(xs, ys, zs, indexing="ij"), -1)
    ds, dm = skull_sdf(grid), mandible_sdf(grid)
    d = np.minimum(ds, dm)
    verts, faces, _, _ = marching_cubes(d, 0.0, spacing=(h, h, h))
    verts = verts + np.array([xs[0], ys[0], zs[0]])
    seg = (mandible_sdf(verts) < skull_sdf(verts)).astype(np.int64)
    return verts, faces.astype(np.int64), seg


def make_face(nu=34, nv=44, theta_max_deg=55.0, z0=-100.0, z1=60.0):
    theta_max = np.deg2rad(theta_max_deg)
    u = np.linspace(-R_FACE * theta_max, R_FACE * theta_max, nu)
    v = np.linspace(z0, z1, nv)
    uu, vv = np.meshgrid(u, v, indexing="xy")
    uv = np.stack([uu.ravel(), vv.ravel()], 1)
    th = uv[:, 0] / R_FACE
    pts = np.stack([R_FACE * np.sin(th), -R_FACE * np.cos(th), uv[:, 1]], 1)
    tris = []
    for j in range(nv - 1):
        for i in range(nu - 1):
            a, b, c, d = j * nu + i, j * nu + i + 1, (j + 1) * nu + i, (j + 1) * nu + i + 1
            tris += [(a, b, d), (a, d, c)]  # CCW in (u, v)
    lm = {}
    for name, z in (("forehead", 40.0), ("nasion", 10.0), ("subnasale", -30.0),
                    ("labrale_superius", -42.0), ("stomion", -52.0),
                    ("labrale_inferius", -60.0), ("pogonion", -75.0), ("menton", -90.0)):
        lm[name] = [0.0, -R_FACE, z]
    return pts, uv, np.array(tris, np.int64), lm


class Head:
    def __init__(self):
        from scipy.spatial import cKDTree

        from pipeline.model import SoftTissue, Surface

        self.skull_points, self.skull_tris, self.skull_seg = make_skull()
        pts, uv, tris, lm = make_face()
        self.face = Surface(pts, tris, uv, landmarks=lm)
        # springs: node -> nearest bone vertex, but only bone behind the node
        tree = cKDTree(self.skull_points)
        _, idx = tree.query(pts)
        anchor = self.skull_points[idx]
        self.tissue = SoftTissue(anchor=anchor, point=pts, point_uv=uv,
                                   k=np.full(len(pts), 2.0), segment=self.skull_seg[idx],
                                   alpha=1.0, beta=5.0, boundary=np.zeros(len(pts), bool),
                                   node=np.arange(len(pts)))
        self.condyles = CONDYLES
        self._solver = None

    def solver(self):
        from pipeline.model import FaceSolver

        if self._solver is None:
            self._solver = FaceSolver(self.face, self.tissue, use_boundary=False)
        return self._solver

    def run(self, plan, **kw):
        from pipeline import surgery as S

        kw.setdefault("solver", self.solver())
        kw.setdefault("check_collisions", False)  # tested on their own (test_simulate)
        return S.simulate_surgery(self.face, self.skull_points, self.skull_tris, self.skull_seg,
                                  self.tissue, plan, condylar_axis=self.condyles, **kw)


@pytest.fixture(scope="session")
def head():
    return Head()
