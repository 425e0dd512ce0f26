"""Expression files: a user's own expression (AU and emotion weights), kept and reused.

The seed's emotion editor lets a user build expressions and keep them. An
expression file holds the weights::

    {"aus": {"12L": 0.8, "6": 0.5}, "emotions": {"happiness": 0.3}}

as JSON (``.json``) or the same tables in TOML (``.toml``: ``[aus]`` and
``[emotions]``). ``facefem express MODEL --expression FILE`` composes it; the
ParaView expression filter saves its sliders to one and loads them back.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Mapping
from pathlib import Path

from ..errors import InputError
from ..io import read_document, write_text_atomic

__all__ = ["read_expression_file", "write_expression_file"]


def _weights(doc, key: str, path) -> dict[str, float]:
    table = doc.get(key, {})
    if not isinstance(table, Mapping):
        raise InputError(f"{path}: '{key}' must be a table of name = weight")
    out = {}
    for name, w in table.items():
        if isinstance(w, bool) or not isinstance(w, int | float) or not math.isfinite(w):
            raise InputError(f"{path}: weight of {key[:-1] if key.endswith('s') else key} "
                             f"{name!r} must be a finite number, got {w!r}")
        out[str(name)] = float(w)
    return out


def read_expression_file(path: str | os.PathLike) -> tuple[dict[str, float], dict[str, float]]:
    """The (aus, emotions) weights of an expression file (module docstring).

    Raises
    ------
    ReadError, FormatError
        No such file, or not JSON/TOML.
    InputError
        Neither ``aus`` nor ``emotions``, an unknown table, or a weight that is no number.
    """
    doc = read_document(path)
    if not isinstance(doc, Mapping):
        raise InputError(f"{path}: an expression file holds tables 'aus' and 'emotions'")
    unknown = set(doc) - {"aus", "emotions", "about"}
    if unknown:
        raise InputError(f"{path}: unknown table(s) {sorted(unknown)}; an expression file "
                         "holds 'aus' and 'emotions'")
    if "aus" not in doc and "emotions" not in doc:
        raise InputError(f"{path}: no 'aus' or 'emotions' table")
    return _weights(doc, "aus", path), _weights(doc, "emotions", path)


def write_expression_file(path: str | os.PathLike, *, aus: Mapping[str, float] | None = None,
                          emotions: Mapping[str, float] | None = None) -> Path:
    """Write weights as an expression file (JSON, or TOML for a ``.toml`` path), atomically."""
    path = Path(path)
    aus = {str(k): float(v) for k, v in (aus or {}).items()}
    emotions = {str(k): float(v) for k, v in (emotions or {}).items()}
    if path.suffix.lower() == ".toml":
        lines = ["[aus]"] + [f"{json.dumps(k)} = {v!r}" for k, v in sorted(aus.items())]
        lines += ["", "[emotions]"] + [f"{json.dumps(k)} = {v!r}"
                                       for k, v in sorted(emotions.items())]
        return write_text_atomic(path, "\n".join(lines) + "\n")
    if path.suffix.lower() != ".json":
        raise InputError(f"an expression file is .json or .toml, got {path.name}")
    return write_text_atomic(path, json.dumps({"aus": aus, "emotions": emotions}, indent=1,
                                              sort_keys=True) + "\n")
