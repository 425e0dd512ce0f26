"""The surgeon's model workflow in real ParaView 5.11: open a model (File > Open of its
model.facefem), expression sliders, save an expression, screenshots, ``facefem paraview``.

The model is the README script's (tests/conftest.py: readme_run, built once per session).
pvpython writes the proxies' outputs with VTK's own writers; the test compares them with
the core in this process. An ``ERR|`` line in pvpython's output fails a test: exceptions
inside RequestData do not change pvpython's exit code.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from support.paraview import HEADER, run_script

from pipeline.facs import AULibrary, read_expression_file
from pipeline.io import polydata_to_arrays, read_vtp
from pipeline.model import MANIFEST, read_model
from tests.conftest import require

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[2]

EDITOR = HEADER + """
d = sys.argv[3]
r = FaceFEMmodelreader(FileName=sys.argv[2])
r.UpdatePipeline()
mb = servermanager.Fetch(r)
out["blocks"] = [mb.GetMetaData(i).Get(mb.NAME()) for i in range(mb.GetNumberOfBlocks())]
out["points"] = {n: mb.GetBlock(i).GetNumberOfPoints() for i, n in enumerate(out["blocks"])}
e = FaceFEMexpressioneditor(Input=r)
out["sliders"] = [p for p in e.ListProperties() if p.startswith("AU") or p == "Happiness"]
e.AU12L = 1.0
save(e, d + "/au12l.vtp")
e.AU12L = 0.4
e.Happiness = 0.5
e.SaveAs = d + "/mine.json"
e.SaveExpression()
save(e, d + "/mine.vtp")
e2 = FaceFEMexpressioneditor(Input=r, ExpressionFile=d + "/mine.json", AU26=0.5)
save(e2, d + "/loaded.vtp")
print("RESULT" + json.dumps(out))
"""

SCREENSHOTS = HEADER + """
d = sys.argv[3]
r = FaceFEMmodelreader(FileName=sys.argv[2])
e = FaceFEMexpressioneditor(Input=r)
v = CreateView("RenderView")
v.ViewSize = [480, 560]
v.OrientationAxesVisibility = 0
disp = Show(e, v)
ColorBy(disp, ("POINTS", "displacement_total"))
lut = GetColorTransferFunction("displacement_total")
lut.ApplyPreset("Viridis (matplotlib)", True)
lut.RescaleTransferFunction(0.0, 4.0)
disp.SetScalarBarVisibility(v, True)
b = servermanager.Fetch(e).GetBounds()
c = [(b[0] + b[1]) / 2, (b[2] + b[3]) / 2, (b[4] + b[5]) / 2]
v.CameraPosition = [c[0], c[1] - 600.0, c[2]]  # LPS: the face looks along -y
v.CameraFocalPoint = c
v.CameraViewUp = [0, 0, 1]
ResetCamera(v)
Render(v)
SaveScreenshot(d + "/rest.png", v, ImageResolution=[480, 560])
e.AU12L = 1.0
e.AU12R = 1.0
Render(v)
SaveScreenshot(d + "/smile.png", v, ImageResolution=[480, 560])
Hide(e, v)
s = FaceFEMlivesurgery(Input=r, Osteotomies="bsso")
sd = Show(OutputPort(s, 0), v)
ColorBy(sd, ("POINTS", "displacement_total"))
lut2 = GetColorTransferFunction("displacement_total")
lut2.RescaleTransferFunction(0.0, 5.0)
sd.SetScalarBarVisibility(v, True)
v.CameraPosition = [c[0] - 600.0, c[1], c[2]]  # the right profile (LPS: +x is left)
v.CameraFocalPoint = c
v.CameraViewUp = [0, 0, 1]
ResetCamera(v)
Render(v)
SaveScreenshot(d + "/live_rest.png", v, ImageResolution=[480, 560])
s.MandibleBodyTy = -5.0
Render(v)
SaveScreenshot(d + "/live_advanced.png", v, ImageResolution=[480, 560])
print("RESULT" + json.dumps({"ok": True}))
"""


def _run(script, tmp_path, *args, xvfb=False):
    return run_script(script, tmp_path, *args, xvfb=xvfb)[0]


@pytest.fixture(scope="module")
def model(readme_run):
    work, _ = readme_run
    folder = work / "my_model"
    assert (folder / MANIFEST).is_file()  # facefem run writes the manifest
    return folder


def _points(path):
    return polydata_to_arrays(read_vtp(path))["points"]


def test_the_model_opens_and_the_sliders_compose_as_the_library_says(model, tmp_path):
    out = _run(EDITOR, tmp_path, model / MANIFEST, tmp_path)
    assert out["blocks"] == ["face", "skull", "springs", "muscles"]
    face = polydata_to_arrays(read_vtp(model / "face.vtp"))
    assert out["points"]["face"] == len(face["points"])
    assert out["points"]["skull"] == len(polydata_to_arrays(read_vtp(model / "skull.vtp"))["points"])
    assert {"AU12L", "AU12R", "AU1L", "AU46R", "AU26", "Happiness"} <= set(out["sliders"])
    assert "AU26L" not in out["sliders"]  # the jaw drop has no sides
    lib = AULibrary.load(model / "au_library.fau")
    got = _points(tmp_path / "au12l.vtp")
    np.testing.assert_allclose(got, lib.compose({"12L": 1.0}), atol=1e-5)
    # AU12L moves the left mouth corner as the library's AU12L field says; the right one
    # far less
    lms = read_model(model, parts=("face",)).landmarks
    field = lib.named_fields()["AU12L"]
    moved = {}
    for side in ("cheilion_l", "cheilion_r"):
        i = int(np.argmin(np.linalg.norm(lib.x0 - lms[side], axis=1)))
        np.testing.assert_allclose(got[i] - lib.x0[i], field[i], atol=1e-5)
        moved[side] = np.linalg.norm(got[i] - lib.x0[i])
    assert moved["cheilion_l"] > 1.0 and moved["cheilion_l"] > 3 * moved["cheilion_r"]


def test_an_expression_saved_in_paraview_is_what_facefem_express_composes(model, tmp_path):
    _run(EDITOR, tmp_path, model / MANIFEST, tmp_path)
    aus, emo = read_expression_file(tmp_path / "mine.json")
    assert aus == {"12L": 0.4} and emo == {"happiness": 0.5}
    lib = AULibrary.load(model / "au_library.fau")
    np.testing.assert_allclose(_points(tmp_path / "mine.vtp"),
                               lib.compose({"12L": 0.4}, {"happiness": 0.5}), atol=1e-5)
    proc = subprocess.run([sys.executable, "-m", "pipeline.cli", "express", str(model),
                           "--expression", str(tmp_path / "mine.json"), "-o",
                           str(tmp_path / "cli.vtp")], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    np.testing.assert_allclose(_points(tmp_path / "cli.vtp"), _points(tmp_path / "mine.vtp"),
                               atol=1e-5)
    # a loaded expression plus a slider
    np.testing.assert_allclose(_points(tmp_path / "loaded.vtp"),
                               lib.compose({"12L": 0.4, "26": 0.5}, {"happiness": 0.5}),
                               atol=1e-5)


def test_screenshots_show_the_face_and_change_with_a_slider(model, tmp_path):
    from PIL import Image

    _run(SCREENSHOTS, tmp_path, model / MANIFEST, tmp_path, xvfb=True)
    rest = np.asarray(Image.open(tmp_path / "rest.png").convert("RGB"), float)
    smile = np.asarray(Image.open(tmp_path / "smile.png").convert("RGB"), float)
    assert rest.shape == smile.shape == (560, 480, 3)
    background = np.median(np.concatenate([rest[:5].reshape(-1, 3), rest[-5:].reshape(-1, 3)]),
                           axis=0)
    face = np.linalg.norm(rest - background, axis=2) > 30
    assert 0.15 < face.mean() < 0.9  # the face fills the view, not a blank picture
    changed = np.linalg.norm(smile - rest, axis=2) > 30
    assert changed[face].mean() > 0.02  # the smile recolours the mouth region
    # the live surgery: the 5 mm advancement recolours the chin in the profile view
    before = np.asarray(Image.open(tmp_path / "live_rest.png").convert("RGB"), float)
    after = np.asarray(Image.open(tmp_path / "live_advanced.png").convert("RGB"), float)
    face = np.linalg.norm(before - background, axis=2) > 30
    assert 0.1 < face.mean() < 0.9
    assert (np.linalg.norm(after - before, axis=2) > 30)[face].mean() > 0.02
    keep = Path(os.environ.get("FACEFEM_SCREENSHOTS", ""))
    if keep.name:
        keep.mkdir(parents=True, exist_ok=True)
        for n in ("rest.png", "smile.png", "live_rest.png", "live_advanced.png"):
            shutil.copy(tmp_path / n, keep / n)


def test_facefem_paraview_starts_paraview_with_the_plugin_and_the_model(model, tmp_path):
    xr = shutil.which("xvfb-run")
    require("xvfb-run (Debian package xvfb) for ParaView's GUI", xr is not None)
    require("ParaView 5.11 (Debian package paraview)", shutil.which("paraview") is not None)
    result = tmp_path / "result.json"
    check = tmp_path / "check.py"
    check.write_text(f"""
import json, os
from paraview import servermanager
pxm = servermanager.ProxyManager()
out = {{"reader": pxm.GetPrototypeProxy("sources", "FaceFEMModelReader") is not None,
        "editor": pxm.GetPrototypeProxy("filters", "FaceFEMExpressionEditor") is not None}}
m = globals().get("facefem_model")
out["model_points"] = m.GetDataInformation().GetNumberOfPoints() if m is not None else 0
with open({str(result)!r}, "w") as fh:
    json.dump(out, fh)
os._exit(0)
""")
    env = {**os.environ, "HOME": str(tmp_path)}  # no user settings
    proc = subprocess.run([xr, "-a", sys.executable, "-m", "pipeline.cli", "paraview",
                           str(model), "--then", str(check)], capture_output=True, text=True,
                          timeout=300, env=env)
    assert result.is_file(), proc.stdout + proc.stderr
    out = json.loads(result.read_text())
    assert out["reader"] and out["editor"]
    assert out["model_points"] > 0
    assert "ERR|" not in proc.stdout + proc.stderr


def test_facefem_paraview_without_paraview_says_how_to_install_it(tmp_path):
    env = {**os.environ, "PATH": str(tmp_path)}  # no paraview on it
    proc = subprocess.run([sys.executable, "-m", "pipeline.cli", "paraview"],
                          capture_output=True, text=True, env=env)
    assert proc.returncode == 2
    assert "ParaView is not installed" in proc.stderr and "apt install paraview" in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1


def test_facefem_paraview_refuses_a_folder_that_is_not_a_model(tmp_path):
    require("ParaView 5.11 (Debian package paraview)", shutil.which("paraview") is not None)
    proc = subprocess.run([sys.executable, "-m", "pipeline.cli", "paraview", str(tmp_path),
                           "--print-command"], capture_output=True, text=True)
    assert proc.returncode == 2
    assert "is not a FaceFEM model folder" in proc.stderr


BUILD = HEADER + """
d = sys.argv[2]
r = FaceFEMvolumereader(FileName=d + "/phantom/ct.nrrd")
m = FaceFEMmodel(Input=r, OutputFolder=d + "/pv_model", LabelsFile=d + "/phantom/labels.nrrd",
                 CondylarAxisFile=d + "/phantom/truth.json", Vertices=3000)
alg = m.GetClientSideObject()
seen = []
alg.AddObserver("ProgressEvent", lambda o, e: seen.append((o.GetProgress(), o.GetProgressText())))
m.UpdatePipeline()
mb = servermanager.Fetch(m)
out["blocks"] = [mb.GetMetaData(i).Get(mb.NAME()) for i in range(mb.GetNumberOfBlocks())]
out["progress"] = seen
print("RESULT" + json.dumps(out))
"""


def test_the_model_filter_builds_the_phantom_model_as_facefem_run_does(tmp_path):
    from sample_volumes import make_phantom, write_phantom

    write_phantom(make_phantom("small", seed=0), tmp_path / "phantom")
    out = _run(BUILD, tmp_path, tmp_path)
    assert out["blocks"] == ["face", "skull", "springs", "muscles"]
    # ParaView's progress bar moved through the stages, forwards
    fractions = [f for f, _ in out["progress"]]
    texts = {t for _, t in out["progress"] if t}
    assert len(fractions) > 10 and fractions == sorted(fractions) and fractions[-1] >= 0.99
    assert any("tissue" in t for t in texts) and any("AU library" in t for t in texts)
    pv = tmp_path / "pv_model"
    assert (pv / MANIFEST).is_file() and (pv / "au_library.fau").is_file()
    # the same job on the command line (numpy 2 / VTK 9.7 here, ParaView's 1.24 / 9.2 there)
    ph = tmp_path / "phantom"
    proc = subprocess.run([sys.executable, "-m", "pipeline.cli", "run", str(ph / "ct.nrrd"),
                           "-o", str(tmp_path / "cli_model"), "--labels", str(ph / "labels.nrrd"),
                           "--condylar-axis", str(ph / "truth.json"), "--vertices", "3000", "-q"],
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    a, b = read_model(pv), read_model(tmp_path / "cli_model")
    # the full-resolution face depends only on the range image: equal to rounding; the
    # reduction to 3000 vertices picks the same count (its Delaunay steps may flip a few
    # co-circular diagonals between the two numpy/scipy versions, see test_paraview_plugin)
    full_a = polydata_to_arrays(read_vtp(pv / "face_full.vtp"))["points"]
    full_b = polydata_to_arrays(read_vtp(tmp_path / "cli_model" / "face_full.vtp"))["points"]
    np.testing.assert_allclose(full_a, full_b, atol=1e-9, rtol=0)
    assert abs(a.face.n_points - b.face.n_points) <= 0.01 * b.face.n_points
    for name, p in b.landmarks.items():
        assert np.linalg.norm(a.landmarks[name] - p) < 0.5, name
    assert a.condylar_axis == b.condylar_axis and a.has_mandible and b.has_mandible


POSTOP = HEADER + """
d = sys.argv[3]
s = FaceFEMsurgery(ModelFolder=sys.argv[2], Preset="mandibular_advancement_5mm")
e = FaceFEMexpressioneditor(Input=s, AU12L=1.0)
save(e, d + "/post_smile.vtp")
info = json.loads(servermanager.Fetch(e).GetFieldData().GetAbstractArray("expression").GetValue(0))
out["note"] = info.get("postoperative", "")
print("RESULT" + json.dumps(out))
"""


def test_sliders_on_the_post_operative_face_add_the_pre_operative_fields(model, tmp_path):
    from pipeline.surgery import run_surgery

    out = _run(POSTOP, tmp_path, model, tmp_path)
    assert out["note"].startswith("live: the post-operative rest face plus the pre-operative")
    res = run_surgery(model, "mandibular_advancement_5mm", tmp_path / "cli", pictures=False)
    post = res["result"].face_post
    lib = AULibrary.load(model / "au_library.fau")
    want = post + lib.named_fields()["AU12L"][: len(post)]
    np.testing.assert_allclose(_points(tmp_path / "post_smile.vtp"), want, atol=1e-5)


LIVE = HEADER + """
d = sys.argv[3]
r = FaceFEMmodelreader(FileName=sys.argv[2])
s = FaceFEMlivesurgery(Input=r, Osteotomies="bsso", MandibleBodyTy=-5.0)
save(s, d + "/live_preview.vtp")
out["info"] = json.loads(servermanager.Fetch(s).GetFieldData().GetAbstractArray("surgery")
                         .GetValue(0))
s.SaveAs = d + "/live_plan.toml"
s.SavePlan()
s.Exact = 1
save(s, d + "/live_exact.vtp")
s.Exact = 0
s.MandibleBodyTy = 0.0
s.MandibleBodyRx = 5.0
save(s, d + "/live_rot_preview.vtp")
s.Exact = 1
save(s, d + "/live_rot_exact.vtp")
s.Exact = 0
s.ChinTy = -3.0  # no chin without a genioplasty: a warning, not a failure
s.UpdatePipeline()
print("RESULT" + json.dumps(out))
"""


def test_live_surgery_in_paraview_matches_facefem_surgery_and_saves_its_plan(model, tmp_path):
    from pipeline.surgery import run_surgery

    out = _run(LIVE, tmp_path, model / MANIFEST, tmp_path)
    assert out["info"]["mode"] == "preview" and "mandible_body" in out["info"]["segments"]
    ref = run_surgery(model, "mandibular_advancement_5mm", tmp_path / "ref", pictures=False)
    want = ref["result"].face_post
    # a translation is exact in the preview; Exact is the full solve: both as facefem surgery
    np.testing.assert_allclose(_points(tmp_path / "live_preview.vtp"), want, atol=1e-9, rtol=0)
    np.testing.assert_allclose(_points(tmp_path / "live_exact.vtp"), want, atol=1e-9, rtol=0)
    # the saved plan reproduces it on the command line
    proc = subprocess.run([sys.executable, "-m", "pipeline.cli", "surgery", str(model),
                           str(tmp_path / "live_plan.toml"), "-o", str(tmp_path / "cli"),
                           "--no-library", "--no-pictures", "-q"], capture_output=True,
                          text=True)
    assert proc.returncode == 0, proc.stderr
    np.testing.assert_allclose(_points(tmp_path / "cli" / "face_post.vtp"), want, atol=1e-9,
                               rtol=0)
    # a 5 degree rotation: the preview composes the exact transforms, the full solve to
    # round-off (it moves the face: not a trivial agreement)
    rot = _points(tmp_path / "live_rot_preview.vtp")
    diff = np.linalg.norm(rot - _points(tmp_path / "live_rot_exact.vtp"), axis=1).max()
    assert diff < 1e-9 and np.abs(rot - _points(tmp_path / "live_preview.vtp")).max() > 0.1


POSTOP_EXACT = HEADER + """
d = sys.argv[3]
r = FaceFEMmodelreader(FileName=sys.argv[2])
s = FaceFEMlivesurgery(Input=r, Osteotomies="bsso", MandibleBodyTy=-5.0)
p = FaceFEMpostoperativemodel(Input=OutputPort(s, 0), OutputFolder=d + "/post")
alg = p.GetClientSideObject()
seen = []
alg.AddObserver("ProgressEvent", lambda o, e: seen.append(o.GetProgress()))
e = FaceFEMexpressioneditor(Input=p, AU12L=1.0)
save(e, d + "/post_exact_smile.vtp")
out["progress"] = seen
print("RESULT" + json.dumps(out))
"""


def test_the_exact_post_operative_smile_is_the_post_operative_librarys(model, tmp_path):
    out = _run(POSTOP_EXACT, tmp_path, model / MANIFEST, tmp_path)
    assert len(out["progress"]) > 5 and out["progress"][-1] >= 0.99
    post = tmp_path / "post"
    assert (post / "plan.toml").is_file() and (post / "model" / "au_library.fau").is_file()
    # the same on the command line: facefem surgery builds the post-operative library
    cli = tmp_path / "cli"
    for cmd in (["surgery", str(model), "mandibular_advancement_5mm", "-o", str(cli), "-q",
                 "--no-pictures"],
                ["express", str(cli / "model"), "--au", "12L=1", "-o", str(tmp_path / "x.vtp"),
                 "-q"]):
        proc = subprocess.run([sys.executable, "-m", "pipeline.cli", *cmd], capture_output=True,
                              text=True)
        assert proc.returncode == 0, proc.stderr
    np.testing.assert_allclose(_points(tmp_path / "post_exact_smile.vtp"),
                               _points(tmp_path / "x.vtp"), atol=1e-4)
    # and it is not the live approximation: the post-operative fields differ from the
    # pre-operative ones (the muscles moved with the mandible)
    pre = AULibrary.load(model / "au_library.fau").named_fields()["AU12L"]
    postf = AULibrary.load(post / "model" / "au_library.fau").named_fields()["AU12L"]
    assert np.abs(postf - pre).max() > 1e-3


BAD = HEADER + """
d = sys.argv[2]
r = FaceFEMmodelreader(FileName=d + "/not_a_model")
r.UpdatePipeline()
out["reader_blocks"] = r.GetDataInformation().GetNumberOfPoints()
r2 = FaceFEMmodelreader(FileName=d + "/no_library/model.facefem")
e = FaceFEMexpressioneditor(Input=r2, AU12L=1.0)
e.UpdatePipeline()
out["editor_points"] = e.GetDataInformation().GetNumberOfPoints()
r3 = FaceFEMmodelreader(FileName=sys.argv[3])
s = FaceFEMlivesurgery(Input=r3, PlanFile=d + "/bad_plan.toml")
s.UpdatePipeline()
out["plan_points"] = s.GetDataInformation().GetNumberOfPoints()
s2 = FaceFEMlivesurgery(Input=r3, Osteotomies="none", MandibleRx=9.0)
s2.UpdatePipeline()
out["far_points"] = s2.GetDataInformation().GetNumberOfPoints()
print("RESULT" + json.dumps(out))
"""


def test_bad_input_in_paraview_is_one_clear_line_and_writes_nothing(model, tmp_path):
    (tmp_path / "not_a_model").mkdir()
    bare = tmp_path / "no_library"
    shutil.copytree(model, bare, ignore=shutil.ignore_patterns("au_library.*", "emotions"))
    (tmp_path / "bad_plan.toml").write_text(
        'name = "bad"\nosteotomies = ["lefort1"]\n\n[[move]]\nsegment = "maxila"\n'
        "translation_mm = [0.0, -3.0, 0.0]\n")
    before = sorted(p.name for p in tmp_path.rglob("*"))
    out, err = run_script(BAD, tmp_path, tmp_path, model / MANIFEST, allow_errors=True)
    assert "Traceback" not in err
    assert f"{tmp_path / 'not_a_model'} is not a FaceFEM model folder" in err
    assert out["reader_blocks"] == 0
    assert "has no AU library (au_library.fau): build it with facefem library MODEL" in err
    assert out["editor_points"] == 0
    assert "maxila" in err and "maxilla" in err  # the unknown segment, and the suggestion
    assert out["plan_points"] == 0
    # beyond the linear unit fields' range (9 degrees of the jaw): the preview, exact, no
    # warning about it
    assert "linear range" not in err
    assert out["far_points"] > 0
    assert {p.name for p in tmp_path.rglob("*")} - set(before) == {"script.py"}  # nothing else


DICOM = HEADER + """
r = FaceFEMvolumereader(FileName=sys.argv[2])
r.UpdatePipeline()
di = r.GetDataInformation()
out["extent"] = list(di.GetExtent())
out["bounds"] = list(di.GetBounds())
md = servermanager.Fetch(r).GetFieldData().GetAbstractArray("facefem_metadata")
out["metadata"] = md.GetValue(0) if md is not None else ""
print("RESULT" + json.dumps(out))
"""


def test_the_volume_reader_opens_a_dicom_folder_without_identity_tags(tmp_path):
    from pipeline.io import read_volume
    from tests.conftest import SHARED

    vhf = SHARED / "real_volumes" / "vhf_head"
    require(f"the real DICOM head CT at {vhf}", vhf.is_dir())
    out = _run(DICOM, tmp_path, vhf)
    vol = read_volume(vhf)
    nz, ny, nx = vol.array.shape
    assert out["extent"] == [0, nx - 1, 0, ny - 1, 0, nz - 1]
    for tag in ("Eve", "000-000-001", "20050101"):  # vhf_head's placeholder identity
        assert tag not in out["metadata"]


PATIENT_BUILD = HEADER + """
d = sys.argv[3]
r = FaceFEMvolumereader(FileName=sys.argv[2])
save(r, d + "/volume.vti")
m = FaceFEMmodel(Input=r, OutputFolder=d + "/pv_model", LabelsFile=sys.argv[4],
                 CondylarAxisFile=sys.argv[5], Vertices=3000)
m.UpdatePipeline()
save(m, d + "/model_blocks.vtm")
mr = FaceFEMmodelreader(FileName=d + "/pv_model/model.facefem")
e = FaceFEMexpressioneditor(Input=mr, AU12L=1.0)
save(e, d + "/smile.vtp")
e.SaveAs = d + "/smile.json"
e.SaveExpression()
s = FaceFEMlivesurgery(Input=mr, Osteotomies="lefort1")
save(OutputPort(s, 0), d + "/live_face.vtp")
print("RESULT" + json.dumps(out))
"""


def test_no_planted_identity_value_reaches_what_paraview_writes(tmp_path):
    """Issue #19, 5: a DICOM series with planted identity tags (support.report) through
    ParaView: the volume reader's output, the model filter's folder and blocks, an
    expression and the live surgery's face, saved from ParaView; none holds a value."""
    from support.report import PATIENT, leaks, plant_private_tag, scan_outputs

    from pipeline.io import write_dicom_series
    from sample_volumes import make_phantom, write_phantom

    ph = make_phantom("small", seed=0)
    written = write_phantom(ph, tmp_path / "phantom")
    dicom = tmp_path / "Doe_Jane_8675309" / "CT"
    write_dicom_series(ph.ct, dicom, extra_tags=PATIENT)
    plant_private_tag(dicom)
    out = tmp_path / "pv"
    out.mkdir()
    _, printed = run_script(PATIENT_BUILD, tmp_path, dicom, out, written["labels"],
                            written["truth"])
    assert (out / "pv_model" / MANIFEST).is_file() and (out / "smile.json").is_file()
    assert (out / "live_face.vtp").is_file() and (out / "volume.vti").is_file()
    n, found = scan_outputs(out)
    assert n > 20 and not found, found[:20]
    assert not leaks(printed.replace(str(dicom), "<input>")), leaks(printed)
