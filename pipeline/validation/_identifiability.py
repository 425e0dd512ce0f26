"""Which variables of a linear fit the data can tell apart: the separable set.

The action units of a face are not independent. An AU is a weighted sum of muscle
contractions (and a jaw rotation), several AUs use the same muscles, and their fields
add linearly (seed eq. 23), so on the demo face the 34 AU fields span only 23
dimensions: AU43 (eyes closed) is exactly -1 x AU5 (upper lid raiser: the same
levator, relaxed instead of contracted), AU41 is -0.5 x AU5, AU45 (blink) is AU43 +
AU7, AU22 and AU23 are 0.6 and 0.8 x AU8 (orbicularis oris alone). A target cannot
say how much of such a face is AU45 and how much AU43 + AU7: only the combination is
determined. What a given target sees is less still: 15 landmarks do not see the
forehead, a surface does not see skin sliding along itself, and noise hides what
moves the data too little.

:func:`separable_set` sorts the variables, the columns of the whitened design ``A``
(one row per datum, e.g. a landmark coordinate or a point-to-plane distance: its change
per unit weight divided by the datum's noise standard deviation, so that with
independent noise a weight's standard deviation is sqrt([(A^T A)^-1]_kk)), taken in
order of preference, with t = 1 / ``max_sd``:

1. **unseen**: the largest motion of the variable over the data at full weight
   (``motion_mm``) is below ``min_motion_mm``;
2. **collinear groups**: with ``nuisance`` columns (the rigid pose the fit also
   solves for) projected out, a column whose part off an earlier group's first column
   has a norm below t (the data cannot tell the two apart to ``max_sd``) and below
   ``rtol`` of its own norm (it points the same way) joins that group. Of the group
   the column of largest norm represents it (the others are multiples of at most 1 of
   it, so all stay reproducible at full weight). A column that is exactly the
   negative of a multiple of it (to 1e-4 of its norm: the same muscles the other way)
   is its **opposite**: the representative's variable may then go below 0, down to
   -s, a negative value meaning the opposite AU;
3. **greedy Gram-Schmidt** over the representatives in order of preference: one is
   **separable** when the part of its column that the separable ones before it cannot
   express has a norm of at least t, i.e. its weight is determined to ``max_sd`` (one
   standard deviation) given theirs;
4. every other variable is **folded**: into a multiple of its group's representative
   when that is separable, else into its best non-negative combination of the
   separable columns and their opposites (NNLS), i.e. what the bounded fit makes of
   a target made with it. It is **representable** when that leaves less than ``rtol``
   of its motion unexplained; otherwise (AU25 on the demo face: lips part is 0.5 x
   the lower-lip depressor, 2 degrees of jaw and -0.3 x the chin raiser's mentalis)
   the separable AUs cannot make it and the rest stays in the residual. One whose
   column alone has a norm below t is **weak**: seen, but too little to fit at this
   noise (even alone its standard deviation would exceed ``max_sd``). A coefficient
   above 1 limits the weight up to which it is reproduced to 1 / that coefficient.

The numbers of the separable set, with the nuisance columns projected out
(Frisch-Waugh: the same as solving for them too): with Ahat the columns scaled to unit
norm, the condition number s_max / s_min of Ahat and its smallest singular value
s_min; per variable its **independence** 1 / sqrt([(Ahat^T Ahat)^-1]_kk) (the sine of
its angle to the span of the other separable columns: 1 orthogonal, 0 a combination
of them) and its **standard deviation** sqrt([(A^T A)^-1]_kk) at the stated noise.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..errors import InputError

__all__ = ["Identifiability", "separable_set"]

#: A folded coefficient below this is left out of the listing (its size is round-off).
_SHOW = 0.005
#: Slack on the size of folded coefficients.
_SLACK = 0.02
#: Opposite columns are the same direction to this share of their norm (float32 fields).
_EXACT = 1e-4


@dataclass
class Identifiability:
    """What :func:`separable_set` found (names in order of preference).

    Attributes
    ----------
    names : list of str
        Every variable.
    separable : list of str
        The variables the fit solves for.
    opposite : dict separable name -> (name, s)
        The separable variable may go down to -s; -z there is s x (that AU's weight).
    folded : dict name -> dict
        ``into`` (name -> coefficient on the separable AUs and opposites),
        ``unexplained`` (share of its motion the separable ones leave, 0..1),
        ``sd_alone`` (its weight's standard deviation were it fitted alone),
        ``representable`` (bool), ``max_weight`` (the weight up to which it is
        reproduced, <= 1).
    unseen : list of str
    motion_mm : dict name -> float
        The largest motion of each variable over the data at full weight, mm.
    independence, sd : dict separable name -> float
        sd: the weight's standard deviation at the stated noise.
    condition_number, smallest_singular_value : float
        Of the separable columns scaled to unit norm (inf and 0 for none).
    max_sd, rtol, min_motion_mm : float
    """

    names: list[str]
    separable: list[str]
    opposite: dict[str, tuple[str, float]]
    folded: dict[str, dict[str, Any]]
    unseen: list[str]
    motion_mm: dict[str, float]
    independence: dict[str, float] = field(default_factory=dict)
    sd: dict[str, float] = field(default_factory=dict)
    condition_number: float = float("inf")
    smallest_singular_value: float = 0.0
    max_sd: float = 0.05
    rtol: float = 0.1
    min_motion_mm: float = 0.1

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """(lower, upper) of the separable variables: (-s or 0, 1)."""
        lo = np.array([-self.opposite[n][1] if n in self.opposite else 0.0
                       for n in self.separable])
        return lo, np.ones(len(self.separable))

    def weights(self, z) -> dict[str, float]:
        """Every variable's weight in [0, 1] from the separable variables' values ``z``
        (a negative value: the opposite AU; folded and unseen ones 0)."""
        z = np.asarray(z, float).reshape(-1)
        if len(z) != len(self.separable):
            raise InputError(f"expected {len(self.separable)} values, got {len(z)}")
        out = dict.fromkeys(self.names, 0.0)
        for n, v in zip(self.separable, z, strict=True):
            if v >= 0 or n not in self.opposite:
                out[n] = float(np.clip(v, 0.0, 1.0))
            else:
                o, s = self.opposite[n]
                out[o] = float(np.clip(-v / s, 0.0, 1.0))
        return out

    def values(self, weights) -> np.ndarray:
        """The separable variables' values a weight table comes back as: separable AUs as
        they are, opposites as -s times theirs, folded ones through their coefficients
        (exactly for the representable ones), unseen ones 0. On the separable AUs and
        opposites the inverse of :meth:`weights`."""
        pos = {n: i for i, n in enumerate(self.separable)}
        opp = {o: (rep, s) for rep, (o, s) in self.opposite.items()}
        z = np.zeros(len(self.separable))

        def add(name: str, w: float) -> None:
            if name in pos:
                z[pos[name]] += w
            elif name in opp:
                z[pos[opp[name][0]]] -= opp[name][1] * w

        for n, w in weights.items():
            if n in pos or n in opp:
                add(n, float(w))
            elif n in self.folded:
                for m, c in self.folded[n]["into"].items():
                    add(m, c * float(w))
        return z

    def to_json(self) -> dict[str, Any]:
        def per(n):
            d: dict[str, Any] = {"motion_mm": round(self.motion_mm.get(n, 0.0), 4)}
            if n in self.separable:
                d.update(status="separable", independence=round(self.independence[n], 4),
                         sd=_round(self.sd[n]))
                if n in self.opposite:
                    d["opposite"] = {"au": self.opposite[n][0],
                                     "scale": round(self.opposite[n][1], 4)}
            elif any(o == n for o, _ in self.opposite.values()):
                rep = next(k for k, (o, _) in self.opposite.items() if o == n)
                d.update(status="opposite", of=rep,
                         scale=round(self.opposite[rep][1], 4))
            elif n in self.unseen:
                d["status"] = "unseen"
            else:
                f = self.folded[n]
                d.update(status="weak" if f["sd_alone"] > self.max_sd else
                         "folded" if f["representable"] else "not representable",
                         sd_alone=_round(f["sd_alone"]),
                         into={k: round(v, 4) for k, v in f["into"].items()},
                         unexplained=round(f["unexplained"], 4),
                         max_weight=round(f["max_weight"], 4))
            return d

        return {"rule": "greedy Gram-Schmidt in order of preference after merging collinear "
                        "columns: separable when the target determines the weight to max_sd "
                        "(module pipeline.validation._identifiability)",
                "max_sd": self.max_sd, "rtol": self.rtol, "min_motion_mm": self.min_motion_mm,
                "separable": list(self.separable),
                "condition_number": _round(self.condition_number),
                "smallest_singular_value": round(self.smallest_singular_value, 6),
                "variables": {n: per(n) for n in self.names}}

    def notes(self, what: str = "the data") -> list[str]:
        """Human-readable lines: what was folded into what, what the fit cannot give."""
        out = [f"{len(self.separable)} of {len(self.names)} variables separable on {what} "
               f"(each weight determined to {self.max_sd:g} at the stated noise; condition "
               f"number {self.condition_number:.3g}, smallest singular value "
               f"{self.smallest_singular_value:.3g} of the unit-scaled set)"]
        for k, (o, s) in self.opposite.items():
            out.append(f"{_au(o)} = -{s:.2f} x {_au(k)} (the same muscles the other way): "
                       f"fitted as one variable, {_au(o)} where it is negative")
        weak = [n for n in self.names if n in self.folded
                and self.folded[n]["sd_alone"] > self.max_sd]
        rep = [n for n in self.names if n in self.folded and n not in weak
               and self.folded[n]["representable"]]
        bad = [n for n in self.names if n in self.folded and n not in weak
               and not self.folded[n]["representable"]]
        if rep:
            out.append("folded (weight 0; a target made with them comes back as): " + "; ".join(
                f"{_au(n)} = {_combination(self.folded[n]['into'])}"
                + (f" up to weight {self.folded[n]['max_weight']:.2f}"
                   if self.folded[n]["max_weight"] < 1.0 else "") for n in rep))
        loose = [n for n in self.separable if self.sd.get(n, 0.0) > self.max_sd * 1.0001]
        if loose:
            out.append("determined to more than max_sd once the later separable ones are in: "
                       + ", ".join(f"{_au(n)} +/- {self.sd[n]:.3f}" for n in loose))
        if bad:
            out.append("not reproducible by the separable ones (weight 0; left in the "
                       "residual): " + "; ".join(
                           f"{_au(n)} ~ {_combination(self.folded[n]['into'])}"
                           f" ({100 * self.folded[n]['unexplained']:.0f} % unexplained)"
                           for n in bad))
        if weak:
            out.append(f"seen too weakly to fit (weight 0; alone its standard deviation would "
                       f"exceed {self.max_sd:g}): " + ", ".join(
                           f"{_au(n)} +/- {self.folded[n]['sd_alone']:.2f}" for n in weak))
        if self.unseen:
            out.append(f"unseen (moving {what} by less than {self.min_motion_mm:g} mm; weight "
                       f"0): {', '.join(_au(n) for n in self.unseen)}")
        return out


def _round(x: float) -> float | None:
    return None if not np.isfinite(x) else float(f"{x:.4g}")


def _au(name: str) -> str:
    return f"AU{name}" if name[:1].isdigit() else name


def _combination(into: dict[str, float], *, terms: int = 4, least: float = 0.05) -> str:
    """``0.50 AU27 + 0.30 AU17``: the largest ``terms`` coefficients of at least ``least``
    (the JSON has them all)."""
    # largest first, ties (to the printed digits) in the order given
    top = sorted(((round(c, 2), k) for k, c in into.items() if abs(c) >= least),
                 key=lambda ck: -ck[0])
    text = " + ".join(f"{c:.2f} {_au(k)}" for c, k in top[:terms]) or "0"
    return text + (" + ..." if len(top) > terms or len(top) < len(into) else "")


def separable_set(A, names: Sequence[str], *, nuisance=None, motion_mm=None,
                  max_sd: float = 0.05, rtol: float = 0.1, min_motion_mm: float = 0.1
                  ) -> Identifiability:
    """Sort the columns of a design into separable, opposite, folded and unseen ones.

    Parameters
    ----------
    A : (M, K) array_like
        One column per variable: each datum's change per unit weight over its noise
        standard deviation (whitened; module docstring).
    names : sequence of K str
        In order of preference (where columns are collinear or dependent, the earlier
        ones are kept; module docstring).
    nuisance : (M, J) array_like, optional
        Columns the fit also solves for, unbounded (the rigid pose): projected out.
    motion_mm : (K,) array_like, optional
        The largest motion of each variable over the data, mm (default the largest
        |A| of its column).
    max_sd : float > 0
        The largest standard deviation of a separable weight (module docstring).
    rtol : float in (0, 1)
        The largest unexplained share of a representable folded variable.
    min_motion_mm : float >= 0

    Returns
    -------
    Identifiability
    """
    from scipy.optimize import nnls

    a = np.asarray(A, float)
    names = [str(n) for n in names]
    if a.ndim != 2 or a.shape[1] != len(names) or not np.isfinite(a).all():
        raise InputError(f"separable_set: A must be a finite (M, {len(names)}) array, got "
                         f"{a.shape}")
    if not 0.0 < float(rtol) < 1.0:
        raise InputError(f"rtol must be in (0, 1), got {rtol!r}")
    if not float(max_sd) > 0.0:
        raise InputError(f"max_sd must be > 0, got {max_sd!r}")
    if not float(min_motion_mm) >= 0.0:
        raise InputError(f"min_motion_mm must be >= 0, got {min_motion_mm!r}")
    motion = np.max(np.abs(a), axis=0) if len(a) else np.zeros(len(names))
    if motion_mm is not None:
        motion = np.asarray(motion_mm, float).reshape(len(names))
    at = a
    if nuisance is not None:
        nz = np.asarray(nuisance, float)
        if nz.ndim != 2 or len(nz) != len(a):
            raise InputError(f"separable_set: nuisance must be ({len(a)}, J), got {nz.shape}")
        q, s, _ = np.linalg.svd(nz, full_matrices=False)
        q = q[:, s > 1e-10 * max(float(s.max(initial=0.0)), 1e-300)]
        at = a - q @ (q.T @ a)
    if len(at) > at.shape[1]:  # the columns in an orthonormal basis of their span
        at = np.linalg.qr(at, mode="r")  # (K, K): the same inner products, M times fewer rows
    norms = np.linalg.norm(at, axis=0)
    # 1. unseen
    seen = [k for k in range(len(names))
            if motion[k] >= min_motion_mm and norms[k] > 1e-9 * max(norms.max(initial=0), 1e-300)]
    unseen = [names[k] for k in range(len(names)) if k not in seen]
    tau = 1.0 / float(max_sd)

    # 2. collinear groups (in order of preference); sign relative to the first member
    groups: list[list[tuple[int, float]]] = []
    for k in seen:
        for g in groups:
            ref = at[:, g[0][0]]
            c = float(ref @ at[:, k]) / norms[g[0][0]] ** 2
            off = float(np.linalg.norm(at[:, k] - c * ref))
            # the other way round only exactly (the same fields negated): a variable
            # fitted as one signed value must have one direction
            if off < (min(tau, rtol * norms[k]) if c > 0 else _EXACT * norms[k]):
                g.append((k, np.sign(c)))
                break
        else:
            groups.append([(k, 1.0)])
    reps, opposite, member_of = [], {}, {}
    for g in groups:
        same = [k for k, sg in g if sg > 0]
        other = [k for k, sg in g if sg < 0]
        rep = max(same, key=lambda k: norms[k])
        reps.append(rep)
        member_of.update({k: rep for k in same if k != rep})
        if other:
            o = max(other, key=lambda k: norms[k])
            opposite[rep] = (o, float(-(at[:, o] @ at[:, rep]) / norms[rep] ** 2))
            member_of.update({k: o for k in other if k != o})

    # 3. greedy Gram-Schmidt over the representatives
    basis: list[np.ndarray] = []
    kept: list[int] = []
    for k in reps:
        r = at[:, k].copy()
        for _ in range(2):  # twice is enough (Kahan)
            for u in basis:
                r -= (u @ r) * u
        nr = float(np.linalg.norm(r))
        if nr >= tau:
            basis.append(r / nr)
            kept.append(k)
    opposite = {names[k]: (names[o], s) for k, (o, s) in opposite.items() if k in kept}

    # 4. the others: a multiple of their group's representative (or opposite) when that
    #    is separable, else the best non-negative combination of the separable columns
    #    and their opposites (NNLS): what the bounded fit can make of them
    folded: dict[str, dict[str, Any]] = {}
    opp_names = {o for o, _ in opposite.values()}
    index = {n: i for i, n in enumerate(names)}
    cols = [names[j] for j in kept] + [o for o, _ in opposite.values()]
    ak = at[:, [index[n] for n in cols]] if cols else np.zeros((len(at), 0))
    for k in seen:
        n = names[k]
        if k in kept or n in opp_names:
            continue
        rep = member_of.get(k, -1)
        if rep >= 0 and names[rep] in cols:
            c = float(at[:, k] @ at[:, rep]) / norms[rep] ** 2
            into = {names[rep]: c}
            rnorm = float(np.linalg.norm(at[:, k] - c * at[:, rep]))
        else:
            c, rnorm = nnls(ak, at[:, k], maxiter=50 * max(len(cols), 1)) if cols else \
                (np.zeros(0), float(norms[k]))
            into = {m: float(v) for m, v in zip(cols, c, strict=True) if v >= _SHOW}
        top = max(into.values(), default=0.0)
        folded[n] = {"into": into, "unexplained": float(rnorm / norms[k]),
                     "sd_alone": float(1.0 / norms[k]),
                     "representable": bool(rnorm < rtol * norms[k]),
                     "max_weight": float(1.0 / top) if top > 1.0 + _SLACK else 1.0}

    ident = Identifiability(names=names, separable=[names[k] for k in kept], opposite=opposite,
                            folded=folded, unseen=unseen,
                            motion_mm={n: float(m) for n, m in zip(names, motion, strict=True)},
                            max_sd=float(max_sd), rtol=float(rtol),
                            min_motion_mm=float(min_motion_mm))
    if kept:
        an = at[:, kept] / norms[kept]
        sv = np.linalg.svd(an, compute_uv=False)
        ident.smallest_singular_value = float(sv[-1])
        ident.condition_number = float(sv[0] / sv[-1]) if sv[-1] > 0 else float("inf")
        gi = np.linalg.pinv(an.T @ an)
        ident.independence = {names[j]: float(1.0 / np.sqrt(max(gi[i, i], 1e-300)))
                              for i, j in enumerate(kept)}
        ident.sd = {names[j]: float(np.sqrt(max(gi[i, i], 0.0)) / norms[j])
                    for i, j in enumerate(kept)}
    return ident
