"""AULibrary on synthetic fields: composition (eq. 23), weights, files."""

import numpy as np
import pytest

from pipeline import facs as F
from pipeline.errors import FormatError, InputError


@pytest.fixture(scope="module")
def synthetic():
    facs = F.load_facs()
    units = ["AU1L", "AU1R", "AU2L", "AU2R", "AU4L", "AU4R", "AU6L", "AU6R", "AU12L", "AU12R",
             "AU26"]
    rng = np.random.default_rng(3)
    r = 200
    x0 = rng.normal(size=(r, 3)) * 50
    fields = rng.normal(size=(len(units), r, 3))
    w_h = facs.unit_weights(emotions={"happiness": 1.0}, units=units)
    happy = sum(v * fields[units.index(k)] for k, v in w_h.items())
    tris = np.stack([np.arange(r - 2), np.arange(1, r - 1), np.arange(2, r)], 1)
    lib = F.AULibrary(units + ["happiness"], x0, np.concatenate([fields, happy[None]]),
                      triangles=tris, facs=facs, nodal=np.concatenate([fields, happy[None]]),
                      meta={"note": "synthetic"})
    return lib, units, x0, fields


def test_compose_is_x0_plus_weighted_sum(synthetic):
    lib, units, x0, fields = synthetic
    got = lib.compose({"12": 0.8, "4L": 0.3, "26": 0.5})
    want = x0 + 0.8 * (fields[8] + fields[9]) + 0.3 * fields[4] + 0.5 * fields[10]
    assert got.dtype == np.float32 and got.shape == x0.shape
    np.testing.assert_allclose(got, want, rtol=0, atol=2e-5 * np.abs(want).max())
    np.testing.assert_allclose(lib.compose(), x0, atol=1e-4)  # no weights: the rest face


def test_sparse_and_dense_paths_agree(synthetic):
    lib, units, x0, fields = synthetic
    w = lib.weights({"12L": 0.7, "26": -0.4})  # 2 of 12 fields: the axpy path
    assert np.count_nonzero(w) == 2
    sparse = lib.compose_vector(w).copy()
    dense = (x0.reshape(-1) + w.astype(np.float64) @ lib.stack.astype(np.float64)).reshape(-1, 3)
    np.testing.assert_allclose(sparse, dense, atol=2e-5 * np.abs(dense).max())
    out = np.empty(3 * len(x0), np.float32)
    res = lib.compose_vector(w, out)
    assert np.shares_memory(res, out)  # the output buffer is reused, no allocation
    np.testing.assert_array_equal(res, sparse)


def test_emotion_field_equals_its_aus(synthetic):
    lib, *_ = synthetic
    a = lib.compose(emotions={"happiness": 0.7})
    b = lib.compose({"6": 0.7 * 0.6, "12": 0.7 * 1.0})
    np.testing.assert_allclose(a, b, atol=1e-4)
    np.testing.assert_allclose(lib.weights(emotions={"happiness": 1.0}, expand_emotions=True)
                               @ lib.stack, lib.field("happiness").reshape(-1), atol=1e-4)


def test_nodal_composition_is_exact(synthetic):
    lib, units, x0, fields = synthetic
    got = lib.compose_nodal({"12": 0.8, "AU1L": -0.2})
    np.testing.assert_allclose(got, 0.8 * (fields[8] + fields[9]) - 0.2 * fields[0],
                               rtol=1e-15, atol=1e-15)


def test_bad_names_and_weights(synthetic):
    lib, *_ = synthetic
    with pytest.raises(InputError, match="unknown action unit '113L'; did you mean 13"):
        lib.compose({"113L": 1.0})
    with pytest.raises(InputError, match="the library has no field for '13L'"):
        lib.compose({"13L": 1.0})
    with pytest.raises(InputError, match="the library has no field for '5'"):
        lib.compose({"5": 1.0})
    with pytest.raises(InputError, match="weight of '12' must be a finite number"):
        lib.compose({"12": float("nan")})
    with pytest.raises(InputError, match="unknown emotion 'joy'"):
        lib.compose(emotions={"joy": 1.0})
    with pytest.raises(InputError, match="weight vector must have shape"):
        lib.displacement(np.zeros(3))


def test_binary_file_round_trip_mmap(tmp_path, synthetic):
    lib, *_ = synthetic
    path = lib.save(tmp_path / "lib.fau", nodal="float64")
    for mmap in (True, False):
        back = F.AULibrary.load(path, mmap=mmap)
        assert back.names == lib.names
        np.testing.assert_array_equal(back.stack, lib.stack)
        np.testing.assert_array_equal(back.x0, lib.x0)
        np.testing.assert_array_equal(back.triangles, lib.triangles)
        np.testing.assert_array_equal(back.nodal, lib.nodal)
        assert back.meta == {"note": "synthetic"}
        np.testing.assert_array_equal(back.compose({"12": 0.5}, {"happiness": 0.3}),
                                      lib.compose({"12": 0.5}, {"happiness": 0.3}))
    assert isinstance(F.AULibrary.load(path).stack, np.memmap)
    # the stack starts on a 64-byte boundary (aligned float32 reads)
    assert F.AULibrary.load(path).stack.offset % 64 == 0


def test_nodal_vectors_on_disk(tmp_path, synthetic):
    lib, *_ = synthetic
    # default float32: exactly the rounded vectors, composition in float64 from them
    back = F.AULibrary.load(lib.save(tmp_path / "a.fau"))
    assert back.nodal.dtype == np.float32
    np.testing.assert_array_equal(back.nodal, lib.nodal.astype(np.float32))
    want = lib.compose_nodal({"12": 0.8, "AU1L": -0.2})
    got = back.compose_nodal({"12": 0.8, "AU1L": -0.2})
    assert got.dtype == np.float64
    # each entry rounded by at most 2**-24 relative, three terms of weight <= 0.8
    bound = 2.0 ** -24 * (0.8 * (np.abs(lib.nodal[8]) + np.abs(lib.nodal[9]))
                          + 0.2 * np.abs(lib.nodal[0]))
    assert np.all(np.abs(got - want) <= bound + 1e-15)
    # without nodal vectors: smaller file, same fields, compose_nodal refuses
    small = lib.save(tmp_path / "b.fau", nodal=None)
    full = lib.save(tmp_path / "c.fau", nodal="float64")
    assert small.stat().st_size < full.stat().st_size - lib.nodal.nbytes + 1024
    b = F.AULibrary.load(small)
    assert b.nodal is None
    np.testing.assert_array_equal(b.stack, lib.stack)
    with pytest.raises(InputError, match="no nodal vectors"):
        b.compose_nodal({"12": 1.0})
    with pytest.raises(InputError, match="nodal must be"):
        lib.save(tmp_path / "d.fau", nodal="float16")


def test_corrupt_files(tmp_path, synthetic):
    lib, *_ = synthetic
    (tmp_path / "x.fau").write_bytes(b"not a library at all")
    with pytest.raises(FormatError, match="bad magic"):
        F.AULibrary.load(tmp_path / "x.fau")
    data = lib.save(tmp_path / "y.fau").read_bytes()
    (tmp_path / "z.fau").write_bytes(data[: len(data) // 2])
    with pytest.raises(FormatError, match="truncated"):
        F.AULibrary.load(tmp_path / "z.fau")


def test_vtp_has_one_array_per_au(tmp_path, synthetic):
    from pipeline.io import polydata_to_arrays, read_vtp

    lib, units, x0, fields = synthetic
    a = polydata_to_arrays(read_vtp(lib.write_vtp(tmp_path / "aus.vtp")))
    pd = a["point_data"]
    assert set(lib.names) <= set(pd)
    np.testing.assert_allclose(pd["AU12"], fields[8] + fields[9], atol=1e-5)  # full AU
    np.testing.assert_allclose(pd["AU12L"], fields[8], atol=1e-6)
    np.testing.assert_allclose(a["points"], x0, atol=1e-12)


def test_emotions_pvd(tmp_path, synthetic):
    from pipeline.io import polydata_to_arrays, read_vtp

    lib, *_ = synthetic
    pvd = lib.write_emotions(tmp_path / "emo", emotions=["happiness"], intensity=0.5)
    text = pvd.read_text()
    assert text.count("<DataSet") == 2 and 'name="happiness"' in text
    pts = polydata_to_arrays(read_vtp(tmp_path / "emo" / "happiness.vtp"))["points"]
    np.testing.assert_allclose(pts, lib.compose(emotions={"happiness": 0.5}), atol=1e-5)


def test_an_emotion_that_moves_nothing_is_an_error(synthetic):
    from pipeline.errors import GeometryError

    lib, units, x0, fields = synthetic
    moved = lib.check_emotions_move(emotions=("happiness",))
    want = np.linalg.norm(lib.compose(emotions={"happiness": 1.0}) - lib.compose(), axis=1).max()
    assert moved["happiness"] == pytest.approx(float(want), rel=1e-6) and want > 0.05
    still = F.AULibrary(units, x0, np.zeros_like(fields), facs=lib.facs)
    with pytest.raises(GeometryError, match=r"happiness \(0.000 mm\)"):
        still.check_emotions_move(emotions=("happiness",))
