"""The output-folder comparison that proves a refactor left the demo's outputs alone."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import numpy as np

from pipeline.io import write_vtp

_SPEC = importlib.util.spec_from_file_location(
    "compare_outputs", Path(__file__).resolve().parent / "support" / "compare_outputs.py")
cmp = importlib.util.module_from_spec(_SPEC)
_SPEC.loader.exec_module(cmp)


def _folder(root: Path, *, bump: float = 0.0, seconds: float = 1.0) -> Path:
    root.mkdir()
    pts = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0.0]])
    write_vtp(pts, root / "face.vtp", triangles=np.array([[0, 1, 2]]),
              point_data={"AU12": np.array([[0, 0, 1.0], [0, 0, 2.0], [0, 0, 3.0 + bump]])})
    (root / "run.json").write_text(json.dumps({"model_dir": str(root), "face_vertices": 3,
                                               "seconds": {"total": seconds}}))
    return root


def test_identical_runs_agree_though_times_and_folders_differ(tmp_path):
    a = _folder(tmp_path / "a", seconds=1.0)
    b = _folder(tmp_path / "b", seconds=7.5)
    assert cmp.compare_folders(a, b) == {}
    assert cmp.main([str(a), str(b)]) == 0


def test_a_changed_array_value_is_found_and_named(tmp_path):
    a = _folder(tmp_path / "a")
    b = _folder(tmp_path / "b", bump=1e-6)
    res = cmp.compare_folders(a, b)
    assert list(res) == ["face.vtp"] and "point.AU12" in res["face.vtp"][0]
    assert cmp.compare_folders(a, b, atol=1e-5) == {}  # within a stated tolerance
    (b / "extra.csv").write_text("x\n")
    assert cmp.compare_folders(a, b)["extra.csv"] == ["only in new"]
    assert cmp.main([str(a), str(b)]) == 1
