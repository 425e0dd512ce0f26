"""Benchmark: ParaView slider latency of the expression editor and live surgery (#13).

On the demo's 20k-vertex face (the full phantom's model, built once here unless
``--model DIR`` is given): the time from a slider change (a property set) to the
updated output (``UpdatePipeline``) of the FaceFEM expression editor, in
Debian's ParaView 5.11 (pvpython), against the composition bound of the same
fields measured in the same process (``AULibrary.compose`` of the same weights;
the editor adds building the output polydata and ParaView's pipeline); the same
for a segment slider of the live surgery against ``LiveSurgery.compose``. Target
under 50 ms each.

Run: ``.venv/bin/python benchmarks/paraview_sliders.py [--model DIR]``; replaces its
section of benchmarks/RESULTS.md.
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import platform
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))
from _common import record_section  # noqa: E402

PLUGIN = ROOT / "plugins" / "facefem_paraview.py"
SHIM = ROOT / "plugins" / "pv511_shim"

SCRIPT = """
import json, statistics, sys, time
from paraview.simple import *
LoadPlugin(sys.argv[1], ns=globals())
from pipeline.facs import AULibrary
r = FaceFEMmodelreader(FileName=sys.argv[2])
e = FaceFEMexpressioneditor(Input=r)
e.UpdatePipeline()  # the library is memory-mapped on the first update
lib = AULibrary.load(sys.argv[3])
slider, bound = [], []
for i in range(40):
    w = 0.5 + 0.5 * ((i % 7) / 6.0)
    t0 = time.perf_counter()
    e.AU12L = w
    e.UpdatePipeline()
    slider.append(time.perf_counter() - t0)
    t0 = time.perf_counter()
    lib.compose({"12L": w})
    bound.append(time.perf_counter() - t0)
emo = []
for i in range(20):
    t0 = time.perf_counter()
    e.Happiness = 0.3 + 0.03 * i
    e.UpdatePipeline()
    emo.append(time.perf_counter() - t0)
s = FaceFEMlivesurgery(Input=r, Osteotomies="lefort1+bsso")
t0 = time.perf_counter()
s.UpdatePipeline()  # reads the model, factorises, computes the unit fields
first = time.perf_counter() - t0
from pipeline.surgery import LiveSurgery
live = s.GetClientSideObject().session(json.loads(servermanager.Fetch(r).GetFieldData()
                                       .GetAbstractArray("facefem_model").GetValue(0))["folder"])
seg, seg_bound = [], []
for i in range(40):
    t = -1.0 - 4.0 * ((i % 7) / 6.0)
    t0 = time.perf_counter()
    s.MandibleBodyTy = t
    s.UpdatePipeline()
    seg.append(time.perf_counter() - t0)
    live.set_move("mandible_body", translation_mm=(0.0, t, 0.0))
    t0 = time.perf_counter()
    live.compose(live.coefficients())
    seg_bound.append(time.perf_counter() - t0)
n = servermanager.Fetch(e).GetNumberOfPoints()
print("RESULT" + json.dumps({"slider_ms": 1e3 * statistics.median(slider[5:]),
                             "slider_max_ms": 1e3 * max(slider[5:]),
                             "bound_ms": 1e3 * statistics.median(bound[5:]),
                             "emotion_ms": 1e3 * statistics.median(emo[5:]),
                             "render_vertices": n, "fields": len(lib.names),
                             "segment_ms": 1e3 * statistics.median(seg[5:]),
                             "segment_max_ms": 1e3 * max(seg[5:]),
                             "segment_bound_ms": 1e3 * statistics.median(seg_bound[5:]),
                             "live_first_s": first,
                             "face_vertices": live.model.face.n_points}))
"""


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", help="a model folder with an AU library (default: build the "
                                    "full phantom's)")
    args = ap.parse_args()
    exe = shutil.which("pvpython")
    if exe is None:
        sys.exit("pvpython not found (Debian package paraview)")
    tmp = tempfile.TemporaryDirectory(prefix="facefem_pv_bench_")
    model = Path(args.model) if args.model else None
    if model is None:
        sys.path.insert(0, str(ROOT))
        from pipeline._chain import run_pipeline
        from sample_volumes import make_phantom, write_phantom

        ph = write_phantom(make_phantom("full", seed=0), Path(tmp.name) / "phantom")
        model = Path(tmp.name) / "model"
        run_pipeline(ph["ct"], model, labels_path=ph["labels"], condylar_axis_path=ph["truth"],
                     pictures=False)
    from pipeline.model import manifest_of

    script = Path(tmp.name) / "bench.py"
    script.write_text(SCRIPT)
    env = {**os.environ, "PYTHONPATH": f"{SHIM}{os.pathsep}{ROOT}"}
    proc = subprocess.run([exe, "--force-offscreen-rendering", str(script), str(PLUGIN),
                           str(manifest_of(model)), str(model / "au_library.fau")],
                          capture_output=True, text=True, env=env, timeout=900)
    lines = [ln for ln in proc.stdout.splitlines() if ln.startswith("RESULT")]
    if proc.returncode or not lines:
        sys.exit(proc.stdout + proc.stderr)
    r = json.loads(lines[0][len("RESULT"):])
    out = [
        f"expression editor in pvpython (ParaView 5.11), {r['render_vertices']} render vertices, "
        f"{r['fields']} fields:",
        f"  AU slider change -> updated output: median {r['slider_ms']:.1f} ms, max "
        f"{r['slider_max_ms']:.1f} ms (target < 50 ms)",
        f"  emotion slider: median {r['emotion_ms']:.1f} ms",
        f"  composition bound of the same fields (AULibrary.compose, same process): "
        f"{r['bound_ms']:.2f} ms; slider / bound = {r['slider_ms'] / r['bound_ms']:.1f}x",
        f"live surgery (Le Fort I + BSSO), {r['face_vertices']} face vertices:",
        f"  first update (read, factorise, unit fields): {r['live_first_s']:.1f} s",
        f"  segment slider change -> updated output: median {r['segment_ms']:.1f} ms, max "
        f"{r['segment_max_ms']:.1f} ms (target < 50 ms)",
        f"  composition bound of the same fields (LiveSurgery.compose, same process): "
        f"{r['segment_bound_ms']:.2f} ms; slider / bound = "
        f"{r['segment_ms'] / r['segment_bound_ms']:.1f}x",
    ]
    print("\n".join(out))
    head = "## ParaView sliders (expression editor, live surgery)"
    stamp = (f"{datetime.datetime.now(datetime.UTC):%Y-%m-%d %H:%M} UTC, "
             f"{platform.processor() or platform.machine()}, pvpython")
    record_section(head, stamp, out)
    tmp.cleanup()


if __name__ == "__main__":
    main()
