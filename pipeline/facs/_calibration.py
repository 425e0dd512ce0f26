"""AU calibration: intensity 1.0 of an AU is the FACS apex, as published 3-D measurements.

The template's muscle forces (``pipeline/muscles/data/template.toml``) are relative
sizes; how far they move a face depends on the face's tissue, which differs several times
between faces (on the real CT headsq a full AU12 moved the mouth corners about 1 mm, on
the phantom about 4 mm). The library stage therefore sets the forces per face, once, on
the pre-operative model (:func:`calibrate_muscles`):

- every measure of ``data/calibration.toml`` (a maximal movement of healthy adults: the
  3-D displacement of skin points, e.g. the mouth corners in a maximal smile) is solved
  with its AUs at intensity 1.0 on both sides at the template forces;
- the FEM is linear and a muscle's forces scale with its ``force``, so the gain
  ``g = published mean / model value`` of the measure's muscles makes the model's value
  the published mean exactly;
- a muscle in no measure gets the smile's gain (the reference measure; without a smile
  the geometric mean of the measures made): the template's forces are sized against the
  smile, and its relative sizes stay. Giving each the gain of the nearest calibrated
  muscle instead was tried and rejected: round the eye, where the skin lies over the
  orbit's soft contents, a brow or lid gain of 3-10 made the brow lowerer move the skin
  30-65 mm;
- the calibrated forces are written into ``muscles.json``, so a surgery plan (which moves
  the muscles with the bone, keeping their forces) and every later solve use them: the
  patient's muscles do not get stronger or weaker with the operation.

The target is the adult mean in millimetres, not scaled by the face's size: the source
reports absolute displacements, and the forces that reach them scale with the face by
construction (a larger or stiffer face needs more force).

Skin points besides the acquisition's landmarks (definitions, from landmarks the chain
detects):

- ``superciliare_l/_r``, the middle of the eyebrow: the midpoint of the insertions of
  the frontalis' medial and lateral parts on that side, which insert into the skin of
  the eyebrow (the template places them there and the placement warps them onto the
  face with every landmark), on the nearest face vertex. A first definition from
  landmarks alone (above the canthi's midpoint at the height of glabella) fell 4 mm apart
  on the phantom's 3 mm and 1 mm models, with glabella, and over the orbit (28-35 mm of
  tissue to bone), not the brow: the measure then differed 1.6 times between them.

A point's displacement is the mean over the face vertices within ``MARKER_MM`` (3-D) of
it, as a marker of that size sees it, so the value does not hang on which single vertex
a mesh has there.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from importlib import resources

import numpy as np

from ..errors import InputError

__all__ = ["MARKER_MM", "Measure", "load_calibration", "skin_points", "marker",
           "calibrate_muscles", "measure_values", "muscle_gains"]

#: Radius of a skin marker, mm (the reflective markers of 3-D motion capture are 3-5 mm).
MARKER_MM = 4.0


@dataclass(frozen=True)
class Measure:
    """One published measurement an AU's strength is set to.

    Attributes
    ----------
    name : str
    what : str
        The movement the subjects made.
    aus : tuple of str
        FACS codes at intensity 1.0, both sides.
    points : tuple of str
        Skin points whose displacements (3-D magnitude, mm) are averaged.
    mean, sd, low, high : float
        The published mean, standard deviation and range, mm.
    n : int
        Subjects.
    source : str
    """

    name: str
    what: str
    aus: tuple[str, ...]
    points: tuple[str, ...]
    mean: float
    sd: float
    low: float
    high: float
    n: int
    source: str


def load_calibration() -> dict[str, Measure]:
    """The bundled measures (``data/calibration.toml``), checked."""
    import tomllib

    ref = resources.files("pipeline.facs").joinpath("data/calibration.toml")
    doc = tomllib.loads(ref.read_text(encoding="utf-8"))
    out = {}
    for name, e in doc.get("measure", {}).items():
        m = Measure(name, str(e["what"]), tuple(str(a) for a in e["aus"]),
                    tuple(e["points"]), float(e["mean"]), float(e["sd"]), float(e["low"]),
                    float(e["high"]), int(e["n"]), str(e["source"]))
        if not (0 < m.low <= m.mean <= m.high):
            raise InputError(f"calibration.toml: measure {name!r} needs 0 < low <= mean "
                             f"<= high, got {m.low}, {m.mean}, {m.high}")
        out[name] = m
    return out


def skin_points(names: Sequence[str], landmarks: Mapping[str, object], points: np.ndarray,
                muscles: Mapping | None = None) -> dict[str, int]:
    """Face vertex of every named skin point that the landmarks (or, for ``superciliare``,
    the placed muscles) define (module docstring); the others are left out.

    Parameters
    ----------
    names : sequence of str
    landmarks : mapping name -> [x, y, z]
    points : (N, 3) array
        The face's vertices.
    muscles : mapping name -> Muscle, optional
        The placed muscles (for the eyebrow).
    """
    at: dict[str, np.ndarray] = {k: np.asarray(v, float) for k, v in landmarks.items()}
    for side in ("l", "r"):
        ins = [muscles[n].insertion for n in (f"frontalis_medial_{side}",
                                              f"frontalis_lateral_{side}")
               if muscles is not None and n in muscles]
        if len(ins) == 2:
            at[f"superciliare_{side}"] = 0.5 * (np.asarray(ins[0]) + np.asarray(ins[1]))
    return {n: int(np.argmin(np.linalg.norm(points - at[n], axis=1)))
            for n in names if n in at}


def marker(points: np.ndarray, vertex: int, radius: float = None) -> np.ndarray:
    """The face vertices a marker at ``vertex`` covers: those within ``radius`` (default
    ``MARKER_MM``) of it, the vertex itself always."""
    r = MARKER_MM if radius is None else radius
    near = np.flatnonzero(np.linalg.norm(points - points[vertex], axis=1) <= r)
    return near if len(near) else np.array([vertex])


def measure_values(displacements: Mapping[str, np.ndarray], markers: Mapping[str, np.ndarray],
                   measure: Measure) -> float | None:
    """The measure's value, mm: the mean over its points of the 3-D displacement of each
    point's marker (the mean displacement vector of the vertices it covers), in the summed
    field of its AUs (``displacements``: AU code -> (N, 3) at intensity 1.0, both sides);
    None when a point or an AU is missing."""
    if any(a not in displacements for a in measure.aus) or \
            any(p not in markers for p in measure.points):
        return None
    d = sum(displacements[a] for a in measure.aus)
    return float(np.mean([np.linalg.norm(d[markers[p]].mean(axis=0))
                          for p in measure.points]))


def calibrate_muscles(placed: Mapping, fields: Mapping, *, units: Mapping[str, dict],
                      displacement, points: np.ndarray, landmarks: Mapping[str, object],
                      measures: Mapping[str, Measure] | None = None,
                      reference: str = "smile"):
    """Muscle forces set so that every measure reaches its published mean (module docstring).

    Parameters
    ----------
    placed : dict name -> Muscle
        The placed template muscles.
    fields : dict name -> MuscleField
        Their forces at full contraction on the face (:func:`pipeline.muscles.muscle_fields`).
    units : dict
        The library's units (:meth:`FACS.unit_muscles` of the placed muscles).
    displacement : callable muscle name -> (N, 3) array
        The face vertices' displacement by the muscle at full contraction with its
        ``fields`` force (the face's FEM; :class:`pipeline.facs.MuscleSolutions`).
    points : (N, 3) array
        The face's vertices.
    landmarks : mapping name -> [x, y, z]
    measures : mapping, optional
        Default :func:`load_calibration`.
    reference : str
        The measure whose gain the muscles of no measure get (module docstring).

    Returns
    -------
    placed, fields : dicts
        The muscles with calibrated forces and their fields scaled to match.
    record : dict
        Per measure: the AUs, points, published values and source, the model's value at
        the template forces, the gain, the muscles it set; ``"other_gain"``, where it
        came from (``"other_gain_from"``) and the muscles it set (``"other_muscles"``);
        ``"skipped"``: measures that could not be made and why; ``"warnings"`` when a
        calibrated measure moves some skin more than twice its published maximum.
    """
    from ..muscles import MuscleField

    measures = load_calibration() if measures is None else measures
    vertices = skin_points(sorted({p for m in measures.values() for p in m.points}),
                           landmarks, points, placed)
    markers = {k: marker(points, v) for k, v in vertices.items()}
    # the units of each measure's AUs, with their muscles
    wanted: dict[str, list[str]] = {}
    for m in measures.values():
        for code in m.aus:
            wanted[code] = [u for u, d in units.items() if d["au"] == code]
    disp: dict[str, np.ndarray] = {}
    for code, us in wanted.items():
        if us:
            # the FEM is linear: a unit moves the skin by its muscles' displacements times
            # their contractions
            disp[code] = sum(w * displacement(mname) for u in us
                             for mname, w in units[u]["muscles"].items())
    gains: dict[str, float] = {}
    record: dict = {"measures": {}, "skipped": {}}
    for m in measures.values():
        value = measure_values(disp, markers, m)
        if value is None:
            why = [f"AU{a} has no muscle on this face" for a in m.aus if a not in disp] + \
                  [f"point {p} is not defined by the landmarks and muscles" for p in m.points
                   if p not in markers]
            record["skipped"][m.name] = "; ".join(why)
            continue
        if value <= 1e-9:
            record["skipped"][m.name] = "its AUs do not move its points"
            continue
        # six significant digits (the published means have three or four): the same face
        # gives the same forces to the bit whatever the solver's threads summed first
        g = float(f"{m.mean / value:.6g}")
        muscles = sorted({mn for code in m.aus for u in wanted[code]
                          for mn in units[u]["muscles"]})
        clash = [mn for mn in muscles if mn in gains]
        if clash:
            raise InputError(f"calibration: muscles {clash} are in two measures")
        for mn in muscles:
            gains[mn] = g
        moved = g * np.linalg.norm(sum(disp[a] for a in m.aus), axis=1)
        far = int(np.argmax(moved))
        if moved[far] > 2.0 * m.high:
            record.setdefault("warnings", []).append(
                f"{m.name}: calibrated, it moves the skin up to {moved[far]:.0f} mm at "
                f"{np.round(points[far]).tolist()} ({moved[far] / m.high:.1f} times the "
                f"published maximum at {', '.join(m.points)}); check the tissue labels and "
                f"springs there (stiffness.png): skin held much more loosely than at "
                f"{', '.join(m.points)} moves that far")
        record["measures"][m.name] = {
            "what": m.what, "aus": list(m.aus), "points": list(m.points),
            "published_mean_mm": m.mean, "published_sd_mm": m.sd,
            "published_range_mm": [m.low, m.high], "n": m.n, "source": m.source,
            "template_mm": round(value, 6), "gain": g, "muscles": muscles,
            "face_max_mm": round(float(moved[far]), 3),
            "face_max_at": np.round(points[far], 1).tolist()}
    # a muscle in no measure: the gain of the reference measure (the smile), else the
    # geometric mean of those made
    ref = reference if reference in record["measures"] else None
    made = [r["gain"] for r in record["measures"].values()]
    other = (record["measures"][ref]["gain"] if ref else
             float(np.exp(np.mean(np.log(made)))) if made else 1.0)
    record["other_gain"] = other
    record["other_gain_from"] = (ref or ("the geometric mean of the measures' gains" if made
                                         else "no measure: the template forces"))
    record["other_muscles"] = sorted(n for n in placed if n not in gains)
    out_placed, out_fields = {}, {}
    for name, mus in placed.items():
        if name in gains:
            g = gains[name]
            note = (f"force calibrated: template {mus.force:g} N x {g:.3g} so that "
                    f"{_measure_of(name, record)} reaches its published mean")
        else:
            g = other
            note = f"force: template {mus.force:g} N x {g:.3g} ({record['other_gain_from']})"
        out_placed[name] = replace(mus, force=mus.force * g, meta={**mus.meta, "note": note})
        fld = fields[name]
        out_fields[name] = MuscleField(fld.fibres, fld.forces * g, fld.area)
    return out_placed, out_fields, record


def muscle_gains(record: Mapping, names) -> dict[str, float]:
    """The gain :func:`calibrate_muscles` gave each named muscle (its measure's, else
    ``record["other_gain"]``)."""
    gains = {mn: r["gain"] for r in record["measures"].values() for mn in r["muscles"]}
    return {n: gains.get(n, record["other_gain"]) for n in names}


def _measure_of(muscle: str, record: dict) -> str:
    return next(k for k, r in record["measures"].items() if muscle in r["muscles"])


