"""The surgery part of ``make demo``: two standard operations and the smile before and after.

:func:`run_surgery_demo` runs ``mandibular_advancement_5mm`` and
``lefort1_advancement`` on a model folder (each into ``out_dir/<plan>/``:
the files of :func:`run_surgery`, with ``profile.png`` the pre/post
picture and the two displacement maps), and, when muscles are available,
the smile (both zygomaticus major muscles at ``smile_activation``) before
and after each operation: ``smile_pre.vtp`` / ``smile_post.vtp`` (point
array ``smile``, mm; warp by it) and ``smile.png`` (profiles of the rest
and smiling faces before, grey, and after, red).
"""

from __future__ import annotations

import io
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from ..geometry import plane_section
from ..io import write_bytes_atomic, write_vtp
from ..model import model_files
from ..muscles import load_muscle_file
from ._run import run_surgery
from ._simulate import expression_displacement, move_muscles

__all__ = ["run_surgery_demo", "DEMO_PLANS", "SMILE_MUSCLES"]

DEMO_PLANS = ("mandibular_advancement_5mm", "lefort1_advancement")
SMILE_MUSCLES = ("zygomaticus_major_l", "zygomaticus_major_r")


def run_surgery_demo(model_dir: str | os.PathLike, out_dir: str | os.PathLike, *,
                     muscles: Mapping[str, Any] | None = None, smile_activation: float = 1.0,
                     plans=DEMO_PLANS) -> dict[str, Any]:
    """Run the demo operations (module docstring); returns per plan the run summary.

    Parameters
    ----------
    model_dir : path-like
        A model folder after the tissue stage.
    out_dir : path-like
    muscles : mapping name -> Muscle, optional
        Placed muscles (default: ``muscles.json`` of the model folder, if any).
    """
    out = Path(out_dir)
    summary: dict[str, Any] = {}
    solver, model = None, None
    for plan in plans:
        run = run_surgery(model_dir, plan, out / plan)
        if model is None:
            from ._run import read_surgery_model

            model = read_surgery_model(model_dir)
        res = run["result"]
        entry = {"warnings": run["warnings"], "max_face_displacement_mm":
                 run["summary"]["max_face_displacement_mm"],
                 "ratios": res.ratios, "paths": {k: str(v) for k, v in run["paths"].items()}}
        mus = muscles
        if mus is None:
            path = model_files(model_dir)["muscles"]
            mus = load_muscle_file(path) if path is not None else None
        if mus is not None:
            acts = {m: smile_activation for m in SMILE_MUSCLES if m in mus}
            if acts:
                post_mus, _ = move_muscles(mus, res.skull, res.realised.segment_transforms(),
                                           res.face_pre, res.displacement)
                if solver is None:  # the plan may have come from the surgery basis
                    solver = res.solver
                    if solver is None:
                        from ..model import FaceSolver

                        solver = FaceSolver(model.face, model.tissue)
                pre = expression_displacement(solver, res.face_pre, mus, acts)
                post = expression_displacement(solver, res.face_post, post_mus, acts)
                tris = res.face_triangles
                uv = solver.face.uv
                for name, pts, d in (("smile_pre", res.face_pre, pre),
                                     ("smile_post", res.face_post, post)):
                    write_vtp(pts, out / plan / f"{name}.vtp", triangles=tris,
                              point_data={"smile": d, "u": uv[:, 0].copy(),
                                          "v": uv[:, 1].copy()})
                _smile_png(res, pre, post, out / plan / "smile.png")
                diff = np.linalg.norm(post - pre, axis=1)
                entry["smile"] = {"muscles": acts, "max_pre_mm": float(
                    np.linalg.norm(pre, axis=1).max()), "max_change_mm": float(diff.max())}
        summary[plan] = entry
    return summary


def _smile_png(res, pre, post, path: Path) -> Path:
    from PIL import Image, ImageDraw

    lm = [r["pre_mm"] for r in res.landmarks if r["kind"] == "soft"]
    x0 = float(np.mean([p[0] for p in lm])) if lm else float(res.face_pre[:, 0].mean())
    t = res.face_triangles
    # the smile is small next to the face: draw it 5 times exaggerated
    layers = [(plane_section(res.face_pre, t, x0), (150, 150, 150)),
              (plane_section(res.face_pre + 5.0 * pre, t, x0), (60, 60, 60)),
              (plane_section(res.face_post, t, x0), (240, 140, 140)),
              (plane_section(res.face_post + 5.0 * post, t, x0), (220, 30, 30))]
    allp = np.concatenate([s.reshape(-1, 3) for s, _ in layers if len(s)] or [np.zeros((1, 3))])
    lo, hi = allp[:, 1:].min(0) - 5.0, allp[:, 1:].max(0) + 5.0
    w, h = 500, 700
    scale = min(w / (hi[0] - lo[0]), h / (hi[1] - lo[1]))
    img = Image.new("RGB", (w, h), (255, 255, 255))
    draw = ImageDraw.Draw(img)
    for segs, colour in layers:
        for s in segs:
            draw.line([(float((q[1] - lo[0]) * scale), float(h - (q[2] - lo[1]) * scale))
                       for q in s], fill=colour, width=2)
    buf = io.BytesIO()
    img.save(buf, format="PNG")
    return write_bytes_atomic(path, buf.getvalue())
