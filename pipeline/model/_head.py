"""The head model: what a model folder holds, as one object."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ._surface import Surface
from ._tissue import SoftTissue

__all__ = ["HeadModel", "MANDIBLE", "SKULL"]

#: Base bone segments of the skull mesh's point data ``segment``.
SKULL, MANDIBLE = 0, 1


@dataclass
class HeadModel:
    """A patient's head model (:func:`pipeline.model.read_model` reads one from a folder).

    Attributes
    ----------
    face : Surface
        The face FEM mesh: (u, v), landmarks, the tissue maps (cell data
        ``alpha``, ``beta``; point data ``boundary``).
    skull : Surface or None
        The bone surface; point data ``segment`` (0 skull, 1 mandible).
    tissue : SoftTissue or None
        The springs and surface tensors (after the tissue stage).
    muscles : dict or None
        The placed muscles as their definition document (``{"muscle": [...]}``,
        :func:`pipeline.muscles.parse_muscles` makes them muscles).
    condylar_axis : dict or None
        ``{"left": [x, y, z], "right": [x, y, z]}``, the jaw's hinge.
    condylar_axis_source : str or None
        Where the axis came from (a file, the skull's field data, detected).
    au_library : pipeline.facs.AULibrary or None
        The action-unit library (:func:`pipeline.read_model` loads it).
    folder : Path or None
        The folder it was read from.
    warnings : list of str
        What reading found (e.g. no mandible, an axis detected on the mesh).
    files : dict part -> Path
        The files the parts were read from.
    sources : dict name -> vtkPolyData
        The VTK data as read; :func:`pipeline.model.write_model` writes them
        back with the model's points, so every array a stage added survives.
    """

    face: Surface
    skull: Surface | None = None
    tissue: SoftTissue | None = None
    muscles: dict | None = None
    condylar_axis: dict | None = None
    condylar_axis_source: str | None = None
    au_library: Any = None
    folder: Path | None = None
    warnings: list[str] = field(default_factory=list)
    files: dict[str, Path] = field(default_factory=dict)
    sources: dict[str, Any] = field(default_factory=dict)

    def __repr__(self) -> str:
        parts = [f"face={self.face!r}"]
        if self.skull is not None:
            parts.append(f"skull={self.skull!r}")
        if self.tissue is not None:
            parts.append(f"tissue={self.tissue.n_springs} springs")
        if self.muscles is not None:
            parts.append(f"muscles={len(self.muscles.get('muscle', []))} entries")
        if self.condylar_axis is not None:
            parts.append(f"condylar_axis from {self.condylar_axis_source}")
        if self.au_library is not None:
            parts.append("au_library")
        if self.folder is not None:
            parts.append(f"folder={str(self.folder)!r}")
        return f"HeadModel({', '.join(parts)})"

    @property
    def skull_segment(self) -> np.ndarray:
        """(P,) int base segment of every skull vertex (0 where the skull has none)."""
        if self.skull is None:
            return np.zeros(0, np.int64)
        seg = self.skull.point_data.get("segment")
        if seg is None:
            return np.zeros(self.skull.n_points, np.int64)
        return np.rint(np.asarray(seg)).astype(np.int64).reshape(-1)

    @property
    def has_mandible(self) -> bool:
        return bool(np.any(self.skull_segment == MANDIBLE))

    @property
    def landmarks(self) -> dict[str, np.ndarray]:
        """The face's soft-tissue landmarks, LPS mm."""
        return self.face.landmarks
