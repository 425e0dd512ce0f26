"""What a real head CT brings that the phantom does not: neck and shoulders below the head,
a reconstruction field of view that cuts the nose, a strap on the skin, closed lips, a
tucked chin; and volumes with no head at all."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.acquisition import (
    FaceGrid,
    RangeImage,
    cast_rays,
    head_extent,
    proposed_mandible_cut,
    range_scan,
    read_mandible_cut,
    reconstructed_region,
    remove_straps,
)
from pipeline.acquisition._landmarks import _check_plausible, _menton
from pipeline.acquisition._stages import _drop_body_below_neck
from pipeline.errors import GeometryError
from pipeline.io import Volume


def _discs(radii_mm, spacing=(1.0, 1.0, 2.0), n=300):
    yy, xx = np.mgrid[0:n, 0:n]
    r = np.hypot(yy - n / 2, xx - n / 2) * spacing[0]
    return np.stack([r <= rad for rad in radii_mm])


def test_head_extent_finds_the_neck_above_the_shoulders():
    # shoulders (120 mm) 40 mm tall, a neck (55 mm) 60 mm, a head (85 mm) 160 mm, a crown
    radii = [120] * 20 + [55] * 30 + [85] * 80 + list(np.linspace(80, 20, 15))
    ext = head_extent(_discs(radii), (1.0, 1.0, 2.0))
    assert ext["shoulders"] and 20 <= ext["k_neck"] < 50  # a slice of the neck
    assert ext["k_hi"] == len(radii) - 1
    assert ext["body_below_area_mm2"] > 4 * ext["neck_area_mm2"]


def test_head_extent_without_shoulders_keeps_every_slice():
    radii = [55] * 30 + [85] * 80 + list(np.linspace(80, 20, 15))  # neck and head only
    ext = head_extent(_discs(radii), (1.0, 1.0, 2.0))
    assert not ext["shoulders"] and ext["k_neck"] is None and ext["k_lo"] == 0
    # a narrow end of a short volume is no neck: 40 mm of "head" above a 20 mm waist
    ext = head_extent(_discs([120] * 10 + [30] * 5 + [85] * 20), (1.0, 1.0, 2.0))
    assert not ext["shoulders"]


def _ct(a):
    return Volume(np.asarray(a, np.int16), spacing=(1.0, 1.0, 1.0), origin=(0.0, 0.0, 0.0),
                  units="HU", modality="CT")


@pytest.mark.parametrize("kind", ["slab", "foot"])
def test_a_volume_with_no_head_stops_in_the_range_scan(kind):
    sh = (120, 300, 200)
    zz, yy, xx = np.mgrid[0 : sh[0], 0 : sh[1], 0 : sh[2]].astype(float)
    a = np.full(sh, -1000.0)
    if kind == "slab":  # a 30 mm plate
        a[40:70, 20:280, 20:180] = 40.0
        why = "is 30 mm tall"
    else:  # a foot-sized ellipsoid: 250 x 80 x 70 mm
        a[((xx - 100) / 40) ** 2 + ((yy - 150) / 125) ** 2 + ((zz - 60) / 35) ** 2 <= 1] = 40.0
        why = "times as long as it is broad"
    with pytest.raises(GeometryError, match=f"no head found: .*{why}"):
        range_scan(_ct(a))


def _padded_head(noisy_air: bool):
    rng = np.random.default_rng(0)
    sh = (40, 120, 120)
    a = np.full(sh, -1000.0)
    if noisy_air:  # air in the field of view: noisy, above the padding value
        a = np.clip(a + 40 + rng.normal(0, 15, sh), -1020, None)
    yy, xx = np.mgrid[0:120, 0:120]
    a[:, (yy - 60) ** 2 + (xx - 60) ** 2 <= 40**2] = 40.0
    fov = np.ones(sh, bool)
    fov[:, :25, :] = False  # the reconstruction square ends at y = 25: it cuts the head
    a[~fov] = -1024.0
    return a.astype(np.int16), fov


def test_reconstructed_region_is_the_field_of_view_where_the_scanner_padded():
    a, fov = _padded_head(noisy_air=True)
    v = _ct(a)
    img = (a.astype(np.float32) + 1000.0) / 1040.0
    got = reconstructed_region(v, img)
    assert got is not None and np.array_equal(got, fov)
    # a noise-free volume whose air is the minimum: the air is no padding
    clean = np.where(a > -500, 40, -1000).astype(np.int16)
    assert reconstructed_region(_ct(clean), (clean + 1000.0) / 1040.0) is None


def test_skin_at_the_field_of_view_edge_is_cut_not_skin():
    a, fov = _padded_head(noisy_air=True)
    img = np.clip((a.astype(np.float32) + 1000.0) / 1040.0, 0, None)
    edges = np.zeros(a.shape, bool)
    edges[:, 24:27, :] = True  # Canny sees the padding's edge as an edge
    yy, xx = np.mgrid[0:120, 0:120]
    ring = np.abs(np.hypot(yy - 60, xx - 60) - 40) < 1.5
    edges[:, ring] = True
    mask = img > 0.5
    ri = cast_rays(img, edges, mask, spacing=(1, 1, 1), origin=(0, 0, 0), axis=(60.0, 60.0),
                   n_theta=72, fov=fov)
    j_front = int(np.argmin(np.abs(ri.theta)))  # theta 0 looks to -y, into the cut
    j_back = int(np.argmin(np.abs(np.abs(ri.theta) - np.pi)))
    assert (ri.status[:, j_front] == 3).all()
    np.testing.assert_allclose(ri.range_mm[:, j_front], 60 - 25, atol=1.0)  # the data's end
    assert (ri.status[:, j_back] == 0).all()
    np.testing.assert_allclose(ri.range_mm[:, j_back], 40.0, atol=1.0)


def _cylinder_grid(r0=90.0, nz=121, nt=181):
    theta = np.linspace(-np.pi / 2, np.pi / 2, nt)
    z = np.arange(nz, dtype=float)
    r = np.full((nz, nt), r0) + 5 * np.cos(theta)[None, :]  # a smooth face
    return FaceGrid(r, theta, z, np.zeros((nz, nt), np.uint8), np.zeros(2), 0.0, r0)


def test_a_strap_along_the_cheek_is_taken_off_but_not_the_nose():
    g = _cylinder_grid()
    base = g.range_mm.copy()
    r = base.copy()
    arc = g.mean_radius * np.diff(g.theta)[0]
    j_cheek = int(np.argmin(np.abs(g.mean_radius * g.theta - 45.0)))
    j_nose = int(np.argmin(np.abs(g.theta)))
    half = max(1, int(round(1.5 / arc)))  # a 3 mm wide strap, 1.5 mm thick, 60 mm long
    r[20:80, j_cheek - half : j_cheek + half + 1] += 1.5
    r[20:80, j_nose - half : j_nose + half + 1] += 1.5  # a nasal dorsum of the same shape
    g_in = FaceGrid(r, g.theta, g.z, g.status.copy(), g.axis, 0.0, g.mean_radius)
    before = g_in.range_mm.copy()
    out, n = remove_straps(g_in)
    assert n > 0
    np.testing.assert_array_equal(g_in.range_mm, before)  # the input is not modified
    cheek = np.s_[20:80, j_cheek - half : j_cheek + half + 1]
    np.testing.assert_allclose(out.range_mm[cheek], base[cheek], atol=0.05)
    assert (out.status[cheek] == 2).all()
    nose = np.s_[20:80, j_nose - half : j_nose + half + 1]
    np.testing.assert_array_equal(out.range_mm[nose], r[nose])
    # a short ridge (a lid edge, 15 mm) stays
    r2 = base.copy()
    r2[40:55, j_cheek - half : j_cheek + half + 1] += 1.5
    _, n2 = remove_straps(FaceGrid(r2, g.theta, g.z, g.status, g.axis, 0.0, g.mean_radius))
    assert n2 == 0


def test_below_the_neck_the_shoulders_are_replaced_by_the_neck():
    nz, nt = 30, 90
    theta = np.linspace(-np.pi, np.pi, nt, endpoint=False)
    r = np.full((nz, nt), 70.0)
    shoulders = np.abs(theta) > np.radians(60)
    r[:8, shoulders] = 150.0  # the 8 slices under the neck reach the shoulders at the sides
    rep = RangeImage(r, theta, np.arange(nz, dtype=float), np.zeros(2), np.zeros((nz, nt),
                                                                                np.uint8))
    out = _drop_body_below_neck(rep, 10)
    np.testing.assert_array_equal(out.range_mm, np.full((nz, nt), 70.0))
    assert (out.status[:8, shoulders] == 1).all() and (out.status[:, ~shoulders] == 0).all()
    assert rep.range_mm[0, shoulders].max() == 150.0  # input kept


def test_menton_of_a_chin_tucked_onto_the_neck_is_the_crease():
    z = np.arange(0.0, 80.0, 1.0)
    # the profile (range) along z: neck at 88 out front, a crease at z = 20 (82 mm),
    # the chin to pogonion at z = 32 (92 mm)
    r = np.interp(z, [0, 10, 20, 32, 45, 80], [88, 88, 82, 92, 90, 90])
    k_pg = 32
    zm, rm = _menton(r, z, k_pg, 1.0)
    assert zm == pytest.approx(20.0) and rm == pytest.approx(82.0)


def test_implausible_mouth_corners_and_profile_order_are_dropped_with_a_warning():
    g = _cylinder_grid()

    def pt(u, z):
        th = u / g.mean_radius
        return [float(g.mean_radius * np.sin(th)), float(-g.mean_radius * np.cos(th)), z]

    warn, sure = [], {}
    out = {"stomion": pt(0, 50), "cheilion_l": pt(6, 50), "cheilion_r": pt(-10, 50),
           "pogonion": pt(0, 60)}  # corners 16 mm apart; pogonion above the stomion
    _check_plausible(out, g, warn, sure)
    assert set(out) == {"stomion"}
    assert any("cheilion_l, cheilion_r are implausible: mouth 16 mm wide" in w for w in warn)
    assert any("landmark pogonion is implausible" in w for w in warn)
    warn = []
    out = {"stomion": pt(0, 50), "cheilion_l": pt(24, 50), "cheilion_r": pt(-23, 50)}
    _check_plausible(out, g, warn, sure)
    assert {"cheilion_l", "cheilion_r"} <= set(out) and not warn


@pytest.mark.parametrize("theta_deg, back", [(0.0, [0, 1, 0]), (90.0, [-1, 0, 0])])
def test_proposed_mandible_cut_is_below_the_occlusion_and_in_front_of_the_spine(
        tmp_path, theta_deg, back):
    import json

    st = np.array([10.0, -80.0, -50.0])
    doc = proposed_mandible_cut({"stomion": {"position": st.tolist()}}, np.radians(theta_deg))
    path = tmp_path / "cut.json"
    path.write_text(json.dumps(doc))
    cut = read_mandible_cut(path, landmarks={"stomion": st.tolist()})
    back = np.asarray(back, float)
    fwd = -back
    inside = cut.inside(np.array([st + [0, 0, -20] + 5 * fwd,  # the chin
                                  st + [0, 0, -10] - 40 * fwd,  # the ramus, 40 mm back
                                  st + [0, 0, 10],  # the maxilla above the occlusion
                                  st + [0, 0, -20] - 60 * fwd]))  # the spine
    assert inside.tolist() == [True, True, False, False]


def test_a_skull_in_pieces_is_an_error():
    from pipeline.acquisition import skull_surface

    # six separate bone blocks of equal size: no piece is a skull
    a = np.full((60, 80, 80), -1000.0)
    for i in range(3):
        for j in range(2):
            a[20:40, 10 + 25 * j : 25 + 25 * j, 5 + 25 * i : 20 + 25 * i] = 1200.0
    with pytest.raises(GeometryError, match="the skull found is not one piece: .* 6 parts"):
        skull_surface(_ct(a), threshold=300.0)
