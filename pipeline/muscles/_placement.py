"""Placing the template muscle set on a face (issue 6, item 2).

A thin-plate spline (scipy's ``RBFInterpolator``, kernel r^2 log r with an
affine part) maps the template's landmarks exactly onto the subject's and
carries every muscle point with it; origins are then snapped to the nearest
point of their bone and insertions to the nearest point of the skin. A
sphincter's centre and the ends of its two semi-axes are warped, and its
axes and semi-axes are re-derived from them (Gram-Schmidt).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from importlib import resources

import numpy as np

from ..errors import GeometryError, InputError
from ..model import Surface
from ._definitions import Muscle, parse_muscles, read_definition_file
from ._landmark_files import check_landmarks

__all__ = ["PLACEMENT_LANDMARKS", "Template", "load_template", "tps_warp", "place_muscles",
           "BoneSurfaces", "check_attachments"]

#: Landmarks without which the warp is not determined (non-coplanar: the midline
#: profile and both mouth corners; upper and lower face); every other template
#: landmark given (eye corners, glabella, subnasale, ...) is used too.
PLACEMENT_LANDMARKS = ("nasion", "pronasale", "stomion", "pogonion", "cheilion_l", "cheilion_r")


@dataclass(frozen=True)
class Template:
    """A muscle set defined on a template head.

    Attributes
    ----------
    landmarks : dict name -> (3,) ndarray
        Template landmarks, LPS mm.
    muscles : dict name -> Muscle
        Template muscles (both sides).
    """

    landmarks: dict
    muscles: dict


def load_template(path: str | os.PathLike | None = None) -> Template:
    """The template muscle set (default: the bundled ``data/template.toml``)."""
    if path is None:
        ref = resources.files("pipeline.muscles").joinpath("data/template.toml")
        with resources.as_file(ref) as p:
            doc = read_definition_file(p)
        source = "template.toml"
    else:
        doc = read_definition_file(path)
        source = str(path)
    if "landmarks" not in doc:
        raise InputError(f"{source}: a template needs a [landmarks] table")
    lms = check_landmarks(doc["landmarks"], (), what=source)
    return Template(lms, parse_muscles(doc, source=source))


def tps_warp(source_points, target_points, *, smoothing: float = 0.0):
    """A thin-plate spline map R^3 -> R^3 taking ``source_points`` to ``target_points``.

    Parameters
    ----------
    source_points, target_points : (L, 3) array_like
        Corresponding landmarks, mm; at least 4, not coplanar.
    smoothing : float
        0 interpolates exactly.

    Returns
    -------
    callable
        ``warp(points (M, 3)) -> (M, 3)``.
    """
    from scipy.interpolate import RBFInterpolator

    s = np.asarray(source_points, dtype=np.float64)
    t = np.asarray(target_points, dtype=np.float64)
    if s.shape != t.shape or s.ndim != 2 or s.shape[1] != 3 or len(s) < 4:
        raise InputError(f"tps_warp needs two (L, 3) arrays with L >= 4, got {s.shape} "
                         f"and {t.shape}")
    c = s - s.mean(0)
    if np.linalg.matrix_rank(c, tol=1e-6 * max(np.abs(c).max(), 1.0)) < 3:
        raise InputError("tps_warp: the source landmarks are coplanar; the warp is undefined")
    rbf = RBFInterpolator(s, t - s, kernel="thin_plate_spline", smoothing=smoothing, degree=1)

    def warp(points):
        p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        return p + rbf(p)

    return warp


@dataclass(frozen=True)
class BoneSurfaces:
    """The bone surfaces muscles originate on: ``{"skull": Surface, "mandible": ...}``."""

    surfaces: dict

    @classmethod
    def from_arrays(cls, points, triangles, segment=None) -> BoneSurfaces:
        """Split a bone mesh by its per-point ``segment`` label (0 skull, 1 mandible).

        Without labels, or without any mandible triangle (acquisition could not
        separate it), the whole mesh serves as both bones.
        """
        p = np.asarray(points, dtype=np.float64)
        t = np.asarray(triangles, dtype=np.int64)
        if segment is None:
            s = Surface(p, t)
            return cls({"skull": s, "mandible": s})
        seg = np.asarray(segment).astype(np.int64).reshape(-1)
        if len(seg) != len(p):
            raise InputError(f"segment has {len(seg)} labels for {len(p)} bone points")
        out = {}
        for name, label in (("skull", 0), ("mandible", 1)):
            keep = np.all(seg[t] == label, axis=1)
            if keep.any():
                used = np.unique(t[keep])
                remap = -np.ones(len(p), np.int64)
                remap[used] = np.arange(len(used))
                out[name] = Surface(p[used], remap[t[keep]])
        if "skull" not in out:
            raise InputError("bone mesh has no triangle with segment 0 (skull)")
        if "mandible" not in out:
            # acquisition could not separate the mandible: the one bone mesh serves both
            out["mandible"] = out["skull"]
        return cls(out)

    @classmethod
    def from_polydata(cls, poly) -> BoneSurfaces:
        """From ``skull.vtp`` (point array ``segment``: 0 skull, 1 mandible)."""
        from ..io import polydata_to_arrays

        a = polydata_to_arrays(poly)
        return cls.from_arrays(a["points"], a["triangles"], a["point_data"].get("segment"))

    def get(self, bone: str, muscle: str) -> Surface:
        if bone not in self.surfaces:
            raise InputError(f"muscle {muscle}: originates on the {bone}, which the bone "
                             f"surface does not contain (has {sorted(self.surfaces)})")
        return self.surfaces[bone]


def _place_sphincter(m: Muscle, warp, face: Surface | None, max_snap: float) -> Muscle:
    c = m.centre
    e1, e2 = m.axes
    a, b = m.semi_axes
    pts = warp(np.stack([c, c + a * e1, c - a * e1, c + b * e2, c - b * e2]))
    cw = pts[0]
    v1 = 0.5 * (pts[1] - pts[2])
    v2 = 0.5 * (pts[3] - pts[4])
    a2 = float(np.linalg.norm(v1))
    u1 = v1 / a2
    v2p = v2 - (v2 @ u1) * u1
    u2 = v2p / np.linalg.norm(v2p)
    b2 = float(np.linalg.norm(v2p))
    if face is not None:
        _, dist, _, _ = face.closest(cw[None])
        if dist[0] > max_snap:
            raise GeometryError(f"sphincter {m.name}: its centre lies {dist[0]:.1f} mm from "
                                f"the face (more than {max_snap} mm): not on this face")
    return m.with_points(centre=cw, axes=np.stack([u1, u2]), semi_axes=np.array([a2, b2]))


#: Origins snap to their bone from up to this many times ``max_snap_mm`` away.
ORIGIN_SNAP_FACTOR = 1.6


def _place_one(name: str, m: Muscle, warp, face, bones, max_snap_mm: float) -> Muscle:
    if m.type == "sphincter":
        return _place_sphincter(m, warp, face, max_snap_mm)
    o, i = warp(np.stack([m.origin, m.insertion]))
    if bones is not None:
        cp, dist, _, _ = bones.get(m.bone, name).closest(o[None])
        # the bone lies under the skin's soft tissue, up to ~25 mm of it on a swollen or
        # heavy face, on top of the warp's own error: origins may snap further
        lim = max_snap_mm * ORIGIN_SNAP_FACTOR
        if dist[0] > lim:
            raise GeometryError(f"muscle {name}: its warped origin lies {dist[0]:.1f} mm "
                                f"from the {m.bone} (more than {lim:g} mm)")
        o = cp[0]
    if face is not None:
        cp, dist, _, _ = face.closest(i[None])
        if dist[0] > max_snap_mm:
            raise GeometryError(f"muscle {name}: its warped insertion lies {dist[0]:.1f} "
                                f"mm from the face (more than {max_snap_mm} mm)")
        i = cp[0]
    return m.with_points(origin=o, insertion=i)


def place_muscles(landmarks, face: Surface | None = None, bones: BoneSurfaces | None = None,
                  *, template: Template | None = None, max_snap_mm: float = 25.0,
                  on_missing: str = "error", warn: list | None = None) -> dict[str, Muscle]:
    """Place the template muscles on a subject.

    Parameters
    ----------
    landmarks : dict name -> [x, y, z]
        The subject's soft-tissue landmarks (LPS mm): automatic ones from
        acquisition or :func:`read_landmarks`. Must contain
        :data:`PLACEMENT_LANDMARKS`; every other template landmark given is used too.
    face : Surface, optional
        The subject's skin; insertions are snapped to it.
    bones : BoneSurfaces, optional
        The subject's bones; origins are snapped to the muscle's bone.
    template : Template, optional
        Default :func:`load_template`.
    max_snap_mm : float
        A warped insertion further than this from the skin does not fit this
        face (e.g. a frontalis above a scan that ends at the brows); origins
        may lie :data:`ORIGIN_SNAP_FACTOR` times as far from their bone.
    on_missing : {"error", "drop", "outside_scan"}
        What to do with such a muscle: raise, or leave it out (named in
        ``warn``), or leave it out only when its warped attachment lies above
        or below the scanned face (a scan that ends at the brows has no
        frontalis) and raise otherwise: a muscle the scan covers must be placed.
    warn : list, optional
        Receives one message per dropped muscle.

    Returns
    -------
    dict name -> Muscle
        Placed muscles, same names as the template.
    """
    if on_missing not in ("error", "drop", "outside_scan"):
        raise InputError(f"on_missing must be 'error', 'drop' or 'outside_scan', got "
                         f"{on_missing!r}")
    warn = [] if warn is None else warn
    tpl = template if template is not None else load_template()
    lms = check_landmarks(landmarks, PLACEMENT_LANDMARKS)
    common = [n for n in tpl.landmarks if n in lms]
    missing_tpl = [n for n in PLACEMENT_LANDMARKS if n not in tpl.landmarks]
    if missing_tpl:
        raise InputError(f"template lacks placement landmarks {missing_tpl}")
    warp = tps_warp(np.stack([tpl.landmarks[n] for n in common]),
                    np.stack([lms[n] for n in common]))
    out: dict[str, Muscle] = {}
    z_lo, z_hi = ((float(face.points[:, 2].min()), float(face.points[:, 2].max()))
                  if face is not None else (-np.inf, np.inf))
    for name, m in tpl.muscles.items():
        try:
            out[name] = _place_one(name, m, warp, face, bones, max_snap_mm)
        except GeometryError as exc:
            if on_missing == "error":
                raise
            pts = (warp(m.centre[None]) if m.type == "sphincter"
                   else warp(np.stack([m.origin, m.insertion])))
            outside = bool(np.any((pts[:, 2] > z_hi) | (pts[:, 2] < z_lo)))
            if on_missing == "outside_scan" and not outside:
                raise GeometryError(
                    f"muscle {name} cannot be placed although the scan covers it: {exc}; check "
                    "the landmarks (a landmark file corrects them) and the face surface") from exc
            warn.append(f"muscle {name} left out: {exc}"
                        + (" (it lies outside the scanned face)" if outside else ""))
    return out


def check_attachments(muscles: dict[str, Muscle], face: Surface, bones: BoneSurfaces, *,
                      tol_mm: float = 2.0, centre_tol_mm: float = 15.0) -> None:
    """Check that every origin lies on its bone and every insertion on the face.

    Raises
    ------
    InputError
        Naming the first muscle whose origin is more than ``tol_mm`` from its
        bone, or whose insertion (sphincter: centre, with 4 tol_mm) is that far
        from the skin.
    """
    for name, m in muscles.items():
        if m.type == "linear":
            _, d, _, _ = bones.get(m.bone, name).closest(m.origin[None])
            if d[0] > tol_mm:
                raise InputError(f"muscle {name}: origin {np.round(m.origin, 1).tolist()} is "
                                 f"{d[0]:.1f} mm from the {m.bone}: not on bone "
                                 f"(tolerance {tol_mm} mm)")
            _, d, _, _ = face.closest(m.insertion[None])
            if d[0] > tol_mm:
                raise InputError(f"muscle {name}: insertion {np.round(m.insertion, 1).tolist()}"
                                 f" is {d[0]:.1f} mm from the skin: not on the face "
                                 f"(tolerance {tol_mm} mm)")
        else:
            _, d, _, _ = face.closest(m.centre[None])
            if d[0] > centre_tol_mm:
                raise InputError(f"sphincter {name}: centre is {d[0]:.1f} mm from the skin: "
                                 f"not on the face (tolerance {centre_tol_mm} mm)")


