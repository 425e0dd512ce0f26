"""The separable set of a design: exact combinations are folded (with their coefficients),
opposite directions become one signed variable, near-collinear columns the larger one,
and the numbers are those of the kept columns."""

import numpy as np
import pytest

from pipeline.errors import InputError
from pipeline.validation import separable_set


@pytest.fixture(scope="module")
def design():
    """Columns a..e independent; 'ab' = a + b, 'neg_a' = -a, 'half_b' = 0.5 b,
    'big_c' = 2 c + 1 % of e (nearly collinear, larger), 'mixed' = a - d (a relaxation of
    d's muscle: no non-negative combination), 'zero' moves nothing."""
    rng = np.random.default_rng(3)
    # whitened: 400 data of unit noise, columns of norm ~200 (weights to +/- 0.005)
    base = {k: 10.0 * rng.normal(size=400) for k in "abcde"}
    cols = dict(base)
    cols.update(ab=base["a"] + base["b"], neg_a=-base["a"], half_b=0.5 * base["b"],
                big_c=2.0 * base["c"] + 0.01 * base["e"], mixed=base["a"] - base["d"],
                zero=np.zeros(400))
    names = ["a", "neg_a", "b", "ab", "half_b", "c", "big_c", "mixed", "d", "e", "zero"]
    return names, np.stack([cols[n] for n in names], 1), base


def test_exact_combinations_and_opposites(design):
    names, a, _ = design
    ident = separable_set(a, names)
    # big_c represents c's group (c = 0.5 big_c stays reproducible at full weight)
    assert ident.separable == ["a", "b", "big_c", "mixed", "e"]
    assert ident.opposite == {"a": ("neg_a", pytest.approx(1.0))}
    f = ident.folded
    assert f["ab"]["representable"] and f["ab"]["into"] == pytest.approx({"a": 1.0, "b": 1.0})
    assert f["half_b"]["into"] == pytest.approx({"b": 0.5})
    assert f["c"]["into"]["big_c"] == pytest.approx(0.5, abs=1e-3)
    assert f["c"]["unexplained"] < 0.01
    # d = a - mixed: in the span, but only with a negative weight on 'mixed'
    assert not f["d"]["representable"] and f["d"]["unexplained"] > 0.3
    assert ident.unseen == ["zero"]
    lo, hi = ident.bounds()
    assert lo == pytest.approx([-1.0, 0.0, 0.0, 0.0, 0.0]) and hi.tolist() == [1.0] * 5
    notes = "\n".join(ident.notes())
    assert "neg_a = -1.00 x a" in notes and "ab = 1.00 a + 1.00 b" in notes
    assert "not reproducible" in notes and "d ~" in notes and "unseen" in notes


def test_the_signed_variable_maps_to_the_opposite(design):
    names, a, _ = design
    ident = separable_set(a, names)
    w = ident.weights([-0.4, 0.3, 0.0, 0.0, 0.0])
    assert w["neg_a"] == pytest.approx(0.4) and w["a"] == 0.0 and w["b"] == 0.3
    assert ident.values(w) == pytest.approx([-0.4, 0.3, 0.0, 0.0, 0.0])


def test_numbers_of_the_kept_columns(design):
    """Independence = sine of the angle to the others' span; a weight's standard deviation
    = sqrt((A^T A)^-1)_kk; both checked against a direct computation."""
    names, a, _ = design
    ident = separable_set(a, names)
    kept = a[:, [names.index(n) for n in ident.separable]]
    inv = np.linalg.inv(kept.T @ kept)
    for i, n in enumerate(ident.separable):
        assert ident.sd[n] == pytest.approx(np.sqrt(inv[i, i]), rel=1e-9)
        others = np.delete(kept, i, axis=1)
        col = kept[:, i]
        res = col - others @ np.linalg.lstsq(others, col, rcond=None)[0]
        assert ident.independence[n] == pytest.approx(np.linalg.norm(res) / np.linalg.norm(col),
                                                      rel=1e-9)
    s = np.linalg.svd(kept / np.linalg.norm(kept, axis=0), compute_uv=False)
    assert ident.condition_number == pytest.approx(s[0] / s[-1])


def test_nuisance_columns_are_projected_out():
    """A column that is a nuisance motion (a rigid one) plus a little of its own is judged
    by that little part only: here unseen by the threshold, folded to nothing."""
    rng = np.random.default_rng(0)
    rigid = rng.normal(size=(300, 2))
    rigid *= 10.0
    x, y = 10.0 * rng.normal(size=300), 10.0 * rng.normal(size=300)
    a = np.stack([x, y, rigid[:, 0] + 1e-3 * x], 1)
    free = separable_set(a, ["x", "y", "r"])
    assert free.separable == ["x", "y", "r"]
    tied = separable_set(a, ["x", "y", "r"], nuisance=rigid)
    assert tied.separable == ["x", "y"] and "r" in tied.folded


def test_noise_decides_what_is_separable():
    """Two columns 5 % apart: told apart when the data determine the difference to
    max_sd, one group (the larger kept, the other a multiple of it) when they do not;
    a column too small to fit on its own is weak."""
    rng = np.random.default_rng(1)
    u, v, small = rng.normal(size=(3, 500))
    a = np.stack([u, 1.1 * u + 0.05 * v, 0.5 * small], 1)  # norms ~22, ~25, ~11
    sharp = separable_set(30.0 * a, ["p", "q", "s"], max_sd=0.05)  # difference: norm ~34
    assert sharp.separable == ["p", "q", "s"]
    blunt = separable_set(a, ["p", "q", "s"], max_sd=0.05)  # difference ~1.1 < 20
    assert blunt.separable == ["q"]
    assert blunt.folded["p"]["into"] == {"q": pytest.approx(0.9, abs=0.02)}
    assert blunt.folded["s"]["sd_alone"] > 0.05
    assert "seen too weakly" in "\n".join(blunt.notes())


def test_bad_arguments():
    with pytest.raises(InputError, match="rtol must be in"):
        separable_set(np.eye(3), ["a", "b", "c"], rtol=1.5)
    with pytest.raises(InputError, match="max_sd must be > 0"):
        separable_set(np.eye(3), ["a", "b", "c"], max_sd=0)
    with pytest.raises(InputError, match="A must be a finite"):
        separable_set(np.eye(3), ["a", "b"])
