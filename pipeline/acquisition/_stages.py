"""The acquisition stages as whole steps: volume(s) in, dataclass results out.

Each function here is one arrow of DESIGN.md's pipeline and is what the
VTK adapters (:mod:`pipeline.algorithms.acquisition`) and the command line
(:mod:`pipeline.acquisition._run`) call.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
from scipy import ndimage

from ..errors import GeometryError, InputError
from ..io import Volume
from ._edges import EdgeParameters, canny_edges, normalised_intensity
from ._face import FaceGrid, face_grid, grid_mesh
from ._landmarks import LANDMARK_NAMES, detect_landmarks
from ._mesh import SurfaceMesh, check_uv_triangulation
from ._mouth import split_mouth
from ._mutual_information import refine_mutual_information
from ._orient import to_lps_grid
from ._rangescan import (
    RangeImage,
    cast_rays,
    find_axis,
    find_face_direction,
    head_mask,
    repair_range,
)
from ._reduction import adaptive_reduction, regular_reduction
from ._registration import RegistrationResult, register_points, resample_onto

__all__ = [
    "RangeScanParameters",
    "RangeScanResult",
    "register_cryo",
    "detect_edges",
    "range_scan",
    "face_surface",
    "reduce_face",
    "FACE_WARN_DEG",
]

#: A face direction further than this from -y gets a recorded warning.
FACE_WARN_DEG = 30.0


@dataclasses.dataclass(frozen=True)
class RangeScanParameters:
    """Settings of the cylindrical range scan.

    Attributes
    ----------
    n_theta : int
        Rays per slice over 360 degrees.
    level : float
        Normalised air/tissue half level (0.5).
    smoothing_px : float
        Gaussian smoothing (pixels, in-slice) of the intensities the
        crossings are located on.
    opening_mm : float
        Opening radius of the head mask (drops tubes, wires, markers).
    outlier_mm, window_mm : float
        Spike repair, see :func:`repair_range`.
    half_width_deg : float
        Half opening of the face sector.
    z_range : (2,) float or None
        Slice range of the face sector in mm (None: automatic).
    axis : (2,) float or None
        Cylinder axis (x, y) in mm (None: automatic).
    max_hole_fraction : float
        More unrepaired-then-filled rays than this in the sector is an error.
    """

    n_theta: int = 720
    level: float = 0.5
    smoothing_px: float = 1.0
    opening_mm: float = 3.0
    outlier_mm: float = 6.0
    window_mm: float = 10.0
    half_width_deg: float = 90.0
    z_range: tuple[float, float] | None = None
    axis: tuple[float, float] | None = None
    max_hole_fraction: float = 0.2


@dataclasses.dataclass
class RangeScanResult:
    """Raw and repaired range images, the face sector and what was found.

    Attributes
    ----------
    raw : RangeImage
        As cast (NaN where no skin was found).
    repaired : RangeImage
    grid : FaceGrid
        The face sector.
    face_info : dict
        Face-direction candidates and the detected direction.
    warnings : list of str
    """

    raw: RangeImage
    repaired: RangeImage
    grid: FaceGrid
    face_info: dict[str, Any]
    warnings: list[str]

    def summary(self) -> dict[str, Any]:
        st = self.grid.status
        return {
            "n_theta": int(len(self.raw.theta)),
            "axis_xy_mm": self.raw.axis.tolist(),
            "face_direction_deg": float(np.degrees(self.grid.theta_face)),
            "sector_shape_slices_rays": list(self.grid.shape),
            "sector_z_mm": [float(self.grid.z[0]), float(self.grid.z[-1])],
            "mean_radius_mm": self.grid.mean_radius,
            "sector_status_counts": {RangeImage.STATUS_NAMES[int(s)]: int((st == s).sum())
                                     for s in np.unique(st)},
            "sector_unrepaired_holes": int(np.count_nonzero(~np.isfinite(self.grid.range_mm))),
            "face_candidates": self.face_info,
        }


def register_cryo(
    ct: Volume,
    cryo: Volume,
    fixed: np.ndarray,
    moving: np.ndarray,
    *,
    kind: str = "similarity",
    names: list[str] | None = None,
    channels: list[int] | None = None,
    refine: str | None = None,
    refine_options: dict[str, Any] | None = None,
) -> tuple[RegistrationResult, Volume, np.ndarray]:
    """Fit cryo -> CT from fiducials and resample the cryosection onto the CT grid.

    Parameters
    ----------
    ct : Volume
        Fixed volume; defines the output grid.
    cryo : Volume
        Moving (colour) volume.
    fixed, moving : (N, 3) float ndarray
        Fiducials in the CT and cryosection frames (mm).
    channels : list of int, optional
        Resample only these channels (``[2]``: the blue channel the range scan uses).
    refine : {None, "mi"}
        ``"mi"``: refine the fiducial fit by mutual information
        (:func:`refine_mutual_information`; needs ``itk-registration``). The
        refinement is of the same ``kind`` as the fit unless
        ``refine_options`` says otherwise; a rejected refinement keeps the
        fiducial fit and adds a warning.
    refine_options : dict, optional
        Keyword arguments of :func:`refine_mutual_information` (``kind``,
        ``channel``, ``shrink_factors``, ``sampling``, ``iterations``, ...).

    Returns
    -------
    registration : RegistrationResult
        A :class:`MIRefinement` when ``refine`` is given.
    cryo_on_ct : Volume
        The cryosection on the CT grid (clipped to it; outside the
        cryosection: its background colour).
    inside : (Z, Y, X) bool ndarray
        CT voxels covered by the cryosection.
    """
    if refine not in (None, "mi"):
        raise InputError(f"refine must be None or 'mi'; got {refine!r}")
    opts = dict(refine_options or {})
    if refine is None and opts:
        raise InputError("refine_options given without refine='mi'")
    for key in ("fixed_points", "moving_points"):
        if key in opts:
            raise InputError(f"refine_options must not contain {key!r}: the fiducials are used")
    reg = register_points(fixed, moving, kind=kind, names=names)
    if refine == "mi":
        opts.setdefault("kind", reg.kind)
        reg = refine_mutual_information(ct, cryo, reg, fixed_points=fixed, moving_points=moving,
                                        **opts)
    resampled, inside = resample_onto(cryo, ct, reg.matrix, channels=channels)
    cover = float(inside.mean())
    if cover < 0.5:
        reg.warnings.append(
            f"the registered cryosection covers only {100 * cover:.0f}% of the CT grid"
        )
    return reg, resampled, inside


def detect_edges(
    volume: Volume, params: EdgeParameters | None = None, *, channel: int | str | None = None
) -> Volume:
    """Canny edges of every axial slice as a uint8 (0/1) volume on the input grid.

    The slices are those of the LPS-aligned grid (axial); the result is
    given on that grid (identity direction).
    """
    v = to_lps_grid(volume)
    e = canny_edges(v, params, channel=channel)
    return v.with_array(e.astype(np.uint8), modality="labels", units="label",
                        metadata={"edges": "canny"})


def range_scan(
    volume: Volume,
    *,
    params: RangeScanParameters | None = None,
    edge_params: EdgeParameters | None = None,
    edges: np.ndarray | None = None,
    channel: int | str | None = None,
) -> RangeScanResult:
    """Simulated cylindrical range scan of the skin (seed paper section 4.1).

    Parameters
    ----------
    volume : Volume
        CT, or the cryosection (resampled onto the CT grid or not); for colour
        volumes the blue channel is used unless ``channel`` says otherwise.
    params : RangeScanParameters, optional
    edge_params : EdgeParameters, optional
        Canny settings when ``edges`` is not given.
    edges : (Z, Y, X) bool ndarray, optional
        Precomputed Canny edges on the LPS-aligned grid of ``volume``.

    Returns
    -------
    RangeScanResult

    Raises
    ------
    GeometryError
        No head in the volume, too many rays without skin in the face sector,
        or no face direction found.
    """
    params = params or RangeScanParameters()
    v = to_lps_grid(volume)
    warnings: list[str] = []
    img = normalised_intensity(v, channel=channel)
    if edges is None:
        edges = canny_edges(v, edge_params, channel=channel, image=img)
    edges = np.asarray(edges, bool)
    if edges.shape != img.shape:
        raise InputError(f"edges shape {edges.shape} does not match the volume {img.shape}")
    s = float(params.smoothing_px)
    sm = ndimage.gaussian_filter(img, (0, s, s)) if s > 0 else img
    mask = head_mask(sm, v.spacing, level=params.level, opening_mm=params.opening_mm)
    axis = (np.asarray(params.axis, float) if params.axis is not None
            else find_axis(mask, v.spacing, v.origin))
    touching = int(np.count_nonzero(mask[:, [0, -1], :].any(axis=(1, 2))
                                    | mask[:, :, [0, -1]].any(axis=(1, 2))))
    if touching:
        warnings.append(f"the head touches the in-slice border of the field of view in {touching} "
                        "slices: the surface there is cut")
    raw = cast_rays(sm, edges, mask, spacing=v.spacing, origin=v.origin, axis=axis,
                    n_theta=params.n_theta, level=params.level)
    if not np.isfinite(raw.range_mm).any():
        raise GeometryError("no skin found along any ray: is there a head in this volume?")
    rep = repair_range(raw, outlier_mm=params.outlier_mm, window_mm=params.window_mm)
    theta_face, info = find_face_direction(rep)
    info["face_direction_deg"] = float(np.degrees(theta_face))
    if abs(np.degrees(theta_face)) > FACE_WARN_DEG:
        warnings.append(
            f"the face points {np.degrees(theta_face):+.0f} degrees from -y (anterior in LPS, the "
            "assumed direction): the volume's orientation may be wrong; the face sector was "
            "centred on the detected nose"
        )
    # a nose is sharp: it stands out over the rays 25 mm to either side of it (the end of
    # an egg-shaped head without a face, e.g. cut off by the field of view, does not)
    r = rep.range_mm
    j = int(np.argmin(np.abs(np.angle(np.exp(1j * (rep.theta - theta_face))))))
    dj = max(1, int(round(25.0 / float(np.median(r)) / (2 * np.pi / r.shape[1]))))
    sharp = r[:, j] - 0.5 * (r[:, (j - dj) % r.shape[1]] + r[:, (j + dj) % r.shape[1]])
    sharpness = float(np.sort(sharp)[-max(3, r.shape[0] // 10):].mean())
    info["nose_sharpness_mm"] = sharpness
    if sharpness < 3.0:
        raise GeometryError(
            "no nose found: the most protruding direction of the head outline stands only "
            f"{sharpness:.1f} mm over its surroundings (need >= 3 mm); is the face in the field "
            "of view?"
        )
    grid = face_grid(rep, theta_face, half_width_deg=params.half_width_deg,
                     z_range=params.z_range, max_hole_fraction=params.max_hole_fraction,
                     warn=warnings)
    return RangeScanResult(raw, rep, grid, info, warnings)


def _nearest_vertex(points: np.ndarray, p: np.ndarray) -> int:
    return int(np.argmin(np.sum((points - np.asarray(p, float)) ** 2, axis=1)))


def face_surface(
    scan: RangeScanResult,
    *,
    landmarks: dict[str, Any] | None = None,
    warn: list | None = None,
) -> SurfaceMesh:
    """Full-resolution face mesh with (u, v) and landmarks.

    Landmarks are detected on the range image; entries of ``landmarks``
    (name -> [x, y, z] mm) replace or add to them ("source": "file").

    Point data: see :func:`grid_mesh`, plus ``landmark_id`` (int32, the index
    in :data:`LANDMARK_NAMES` of the landmark at the nearest vertex, -1
    elsewhere; ids >= len(LANDMARK_NAMES) for extra names, listed in field
    data). Field data ``landmarks``: name -> {"position", "vertex", "id",
    "source", "distance_to_surface_mm"}.
    """
    warn = [] if warn is None else warn
    mesh = grid_mesh(scan.grid)
    found = detect_landmarks(scan.grid, warn=warn)
    source = {k: "auto" for k in found}
    for k, p in (landmarks or {}).items():
        arr = np.asarray(p, float)
        if arr.shape != (3,) or not np.isfinite(arr).all():
            raise InputError(f"landmark {k!r} must be [x, y, z] in mm; got {p!r}")
        found[k] = arr.tolist()
        source[k] = "file"
    if landmarks:
        warn[:] = [w for w in warn if not any(f"landmark {k} not" in w for k in landmarks)]
    names = list(LANDMARK_NAMES) + sorted(k for k in found if k not in LANDMARK_NAMES)
    ids = np.full(mesh.n_points, -1, np.int32)
    info = {}
    for k, p in found.items():
        vi = _nearest_vertex(mesh.points, p)
        d = float(np.linalg.norm(mesh.points[vi] - np.asarray(p)))
        if d > 10.0:
            warn.append(f"landmark {k} lies {d:.1f} mm from the face surface")
        ids[vi] = names.index(k)
        info[k] = {"position": [float(c) for c in p], "vertex": vi, "id": names.index(k),
                   "source": source[k], "distance_to_vertex_mm": d}
    mesh.point_data["landmark_id"] = ids
    mesh.field_data["landmarks"] = info
    mesh.field_data["landmark_names"] = names
    return mesh


def reduce_face(
    scan: RangeScanResult, full: SurfaceMesh, target_vertices: int = 20000, *,
    method: str = "adaptive", mouth: bool = True, warn: list | None = None,
) -> tuple[SurfaceMesh, dict[str, Any]]:
    """Reduce the face mesh, split the lips, check that it is a valid (u, v) triangulation.

    Parameters
    ----------
    method : {"adaptive", "regular"}
    mouth : bool
        Split the lips along the lip line (:func:`split_mouth`) when stomion
        and both cheilions are known; else the lips stay joined (a warning).
    warn : list, optional
        Receives the reason when the mouth is not split.

    Returns
    -------
    mesh : SurfaceMesh
        Landmark vertices are kept (adaptive) and ``landmark_id`` carried over;
        point data ``lip_margin`` and field data ``mouth`` when split.
    quality : dict
        :func:`check_uv_triangulation` summary (min angle, angles < 10 deg...).

    Raises
    ------
    GeometryError
        When the result is not a valid (u, v) triangulation.
    """
    if method == "adaptive":
        req = np.nonzero(full.point_data.get("landmark_id", np.full(full.n_points, -1)) >= 0)[0]
        red = adaptive_reduction(scan.grid, full, target_vertices, required=req)
    elif method == "regular":
        red = regular_reduction(scan.grid, full, target_vertices)
    else:
        raise InputError(f"method must be 'adaptive' or 'regular'; got {method!r}")
    if "landmarks" in full.field_data:
        lm = {}
        for k, d in full.field_data["landmarks"].items():
            vi = _nearest_vertex(red.points, full.points[d["vertex"]])
            lm[k] = dict(d, vertex=vi)
        red.field_data["landmarks"] = lm
        ids = np.full(red.n_points, -1, np.int32)
        for d in lm.values():
            ids[d["vertex"]] = d["id"]
        red.point_data["landmark_id"] = ids
    if mouth:
        red = split_mouth(red, scan.grid, warn=warn)
    q = check_uv_triangulation(red)  # the reduction and the lip split
    red.field_data["uv_quality"] = q
    return red, q
