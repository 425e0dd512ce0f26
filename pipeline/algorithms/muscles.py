"""VTK adapters of the muscle and expression stages.

:class:`MusclePreviewFilter` (seed sec. 6: "force vector preview and the
activation area"): input 0 the face ``vtkPolyData`` (point data ``u``,
``v``), input 1 (optional) the skull ``vtkPolyData`` (point data
``segment``); output the skin with ``force`` vectors and ``activation``
areas plus the fibre lines (:func:`pipeline.muscles.muscle_preview_arrays`).
Properties: ``MuscleFile`` (placed muscles, TOML/JSON) or ``LandmarkFile``
(JSON/CSV/``.mrk.json``; the template is placed on the face),
``Activations`` (``"zygomaticus_major_l=1,frontalis_medial_l=0.5"``; empty:
every muscle at 1).

:class:`ExpressionSource`: no input; output the composed face of an AU
library (:meth:`pipeline.facs.AULibrary.compose`). Properties:
``LibraryFile`` (``.fau``), ``ActionUnits`` (``"12=0.8,4=0.3"``),
``Emotions`` (``"happiness=0.5"``).

:func:`render_expressions`: offscreen pictures of composed expressions
(default: rest and the six emotions), coloured by the displacement, for
``make demo``.
"""

from __future__ import annotations

from typing import Any

from ..pictures import render_expressions
from ._vtk import FaceFEMAlgorithm

__all__ = ["MusclePreviewFilter", "ExpressionSource", "render_expressions"]


def _weights(text: str, what: str) -> dict[str, float]:
    from ..facs import parse_weight_args

    items = [s for s in (text or "").replace(";", ",").split(",") if s.strip()]
    return parse_weight_args(items, what=what)


class MusclePreviewFilter(FaceFEMAlgorithm):
    """Muscle force vectors and activation areas on the face, as a VTK filter."""

    def __init__(self) -> None:
        super().__init__(nInputPorts=2, nOutputPorts=1, outputType="vtkPolyData")
        self._muscle_file: str | None = None
        self._landmark_file: str | None = None
        self._activations = ""
        self.muscles = None  # the last placed / loaded muscles

    def FillInputPortInformation(self, port: int, info: Any) -> int:  # noqa: N802
        from vtkmodules.vtkCommonExecutionModel import vtkAlgorithm

        info.Set(vtkAlgorithm.INPUT_REQUIRED_DATA_TYPE(), "vtkPolyData")
        if port == 1:
            info.Set(vtkAlgorithm.INPUT_IS_OPTIONAL(), 1)
        return 1

    def SetMuscleFile(self, path: str | None) -> None:  # noqa: N802 - VTK API
        self._set("_muscle_file", None if path is None else str(path))

    def GetMuscleFile(self) -> str | None:  # noqa: N802
        return self._muscle_file

    def SetLandmarkFile(self, path: str | None) -> None:  # noqa: N802
        self._set("_landmark_file", None if path is None else str(path))

    def GetLandmarkFile(self) -> str | None:  # noqa: N802
        return self._landmark_file

    def SetActivations(self, text: str) -> None:  # noqa: N802
        self._set("_activations", str(text or ""))

    def GetActivations(self) -> str:  # noqa: N802
        return self._activations

    def request_data(self, request: Any, in_info: Any, out_info: Any) -> None:
        from vtkmodules.vtkCommonDataModel import vtkPolyData

        from .. import muscles as M
        from ..errors import InputError
        from ..io import polydata_from_arrays
        from ..model import Surface

        face_poly = vtkPolyData.GetData(in_info[0], 0)
        if face_poly is None:
            raise InputError("MusclePreviewFilter: needs the face on port 0")
        skull_poly = None
        if in_info[1].GetNumberOfInformationObjects() > 0:
            skull_poly = vtkPolyData.GetData(in_info[1], 0)
        face = Surface.from_polydata(face_poly, "face")
        bones = None if skull_poly is None else M.BoneSurfaces.from_polydata(skull_poly)
        if self._muscle_file:
            muscles = M.load_muscle_file(self._muscle_file)
        elif self._landmark_file:
            muscles = M.place_muscles(M.read_landmarks(self._landmark_file), face, bones)
        else:
            raise InputError("MusclePreviewFilter: set MuscleFile or LandmarkFile")
        self.muscles = muscles
        acts = _weights(self._activations, "Activations") or None
        if acts:
            unknown = [n for n in acts if n not in muscles]
            if unknown:
                raise InputError(f"MusclePreviewFilter: unknown muscles {unknown}")
        arrays = M.muscle_preview_arrays(muscles, face, activations=acts, skull=bones)
        pts = arrays.pop("points")
        vtkPolyData.GetData(out_info, 0).ShallowCopy(polydata_from_arrays(pts, **arrays))


class ExpressionSource(FaceFEMAlgorithm):
    """A face with an expression composed from an AU library, as a VTK source."""

    def __init__(self) -> None:
        super().__init__(nInputPorts=0, nOutputPorts=1, outputType="vtkPolyData")
        self._library_file: str | None = None
        self._aus = ""
        self._emotions = ""
        self._lib = None
        self._lib_path = None

    def SetLibraryFile(self, path: str | None) -> None:  # noqa: N802
        self._set("_library_file", None if path is None else str(path))

    def SetActionUnits(self, text: str) -> None:  # noqa: N802
        self._set("_aus", str(text or ""))

    def SetEmotions(self, text: str) -> None:  # noqa: N802
        self._set("_emotions", str(text or ""))

    def request_data(self, request: Any, in_info: Any, out_info: Any) -> None:
        from vtkmodules.vtkCommonDataModel import vtkPolyData

        from ..errors import InputError
        from ..facs import AULibrary
        from ..io import polydata_from_arrays

        if not self._library_file:
            raise InputError("ExpressionSource: set LibraryFile")
        if self._lib is None or self._lib_path != self._library_file:
            # the library is memory-mapped once; weight changes only re-compose
            self._lib = AULibrary.load(self._library_file)
            self._lib_path = self._library_file
        lib = self._lib
        aus = _weights(self._aus, "ActionUnits")
        emotions = _weights(self._emotions, "Emotions")
        pts = lib.compose(aus, emotions).astype(float)
        poly = polydata_from_arrays(pts, triangles=lib.triangles,
                                    point_data={"displacement": pts - lib.x0})
        vtkPolyData.GetData(out_info, 0).ShallowCopy(poly)


