"""VTK adapter of the surgery stage: a plan applied to face, skull and springs.

:class:`SurgerySimulator` has three inputs, all ``vtkPolyData``:

0. the face (triangles; point arrays ``u``, ``v``, optional ``boundary``;
   cell arrays ``alpha``, ``beta``; field data ``landmarks``),
1. the skull (point array ``segment``: 0 skull, 1 mandible),
2. the springs (``springs.vtp`` of the tissue stage: line cells node ->
   anchor, cell arrays ``k``, ``segment``, ``node``),

and two outputs: 0 the post-operative face (point arrays ``displacement``,
``displacement_total``, ``displacement_normal``, ``spring_load``, ``u``,
``v``), 1 the post-operative skull (``segment``, ``surgical_segment``,
``displacement``). Field data ``surgery`` (JSON) carries the landmark table,
the ratios and the warnings. Set the plan with :meth:`SetPlanFile` (a
TOML/JSON path or a preset name) and the hinge axis with
:meth:`SetCondylarAxis` (left and right condyle, mm).

:class:`ModelSurgerySource` has no input: it reads a model folder as
``facefem surgery`` does and gives the same two outputs.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ._vtk import FaceFEMAlgorithm

__all__ = ["SurgerySimulator", "ModelSurgerySource", "LiveSurgeryFilter", "PostOpModelFilter",
           "OSTEOTOMY_CHOICES", "MOVE_COMPONENTS"]


class SurgerySimulator(FaceFEMAlgorithm):
    """Apply a surgery plan (see the module docstring for ports and arrays)."""

    def __init__(self) -> None:
        super().__init__(nInputPorts=3, inputType="vtkPolyData", nOutputPorts=2,
                         outputType="vtkPolyData")
        self._plan_file = "jaw_rotation_15deg"
        self._axis: tuple | None = None
        self._use_boundary = True

    def SetPlanFile(self, path: str) -> None:  # noqa: N802 - VTK API
        self._set("_plan_file", str(path))

    def GetPlanFile(self) -> str:  # noqa: N802
        return self._plan_file

    def SetCondylarAxis(self, left, right) -> None:  # noqa: N802
        value = (tuple(float(v) for v in left), tuple(float(v) for v in right))
        self._set("_axis", value)

    def SetUseBoundary(self, flag: bool) -> None:  # noqa: N802
        self._set("_use_boundary", bool(flag))

    def request_data(self, request: Any, in_info: Any, out_info: Any) -> None:
        from vtkmodules.vtkCommonDataModel import vtkPolyData

        from ..errors import InputError
        from ..model import detect_condyles, model_from_polydata
        from ..surgery import load_plan, simulate_model

        face_p = vtkPolyData.GetData(in_info[0], 0)
        skull_p = vtkPolyData.GetData(in_info[1], 0)
        springs_p = vtkPolyData.GetData(in_info[2], 0)
        if face_p is None or skull_p is None or springs_p is None:
            raise InputError("SurgerySimulator needs face, skull and springs inputs")
        model = model_from_polydata(face_p, skull_p, springs_p, names={
            "face": "SurgerySimulator: the face", "springs": "SurgerySimulator: the springs"})
        seg = model.skull_segment
        model.condylar_axis = ({"left": list(self._axis[0]), "right": list(self._axis[1])}
                               if self._axis is not None
                               else detect_condyles(model.skull.points, seg))
        res = simulate_model(model, load_plan(self._plan_file), use_boundary=self._use_boundary)
        _set_outputs(out_info, res, model.face.uv, model.face.triangles, seg)


def _set_outputs(out_info: Any, res: Any, uv: np.ndarray, triangles: np.ndarray,
                 seg: np.ndarray, folder: str | None = None) -> None:
    """Port 0 the post-operative face, port 1 the skull (module docstring for the arrays)."""
    from vtkmodules.vtkCommonDataModel import vtkPolyData

    from ..io import polydata_from_arrays, set_field_json

    disp = res.displacement
    face_out = polydata_from_arrays(res.face_post, triangles=triangles, point_data={
        "u": uv[:, 0].copy(), "v": uv[:, 1].copy(), "displacement": disp,
        "displacement_total": np.linalg.norm(disp, axis=1),
        "displacement_normal": res.normal_displacement, "spring_load": res.spring_load})
    sk = res.skull
    skull_out = polydata_from_arrays(res.skull_post, triangles=res.skull_triangles_post,
                                     point_data={"segment": seg.astype(np.uint8),
                                                 "surgical_segment":
                                                     sk.vertex_segment.astype(np.int32),
                                                 "displacement":
                                                     res.skull_post - res.skull_pre})
    info = {"plan": res.realised.plan.name, "model": folder, "landmarks": res.landmarks,
            "ratios": res.ratios, "warnings": res.warnings, "segments": sk.names}
    for out in (face_out, skull_out):
        set_field_json(out, "surgery", info)
    for port, data in ((0, face_out), (1, skull_out)):
        vtkPolyData.GetData(out_info, port).ShallowCopy(data)


class ModelSurgerySource(FaceFEMAlgorithm):
    """A surgery plan applied to a model folder, as a VTK source (no inputs).

    Reads the folder as ``facefem surgery`` does (:func:`pipeline.surgery.read_surgery_model`:
    face, skull, springs, the condylar axis from the plan, ``condylar_axis.json``,
    ``truth.json`` or the skull, and the muscles) and runs
    :func:`pipeline.surgery.simulate_model`; nothing is written. Outputs and
    arrays are those of :class:`SurgerySimulator`. Properties: ``ModelFolder``,
    ``PlanFile`` (a TOML/JSON path or a preset name), ``UseBoundary``.
    """

    def __init__(self) -> None:
        super().__init__(nInputPorts=0, nOutputPorts=2, outputType="vtkPolyData")
        self._model: str | None = None
        self._plan_file = "mandibular_advancement_5mm"
        self._use_boundary = True
        self.result = None  # the SurgeryResult of the last update

    def SetModelFolder(self, path: str | None) -> None:  # noqa: N802 - VTK API
        self._set("_model", str(path) if path else None)

    def GetModelFolder(self) -> str | None:  # noqa: N802
        return self._model

    def SetPlanFile(self, path: str) -> None:  # noqa: N802
        self._set("_plan_file", str(path))

    def GetPlanFile(self) -> str:  # noqa: N802
        return self._plan_file

    def SetUseBoundary(self, flag: bool) -> None:  # noqa: N802
        self._set("_use_boundary", bool(flag))

    def request_data(self, request: Any, in_info: Any, out_info: Any) -> None:
        from ..errors import InputError
        from ..surgery import load_plan, read_surgery_model, simulate_model

        if not self._model:
            raise InputError("ModelSurgerySource: no model folder set")
        plan = load_plan(self._plan_file)
        model = read_surgery_model(self._model, plan)
        # the same call as run_surgery, without writing the output files
        res = simulate_model(model, plan, use_boundary=self._use_boundary)
        self.result = res
        _set_outputs(out_info, res, model.face.uv, model.face.triangles, model.skull_segment,
                     str(model.folder))


#: The osteotomy choices of :class:`LiveSurgeryFilter` (``Osteotomies``): name -> cuts.
OSTEOTOMY_CHOICES = {
    "none": (),
    "lefort1": ("lefort1",),
    "bsso": ("bsso",),
    "genioplasty": ("genioplasty",),
    "lefort1+bsso": ("lefort1", "bsso"),
    "lefort1+bsso+genioplasty": ("lefort1", "bsso",
                                 {"preset": "genioplasty", "segment": "mandible_body"}),
}
#: Components of a segment's move: translation (mm), rotation about its pivot (deg), opening.
MOVE_COMPONENTS = ("tx", "ty", "tz", "rx", "ry", "rz", "hinge")


class LiveSurgeryFilter(FaceFEMAlgorithm):
    """Bone segments moved live, the face following in real time (:class:`LiveSurgery`).

    Input: a model (the :class:`ModelReader`'s output). Outputs: 0 the post-operative
    face (point arrays ``displacement``, ``displacement_total``, ``u``, ``v``; field
    data ``surgery``: the mode, the model folder, the error bound, warnings), 1 the
    moved skull (``surgical_segment``, ``displacement``). ``Osteotomies`` (a name of
    :data:`OSTEOTOMY_CHOICES`) or ``PlanFile`` (its cuts) define the segments;
    :meth:`SetMove` sets one component of a segment's move; with ``Exact`` the output
    is the full surgery solve of the same moves (as ``facefem surgery``) instead of
    the preview; :meth:`SavePlan` writes the moves as a plan file.
    """

    def __init__(self) -> None:
        super().__init__(nInputPorts=1, nOutputPorts=2, outputType="vtkPolyData")
        self._cuts_name = "none"
        self._plan_file: str | None = None
        self._moves: dict[str, list[float]] = {}
        self._exact = False
        self._session = None
        self._session_key = None
        self.warnings: list[str] = []

    def FillInputPortInformation(self, port: int, info: Any) -> int:  # noqa: N802
        from vtkmodules.vtkCommonExecutionModel import vtkAlgorithm

        info.Set(vtkAlgorithm.INPUT_REQUIRED_DATA_TYPE(), "vtkDataObject")
        return 1

    def SetOsteotomies(self, name: str) -> None:  # noqa: N802 - VTK API
        from ..errors import InputError

        if name not in OSTEOTOMY_CHOICES:
            raise InputError(f"Osteotomies must be one of {sorted(OSTEOTOMY_CHOICES)}, got "
                             f"{name!r}")
        self._set("_cuts_name", name)

    def SetPlanFile(self, path: str | None) -> None:  # noqa: N802
        self._set("_plan_file", path or None)

    def SetMove(self, segment: str, component: str, value: float) -> None:  # noqa: N802
        """One component (:data:`MOVE_COMPONENTS`) of a segment's move (mm or degrees)."""
        i = MOVE_COMPONENTS.index(component)
        move = self._moves.setdefault(segment, [0.0] * len(MOVE_COMPONENTS))
        if move[i] != float(value):
            move[i] = float(value)
            self.Modified()

    def SetExact(self, flag: bool) -> None:  # noqa: N802
        self._set("_exact", bool(flag))

    def session(self, folder: str):
        """The live session of the model and cuts (unit fields computed once)."""
        from ..surgery import LiveSurgery

        cuts = self._plan_file or OSTEOTOMY_CHOICES[self._cuts_name]
        key = (folder, self._plan_file, self._cuts_name)
        if self._session is None or self._session_key != key:
            self._session, self._session_key = LiveSurgery(folder, list(cuts) if isinstance(
                cuts, tuple) else cuts), key
        return self._session

    def _apply_moves(self, live) -> None:
        live.reset()
        for seg, m in self._moves.items():
            if not any(m):
                continue
            if seg not in live.segments:
                self.warnings.append(f"FaceFEM live surgery: no segment {seg!r} with these "
                                     f"osteotomies (segments: {', '.join(live.segments)}): its "
                                     "sliders are ignored")
                continue
            live.set_move(seg, translation_mm=m[0:3], rotation_deg=m[3:6], hinge_deg=m[6])

    def SavePlan(self, path: str, folder: str | None = None) -> str:  # noqa: N802
        """Write the current moves (with the cuts) as a plan ``facefem surgery`` runs."""
        from ..errors import InputError

        folder = folder or (self._session_key[0] if self._session_key else None)
        if folder is None:
            raise InputError("FaceFEM live surgery: update the filter before saving its plan")
        live = self.session(folder)
        self._apply_moves(live)
        return str(live.save_plan(path))

    def request_data(self, request: Any, in_info: Any, out_info: Any) -> None:
        from vtkmodules.vtkCommonDataModel import vtkDataObject, vtkPolyData

        from ..errors import InputError
        from ..io import field_json, polydata_from_arrays, set_field_json
        from .model import MODEL_FIELD

        self.warnings = []
        data = vtkDataObject.GetData(in_info[0], 0)
        doc = field_json(data, MODEL_FIELD) if data is not None else None
        if not isinstance(doc, dict) or "folder" not in doc:
            raise InputError("FaceFEM live surgery: the input is not a FaceFEM model (open the "
                             "model folder's model.facefem)")
        folder = doc["folder"]
        live = self.session(folder)
        self._apply_moves(live)
        face = live.model.face
        if self._exact:
            res = live.exact()
            self.warnings += res.warnings
            _set_outputs(out_info, res, face.uv, face.triangles, live.model.skull_segment, folder)
            for port in (0, 1):
                out = vtkPolyData.GetData(out_info, port)
                info = field_json(out, "surgery") or {}
                set_field_json(out, "surgery", {**info, "mode": "exact",
                                                "plan": live.plan_document()})
            return
        pv = live.preview()
        self.warnings += pv.warnings
        d = pv.displacement
        uv = face.require_uv()
        face_out = polydata_from_arrays(pv.face_post, triangles=face.triangles, point_data={
            "u": uv[:, 0].copy(), "v": uv[:, 1].copy(), "displacement": d,
            "displacement_total": np.linalg.norm(d, axis=1)})
        sk = live.skull
        pts = sk.points.copy()
        for sid, name in enumerate(sk.names):
            m = sk.vertex_segment == sid
            if m.any() and name in pv.transforms:
                pts[m] = pv.transforms[name].apply(sk.points[m])
        skull_out = polydata_from_arrays(pts, triangles=sk.triangles[sk.triangle_segment >= 0],
                                         point_data={"surgical_segment":
                                                     sk.vertex_segment.astype(np.int32),
                                                     "displacement": pts - sk.points})
        info = {"mode": "preview", "model": folder, "segments": list(live.segments),
                "plan": live.plan_document(),
                "error_bound_mm": pv.error_bound_mm, "warnings": self.warnings,
                "moves": {k: v for k, v in self._moves.items() if any(v)}}
        for port, out in ((0, face_out), (1, skull_out)):
            set_field_json(out, "surgery", info)
            vtkPolyData.GetData(out_info, port).ShallowCopy(out)


class PostOpModelFilter(FaceFEMAlgorithm):
    """The post-operative model of a live surgery, with its own AU library (exact
    post-operative expressions).

    Input: the live surgery's post-operative face (output 0 of
    :class:`LiveSurgeryFilter`: its field data ``surgery`` holds the model folder and the
    plan of the current moves). ``OutputFolder``: where ``facefem surgery`` writes (the
    plan file, tables, and the post-operative model folder ``model/`` with its AU
    library). Output: that post-operative model, as :class:`ModelReader` gives it; the
    expression editor on it composes the exact post-operative expressions. Progress
    goes to ParaView's progress bar.
    """

    def __init__(self) -> None:
        super().__init__(nInputPorts=1, nOutputPorts=1, outputType="vtkMultiBlockDataSet")
        self._out: str | None = None

    def FillInputPortInformation(self, port: int, info: Any) -> int:  # noqa: N802
        from vtkmodules.vtkCommonExecutionModel import vtkAlgorithm

        info.Set(vtkAlgorithm.INPUT_REQUIRED_DATA_TYPE(), "vtkPolyData")
        return 1

    def SetOutputFolder(self, path: str | None) -> None:  # noqa: N802 - VTK API
        self._set("_out", path or None)

    def request_data(self, request: Any, in_info: Any, out_info: Any) -> None:
        from pathlib import Path

        from vtkmodules.vtkCommonDataModel import vtkMultiBlockDataSet, vtkPolyData

        from ..errors import InputError
        from ..facs import run_au_library
        from ..io import field_json
        from ..surgery import parse_plan, run_surgery, write_plan
        from .model import _model_blocks

        if not self._out:
            raise InputError("FaceFEM post-operative model: set OutputFolder")
        data = vtkPolyData.GetData(in_info[0], 0)
        doc = field_json(data, "surgery") if data is not None else None
        if not isinstance(doc, dict) or not doc.get("model") or not doc.get("plan"):
            raise InputError("FaceFEM post-operative model: the input is not the output of "
                             "FaceFEM live surgery")
        out = Path(self._out)
        self.SetProgressText("surgery: the exact solve")
        self.UpdateProgress(0.0)
        plan = parse_plan(doc["plan"], source="live surgery")
        run_surgery(doc["model"], plan, out, pictures=False)
        write_plan(doc["plan"], out / "plan.toml")

        def progress(fraction: float, message: str) -> None:
            self.SetProgressText(f"post-operative AU library: {message}")
            self.UpdateProgress(0.2 + 0.8 * fraction)

        run_au_library(out / "model", progress=progress)
        _model_blocks((out / "model").resolve(), vtkMultiBlockDataSet.GetData(out_info, 0))
