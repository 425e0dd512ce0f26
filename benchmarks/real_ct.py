"""Real head CTs through the whole chain: stage times, the 2-minute target, landmark errors.

Run:  .venv/bin/python benchmarks/real_ct.py [--no-record]

For ../shared/real_volumes/vhf_head (512 x 512 x 234 at 1 mm, vertex to shoulders) and
headsq (64 x 64 x 93 at 3.2 x 3.2 x 1.5 mm) it runs ``facefem run`` (every landmark
automatic: vhf_head's closed lips give their corners from the vestibule's air) and prints every
stage's time and the total against the issue's target of 120 s on this machine. The
baseline measured in the same process is the range scan on the whole 512 x 512 grid
(``RangeScanParameters(crop=False)``) against the default scan inside the body's box:
the same surface (the largest range difference is printed), and the ratio of times.
Landmark errors are against the hand-placed reference set. Replaces the section
"## Real CTs" of benchmarks/RESULTS.md.
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import platform
import re
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from pipeline._chain import run_pipeline  # noqa: E402
from pipeline.acquisition import RangeScanParameters, range_scan  # noqa: E402
from pipeline.io import read_volume  # noqa: E402

SHARED = ROOT.parent / "shared" / "real_volumes"
REF = json.loads((ROOT / "tests" / "data" / "vhf_head" / "landmarks_reference.json")
                 .read_text())["landmarks"]
TARGET_S = 120.0


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--no-record", action="store_true")
    args = ap.parse_args()
    lines: list[str] = []

    def out(s: str = "") -> None:
        print(s)
        lines.append(s)

    out("## Real CTs")
    out()
    out("`benchmarks/real_ct.py`")
    out()
    out(f"machine: {platform.machine()}, {platform.python_version()}, "
        f"{datetime.date.today().isoformat()}, load {os.getloadavg()[0]:.1f}")
    out()
    vhf = SHARED / "vhf_head"
    vol = read_volume(vhf)
    t = time.perf_counter()
    base = range_scan(vol, params=RangeScanParameters(crop=False))
    t_base = time.perf_counter() - t
    t = time.perf_counter()
    fast = range_scan(vol)
    t_fast = time.perf_counter() - t
    diff = float(np.abs(base.grid.range_mm - fast.grid.range_mm).max())
    out(f"range scan of vhf_head: whole grid {t_base:.1f} s (baseline), body box {t_fast:.1f} s: "
        f"ratio {t_fast / t_base:.2f}; largest range difference {diff:.2e} mm")
    out()
    with tempfile.TemporaryDirectory() as tmp:
        # every landmark automatic (the closed lips' corners from the vestibule's air)
        runs = {"vhf_head": (vhf, {}),
                "headsq": (SHARED / "headsq" / "quarter.nhdr", {"target_vertices": 4000})}
        for name, (path, kw) in runs.items():
            model = Path(tmp) / name
            t = time.perf_counter()
            summary = run_pipeline(path, model, **kw)
            wall = time.perf_counter() - t
            acq = json.loads((model / "acquisition.json").read_text())
            out(f"### {name}: {summary['face_vertices']} face vertices, "
                f"{summary['springs'].get('main', summary['springs'])} main springs")
            out()
            out("| stage | s |")
            out("|---|---:|")
            for k, v in acq["timings_s"].items():
                if k != "total":
                    out(f"| acquisition: {k} | {v:.2f} |")
            for k in ("tissue", "au_library", "pictures"):
                if k in summary["seconds"]:
                    out(f"| {k} | {summary['seconds'][k]:.2f} |")
            out(f"| **total (wall, incl. reading)** | **{wall:.1f}** |")
            out()
            if name == "vhf_head":
                out(f"against the target of {TARGET_S:.0f} s: {wall / TARGET_S:.2f}")
                lms = acq["landmarks"]
                errs = {k: float(np.linalg.norm(np.subtract(lms[k]["position"], REF[k])))
                        for k in REF if k in lms and lms[k]["source"] == "auto"}
                out("automatic landmarks against the hand-placed set (mm): "
                    + ", ".join(f"{k} {v:.1f}" for k, v in errs.items())
                    + f"; max {max(errs.values()):.1f}")
                out()
    if not args.no_record:
        path = ROOT / "benchmarks" / "RESULTS.md"
        text = path.read_text() if path.exists() else "# Benchmark results\n"
        block = "\n".join(lines) + "\n"
        if "## Real CTs" in text:
            text = re.sub(r"## Real CTs\n.*?(?=\n## |\Z)", block.rstrip("\n") + "\n", text,
                          flags=re.S)
        else:
            text = text.rstrip("\n") + "\n\n" + block
        path.write_text(text)


if __name__ == "__main__":
    main()
