"""What a preview report says: the plans simulated, their numbers and the provenance.

:func:`simulate_plans` runs every plan on a head model (a plan that fails on this head is
kept with its one-line reason) and builds the post-operative AU library of each with the
surgery's own factorisation; :func:`report_data` turns the outcomes into the plain
numbers and sentences the report prints (also written as ``report.json``).
"""

from __future__ import annotations

import hashlib
import os
import platform
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .._progress import Progress, report, scaled
from .._version import __version__
from ..errors import FaceFEMError
from ..facs import EMOTIONS, AULibrary, landmark_table, model_au_library
from ..model import FaceSolver, HeadModel
from ..surgery import SurgeryPlan, SurgeryResult, postop_model, simulate_model

__all__ = ["PlanOutcome", "simulate_plans", "report_data", "plan_in_words", "command_roles",
           "MOUTH_CORNERS", "LIMITS_TEXT", "PROFILE_LANDMARKS"]

MOUTH_CORNERS = ("cheilion_l", "cheilion_r")
#: Soft-tissue landmarks drawn on the profile (those on the midline).
PROFILE_LANDMARKS = ("glabella", "nasion", "pronasale", "subnasale", "labrale_superius",
                     "stomion", "labrale_inferius", "pogonion", "menton")
#: What the model cannot tell (printed in the report's method section).
LIMITS_TEXT = (
    "Linear elasticity: the face is a thin C1 shell (membrane + thin plate) on linear, "
    "isotropic tissue springs, so predictions are for small moves (a few millimetres, a "
    "few degrees); larger moves are simulated but flagged.",
    "Bone segments move rigidly as planned; the soft tissue follows through the springs. "
    "Swelling, scarring, muscle re-attachment and tissue remodelling after surgery are not "
    "modelled.",
    "The skin is the CT's outer surface at rest; hair, eyelids and the inside of the lips "
    "are not resolved beyond the CT's resolution and the face mesh's size.",
    "Expressions are linear superpositions of action units solved once per model; the "
    "post-operative expressions use the muscles moved with their bone.",
    "Cephalometric landmarks are detected on the skull surface and measured in the "
    "midsagittal plane found from the skull's symmetry (as on a lateral cephalogram); a "
    "measure whose points are not detected (porion is not yet located; sella only when "
    "given) is listed as not computed, never estimated. The post-operative measures are "
    "read in the pre-operative head frame.",
)


@dataclass
class PlanOutcome:
    """One plan on one head: the result and its post-operative AU library, or why not."""

    plan: SurgeryPlan
    result: SurgeryResult | None = None
    library_post: AULibrary | None = None
    landmarks_post: dict[str, list[float]] = field(default_factory=dict)
    error: str | None = None
    seconds: float = 0.0

    @property
    def ok(self) -> bool:
        return self.result is not None

    @property
    def label(self) -> str:
        return self.plan.name


def simulate_plans(model: HeadModel, plans: Sequence[SurgeryPlan], *,
                   expressions: bool = True, progress: Progress | None = None
                   ) -> tuple[list[PlanOutcome], AULibrary | None]:
    """Every plan on ``model`` and, with ``expressions``, each post-operative AU library.

    A plan that fails on this head (an unknown segment, a cut that leaves no bone, ...)
    gives an outcome with ``error`` set to its one-line reason; the others go on.

    Returns
    -------
    outcomes : list of PlanOutcome
    library_pre : AULibrary or None
        The model's own library, or one built with the first plan's factorisation when
        the model has none (None without ``expressions`` or when every plan failed).
    """
    outcomes: list[PlanOutcome] = []
    lib_pre = model.au_library if expressions else None
    n = max(len(plans), 1)
    solver = None  # one factorisation for every plan: bone moves change loads, not K
    for i, plan in enumerate(plans):
        step = scaled(progress, i / n, (i + 1) / n)
        t0 = time.perf_counter()
        out = PlanOutcome(plan)
        try:
            report(step, 0.0, f"{plan.name}: the surgery solve")
            res = simulate_model(model, plan, solver=solver)
            out.result = res
            if expressions:
                report(step, 0.4, f"{plan.name}: post-operative action units")
                if solver is None:  # one factorisation for every plan's action units (the
                    # plan itself may have come from the surgery basis without one)
                    solver = res.solver or FaceSolver(model.face, model.tissue)
                post = postop_model(res, model)
                out.library_post, *_ = model_au_library(post, solver=solver,
                                                        progress=scaled(step, 0.4, 0.9))
                out.landmarks_post = {k: v.tolist() for k, v in post.landmarks.items()}
                if lib_pre is None:
                    report(step, 0.9, "pre-operative action units")
                    lib_pre, *_ = model_au_library(model, solver=solver)
            elif solver is None:
                solver = res.solver
        except FaceFEMError as exc:
            out.result, out.library_post, out.error = None, None, str(exc)
        out.seconds = time.perf_counter() - t0
        outcomes.append(out)
    report(progress, 1.0, "plans simulated")
    return outcomes, lib_pre


# -- words and numbers -------------------------------------------------------------------------
def _direction_words(t: Sequence[float]) -> list[str]:
    """A translation (LPS mm) in anatomical words."""
    x, y, z = (float(v) for v in t)
    words = []
    if abs(y) >= 0.05:
        words.append(f"{abs(y):.1f} mm {'forward' if y < 0 else 'back'}")
    if abs(z) >= 0.05:
        words.append(f"{abs(z):.1f} mm {'up' if z > 0 else 'down'}")
    if abs(x) >= 0.05:
        words.append(f"{abs(x):.1f} mm to the patient's {'left' if x > 0 else 'right'}")
    return words


def plan_in_words(res: SurgeryResult | None, plan: SurgeryPlan) -> list[str]:
    """One sentence per move: segment, distances in mm and angles in degrees."""
    if res is None:  # not placed on the head: the plan as written
        return [f"{m.segment}: {', '.join(f'{k} {v}' for k, v in m.spec.items())}"
                for m in plan.moves] or ["no moves"]
    lines = []
    for mv in res.realised.moves:
        seg = mv["segment"].replace("_", " ")
        parts = []
        if mv["kind"] == "hinge":
            parts.append(f"rotated {mv['hinge_deg']:g}° about the condylar axis "
                         f"({'opening' if mv['hinge_deg'] > 0 else 'closing'})")
        elif mv["kind"] == "axis":
            parts.append(f"rotated {mv['angle_deg']:g}° about the given axis")
        elif mv["kind"] == "matrix":
            parts.append(f"moved by a rigid matrix (rotation {mv['angle_deg_total']:.1f}°)")
        else:
            rot = [float(v) for v in mv.get("rotation_deg", (0, 0, 0))]
            for axis, v in zip(("pitch (about x)", "roll (about y)", "yaw (about z)"), rot,
                               strict=True):
                if abs(v) >= 0.05:
                    parts.append(f"{axis} {v:+.1f}°")
        parts += _direction_words(mv.get("translation_mm", (0, 0, 0)))
        lines.append(f"{seg}: {', '.join(parts) or 'not moved'} (bone moves up to "
                     f"{mv['max_vertex_displacement_mm']:.1f} mm)")
    return lines or ["no moves"]


def _r(v, nd=2):
    return None if v is None else round(float(v), nd)


def _landmark_rows(res: SurgeryResult) -> list[dict]:
    """Soft-tissue rows with the bone each follows and the soft/hard ratios."""
    follow = {r["soft"]: r for r in res.ratios}
    rows = []
    for r in res.landmarks:
        if r["kind"] != "soft":
            continue
        d = np.asarray(r["displacement_mm"], float)
        ratio = follow.get(r["landmark"])
        rows.append({
            "landmark": r["landmark"], "dx": _r(d[0]), "dy": _r(d[1]), "dz": _r(d[2]),
            "total": _r(r["total_mm"]), "anterior": _r(-d[1]),
            "bone": ratio["bone"] if ratio else None,
            "bone_segment": ratio["bone_segment"] if ratio else None,
            "ratio_sagittal": _r(ratio["ratio_sagittal"]) if ratio else None,
            "ratio_vertical": _r(ratio["ratio_vertical"]) if ratio else None})
    return rows


def _bone_rows(res: SurgeryResult) -> list[dict]:
    rows = []
    for r in res.landmarks:
        if r["kind"] != "bone":
            continue
        d = np.asarray(r["displacement_mm"], float)
        rows.append({"landmark": r["landmark"], "segment": r["segment"], "dx": _r(d[0]),
                     "dy": _r(d[1]), "dz": _r(d[2]), "total": _r(r["total_mm"]),
                     "anterior": _r(-d[1])})
    return rows


def _ceph_rows(res: SurgeryResult) -> list[dict]:
    """The cephalometric measures table, rounded, with a short source (authors, year)."""
    out = []
    for r in res.cephalometry:
        row = dict(r)
        for k in ("pre", "post", "change", "normal_low", "normal_high", "normal_mean"):
            if row.get(k) is not None:
                row[k] = _r(row[k])
        src = str(row.get("source") or "")
        row["source_short"] = src.split(",")[0].split(";")[0][:60]
        out.append(row)
    return out


def _expression_rows(lib_pre: AULibrary, lib_post: AULibrary, pre_landmarks: Mapping,
                     post_landmarks: Mapping) -> list[dict]:
    """Per emotion: the mouth corners' excursion before and after, and its change."""
    pre = landmark_table(lib_pre, pre_landmarks)
    post = landmark_table(lib_post, post_landmarks)
    rows = []
    for e in EMOTIONS:
        if e not in pre or e not in post:
            continue
        row: dict[str, Any] = {"emotion": e}
        for lm in MOUTH_CORNERS:
            if lm not in pre[e] or lm not in post[e]:
                continue
            a, b = np.asarray(pre[e][lm]), np.asarray(post[e][lm])
            row[lm] = {"pre_mm": _r(np.linalg.norm(a)), "post_mm": _r(np.linalg.norm(b)),
                       "change_mm": _r(np.linalg.norm(b - a)),
                       "pre": [_r(v, 4) for v in a], "post": [_r(v, 4) for v in b]}
        rows.append(row)
    return rows


def sha256(path: str | os.PathLike) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def report_data(model: HeadModel, outcomes: Sequence[PlanOutcome], lib_pre: AULibrary | None,
                *, case: str, command: Sequence[str] = (), date: str | None = None,
                plan_sources: Mapping[str, str | None] | None = None) -> dict:
    """The report's numbers and sentences (JSON-ready; no file name, no patient tag).

    ``plan_sources`` maps a plan name to its file (hashed, never named) or None for a
    preset; ``command`` is the command line with its paths already replaced by roles.
    """
    plans = []
    for o in outcomes:
        entry: dict[str, Any] = {"name": o.label, "description": o.plan.description,
                                 "ok": o.ok, "error": o.error, "seconds": round(o.seconds, 1),
                                 "moves": plan_in_words(o.result, o.plan)}
        if o.ok:
            res = o.result
            tot = np.linalg.norm(res.displacement, axis=1)
            rows = _landmark_rows(res)
            entry.update({
                "max_face_displacement_mm": _r(tot.max() if len(tot) else 0.0),
                "normal_displacement_range_mm": [_r(res.normal_displacement.min()),
                                                 _r(res.normal_displacement.max())],
                "largest_changes": sorted(
                    ({"landmark": r["landmark"], "total": r["total"], "anterior": r["anterior"],
                      "vertical": r["dz"]} for r in rows if r["total"] and r["total"] >= 0.05),
                    key=lambda r: -r["total"])[:4],
                "landmarks": rows, "bone_landmarks": _bone_rows(res),
                "cephalometry": _ceph_rows(res),
                "hard_missing": {w.split("'")[1]: w.split("not detected: ", 1)[1]
                                 for w in res.warnings
                                 if w.startswith("note: bony landmark '")
                                 and "not detected: " in w},
                # the model's own warnings lead every result's; the summary shows them once
                "warnings": [w for w in res.warnings if not w.startswith("note:")
                             and w not in model.warnings],
                "notes": [w[len("note: "):] for w in res.warnings if w.startswith("note:")],
                "collisions": len(res.collisions),
                "held_rigid_nodes": int(np.count_nonzero(res.solver.boundary))
                if res.solver is not None else _held(model),
            })
            if lib_pre is not None and o.library_post is not None:
                entry["expressions"] = _expression_rows(
                    lib_pre, o.library_post, {k: v.tolist() for k, v in model.landmarks.items()},
                    o.landmarks_post)
        plans.append(entry)
    face = model.face
    tissue_doc = face.field_data.get("tissue") if isinstance(face.field_data, dict) else None
    table = (tissue_doc or {}).get("table", {}) if isinstance(tissue_doc, dict) else {}
    inputs = [{"role": role, "sha256": sha256(path)}
              for role, path in sorted(model.files.items()) if path is not None
              and Path(path).is_file()]
    for name, src in (plan_sources or {}).items():
        inputs.append({"role": f"plan {name}", "sha256": sha256(src) if src else None,
                       "preset": src is None})
    versions = {"facefem": __version__, "python": platform.python_version(),
                "numpy": np.__version__}
    for mod in ("scipy", "vtkmodules", "pyvista", "weasyprint"):
        try:
            m = __import__(mod)
            versions[mod.replace("vtkmodules", "vtk")] = getattr(m, "__version__", "?")
        except ImportError:
            pass
    expected = [lm for lm in PROFILE_LANDMARKS + MOUTH_CORNERS if lm not in model.landmarks]
    return {
        "case": case,
        "date": date or time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
        "plans": plans,
        "model": {
            "face_vertices": int(face.n_points), "face_triangles": int(len(face.triangles)),
            "render_vertices": int(lib_pre.n_vertices) if lib_pre is not None else None,
            "springs": int(len(model.tissue.k)) if model.tissue is not None else None,
            "rigid_boundary_nodes": int(np.count_nonzero(model.tissue.boundary))
            if model.tissue is not None and model.tissue.boundary is not None else 0,
            "skull_vertices": int(model.skull.n_points) if model.skull is not None else None,
            "tissue_moduli_kpa": table.get("moduli_kpa", {}),
            "tissue_table_source": table.get("source"),
            "condylar_axis_source": _role(model.condylar_axis_source),
            "landmarks_missing": expected,
            "warnings": list(model.warnings),
        },
        "provenance": {"versions": versions, "inputs": inputs, "command": list(command),
                       "platform": platform.system()},
        "limits": list(LIMITS_TEXT),
    }


def _role(source: str | None) -> str | None:
    """A condylar-axis source without any folder: its file's name or its kind."""
    if source is None:
        return None
    return Path(str(source)).name


def command_roles(argv: Sequence[str], paths: Mapping[str, str]) -> list[str]:
    """``argv`` with each path replaced by ``<role>`` (paths may name the patient)."""
    lookup = {os.path.abspath(p): role for p, role in paths.items()}
    out = []
    for a in argv:
        role = lookup.get(os.path.abspath(a)) if a and not a.startswith("-") else None
        out.append(f"<{role}>" if role else a)
    return out


def _held(model: HeadModel) -> int | None:
    """The rigid face nodes of a model (what a solve with its boundary conditions holds)."""
    b = None if model.tissue is None else model.tissue.boundary
    return None if b is None else int(np.count_nonzero(b))
