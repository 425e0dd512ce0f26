"""The Visible Human Female's head (real 1 mm CT, vertex to shoulders) through the whole chain.

One whole run per session without a landmark file, shared by the tests here: its lips
are closed, and the mouth corners come from the air behind them. The hand-placed
reference landmarks and the pictures they were read from are in ``tests/data/vhf_head/``
(see ``landmarks_reference.json`` for how).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from pipeline.io import polydata_to_arrays, read_vtp

from ..conftest import SHARED, require

VHF = SHARED / "real_volumes" / "vhf_head"
DATA = Path(__file__).resolve().parents[1] / "data" / "vhf_head"
REFERENCE = json.loads((DATA / "landmarks_reference.json").read_text())["landmarks"]
PROFILE = ("glabella", "nasion", "pronasale", "subnasale", "labrale_superius", "stomion",
           "labrale_inferius", "pogonion", "menton")
CORNERS = ("cheilion_l", "cheilion_r")


@pytest.fixture(scope="session")
def vhf_path() -> Path:
    require(f"the real head CT at {VHF}", (VHF / "vhf.1600.dcm").is_file())
    return VHF


@pytest.fixture(scope="session")
def vhf_runs(vhf_path, tmp_path_factory):
    """The whole run without a landmark file: {"model": folder, "proc": the finished
    process, "log": what it printed}."""
    import subprocess
    import sys

    model = tmp_path_factory.mktemp("vhf") / "model"
    proc = subprocess.run([sys.executable, "-m", "pipeline.cli", "run", str(vhf_path),
                           "-o", str(model)], capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stderr[-2000:]
    return {"model": model, "proc": proc, "log": proc.stdout + proc.stderr}


@pytest.mark.slow
def test_without_a_landmark_file_the_run_completes_with_automatic_mouth_corners(vhf_runs):
    proc = vhf_runs["proc"]
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "Traceback" not in proc.stderr
    model = vhf_runs["model"]
    assert (model / "springs.vtp").is_file() and (model / "au_library.fau").is_file()
    acq = json.loads((model / "acquisition.json").read_text())
    lms = acq["landmarks"]
    # closed lips: the corners on the skin in front of the ends of the vestibule's air,
    # as the reference was placed; marked less sure than a fissure's ends
    for name in CORNERS:
        err = float(np.linalg.norm(np.subtract(lms[name]["position"], REFERENCE[name])))
        assert err < 3.0, (name, err)
        assert lms[name]["source"] == "auto"
        assert lms[name]["certainty"].startswith("low: closed lips")
    assert not any("implausible" in w or "mouth corners not detected" in w
                   for w in acq["warnings"])


@pytest.mark.slow
def test_face_reaches_forehead_to_below_the_chin_and_ear_to_ear(vhf_runs):
    model = vhf_runs["model"]
    acq = json.loads((model / "acquisition.json").read_text())
    face = polydata_to_arrays(read_vtp(model / "face.vtp"))
    p = face["points"]
    # the requested vertex count, plus the lower lip's twin vertices of the lip split
    twins = int((face["point_data"]["lip_margin"] == 2).sum())
    assert twins > 10 and len(p) == 20000 + twins
    assert p[:, 2].min() < REFERENCE["menton"][2] - 10.0  # below the chin
    assert p[:, 2].max() > REFERENCE["glabella"][2] + 30.0  # up the forehead
    assert np.ptp(p[:, 0]) > 150.0  # ear to ear (the head is ~165 mm broad here)
    # nothing of the shoulders: no point lower than 20 mm under the neck's narrowest slice
    z_neck = acq["range_scan"]["face_candidates"]["head_extent"]["z_mm"][0]
    assert p[:, 2].min() >= z_neck - 20.0 - 1e-6
    # the shoulders would reach 150 mm from the axis; the face stays within the head
    axis = np.asarray(acq["range_scan"]["axis_xy_mm"])
    assert np.hypot(*(p[:, :2] - axis).T).max() < 125.0
    assert abs(acq["range_scan"]["face_direction_deg"]) < 15.0  # the face looks to -y


@pytest.mark.slow
def test_automatic_landmarks_lie_within_3_mm_of_the_hand_placed_ones(vhf_runs):
    acq = json.loads((vhf_runs["model"] / "acquisition.json").read_text())
    lms = acq["landmarks"]
    err = {k: float(np.linalg.norm(np.subtract(lms[k]["position"], REFERENCE[k])))
           for k in PROFILE}
    assert all(lms[k]["source"] == "auto" for k in PROFILE)
    assert max(err.values()) < 3.0, err
    # the nose tip is cut by the field of view: said, and the landmark marked less sure
    assert lms["pronasale"]["certainty"].startswith("low")
    assert any("nose tip is cut" in w for w in acq["warnings"])
    assert not any("implausible" in w for w in acq["warnings"])


@pytest.mark.slow
def test_every_template_muscle_is_placed_and_every_emotion_moves_the_face(vhf_runs):
    from pipeline.facs import EMOTIONS
    from pipeline.muscles import load_template

    model = vhf_runs["model"]
    placed = json.loads((model / "muscles.json").read_text())["muscle"]
    names = {f"{m['name']}_{m['side']}" if m.get("side") else m["name"] for m in placed}
    assert names == set(load_template().muscles)
    rest = polydata_to_arrays(read_vtp(model / "emotions" / "rest.vtp"))["points"]
    for e in EMOTIONS:
        pts = polydata_to_arrays(read_vtp(model / "emotions" / f"{e}.vtp"))["points"]
        assert np.linalg.norm(pts - rest, axis=1).max() > 1.0, e
    run = json.loads((model / "run.json").read_text())
    assert run["seconds"]["total"] > 0


@pytest.mark.slow
def test_a_mandible_cut_is_proposed_and_cuts_the_jaw(vhf_runs, vhf_path):
    from pipeline.acquisition import read_mandible_cut

    model = vhf_runs["model"]
    acq = json.loads((model / "acquisition.json").read_text())
    assert acq["skull"]["mandible_from"] == "none"
    assert any("mandible_cut_proposed.json" in w for w in acq["warnings"])
    lms = {k: d["position"] for k, d in acq["landmarks"].items()}
    cut = read_mandible_cut(model / "mandible_cut_proposed.json", landmarks=lms)
    skull = polydata_to_arrays(read_vtp(model / "skull.vtp"))["points"]
    inside = cut.inside(skull)
    z_st = lms["stomion"][2]
    # the jaw's region: below the occlusal level, never the cranium above the nose
    assert inside.sum() > 1000
    assert skull[inside, 2].max() <= z_st + 3.0 + 1e-6
    assert not inside[skull[:, 2] > lms["nasion"][2]].any()
    # the bony chin (in front, under the stomion) is in it
    chin = (skull[:, 2] < z_st - 15) & (skull[:, 1] < lms["pogonion"][1] + 15)
    assert chin.any() and inside[chin].mean() > 0.9
    # the rami reach behind the front of the spine here: the body and each ramus beside
    # the spine, joined; the rami's back (80-94 mm behind the stomion, over 35 mm to the
    # side) in, the spine (the midline 85 mm and more behind) out
    doc = json.loads((model / "mandible_cut_proposed.json").read_text())
    assert len(doc["cut"]) == 3 and doc["found"]["jaw_vertices_left_out"] == 0
    back = -np.asarray(doc["cut"][0]["bounds"][0]["normal"])
    side = np.array([back[1], -back[0], 0.0])
    rel = skull - np.asarray(lms["stomion"])
    depth, lateral = rel @ back, rel @ side
    rami = (depth > 80) & (depth < 94) & (np.abs(lateral) > 35) & (rel[:, 2] < -5)
    spine = (depth > 85) & (np.abs(lateral) < 10) & (rel[:, 2] < 0)
    assert rami.sum() > 50 and spine.sum() > 200
    assert inside[rami].mean() > 0.9 and not inside[spine].any()


@pytest.mark.slow
def test_on_the_proposed_mandible_cut_gonion_is_found_and_condylion_named(vhf_runs):
    """The proposed cut keeps the jaw below the occlusal level: the angles and the lower
    rami, not the condyles. Gonion is found on both sides from the ramus border left in
    it, as a mirror pair at the back of the jaw, below the incisors and above menton
    (in the head frame: lateral, anterior, superior; this scan's figures: x +43/-45 mm,
    70 mm behind the lower incisor, 14 mm below it); condylion is missing, saying why."""
    from pipeline.acquisition import read_mandible_cut
    from pipeline.cephalometry import detect_hard_landmarks

    model = vhf_runs["model"]
    acq = json.loads((model / "acquisition.json").read_text())
    lms = {k: d["position"] for k, d in acq["landmarks"].items()}
    cut = read_mandible_cut(model / "mandible_cut_proposed.json", landmarks=lms)
    skull = polydata_to_arrays(read_vtp(model / "skull.vtp"))
    h = detect_hard_landmarks(skull["points"], skull["triangles"],
                              cut.inside(skull["points"]).astype(int), soft_landmarks=lms)
    loc = {k: h.frame.local(h.points[k])[0] for k in ("gonion_l", "gonion_r",
                                                      "lower_incisor", "bony_menton")}
    gl, gr = loc["gonion_l"], loc["gonion_r"]
    assert abs(gl[0] + gr[0]) < 6.0 and np.abs(gl[1:] - gr[1:]).max() < 6.0, (gl, gr)
    for g in (gl, gr):
        assert 35.0 < abs(g[0]) < 60.0
        assert 50.0 < loc["lower_incisor"][1] - g[1] < 90.0
        assert loc["lower_incisor"][2] - g[2] > 5.0 and g[2] - loc["bony_menton"][2] > 20.0
    for side in ("l", "r"):
        assert "cut below the condyles" in h.missing[f"condylion_{side}"]


@pytest.mark.slow
def test_no_identity_tag_of_the_headers_reaches_any_output(vhf_runs, vhf_path):
    import pydicom

    ds = pydicom.dcmread(vhf_path / "vhf.1600.dcm", stop_before_pixels=True)
    tags = [str(ds.get(k, "")).strip() for k in ("PatientName", "PatientID", "PatientBirthDate")]
    tags = [t for t in tags if len(t) >= 3]
    assert len(tags) == 3, "the headers hold placeholder identity tags to look for"
    files = [f for f in vhf_runs["model"].rglob("*") if f.is_file()]
    assert len(files) > 15
    # long tags cannot occur by chance in compressed bytes: every byte of every file
    long = [t.encode() for t in tags if len(t) >= 8]
    assert long
    for f in files:
        blob = f.read_bytes()
        assert not any(n in blob for n in long), f.name
    # every tag in every text, in every VTK file's strings (field data, array names)
    # decoded, and in what the runs printed
    for f in files:
        if f.suffix in (".json", ".csv", ".toml", ".pvd", ".txt"):
            text = f.read_text()
        elif f.suffix in (".vtp", ".vti"):
            text = _vtk_strings(f)
        else:
            continue
        for t in tags:
            assert t not in text and t.replace("^", " ") not in text, (f.name, t)
    for t in tags:
        assert t not in vhf_runs["log"]


def _vtk_strings(path: Path) -> str:
    """All strings a VTK XML file holds once read: field data (string and char arrays)
    and the names of its arrays."""
    from vtkmodules.vtkIOXML import vtkXMLImageDataReader, vtkXMLPolyDataReader

    r = vtkXMLPolyDataReader() if path.suffix == ".vtp" else vtkXMLImageDataReader()
    r.SetFileName(str(path))
    r.Update()
    data = r.GetOutput()
    out = []
    fd = data.GetFieldData()
    for i in range(fd.GetNumberOfArrays()):
        arr = fd.GetAbstractArray(i)
        out.append(arr.GetName() or "")
        if arr.IsA("vtkStringArray"):
            out += [arr.GetValue(j) for j in range(arr.GetNumberOfValues())]
        elif arr.GetDataTypeAsString() in ("char", "signed char", "unsigned char"):
            from vtkmodules.util.numpy_support import vtk_to_numpy

            out.append(bytes(vtk_to_numpy(arr).astype(np.uint8)).decode("utf-8", "replace"))
    for attrs in (data.GetPointData(), data.GetCellData()):
        out += [attrs.GetArrayName(i) or "" for i in range(attrs.GetNumberOfArrays())]
    return "\n".join(out)


@pytest.mark.slow
@pytest.mark.parametrize("plan, says", [
    ("lefort1_advancement", "segment 'maxilla' holds both jaws (upper incisor and lower_incisor"),
    ("mandibular_advancement_5mm", "osteotomy 'bsso' cuts the mandible"),
])
def test_a_jaw_osteotomy_on_a_skull_without_its_mandible_cut_is_refused(vhf_runs, tmp_path,
                                                                         plan, says):
    """Without --mandible-cut vhf's jaws are one piece: a Le Fort I cut would take the chin
    with the maxilla (and move the lower lip with it); the plan is refused, naming the fix."""
    import subprocess
    import sys

    out = tmp_path / "out"
    proc = subprocess.run([sys.executable, "-m", "pipeline.cli", "surgery", str(vhf_runs["model"]),
                           plan, "-o", str(out), "--no-library", "--no-pictures", "-q"],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 2, proc.stderr[-2000:]
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and says in lines[0] and "--mandible-cut" in lines[0], proc.stderr
    assert not out.exists()
