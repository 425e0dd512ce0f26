"""Closed test meshes with known geometry, outward winding."""

from __future__ import annotations

import numpy as np
from scipy.spatial import ConvexHull


def uv_sphere(radius=20.0, n_theta=24, n_phi=12):
    """A latitude-longitude sphere: (P, 3) points on the sphere, (T, 3) triangles."""
    th = np.linspace(0, 2 * np.pi, n_theta, endpoint=False)
    ph = np.linspace(0, np.pi, n_phi + 1)[1:-1]
    pts = [[0, 0, radius]]
    for p in ph:
        for t in th:
            pts.append([radius * np.sin(p) * np.cos(t), radius * np.sin(p) * np.sin(t),
                        radius * np.cos(p)])
    pts.append([0, 0, -radius])
    pts = np.array(pts)
    tris = []
    for j in range(n_theta):
        tris.append([0, 1 + j, 1 + (j + 1) % n_theta])
    for i in range(n_phi - 2):
        for j in range(n_theta):
            a, b = 1 + i * n_theta + j, 1 + i * n_theta + (j + 1) % n_theta
            tris += [[a, a + n_theta, b], [b, a + n_theta, b + n_theta]]
    last = len(pts) - 1
    base = 1 + (n_phi - 2) * n_theta
    for j in range(n_theta):
        tris.append([base + j, last, base + (j + 1) % n_theta])
    return pts, np.array(tris)


def hull_sphere(n=2000, r=10.0, seed=0):
    """The convex hull of ``n`` random points on a sphere of radius ``r``."""
    rng = np.random.default_rng(seed)
    p = rng.normal(size=(n, 3))
    p = r * p / np.linalg.norm(p, axis=1, keepdims=True)
    t = ConvexHull(p).simplices
    cross = np.cross(p[t[:, 1]] - p[t[:, 0]], p[t[:, 2]] - p[t[:, 0]])
    flip = np.einsum("ij,ij->i", cross, p[t].mean(1)) < 0
    t[flip] = t[flip][:, ::-1]
    return p, t
