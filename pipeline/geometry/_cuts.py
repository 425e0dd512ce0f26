"""Half-spaces and convex cut regions, and the points and directions that place them.

A half-space (point p, normal n) holds the points with (x - p) . n > 0. A
:class:`Cut` is the intersection of a cut plane's half-space with optional
bounding half-spaces: the region of an osteotomy, or of a mandible the user
cuts off a skull whose teeth touch; a :class:`CutUnion` joins several (a mandible
whose rami reach behind the front of the spine). Specs (plan and mandible-cut ``[[cut]]``
tables) place points as ``[x, y, z]``, ``{landmark, offset_mm}`` or
``{between = [a, b], t}`` relative to named reference points, so that one
table fits any head.
"""

from __future__ import annotations

import difflib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import InputError
from ._checks import vec3

__all__ = ["HalfSpace", "Cut", "CutUnion", "cut_from_json", "resolve_point", "resolve_direction",
           "cut_from_spec", "cuts_from_specs", "suggest"]


def suggest(name: str, choices: Sequence[str]) -> str:
    """' (did you mean ...?)' for a misspelt name, or ''."""
    close = difflib.get_close_matches(str(name), list(choices), n=3, cutoff=0.5)
    return f" (did you mean {', '.join(repr(c) for c in close)}?)" if close else ""


@dataclass(frozen=True)
class HalfSpace:
    """Points x with (x - point) . normal > 0; ``normal`` is stored unit length (LPS)."""

    point: np.ndarray
    normal: np.ndarray

    def __post_init__(self) -> None:
        p = np.asarray(self.point, dtype=np.float64)
        n = np.asarray(self.normal, dtype=np.float64)
        if p.shape != (3,) or not np.all(np.isfinite(p)):
            raise InputError(f"plane point must be 3 finite numbers, got {self.point!r}")
        if n.shape != (3,) or not np.all(np.isfinite(n)) or np.linalg.norm(n) < 1e-12:
            raise InputError(f"plane normal must be 3 finite numbers, not all zero, got "
                             f"{self.normal!r}")
        object.__setattr__(self, "point", p)
        object.__setattr__(self, "normal", n / np.linalg.norm(n))

    def signed_distance(self, points) -> np.ndarray:
        """(M,) signed distance (mm), positive inside."""
        return (np.asarray(points, dtype=np.float64) - self.point) @ self.normal

    def to_json(self) -> dict:
        return {"point": self.point.tolist(), "normal": self.normal.tolist()}


@dataclass(frozen=True)
class Cut:
    """One osteotomy: the part of ``segment`` inside ``plane`` and ``bounds`` -> ``positive``."""

    name: str
    segment: str
    plane: HalfSpace
    positive: str
    negative: str | None = None
    bounds: tuple[HalfSpace, ...] = ()

    def depth(self, points) -> np.ndarray:
        """(M,) how far inside the region each point is (min over the half-spaces), mm."""
        d = self.plane.signed_distance(points)
        for b in self.bounds:
            d = np.minimum(d, b.signed_distance(points))
        return d

    def inside(self, points) -> np.ndarray:
        return self.depth(points) > 0.0

    def to_json(self) -> dict:
        return {"name": self.name, "segment": self.segment, "plane": self.plane.to_json(),
                "positive": self.positive, "negative": self.negative,
                "bounds": [b.to_json() for b in self.bounds]}


@dataclass(frozen=True)
class CutUnion:
    """The union of cut regions of one segment into one ``positive``: e.g. a mandible cut
    off a skull as its body and symphysis in front and each ramus beside the spine, which
    no one convex region holds without the spine. Same interface as :class:`Cut`
    (``depth``: the largest over the parts, so ``inside`` is inside any part)."""

    name: str
    parts: tuple[Cut, ...]

    def __post_init__(self) -> None:
        if not self.parts:
            raise InputError(f"cut union {self.name!r} has no part")
        kinds = {(c.segment, c.positive, c.negative) for c in self.parts}
        if len(kinds) != 1:
            raise InputError(f"cut union {self.name!r}: its parts cut different segments "
                             f"or into different ones: {sorted(map(str, kinds))}")

    @property
    def segment(self) -> str:
        return self.parts[0].segment

    @property
    def positive(self) -> str:
        return self.parts[0].positive

    @property
    def negative(self) -> str | None:
        return self.parts[0].negative

    def depth(self, points) -> np.ndarray:
        """(M,) how far inside the union each point is (max over the parts), mm."""
        return np.max([c.depth(points) for c in self.parts], axis=0)

    def inside(self, points) -> np.ndarray:
        return self.depth(points) > 0.0

    def to_json(self) -> dict:
        return {"name": self.name, "segment": self.segment, "positive": self.positive,
                "negative": self.negative, "union": [c.to_json() for c in self.parts]}


def cut_from_json(doc: Mapping[str, Any]) -> Cut | CutUnion:
    """The :class:`Cut` or :class:`CutUnion` of its ``to_json()`` (the resolved planes, as
    the skull's field data records them)."""
    if "union" in doc:
        return CutUnion(str(doc["name"]), tuple(cut_from_json(c) for c in doc["union"]))
    return Cut(str(doc["name"]), str(doc["segment"]), HalfSpace(**doc["plane"]),
               str(doc["positive"]), doc.get("negative"),
               tuple(HalfSpace(**b) for b in doc.get("bounds", ())))


def resolve_point(spec: Any, refs: Mapping[str, np.ndarray], *, what: str) -> np.ndarray:
    """A point from a plan spec: ``[x, y, z]``, ``{landmark, offset_mm}`` or ``{between, t}``.

    ``{between = [a, b], t = 0.3}`` is a + t (b - a); ``offset_mm`` (3,) is
    added in both forms. Names are keys of ``refs`` (:func:`reference_points`).
    """
    if isinstance(spec, Mapping):
        keys = set(spec)
        bad = keys - {"landmark", "between", "t", "offset_mm"}
        if bad:
            raise InputError(f"{what}: unknown key(s) {sorted(bad)}; expected 'landmark' or "
                             "'between' (+ 't'), and optional 'offset_mm'")

        def ref(name):
            if not isinstance(name, str) or name not in refs:
                raise InputError(f"{what}: unknown reference point {name!r}"
                                 f"{suggest(str(name), list(refs))}; available: {sorted(refs)}")
            return np.asarray(refs[name], float)

        if "landmark" in spec:
            pt = ref(spec["landmark"])
        elif "between" in spec:
            pair = spec["between"]
            if not isinstance(pair, Sequence) or isinstance(pair, str) or len(pair) != 2:
                raise InputError(f"{what}: 'between' must name two points, got {pair!r}")
            t = spec.get("t", 0.5)
            if isinstance(t, bool) or not isinstance(t, int | float) or not np.isfinite(t):
                raise InputError(f"{what}: 't' must be a number, got {t!r}")
            a, b = ref(pair[0]), ref(pair[1])
            pt = a + float(t) * (b - a)
        else:
            raise InputError(f"{what}: needs 'landmark' or 'between'")
        off = spec.get("offset_mm", (0.0, 0.0, 0.0))
        return pt + vec3(off, f"{what}.offset_mm")
    return vec3(spec, what)


def resolve_direction(spec: Any, refs: Mapping[str, np.ndarray], *, what: str) -> np.ndarray:
    """A direction: ``[x, y, z]`` or ``{from = a, to = b}`` (reference point names)."""
    if isinstance(spec, Mapping):
        if set(spec) != {"from", "to"}:
            raise InputError(f"{what}: a direction table needs exactly 'from' and 'to', got "
                             f"{sorted(spec)}")
        a = resolve_point({"landmark": spec["from"]}, refs, what=what)
        b = resolve_point({"landmark": spec["to"]}, refs, what=what)
        d = b - a
    else:
        d = vec3(spec, what)
    if np.linalg.norm(d) < 1e-9:
        raise InputError(f"{what}: direction must be non-zero, got {spec!r}")
    return d / np.linalg.norm(d)


def cut_from_spec(name: str, spec: Mapping[str, Any], refs: Mapping[str, np.ndarray]) -> Cut:
    """One ``[[cut]]`` table placed by the reference points ``refs``."""
    where = f"cut {name!r}"
    bad = set(spec) - {"segment", "point", "normal", "positive", "negative", "bounds",
                       "description", "name"}
    if bad:
        raise InputError(f"{where}: unknown key(s) {sorted(bad)}")
    for key in ("segment", "point", "normal", "positive"):
        if key not in spec:
            raise InputError(f"{where}: missing '{key}'")
    for key in ("segment", "positive", "negative"):
        if key in spec and not (isinstance(spec[key], str) and spec[key]):
            raise InputError(f"{where}: '{key}' must be a segment name, got {spec[key]!r}")
    plane = HalfSpace(resolve_point(spec["point"], refs, what=f"{where}.point"),
                      resolve_direction(spec["normal"], refs, what=f"{where}.normal"))
    bounds = []
    for i, bspec in enumerate(spec.get("bounds", ()) or ()):
        if not isinstance(bspec, Mapping) or set(bspec) - {"point", "normal"} or \
                not {"point", "normal"} <= set(bspec):
            raise InputError(f"{where}.bounds[{i}] needs exactly 'point' and 'normal'")
        bounds.append(HalfSpace(resolve_point(bspec["point"], refs, what=f"{where}.bounds[{i}]"),
                                resolve_direction(bspec["normal"], refs,
                                                  what=f"{where}.bounds[{i}].normal")))
    return Cut(name=name, segment=spec["segment"], plane=plane, positive=spec["positive"],
               negative=spec.get("negative"), bounds=tuple(bounds))


def cuts_from_specs(specs: Sequence[Mapping[str, Any]], refs: Mapping[str, np.ndarray]
                    ) -> list[Cut]:
    """User cuts (plan ``[[cut]]`` tables) with names defaulting to ``cut<i>``."""
    out = []
    for i, s in enumerate(specs):
        if not isinstance(s, Mapping):
            raise InputError(f"cut {i}: must be a table, got {type(s).__name__}")
        out.append(cut_from_spec(str(s.get("name", f"cut{i}")), s, refs))
    return out
