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
- **FaceFEM expression** (source): a face composed from a model's AU
  library (``au_library.fau``): set *ActionUnits* (``12=0.8, 4=0.3``) and
  *Emotions* (``happiness=0.5``); the output carries the ``displacement``
  point array (mm). Changing a weight re-composes in milliseconds.

The classes are thin subclasses of :mod:`pipeline.algorithms` adapters; the
FaceFEM checkout this file lives in is put on ``sys.path``. An adapter's
error is shown in ParaView's output window (``FaceFEM: <message>``) and the
filter's output stays empty. ParaView 5.11's Python plugin loader calls
``inspect.getargspec``, which Python 3.11 no longer has: start ParaView with
``PYTHONPATH=plugins/pv511_shim``.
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

from pipeline.algorithms.acquisition import (  # noqa: E402
    EdgeFilter,
    RangeScanFilter,
    SegmentationFilter,
    SkullFilter,
)
from pipeline.algorithms.muscles import ExpressionSource  # noqa: E402
from pipeline.algorithms.readers import VolumeReader  # noqa: E402
from pipeline.algorithms.surgery import ModelSurgerySource  # noqa: E402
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
