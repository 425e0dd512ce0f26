"""plane_section: the segments lie on the plane and on the mesh; a closed mesh gives a
closed curve whose length converges to the circle's."""

import numpy as np
import pytest

from pipeline.geometry import plane_section

from ._meshes import hull_sphere, uv_sphere


@pytest.mark.parametrize("axis", [0, 1, 2])
def test_section_of_a_sphere_is_its_circle(axis):
    pts, tris = hull_sphere(n=4000, r=10.0)
    x0 = 3.0
    segs = plane_section(pts, tris, x0, axis=axis)
    assert len(segs) > 50
    np.testing.assert_allclose(segs[..., axis], x0, atol=1e-12)
    # chords of a convex polyhedron lie inside the sphere, within its chord sag
    r = np.linalg.norm(np.delete(segs.reshape(-1, 3), axis, axis=1), axis=1)
    expected = np.sqrt(10.0**2 - x0**2)
    assert np.all(r <= expected + 1e-9)
    assert np.all(r > expected - 0.3)
    # a closed curve: every end point is shared by two segments
    ends = np.round(segs.reshape(-1, 3), 9)
    _, counts = np.unique(ends, axis=0, return_counts=True)
    assert np.all(counts == 2)


def test_length_converges_to_the_circumference():
    errors = []
    for n in (12, 24, 48):
        pts, tris = uv_sphere(radius=20.0, n_theta=2 * n, n_phi=n)
        segs = plane_section(pts, tris, 0.0, axis=0)
        length = np.linalg.norm(segs[:, 1] - segs[:, 0], axis=1).sum()
        errors.append(abs(length - 2 * np.pi * 20.0))
    # second order: halving the mesh size quarters the error
    assert errors[1] < errors[0] / 3 and errors[2] < errors[1] / 3


def test_a_plane_that_misses_the_mesh_gives_no_segment():
    pts, tris = uv_sphere()
    assert plane_section(pts, tris, 25.0).shape == (0, 2, 3)
    assert plane_section(pts, tris[:0], 0.0).shape == (0, 2, 3)


def test_two_spheres_cut_through_both_are_two_pieces():
    """section_pieces: each sphere's circle is one piece (its segments share end points),
    the two circles are two."""
    from pipeline.geometry import section_pieces

    pts, tris = hull_sphere(n=2000, r=10.0)
    both = np.concatenate([pts, pts + [30.0, 0.0, 0.0]])
    segs = plane_section(both, np.concatenate([tris, tris + len(pts)]), 2.0, axis=2)
    lab, count = section_pieces(segs)
    assert count == 2 and lab.shape == (len(segs),)
    left = segs[:, 0, 0] < 15.0
    assert len(set(lab[left])) == 1 and len(set(lab[~left])) == 1
    assert set(lab[left]) != set(lab[~left])
    lab, count = section_pieces(np.zeros((0, 2, 2)))
    assert count == 0 and len(lab) == 0
