"""Cut regions: a convex cut and a union of them, and their JSON round trip."""

import numpy as np
import pytest

from pipeline.errors import InputError
from pipeline.geometry import Cut, CutUnion, HalfSpace, cut_from_json


def _box(name, lo, hi):
    """The open box lo < x < hi as a cut (plane: x > lo_x; bounds: the other five faces)."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    faces = [HalfSpace(lo, e) for e in np.eye(3)] + [HalfSpace(hi, -e) for e in np.eye(3)]
    return Cut(name, "skull", faces[0], "mandible", bounds=tuple(faces[1:]))


def test_union_depth_is_the_largest_of_its_parts_and_round_trips():
    a, b = _box("a", [0, 0, 0], [10, 10, 10]), _box("b", [20, 0, 0], [30, 4, 4])
    u = CutUnion("jaw", (a, b))
    q = np.array([[5.0, 5, 5], [25, 2, 2], [15, 5, 5], [25, 8, 2], [9.5, 5, 5]])
    np.testing.assert_allclose(u.depth(q), [5.0, 2.0, -5.0, -4.0, 0.5])
    assert u.inside(q).tolist() == [True, True, False, False, True]
    assert (u.segment, u.positive, u.negative) == ("skull", "mandible", None)
    back = cut_from_json(u.to_json())
    assert isinstance(back, CutUnion) and [c.name for c in back.parts] == ["a", "b"]
    rng = np.random.default_rng(3)
    p = rng.uniform(-5, 35, (2000, 3))
    np.testing.assert_array_equal(back.depth(p), u.depth(p))
    one = cut_from_json(a.to_json())
    assert isinstance(one, Cut) and np.array_equal(one.depth(p), a.depth(p))


def test_a_union_of_cuts_into_different_segments_is_refused():
    a = _box("a", [0, 0, 0], [1, 1, 1])
    b = Cut("b", "skull", HalfSpace([0, 0, 0], [0, 0, 1]), "maxilla")
    with pytest.raises(InputError, match="cut union 'x': its parts cut different segments"):
        CutUnion("x", (a, b))
    with pytest.raises(InputError, match="has no part"):
        CutUnion("x", ())
