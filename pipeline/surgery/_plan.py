"""Surgery plans: readable TOML/JSON files of osteotomies and segment moves.

A plan (all keys but ``move`` optional)::

    name = "mandibular_advancement_5mm"
    description = "..."
    osteotomies = ["bsso"]              # presets of data/cuts.toml, in order; or
                                        # {preset = "genioplasty", segment = "mandible_body"}
    on_collision = "warn"               # or "error": segments that end up intersecting
    spring_target = "node"              # or "anchor" (see pipeline.surgery._simulate)

    [bony_landmarks]                    # override derived bony landmarks (LPS mm)
    upper_incisor = [0.0, -82.0, -50.0]

    [[cut]]                             # user planes, after the presets
    name = "my_cut"
    segment = "skull"
    point = [0, -60, -35]               # or {landmark = ..., offset_mm = ...}, {between = ...}
    normal = [0, 0, -1]                 # region: (x - point) . normal > 0
    positive = "maxilla"
    negative = "skull"                  # optional
    bounds = [{point = [0, -30, 0], normal = [0, -1, 0]}]

    [[move]]                            # one rigid move of one segment; several compose in order
    segment = "mandible_body"
    translation_mm = [0, -5, 0]         # LPS: advancement = -y
    rotation_deg = [0, 0, 0]            # about x, y, z through `centre`, applied in `order`
    centre = {landmark = "condylar_mid"}  # default: the segment's vertex centroid
    order = "xyz"
    # or  hinge_deg = 15                (about the condylar axis, positive opens the jaw)
    # or  axis = {a = [..], b = [..]}, angle_deg = 10   (right-hand rule a -> b)
    # or  matrix = [[...], [...], [...], [0, 0, 0, 1]]   (must be rigid)

:data:`PLAN_PRESETS` are shipped in ``data/``: ``mandibular_advancement_5mm``,
``lefort1_advancement``, ``jaw_rotation_15deg``; :func:`load_plan` accepts a
preset name where a path is expected.

:func:`write_plan` writes a plan mapping back as such a file (what live
surgery's moves become, :class:`pipeline.surgery.LiveSurgery`).

Anatomical ranges (:data:`LIMITS`) are checked when a plan is placed on a
head (:func:`realise_plan`); a move outside them is carried out and a warning
is recorded (and written to every output).
"""

from __future__ import annotations

import json
import os
import re
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import FormatError, InputError, OutputError, ReadError
from ..geometry import RigidTransform, cuts_from_specs, resolve_point, suggest
from ..io import write_text_atomic
from ..model import JawHinge
from ._segments import SkullSegments, cut_skull, load_cut_presets, preset_cuts, reference_points

__all__ = ["Move", "SurgeryPlan", "RealisedPlan", "parse_plan", "load_plan", "realise_plan",
           "place_moves", "plan_text", "write_plan", "PLAN_PRESETS", "LIMITS"]

PLAN_PRESETS = ("mandibular_advancement_5mm", "lefort1_advancement", "jaw_rotation_15deg")

#: Anatomical ranges; outside them a warning is recorded.
LIMITS = {
    "hinge_deg": (-5.0, 35.0),      # jaw opening about the condylar axis (maximal opening ~ 30-35)
    "translation_mm": 15.0,         # advancement/setback of an osteotomy segment
    "rotation_deg": 15.0,           # rotation of an osteotomy segment (not a hinge)
    "axis_rotation_deg": 35.0,      # rotation about a given axis
}

_TOP_KEYS = {"name", "description", "osteotomies", "on_collision", "spring_target",
             "bony_landmarks", "condylar_axis", "cut", "move"}
_MOVE_KEYS = {"segment", "translation_mm", "rotation_deg", "centre", "order", "hinge_deg",
              "axis", "angle_deg", "matrix", "note"}


@dataclass(frozen=True)
class Move:
    """One rigid move of a segment as written in the plan (placed by :func:`realise_plan`)."""

    segment: str
    kind: str  # "translation_rotation", "hinge", "axis", "matrix"
    spec: dict
    index: int


@dataclass
class SurgeryPlan:
    """A parsed, validated plan (not yet placed on a head)."""

    name: str
    description: str
    osteotomies: list[dict]
    cuts: list[dict]
    moves: list[Move]
    bony_landmarks: dict[str, list[float]]
    condylar_axis: dict[str, list[float]] | None = None
    on_collision: str = "warn"
    spring_target: str = "node"
    source: str = "<dict>"
    raw: dict = field(default_factory=dict)


def _number(value: Any, what: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not np.isfinite(value):
        raise InputError(f"{what} must be a finite number, got {value!r}")
    return float(value)


def _three(value: Any, what: str) -> list[float]:
    if not isinstance(value, Sequence) or isinstance(value, str) or len(value) != 3:
        raise InputError(f"{what} must be 3 numbers, got {value!r}")
    return [_number(v, f"{what}[{i}]") for i, v in enumerate(value)]


def _parse_move(i: int, m: Any) -> Move:
    where = f"move {i}"
    if not isinstance(m, Mapping):
        raise InputError(f"{where}: must be a table, got {type(m).__name__}")
    bad = set(m) - _MOVE_KEYS
    if bad:
        raise InputError(f"{where}: unknown key(s) {sorted(bad)}"
                         f"{suggest(sorted(bad)[0], sorted(_MOVE_KEYS))}; expected among "
                         f"{sorted(_MOVE_KEYS)}")
    seg = m.get("segment")
    if not isinstance(seg, str) or not seg:
        raise InputError(f"{where}: 'segment' must be a segment name, got {seg!r}")
    where = f"move {i} (segment {seg!r})"
    spec = dict(m)
    kinds = [k for k in ("hinge_deg", "axis", "matrix") if k in m]
    if len(kinds) > 1:
        raise InputError(f"{where}: give only one of hinge_deg, axis, matrix; got {kinds}")
    if "translation_mm" in m:
        _three(m["translation_mm"], f"{where}: translation_mm")
    if kinds == ["matrix"]:
        if set(m) - {"segment", "matrix", "note"}:
            raise InputError(f"{where}: a matrix move takes no other parameters, got "
                             f"{sorted(set(m) - {'segment', 'matrix', 'note'})}")
        try:
            arr = np.asarray(m["matrix"], dtype=float)
        except (TypeError, ValueError):
            raise InputError(f"{where}: matrix must be a 4x4 array of numbers") from None
        RigidTransform.from_matrix(arr, name=where)  # rigid check now, not after cutting
        kind = "matrix"
    elif kinds == ["hinge_deg"]:
        _number(m["hinge_deg"], f"{where}: hinge_deg")
        extra = set(m) & {"rotation_deg", "centre", "order", "angle_deg"}
        if extra:
            raise InputError(f"{where}: hinge_deg does not combine with {sorted(extra)}")
        kind = "hinge"
    elif kinds == ["axis"]:
        ax = m["axis"]
        if not isinstance(ax, Mapping) or set(ax) != {"a", "b"}:
            raise InputError(f"{where}: axis must be a table with exactly 'a' and 'b' points")
        if "angle_deg" not in m:
            raise InputError(f"{where}: an axis move needs angle_deg")
        _number(m["angle_deg"], f"{where}: angle_deg")
        extra = set(m) & {"rotation_deg", "centre", "order"}
        if extra:
            raise InputError(f"{where}: axis does not combine with {sorted(extra)}")
        kind = "axis"
    else:
        if "angle_deg" in m:
            raise InputError(f"{where}: angle_deg needs an axis")
        if "rotation_deg" in m:
            _three(m["rotation_deg"], f"{where}: rotation_deg")
        order = m.get("order", "xyz")
        if not isinstance(order, str) or sorted(order.lower()) != ["x", "y", "z"]:
            raise InputError(f"{where}: order must be a permutation of 'xyz', got {order!r}")
        if "translation_mm" not in m and "rotation_deg" not in m:
            raise InputError(f"{where}: needs translation_mm, rotation_deg, hinge_deg, axis or "
                             "matrix")
        kind = "translation_rotation"
    return Move(segment=seg, kind=kind, spec=spec, index=i)


def parse_plan(data: Mapping[str, Any], *, source: str = "<dict>") -> SurgeryPlan:
    """Validate a plan mapping (the parsed TOML/JSON); module docstring for the keys.

    Raises
    ------
    InputError
        Unknown keys (with close matches), wrong types, non-rigid matrices,
        unknown osteotomy presets; messages start with ``source``.
    """
    try:
        return _parse_plan(data, source)
    except InputError as exc:
        msg = str(exc)
        raise InputError(msg if msg.startswith(source) else f"{source}: {msg}") from None


def _parse_plan(data: Mapping[str, Any], source: str) -> SurgeryPlan:
    if not isinstance(data, Mapping):
        raise InputError(f"a plan must be a table, got {type(data).__name__}")
    bad = set(data) - _TOP_KEYS
    if bad:
        first = sorted(bad)[0]
        raise InputError(f"unknown key(s) {sorted(bad)}{suggest(first, sorted(_TOP_KEYS))}; "
                         f"expected among {sorted(_TOP_KEYS)}")
    presets = load_cut_presets()
    osteos = []
    raw_osteo = data.get("osteotomies", [])
    if isinstance(raw_osteo, str) or not isinstance(raw_osteo, Sequence):
        raise InputError(f"osteotomies must be a list, got {raw_osteo!r}")
    for i, o in enumerate(raw_osteo):
        entry = {"preset": o} if isinstance(o, str) else dict(o) if isinstance(o, Mapping) \
            else None
        if entry is None or set(entry) - {"preset", "segment"} or "preset" not in entry:
            raise InputError(f"osteotomies[{i}] must be a preset name or {{preset, segment}}, "
                             f"got {o!r}")
        if entry["preset"] not in presets:
            raise InputError(f"osteotomies[{i}]: unknown preset {entry['preset']!r}"
                             f"{suggest(str(entry['preset']), list(presets))}; available: "
                             f"{sorted(presets)}")
        osteos.append(entry)
    cuts = data.get("cut", [])
    if not isinstance(cuts, Sequence) or isinstance(cuts, str) or \
            not all(isinstance(c, Mapping) for c in cuts):
        raise InputError("cut must be a list of tables ([[cut]])")
    moves_raw = data.get("move", [])
    if not isinstance(moves_raw, Sequence) or isinstance(moves_raw, str):
        raise InputError("move must be a list of tables ([[move]])")
    moves = [_parse_move(i, m) for i, m in enumerate(moves_raw)]
    on_coll = data.get("on_collision", "warn")
    if on_coll not in ("warn", "error"):
        raise InputError(f"on_collision must be 'warn' or 'error', got {on_coll!r}")
    target = data.get("spring_target", "node")
    if target not in ("node", "anchor"):
        raise InputError(f"spring_target must be 'node' or 'anchor', got {target!r}")
    bony = data.get("bony_landmarks", {})
    if not isinstance(bony, Mapping):
        raise InputError("bony_landmarks must be a table name -> [x, y, z]")
    bony = {str(k): _three(v, f"bony_landmarks.{k}") for k, v in bony.items()}
    axis = data.get("condylar_axis")
    if axis is not None:
        if not isinstance(axis, Mapping) or not {"left", "right"} <= set(axis):
            raise InputError("condylar_axis must be a table with 'left' and 'right' points")
        # literal points, or point specs relative to the face's landmarks (resolved
        # when the plan is placed on a head)
        axis = {k: dict(axis[k]) if isinstance(axis[k], Mapping) else
                _three(axis[k], f"condylar_axis.{k}") for k in ("left", "right")}
    for key in ("name", "description"):
        if key in data and not isinstance(data[key], str):
            raise InputError(f"{key} must be a string, got {data[key]!r}")
    return SurgeryPlan(name=str(data.get("name", Path(source).stem)),
                       description=str(data.get("description", "")), osteotomies=osteos,
                       cuts=[dict(c) for c in cuts], moves=moves, bony_landmarks=bony,
                       condylar_axis=axis,
                       on_collision=on_coll, spring_target=target, source=source,
                       raw=json.loads(json.dumps(dict(data), default=str)))


def load_plan(path_or_preset: str | os.PathLike) -> SurgeryPlan:
    """Read a plan file (``.toml`` or ``.json``) or a shipped preset by name.

    Raises
    ------
    ReadError
        No such file (and not a preset name).
    FormatError
        The file is not valid TOML/JSON.
    InputError
        The plan is invalid (:func:`parse_plan`).
    """
    p = Path(path_or_preset)
    if not p.is_file():
        name = str(path_or_preset)
        if name in PLAN_PRESETS:
            text = resources.files("pipeline.surgery").joinpath(f"data/{name}.toml").read_text(
                "utf-8")
            return parse_plan(tomllib.loads(text), source=f"preset {name}")
        raise ReadError(f"surgery plan {p}: no such file (and not a preset"
                              f"{suggest(name, PLAN_PRESETS)}; presets: {list(PLAN_PRESETS)})")
    try:
        text = p.read_text("utf-8")
    except OSError as exc:
        raise ReadError(f"surgery plan {p}: cannot read it ({exc.strerror or exc})") from None
    except UnicodeDecodeError as exc:
        raise FormatError(f"surgery plan {p}: not UTF-8 text (byte {exc.start})") from None
    suffix = p.suffix.lower()
    try:
        if suffix == ".json":
            data = json.loads(text)
        elif suffix == ".toml":
            data = tomllib.loads(text)
        else:
            raise FormatError(f"surgery plan {p}: unknown extension {suffix!r}; use .toml or .json")
    except (json.JSONDecodeError, tomllib.TOMLDecodeError) as exc:
        raise FormatError(f"surgery plan {p}: not valid {suffix[1:].upper()} ({exc})") from None
    except RecursionError:
        raise FormatError(f"surgery plan {p}: nested too deeply") from None
    return parse_plan(data, source=str(p))


def _plain(value: Any, where: str) -> Any:
    """``value`` as JSON/TOML types (numpy scalars and arrays, tuples -> lists)."""
    if isinstance(value, Mapping):
        return {str(k): _plain(v, f"{where}.{k}") for k, v in value.items()}
    if isinstance(value, str | bool | np.bool_):
        return value if isinstance(value, str) else bool(value)
    if isinstance(value, int | np.integer):
        return int(value)
    if isinstance(value, float | np.floating):
        if not np.isfinite(value):
            raise InputError(f"{where}: {value!r} cannot be written to a plan")
        return float(value)
    if isinstance(value, np.ndarray | Sequence):
        return [_plain(v, f"{where}[{i}]") for i, v in enumerate(value)]
    raise InputError(f"{where}: {type(value).__name__} {value!r} cannot be written to a plan")


_BARE_KEY = re.compile(r"[A-Za-z0-9_-]+")


def _toml_key(key: str) -> str:
    return key if _BARE_KEY.fullmatch(key) else json.dumps(key)


def _toml_value(value: Any) -> str:
    # JSON's string escapes are TOML's; repr() of a float is a TOML float that reads back
    # to the same double
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, dict):
        return "{" + ", ".join(f"{_toml_key(k)} = {_toml_value(v)}"
                               for k, v in value.items()) + "}"
    return "[" + ", ".join(_toml_value(v) for v in value) + "]"


def plan_text(data: Mapping[str, Any], *, fmt: str = "toml") -> str:
    """A plan mapping as the text of a ``.toml`` or ``.json`` file :func:`load_plan` reads.

    Lists of tables (``cut``, ``move``) become ``[[cut]]``/``[[move]]`` sections,
    other tables inline tables; floats are written so that they read back as
    the same doubles (a round trip through :func:`load_plan` is exact).

    Raises
    ------
    InputError
        The plan is invalid (:func:`parse_plan`), or holds a value a plan file
        cannot (None, NaN, an object).
    """
    if fmt not in ("toml", "json"):
        raise InputError(f"fmt must be 'toml' or 'json', got {fmt!r}")
    doc = _plain(data, "plan")
    if not isinstance(doc, dict):
        raise InputError(f"a plan must be a table, got {type(data).__name__}")
    parse_plan(doc, source="the plan to write")
    if fmt == "json":
        return json.dumps(doc, indent=2) + "\n"

    def is_tables(v):
        return isinstance(v, list) and v and all(isinstance(e, dict) for e in v)

    lines = [f"{_toml_key(k)} = {_toml_value(v)}" for k, v in doc.items() if not is_tables(v)]
    for k, v in doc.items():
        if is_tables(v):
            for entry in v:
                lines += ["", f"[[{_toml_key(k)}]]"]
                lines += [f"{_toml_key(ek)} = {_toml_value(ev)}" for ek, ev in entry.items()]
    return "\n".join(lines) + "\n"


def write_plan(data: Mapping[str, Any], path: str | os.PathLike) -> Path:
    """Write a plan mapping to ``path`` (``.toml`` or ``.json``, atomically); returns the path.

    ``load_plan(path)`` reads back the same plan, to the last bit of every number.

    Raises
    ------
    OutputError
        ``path`` has another extension.
    InputError
        See :func:`plan_text`.
    """
    p = Path(path)
    suffix = p.suffix.lower()
    if suffix not in (".toml", ".json"):
        raise OutputError(f"surgery plan {p}: unknown extension {suffix!r}; use .toml or .json")
    return write_text_atomic(p, plan_text(data, fmt=suffix[1:]))


@dataclass
class RealisedPlan:
    """A plan placed on one head.

    Attributes
    ----------
    plan : SurgeryPlan
    skull : SkullSegments
        The cut skull.
    refs : dict name -> (3,) ndarray
        Reference points used (:func:`reference_points`).
    transforms : dict segment name -> RigidTransform
        Composed move of every segment (identity for those not moved).
    moves : list of dict
        Per move: segment, kind, the transform (4x4), angle, translation, centre.
    warnings : list of str
    """

    plan: SurgeryPlan
    skull: SkullSegments
    refs: dict[str, np.ndarray]
    transforms: dict[str, RigidTransform]
    moves: list[dict]
    warnings: list[str]
    frame: Any = None

    def segment_transforms(self) -> list[RigidTransform]:
        """Transforms indexed by segment id (``skull.names``)."""
        return [self.transforms[n] for n in self.skull.names]


def hinge_transform(condylar_axis: Mapping[str, Any], angle_deg: float) -> RigidTransform:
    """Jaw rotation about the axis through both condyles; positive opens the mouth.

    The axis runs right -> left condyle (+x in LPS), so by the right-hand rule
    a positive angle moves the chin down and back.
    """
    return JawHinge.from_axis(condylar_axis, "the plan").transform(angle_deg)


def _move_transform(move: Move, skull: SkullSegments, refs, condylar_axis, warnings) -> tuple:
    s = move.spec
    where = f"move {move.index} (segment {move.segment!r})"
    sid = skull.id_of(move.segment, what=f"segment in {where}")
    verts = skull.points[skull.vertex_segment == sid]
    if len(verts) == 0:
        raise InputError(f"{where}: segment {move.segment!r} has no vertices left after the cuts "
                         f"(present segments: {skull.present_names()})")
    t = np.asarray(s.get("translation_mm", (0.0, 0.0, 0.0)), float)
    info: dict[str, Any] = {"segment": move.segment, "kind": move.kind}
    if move.kind == "matrix":
        tr = RigidTransform.from_matrix(np.asarray(s["matrix"], float), name=where)
        rot_limit = LIMITS["rotation_deg"]
        t_check = tr.displacement(verts.mean(0))
    elif move.kind == "hinge":
        if condylar_axis is None:
            raise InputError(f"{where}: hinge_deg needs the condylar axis (give condylar_axis)")
        ang = float(s["hinge_deg"])
        lo, hi = LIMITS["hinge_deg"]
        if not lo <= ang <= hi:
            warnings.append(f"{where}: jaw opening {ang:g} deg is outside the anatomical range "
                            f"[{lo:g}, {hi:g}] deg; simulated anyway")
        tr = RigidTransform(np.eye(3), t).compose(hinge_transform(condylar_axis, ang))
        info.update({"hinge_deg": ang, "axis": [refs["condyle_r"].tolist(),
                                                refs["condyle_l"].tolist()]})
        rot_limit, t_check = None, t
    elif move.kind == "axis":
        a = resolve_point(s["axis"]["a"], refs, what=f"{where}: axis.a")
        b = resolve_point(s["axis"]["b"], refs, what=f"{where}: axis.b")
        ang = float(s["angle_deg"])
        tr = RigidTransform(np.eye(3), t).compose(RigidTransform.about_axis(a, b, ang))
        info.update({"angle_deg": ang, "axis": [a.tolist(), b.tolist()]})
        rot_limit, t_check = LIMITS["axis_rotation_deg"], t
    else:
        centre = resolve_point(s["centre"], refs, what=f"{where}: centre") if "centre" in s \
            else verts.mean(0)
        tr = RigidTransform.from_translation_rotation(
            t, s.get("rotation_deg", (0.0, 0.0, 0.0)), centre=centre, order=s.get("order", "xyz"))
        info.update({"centre": centre.tolist(), "order": s.get("order", "xyz"),
                     "rotation_deg": list(s.get("rotation_deg", (0.0, 0.0, 0.0)))})
        rot_limit, t_check = LIMITS["rotation_deg"], t
    if rot_limit is not None and tr.angle_deg > rot_limit:
        warnings.append(f"{where}: rotation of {tr.angle_deg:.3g} deg is beyond the anatomical "
                        f"range (<= {rot_limit:g} deg); simulated anyway")
    tn = float(np.linalg.norm(t_check))
    if tn > LIMITS["translation_mm"]:
        warnings.append(f"{where}: translation of {tn:.3g} mm is beyond the anatomical range "
                        f"(<= {LIMITS['translation_mm']:g} mm); simulated anyway")
    info.update({"matrix": tr.as_matrix().tolist(), "angle_deg_total": tr.angle_deg,
                 "translation_mm": t.tolist(),
                 "max_vertex_displacement_mm": tr.max_displacement(verts)})
    return tr, info


def realise_plan(plan: SurgeryPlan, skull_points, skull_triangles, skull_segment, *,
                 condylar_axis: Mapping[str, Any] | None = None,
                 soft_landmarks: Mapping[str, Any] | None = None,
                 hard_landmarks=None) -> RealisedPlan:
    """Place a plan on a head: reference points, cuts, and one transform per segment.

    Parameters
    ----------
    plan : SurgeryPlan
    skull_points : (P, 3) array_like
        Skull vertices, LPS mm.
    skull_triangles : (T, 3) array_like of int
    skull_segment : (P,) array_like of int or None
        Base segment per vertex (0 skull, 1 mandible).
    condylar_axis : mapping with "left", "right", optional
        Needed by presets and hinge moves.
    soft_landmarks : mapping name -> (3,), optional
        The face's landmarks (nasion, pogonion, ...).
    hard_landmarks : pipeline.cephalometry.HardLandmarks, optional
        Detected before on this skull with these landmarks and axis (a cache); ignored
        when the plan gives bony landmarks or its own condylar axis.

    Raises
    ------
    InputError
        Cut planes missing their segment, unknown segment names (with close
        matches), reference points that do not exist, non-rigid matrices.
    """
    if not isinstance(plan, SurgeryPlan):
        raise InputError(f"plan must be a SurgeryPlan, got {type(plan).__name__}")
    if plan.condylar_axis is not None:  # the plan's own axis wins
        soft = {k: np.asarray(v, float) for k, v in (soft_landmarks or {}).items()}
        condylar_axis = {k: resolve_point(plan.condylar_axis[k], soft,
                                          what=f"condylar_axis.{k}").tolist()
                         for k in ("left", "right")}
    p = np.asarray(skull_points, float)
    base = np.zeros(len(p), np.int64) if skull_segment is None else \
        np.rint(np.asarray(skull_segment, float)).astype(np.int64)
    cached = None if plan.bony_landmarks or plan.condylar_axis is not None else hard_landmarks
    refs, notes, frame = reference_points(p, skull_triangles, base, condylar_axis,
                                          soft_landmarks, plan.bony_landmarks, with_frame=True,
                                          hard=cached)
    if condylar_axis is None:
        notes.append("no condylar axis: condyle reference points and hinge moves unavailable")
    cuts = []
    presets = load_cut_presets()
    for o in plan.osteotomies:
        first = (presets.get(o["preset"]) or [{}])[0]
        if "segment" not in o and first.get("segment") == "mandible" and not np.any(base == 1):
            raise InputError(
                f"osteotomy {o['preset']!r} cuts the mandible, but the model's mandible is not a "
                f"segment of its own; {_MANDIBLE_HINT}")
        pc = preset_cuts(o["preset"], refs)
        if "segment" in o:
            pc[0] = type(pc[0])(name=pc[0].name, segment=o["segment"], plane=pc[0].plane,
                                positive=pc[0].positive, negative=pc[0].negative,
                                bounds=pc[0].bounds)
        cuts.extend(pc)
    cuts.extend(cuts_from_specs(plan.cuts, refs))
    skull = cut_skull(p, skull_triangles, base, cuts)
    _check_jaws_apart(skull, refs)
    transforms, moves, move_warnings = place_moves(plan.moves, skull, refs, condylar_axis)
    return RealisedPlan(plan=plan, skull=skull, refs=refs, transforms=transforms, moves=moves,
                        warnings=move_warnings + [f"note: {n}" for n in notes], frame=frame)


_MANDIBLE_HINT = ("rebuild the model with --mandible-cut FILE (acquisition proposes one in "
                  "mandible_cut_proposed.json)")
_LOWER_JAW = ("lower_incisor", "b_point", "bony_pogonion", "gnathion", "bony_menton")


def _check_jaws_apart(skull: SkullSegments, refs: Mapping[str, np.ndarray]) -> None:
    """Refuse a cut segment that holds both jaws (upper incisor and the chin).

    A skull whose mandible is not a segment of its own (a CT with the teeth in
    occlusion, acquired without ``--mandible-cut``) makes a Le Fort I cut take
    the whole lower jaw with the maxilla, and a move of that segment moves the
    chin and lower lip too. Only segments made by a cut are checked: the
    uncut skull holds both jaws by definition.
    """
    if "upper_incisor" not in refs:
        return
    lower = [n for n in _LOWER_JAW if n in refs]
    if not lower:
        return
    ids = skull.segment_of(np.array([refs["upper_incisor"]] + [refs[n] for n in lower]))
    n_base = len(skull.base_names)
    if ids[0] < n_base:
        return
    both = [n for n, i in zip(lower, ids[1:], strict=True) if i == ids[0]]
    if both:
        raise InputError(
            f"segment {skull.names[ids[0]]!r} holds both jaws (upper incisor and "
            f"{', '.join(both)}): the model's mandible is not a segment of its own; "
            f"{_MANDIBLE_HINT}")


def place_moves(moves: Sequence[Move], skull: SkullSegments, refs: Mapping[str, np.ndarray],
                condylar_axis: Mapping[str, Any] | None
                ) -> tuple[dict[str, RigidTransform], list[dict], list[str]]:
    """The rigid transform of every segment of a cut skull under a plan's moves.

    Parameters
    ----------
    moves : sequence of Move
        Applied in order; several on one segment compose (a later one after an
        earlier one).
    skull : SkullSegments
    refs : mapping name -> (3,) ndarray
        Reference points (:func:`reference_points`), for centres and axes.
    condylar_axis : mapping with "left", "right", or None
        The hinge of ``hinge_deg`` moves.

    Returns
    -------
    transforms : dict segment name -> RigidTransform
        Identity for segments without a move.
    infos : list of dict
        Per move (:attr:`RealisedPlan.moves`).
    warnings : list of str
        Moves outside the anatomical ranges (:data:`LIMITS`).
    """
    warnings: list[str] = []
    transforms = {n: RigidTransform.identity() for n in skull.names}
    infos = []
    for mv in moves:
        tr, info = _move_transform(mv, skull, refs, condylar_axis, warnings)
        transforms[mv.segment] = tr.compose(transforms[mv.segment])
        infos.append(info)
    return transforms, infos, warnings
