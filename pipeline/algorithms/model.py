"""VTK adapters of the head model: a model folder as data, and its expressions.

:class:`ModelReader`: no input; ``FileName`` is a model folder or its manifest
(``model.facefem``, :data:`pipeline.model.MANIFEST`). Output a
``vtkMultiBlockDataSet`` with the blocks ``face`` (the FEM face: ``u``, ``v``,
``boundary``, ``alpha``, ``beta``, landmarks in field data), ``skull``
(``segment``), ``springs`` (``k``, ``segment``, ``node``) and ``muscles``
(``muscles_preview.vtp``: force vectors, activation, fibre lines) where the
folder has them. Field data ``facefem_model`` (JSON) holds the folder, so that
filters downstream find the AU library.

:class:`ExpressionFilter`: input a model (the reader's output, or any data set
with that field data; or set ``LibraryFile``); output the face of the AU
library (the render mesh) with an expression composed from per-AU-and-side and
per-emotion weights (:meth:`SetWeight`, added to those of an optional
expression file), point arrays ``displacement`` and ``displacement_total`` (mm).
The weights save to an expression file (:meth:`SaveExpression`,
:func:`pipeline.facs.write_expression_file`), which ``facefem express
--expression FILE`` and this filter's ``ExpressionFile`` take.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ._vtk import FaceFEMAlgorithm

__all__ = ["ModelReader", "ModelBuilder", "ExpressionFilter", "MODEL_FIELD"]

#: Field data of the reader's output naming the model folder.
MODEL_FIELD = "facefem_model"


def _model_blocks(folder, out) -> None:
    """Fill the multiblock ``out`` with the model folder's parts (module docstring)."""
    from vtkmodules.vtkCommonDataModel import vtkCompositeDataSet

    from ..io import read_vtp, set_field_json
    from ..model import model_files

    found = model_files(folder)
    blocks = [(name, found[key]) for name, key in (
        ("face", "face"), ("skull", "skull"), ("springs", "springs"),
        ("muscles", "muscles_preview")) if found[key] is not None]
    out.SetNumberOfBlocks(len(blocks))
    for i, (name, path) in enumerate(blocks):
        out.SetBlock(i, read_vtp(path))
        out.GetMetaData(i).Set(vtkCompositeDataSet.NAME(), name)
    set_field_json(out, MODEL_FIELD, {"folder": str(folder), "blocks": [n for n, _ in blocks],
                                      "au_library": found["au_library"] is not None})


class ModelReader(FaceFEMAlgorithm):
    """A model folder as a multiblock data set (module docstring)."""

    def __init__(self) -> None:
        super().__init__(nInputPorts=0, nOutputPorts=1, outputType="vtkMultiBlockDataSet")
        self._file: str | None = None

    def SetFileName(self, path: str | None) -> None:  # noqa: N802 - VTK API
        self._set("_file", None if path is None else str(path))

    def GetFileName(self) -> str | None:  # noqa: N802
        return self._file

    def request_data(self, request: Any, in_info: Any, out_info: Any) -> None:
        from vtkmodules.vtkCommonDataModel import vtkMultiBlockDataSet

        from ..errors import InputError
        from ..model import model_folder_of

        if not self._file:
            raise InputError("ModelReader: set FileName (a model folder or its model.facefem)")
        _model_blocks(model_folder_of(self._file), vtkMultiBlockDataSet.GetData(out_info, 0))


class ModelBuilder(FaceFEMAlgorithm):
    """The whole chain (``facefem run``) on an input volume, into ``OutputFolder``.

    Input: a ``vtkImageData`` (the FaceFEM volume reader's output: a CT, a DICOM
    folder). Output: the built model, as :class:`ModelReader` gives it. The
    optional inputs of ``facefem run`` are properties: ``LandmarkFile``,
    ``LabelsFile`` or ``MandibleCutFile``, ``CondylarAxisFile``, ``Vertices``.
    Progress goes to ``UpdateProgress`` (ParaView's progress bar) with the stage
    in the progress text. The chain itself is :attr:`build` (the layer above the
    adapters gives it: ``pipeline.build_model``), called as
    ``build(volume, folder, landmarks=, labels=, mandible_cut=, condylar_axis=,
    vertices=, progress=)``.
    """

    build = None

    def __init__(self) -> None:
        super().__init__(nInputPorts=1, inputType="vtkImageData", nOutputPorts=1,
                         outputType="vtkMultiBlockDataSet")
        self._out: str | None = None
        self._landmarks = self._labels = self._cut = self._axis = None
        self._vertices = 20000

    def SetOutputFolder(self, path: str | None) -> None:  # noqa: N802 - VTK API
        self._set("_out", path or None)

    def SetLandmarkFile(self, path: str | None) -> None:  # noqa: N802
        self._set("_landmarks", path or None)

    def SetLabelsFile(self, path: str | None) -> None:  # noqa: N802
        self._set("_labels", path or None)

    def SetMandibleCutFile(self, path: str | None) -> None:  # noqa: N802
        self._set("_cut", path or None)

    def SetCondylarAxisFile(self, path: str | None) -> None:  # noqa: N802
        self._set("_axis", path or None)

    def SetVertices(self, n: int) -> None:  # noqa: N802
        self._set("_vertices", int(n))

    def request_data(self, request: Any, in_info: Any, out_info: Any) -> None:
        from vtkmodules.vtkCommonDataModel import vtkImageData, vtkMultiBlockDataSet

        from ..errors import InputError
        from .acquisition import volume_from_image

        if self.build is None:
            raise InputError("FaceFEM model: no chain to run (set ModelBuilder.build, e.g. "
                             "pipeline.build_model)")
        if not self._out:
            raise InputError("FaceFEM model: set OutputFolder (where the model is written)")
        image = vtkImageData.GetData(in_info[0], 0)
        if image is None:
            raise InputError("FaceFEM model: needs a volume on its input")
        volume = volume_from_image(image, source="the FaceFEM model filter's input")

        def progress(fraction: float, message: str) -> None:
            self.SetProgressText(message)
            self.UpdateProgress(fraction)

        self.build(volume, self._out, landmarks=self._landmarks, labels=self._labels,
                   mandible_cut=self._cut, condylar_axis=self._axis, vertices=self._vertices,
                   pictures=False, progress=progress)  # ParaView shows the model itself
        _model_blocks(Path(self._out).resolve(), vtkMultiBlockDataSet.GetData(out_info, 0))


class ExpressionFilter(FaceFEMAlgorithm):
    """An expression of a model's face from slider weights (module docstring)."""

    def __init__(self) -> None:
        super().__init__(nInputPorts=1, nOutputPorts=1, outputType="vtkPolyData")
        self._weights: dict[str, float] = {}
        self._library_file: str | None = None
        self._expression_file: str | None = None
        self._lib = None
        self._lib_path: str | None = None
        self.warnings: list[str] = []

    def FillInputPortInformation(self, port: int, info: Any) -> int:  # noqa: N802
        from vtkmodules.vtkCommonExecutionModel import vtkAlgorithm

        info.Set(vtkAlgorithm.INPUT_REQUIRED_DATA_TYPE(), "vtkDataObject")
        info.Set(vtkAlgorithm.INPUT_IS_OPTIONAL(), 1)
        return 1

    # --- weights ----------------------------------------------------------------------
    def SetWeight(self, name: str, value: float) -> None:  # noqa: N802 - VTK API
        """Weight of an AU and side (``"12L"``) or of an emotion (``"happiness"``), 0..1."""
        value = float(value)
        if self._weights.get(name, 0.0) != value:
            if value == 0.0:
                self._weights.pop(name, None)
            else:
                self._weights[name] = value
            self.Modified()

    def GetWeight(self, name: str) -> float:  # noqa: N802
        return self._weights.get(name, 0.0)

    def Reset(self) -> None:  # noqa: N802
        """All weights back to 0 (the rest face)."""
        if self._weights:
            self._weights = {}
            self.Modified()

    def SetExpressionFile(self, path: str | None) -> None:  # noqa: N802
        """A saved expression (:func:`pipeline.facs.read_expression_file`) the slider weights
        add to: load an expression, then edit it."""
        self._set("_expression_file", None if not path else str(path))

    def weights(self) -> tuple[dict[str, float], dict[str, float]]:
        """The current (aus, emotions) weights: the expression file's plus the sliders'."""
        from ..facs import EMOTIONS, read_expression_file

        aus: dict[str, float] = {}
        emo: dict[str, float] = {}
        if getattr(self, "_expression_file", None):
            aus, emo = read_expression_file(self._expression_file)
        for k, v in self._weights.items():
            table = emo if k in EMOTIONS else aus
            table[k] = table.get(k, 0.0) + v
        return ({k: v for k, v in aus.items() if v}, {k: v for k, v in emo.items() if v})

    def SaveExpression(self, path: str) -> str:  # noqa: N802
        """Write the current weights as an expression file (``facefem express --expression``)."""
        from ..facs import write_expression_file

        aus, emo = self.weights()
        return str(write_expression_file(path, aus=aus, emotions=emo))

    def SetLibraryFile(self, path: str | None) -> None:  # noqa: N802
        """An AU library (``.fau``) to use instead of the input model's."""
        self._set("_library_file", None if not path else str(path))

    # --- the update ---------------------------------------------------------------------
    def _library_path(self, in_info: Any) -> str:
        from vtkmodules.vtkCommonDataModel import vtkDataObject

        from ..errors import InputError
        from ..io import field_json
        from ..model import FILES

        if self._library_file:
            return self._library_file
        data = vtkDataObject.GetData(in_info[0], 0) if in_info[0].GetNumberOfInformationObjects() \
            else None
        doc = field_json(data, MODEL_FIELD) if data is not None else None
        surgery = field_json(data, "surgery") if data is not None else None
        if not (isinstance(doc, dict) and "folder" in doc) and isinstance(surgery, dict) \
                and surgery.get("model"):
            # a post-operative face of FaceFEM surgery: the pre-operative model's library
            # (a model's own field wins: VTK may pass field data on from upstream)
            doc = {"folder": surgery["model"]}
        if not isinstance(doc, dict) or "folder" not in doc:
            raise InputError("FaceFEM expression: the input is not a FaceFEM model (open the "
                             "model folder's model.facefem) and no LibraryFile is set")
        path = Path(doc["folder"]) / FILES["au_library"]
        if not path.is_file():
            raise InputError(f"FaceFEM expression: the model {doc['folder']} has no AU library "
                             "(au_library.fau): build it with facefem library MODEL")
        return str(path)

    def request_data(self, request: Any, in_info: Any, out_info: Any) -> None:
        from vtkmodules.vtkCommonDataModel import vtkPolyData

        from ..errors import InputError
        from ..facs import AULibrary
        from ..io import polydata_from_arrays, set_field_json

        self.warnings = []
        path = self._library_path(in_info)
        if self._lib is None or self._lib_path != path:
            # memory-mapped once; a slider change only re-composes (one BLAS product)
            self._lib, self._lib_path = AULibrary.load(path), path
        lib = self._lib
        aus, emo = self.weights()
        missing = []
        for table in (aus, emo):
            for key in list(table):
                try:
                    lib.weights(*(({key: 1.0}, None) if table is aus else (None, {key: 1.0})))
                except InputError:
                    missing.append(key)
                    del table[key]
        if missing:
            # a slider of an AU whose muscles the scan does not cover: the rest still composes
            self.warnings.append(f"FaceFEM expression: this model has no field for "
                                 f"{', '.join(missing)} (left at 0)")
        pts = lib.compose(aus, emo).astype(np.float64)
        d = pts - lib.x0
        info = {"aus": aus, "emotions": emo, "library": str(path)}
        post = self._postop_face(in_info, lib)
        if post is not None:
            # live on a post-operative face: its rest points plus the pre-operative fields at
            # the FEM vertices (render vertex i is FEM vertex i); exact needs the
            # post-operative library (facefem surgery builds it)
            rest, tris = post
            d = d[: len(rest)]
            pts, triangles = rest + d, tris
            info["postoperative"] = ("live: the post-operative rest face plus the "
                                     "pre-operative AU fields; the post-operative AU library "
                                     "(facefem surgery MODEL PLAN -o OUT) gives the exact one")
        else:
            triangles = lib.triangles
        poly = polydata_from_arrays(pts, triangles=triangles, point_data={
            "displacement": d, "displacement_total": np.linalg.norm(d, axis=1)})
        set_field_json(poly, "expression", info)
        vtkPolyData.GetData(out_info, 0).ShallowCopy(poly)

    @staticmethod
    def _postop_face(in_info: Any, lib) -> tuple[np.ndarray, np.ndarray] | None:
        """The post-operative FEM face of a FaceFEM surgery input (points, triangles)."""
        from vtkmodules.vtkCommonDataModel import vtkPolyData

        from ..errors import InputError
        from ..io import field_json, polydata_to_arrays

        if not in_info[0].GetNumberOfInformationObjects():
            return None
        data = vtkPolyData.GetData(in_info[0], 0)
        if data is None or not isinstance(field_json(data, "surgery"), dict):
            return None
        arr = polydata_to_arrays(data)
        if len(arr["points"]) > len(lib.x0):
            raise InputError("FaceFEM expression: the post-operative face has more vertices "
                             "than the AU library's mesh: not this model's face")
        return arr["points"], arr["triangles"]
