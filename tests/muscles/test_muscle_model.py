"""Muscle force fields: the weights Theta1/Theta2, normalisation, direction, support."""

import numpy as np
import pytest

from pipeline import muscles as M
from pipeline.errors import GeometryError, InputError
from pipeline.model import Surface


def plane(n=61, size=60.0):
    """A flat skin z = 0 on [-size/2, size/2]^2, normals +z."""
    x = np.linspace(-size / 2, size / 2, n)
    xx, yy = np.meshgrid(x, x)
    pts = np.stack([xx.ravel(), yy.ravel(), np.zeros(n * n)], 1)
    idx = np.arange(n * n).reshape(n, n)
    a, b = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel()
    c, d = idx[1:, :-1].ravel(), idx[1:, 1:].ravel()
    tris = np.concatenate([np.stack([a, b, d], 1), np.stack([a, d, c], 1)])
    return Surface(pts, tris, pts[:, :2])


def linear(**kw):
    base = dict(name="m_l", base="m", side="l", type="linear",
                origin=np.array([-25.0, 0.0, -5.0]), insertion=np.array([5.0, 0.0, 0.0]),
                width=10.0, strength=2.0, fibres=9, force=2.0)
    base.update(kw)
    return M.Muscle(**base)


def test_theta1_analytic_values():
    e = np.array([-0.1, 0.0, 0.5, 1.0, 1.1, 1.2, 1.25])
    got = M.theta1(e, kappa=3.0, tau=0.2)
    want = [0.0, 0.0, np.sin(np.pi / 4) ** 3, 1.0, np.cos(np.pi / 4), 0.0, 0.0]
    np.testing.assert_allclose(got, want, atol=1e-12)
    # smaller kappa gives more influence along the fibre (seed sec. 3.1)
    assert M.theta1(0.5, 1.0, 0.2) > M.theta1(0.5, 4.0, 0.2)


def test_theta2_analytic_values():
    np.testing.assert_allclose(M.theta2([0.0, 0.5, -0.5, 1.0, 2.0]),
                               [1.0, np.cos(np.pi / 4), np.cos(np.pi / 4), 0.0, 0.0], atol=1e-12)


def test_linear_forces_sum_to_force_and_point_to_origin():
    s = plane()
    m = linear()
    f, w = M.muscle_forces(m, s, tangential=False, return_weights=True)
    mag = np.linalg.norm(f, axis=1)
    # fibres pulling at one node in slightly different directions add as vectors
    assert 0.99 * m.force < mag.sum() <= m.force * (1 + 1e-12)
    one = linear(fibres=1)
    f1 = M.muscle_forces(one, s, tangential=False)
    assert np.linalg.norm(f1, axis=1).sum() == pytest.approx(one.force, rel=1e-12)
    on = np.linalg.norm(f1, axis=1) > 0
    to_origin = one.origin[None] - s.points[on]
    cosang = np.sum(f1[on] * to_origin, 1) / (np.linalg.norm(f1[on], axis=1)
                                              * np.linalg.norm(to_origin, axis=1))
    np.testing.assert_allclose(cosang, 1.0, atol=1e-12)
    # with a fan of origins the pull stays within a few degrees of the central origin
    on = mag > 0
    to_origin = m.origin[None] - s.points[on]
    cosang = np.sum(f[on] * to_origin, 1) / (mag[on] * np.linalg.norm(to_origin, axis=1))
    assert cosang.min() > np.cos(np.radians(15))
    assert w.max() == pytest.approx(1.0)
    assert w.min() >= 0.0


def test_linear_support_is_bounded():
    s = plane()
    m = linear()
    f = M.muscle_forces(m, s)
    on = np.linalg.norm(f, axis=1) > 0
    p = s.points[on]
    # latitude: |y| < width / 2, plus the fan's divergence over the tail (2.5 mm x 1.25 / 30
    # spread per mm of fibre, over 5 mm: 0.21 mm); longitude: none behind the origin, a
    # tail of width / 2 beyond the insertion
    assert np.abs(p[:, 1]).max() < m.width / 2 + 0.25
    d = (m.insertion - m.origin) / m.length
    eps = (p - m.origin) @ d / m.length
    assert eps.min() > 0.0
    assert eps.max() < 1.0 + 0.5 * m.width / m.length
    # it does reach nodes near the insertion
    assert on[np.argmin(np.linalg.norm(s.points - m.insertion, axis=1))]


def test_tangential_forces_lie_in_the_skin():
    s = plane()
    f = M.muscle_forces(linear(fibres=1), s, tangential=True)
    g = M.muscle_forces(linear(fibres=1), s, tangential=False)
    assert np.abs(f[:, 2]).max() < 1e-14
    # same magnitudes, except the node straight above the origin (no tangential pull)
    above = np.all(np.isclose(s.points, [-25.0, 0, 0]), axis=1)
    np.testing.assert_allclose(np.linalg.norm(f, axis=1)[~above],
                               np.linalg.norm(g, axis=1)[~above], rtol=1e-12)
    assert np.linalg.norm(f[above]) == 0.0


def test_forces_are_linear_in_activation():
    s = plane()
    m = linear()
    np.testing.assert_allclose(M.muscle_forces(m, s, activation=0.3),
                               0.3 * M.muscle_forces(m, s), rtol=1e-13, atol=1e-16)


def test_kappa_moves_influence_to_the_insertion():
    s = plane()

    def centroid_eps(kappa):
        m = linear(strength=kappa)
        w = M.activation_area(m, s)
        d = (m.insertion - m.origin) / m.length
        return float(np.sum(w * ((s.points - m.origin) @ d)) / w.sum() / m.length)

    assert centroid_eps(1.0) < centroid_eps(2.0) < centroid_eps(6.0)


def test_fibres_cover_the_width():
    s = plane()
    fib = M.make_fibres(linear(fibres=50), s)
    assert fib.n == 50
    np.testing.assert_allclose(fib.insertions[:, 1].min(), -2.5, atol=1e-9)
    np.testing.assert_allclose(fib.insertions[:, 1].max(), 2.5, atol=1e-9)
    assert fib.half_width == pytest.approx(2.5)
    np.testing.assert_allclose(fib.insertions[:, 2], 0.0, atol=1e-12)  # snapped onto the skin


def sphincter(**kw):
    base = dict(name="s", base="s", side="m", type="sphincter", centre=np.array([0.0, 0, 0]),
                axes=np.array([[1.0, 0, 0], [0, 1.0, 0]]), semi_axes=np.array([20.0, 10.0]),
                strength=2.0, force=1.5, fibres=10)
    base.update(kw)
    return M.Muscle(**base)


def test_sphincter_pulls_to_centre_inside_its_ellipse():
    s = plane()
    m = sphincter()
    f = M.muscle_forces(m, s)
    mag = np.linalg.norm(f, axis=1)
    assert mag.sum() == pytest.approx(1.5, rel=1e-12)
    on = mag > 0
    p = s.points[on]
    cosang = -np.sum(f[on] * p, 1) / (mag[on] * np.linalg.norm(p, axis=1))
    np.testing.assert_allclose(cosang, 1.0, atol=1e-12)
    r = np.sqrt((p[:, 0] / 20) ** 2 + (p[:, 1] / 10) ** 2)
    assert r.max() < 1.35 and r.min() > 0


def test_sphincter_half():
    s = plane()
    f = M.muscle_forces(sphincter(side="l", half=True), s)
    on = np.linalg.norm(f, axis=1) > 0
    assert s.points[on, 0].min() >= 0


def test_no_node_in_area_is_a_geometry_error():
    s = plane()
    far = linear(origin=np.array([200.0, 0, -5]), insertion=np.array([230.0, 0, 0]))
    with pytest.raises(GeometryError, match="m_l: insertion .* not on the face"):
        M.muscle_forces(far, s)
    # with precomputed (unsnapped) fibres the empty activation area is caught too
    fib = M.make_fibres(far)
    with pytest.raises(GeometryError, match="m_l: no skin node"):
        M.muscle_forces(far, s, fibres=fib)


def test_non_finite_activation():
    with pytest.raises(InputError, match="activation"):
        M.muscle_forces(linear(), plane(), activation=float("nan"))


def test_phantom_muscles_pull_insertion_towards_origin(phantom, placed):
    face, bones = phantom["face"], phantom["bones"]
    for name, m in placed.items():
        if m.type != "linear":
            continue
        fib = M.make_fibres(m, face, bones.get(m.bone, name))
        f = M.muscle_forces(m, face, fibres=fib)
        near = np.linalg.norm(face.points - m.insertion, axis=1) < m.width / 2
        pull = f[near].sum(0)
        direction = (m.origin - m.insertion) / m.length
        # within the skin (the forces are tangential): insertion -> origin projected onto the
        # tangent plane at the insertion, e.g. the levator palpebrae's backward pull lifts the lid
        n = face.closest(m.insertion[None])[2][0]
        direction = direction - (direction @ n) * n
        direction /= np.linalg.norm(direction)
        # the net pull of the insertion region has a positive share along insertion -> origin
        assert pull @ direction > 0.5 * np.linalg.norm(pull), name


def test_fibres_made_together_equal_one_muscle_at_a_time(phantom, placed):
    # all muscles' closest-point searches at once: the same fibres to the bit
    face, bones = phantom["face"], phantom["bones"]
    linear_ = {n: m for n, m in placed.items() if m.type == "linear"}
    assert len({id(bones.get(m.bone, n)) for n, m in linear_.items()}) == 2  # skull, mandible
    many = M.make_fibres_many(linear_, face, {n: bones.get(m.bone, n)
                                              for n, m in linear_.items()})
    assert list(many) == list(linear_)
    for name, m in linear_.items():
        one = M.make_fibres(m, face, bones.get(m.bone, name))
        for field in ("origins", "insertions", "normals", "insertion_normals"):
            np.testing.assert_array_equal(getattr(many[name], field), getattr(one, field))
        assert many[name].half_width == one.half_width
    # the first muscle off its surface is named, as one at a time
    names = list(linear_)
    off = dict(linear_)
    for bad in (names[3], names[7]):
        m = linear_[bad]
        off[bad] = m.with_points(insertion=m.insertion + 40.0 * face.closest(
            m.insertion[None])[2][0])
    with pytest.raises(GeometryError, match=f"muscle {linear_[names[3]].name}: insertion"):
        M.make_fibres_many(off, face, {n: bones.get(m.bone, n) for n, m in off.items()})


def test_phantom_left_right_symmetry(phantom, placed):
    face, bones = phantom["face"], phantom["bones"]
    p = face.points
    mirror = np.array([-1.0, 1, 1])
    # vertex permutation of the mirror image (the phantom mesh is mirror-symmetric)
    from scipy.spatial import cKDTree

    d, perm = cKDTree(p).query(p * mirror)
    assert d.max() < 1e-6
    for base in ("zygomaticus_major", "frontalis_medial", "orbicularis_oris",
                 "orbicularis_oculi", "depressor_anguli_oris"):
        ml, mr = placed[f"{base}_l"], placed[f"{base}_r"]
        fl = M.muscle_forces(ml, face, skull=bones.get(ml.bone, ml.name))
        fr = M.muscle_forces(mr, face, skull=bones.get(mr.bone, mr.name))
        scale = np.abs(fl).max()
        np.testing.assert_allclose(fr[perm] * mirror, fl, atol=1e-6 * scale, err_msg=base)
        # and it vanishes on the other half of the face (outside its area)
        assert np.abs(fl[p[:, 0] < -5]).max() == 0.0, base


def test_preview_vtp_round_trip(tmp_path, phantom, placed):
    from pipeline.io import field_json, polydata_to_arrays, read_vtp

    face = phantom["face"]
    sel = {n: placed[n] for n in ("zygomaticus_major_l", "orbicularis_oris_l")}
    path = M.write_muscle_preview(tmp_path / "preview.vtp", sel, face, skull=phantom["bones"])
    poly = read_vtp(path)
    a = polydata_to_arrays(poly)
    pd = a["point_data"]
    n = face.n_points
    f = M.muscle_forces(sel["zygomaticus_major_l"], face,
                        skull=phantom["bones"].get("skull", "")) + \
        M.muscle_forces(sel["orbicularis_oris_l"], face)
    np.testing.assert_allclose(pd["force"][:n], f, atol=1e-12)
    assert set(pd) >= {"force", "activation", "activation_zygomaticus_major_l", "muscle_id"}
    assert 0.0 <= pd["activation"].min() and pd["activation"].max() == pytest.approx(1.0)
    assert len(a["lines"]) == 50 + 24  # 50 fibres, a half ring of 25 points
    assert field_json(poly, "muscles") == list(sel)


def test_point_loads_give_the_nodal_load_vector():
    from pipeline import fem

    s = plane(n=21)
    m = linear()
    uv, f = M.muscle_point_loads(m, s)
    nodal = M.muscle_forces(m, s)
    assert len(uv) == np.count_nonzero(np.any(nodal != 0, axis=1)) < s.n_points
    basis = fem.HCTBasis(fem.TriMesh(s.uv, s.triangles))
    a = fem.point_load_vector(basis, uv, f)
    b = fem.point_load_vector(basis, s.uv, nodal)
    np.testing.assert_allclose(a, b, atol=1e-15)
    # at vertices, the value DOFs carry exactly the nodal forces
    np.testing.assert_allclose(a[: s.n_points], nodal, atol=1e-15)


def _fibre_weights_reference(fibres, muscle, points, normals):
    """The plain per-fibre loop (module docstring, eq. 7-8) the vectorised code replaces."""
    from pipeline.muscles._model import _perp, _unit

    out = np.zeros((fibres.n, len(points)))
    for j in range(fibres.n):
        o, a = fibres.origins[j], fibres.insertions[j]
        length = float(np.linalg.norm(a - o))
        if length < 1e-9:
            continue
        d = (a - o) / length
        nj = _perp(d, fibres.normals[j])
        e = _unit(np.cross(d, nj))
        rel = points - o
        tail = (muscle.tail if muscle.tail is not None else 0.5 * muscle.width) / length
        w = M.theta1(rel @ d / length, muscle.strength, tail) * M.theta2(
            (rel @ e) / fibres.half_width)
        w = np.where(np.abs(rel @ nj) <= muscle.depth, w, 0.0)
        out[j] = np.where(normals @ fibres.insertion_normals[j] > 0, w, 0.0)
    return out


def test_fibre_weights_match_the_per_fibre_loop(phantom, placed):
    face, bones = phantom["face"], phantom["bones"]
    for name in ("zygomaticus_major_l", "frontalis_medial_r", "depressor_anguli_oris_l"):
        m = placed[name]
        fib = M.make_fibres(m, face, bones.get(m.bone, name))
        # one degenerate (zero-length) fibre carries no weight
        ori = fib.origins.copy()
        ori[0] = fib.insertions[0]
        fib = M.Fibres(ori, fib.insertions, fib.half_width, fib.normals,
                       fib.insertion_normals)
        want = _fibre_weights_reference(fib, m, face.points, face.normals)
        got = M.fibre_weights(fib, m, face.points, face.normals)
        assert np.count_nonzero(want) > 100 and not got[0].any()
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)


def test_muscle_fields_are_the_forces_at_full_contraction(phantom, placed):
    face, bones = phantom["face"], phantom["bones"]
    sel = {n: placed[n] for n in ("zygomaticus_major_l", "orbicularis_oris_l")
           if n in placed}
    assert len(sel) == 2
    fields = M.muscle_fields(sel, face, skull=bones)
    for name, m in sel.items():
        f, w = M.muscle_forces(m, face, fibres=fields[name].fibres, return_weights=True)
        np.testing.assert_array_equal(fields[name].forces, f)
        np.testing.assert_array_equal(fields[name].area, w)
    assert fields["orbicularis_oris_l"].fibres is None
    # the preview from precomputed fields is the preview computed from scratch
    acts = {"zygomaticus_major_l": 0.5, "orbicularis_oris_l": 1.0}
    a = M.muscle_preview_arrays(sel, face, activations=acts, skull=bones)
    b = M.muscle_preview_arrays(sel, face, activations=acts, skull=bones, fields=fields)
    for k, v in a["point_data"].items():
        np.testing.assert_allclose(b["point_data"][k], v, rtol=0, atol=1e-15, err_msg=k)
    np.testing.assert_array_equal(a["points"], b["points"])
