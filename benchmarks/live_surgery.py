"""Benchmark: live surgery, unit move fields and real-time composition (issue #13, items 5, 7).

On the demo's model (the full phantom, a 20,000-vertex face; ``--model DIR``
reuses one, e.g. ``demo_output/model``, else ``facefem demo`` is run into a
temporary folder first), in one process:

1. Precompute: the face FEM is assembled and factorised once
   (:class:`pipeline.model.FaceSolver`, the baseline); the unit move fields of
   two sessions reuse it: Le Fort I + BSSO + genioplasty of the mandible body
   (maxilla, mandible body, rami, chin) and the uncut jaw (the mandible on
   its hinge). Printed: the fields' time against the factorisation, and the
   block solve of the four scalar right-hand sides per segment against the
   eighteen (six vector ones) it replaces.
2. Composition: ``LiveSurgery.compose(w, out)`` per move against the bound,
   one plain BLAS matrix-vector product over the same stacked fields, and
   against the exact solve of the same move (``LiveSurgery.exact``, the
   factorisation reused; with and without the collision test).
3. Against the exact solve, per segment: a 5 mm advancement (-y), rotations of 5
   and 2.5 degrees about x, y and z through the pivot, and the jaw's opening of 5
   and 2.5 degrees: the preview's largest difference over the face (it composes
   the exact transforms: round-off), and the linear unit fields' over the face
   and at the soft-tissue landmarks (mm), their 5/2.5 ratio (4 for a quadratic
   error), and the bound on the error of the springs' targets.

Run: ``.venv/bin/python benchmarks/live_surgery.py [--model DIR]`` (about 3
minutes with a model; 90 s more to build one); replaces its section of
benchmarks/RESULTS.md.
"""

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"  # single core, before numpy is imported

import datetime  # noqa: E402
import platform  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))
from _common import best_rate, demo_model_dir, record_section  # noqa: E402

sys.path.insert(0, str(ROOT))

from pipeline import model as Mo  # noqa: E402
from pipeline import surgery as S  # noqa: E402

CUTS = ["lefort1", "bsso", {"preset": "genioplasty", "segment": "mandible_body"}]


def best_time(fn, repeats=3):
    best = np.inf
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t)
    return best


def _model_dir(arg):
    return demo_model_dir(arg, prefix="facefem_live_")


def _diff(live, exact):
    """Largest difference to the exact solve over the face and at the soft landmarks, mm:
    of the preview (the exact composition) and of the linear unit fields."""
    pv = live.preview()
    face = float(np.linalg.norm(pv.face_post - exact.face_post, axis=1).max())
    soft = {r["landmark"]: r["post_mm"] for r in exact.landmarks if r["kind"] == "soft"}
    w = live.coefficients()
    lin = live.model.face.points + live.compose(w)
    lin_lm = pv.landmarks_pre + (w @ live._lm_stack).reshape(-1, 3)
    lm = max((float(np.linalg.norm(lin_lm[i] - soft[n]))
              for i, n in enumerate(pv.landmark_names)), default=0.0)
    return face, float(np.linalg.norm(lin - exact.face_post, axis=1).max()), lm


def accuracy(live, segment, *, hinge=False):
    """Rows of preview-vs-exact differences for one segment's moves."""
    rows = []

    def run(label, **move):
        live.reset()
        live.set_move(segment, **move)
        ex = live.exact(check_collisions=False)
        exact, face, lm = _diff(live, ex)
        rows.append({"move": label, "exact": exact, "face": face, "landmarks": lm,
                     "bound": live.error_bound_mm()[segment],
                     "max_disp": float(np.linalg.norm(ex.displacement, axis=1).max())})

    run("advance 5 mm", translation_mm=(0.0, -5.0, 0.0))
    for ang in (5.0, 2.5) if hinge else ():
        run(f"hinge {ang:g} deg", hinge_deg=ang)
    for k, ax in enumerate("xyz"):
        for ang in (5.0, 2.5):
            r = [0.0, 0.0, 0.0]
            r[k] = ang
            run(f"rot {ax} {ang:g} deg", rotation_deg=tuple(r))
    live.reset()
    return rows


def main():
    import argparse

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", help="reuse this model folder (demo_output/model)")
    args = ap.parse_args()
    model_dir, tmp = _model_dir(args.model)
    load0 = os.getloadavg()[0]
    head = S.read_surgery_model(model_dir)
    t0 = time.perf_counter()
    solver = Mo.FaceSolver(head.face, head.tissue)
    t_solver = time.perf_counter() - t0
    t_factor = solver.factor.factor_seconds

    t0 = time.perf_counter()
    cut = S.LiveSurgery(head, CUTS, solver=solver)
    t_cut_session = time.perf_counter() - t0
    t0 = time.perf_counter()
    jaw = S.LiveSurgery(head, solver=solver)
    t_jaw_session = time.perf_counter() - t0
    # the block solve alone: 4 scalar columns per segment against the 18 (6 vector) it replaces
    g = len(cut.segments)
    rng = np.random.default_rng(0)
    t4 = best_time(lambda: solver.factor.solve(rng.standard_normal((solver.ndof, 4 * g))), 2)
    t18 = best_time(lambda: solver.factor.solve(rng.standard_normal((solver.ndof, 18 * g))), 2)

    # composition: a move of every segment of the cut session
    for n in cut.segments:
        cut.set_move(n, translation_mm=(0.5, -2.0, 1.0), rotation_deg=(2.0, 1.0, -1.0))
    w = cut.coefficients()
    out = np.empty((head.face.n_points, 3))
    stack = cut.fields.reshape(6 * g, -1)  # a view: what compose multiplies
    y = np.empty(stack.shape[1])
    cases = {"bound": lambda: np.dot(w, stack, out=y), "compose": lambda: cut.compose(w, out),
             "preview": cut.preview}
    rate = dict.fromkeys(cases, 0.0)
    for _ in range(3):  # interleaved: the machine is shared
        for k, fn in cases.items():
            rate[k] = max(rate[k], best_rate(fn, min_time=0.3, repeats=2))
    t_exact = best_time(lambda: cut.exact(check_collisions=False), 2)
    t0 = time.perf_counter()
    cut.exact()
    t_exact_coll = time.perf_counter() - t0
    t0 = time.perf_counter()
    n_coll = len(cut.collisions())
    t_coll = time.perf_counter() - t0
    cut.reset()

    acc = [(n, cut, n, accuracy(cut, n)) for n in cut.segments]
    acc.append(("mandible (uncut jaw)", jaw, "mandible", accuracy(jaw, "mandible", hinge=True)))
    if tmp is not None:
        tmp.cleanup()

    lines = [
        f"model: {head.face.n_points} face vertices ({solver.ndof} DOFs), "
        f"{head.tissue.n_springs} springs, {head.skull.n_points} skull vertices",
        f"baseline: FaceSolver (assembly + factorisation) {t_solver:.2f} s, factorisation "
        f"{t_factor:.2f} s",
        f"unit move fields, Le Fort I + BSSO + genioplasty ({g} segments {list(cut.segments)}, "
        f"{6 * g} fields): {cut.precompute_seconds:.2f} s = "
        f"{cut.precompute_seconds / t_factor:.2f}x the factorisation (session incl. cutting the "
        f"skull {t_cut_session:.2f} s)",
        f"unit move fields, uncut jaw (1 segment, 6 fields): {jaw.precompute_seconds:.2f} s = "
        f"{jaw.precompute_seconds / t_factor:.2f}x the factorisation (session "
        f"{t_jaw_session:.2f} s)",
        f"  block solve of {4 * g} scalar columns (4 per segment, isotropy) {t4:.2f} s; the "
        f"{18 * g} columns of 6 vector right-hand sides per segment would take {t18:.2f} s "
        f"({t18 / t4:.1f}x)",
        f"compose, {6 * g} fields x {head.face.n_points} vertices (float64 "
        f"{stack.nbytes / 1e6:.1f} MB), single core:",
        f"  compose(w, out): {1e3 / rate['compose']:.3f} ms ({rate['compose']:.0f} /s); bound "
        f"(plain BLAS matvec w @ U) {1e3 / rate['bound']:.3f} ms, ratio "
        f"{rate['bound'] / rate['compose']:.2f}x",
        f"  preview() (the exact composition) with landmarks, bone transforms and warnings: "
        f"{1e3 / rate['preview']:.2f} ms ({rate['preview']:.0f} /s)",
        f"  exact solve of the same move (factorisation reused): {t_exact:.2f} s without the "
        f"collision test = {t_exact * rate['compose']:.0f}x compose; with it "
        f"{t_exact_coll:.2f} s; collisions() alone {t_coll:.2f} s ({n_coll} pairs)",
        f"linear range (spring-target error bound {S.LINEAR_TOLERANCE_MM} mm) per segment: "
        + ", ".join(f"{n} {cut.linear_range_deg[n]:.1f} deg (lever {cut.lever_mm[n]:.0f} mm)"
                    for n in cut.segments)
        + f", mandible {jaw.linear_range_deg['mandible']:.1f} deg "
        f"(lever {jaw.lever_mm['mandible']:.0f} mm)",
        "preview() (the exact composition) vs the exact solve, max over the face (mm) || the "
        "linear unit fields (compose of coefficients) vs the exact solve: max over the face | "
        "max at the soft-tissue landmarks | target-error bound | max face displacement; "
        "ratio = 5 deg / 2.5 deg",
    ]
    for label, live, seg, rows in acc:
        lines.append(f"  {label} (pivot {np.round(live.pivots[seg], 1).tolist()} mm):")
        for i, r in enumerate(rows):
            ratio = ""
            if r["move"].endswith("2.5 deg"):
                prev = rows[i - 1]
                ratio = (f"  ratio face {prev['face'] / r['face']:.2f}, landmarks "
                         f"{prev['landmarks'] / max(r['landmarks'], 1e-300):.2f}")
            lines.append(f"    {r['move']:16s} {r['exact']:.1e} || {r['face']:.2e} | "
                         f"{r['landmarks']:.2e} | {r['bound']:.2e} | {r['max_disp']:.2f}{ratio}")
    worst = max(r["face"] / r["bound"] for *_, rows in acc for r in rows if r["bound"] > 0)
    lines.append(f"linear unit fields: largest measured face difference / bound over all "
                 f"rotations: {worst:.2f}; preview (exact composition): largest difference "
                 f"{max(r['exact'] for *_, rows in acc for r in rows):.1e} mm")
    load1 = os.getloadavg()[0]
    lines.append(f"load average (1 min) at start {load0:.1f}, at end {load1:.1f} (2 shared cores)")
    print("\n".join(lines))
    head_line = "## Live surgery (unit move fields)"
    stamp = (f"`benchmarks/live_surgery.py`, {datetime.datetime.now(datetime.UTC):%Y-%m-%d %H:%M}"
             f" UTC, {platform.processor() or platform.machine()}, numpy {np.__version__}")
    record_section(head_line, stamp, lines)


if __name__ == "__main__":
    main()
