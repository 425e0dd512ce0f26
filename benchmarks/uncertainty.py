"""Benchmark: uncertainty bands, the cost of a sample against one factorisation (#16 item 4).

On a model folder (``--model DIR``; without one ``facefem demo`` is run into a temporary
folder first), in one process: the baseline, one :class:`pipeline.model.FaceSolver`
(assembly + factorisation of the face FEM) of the model as it is, best of 2; then
:func:`pipeline.validation.uncertainty_bands` with ``--samples`` N (default 8) on a
plan: seconds per sample (each: the springs by the series law, assembly, factorisation,
the plan's and the smile's solves, the post-operative muscles) and their ratio to the
baseline, and the bands it found per aesthetic unit.

Run: ``.venv/bin/python benchmarks/uncertainty.py [--model DIR] [--samples N] [--plan P]``;
replaces its section of benchmarks/RESULTS.md.
"""

import argparse
import datetime
import os
import platform
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))
from _common import demo_model_dir, record_section  # noqa: E402

sys.path.insert(0, str(ROOT))

from pipeline.model import FaceSolver, read_model  # noqa: E402
from pipeline.validation import face_units, uncertainty_bands  # noqa: E402
from pipeline.validation._uncertainty_run import _per_unit  # noqa: E402


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model")
    ap.add_argument("--samples", type=int, default=8)
    ap.add_argument("--plan", default="lefort1_advancement")
    args = ap.parse_args()
    folder, keep = demo_model_dir(args.model)
    load = os.getloadavg()[0]
    model = read_model(folder)
    base = float("inf")
    for _ in range(2):
        t = time.perf_counter()
        FaceSolver(model.face, model.tissue)
        base = min(base, time.perf_counter() - t)
    t = time.perf_counter()
    res = uncertainty_bands(model, args.plan, samples=args.samples)
    total = time.perf_counter() - t
    per = res.seconds["per_sample"]
    unit = face_units(model.face)
    post, smile = _per_unit(unit, res.postop), _per_unit(unit, res.smile_band)
    lines = [f"model {folder.name}: {model.face.n_points} face vertices, "
             f"{len(model.tissue.k)} springs; plan {args.plan}, {args.samples} samples",
             f"baseline, one FaceSolver (assembly + factorisation), best of 2: {base:.2f} s",
             f"per sample (springs, assembly, factorisation, plan + smile solves): {per:.2f} s"
             f" = {per / base:.2f}x the baseline; whole run {total:.1f} s",
             "90 % band, mean / max over the unit (mm): post-operative face | smile"]
    for name in post:
        lines.append(f"  {name:12s} {post[name]['band90_mean_mm']:.2f} / "
                     f"{post[name]['band90_max_mm']:.2f} | {smile[name]['band90_mean_mm']:.2f}"
                     f" / {smile[name]['band90_max_mm']:.2f}")
    lines.append(f"load average (1 min) at start {load:.1f}, at end {os.getloadavg()[0]:.1f} "
                 "(2 cores shared)")
    print("\n".join(lines))
    now = datetime.datetime.now(datetime.UTC)
    record_section("## Uncertainty bands", f"`benchmarks/uncertainty.py`, {now:%Y-%m-%d %H:%M} "
                   f"UTC, {platform.machine()}, Python {platform.python_version()}", lines)
    del keep


if __name__ == "__main__":
    main()
