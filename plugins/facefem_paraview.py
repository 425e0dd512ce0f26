"""FaceFEM in ParaView 5.11: a volume reader, the acquisition filters, surgery and expressions.

Load it with *Tools > Manage Plugins > Load New...* (choose this file) or,
in ``pvpython``, ``LoadPlugin("plugins/facefem_paraview.py", ns=globals())``.
It adds (in *Filters > FaceFEM* and *Sources > FaceFEM*):

- **FaceFEM volume reader**: every volume FaceFEM reads (NRRD including
  detached multi-file headers such as headsq's, MetaImage, NIfTI, VTI), with
  FaceFEM's orientation handling (LPS, direction matrix).
- **FaceFEM range scan** (image -> face polydata): the cylindrical range
  scan of the skin, the face mesh with point arrays ``u``, ``v``,
  ``landmark_id`` and field data ``landmarks``; *RaysPerSlice*,
  *TargetVertices* (0: full resolution), *LandmarkFile* (optional).
- **FaceFEM skull** (CT -> skull polydata, point array ``segment``):
  *AutomaticThreshold* (as ``facefem skull``), *BoneThreshold* (CT units),
  *TargetTriangles* (0: no decimation).
- **FaceFEM segmentation** (CT -> label image ``labels``: 0 air, 2 fat,
  3 soft tissue, 4 bone, 5 mandible where separable): *Method*
  (auto/hu/otsu), *Thresholds* (air, fat, soft upper bounds in HU).
- **FaceFEM edges** (image -> uint8 Canny edges per axial slice): *Sigma*,
  *LowThreshold*, *HighThreshold*.
- **FaceFEM surgery** (source): a model folder and a plan (*Preset* or
  *PlanFile*) -> output 0 the post-operative face (``displacement``,
  ``displacement_total``, ``displacement_normal``, ``spring_load``), output
  1 the moved skull; as ``facefem surgery`` but nothing is written.
- **FaceFEM model** (filter on a volume, e.g. the volume reader's DICOM folder): the
  whole chain of ``facefem run`` into *OutputFolder*, with its optional inputs
  (*LandmarkFile*, *LabelsFile* or *MandibleCutFile*, *CondylarAxisFile*,
  *Vertices*); the progress bar follows the stages; the output is the model as
  the model reader gives it.
- **FaceFEM model reader** (File > Open a model folder's ``model.facefem``): the
  model as blocks ``face``, ``skull``, ``springs``, ``muscles`` with their arrays.
- **FaceFEM expression editor** (filter on an opened model): one slider (0-1) per
  action unit and side and per emotion, grouped by face region (brows, eyes,
  nose, cheeks, mouth, jaw; emotions); the face of the AU library composed at
  once (Auto Apply: while dragging), coloured by ``displacement_total``.
  *ExpressionFile* adds a saved expression; *SaveExpression* writes the current
  weights to *SaveAs* (a file ``facefem express --expression`` takes). The
  properties panel's *Restore Defaults* puts every slider back to 0.
- **FaceFEM live surgery** (filter on an opened model): bone segments moved with
  sliders, the face following at once (unit move fields, one factorisation):
  *Osteotomies* (none, Le Fort I, BSSO, genioplasty and combinations) or
  *PlanFile* (its cuts) make the segments; per segment (maxilla, mandible body,
  chin, the uncut mandible) translations Tx, Ty, Tz (mm, LPS: advancement is
  -y) and rotations Rx, Ry, Rz (degrees about the segment's pivot), the jaw's
  opening; *Exact* shows the full surgery solve of the same moves; *SaveAs* +
  *SavePlan* write them as a plan ``facefem surgery`` runs. Output 0 the
  post-operative face, 1 the moved bone; the expression editor on output 0
  gives the post-operative expressions.
- **FaceFEM post-operative model** (filter on the live surgery's output 0): the
  exact solve of the current moves written by ``facefem surgery`` into
  *OutputFolder* with the post-operative AU library (progress shown); its output
  is that post-operative model, on which the expression editor composes the
  exact post-operative expressions.
- **FaceFEM expression** (source): a face composed from a model's AU
  library (``au_library.fau``): set *ActionUnits* (``12=0.8, 4=0.3``) and
  *Emotions* (``happiness=0.5``); the output carries the ``displacement``
  point array (mm). Changing a weight re-composes in milliseconds.

The classes are thin subclasses of :mod:`pipeline.algorithms` adapters; the
FaceFEM checkout this file lives in is put on ``sys.path``. An adapter's
error is shown in ParaView's output window (``FaceFEM: <message>``) and the
filter's output stays empty. ParaView 5.11's Python plugin loader calls
``inspect.getargspec``, which Python 3.11 no longer has: ``facefem paraview``
starts ParaView with ``PYTHONPATH=plugins/pv511_shim`` and this plugin loaded.
"""

import inspect
import os
import sys

if not hasattr(inspect, "getargspec"):  # ParaView 5.11's loader on Python 3.11
    inspect.getargspec = inspect.getfullargspec

_ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if _ROOT not in sys.path:
    sys.path.insert(0, _ROOT)

from paraview.util.vtkAlgorithm import smdomain, smhint, smproperty, smproxy  # noqa: E402

import pipeline  # noqa: E402
from pipeline.algorithms.acquisition import (  # noqa: E402
    EdgeFilter,
    RangeScanFilter,
    SegmentationFilter,
    SkullFilter,
)
from pipeline.algorithms.model import ExpressionFilter, ModelBuilder, ModelReader  # noqa: E402
from pipeline.algorithms.muscles import ExpressionSource  # noqa: E402
from pipeline.algorithms.readers import VolumeReader  # noqa: E402
from pipeline.algorithms.surgery import (  # noqa: E402
    MOVE_COMPONENTS,
    OSTEOTOMY_CHOICES,
    LiveSurgeryFilter,
    ModelSurgerySource,
    PostOpModelFilter,
)
from pipeline.facs import EMOTIONS, load_facs  # noqa: E402
from pipeline.surgery import PLAN_PRESETS  # noqa: E402

_EXTENSIONS = "nhdr nrrd mha mhd nii vti"
_MENU = '<ShowInMenu category="FaceFEM"/>'


def _strings(name, values, default):
    """XML of a string property with a drop-down of ``values`` (ParaView's StringListDomain)."""
    items = "".join(f'<String value="{v}"/>' for v in values)
    return (f'<StringVectorProperty name="{name}" command="Set{name}" number_of_elements="1" '
            f'default_values="{default}"><StringListDomain name="list">{items}'
            "</StringListDomain></StringVectorProperty>")


def _doc(text):
    """A property's tooltip. ``label=`` would rename the property in ``paraview.simple``
    (its Python name is the label without spaces), so the names stay CamelCase."""
    return smdomain.xml(f"<Documentation>{text}</Documentation>")


def _shown(alg, ok):
    """ParaView has no caller to re-raise an adapter's error: print it in its output window."""
    err = getattr(alg, "_facefem_error", None)
    if not ok and err is not None:
        from vtkmodules.vtkCommonCore import vtkOutputWindow

        vtkOutputWindow.GetInstance().DisplayErrorText(f"FaceFEM: {err}\n")
        alg._facefem_error = None
    return ok


@smproxy.reader(name="FaceFEMVolumeReader", label="FaceFEM volume reader",
                extensions=_EXTENSIONS,
                file_description="FaceFEM volumes (NRRD, MetaImage, NIfTI, VTI)")
class FaceFEMVolumeReader(VolumeReader):
    @smproperty.stringvector(name="FileName")
    @smdomain.filelist()
    @smhint.filechooser(extensions=_EXTENSIONS, file_description="FaceFEM volumes")
    def SetFileName(self, name):  # noqa: N802 - VTK API
        super().SetFileName(name)

    @smproperty.stringvector(name="Orientation", default_values="")
    def SetOrientation(self, code):  # noqa: N802
        super().SetOrientation(code or None)

    def RequestInformation(self, request, in_info, out_info):  # noqa: N802
        return _shown(self, super().RequestInformation(request, in_info, out_info))

    def RequestData(self, request, in_info, out_info):  # noqa: N802
        return _shown(self, super().RequestData(request, in_info, out_info))


@smproxy.filter(name="FaceFEMRangeScan", label="FaceFEM range scan")
@smhint.xml(_MENU)
@smproperty.input(name="Input", port_index=0)
@smdomain.datatype(dataTypes=["vtkImageData"], composite_data_supported=False)
class FaceFEMRangeScan(RangeScanFilter):
    @smproperty.intvector(name="RaysPerSlice", default_values=720)
    @_doc("Rays per axial slice of the cylindrical scan (angular samples over 360 degrees).")
    @smdomain.intrange(min=16, max=2880)
    def SetNumberOfRays(self, n):  # noqa: N802
        super().SetNumberOfRays(n)

    @smproperty.intvector(name="TargetVertices", default_values=20000)
    @_doc("Vertices of the reduced face mesh; 0: the full-resolution mesh.")
    @smdomain.intrange(min=0, max=200000)
    def SetTargetVertices(self, n):  # noqa: N802
        super().SetTargetVertices(n)

    @smproperty.stringvector(name="LandmarkFile", default_values="")
    @_doc("Optional named points (JSON, CSV, Slicer .mrk.json, LPS mm) replacing or adding "
          "to the detected landmarks.")
    @smdomain.filelist()
    @smhint.filechooser(extensions="json csv", file_description="Landmarks (JSON, CSV, .mrk.json)")
    def SetLandmarkFileName(self, name):  # noqa: N802
        super().SetLandmarkFileName(name or None)

    def RequestData(self, request, in_info, out_info):  # noqa: N802
        return _shown(self, super().RequestData(request, in_info, out_info))


@smproxy.filter(name="FaceFEMSkull", label="FaceFEM skull")
@smhint.xml(_MENU)
@smproperty.input(name="Input", port_index=0)
@smdomain.datatype(dataTypes=["vtkImageData"], composite_data_supported=False)
class FaceFEMSkull(SkullFilter):
    @smproperty.intvector(name="AutomaticThreshold", default_values=1)
    @_doc("The bone threshold of the tissue segmentation, as facefem skull; off: BoneThreshold.")
    @smdomain.xml('<BooleanDomain name="bool"/>')
    def SetAutomaticThreshold(self, flag):  # noqa: N802
        super().SetAutomaticThreshold(flag)

    @smproperty.doublevector(name="BoneThreshold", default_values=200.0)
    @_doc("Bone iso-value in the CT's own units (HU on a calibrated CT).")
    @smhint.xml('<PropertyWidgetDecorator type="GenericDecorator" mode="visibility" '
                'property="AutomaticThreshold" value="0"/>')
    def SetThreshold(self, v):  # noqa: N802
        super().SetThreshold(v)

    @smproperty.intvector(name="TargetTriangles", default_values=60000)
    @_doc("Triangles after decimation; 0: no decimation.")
    @smdomain.intrange(min=0, max=1000000)
    def SetTargetTriangles(self, n):  # noqa: N802
        super().SetTargetTriangles(n)

    def RequestData(self, request, in_info, out_info):  # noqa: N802
        return _shown(self, super().RequestData(request, in_info, out_info))


@smproxy.filter(name="FaceFEMSegmentation", label="FaceFEM segmentation")
@smhint.xml(_MENU)
@smproperty.input(name="Input", port_index=0)
@smdomain.datatype(dataTypes=["vtkImageData"], composite_data_supported=False)
class FaceFEMSegmentation(SegmentationFilter):
    @smproperty.xml(_strings("Method", ("auto", "hu", "otsu"), "auto"))
    def SetMethod(self, method):  # noqa: N802
        super().SetMethod(method)

    @smproperty.doublevector(name="Thresholds", default_values=[-400.0, -30.0, 200.0])
    @_doc("Upper bounds of air, fat and soft tissue in HU (uncalibrated CT: through "
          "the histogram calibration; otsu: not used).")
    def SetThresholds(self, air_max, fat_max, soft_max):  # noqa: N802
        super().SetThresholds(air_max, fat_max, soft_max)

    def RequestData(self, request, in_info, out_info):  # noqa: N802
        return _shown(self, super().RequestData(request, in_info, out_info))


@smproxy.filter(name="FaceFEMEdges", label="FaceFEM edges")
@smhint.xml(_MENU)
@smproperty.input(name="Input", port_index=0)
@smdomain.datatype(dataTypes=["vtkImageData"], composite_data_supported=False)
class FaceFEMEdges(EdgeFilter):
    @smproperty.doublevector(name="Sigma", default_values=1.0)
    @_doc("Gaussian smoothing before Canny, in pixels.")
    @smdomain.doublerange(min=0.0, max=10.0)
    def SetSigma(self, v):  # noqa: N802
        super().SetSigma(v)

    @smproperty.doublevector(name="LowThreshold", default_values=0.3)
    @_doc("Hysteresis low threshold on the gradient of the normalised slice (air 0, soft "
          "tissue 1).")
    def SetLowThreshold(self, v):  # noqa: N802
        super().SetLowThreshold(v)

    @smproperty.doublevector(name="HighThreshold", default_values=0.6)
    @_doc("Hysteresis high threshold (same scale as LowThreshold).")
    def SetHighThreshold(self, v):  # noqa: N802
        super().SetHighThreshold(v)

    def RequestData(self, request, in_info, out_info):  # noqa: N802
        return _shown(self, super().RequestData(request, in_info, out_info))


@smproxy.source(name="FaceFEMSurgery", label="FaceFEM surgery")
@smhint.xml(_MENU)
@smproperty.xml('<OutputPort name="PostOpFace" index="0"/>')
@smproperty.xml('<OutputPort name="PostOpSkull" index="1"/>')
class FaceFEMSurgery(ModelSurgerySource):
    def __init__(self):
        super().__init__()
        self._preset, self._plan_path = self.GetPlanFile(), ""

    @smproperty.stringvector(name="ModelFolder", default_values="")
    @_doc("A model folder of facefem run (face.vtp, skull.vtp, springs.vtp).")
    @smdomain.filelist()
    @smhint.xml("<UseDirectoryName/>")
    def SetModelFolder(self, path):  # noqa: N802
        super().SetModelFolder(path or None)

    @smproperty.xml(_strings("Preset", PLAN_PRESETS, "mandibular_advancement_5mm"))
    def SetPreset(self, name):  # noqa: N802
        self._preset = name
        super().SetPlanFile(self._plan_path or self._preset)

    @smproperty.stringvector(name="PlanFile", default_values="")
    @_doc("A surgery plan (TOML/JSON); when set it is used instead of Preset.")
    @smdomain.filelist()
    @smhint.filechooser(extensions="toml json", file_description="FaceFEM surgery plan")
    def SetPlanFileName(self, path):  # noqa: N802 - a plan file, when set, wins over Preset
        self._plan_path = path or ""
        super().SetPlanFile(self._plan_path or self._preset)

    @smproperty.intvector(name="UseBoundary", default_values=1)
    @_doc("Clamp the face mesh boundary (the tissue stage's boundary array).")
    @smdomain.xml('<BooleanDomain name="bool"/>')
    def SetUseBoundary(self, flag):  # noqa: N802
        super().SetUseBoundary(flag)

    def RequestData(self, request, in_info, out_info):  # noqa: N802
        return _shown(self, super().RequestData(request, in_info, out_info))


@smproxy.source(name="FaceFEMExpression", label="FaceFEM expression")
@smhint.xml(_MENU)
class FaceFEMExpression(ExpressionSource):
    @smproperty.stringvector(name="LibraryFile")
    @smdomain.filelist()
    @smhint.filechooser(extensions="fau", file_description="FaceFEM AU library")
    def SetLibraryFile(self, path):  # noqa: N802
        super().SetLibraryFile(path or None)

    @smproperty.stringvector(name="ActionUnits", default_values="12=1")
    def SetActionUnits(self, text):  # noqa: N802
        super().SetActionUnits(text)

    @smproperty.stringvector(name="Emotions", default_values="")
    def SetEmotions(self, text):  # noqa: N802
        super().SetEmotions(text)

    def RequestData(self, request, in_info, out_info):  # noqa: N802
        return _shown(self, super().RequestData(request, in_info, out_info))


@smproxy.reader(name="FaceFEMModelReader", label="FaceFEM model reader", extensions="facefem",
                file_description="FaceFEM model (model.facefem)")
class FaceFEMModelReader(ModelReader):
    @smproperty.stringvector(name="FileName")
    @smdomain.filelist()
    @smhint.filechooser(extensions="facefem", file_description="FaceFEM model")
    def SetFileName(self, name):  # noqa: N802 - VTK API
        super().SetFileName(name)

    def RequestData(self, request, in_info, out_info):  # noqa: N802
        return _shown(self, super().RequestData(request, in_info, out_info))


#: Face regions of the expression editor's slider groups (FACS codes; the rest: "Other").
REGIONS = (("Brows", ("1", "2", "4")),
           ("Eyes", ("5", "7", "41", "42", "43", "44", "45", "46")),
           ("Nose", ("9", "38", "39")),
           ("Cheeks", ("6", "11", "13", "14")),
           ("Mouth", ("8", "10", "12", "15", "16", "17", "18", "20", "22", "23", "24", "25",
                      "28")),
           ("Jaw", ("26", "27")))


def _slider_keys():
    """(group, weight key, property name, tooltip) of every slider, in panel order."""
    table = load_facs()
    region = {c: g for g, codes in REGIONS for c in codes}
    rows = []
    for group in [g for g, _ in REGIONS] + ["Other"]:
        for code, au in table.aus.items():
            if region.get(code, "Other") != group:
                continue
            if not au.muscles:  # the jaw alone (AU 26): one hinge, no sides
                rows.append((group, code, f"AU{code}",
                             f"AU {code} {au.name}, 0-1 (1: the FACS apex)"))
                continue
            for side, word in (("L", "left"), ("R", "right")):
                rows.append((group, f"{code}{side}", f"AU{code}{side}",
                             f"AU {code} {au.name} ({word} side), 0-1 (1: the FACS apex)"))
    for e in EMOTIONS:
        rows.append(("Emotions", e, e.capitalize(), f"The {e} emotion (EMFACS prototype), 0-1"))
    return rows


def _expression_editor():
    """The expression editor's proxy class, one slider method per AU and side and emotion
    (ParaView writes the properties of a Python proxy in the order of their method names)."""
    attrs = {}
    rows = _slider_keys()
    for i, (_, key, prop, tip) in enumerate(rows):
        name = f"SetW{i:03d}{prop}"
        setter = _renamed(_weight_setter(key), name)
        setter = smdomain.doublerange(min=0.0, max=1.0)(setter)
        setter = _doc(tip)(setter)
        setter = smproperty.doublevector(name=prop, default_values=0.0)(setter)
        attrs[name] = setter

    def SetExpressionFile(self, path):  # noqa: N802
        ExpressionFilter.SetExpressionFile(self, path or None)

    SetExpressionFile = smhint.filechooser(extensions="json toml",  # noqa: N806
                                           file_description="FaceFEM expression")(
        SetExpressionFile)
    SetExpressionFile = smdomain.filelist()(SetExpressionFile)  # noqa: N806
    SetExpressionFile = _doc("A saved expression (JSON/TOML) the sliders add to.")(  # noqa: N806
        SetExpressionFile)
    attrs["SetA_ExpressionFile"] = smproperty.stringvector(
        name="ExpressionFile", command="SetA_ExpressionFile", default_values="")(
        _renamed(SetExpressionFile, "SetA_ExpressionFile"))

    attrs.update(_save_button("B", "SaveExpression", "SaveExpression",
                              "the weights (.json or .toml)", "the expression file"))
    groups = []
    for group in [g for g, _ in REGIONS] + ["Other", "Emotions"]:
        props = [prop for g, _, prop, _ in rows if g == group]
        if props:
            groups.append(f'<PropertyGroup label="{group}">'
                          + "".join(f'<Property name="{p}"/>' for p in props)
                          + "</PropertyGroup>")
    attrs["zzGroups"] = smproperty.xml("".join(groups))(_renamed(lambda self: None, "zzGroups"))

    attrs["RequestData"] = _request_with_warnings(ExpressionFilter)
    cls = type("FaceFEMExpressionEditor", (ExpressionFilter,), attrs)
    cls = smdomain.datatype(dataTypes=["vtkMultiBlockDataSet", "vtkPolyData"],
                            composite_data_supported=True)(cls)
    cls = smproperty.input(name="Input", port_index=0)(cls)
    cls = smhint.xml(_MENU)(cls)
    return smproxy.filter(name="FaceFEMExpressionEditor", label="FaceFEM expression editor")(cls)


def _save_button(letter, label, method, what, target):
    """A *SaveAs* path property and a *label* button that calls ``self.method(path)``;
    a FaceFEM error goes to the output window (a button has no caller to raise to)."""
    def set_save_as(self, path):
        self._save_as = path or ""

    def save_now(self):
        from pipeline.errors import FaceFEMError

        try:
            if not getattr(self, "_save_as", ""):
                raise FaceFEMError(f"set SaveAs to {target} to write")
            getattr(self, method)(self._save_as)
        except FaceFEMError as exc:
            from vtkmodules.vtkCommonCore import vtkOutputWindow

            vtkOutputWindow.GetInstance().DisplayErrorText(f"FaceFEM: {exc}\n")

    command = f"Set{letter}_SaveAs"
    return {
        command: smproperty.stringvector(name="SaveAs", command=command, default_values="")(
            _doc(f"Where {label} writes {what}.")(_renamed(set_save_as, command))),
        f"{label}Now": save_now,
        f"Set{letter}z_Save": smproperty.xml(
            f'<Property name="{label}" command="{label}Now" panel_widget="command_button">'
            f"<Documentation>Write {what} to SaveAs.</Documentation></Property>")(
            _renamed(lambda self: None, f"Set{letter}z_Save")),
    }


def _request_with_warnings(base):
    """``RequestData`` of ``base`` with its ``warnings`` shown in the output window."""
    def request_data(self, request, in_info, out_info):
        ok = _shown(self, base.RequestData(self, request, in_info, out_info))
        if ok and self.warnings:
            from vtkmodules.vtkCommonCore import vtkOutputWindow

            for w in self.warnings:
                vtkOutputWindow.GetInstance().DisplayWarningText(w + "\n")
        return ok

    return _renamed(request_data, "RequestData")


def _weight_setter(key):
    def setter(self, value):
        self.SetWeight(key, value)

    return setter


def _renamed(func, name):
    func.__name__ = name
    return func


FaceFEMExpressionEditor = _expression_editor()


def _file_property(name, command, tip, extensions, description):
    """A file-name string property (a file chooser) calling ``command``."""
    def setter(self, path):
        getattr(ModelBuilder, command.replace("SetP_", "Set"))(self, path or None)

    setter = _renamed(setter, command)
    setter = smhint.filechooser(extensions=extensions, file_description=description)(setter)
    setter = smdomain.filelist()(setter)
    setter = _doc(tip)(setter)
    return smproperty.stringvector(name=name, command=command, default_values="")(setter)


@smproxy.filter(name="FaceFEMModel", label="FaceFEM model")
@smhint.xml(_MENU)
@smproperty.input(name="Input", port_index=0)
@smdomain.datatype(dataTypes=["vtkImageData"], composite_data_supported=False)
class FaceFEMModel(ModelBuilder):
    build = staticmethod(pipeline.build_model)

    @smproperty.stringvector(name="OutputFolder", default_values="")
    @_doc("The model folder to write (as facefem run -o); it opens with the model reader.")
    @smdomain.filelist()
    @smhint.xml("<UseDirectoryName/>")
    def SetOutputFolder(self, path):  # noqa: N802
        super().SetOutputFolder(path or None)

    SetP_LandmarkFile = _file_property(  # noqa: N815
        "LandmarkFile", "SetP_LandmarkFile", "Landmarks replacing or adding to the detected "
        "ones (JSON, CSV, Slicer .mrk.json; LPS mm).", "json csv", "Landmarks")
    SetP_LabelsFile = _file_property(  # noqa: N815
        "LabelsFile", "SetP_LabelsFile", "A label volume whose label 5 marks the mandible.",
        "nrrd nhdr nii mha mhd vti", "Label volume")
    SetP_MandibleCutFile = _file_property(  # noqa: N815
        "MandibleCutFile", "SetP_MandibleCutFile", "Or a hand-placed region of the mandible "
        "(a [[cut]] table, JSON/TOML).", "json toml", "Mandible cut")
    SetP_CondylarAxisFile = _file_property(  # noqa: N815
        "CondylarAxisFile", "SetP_CondylarAxisFile", "The condyle centres {left, right} "
        "(JSON, or a truth.json with condylar_axis).", "json", "Condylar axis")

    @smproperty.intvector(name="Vertices", default_values=20000)
    @_doc("Vertex count of the face FEM mesh.")
    @smdomain.intrange(min=500, max=200000)
    def SetVertices(self, n):  # noqa: N802
        super().SetVertices(n)

    def RequestData(self, request, in_info, out_info):  # noqa: N802
        return _shown(self, super().RequestData(request, in_info, out_info))


#: The live surgery's slider groups: segment -> (label, components).
LIVE_SEGMENTS = (("maxilla", "Maxilla", MOVE_COMPONENTS[:6]),
                 ("mandible_body", "MandibleBody", MOVE_COMPONENTS[:6]),
                 ("chin", "Chin", MOVE_COMPONENTS[:6]),
                 ("mandible", "Mandible", MOVE_COMPONENTS))
_COMPONENT_DOC = {"tx": "translation along x (mm, LPS: to the left)",
                  "ty": "translation along y (mm, LPS: backwards; advancement is negative)",
                  "tz": "translation along z (mm, up)",
                  "rx": "rotation about x through the segment's pivot (degrees)",
                  "ry": "rotation about y through the pivot (degrees)",
                  "rz": "rotation about z through the pivot (degrees)",
                  "hinge": "opening about the condylar axis (degrees; positive opens)"}


def _move_setter(segment, component):
    def setter(self, value):
        self.SetMove(segment, component, value)

    return setter


def _live_surgery():
    attrs = {}
    groups = []
    i = 0
    for seg, label, comps in LIVE_SEGMENTS:
        names = []
        for comp in comps:
            prop = f"{label}{'JawOpening' if comp == 'hinge' else comp.capitalize()}"
            name = f"SetM{i:03d}{prop}"
            i += 1
            lo, hi = (0.0, 30.0) if comp == "hinge" else (-15.0, 15.0)
            setter = _renamed(_move_setter(seg, comp), name)
            setter = smdomain.doublerange(min=lo, max=hi)(setter)
            setter = _doc(f"{label}: {_COMPONENT_DOC[comp]}")(setter)
            attrs[name] = smproperty.doublevector(name=prop, default_values=0.0)(setter)
            names.append(prop)
        groups.append(f'<PropertyGroup label="{label}">'
                      + "".join(f'<Property name="{p}"/>' for p in names) + "</PropertyGroup>")

    def SetOsteotomies(self, name):  # noqa: N802
        LiveSurgeryFilter.SetOsteotomies(self, name)

    attrs["SetA_Osteotomies"] = smproperty.xml(
        _strings("Osteotomies", tuple(OSTEOTOMY_CHOICES), "none").replace(
            'command="SetOsteotomies"', 'command="SetA_Osteotomies"'))(
        _renamed(SetOsteotomies, "SetA_Osteotomies"))

    def SetPlanFile(self, path):  # noqa: N802
        LiveSurgeryFilter.SetPlanFile(self, path or None)

    fn = _renamed(SetPlanFile, "SetB_PlanFile")
    fn = smhint.filechooser(extensions="toml json", file_description="FaceFEM surgery plan")(fn)
    fn = smdomain.filelist()(fn)
    fn = _doc("A plan whose cuts make the segments (its moves are not applied); when set "
              "it is used instead of Osteotomies.")(fn)
    attrs["SetB_PlanFile"] = smproperty.stringvector(name="PlanFile", command="SetB_PlanFile",
                                                     default_values="")(fn)

    def SetExact(self, flag):  # noqa: N802
        LiveSurgeryFilter.SetExact(self, flag)

    fn = _doc("Show the full surgery solve of the same moves (as facefem surgery) instead "
              "of the preview; seconds, not real time.")(_renamed(SetExact, "SetC_Exact"))
    fn = smdomain.xml('<BooleanDomain name="bool"/>')(fn)
    attrs["SetC_Exact"] = smproperty.intvector(name="Exact", command="SetC_Exact",
                                               default_values=0)(fn)

    attrs.update(_save_button("D", "SavePlan", "SavePlan",
                              "the moves, with the cuts (.toml or .json)", "the plan file"))
    attrs["zzGroups"] = smproperty.xml("".join(groups))(_renamed(lambda self: None, "zzGroups"))

    attrs["RequestData"] = _request_with_warnings(LiveSurgeryFilter)
    cls = type("FaceFEMLiveSurgery", (LiveSurgeryFilter,), attrs)
    cls = smdomain.datatype(dataTypes=["vtkMultiBlockDataSet"], composite_data_supported=True)(cls)
    cls = smproperty.input(name="Input", port_index=0)(cls)
    cls = smproperty.xml('<OutputPort name="PostOpSkull" index="1"/>')(cls)
    cls = smproperty.xml('<OutputPort name="PostOpFace" index="0"/>')(cls)
    cls = smhint.xml(_MENU)(cls)
    return smproxy.filter(name="FaceFEMLiveSurgery", label="FaceFEM live surgery")(cls)


FaceFEMLiveSurgery = _live_surgery()


@smproxy.filter(name="FaceFEMPostOpModel", label="FaceFEM post-operative model")
@smhint.xml(_MENU)
@smproperty.input(name="Input", port_index=0)
@smdomain.datatype(dataTypes=["vtkPolyData"], composite_data_supported=False)
class FaceFEMPostOpModel(PostOpModelFilter):
    @smproperty.stringvector(name="OutputFolder", default_values="")
    @_doc("Where facefem surgery writes the exact solve, the plan and the post-operative "
          "model folder (model/) with its AU library.")
    @smdomain.filelist()
    @smhint.xml("<UseDirectoryName/>")
    def SetOutputFolder(self, path):  # noqa: N802
        super().SetOutputFolder(path or None)

    def RequestData(self, request, in_info, out_info):  # noqa: N802
        return _shown(self, super().RequestData(request, in_info, out_info))
