"""Benchmark: AU library precompute and real-time expression composition (issue 6).

1. Precompute on the full phantom (a 20,000-vertex face FEM, about 80k render
   vertices at level 2): the model folder is built once (``run_pipeline``, or
   ``--model DIR`` reuses one), then the stage the CLI and the demo call,
   ``pipeline.facs.run_au_library(model_dir)`` (read the model, assemble,
   factorise, place the muscles, forces, one block solve for every muscle and
   jaw opening, the calibration, sampling, the units and emotions as
   combinations, and writing every output file), is timed per stage
   (from its progress messages), best of three runs (all three printed).
   Baselines measured in the same run: the Cholesky factorisation of the same
   stiffness matrix, one plain block solve with as many right-hand sides, and
   one with a load per AU unit (the previous path). Targets: the whole library
   in under 10 s (issue 6), under 5 s (issue 18). The library's render files
   (LZ4-compressed) are also written by a bare VTK writer, for what
   ``pipeline.io``'s atomic writing adds.
2. Composition on a 20k-vertex render mesh with all AU units and emotions
   (synthetic float32 fields, single core): the full path ``compose(aus,
   emotions)`` (name expansion + matvec + rest shape), the real-time path
   ``compose_vector(w, out)`` and the bound, one plain BLAS matrix-vector
   product over the same stacked fields, measured in the same run. Targets: at
   least 5,000 compositions per second, within 1.5x of the bound.

Run: ``.venv/bin/python benchmarks/composition.py [--model DIR]`` (about 3-4
minutes with the model build); replaces its section of benchmarks/RESULTS.md.
"""

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"  # single core, before numpy is imported

import datetime  # noqa: E402
import platform  # noqa: E402
import shutil  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))
from _common import best_rate, record_section  # noqa: E402

sys.path.insert(0, str(ROOT))

from pipeline import facs as F  # noqa: E402
from pipeline import muscles as M  # noqa: E402


def _stamped_build(model_dir):
    """Run the chain's library stage; seconds per progress stage, and the library."""
    from pipeline.facs import run_au_library

    stamps = []
    t0 = time.perf_counter()
    lib = run_au_library(model_dir, progress=lambda f, m: stamps.append(
        (time.perf_counter(), m)))
    total = time.perf_counter() - t0
    groups = {"reading the model": "read",
              "assembling and factorising the face FEM": "assemble+factorise",
              "placing muscles": "placement", "muscle fibres and forces": "forces",
              "muscle forces": "load vectors", "load vectors": "load vectors",
              "FEM solve": "solve", "sampling": "sampling+emotions",
              "writing muscles_preview.vtp": "write preview",
              "writing au_library.fau": "write .fau", "writing au_library.vtp": "write .vtp",
              "writing emotions": "write emotions",
              "writing expressions.json": "write expressions.json"}
    sec: dict[str, float] = {}
    for (t, m), (t_next, _) in zip(stamps, stamps[1:] + [(t0 + total, "")], strict=True):
        key = groups.get(m, "other")
        sec[key] = sec.get(key, 0.0) + t_next - t
    return total, sec, lib


def _write_lz4(lib, folder):
    """The library's .vtp and the emotion files by a bare VTK writer (LZ4), not atomically."""
    from vtkmodules.vtkIOXML import vtkXMLPolyDataWriter

    from pipeline.io import polydata_from_arrays

    def write(pts, path, pd):
        w = vtkXMLPolyDataWriter()
        w.SetInputData(polydata_from_arrays(pts, triangles=lib.triangles, point_data=pd))
        w.SetCompressorTypeToLZ4()
        w.SetDataModeToAppended()
        w.EncodeAppendedDataOff()
        w.SetFileName(str(path))
        w.Write()
        return path.stat().st_size

    t0 = time.perf_counter()
    pd = dict(lib.named_fields())
    pd["u"], pd["v"] = lib.uv[:, 0], lib.uv[:, 1]
    size = write(lib.x0, folder / "lib.vtp", pd)
    for e in ["rest", *F.EMOTIONS]:
        pts = lib.compose(emotions=None if e == "rest" else {e: 1.0}).astype(np.float64)
        size += write(pts, folder / f"{e}.vtp",
                      {"displacement": (pts - lib.x0).astype(np.float32)})
    return time.perf_counter() - t0, size


def precompute(model_dir=None):
    import tempfile

    from pipeline import model
    from pipeline._chain import run_pipeline
    from sample_volumes import make_phantom, write_phantom

    tmp = tempfile.TemporaryDirectory(prefix="facefem_bench_")
    work = Path(tmp.name)
    built = None
    if model_dir is None:
        t0 = time.perf_counter()
        ph = write_phantom(make_phantom("full"), work / "phantom")
        model_dir = work / "model"
        run = run_pipeline(ph["ct"], model_dir, cryo_path=ph["cryo"],
                           fiducials_path=ph["truth"], labels_path=ph["labels"],
                           condylar_axis_path=ph["truth"], pictures=False)
        built = time.perf_counter() - t0
    model_dir = Path(model_dir)
    best, runs = None, []
    for _ in range(3):
        # as in the first build of a model: the template is placed, not read back, and the
        # stage's files are new; the previous run's writes are on disk before the clock
        # starts (their write-back would otherwise share the machine with this run)
        for f in ("muscles.json", "au_library.fau", "au_library.vtp", "muscles_preview.vtp",
                  "expressions.json", "calibration.json"):
            (model_dir / f).unlink(missing_ok=True)
        shutil.rmtree(model_dir / "emotions", ignore_errors=True)
        os.sync()
        total, sec, lib = _stamped_build(model_dir)
        runs.append(total)
        if best is None or total < best[0]:
            best = (total, sec, lib)
    total, sec, lib = best
    files = ["au_library.fau", "au_library.vtp", "muscles_preview.vtp", "muscles.json",
             "expressions.json"]
    sizes = {f: (model_dir / f).stat().st_size for f in files}
    sizes["emotions/"] = sum(p.stat().st_size for p in (model_dir / "emotions").iterdir())
    t_lz4, size_lz4 = _write_lz4(lib, work)
    # baselines of the same size, same run: the factorisation and one block solve
    head = model.read_model(model_dir)
    face_solver = model.FaceSolver(head.face, head.tissue)
    basis, solver = face_solver.basis, face_solver.factor
    # the library solves each muscle and jaw opening once; the previous path solved each
    # AU unit (and the calibration its measured units again)
    n_rhs = 3 * len(lib.meta["solved"])
    n_rhs_units = 3 * len(lib.meta["units"])
    rng = np.random.default_rng(0)
    t_solve, t_solve_units = [], []
    for _ in range(2):
        for n, out in ((n_rhs, t_solve), (n_rhs_units, t_solve_units)):
            rhs = rng.standard_normal((basis.ndof, n))
            t0 = time.perf_counter()
            solver.solve(rhs)
            out.append(time.perf_counter() - t0)
            del rhs
    tmp.cleanup()
    return {"fem_vertices": basis.mesh.n_vertices, "ndof": basis.ndof,
            "render_vertices": lib.n_vertices, "fields": lib.n_fields, "n_rhs": n_rhs,
            "library_s": total, "library_runs_s": runs, "stages": sec, "sizes": sizes,
            "model_build_s": built,
            "first_library_s": None if built is None else run["seconds"]["au_library"],
            "factor_s": solver.factor_seconds, "block_solve_s": min(t_solve),
            "n_rhs_units": n_rhs_units, "block_solve_units_s": min(t_solve_units),
            "muscle_columns": sum(not c.startswith("jaw:") for c in lib.meta["solved"]),
            "jaw_columns": sum(c.startswith("jaw:") for c in lib.meta["solved"]),
            "lz4_write_s": t_lz4, "lz4_bytes": size_lz4}


def composition(r=20000):
    facs = F.load_facs()
    tpl = M.load_template()
    sides = {}
    for m in tpl.muscles.values():
        sides[m.base] = sides.get(m.base, "") + m.side
    units = list(facs.unit_muscles(sides))
    names = units + list(F.EMOTIONS)
    rng = np.random.default_rng(0)
    x0 = rng.normal(size=(r, 3)) * 50
    fields = rng.normal(size=(len(names), r, 3)).astype(np.float32)
    lib = F.AULibrary(names, x0, fields, facs=facs)
    aus = {c: 0.1 for c, a in facs.aus.items() if a.unilateral != "only"}
    aus.update({"46L": 0.1, "46R": 0.1})
    emotions = {e: 0.2 for e in F.EMOTIONS}
    w = lib.weights(aus, emotions)
    assert np.count_nonzero(w) == len(names)  # every field takes part
    out = np.empty(3 * r, np.float32)
    d = lib.stack
    y = np.empty(3 * r, np.float32)
    # a typical expression: one emotion and two AUs (4 active fields) -> the axpy path
    few_aus = {"12": 0.3}
    few_emo = {"happiness": 0.8}
    wf = lib.weights(few_aus, few_emo)
    nz = np.flatnonzero(wf)
    d_few = np.ascontiguousarray(d[nz])
    w_few = np.ascontiguousarray(wf[nz])
    cases = {
        "bound": lambda: np.dot(w, d, out=y),
        "fast": lambda: lib.compose_vector(w, out),
        "full": lambda: lib.compose(aus, emotions),
        "few_bound": lambda: np.dot(w_few, d_few, out=y),
        "few_fast": lambda: lib.compose_vector(wf, out),
    }
    # interleaved rounds, best of each: the machine is shared, load drifts between cases
    best = dict.fromkeys(cases, 0.0)
    for _ in range(4):
        for k, fn in cases.items():
            best[k] = max(best[k], best_rate(fn, min_time=0.4, repeats=2))
    return {"render_vertices": r, "fields": len(names), "stack_MB": d.nbytes / 1e6,
            "bound_per_s": best["bound"], "compose_vector_per_s": best["fast"],
            "compose_names_per_s": best["full"], "bandwidth_GBs": best["bound"] * d.nbytes / 1e9,
            "few_fields": len(nz), "few_bound_per_s": best["few_bound"],
            "few_fast_per_s": best["few_fast"]}


def main():
    import argparse

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", help="reuse this model folder (from facefem run)")
    args = ap.parse_args()
    pre = precompute(args.model)
    comp = composition()
    ratio_fast = comp["bound_per_s"] / comp["compose_vector_per_s"]
    ratio_full = comp["bound_per_s"] / comp["compose_names_per_s"]
    st, sz = pre["stages"], pre["sizes"]
    write_s = sum(v for k, v in st.items() if k.startswith("write"))
    lz4_s = st.get("write .vtp", 0.0) + st.get("write emotions", 0.0)
    emo_bytes = sz["emotions/"] + sz["au_library.vtp"]
    lines = [
        f"AU library precompute, full phantom: {pre['fem_vertices']} FEM vertices "
        f"({pre['ndof']} DOFs), {pre['render_vertices']} render vertices, {pre['fields']} "
        f"fields, {pre['n_rhs']} right-hand sides ({pre['muscle_columns']} muscles and "
        f"{pre['jaw_columns']} jaw openings, x y z)",
        f"  run_au_library(model_dir), whole stage incl. writing: {pre['library_s']:.2f} s "
        f"(targets: < 10 s, issue #6; < 5 s, issue #18) = "
        f"{pre['library_s'] / pre['factor_s']:.1f}x the factorisation; best of "
        f"{len(pre['library_runs_s'])} runs: "
        + ", ".join(f"{t:.2f}" for t in pre["library_runs_s"]) + " s",
        "  stages: " + ", ".join(f"{k} {v:.2f} s" for k, v in st.items()),
        f"  writing {write_s:.2f} s; au_library.vtp + emotions/ (LZ4, atomically) "
        f"{lz4_s:.2f} s ({emo_bytes / 1e6:.0f} MB), the same by a bare "
        f"vtkXMLPolyDataWriter with LZ4 {pre['lz4_write_s']:.2f} s "
        f"({pre['lz4_bytes'] / 1e6:.0f} MB)",
        "  files: " + ", ".join(f"{k} {v / 1e6:.1f} MB" for k, v in sz.items()),
        f"  baselines, same run: factorisation {pre['factor_s']:.2f} s, one block solve of "
        f"{pre['n_rhs']} columns {pre['block_solve_s']:.2f} s; library / (factorisation + "
        f"block solve) = {pre['library_s'] / (pre['factor_s'] + pre['block_solve_s']):.2f}x",
        f"  the previous path solved one load per AU unit: {pre['n_rhs_units']} columns "
        f"{pre['block_solve_units_s']:.2f} s, same run (ratio "
        f"{pre['block_solve_s'] / pre['block_solve_units_s']:.2f}), and the calibration "
        "solved its measured units again",
    ]
    if pre["model_build_s"] is not None:
        lines.append(f"  (model built once for this: {pre['model_build_s']:.0f} s, its first "
                     f"library stage {pre['first_library_s']:.1f} s)")
    lines += [
        f"composition, {comp['render_vertices']} render vertices, {comp['fields']} fields "
        f"(all AU units + 6 emotions), float32 stack {comp['stack_MB']:.1f} MB, single core:",
        f"  bound (one plain BLAS matvec w @ D): {comp['bound_per_s']:.0f} /s "
        f"({comp['bandwidth_GBs']:.1f} GB/s read)",
        f"  compose_vector(w, out): {comp['compose_vector_per_s']:.0f} /s, "
        f"ratio to bound {ratio_fast:.2f}x (target <= 1.5x, >= 5000 /s)",
        f"  compose(aus, emotions) with name expansion: {comp['compose_names_per_s']:.0f} /s, "
        f"ratio to bound {ratio_full:.2f}x",
        f"  typical expression (happiness + AU12, {comp['few_fields']} active fields): "
        f"compose_vector {comp['few_fast_per_s']:.0f} /s, bound (matvec over those fields, "
        f"stacked) {comp['few_bound_per_s']:.0f} /s, ratio "
        f"{comp['few_bound_per_s'] / comp['few_fast_per_s']:.2f}x",
    ]
    print("\n".join(lines))
    head = "## Composition (muscles, FACS, AU library)"
    stamp = (f"{datetime.datetime.now(datetime.UTC):%Y-%m-%d %H:%M} UTC, "
             f"{platform.processor() or platform.machine()}, numpy {np.__version__}")
    record_section(head, stamp, lines)


if __name__ == "__main__":
    main()
