"""Tissue-stage outputs: springs.vtp, maps on face.vtp, the picture, atomicity, the adapter."""

from __future__ import annotations

import json

import numpy as np
import pytest
from PIL import Image

from pipeline import tissue
from pipeline.errors import GeometryError, InputError, VolumeReadError
from pipeline.io import polydata_from_arrays, polydata_to_arrays, read_vtp, write_volume, write_vtp

from ._synthetic import cylinder_head, cylinder_labels


def _folder(tmp_path, *, labels=True):
    face, skull = cylinder_head()
    d = tmp_path / "model"
    d.mkdir()
    write_vtp(face["points"], d / "face.vtp", triangles=face["triangles"],
              point_data=face["point_data"], field_data=face["field_data"])
    write_vtp(skull["points"], d / "skull.vtp", triangles=skull["triangles"],
              point_data=skull["point_data"])
    if labels:
        write_volume(cylinder_labels(), d / "labels.vti")
    return d, face, skull


def test_run_tissue_writes_springs_maps_and_picture(tmp_path):
    d, face, skull = _folder(tmp_path)
    out = tissue.run_tissue(d)
    m = out["model"]
    sp = polydata_to_arrays(read_vtp(d / "springs.vtp"))
    s = m.n_springs
    assert sp["lines"].shape == (s, 2)
    np.testing.assert_allclose(sp["points"][sp["lines"][:, 0]], m.point)
    np.testing.assert_allclose(sp["points"][sp["lines"][:, 1]], m.anchor)
    cd = sp["cell_data"]
    for name in ("k", "rest_length", "segment", "kind", "node", "composition", "l_fat", "rigid"):
        assert name in cd
    np.testing.assert_allclose(cd["k"], m.k)
    np.testing.assert_allclose(cd["rest_length"],
                               np.linalg.norm(m.anchor - m.point, axis=1))
    # the tissue runs add up to the length (the air column is the raw air, already filled
    # into its neighbouring tissue)
    np.testing.assert_allclose(cd["composition"][:, 1:].sum(axis=1), cd["rest_length"],
                               rtol=1e-9)
    info = json.loads((d / "tissue.json").read_text())
    assert info["counts"]["main"] == len(face["points"])
    # the maps on face.vtp
    fa = polydata_to_arrays(read_vtp(d / "face.vtp"))
    np.testing.assert_allclose(fa["cell_data"]["alpha"], m.alpha)
    np.testing.assert_allclose(fa["cell_data"]["beta"], m.beta)
    np.testing.assert_array_equal(fa["point_data"]["boundary"].astype(bool), m.boundary)
    np.testing.assert_allclose(fa["point_data"]["tissue_stiffness"], m.node_stiffness())
    np.testing.assert_allclose(fa["point_data"]["u"], face["point_data"]["u"])  # kept
    # the picture: one pixel per mm over the (u, v) box, stiffness varies little on a cylinder
    img = np.asarray(Image.open(d / "stiffness.png"))
    u, v = face["point_data"]["u"], face["point_data"]["v"]
    assert img.shape[:2] == (round(np.ptp(v)) + 1, round(np.ptp(u)) + 1)
    assert (img[..., 3] == 255).all()  # the mesh covers its whole (u, v) box


def test_stiffness_picture_follows_k(tmp_path):
    face, skull = cylinder_head()
    m = tissue.build_tissue_model(face, skull, cylinder_labels())
    surf = tissue.as_surface(face, "face")
    canvas = tissue.UVCanvas.for_uv(surf.uv, (33, 45))
    img = tissue.stiffness_image(m, surf, canvas)
    # at a pixel centred on a node the interpolated image equals that node's main k / A
    k = m.node_values(m.k / m.area)
    r, c = tissue.uv_to_pixel(surf.uv[:, 0], surf.uv[:, 1], canvas.extent, canvas.shape)
    on = (np.abs(r - np.round(r)) < 1e-9) & (np.abs(c - np.round(c)) < 1e-9)
    assert on.sum() >= 4
    np.testing.assert_allclose(img[np.round(r[on]).astype(int), np.round(c[on]).astype(int)],
                               k[on], rtol=1e-9)


def test_run_tissue_without_labels_uses_the_template(tmp_path):
    d, face, _ = _folder(tmp_path, labels=False)
    out = tissue.run_tissue(d)
    assert out["summary"]["parameters"]["stiffness_source"] == "template thicknesses"
    assert (out["model"].flags & tissue.FLAG_TEMPLATE).all()


def test_an_error_leaves_face_vtp_untouched(tmp_path):
    d, _, _ = _folder(tmp_path)
    before = (d / "face.vtp").read_bytes()
    Image.fromarray((np.zeros((5, 5, 3)) + [255, 0, 0]).astype(np.uint8)).save(tmp_path / "red.png")
    with pytest.raises(InputError, match="red.png"):
        tissue.run_tissue(d, maps={"boundary": tmp_path / "red.png"})
    assert (d / "face.vtp").read_bytes() == before
    assert not (d / "springs.vtp").exists()
    bad_table = tmp_path / "t.json"
    bad_table.write_text(json.dumps({"moduli_kpa": {"skin": 1, "fat": 1}}))
    with pytest.raises(InputError, match="missing class 'muscle'"):
        tissue.run_tissue(d, tissue_table=bad_table)
    assert (d / "face.vtp").read_bytes() == before


def test_missing_inputs_are_named(tmp_path):
    with pytest.raises(VolumeReadError, match="no such folder"):
        tissue.run_tissue(tmp_path / "nope")
    (tmp_path / "empty").mkdir()
    with pytest.raises(VolumeReadError, match="no face.vtp"):
        tissue.run_tissue(tmp_path / "empty")


def test_maps_in_the_folder_are_picked_up(tmp_path):
    d, face, _ = _folder(tmp_path)
    (d / "maps").mkdir()
    u = face["point_data"]["u"]
    canvas_w = round(np.ptp(u)) + 1
    img = np.zeros((81, canvas_w), np.uint8)
    img[:, : canvas_w // 2] = 255
    Image.fromarray(img).save(d / "maps" / "boundary.png")
    out = tissue.run_tissue(d)
    m = out["model"]
    mid = u.min() + (canvas_w // 2 - 0.5) * np.ptp(u) / (canvas_w - 1)
    np.testing.assert_array_equal(m.boundary, u < mid)


def test_the_vtk_adapter_matches_the_core(tmp_path):
    from pipeline.algorithms._vtk import run_algorithm
    from pipeline.algorithms.tissue import TissueModelFilter
    from pipeline.io import image_from_volume

    face, skull = cylinder_head()
    labels = cylinder_labels()
    fpoly = polydata_from_arrays(face["points"], triangles=face["triangles"],
                                 point_data=face["point_data"], field_data=face["field_data"])
    spoly = polydata_from_arrays(skull["points"], triangles=skull["triangles"],
                                 point_data=skull["point_data"])
    alg = TissueModelFilter()
    alg.SetInputDataObject(0, fpoly)
    alg.SetInputDataObject(1, spoly)
    alg.SetInputDataObject(2, image_from_volume(labels, name="labels"))
    springs = run_algorithm(alg, 0)
    face_out = run_algorithm(alg, 1)
    core = tissue.build_tissue_model(face, skull, labels)
    arr = polydata_to_arrays(springs)
    np.testing.assert_allclose(arr["cell_data"]["k"], core.k)
    fa = polydata_to_arrays(face_out)
    np.testing.assert_allclose(fa["cell_data"]["beta"], core.beta)
    assert fpoly.GetPointData().GetArray("boundary") is None  # the input is not modified
    # without labels: the template
    alg2 = TissueModelFilter()
    alg2.SetInputDataObject(0, fpoly)
    alg2.SetInputDataObject(1, spoly)
    arr2 = polydata_to_arrays(run_algorithm(alg2, 0))
    np.testing.assert_allclose(arr2["cell_data"]["k"], tissue.build_tissue_model(face, skull).k)
    # errors keep their type and message
    far = polydata_from_arrays(skull["points"] + [0, 500.0, 0], triangles=skull["triangles"])
    alg2.SetInputDataObject(1, far)
    with pytest.raises(GeometryError, match="face node"):
        run_algorithm(alg2, 0)


def test_the_command_line_summary_reports_the_counts(tmp_path):
    d, _, _ = _folder(tmp_path)
    out = tissue.run_tissue(d)
    text = "\n".join(tissue.describe_result(out))
    c = out["summary"]["counts"]
    assert f"springs       {c['springs']} ({c['main']} main, {c['strut']} strut)" in text
    assert f"{c['flagged']} flagged, {c['repaired']} repaired" in text
    for p in out["paths"].values():
        assert f"wrote         {p}" in text and p.is_file()
