"""The whole acquisition (register -> edges -> range scan -> face -> decimate; skull;
segmentation) and the per-stage entry points of the command line.

Model folder written by :func:`run_acquisition`
-----------------------------------------------
face.vtp          reduced face (adaptive, ``target_vertices``) with u, v, uv, theta,
                  range_mm, repaired, landmark_id; field data landmarks (JSON)
face_full.vtp     the full-resolution range-scan triangulation, same arrays
skull.vtp         skull (and mandible) surface, point array segment (0 skull, 1 mandible)
labels.vti        tissue labels (0 air, 2 fat, 3 soft tissue, 4 bone, 5 mandible)
range.vti         the face-sector range image on the (u, v) plane (mm); arrays
                  range_mm, status
range.png         the same as a picture (near = bright), status overlaid in red
registration.json cryo -> CT transform and per-fiducial residuals (with a cryosection)
acquisition.json  parameters, stage timings, summaries, warnings
face_skull.png    an offscreen rendering of face and skull (when VTK can render)
"""

from __future__ import annotations

import dataclasses
import json
import os
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import InputError, OutputError
from ..io import Volume
from ..model import FILES, Surface
from ._edges import EdgeParameters
from ._fiducials import read_point_pairs, read_points
from ._mandible_proposal import proposed_mandible_cut
from ._orient import to_lps_grid
from ._registration import RegistrationResult
from ._segmentation import SegmentationParameters, SegmentationResult, segment_tissues
from ._skull import _read_cut_file, fit_template_skull, skull_surface
from ._stages import (
    RangeScanParameters,
    RangeScanResult,
    face_surface,
    range_scan,
    reduce_face,
    register_cryo,
)
from ._threads import SecondThread

__all__ = [
    "AcquisitionResult",
    "run_acquisition",
    "acquire",
    "register_command",
    "edges_command",
    "rangescan_command",
    "skull_command",
    "segment_command",
    "write_range_image",
]

Progress = Callable[[float, str], None] | None


@dataclasses.dataclass
class AcquisitionResult:
    """Everything :func:`run_acquisition` made (also written to ``out_dir``)."""

    face: Surface
    face_full: Surface
    skull: Surface
    segmentation: SegmentationResult | None
    scan: RangeScanResult
    registration: RegistrationResult | None
    quality: dict[str, Any]
    timings: dict[str, float]
    warnings: list[str]
    files: dict[str, str]


def _json_dump(obj: Any, path: Path) -> None:
    from ..io import write_text_atomic

    def default(o: Any) -> Any:
        if isinstance(o, np.ndarray):
            return o.tolist()
        if isinstance(o, (np.floating, np.integer)):
            return o.item()
        return str(o)

    write_text_atomic(path, json.dumps(obj, indent=2, sort_keys=True, default=default) + "\n")


def _check_out_dir(out_dir: str | os.PathLike, inputs: list[Any]) -> Path:
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise OutputError(f"output folder {out} exists and is not a folder")
    out_r = out.resolve()
    for p in inputs:
        if p is None:
            continue
        if Path(p).resolve() == out_r:
            raise OutputError(f"output folder {out} is the input {p}: refusing to overwrite it")
    parent = out_r.parent
    while not parent.exists():  # the folder is made by the first write, not before the
        parent = parent.parent  # inputs are read: a refused input leaves nothing behind
    if not parent.is_dir():
        raise OutputError(f"cannot create output folder {out}: {parent} is a file, not a "
                          "folder")
    return out


def _guard_inputs(target: Path, inputs: list[Any]) -> None:
    for p in inputs:
        if p is not None and Path(p).exists() and Path(p).resolve() == target.resolve():
            raise OutputError(f"{target} is an input file: refusing to overwrite it")


def write_range_image(scan: RangeScanResult, out_dir: Path, *, png: bool = True) -> dict[str, str]:
    """Write ``range.vti`` (the face-sector range image on the (u, v) plane) and ``range.png``."""
    from vtkmodules.vtkCommonDataModel import vtkImageData
    from vtkmodules.vtkIOXML import vtkXMLImageDataWriter

    from ..io import atomic_path, set_field_json, to_vtk_array, write_xml

    g = scan.grid
    nz, nt = g.shape
    img = vtkImageData()
    img.SetDimensions(nt, nz, 1)
    du = g.mean_radius * float(np.median(np.diff(g.theta)))
    dz = float(np.median(np.diff(g.z)))
    img.SetSpacing(du, dz, 1.0)
    img.SetOrigin(g.mean_radius * float(g.theta[0]), float(g.z[0]), 0.0)
    img.GetPointData().AddArray(to_vtk_array(g.range_mm.ravel().astype(np.float32), "range_mm"))
    img.GetPointData().AddArray(to_vtk_array(g.status.ravel().astype(np.uint8), "status"))
    img.GetPointData().SetActiveScalars("range_mm")
    set_field_json(img, "facefem_range_scan", scan.summary())
    files = {}
    path = out_dir / FILES["range"]
    write_xml(vtkXMLImageDataWriter(), img, path)
    files["range.vti"] = str(path)
    if png:
        try:
            from PIL import Image
        except ImportError:
            return files
        r = g.range_mm
        lo, hi = np.percentile(r, [1, 99])
        grey = np.clip((r - lo) / max(hi - lo, 1e-9), 0, 1)
        rgb = np.stack([grey, grey, grey], -1)
        rgb[g.status != 0] = rgb[g.status != 0] * 0.5 + np.array([0.5, 0, 0])
        im = Image.fromarray((rgb[::-1] * 255).astype(np.uint8))  # superior at the top
        pth = out_dir / FILES["range_png"]
        with atomic_path(pth) as tmp:
            im.save(tmp, format="PNG")
        files["range.png"] = str(pth)
    return files


#: Face vertices the default 720 rays per turn serve; more ask for more rays.
VERTICES_PER_720_RAYS = 30000


def rays_for(target_vertices: int) -> int:
    """Rays per turn of the range scan for a face of ``target_vertices``: 720 (0.5 degrees)
    up to :data:`VERTICES_PER_720_RAYS` vertices, a multiple of 720 beyond (80,000: 2160).

    The range image has one row per CT slice and the adaptive reduction keeps a subset of
    its samples: at 1 mm slices the face sector's 190 x 361 samples gave 28,690 vertices
    when 80,000 were asked (the error-driven rounds found no more sample worth adding);
    2160 rays gave 80,064.
    """
    return 720 * max(1, -(-int(target_vertices) // VERTICES_PER_720_RAYS))


def run_acquisition(
    volume: Volume,
    *,
    out_dir: str | os.PathLike,
    cryo: Volume | None = None,
    fiducials: tuple[np.ndarray, np.ndarray] | None = None,
    fiducial_names: list[str] | None = None,
    registration_kind: str = "similarity",
    registration_refine: str | None = None,
    landmarks: dict[str, Any] | None = None,
    labels: Volume | None = None,
    mandible_cut: Any = None,
    target_vertices: int = 20000,
    scan_params: RangeScanParameters | None = None,
    edge_params: EdgeParameters | None = None,
    segmentation_params: SegmentationParameters | None = None,
    bone_threshold: float | None = None,
    skull_triangles: int | None = 60000,
    picture: Callable[[Any, Any, Path], Any] | None = None,
    progress: Progress = None,
    inputs: list[Any] | None = None,
    threads: int = 2,
) -> AcquisitionResult:
    """Run every acquisition stage and write the model folder (see the module docstring).

    Parameters
    ----------
    volume : Volume
        The head CT (HU or scanner units).
    out_dir : path-like
        Model folder (created; files inside are replaced atomically).
    cryo : Volume, optional
        Colour cryosection volume; needs ``fiducials``. Its blue channel,
        registered onto the CT grid, gives the face surface (the paper's path);
        without it the CT does.
    fiducials : (fixed (N, 3), moving (N, 3)), optional
        CT-frame and cryo-frame reference points, mm.
    registration_kind : {"similarity", "affine"}
    registration_refine : {None, "mi"}
        Refine the fiducial fit by Mattes mutual information (ITK), see
        :func:`refine_mutual_information`.
    landmarks : dict name -> [x, y, z], optional
        Overrides / additions to the automatic landmarks.
    labels : Volume, optional
        Reference labels (4 skull, 5 mandible) to split the mandible.
    mandible_cut : Cut, mapping or path, optional
        A hand-placed region of the mandible (see :func:`read_mandible_cut`),
        for CTs whose jaw touches the skull; labels take precedence.
    target_vertices : int
        Vertex count of the reduced face mesh.
    bone_threshold : float, optional
        Skull iso-level; default the segmentation's soft/bone boundary.
    picture : callable(face, skull, path), optional
        Draws ``face_skull.png`` (the caller's renderer, e.g.
        :func:`pipeline.pictures.render_face_and_skull`: a stage draws no
        pictures itself); a failure to draw is a warning, not an error.
    progress : callable(fraction, message), optional
    inputs : list of paths, optional
        Input files, which the outputs must never overwrite.
    threads : int
        1: the stages run one after the other. 2 (default): work that does not need
        the other's results overlaps on a second thread (the segmentation with the
        registration and the range scan, the skull with the mesh reduction, and
        within those the parts named in :func:`range_scan` and
        :func:`adaptive_reduction`); the files written are byte for byte the same
        (tested). The stage times in ``timings`` are then each stage's own and
        ``total`` the wall clock.

    Returns
    -------
    AcquisitionResult
    """
    if not isinstance(volume, Volume):
        raise InputError(f"volume must be a pipeline.io.Volume; got {type(volume).__name__}")
    if volume.n_channels != 1:
        raise InputError("the main volume must be a scalar CT; pass colour volumes as cryo=")
    if cryo is not None and fiducials is None:
        raise InputError("a cryosection volume needs fiducials to be registered onto the CT")
    if picture is not None and picture is not False and not callable(picture):
        raise InputError("picture must be a renderer picture(face, skull, path) (e.g. "
                         "pipeline.pictures.render_face_and_skull) or None")
    if int(target_vertices) < 16:
        raise InputError(f"target_vertices must be at least 16; got {target_vertices!r}")
    if threads not in (1, 2):
        raise InputError(f"threads must be 1 or 2; got {threads!r}")
    check_memory(volume, cryo)
    if labels is not None and not to_lps_grid(labels).same_grid(to_lps_grid(volume)):
        raise InputError("labels must be on the CT grid (same dimensions, spacing, origin "
                         "and orientation) to split the mandible")
    if isinstance(mandible_cut, (str, os.PathLike)):
        _read_cut_file(mandible_cut)  # a broken file stops before any work, not after it
    out = _check_out_dir(out_dir, inputs or [])
    names = ["face.vtp", "face_full.vtp", "skull.vtp", "labels.vti", "range.vti",
             "registration.json", "acquisition.json"]
    for n in names:
        _guard_inputs(out / n, inputs or [])

    def report(f: float, msg: str) -> None:
        if progress is not None:
            progress(float(f), msg)

    warns: list[str] = []
    timings: dict[str, float] = {}
    files: dict[str, str] = {}
    ct = to_lps_grid(volume)
    t0 = time.perf_counter()

    def segmentation() -> SegmentationResult:
        t = time.perf_counter()
        res = segment_tissues(ct, segmentation_params)
        timings["segmentation"] = time.perf_counter() - t
        return res

    report(0.0, "segmenting tissues" + (" (alongside the next stages)" if threads > 1 else ""))
    with SecondThread(threads) as pool:
        seg_job = pool.submit(segmentation)
        t = time.perf_counter()
        reg = None
        surface_volume = ct
        if cryo is not None:
            report(0.0, "registering the cryosection onto the CT")
            fixed, moving = (np.asarray(a, float) for a in fiducials)
            # only the blue channel, in which the paper finds the skin, goes on to the scan
            blue = [min(2, cryo.n_channels - 1)] if cryo.n_channels > 1 else None
            if registration_refine is not None:
                report(0.0, "registering the cryosection onto the CT (fiducials, then mutual "
                            "information)")
            reg, surface_volume, _ = register_cryo(ct, cryo, fixed, moving, kind=registration_kind,
                                                   names=fiducial_names, channels=blue,
                                                   refine=registration_refine)
            warns += [f"registration: {w}" for w in reg.warnings]
            _json_dump(reg.to_json(), out / FILES["registration"])
            files["registration.json"] = str(out / FILES["registration"])
        timings["registration"] = time.perf_counter() - t
        n_reg = len(warns)

        report(0.25, "Canny edges and cylindrical range scan")
        t = time.perf_counter()
        if scan_params is None:
            scan_params = RangeScanParameters(n_theta=rays_for(target_vertices))
        scan = range_scan(surface_volume, params=scan_params, edge_params=edge_params,
                          threads=threads)
        warns += [f"range scan: {w}" for w in scan.warnings]
        _refuse_gaps_across_the_face(volume, scan)
        timings["edges_and_range_scan"] = time.perf_counter() - t

        report(0.5, "face surface and landmarks")
        t = time.perf_counter()
        lw: list[str] = []
        full = face_surface(scan, landmarks=landmarks, warn=lw, ct=ct)
        warns += [f"landmarks: {w}" for w in lw]
        timings["face_surface_and_landmarks"] = time.perf_counter() - t

        seg = seg_job.result()
        # in the order the stages had when they ran one after the other
        warns[n_reg:n_reg] = [f"segmentation: {w}" for w in seg.warnings]
        sw: list[str] = []
        thr = seg.thresholds[2] if bone_threshold is None else float(bone_threshold)

        def skull_stage() -> Surface:
            t = time.perf_counter()
            if seg.fractions["bone"] > 0:
                sk = skull_surface(ct, threshold=thr, labels=labels,
                                   target_triangles=skull_triangles, mandible_cut=mandible_cut,
                                   landmarks=full.field_data["landmarks"], warn=sw)
            else:
                sw.append("no bone in the CT: a template skull scaled to the face is used")
                if mandible_cut is not None:
                    sw.append("the mandible cut is not used (no bone to cut)")
                sk, _ = fit_template_skull(
                    landmarks={k: d["position"] for k, d in full.field_data["landmarks"].items()},
                    face_bounds=np.stack([full.points.min(0), full.points.max(0)]), warn=sw)
            timings["skull"] = time.perf_counter() - t
            return sk

        report(0.6, "skull surface" + (" (alongside the mesh reduction)" if threads > 1 else ""))
        skull_job = pool.submit(skull_stage)
        report(0.6, f"adaptive mesh reduction to {target_vertices} vertices")
        t = time.perf_counter()
        mw: list[str] = []
        face, quality = reduce_face(scan, full, int(target_vertices), warn=mw, threads=threads)
        if face.n_points < 0.99 * int(target_vertices):
            mw.append(f"the face has {face.n_points} vertices, not the {int(target_vertices)} "
                      f"asked: its range image ({scan.grid.shape[0]} slices x "
                      f"{scan.grid.shape[1]} rays) holds no more worth keeping (more rays per "
                      f"turn, RangeScanParameters.n_theta, or thinner slices give more)")
        warns += [f"face mesh: {w}" for w in mw]
        timings["mesh_reduction"] = time.perf_counter() - t

        skull = skull_job.result()
    if (skull.field_data.get("skull", {}).get("mandible_from") == "none"
            and "stomion" in full.field_data["landmarks"]):
        prop = proposed_mandible_cut(full.field_data["landmarks"], scan.grid.theta_face,
                                     skull=skull)
        path = out / FILES["mandible_cut_proposed"]
        _guard_inputs(path, inputs or [])
        _json_dump(prop, path)
        files[path.name] = str(path)
        sw = [w + f"; a proposed cut is written to {path} (check it in a viewer, then pass it "
              "back with --mandible-cut)" if w.startswith("mandible not separable") else w
              for w in sw]
    warns += [f"skull: {w}" for w in sw]
    # the mandible as its own class in the label volume, from the skull's split
    lab = np.asarray(seg.labels.array).copy()
    if labels is not None:
        ref = np.asarray(to_lps_grid(labels).array)
        lab[(lab == 4) & (ref == 5)] = 5
    elif skull.field_data.get("skull", {}).get("mandible_from") == "cut":
        # the bone voxels inside the cut region, by the rule of the skull's vertices
        from ..geometry import cut_from_json

        cut = cut_from_json(skull.field_data["skull"]["mandible_cut"])
        zyx = np.argwhere(lab == 4)
        inside = cut.inside(seg.labels.index_to_world(zyx[:, ::-1].astype(float)))
        lab[tuple(zyx[inside].T)] = 5
    seg.labels = seg.labels.with_array(lab)

    report(0.85, "writing the model folder")
    t = time.perf_counter()
    from ..io import write_volume

    params_json = {
        "target_vertices": int(target_vertices),
        "range_scan": dataclasses.asdict(scan_params or RangeScanParameters()),
        "edges": dataclasses.asdict(edge_params or EdgeParameters()),
        "segmentation": dataclasses.asdict(segmentation_params or SegmentationParameters()),
        "bone_threshold": thr,
        "surface_source": "cryosection (blue channel, registered)" if cryo is not None else "CT",
    }
    face.field_data["acquisition"] = params_json
    face.write(out / FILES["face"])
    full.write(out / FILES["face_full"])
    skull.write(out / FILES["skull"])
    write_volume(seg.labels, out / FILES["labels"])
    for n in ("face.vtp", "face_full.vtp", "skull.vtp", "labels.vti"):
        files[n] = str(out / n)
    files.update(write_range_image(scan, out))
    timings["writing"] = time.perf_counter() - t
    if picture:
        t = time.perf_counter()
        try:
            picture(face, skull, out / FILES["face_skull_png"])
            files["face_skull.png"] = str(out / FILES["face_skull_png"])
        except Exception as exc:  # noqa: BLE001 - a missing OpenGL must not lose the model
            warns.append(f"picture: face_skull.png not rendered ({type(exc).__name__}: {exc})")
        timings["picture"] = time.perf_counter() - t
    timings["total"] = time.perf_counter() - t0
    order = ["registration", "segmentation", "edges_and_range_scan",
             "face_surface_and_landmarks", "mesh_reduction", "skull", "writing", "picture",
             "total"]
    timings = {k: timings[k] for k in order if k in timings}
    summary = {
        "parameters": params_json,
        "timings_s": timings,
        "warnings": warns,
        "range_scan": scan.summary(),
        "face": {"n_vertices": face.n_points, "n_triangles": int(len(face.triangles)),
                 "uv_quality": quality, "full_resolution_vertices": full.n_points},
        "landmarks": full.field_data["landmarks"],
        "skull": dict(skull.field_data.get("skull", {}), n_vertices=skull.n_points,
                      n_triangles=int(len(skull.triangles))),
        "segmentation": seg.to_json(),
        "registration": reg.to_json() if reg is not None else None,
        "volume_regularized": volume.metadata.get("regularized"),
        "files": sorted(files) + ["acquisition.json"],
    }
    _json_dump(summary, out / FILES["acquisition"])
    files["acquisition.json"] = str(out / FILES["acquisition"])
    report(1.0, "done")
    return AcquisitionResult(face, full, skull, seg, scan, reg, quality, timings, warns, files)


def _refuse_gaps_across_the_face(volume: Volume, scan: RangeScanResult) -> None:
    """A series regularised over missing slices (``--regularize-slices``) is refused
    where the interpolated slab lies across the face: it could have lost the nose tip or
    the lips, which the model would then take for anatomy."""
    from ..errors import DicomSeriesError
    from ..io import regularized_gaps

    z0, z1 = float(scan.grid.z[0]), float(scan.grid.z[-1])
    across = [(a, b) for a, b in regularized_gaps(volume) if a < z1 and b > z0]
    if across:
        a, b = across[0]
        raise DicomSeriesError(
            f"slices missing from the series between z = {a:.1f} and {b:.1f} mm lie across the "
            f"face (z = {z0:.0f} to {z1:.0f} mm): interpolating them would invent its surface; "
            "export the series again with every slice")


#: Peak memory of the chain per CT voxel, bytes, and its base (the interpreter, VTK, the
#: meshes): measured with ``/usr/bin/time -v`` on vhf_head (512 x 512 x 234 voxels):
#: ``facefem acquire`` 2.79 GB, ``facefem run`` 2.79 GB (its peak is the acquisition),
#: i.e. about 45 bytes per voxel over a base of 0.3 GB. A colour cryosection adds its
#: resampling onto the CT grid.
BYTES_PER_VOXEL = 45
BYTES_PER_CRYO_VOXEL = 16
BASE_BYTES = 300 << 20


def check_memory(volume: Volume, cryo: Volume | None = None) -> None:
    """Refuse a volume the chain cannot hold in the memory available, naming what it needs
    (:data:`BYTES_PER_VOXEL`), before any stage starts.

    Raises
    ------
    pipeline.errors.ResourceError
    """
    from ..io._limits import require_memory

    shape = volume.array.shape[:3]
    need = BASE_BYTES + BYTES_PER_VOXEL * int(np.prod(shape, dtype=np.int64))
    what = f"the chain on a {' x '.join(map(str, shape[::-1]))} volume"
    if cryo is not None:
        need += BYTES_PER_CRYO_VOXEL * int(np.prod(cryo.array.shape[:3], dtype=np.int64))
        what += " with its cryosection"
    # the volume (and cryo) already read are part of the estimate and already allocated
    have = volume.array.nbytes + (0 if cryo is None else cryo.array.nbytes)
    require_memory(need, what, allocated=have)


# -- command-line entry points ---------------------------------------------------------------
def _read(path: str | os.PathLike, *, regularize: bool = False) -> Volume:
    from ..io import read_volume

    return read_volume(path, regularize=regularize)


def _fiducials(path: str | os.PathLike | None) -> tuple[tuple[np.ndarray, np.ndarray], list[str]]:
    if path is None:
        raise InputError("a cryosection needs --fiducials FILE (JSON with 'ct' and 'cryo' lists)")
    f, m, names = read_point_pairs(pairs=path)
    return (f, m), names


def acquire(
    volume_path: str | os.PathLike,
    out_dir: str | os.PathLike,
    *,
    cryo_path: str | os.PathLike | None = None,
    fiducials_path: str | os.PathLike | None = None,
    landmarks_path: str | os.PathLike | None = None,
    labels_path: str | os.PathLike | None = None,
    mandible_cut_path: str | os.PathLike | None = None,
    refine: str | None = None,
    target_vertices: int = 20000,
    picture: Callable[[Any, Any, Path], Any] | None = None,
    progress: Progress = None,
    regularize_slices: bool = False,
) -> AcquisitionResult:
    """``facefem acquire VOLUME [--cryo VOL --fiducials F] [--landmarks L]
    [--labels L | --mandible-cut CUT] -o MODEL``; ``volume_path`` may also be a
    :class:`pipeline.io.Volume`."""
    # a Volume already read (e.g. ParaView's volume reader's output) or a file/folder
    vol = volume_path if isinstance(volume_path, Volume) else _read(
        volume_path, regularize=regularize_slices)
    cryo = _read(cryo_path) if cryo_path is not None else None
    fid, names = _fiducials(fiducials_path) if cryo is not None else (None, None)
    lms = read_points(landmarks_path) if landmarks_path is not None else None
    labels = _read(labels_path) if labels_path is not None else None
    return run_acquisition(
        vol, out_dir=out_dir, cryo=cryo, fiducials=fid, fiducial_names=names, landmarks=lms,
        registration_refine=refine, labels=labels, mandible_cut=mandible_cut_path,
        target_vertices=target_vertices,
        picture=picture, progress=progress,
        inputs=[None if isinstance(volume_path, Volume) else volume_path, cryo_path,
                fiducials_path, landmarks_path, labels_path, mandible_cut_path],
    )


def register_command(
    ct_path: str | os.PathLike,
    cryo_path: str | os.PathLike,
    fiducials_path: str | os.PathLike,
    out_dir: str | os.PathLike,
    *,
    kind: str = "similarity",
    refine: str | None = None,
    regularize_slices: bool = False,
) -> RegistrationResult:
    """``facefem register CT CRYO --fiducials F [--refine mi] -o DIR``: registration.json +
    cryo_on_ct.vti."""
    from ..io import write_volume

    ins = [ct_path, cryo_path, fiducials_path]
    out = _check_out_dir(out_dir, ins)
    for name in ("registration.json", "cryo_on_ct.vti"):  # before the work, not after it
        _guard_inputs(out / name, ins)
    ct, cryo = to_lps_grid(_read(ct_path, regularize=regularize_slices)), _read(cryo_path)
    (f, m), names = _fiducials(fiducials_path)
    reg, res, _ = register_cryo(ct, cryo, f, m, kind=kind, names=names, refine=refine)
    _json_dump(reg.to_json(), out / FILES["registration"])
    write_volume(res, out / "cryo_on_ct.vti")
    return reg


def edges_command(
    volume_path: str | os.PathLike,
    out_dir: str | os.PathLike,
    *,
    sigma: float = 1.0,
    low: float = 0.3,
    high: float = 0.6,
    channel: int | str | None = None,
    regularize_slices: bool = False,
) -> Volume:
    """``facefem edges VOLUME [--sigma S --low L --high H] -o DIR``: edges.vti (uint8 0/1)."""
    from ..io import write_volume
    from ._stages import detect_edges

    out = _check_out_dir(out_dir, [volume_path])
    _guard_inputs(out / "edges.vti", [volume_path])
    e = detect_edges(_read(volume_path, regularize=regularize_slices),
                     EdgeParameters(sigma=sigma, low=low, high=high), channel=channel)
    write_volume(e, out / "edges.vti")
    return e


def rangescan_command(
    volume_path: str | os.PathLike,
    out_dir: str | os.PathLike,
    *,
    n_theta: int = 720,
    landmarks_path: str | os.PathLike | None = None,
    target_vertices: int | None = 20000,
    regularize_slices: bool = False,
) -> tuple[RangeScanResult, Surface]:
    """``facefem rangescan VOLUME [--rays N --landmarks L --vertices N] -o DIR``:
    range.vti, range.png, face_full.vtp and (unless vertices is None) face.vtp."""
    out = _check_out_dir(out_dir, [volume_path, landmarks_path])
    vol = _read(volume_path, regularize=regularize_slices)
    lms = read_points(landmarks_path) if landmarks_path is not None else None  # before the scan
    scan = range_scan(vol, params=RangeScanParameters(n_theta=int(n_theta)))
    # a scalar volume is the CT whose air behind closed lips gives their corners
    full = face_surface(scan, landmarks=lms, warn=scan.warnings,
                        ct=vol if vol.n_channels == 1 else None)
    write_range_image(scan, out)
    full.write(out / FILES["face_full"])
    if target_vertices is not None:
        face, _ = reduce_face(scan, full, int(target_vertices), warn=scan.warnings)
        face.write(out / FILES["face"])
        return scan, face
    return scan, full


def skull_command(
    volume_path: str | os.PathLike | None,
    out_dir: str | os.PathLike,
    *,
    threshold: float | None = None,
    labels_path: str | os.PathLike | None = None,
    face_path: str | os.PathLike | None = None,
    triangles: int | None = 60000,
    mandible_cut_path: str | os.PathLike | None = None,
    regularize_slices: bool = False,
) -> Surface:
    """``facefem skull [CT] [--threshold T --labels L | --mandible-cut CUT] [--face face.vtp]
    -o DIR``: skull.vtp.

    With a CT: the isosurface (threshold default 200 HU, or the multi-Otsu
    bone threshold for non-HU data); the mandible from the labels or the cut
    (whose landmark-relative points take the landmarks of ``face_path``).
    Without one: the template skull fitted to the landmarks (or bounding box)
    of ``face_path``.
    """
    ins = [volume_path, labels_path, face_path, mandible_cut_path]
    out = _check_out_dir(out_dir, ins)
    _guard_inputs(out / FILES["skull"], ins)
    warn: list[str] = []
    if volume_path is not None:
        ct = _read(volume_path, regularize=regularize_slices)
        if threshold is None:
            threshold = segment_tissues(ct, SegmentationParameters(majority_size=1)).thresholds[2]
        labels = _read(labels_path) if labels_path is not None else None
        lms = None
        if face_path is not None:
            from ..io import field_json, read_vtp

            lms = field_json(read_vtp(face_path), "landmarks") or None
        mesh = skull_surface(ct, threshold=float(threshold), labels=labels,
                             mandible_cut=mandible_cut_path, landmarks=lms,
                             target_triangles=triangles, warn=warn)
    elif face_path is not None:
        from ..io import field_json, polydata_to_arrays, read_vtp

        poly = read_vtp(face_path)
        arr = polydata_to_arrays(poly)
        lm = field_json(poly, "landmarks") or {}
        mesh, _ = fit_template_skull(
            landmarks={k: d["position"] for k, d in lm.items()},
            face_bounds=np.stack([arr["points"].min(0), arr["points"].max(0)]), warn=warn)
    else:
        raise InputError("skull needs a CT volume or --face face.vtp (for the template skull)")
    mesh.field_data.setdefault("skull", {})["warnings"] = warn
    mesh.write(out / FILES["skull"])
    return mesh


def segment_command(
    volume_path: str | os.PathLike,
    out_dir: str | os.PathLike,
    *,
    air_max: float = -400.0,
    fat_max: float = -30.0,
    soft_max: float = 200.0,
    method: str = "auto",
    regularize_slices: bool = False,
) -> SegmentationResult:
    """``facefem segment VOLUME [--air A --fat F --soft S --method auto|hu|otsu] -o DIR``:
    labels.vti and segmentation.json."""
    from ..io import write_volume

    out = _check_out_dir(out_dir, [volume_path])
    _guard_inputs(out / FILES["labels"], [volume_path])
    seg = segment_tissues(_read(volume_path, regularize=regularize_slices), SegmentationParameters(
        air_max=air_max, fat_max=fat_max, soft_max=soft_max, method=method))
    write_volume(seg.labels, out / FILES["labels"])
    _json_dump(seg.to_json(), out / "segmentation.json")
    return seg
