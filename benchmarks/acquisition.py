"""Acquisition benchmark: stage times on the full phantom, and the seed paper's figure-5
claim as a measurement (adaptive vs regular reduction at equal vertex count).

Run:  .venv/bin/python benchmarks/acquisition.py [--size full|small] [--no-record]

Prints each stage's time and its share of the whole acquisition, the accuracy
against the phantom's ground truth, and RMS / Hausdorff distances of the
adaptive and the regular mesh to the full-resolution surface with their ratio
(the baseline is the regular mesh, measured in the same run). Appends the
results to benchmarks/RESULTS.md under "## Acquisition" (replacing that section).
"""

from __future__ import annotations

import argparse
import datetime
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

from pipeline.acquisition import (  # noqa: E402
    check_uv_triangulation,
    regular_reduction,
    run_acquisition,
    surface_deviation,
)
from pipeline.acquisition._stages import reduce_face  # noqa: E402
from pipeline.pictures import render_face_and_skull  # noqa: E402
from sample_volumes import make_phantom  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--size", default="full", choices=("full", "small"))
    ap.add_argument("--vertices", type=int, nargs="*", default=[20000, 5000])
    ap.add_argument("--no-record", action="store_true")
    args = ap.parse_args()

    t = time.perf_counter()
    ph = make_phantom(args.size, seed=0)
    t_phantom = time.perf_counter() - t
    fid = ph.truth["fiducials"]
    lines = []

    def out(s: str = "") -> None:
        print(s)
        lines.append(s)

    with tempfile.TemporaryDirectory() as tmp:
        res = run_acquisition(
            ph.ct, out_dir=tmp, cryo=ph.cryo, labels=ph.labels,
            fiducials=(np.array(fid["ct"]), np.array(fid["cryo"])),
            target_vertices=args.vertices[0], picture=render_face_and_skull,
        )
    tim = res.timings
    total = tim["total"]
    voxel = min(ph.ct.spacing)
    out(f"phantom {args.size}: CT {ph.ct.shape} at {voxel:g} mm, cryo {ph.cryo.array.shape[:3]} "
        f"(made in {t_phantom:.1f} s, not counted: a fixed workload, 12.2 s on a quiet "
        f"machine, so it shows the machine's load)")
    out(f"load average (1 min) {os.getloadavg()[0]:.1f} (2 cores shared)")
    out(f"machine: {platform.machine()}, {platform.python_version()}, "
        f"{datetime.date.today().isoformat()}")
    out("")
    out("| stage | time (s) | share of total |")
    out("|---|---:|---:|")
    for k, v in tim.items():
        if k != "total":
            out(f"| {k} | {v:.2f} | {v / total:.0%} |")
    out(f"| **total** | **{total:.2f}** | 100% |")
    out("")
    d_face = ph.skin_distance(res.face_full.points)
    d_skull = ph.bone_distance(res.skull.points)
    truth = ph.truth["landmarks"]
    lm = res.face_full.field_data["landmarks"]
    errs = {k: float(np.linalg.norm(np.subtract(d["position"], truth[k]))) for k, d in lm.items()}
    out("accuracy against the phantom's ground truth:")
    out(f"- registration: max fiducial residual {res.registration.residuals_mm.max():.2e} mm")
    out(f"- face (cryosection range scan, full resolution, {res.face_full.n_points} vertices): "
        f"RMS distance to the true skin {np.sqrt(np.mean(d_face**2)):.3f} mm "
        f"({np.sqrt(np.mean(d_face**2)) / voxel:.2f} voxel), max {np.abs(d_face).max():.2f} mm")
    out(f"- skull: RMS distance to the true bone {np.sqrt(np.mean(d_skull**2)):.3f} mm "
        f"({np.sqrt(np.mean(d_skull**2)) / voxel:.2f} voxel)")
    out("- landmarks (mm): " + ", ".join(f"{k} {v:.1f}" for k, v in errs.items()))
    mouth = res.face.field_data.get("mouth", {})
    if mouth.get("split"):
        out(f"- lips split along the lip line: {len(mouth['path_vertices'])} vertices, "
            f"{mouth['length_mm']:.1f} mm from corner to corner")
    missing = sorted(set(truth) - set(lm))
    if missing:
        out(f"- not detected (need a landmark file): {', '.join(missing)}")
    out("")
    out("figure 5 (seed paper): distance of the reduced meshes to the full-resolution surface")
    out("")
    out("| vertices | mesh | RMS (mm) | Hausdorff (mm) | min angle (deg) | angles < 10 deg |")
    out("|---:|---|---:|---:|---:|---:|")
    full = res.face_full
    for n in args.vertices:
        ada, qa = reduce_face(res.scan, full, n)
        reg = regular_reduction(res.scan.grid, full, n)
        qr = check_uv_triangulation(reg)
        da, dr = surface_deviation(full, ada), surface_deviation(full, reg)
        out(f"| {ada.n_points} | adaptive | {da['rms']:.4f} | {da['hausdorff']:.3f} | "
            f"{qa['min_angle']:.1f} | {qa['n_below_10deg']} |")
        out(f"| {reg.n_points} | regular | {dr['rms']:.4f} | {dr['hausdorff']:.3f} | "
            f"{qr['min_angle']:.1f} | {qr['n_below_10deg']} |")
        out(f"| | ratio adaptive/regular | {da['rms'] / dr['rms']:.2f} | "
            f"{da['hausdorff'] / dr['hausdorff']:.2f} | | |")
    if res.warnings:
        out("")
        out("warnings: " + "; ".join(res.warnings))
    if not args.no_record:
        _record(lines)


def _record(lines: list[str]) -> None:
    path = ROOT / "benchmarks" / "RESULTS.md"
    text = path.read_text() if path.exists() else "# Benchmark results\n"
    section = "## Acquisition\n\n`benchmarks/acquisition.py`\n\n" + "\n".join(lines) + "\n"
    pat = re.compile(r"^## Acquisition\n.*?(?=^## |\Z)", re.S | re.M)
    if pat.search(text):
        text = pat.sub(section + "\n", text)
    else:
        text = text.rstrip("\n") + "\n\n" + section
    path.write_text(text)


if __name__ == "__main__":
    main()
