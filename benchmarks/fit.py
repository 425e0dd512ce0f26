"""Benchmark: how well ``facefem fit`` gives back known weights (issue #16, item 3).

On a model with its AU library (``--model DIR``, e.g. ``demo_output/model``; else
``facefem demo`` is run into a temporary folder first), targets are composed from known
weights of 3-6 AUs drawn at random (seeded) from the separable set at the stated noise,
moved rigidly (3 degrees, 5.7 mm), given Gaussian noise (0.3 mm on every coordinate of
every vertex and landmark), and fitted with :func:`pipeline.validation.fit_weights`:

1. surface only, the default 20,000 points paired each way, and every point;
2. surface and the face's landmarks (stated landmark noise 0.3 mm);
   (these three fit the same targets, the same noise: the first configuration's cases,
   drawn from its separable set)
3. landmarks alone, targets of mouth AUs (AU12 and the jaw, AU26/27, with AU15, AU16,
   AU17, AU20 where separable or folded), only those the bounded fit can reproduce
   (see ``_cases``).

Printed per configuration: the separable set and each weight's sd at the stated noise;
per case the largest error, the share of weights within 0.05 (the issue's figure) and
within 0.1, |error| / reported standard error (the baseline: what the data allow; about
1 when the fit reaches it), rounds and seconds. Errors are on the separable variables
(a folded AU's truth enters through its folding).

Run: ``.venv/bin/python benchmarks/fit.py [--model DIR] [--cases N]`` (demo model: about
15 minutes on 2 shared cores); replaces its section of benchmarks/RESULTS.md.
"""

import datetime
import platform
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from _common import demo_model_dir, record_section  # noqa: E402

from pipeline.facs import AULibrary  # noqa: E402
from pipeline.geometry import RigidTransform, TriangleLocator, rotation_about_axis  # noqa: E402
from pipeline.model import read_model  # noqa: E402
from pipeline.validation import fit_basis, fit_weights  # noqa: E402

MOTION = RigidTransform(rotation_about_axis([0.2, 0.3, 1.0], 3.0), [4.0, -2.0, 5.0])
NOISE = 0.3
MOUTH = ("12", "26", "27", "15", "16", "17", "20")


def _cases(pool, rng, n, ident=None):
    """n weight tables of 3-6 AUs (fewer when the pool is smaller) drawn from ``pool``;
    with ``ident``, only tables whose separable values lie in the fit's bounds (a table
    with two AUs that fold into one variable, as AU26 0.75 and AU27 0.68 = 1.06 x AU27 to
    15 landmarks, is drawn again: no weights in [0, 1] reproduce it, and the fit says so
    in a note). Returns the tables and how many were drawn again."""
    out, again = [], 0
    while len(out) < n:
        pick = rng.choice(pool, min(int(rng.integers(3, 7)), len(pool)), replace=False)
        table = {str(p): float(np.round(rng.uniform(0.2, 0.8), 2)) for p in pick}
        if ident is not None:
            lo, hi = ident.bounds()
            v = ident.values(table)
            if np.any(v > hi) or np.any(v < lo):
                again += 1
                continue
        out.append(table)
    return out, again


def _target(lib, lm, truth, rng):
    x = np.asarray(lib.compose(truth), float)
    names, tri, bary = lm
    y = np.einsum("lk,lkd->ld", bary, x[tri]) + rng.normal(0.0, NOISE, (len(names), 3))
    return (MOTION.apply(x + rng.normal(0.0, NOISE, x.shape)),
            dict(zip(names, MOTION.apply(y), strict=True)))


def _run(lib, basis, lm, face, cases, rng, **kw):
    lines, errs, ratios = [], [], []
    surf, lms = kw.pop("surface", True), kw.pop("landmarks", False)
    for truth in cases:
        pts, ylm = _target(lib, lm, truth, rng)
        t = time.perf_counter()
        res = fit_weights(lib, basis=basis, surface=(pts, lib.triangles) if surf else None,
                          landmarks=ylm if lms else None, model_landmarks=face.landmarks,
                          **kw)
        dt = time.perf_counter() - t
        ident = res.identifiability
        e = ident.values(res.weights) - ident.values(truth)
        se = np.array([res.standard_error[n] for n in ident.separable])
        errs += list(np.abs(e))
        ratios += list(np.abs(e) / se)
        lines.append(f"  {', '.join(f'AU{k} {v:.2f}' for k, v in truth.items()):52s} worst "
                     f"{np.abs(e).max():.3f}, within 0.05 {100 * np.mean(np.abs(e) <= 0.05):3.0f} %"
                     f", |e|/se max {np.max(np.abs(e) / se):.1f}, {res.iterations} rounds, "
                     f"{dt:.1f} s")
    errs, ratios = np.asarray(errs), np.asarray(ratios)
    lines.append(f"  all: {len(errs)} weights, worst {errs.max():.3f}, within 0.05 "
                 f"{100 * np.mean(errs <= 0.05):.0f} %, within 0.1 {100 * np.mean(errs <= 0.1):.0f}"
                 f" %, RMS error {np.sqrt(np.mean(errs ** 2)):.3f}, RMS |e|/se "
                 f"{np.sqrt(np.mean(ratios ** 2)):.2f}")
    return lines


def _separable(lib, basis, face, lm, **kw):
    surf, lms = kw.pop("surface", True), kw.pop("landmarks", False)
    names, tri, bary = lm
    y = np.einsum("lk,lkd->ld", bary, lib.x0[tri])
    res = fit_weights(lib, basis=basis, surface=(lib.x0, lib.triangles) if surf else None,
                      landmarks=dict(zip(names, y, strict=True)) if lms else None,
                      model_landmarks=face.landmarks, max_iter=1, **kw)
    ident = res.identifiability
    return ident, (f"  separable ({len(ident.separable)} of {len(ident.names)}): "
                   + ", ".join(f"AU{n} {ident.sd[n]:.3f}" for n in ident.separable))


def main(argv=None):
    args = list(sys.argv[1:] if argv is None else argv)
    model_arg = args[args.index("--model") + 1] if "--model" in args else None
    n = int(args[args.index("--cases") + 1]) if "--cases" in args else 6
    folder, keep = demo_model_dir(model_arg)
    lib = AULibrary.load(folder / "au_library.fau")
    face = read_model(folder, parts=("face",)).face
    cp = TriangleLocator(lib.x0, lib.triangles).closest(np.array(list(face.landmarks.values())))
    lm = (list(face.landmarks), lib.triangles[cp.triangle], cp.bary)
    basis = fit_basis(lib)
    rng = np.random.default_rng(0)
    out = [f"model {folder.name}: {lib.n_vertices} render vertices, {len(face.landmarks)} "
           f"landmarks, {len(basis.names)} AU variables; noise {NOISE} mm on every target "
           "vertex and landmark"]
    configs = [
        ("surface, 20000 points each way", {}, n),
        ("surface, every point", {"max_points": 10 ** 6}, max(2, n // 2)),
        ("surface + landmarks (landmark sd 0.3 mm)",
         {"landmarks": True, "landmark_sd_mm": NOISE}, n),
        ("landmarks alone (landmark sd 0.3 mm), mouth AUs",
         {"surface": False, "landmarks": True, "landmark_sd_mm": NOISE}, n),
    ]
    shared = None  # the surface configurations fit the same targets
    for title, kw, k in configs:
        ident, line = _separable(lib, basis, face, lm, **dict(kw))
        start = len(out)
        out += [title, line]
        if kw.get("surface", True) is False:  # the mouth AUs the landmarks give or fold
            pool = [p for p in MOUTH if p in ident.separable or
                    (p in ident.folded and ident.folded[p]["representable"])]
            cases, again = _cases(pool, rng, k, ident)
            out.append(f"  targets from {', '.join('AU' + p for p in pool)}; {again} drawn "
                       "again (beyond a bound: AUs folded into one variable adding up to "
                       "more than 1)")
        else:
            shared = shared or _cases(list(ident.separable), rng, n)[0]
            cases = shared[:k]
        out += _run(lib, basis, lm, face, cases, np.random.default_rng(1), **dict(kw))
        print("\n".join(out[start:]), flush=True)
    stamp = (f"`benchmarks/fit.py`, {datetime.datetime.now(datetime.UTC):%Y-%m-%d %H:%M} UTC, "
             f"{platform.machine()}, Python {platform.python_version()}, numpy {np.__version__}")
    record_section("## Inverse fit (facefem fit)", stamp, out)
    del keep


if __name__ == "__main__":
    main()
