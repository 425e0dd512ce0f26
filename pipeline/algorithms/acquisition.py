"""VTK adapters of the acquisition stages (usable as ParaView filters).

Each filter converts its VTK input to a :class:`pipeline.io.Volume`, calls
the core stage of :mod:`pipeline.acquisition` and converts the result back.
Heavy imports happen inside ``request_data``.

- :class:`EdgeFilter`: vtkImageData -> vtkImageData (uint8 Canny edges)
- :class:`CryoRegistrationFilter`: (CT image, cryo image) -> cryo resampled on the CT grid
- :class:`RangeScanFilter`: vtkImageData -> vtkPolyData (face with u, v, landmarks)
- :class:`SkullFilter`: vtkImageData -> vtkPolyData (skull, point array segment)
- :class:`SegmentationFilter`: vtkImageData -> vtkImageData (tissue labels)
"""

from __future__ import annotations

import json
from typing import Any

from ._vtk import FaceFEMAlgorithm

__all__ = ["EdgeFilter", "CryoRegistrationFilter", "RangeScanFilter", "SkullFilter",
           "SegmentationFilter", "volume_from_image", "polydata_from_mesh"]


def volume_from_image(image: Any, *, source: str = "input"):
    """A :class:`pipeline.io.Volume` from a ``vtkImageData`` (active scalars)."""
    from ..io import Volume, field_json, volume_arrays

    arr, spacing, origin, direction = volume_arrays(image, source=source)
    meta = field_json(image, "facefem_metadata") or {}
    units = meta.get("units", "RGB" if arr.ndim == 4 else "raw")
    modality = meta.get("modality", "RGB" if arr.ndim == 4 else "unknown")
    if modality not in ("CT", "MR", "RGB", "labels", "unknown"):
        modality = "unknown"
    return Volume(arr, spacing=spacing, origin=origin, direction=direction, modality=modality,
                  units=units)


def _image(volume: Any, name: str):
    from ..io import image_from_volume, set_field_json

    img = image_from_volume(volume, name=name)
    set_field_json(img, "facefem_metadata", {"modality": volume.modality, "units": volume.units})
    return img


def polydata_from_mesh(mesh: Any):
    """``vtkPolyData`` of a :class:`pipeline.model.Surface` (field data as JSON)."""
    from ..io import polydata_from_arrays

    return polydata_from_arrays(mesh.points, triangles=mesh.triangles,
                                point_data=mesh.point_data, field_data=mesh.field_data)


class _ImageToX(FaceFEMAlgorithm):
    def __init__(self, n_in: int = 1, output: str = "vtkPolyData") -> None:
        super().__init__(nInputPorts=n_in, inputType="vtkImageData", nOutputPorts=1,
                         outputType=output)

    def _input_volume(self, in_info: Any, port: int = 0):
        from vtkmodules.vtkCommonDataModel import vtkImageData

        from ..errors import InputError

        img = vtkImageData.GetData(in_info[port], 0)
        if img is None:
            raise InputError(f"{self.GetClassName()}: input {port} is not an image")
        return volume_from_image(img, source=f"{type(self).__name__} input {port}")


class EdgeFilter(_ImageToX):
    """Canny edges of every axial slice (``Sigma``, ``LowThreshold``, ``HighThreshold``)."""

    def __init__(self) -> None:
        super().__init__(output="vtkImageData")
        self._sigma, self._low, self._high = 1.0, 0.3, 0.6

    def SetSigma(self, v: float) -> None:  # noqa: N802 - VTK API
        self._set("_sigma", float(v))

    def SetLowThreshold(self, v: float) -> None:  # noqa: N802
        self._set("_low", float(v))

    def SetHighThreshold(self, v: float) -> None:  # noqa: N802
        self._set("_high", float(v))

    def request_data(self, request: Any, in_info: Any, out_info: Any) -> None:
        from vtkmodules.vtkCommonDataModel import vtkImageData

        from ..acquisition import EdgeParameters, detect_edges

        e = detect_edges(self._input_volume(in_info),
                         EdgeParameters(sigma=self._sigma, low=self._low, high=self._high))
        vtkImageData.GetData(out_info).ShallowCopy(_image(e, "edges"))


class CryoRegistrationFilter(_ImageToX):
    """Port 0: CT, port 1: cryosection; ``FiducialFileName``: JSON {"ct": [...], "cryo": [...]}.

    Output: the cryosection on the CT grid; field data ``facefem_registration``
    (JSON: matrix, residuals in mm).
    """

    def __init__(self) -> None:
        super().__init__(n_in=2, output="vtkImageData")
        self._fiducials: str | None = None
        self._kind = "similarity"
        self.registration = None

    def SetFiducialFileName(self, name: str | None) -> None:  # noqa: N802
        self._set("_fiducials", name)

    def SetKind(self, kind: str) -> None:  # noqa: N802
        self._set("_kind", str(kind))

    def request_data(self, request: Any, in_info: Any, out_info: Any) -> None:
        from vtkmodules.vtkCommonDataModel import vtkImageData

        from ..acquisition import read_point_pairs, register_cryo, to_lps_grid
        from ..errors import InputError
        from ..io import set_field_json

        if not self._fiducials:
            raise InputError("CryoRegistrationFilter: no fiducial file set")
        f, m, names = read_point_pairs(pairs=self._fiducials)
        ct = to_lps_grid(self._input_volume(in_info, 0))
        reg, res, _ = register_cryo(ct, self._input_volume(in_info, 1), f, m, kind=self._kind,
                                    names=names)
        self.registration = reg
        img = _image(res, "cryo")
        set_field_json(img, "facefem_registration", reg.to_json())
        vtkImageData.GetData(out_info).ShallowCopy(img)


class RangeScanFilter(_ImageToX):
    """Cylindrical range scan of the skin (``NumberOfRays``, ``TargetVertices``: 0 = full
    resolution, ``LandmarkFileName`` optional). Colour input: the blue channel is used."""

    def __init__(self) -> None:
        super().__init__(output="vtkPolyData")
        self._rays = 720
        self._target = 20000
        self._landmarks: str | None = None
        self.scan = None

    def SetNumberOfRays(self, n: int) -> None:  # noqa: N802
        self._set("_rays", int(n))

    def SetTargetVertices(self, n: int) -> None:  # noqa: N802
        self._set("_target", int(n))

    def SetLandmarkFileName(self, name: str | None) -> None:  # noqa: N802
        self._set("_landmarks", name)

    def request_data(self, request: Any, in_info: Any, out_info: Any) -> None:
        from vtkmodules.vtkCommonDataModel import vtkPolyData

        from ..acquisition import (
            RangeScanParameters,
            face_surface,
            range_scan,
            read_points,
            reduce_face,
        )

        vol = self._input_volume(in_info)
        scan = range_scan(vol, params=RangeScanParameters(n_theta=self._rays))
        lms = read_points(self._landmarks) if self._landmarks else None
        # a scalar volume is the CT whose air behind closed lips gives their corners
        mesh = face_surface(scan, landmarks=lms, warn=scan.warnings,
                            ct=vol if vol.n_channels == 1 else None)
        if self._target > 0:
            mesh, _ = reduce_face(scan, mesh, self._target)
        mesh.field_data["range_scan"] = scan.summary()
        mesh.field_data["warnings"] = list(scan.warnings)
        self.scan = scan
        vtkPolyData.GetData(out_info).ShallowCopy(polydata_from_mesh(mesh))


class SkullFilter(_ImageToX):
    """Bone isosurface (``Threshold`` in the CT's units, ``TargetTriangles``: 0 = none).

    ``AutomaticThreshold`` on: the bone threshold of :func:`segment_tissues`
    (200 HU on a calibrated CT, the peak-calibrated or multi-Otsu bone
    threshold otherwise), as ``facefem skull`` without ``--threshold``;
    ``Threshold`` is then not used.
    """

    def __init__(self) -> None:
        super().__init__(output="vtkPolyData")
        self._threshold = 200.0
        self._automatic = False
        self._triangles = 60000
        self.threshold_used: float | None = None  # of the last update

    def SetThreshold(self, v: float) -> None:  # noqa: N802
        self._set("_threshold", float(v))

    def SetAutomaticThreshold(self, flag: bool) -> None:  # noqa: N802
        self._set("_automatic", bool(flag))

    def SetTargetTriangles(self, n: int) -> None:  # noqa: N802
        self._set("_triangles", int(n))

    def request_data(self, request: Any, in_info: Any, out_info: Any) -> None:
        from vtkmodules.vtkCommonDataModel import vtkPolyData

        from ..acquisition import SegmentationParameters, segment_tissues, skull_surface

        warn: list[str] = []
        ct = self._input_volume(in_info)
        thr = self._threshold
        if self._automatic:
            # as skull_command: no majority filter, only the class thresholds are used
            thr = segment_tissues(ct, SegmentationParameters(majority_size=1)).thresholds[2]
        mesh = skull_surface(ct, threshold=thr, target_triangles=self._triangles or None,
                             warn=warn)
        mesh.field_data["warnings"] = warn
        mesh.field_data["bone_threshold"] = float(thr)
        self.threshold_used = float(thr)
        vtkPolyData.GetData(out_info).ShallowCopy(polydata_from_mesh(mesh))


class SegmentationFilter(_ImageToX):
    """Tissue labels (``AirMax``, ``FatMax``, ``SoftMax`` in HU; ``Method`` auto/hu/otsu)."""

    def __init__(self) -> None:
        super().__init__(output="vtkImageData")
        self._t = (-400.0, -30.0, 200.0)
        self._method = "auto"

    def SetThresholds(self, air_max: float, fat_max: float, soft_max: float) -> None:  # noqa: N802
        self._set("_t", (float(air_max), float(fat_max), float(soft_max)))

    def SetMethod(self, method: str) -> None:  # noqa: N802
        self._set("_method", str(method))

    def request_data(self, request: Any, in_info: Any, out_info: Any) -> None:
        from vtkmodules.vtkCommonDataModel import vtkImageData

        from ..acquisition import SegmentationParameters, segment_tissues
        from ..io import set_field_json

        a, f, s = self._t
        seg = segment_tissues(self._input_volume(in_info), SegmentationParameters(
            air_max=a, fat_max=f, soft_max=s, method=self._method))
        img = _image(seg.labels, "labels")
        set_field_json(img, "facefem_segmentation", json.loads(json.dumps(seg.to_json())))
        vtkImageData.GetData(out_info).ShallowCopy(img)
