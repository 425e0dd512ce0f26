"""The condyles of a mandible cut below them, traced up the rami (``trace_condyles``),
against the phantom's analytic condyle centres, and how a model finds its hinge with it.

The phantom's skull comes from its CT by the acquisition's skull stage with the reference
labels; its mandible is then cut 3 mm above the stomion, as the acquisition proposes for
a jaw it cannot separate: the condyles become skull. (The real scans' traced axes are
checked in tests/chain/test_headsq_chain.py.)
"""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.errors import InputError
from pipeline.model import Surface, find_condylar_axis, trace_condyles


def _cut_at_the_occlusal_level(skull, stomion) -> np.ndarray:
    seg = np.asarray(skull.point_data["segment"]).astype(int).copy()
    seg[(seg == 1) & (skull.points[:, 2] > stomion[2] + 3.0)] = 0
    return seg


def _skull_and_truth(size):
    from pipeline.acquisition import skull_surface
    from sample_volumes import make_phantom

    ph = make_phantom(size, seed=0)
    s = skull_surface(ph.ct, labels=ph.labels)
    return s, ph.truth


@pytest.fixture(scope="module")
def small():
    return _skull_and_truth("small")


def _errors(axis, truth):
    return [float(np.linalg.norm(np.subtract(axis[k], truth["condylar_axis"][k])))
            for k in ("left", "right")]


def test_small_phantom_condyles_within_4_mm(small):
    """3 mm voxels: the 3 mm joint space is one voxel, the head meets its fossa a voxel
    early (measured 3.6-3.7 mm)."""
    s, truth = small
    seg = _cut_at_the_occlusal_level(s, np.asarray(truth["landmarks"]["stomion"]))
    assert not np.any(seg[s.points[:, 2] > truth["landmarks"]["stomion"][2] + 3.0] == 1)
    axis, trace = trace_condyles(s.points, s.triangles, seg)
    assert max(_errors(axis, truth)) < 4.0, axis
    for side in ("left", "right"):
        assert trace[side]["stop"] == "skull base"
        assert trace[side]["rise_mm"] > 15.0


@pytest.mark.slow
def test_full_phantom_condyles_within_1_5_mm():
    """1 mm voxels (measured 0.8-1.0 mm)."""
    s, truth = _skull_and_truth("full")
    seg = _cut_at_the_occlusal_level(s, np.asarray(truth["landmarks"]["stomion"]))
    axis, _ = trace_condyles(s.points, s.triangles, seg)
    assert max(_errors(axis, truth)) < 1.5, axis


def test_a_model_cut_below_its_condyles_gets_the_traced_hinge(small):
    s, truth = small
    seg = _cut_at_the_occlusal_level(s, np.asarray(truth["landmarks"]["stomion"]))
    skull = Surface(s.points, s.triangles, point_data={"segment": seg},
                    field_data={"skull": {"mandible_from": "cut"}})
    warnings: list[str] = []
    axis, source = find_condylar_axis(None, skull, seg, warnings)
    assert source == "traced up the rami above the mandible cut"
    assert max(_errors(axis, truth)) < 4.0
    assert len(warnings) == 1 and "traced up the rami" in warnings[0]
    assert "condylar_axis.json" in warnings[0]
    # nothing above the cut (the rami end there): tracing fails, the hinge falls back to
    # the mandible's top, and the warning says both
    low = s.points[:, 2] <= truth["landmarks"]["stomion"][2] + 3.0
    keep = low[s.triangles].all(1)
    stub = Surface(s.points, s.triangles[keep], point_data={"segment": seg},
                   field_data={"skull": {"mandible_from": "cut"}})
    warnings = []
    axis, source = find_condylar_axis(None, stub, seg, warnings)
    assert source == "detected on the mandible mesh, on its cut"
    assert "tracing them up the rami failed" in warnings[0]
    assert "no ramus standing free" in warnings[0]


def test_no_mandible_is_refused():
    pts = np.random.default_rng(0).normal(size=(50, 3))
    with pytest.raises(InputError, match="no mandible vertices"):
        trace_condyles(pts, np.array([[0, 1, 2]]), np.zeros(50, int))
