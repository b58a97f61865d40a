"""Reference-level numeric properties: next-float stepping, gamma(n), EFloat, Interval.

Properties (docs/design.md section 5): ``float.next_up_down``, ``gamma.bound``,
``efloat.enclosure``, ``interval.enclosure``. Every check is decided exactly, never against a
rounded double, in two tiers (docs/design.md section 3): a filter in float64 arithmetic with
a proven error bound (:class:`harness.oracle.xd.XD`, double-double with its own
exponent, so no input is outside its range) decides what it can, and exact rationals
(``gmpy2.mpq``, :mod:`harness.oracle.exact`) the rest, or every case under
:func:`harness.oracle.force_exact`. Each property records ``oracle.filter_failed``, 1 per
case sent to the exact tier. Sin, Cos and ACos are decided by the oracle's certified
comparisons (:mod:`harness.oracle.transcendental`, its own double-double filter in front of
mpmath), which leave a case undecided rather than guess. Each runs in both precisions
(``precisions = ("float32", "float64")``: the runner plans one task per precision and the
family builds operands in it).

``interval.enclosure`` has a faithful and a corrected variant (:mod:`.reference`): the
corrected one checks robustray's conservative DifferenceOfProducts, SumOfProducts, Sin, Cos
and ACos in place of pbrt-v4's (docs/findings.md).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from gmpy2 import mpq

import robustray.efloat as ef
import robustray.floats as rf
import robustray.interval as iv
from harness.oracle import compare_root, contains, transcendental_enclosed, xd
from harness.oracle import filters as fl
from harness.oracle.transcendental import enclosed_filtered

from .base import MEASURE, Metric, failed_labels
from .reference import (
    DETAIL,
    Evaluation,
    ReferenceProperty,
    exact_or_none,
    exact_ratio,
    register_reference,
)

__all__ = [
    "EFloatEnclosure",
    "GammaBound",
    "IntervalEnclosure",
    "NextUpDown",
    "exact_positions",
]


# ---------------------------------------------------------------------------------------------
# Readings shared by the numeric properties.


def exact_positions(low: np.ndarray, high: np.ndarray, ex: np.ndarray) -> np.ndarray:
    """(exact - low) / (high - low) as float64 (computed exactly, rounded once; +-inf past
    the float64 range, an exact value far outside a narrow interval); NaN where an endpoint
    is not finite, the interval is a point, or there is no exact value."""
    out = np.full(low.shape, np.nan)
    with np.errstate(invalid="ignore"):
        keep = np.isfinite(low) & np.isfinite(high) & (low < high)
    keep &= np.array([x is not None for x in ex.tolist()], dtype=bool)
    idx = np.flatnonzero(keep)
    if idx.size:
        a = [mpq(v) for v in low[idx].tolist()]
        b = [mpq(v) for v in high[idx].tolist()]
        x = ex[idx].tolist()
        out[idx] = [_rounded((xi - ai) / (bi - ai)) for xi, ai, bi in zip(x, a, b, strict=True)]
    return out


def _rounded(q: mpq) -> float:
    """The float64 nearest to ``q``, +-inf past the float64 range."""
    try:
        return float(q)
    except OverflowError:
        return math.inf if q > 0 else -math.inf


def _width_ulps(low: np.ndarray, high: np.ndarray) -> np.ndarray:
    """Floats from low to high (float64 counts; NaN where an endpoint is NaN)."""
    bad = np.isnan(low) | np.isnan(high)
    lo = np.where(bad, 0, low).astype(low.dtype)
    hi = np.where(bad, 0, high).astype(high.dtype)
    d = np.asarray(rf.ulp_distance(lo, hi)).astype(np.float64)
    return np.where(bad, np.nan, d)


def _relative_steps(v: np.ndarray, nxt: np.ndarray, rows: np.ndarray) -> tuple[np.ndarray, ...]:
    """(nxt - v) / |v| as :func:`~.reference.exact_quotient` reads it (0 for equal values,
    inf over 0 or past the float64 range, rounded once), NaN outside ``rows``; and the rows
    sent to the exact tier. The filter is :func:`~harness.oracle.xd.xd_quotient` of
    the exact difference (an XD sum of two floats) by ``|v|``; the rest is ``mpq``."""
    out = np.full(v.shape, np.nan)
    todo = np.flatnonzero(rows)
    sent = np.zeros(v.shape, dtype=bool)
    if todo.size and not fl.exact_forced():
        v64 = v[todo].astype(np.float64)
        n64 = nxt[todo].astype(np.float64)
        q, dec = xd.xd_quotient(xd.XD.of(n64) - v64, xd.XD.of(np.abs(v64)))
        equal, at_zero = n64 == v64, v64 == 0
        q = np.where(equal, 0.0, np.where(at_zero, np.inf, q))
        dec |= equal | at_zero
        out[todo[dec]] = q[dec]
        todo = todo[~dec]
    if todo.size:
        ex_v, ex_n = exact_or_none(v[todo]), exact_or_none(nxt[todo])
        out[todo] = exact_ratio(ex_n - ex_v, np.abs(ex_v))
        sent[todo] = True
    return out, sent


# ---------------------------------------------------------------------------------------------
# float.next_up_down


class NextUpDown(ReferenceProperty):
    """NextFloatUp/Down step to the adjacent float, exactly, on every operand value."""

    base_id = "float.next_up_down"
    claim = (
        "next_float_up(v) is the smallest float greater than v and next_float_down(v) the "
        "largest float smaller than v, for every non-NaN float v (infinities stay put)."
    )
    families = ("interval_operands",)
    metrics = {
        "step_ulps": "floats strictly between v and each neighbour, plus one (1 when correct)",
        "relative_step": "|next - v| / |v| exactly, rounded once (the local ulp in relative terms)",
    }
    score_description = None  # the step lands on the adjacent float, or it does not

    def evaluate(self, batch: Any) -> Evaluation:
        vals = np.concatenate(
            [batch.arrays[k].reshape(batch.n_cases, -1) for k in ("value", "low", "high", "pick")],
            axis=1,
        )
        prec = batch.prec
        flat = vals.ravel()
        up = np.asarray(rf.next_float_up(flat))
        down = np.asarray(rf.next_float_down(flat))
        # Independent references: the C library's nextafter, and exact ordering.
        ref_up = np.nextafter(flat, prec.type(np.inf))
        ref_down = np.nextafter(flat, prec.type(-np.inf))
        ok_up = (up == ref_up) | (np.isposinf(flat) & np.isposinf(up))
        ok_down = (down == ref_down) | (np.isneginf(flat) & np.isneginf(down))
        fin = np.isfinite(flat) & np.isfinite(up) & np.isfinite(down)
        with np.errstate(invalid="ignore"):
            # the exact order: comparing two floats involves no rounding
            ordered = ~fin | ((down < flat) & (flat < up))
        typed = np.broadcast_to((up.dtype == prec.dtype) & (down.dtype == prec.dtype), flat.shape)
        good = ok_up & ok_down & ordered & typed
        violated = ~good.reshape(vals.shape).all(axis=1)
        checks = (("next_up", ok_up), ("next_down", ok_down), ("order", ordered), ("dtype", typed))
        steps = np.concatenate([_width_ulps(flat, up), _width_ulps(down, flat)])
        rel, sent = _relative_steps(flat, up, fin)
        first = (slice(None), 0)
        return Evaluation(
            violated=violated,
            metrics={
                "step_ulps": Metric.of(steps),
                "relative_step": Metric.of(rel),
                **(
                    {"oracle.filter_failed": Metric.of(sent[fin].astype(np.int64))}
                    if MEASURE.get()
                    else {}
                ),
            },
            oracle={
                "v": vals[first],
                "next_up": ref_up.reshape(vals.shape)[first],
                "next_down": ref_down.reshape(vals.shape)[first],
            },
            answer={
                "next_float_up": up.reshape(vals.shape)[first],
                "next_float_down": down.reshape(vals.shape)[first],
            },
            signature={
                "sub_claim": failed_labels(
                    [(name, ~ok.reshape(vals.shape).all(axis=1)) for name, ok in checks]
                )
            },
        )


# ---------------------------------------------------------------------------------------------
# gamma.bound


class GammaBound(ReferenceProperty):
    """A chain of n roundings stays within gamma(n) of the exact value (Higham lemma 3.1)."""

    base_id = "gamma.bound"
    claim = (
        "A chain of n floating-point sums and products has |fl(r) - r| <= gamma(n) * |r|_abs, "
        "with gamma(n) as robustray computes it and |r|_abs the chain on |operands|."
    )
    families = ("rounding_chains",)
    family_params = {"rounding_chains": {"signs": "mixed"}}
    metrics = {
        "ratio": "|fl(r) - r| / (gamma(n) |r|_abs): how much of the bound the error uses",
        "error_ulps": "|fl(r) - r| in ulps of fl(r)",
        "excluded": "1 for a chain that overflowed or underflowed (outside the assumptions)",
    }
    score_description = (
        "|fl(r) - r| / (gamma(n) |r|_abs) (exact, rounded once; above 1 for every violation)"
    )

    def evaluate(self, batch: Any) -> Evaluation:
        prec = batch.prec
        x = batch.arrays["operands"]
        ops = batch.arrays["ops"]
        length = batch.arrays["length"]
        n = batch.n_cases
        tiny = np.finfo(prec.dtype).tiny
        steps = []
        with np.errstate(all="ignore"):
            acc = x[:, 0].copy()
            excluded = ~np.isfinite(acc) | ((acc != 0) & (np.abs(acc) < tiny))
            for k in range(1, x.shape[1]):
                live = length >= k
                if not live.any():
                    break
                xk = x[:, k]
                is_mul = ops[:, k - 1] == 1
                nxt = np.where(is_mul, acc * xk, acc + xk).astype(prec.dtype)
                prev, acc = acc, np.where(live, nxt, acc)
                excluded |= live & ~np.isfinite(xk)  # an operand with no exact value
                excluded |= live & (~np.isfinite(acc) | ((acc != 0) & (np.abs(acc) < tiny)))
                steps.append((live, is_mul, xk, prev, acc))
        lengths, where_ = np.unique(length, return_inverse=True)
        gammas = np.array([float(prec.gamma(int(m))) for m in lengths.tolist()])[where_]
        with np.errstate(all="ignore"):
            spacing = np.abs(np.asarray(rf.ulp(acc))).astype(np.float64)
        keep = ~excluded
        violated = np.zeros(n, dtype=bool)
        ratio = np.full(n, np.nan)
        ulps = np.full(n, np.nan)
        sent = np.zeros(n, dtype=bool)
        detail = DETAIL.get()
        rows = np.flatnonzero(keep)
        if not (detail or fl.exact_forced()):
            done, v, r, u = _gamma_filtered(steps, x[:, 0], gammas, spacing, rows)
            violated[rows], ratio[rows], ulps[rows] = v, r, u
            rows = rows[~done]
        sent[rows] = True
        # describe_case shows the exact chain of every case (excluded ones too)
        chained = np.arange(n) if detail else rows
        ex, bound, err = _gamma_exact(
            steps, x[:, 0], acc, gammas, spacing, rows, chained, violated, ratio, ulps
        )
        ev = Evaluation(
            violated=violated,
            score=np.where(violated, ratio, np.nan),
            metrics={
                "ratio": Metric.of(ratio[keep]),
                "error_ulps": Metric.of(ulps[keep]),
                "excluded": Metric.of(excluded.astype(np.int64)),
            },
            # one claim; the chain length n (an integer the shrinker keeps) says which gamma(n)
            signature={
                "sub_claim": np.where(violated, "error_over_gamma_n", None),
                "length": np.where(violated, length.astype(object), None),
            },
        )
        if MEASURE.get():
            ev.metrics["oracle.filter_failed"] = Metric.of(sent[keep].astype(np.int64))
        if detail:
            ev.oracle = {"exact": ex, "bound": bound, "excluded": excluded}
            ev.answer = {"computed": acc, "length": length, "error": err}
        return ev


def _gamma_filtered(steps, x0, gammas, spacing, rows):
    """The filtered tier of ``gamma.bound`` on ``rows``: (decided, violated, ratio,
    error_ulps) per row.

    The chain's error ``delta = fl(r) - r`` is carried itself, not as a difference of two
    nearly equal values: a sum step gives ``delta' = rho + delta``, a product step with
    operand ``x`` gives ``delta' = rho + delta x``, where ``rho`` is the step's own rounding
    error (the computed result minus the exact operation on the computed operands, an XD
    sum of products of floats). ``delta`` and the chain on magnitudes are XD
    (:class:`~harness.oracle.xd.XD`, a proven bound), so the verdict is the sign of
    ``|delta| - gamma(n) |r|_abs`` and each metric the correctly rounded quotient
    (:func:`~harness.oracle.xd.xd_quotient`); a row where any is undecided is not."""
    m = rows.size
    delta = xd.XD.of(np.zeros(m))
    mag = xd.XD.of(np.abs(x0[rows].astype(np.float64)))
    for live, is_mul, xk, prev, cur in steps:
        lv, mu = live[rows], is_mul[rows]
        if not lv.any():
            break
        xv = xd.XD.of(_finite_or_zero(xk[rows]))
        p = _finite_or_zero(prev[rows])
        c = xd.XD.of(_finite_or_zero(cur[rows]))
        ax = xd.XD.of(np.abs(_finite_or_zero(xk[rows])))
        d_add = ((c - p) - xv) + delta
        d_mul = (c - xv * p) + delta * xv
        delta = xd.XD.where(lv & mu, d_mul, xd.XD.where(lv, d_add, delta))
        mag = xd.XD.where(lv & mu, mag * ax, xd.XD.where(lv, mag + ax, mag))
    s_d, dec = delta.sign()
    err = delta.abs_by(s_d)
    bound = mag * gammas[rows]
    s_v, d_v = (err - bound).sign()
    s_b, d_b = bound.sign()
    err_zero = s_d == 0
    q, d_q = xd.xd_quotient(err, bound)
    ratio = np.where(err_zero, 0.0, np.where(s_b == 0, np.inf, q))
    u, d_u = xd.xd_quotient(err, xd.XD.of(spacing[rows]))
    ulps = np.where(err_zero, 0.0, u)
    dec &= d_v & d_b & (err_zero | ((s_b == 0) | d_q) & d_u)
    return dec, s_v > 0, ratio, ulps


def _gamma_exact(steps, x0, acc, gammas, spacing, rows, chained, violated, ratio, ulps):
    """The exact tier of ``gamma.bound`` (``mpq``): the exact chain on ``chained`` (a chain
    stops at an operand with no exact value), and on ``rows`` (a subset) violated, ratio
    and error_ulps filled in. Returns the exact result, bound and error (object arrays,
    None elsewhere)."""
    n = x0.size
    ex = np.full(n, None, dtype=object)
    bound = np.full(n, None, dtype=object)
    err = np.full(n, None, dtype=object)
    if not chained.size:
        return ex, bound, err
    e = exact_or_none(x0[chained])
    e_abs = np.array([None if v is None else abs(v) for v in e.tolist()], dtype=object)
    for live, is_mul, xk, _, _ in steps:
        lv, mu = live[chained], is_mul[chained]
        exk = exact_or_none(xk[chained])
        for j in np.flatnonzero(lv):
            if e[j] is None or exk[j] is None:
                continue
            if mu[j]:
                e[j], e_abs[j] = e[j] * exk[j], e_abs[j] * abs(exk[j])
            else:
                e[j], e_abs[j] = e[j] + exk[j], e_abs[j] + abs(exk[j])
    ex[chained] = e
    if not rows.size:
        return ex, bound, err
    at = np.searchsorted(chained, rows)  # rows is a sorted subset of chained
    e, e_abs = e[at], e_abs[at]
    computed = exact_or_none(acc[rows])
    g = np.array([mpq(v) for v in gammas[rows].tolist()], dtype=object)
    err[rows] = np.abs(computed - e)
    bound[rows] = g * e_abs
    violated[rows] = np.asarray(err[rows] > bound[rows], dtype=bool)
    ratio[rows] = exact_ratio(err[rows], bound[rows])
    ulps[rows] = exact_ratio(err[rows], exact_or_none(spacing[rows]))
    return ex, bound, err


# ---------------------------------------------------------------------------------------------
# Enclosure checks shared by EFloat and Interval.
#
# Each operation's exact result is a rational function of the operands' exact picks (floats),
# written once as an expression (:class:`_Expr`) and evaluated two ways: in
# :class:`~harness.oracle.xd.XD` (double-double with its own exponent, the whole float
# range, a proven error bound) for every case, and in exact rationals (``mpq``) for the cases
# the filter leaves undecided, or every case under :func:`harness.oracle.force_exact`.
# Comparisons with an endpoint ``e`` are signs of ``num - e den`` (``den`` an exact nonzero
# pick or 1), the position metric the correctly rounded quotient of
# ``num - low den`` by ``(high - low) den`` (:func:`~harness.oracle.xd.xd_quotient`).


def _finite_or_zero(a: np.ndarray) -> np.ndarray:
    """float64 copy of ``a`` with non-finite entries 0 (those rows are never decided)."""
    a = np.asarray(a, dtype=np.float64).ravel()
    return np.where(np.isfinite(a), a, 0.0)


class _Expr:
    """An exact value ``num(args) / den`` over float arrays of exact picks.

    ``num`` maps a converter (float array -> number array) to the numerator built from it;
    ``den`` is a float array of nonzero picks (on the defined rows) or None for 1.
    """

    def __init__(self, num: Callable, args: tuple, den: np.ndarray | None = None) -> None:
        self.num = num
        self.args = args
        self.den = den
        self._xd: tuple | None = None

    def finite(self) -> np.ndarray:
        """Rows where every pick is finite (an infinite pick has no exact value)."""
        arrays = (*self.args, *(() if self.den is None else (self.den,)))
        ok = np.ones(np.asarray(arrays[0]).size, dtype=bool)
        for a in arrays:
            ok &= np.isfinite(np.asarray(a, dtype=np.float64).ravel())
        return ok

    def exact_at(self, rows: np.ndarray) -> np.ndarray:
        """Object array of the exact values (mpq) at ``rows`` (finite picks there)."""
        memo: dict[int, tuple] = {}

        def conv(a):
            key = id(a)  # the array is kept beside its value, so the id stays its own
            if key not in memo:
                memo[key] = (a, exact_or_none(np.asarray(a, dtype=np.float64).ravel()[rows]))
            return memo[key][1]

        num = self.num(conv)
        if self.den is None:
            return np.asarray(num, dtype=object)
        return np.asarray(num / conv(self.den), dtype=object)

    def filtered(self, cache: dict) -> tuple[xd.XD, np.ndarray | None]:
        """``(num, den)``: the numerator as an XD over every row and the denominator's
        float64 values (None for 1); ``cache`` shares the operands' XD across operations."""
        if self._xd is None:

            def conv(a):
                key = id(a)
                if key not in cache:
                    cache[key] = (a, xd.XD.of(_finite_or_zero(a)))
                return cache[key][1]

            den = None if self.den is None else _finite_or_zero(self.den)
            self._xd = (xd.XD.of(self.num(conv)), den)
        return self._xd


def _vs_bound(num: xd.XD, den, bound: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(sign of num / den - bound, decided) for finite float64 bounds (den: floats or None)."""
    b = _finite_or_zero(bound)
    if den is None:
        return (num - b).sign()
    s, d = (num - xd.XD.of(b) * den).sign()
    return (s * np.sign(den)).astype(np.int8), d


def _value_filter(op: _Op, cache: dict, measure: bool):
    """Filtered enclosure of a value operation: (ok, positions, decided), positions NaN
    where not measured; ``decided`` covers both (the rest go to the exact tier)."""
    lo = np.asarray(op.low, dtype=np.float64).ravel()
    hi = np.asarray(op.high, dtype=np.float64).ravel()
    num, den = op.exact.filtered(cache)
    ok = np.ones(lo.shape, dtype=bool)
    dec = np.ones(lo.shape, dtype=bool)
    for bound, want in ((lo, 1), (hi, -1)):
        inf = np.isinf(bound)
        s, d = _vs_bound(num, den, bound)
        holds = np.where(inf, (bound > 0) == (want < 0), ~np.isnan(bound) & (s * want >= 0))
        ok &= holds
        dec &= inf | np.isnan(bound) | d
    pos = np.full(lo.shape, np.nan)
    if measure:
        with np.errstate(invalid="ignore"):
            keep = np.isfinite(lo) & np.isfinite(hi) & (lo < hi)
        width = xd.XD.of(_finite_or_zero(hi)) - xd.XD.of(_finite_or_zero(lo))
        l0 = _finite_or_zero(lo)
        if den is None:
            q, d = xd.xd_quotient(num - l0, width)
        else:
            q, d = xd.xd_quotient(num - xd.XD.of(l0) * den, width * den)
        pos = np.where(keep, q, np.nan)
        dec &= ~keep | d
    return ok, pos, dec


def _value_outcome(
    op: _Op, cache: dict, measure: bool
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(ok, positions over the defined rows, sent to the exact tier) of a value operation."""
    n = op.defined.size
    lo = np.asarray(op.low, dtype=np.float64).ravel()
    hi = np.asarray(op.high, dtype=np.float64).ravel()
    ok = np.ones(n, dtype=bool)
    pos = np.full(n, np.nan)
    if fl.exact_forced():
        rows = np.flatnonzero(op.defined)
    else:
        f_ok, f_pos, dec = _value_filter(op, cache, measure)
        ok = np.where(op.defined, f_ok, True)
        pos = f_pos
        rows = np.flatnonzero(op.defined & ~dec)
    if rows.size:
        ex = op.exact.exact_at(rows)
        ok[rows] = contains(lo[rows], hi[rows], ex)
        if measure:
            pos[rows] = exact_positions(lo[rows], hi[rows], ex)
    sent = np.zeros(n, dtype=bool)
    sent[rows] = True
    return ok, pos[op.defined], sent


def _sqrt_ends(low, high, radicand: _Expr, defined, cache) -> tuple[np.ndarray, ...]:
    """low <= sqrt(x) and sqrt(x) <= high (x >= 0) by comparing squares, each end on its
    own (True where not defined), and the rows sent to the exact tier: filtered signs of
    ``x - low^2`` and ``high^2 - x``, exact (``mpq``) where undecided."""
    lo = np.asarray(low, dtype=np.float64).ravel()
    hi = np.asarray(high, dtype=np.float64).ravel()
    lo_ok = np.ones(lo.shape, dtype=bool)
    hi_ok = np.ones(lo.shape, dtype=bool)
    lo_need = defined & np.isfinite(lo) & (lo > 0)
    hi_need = defined & np.isfinite(hi) & (hi >= 0)
    lo_ok[defined] = ((lo == -np.inf) | (np.isfinite(lo) & (lo <= 0)) | lo_need)[defined]
    hi_ok[defined] = (hi == np.inf)[defined] | hi_need[defined]
    if fl.exact_forced():
        rows = np.flatnonzero(lo_need | hi_need)
    else:
        x, _ = radicand.filtered(cache)
        l0, h0 = xd.XD.of(_finite_or_zero(lo)), xd.XD.of(_finite_or_zero(hi))
        s_lo, d_lo = (x - l0 * l0).sign()
        s_hi, d_hi = (h0 * h0 - x).sign()
        lo_ok &= ~lo_need | (s_lo >= 0)
        hi_ok &= ~hi_need | (s_hi >= 0)
        rows = np.flatnonzero((lo_need & ~d_lo) | (hi_need & ~d_hi))
    if rows.size:
        xs = radicand.exact_at(rows)
        for i, xq in zip(rows.tolist(), xs.tolist(), strict=True):
            if lo_need[i]:
                lo_ok[i] = mpq(lo[i]) * mpq(lo[i]) <= xq
            if hi_need[i]:
                hi_ok[i] = mpq(hi[i]) * mpq(hi[i]) >= xq
    sent = np.zeros(lo.shape, dtype=bool)
    sent[rows] = True
    return lo_ok, hi_ok, sent


def _failed_end(op: _Op, rows: np.ndarray, cache: dict) -> list[str]:
    """Which end of ``op``'s result fails to enclose, for the violated ``rows``: "low",
    "high" or "low+high" (decided exactly, like the verdict), "roots" for a quadratic's
    root pair and "range" for a transcendental function's range."""
    if op.kind in ("roots", "transcendental"):
        return ["roots" if op.kind == "roots" else "range"] * rows.size
    sel = np.zeros(np.asarray(op.defined).shape, dtype=bool)
    sel[rows] = True
    if op.kind == "sqrt":
        with fl.force_exact():
            lo_ok, hi_ok = (e[rows] for e in _sqrt_ends(op.low, op.high, op.exact, sel, cache)[:2])
    else:
        lo = np.asarray(op.low, dtype=np.float64).ravel()[rows]
        hi = np.asarray(op.high, dtype=np.float64).ravel()[rows]
        ex = op.exact.exact_at(rows)
        lo_ok = contains(lo, np.full(rows.size, np.inf), ex)
        hi_ok = contains(np.full(rows.size, -np.inf), hi, ex)
    return [
        "+".join(e for e, ok in (("low", a), ("high", b)) if not ok) or "both_ends_hold"
        for a, b in zip(lo_ok.tolist(), hi_ok.tolist(), strict=True)
    ]


def _root_in(lo: float, hi: float, a, b, D, s: int) -> bool:
    """Exact: the root r = (-b + s sqrt(D)) / 2a of a x^2 + b x + c lies in [lo, hi]."""
    for bound, want in ((lo, 1), (hi, -1)):  # r - lo >= 0 and r - hi <= 0
        if math.isnan(bound):
            return False
        if math.isinf(bound):
            if (bound > 0) == (want > 0):
                return False
            continue
        if compare_root(2 * a, b, D, s, mpq(bound)) == -want:
            return False
    return True


def _root_signs(A: xd.XD, B: xd.XD, D: xd.XD, s: int, t: np.ndarray):
    """Filtered (sign of r - t, decided) for the root r = (-B + s sqrt(D)) / 2A (A != 0,
    D >= 0) and finite float64 bounds t: ``2A (r - t) = w + s sqrt(D)`` with
    ``w = -B - 2 A t``, whose sign is that of w where ``s w >= 0`` (0 only if D = 0 too)
    and otherwise that of ``s (D - w^2)`` (as :func:`harness.oracle.compare_root`)."""
    w = -(B + (A * _finite_or_zero(t)).ldexp(1))
    sw, dw = w.sign()
    sq, dq = (D - w * w).sign()
    sd, dd = D.sign()
    same = sw * s > 0
    zero_w = sw == 0
    inner = np.where(same, sw, np.where(zero_w, s * sd, s * sq))
    dec = dw & np.where(same, True, np.where(zero_w, dd, dq))
    sa, _ = A.sign()
    return (sa * inner).astype(np.int8), dec


def _roots_contained(lo0, hi0, lo1, hi1, coefficients, defined, cache) -> tuple[np.ndarray, ...]:
    """The two real roots of A x^2 + B x + C (A != 0) lie one in [lo0, hi0] and the other in
    [lo1, hi1]; and the rows sent to the exact tier. Either pairing is accepted: pbrt orders
    t0, t1 by their low ends (``t0.low > t1.low`` swaps), which need not order overlapping
    enclosures by their roots. Filtered by :func:`_root_signs`, exact (``compare_root``)
    where a sign it needs is undecided."""
    arrays = [np.asarray(a, dtype=np.float64).ravel() for a in (lo0, hi0, lo1, hi1)]
    n = arrays[0].size
    ok = np.ones(n, dtype=bool)
    if fl.exact_forced():
        rows = np.flatnonzero(defined)
    else:
        A, B, C = (c.filtered(cache)[0] for c in coefficients)
        D = B * B - (A * C).ldexp(2)
        ins = {}
        dec = np.ones(n, dtype=bool)
        for k, (lo, hi) in enumerate((arrays[:2], arrays[2:])):
            for s in (-1, 1):
                good = np.ones(n, dtype=bool)
                for bound, want in ((lo, 1), (hi, -1)):
                    inf = np.isinf(bound)
                    sg, d = _root_signs(A, B, D, s, bound)
                    good &= np.where(
                        inf, (bound > 0) != (want > 0), ~np.isnan(bound) & (sg != -want)
                    )
                    dec &= inf | np.isnan(bound) | d
                ins[k, s] = good
        ok = (ins[0, -1] & ins[1, 1]) | (ins[0, 1] & ins[1, -1])
        ok = np.where(defined, ok, True)
        rows = np.flatnonzero(defined & ~dec)
    if rows.size:
        a, b, c = (e.exact_at(rows) for e in coefficients)
        for j, i in enumerate(rows.tolist()):
            D = b[j] * b[j] - 4 * a[j] * c[j]
            l0, h0, l1, h1 = (arr[i] for arr in arrays)
            ok[i] = (
                _root_in(l0, h0, a[j], b[j], D, -1) and _root_in(l1, h1, a[j], b[j], D, 1)
            ) or (_root_in(l0, h0, a[j], b[j], D, 1) and _root_in(l1, h1, a[j], b[j], D, -1))
    sent = np.zeros(n, dtype=bool)
    sent[rows] = True
    return ok, sent


def _products_in_range(prec, *pairs) -> tuple[np.ndarray, np.ndarray]:
    """Cases where every exact endpoint product x*y of the given interval pairs is 0 or lies
    in [tiny / u, max]: the "no underflow or overflow" assumption of Kahan's
    DifferenceOfProducts (its fma residual must be exact) and of everything built on it.
    Returns (in range, sent to the exact tier), (N,) bool each.

    Filter: the float64 product ``p = fl(x y)`` is within a relative ``2^-53`` of the exact
    one when it is normal, so ``2 tiny/u <= |p| <= max / 2`` (or an exact zero factor)
    certifies the product inside, and ``|p| < tiny/u / 2`` (p subnormal or zero included: the
    exact product is then below the least normal) or ``|p| > 2 max`` certifies it outside
    (an overflowed ``p`` of float64 operands is left to the exact tier); only products
    within a factor 2 of either end are compared exactly (``mpq``), and every product under
    :func:`harness.oracle.force_exact`."""
    tiny_f = float(np.finfo(prec.dtype).tiny) / float(prec.unit_roundoff)  # a power of two
    big_f = float(np.finfo(prec.dtype).max)
    tiny, big = mpq(tiny_f), mpq(big_f)
    forced = fl.exact_forced()
    ok = sent = None
    for x, y in pairs:
        for ex in (np.asarray(x.low), np.asarray(x.high)):
            for ey in (np.asarray(y.low), np.asarray(y.high)):
                fin = np.isfinite(ex) & np.isfinite(ey)
                x64 = np.where(fin, ex, 0).astype(prec.dtype).astype(np.float64)
                y64 = np.where(fin, ey, 0).astype(prec.dtype).astype(np.float64)
                with np.errstate(all="ignore"):
                    mag = np.abs(x64 * y64)
                zero = (x64 == 0) | (y64 == 0)
                inside = zero | ((mag >= 2 * tiny_f) & (mag <= big_f / 2))
                outside = ~zero & ((mag < tiny_f / 2) | (mag > 2 * big_f))
                if forced:
                    good = np.zeros_like(fin)
                    near = np.flatnonzero(fin)
                else:
                    good = fin & inside
                    near = np.flatnonzero(fin & ~(inside | outside))
                if near.size:
                    px = exact_or_none(x64[near])
                    py = exact_or_none(y64[near])
                    good[near] = [p == 0 or tiny <= abs(p) <= big for p in (px * py).tolist()]
                ok = good if ok is None else ok & good
                asked = np.zeros(fin.shape, dtype=bool)
                asked[near] = True
                sent = asked if sent is None else sent | asked
    return ok, sent


@dataclass
class _Op:
    """One operation checked for enclosure: the result interval and how to decide it."""

    name: str
    low: Any  # (N,) floats; a quadratic's (t0.low, t1.low)
    high: Any
    exact: Any  # _Expr (value; sqrt: the radicand), the coefficients' _Expr (roots) or
    # (fn, operand low, operand high) (transcendental)
    defined: np.ndarray  # bool: there is an exact value to enclose
    kind: str = "value"  # "value" | "sqrt" | "roots" | "transcendental"


def _pick(a: np.ndarray) -> _Expr:
    """The exact value of one pick."""
    return _Expr(lambda v: v(a), (a,))


def _quadratic_op(solved, coefficients, nonzero_a, claimed, cache) -> tuple[_Op, np.ndarray]:
    """The "quadratic" check of ``solved = (ok, t0, t1)`` (EFloat or Interval Quadratic) for
    the equation with exact ``coefficients`` (picks a, b, c): claimed where a != 0, the exact
    roots are real, the routine reported them, and ``claimed`` (the routine's assumptions)
    holds. Also returns the rows whose discriminant sign went to the exact tier."""
    ok, t0, t1 = solved
    exprs = tuple(_pick(c) for c in coefficients)
    finite = exprs[0].finite() & exprs[1].finite() & exprs[2].finite()
    need = finite & nonzero_a & np.asarray(ok) & claimed
    real = np.zeros(need.shape, dtype=bool)
    if fl.exact_forced():
        rows = np.flatnonzero(need)
    else:
        A, B, C = (e.filtered(cache)[0] for e in exprs)
        s, d = (B * B - (A * C).ldexp(2)).sign()
        real = need & d & (s >= 0)
        rows = np.flatnonzero(need & ~d)
    if rows.size:
        xa, xb, xc = (e.exact_at(rows) for e in exprs)
        real[rows] = [d >= 0 for d in (xb * xb - 4 * xa * xc).tolist()]
    sent = np.zeros(need.shape, dtype=bool)
    sent[rows] = True
    op = _Op(
        "quadratic",
        (np.asarray(t0.low), np.asarray(t0.high)),
        (np.asarray(t1.low), np.asarray(t1.high)),
        exprs,
        real,
        "roots",
    )
    return op, sent


def _enclosure_outcome(ops: list[_Op], n: int, cache: dict) -> tuple[Evaluation, np.ndarray]:
    """The verdicts, metrics and signatures of the operations, and the cases any value,
    square-root or quadratic check sent to the exact tier."""
    violated = np.zeros(n, dtype=bool)
    first_bad = np.full(n, "", dtype=object)
    endpoint = np.full(n, None, dtype=object)
    metrics: dict[str, Metric] = {}
    positions = []
    undecided = np.zeros(n, dtype=bool)
    sent_any = np.zeros(n, dtype=bool)
    measure = MEASURE.get()  # off in Property.violates: the metrics are most of the time
    for op in ops:
        if op.kind == "transcendental":
            ok, und, sent = _transcendental_contained(op.low, op.high, op.exact, op.defined)
            undecided |= und
            if measure:
                name = f"oracle.filter_failed.{op.name}"
                metrics[name] = Metric.of(sent[op.defined].astype(np.int64))
        elif op.kind == "sqrt":
            lo_ok, hi_ok, sent = _sqrt_ends(op.low, op.high, op.exact, op.defined, cache)
            ok = lo_ok & hi_ok
            sent_any |= sent
        elif op.kind == "roots":
            ok, sent = _roots_contained(*op.low, *op.high, op.exact, op.defined, cache)
            sent_any |= sent
        else:
            ok, pos, sent = _value_outcome(op, cache, measure)
            sent_any |= sent
            if measure:
                positions.append(pos)
        bad = ~ok & ~undecided
        new = np.flatnonzero(bad & (first_bad == ""))
        first_bad[new] = op.name
        if new.size:
            endpoint[new] = _failed_end(op, new, cache)
        violated |= bad
        if not measure:
            continue
        metrics[f"violated.{op.name}"] = Metric.of(bad[op.defined].astype(np.int64))
        if op.kind not in ("roots", "transcendental"):
            metrics[f"width_ulps.{op.name}"] = Metric.of(
                _width_ulps(np.asarray(op.low).ravel(), np.asarray(op.high).ravel())[op.defined]
            )
    if positions:
        pos = np.concatenate(positions)
        metrics["position"] = Metric.of(pos)
        # Tightness: distance of the exact value from the midpoint over the half-width
        # (<= 1 inside the interval), the "actual error over claimed bound" the report draws.
        metrics["ratio"] = Metric.of(np.abs(2 * pos - 1))
    final = violated & ~undecided
    ev = Evaluation(
        violated=final,
        undecided=undecided,
        metrics=metrics,
        answer={"first_bad": first_bad},
        # the sub-claim: the first operation (in the fixed order above) that fails to
        # enclose, and which end of its result misses the exact value
        signature={
            "operation": np.where(final, first_bad, None),
            "endpoint": np.where(final, endpoint, None),
        },
    )
    return ev, sent_any


def _transcendental_contained(low, high, operand, defined):
    """Per case, :func:`transcendental_enclosed` of the result [low, high] for the operand
    interval; ``operand`` is (fn, operand_low, operand_high). Returns (ok, undecided, sent
    to the exact tier): the double-double filter
    (:func:`~harness.oracle.transcendental.enclosed_filtered`) decides first, mpmath the
    rest (every case under :func:`harness.oracle.force_exact`)."""
    fn, olo, ohi = operand
    lo, hi = np.asarray(low).ravel(), np.asarray(high).ravel()
    olo, ohi = np.asarray(olo).ravel(), np.asarray(ohi).ravel()
    ok = np.ones(len(lo), dtype=bool)
    und = np.zeros(len(lo), dtype=bool)
    rows = np.flatnonzero(defined)
    exact_tier = np.zeros(len(lo), dtype=bool)
    if rows.size and not fl.exact_forced():
        enc, dec = enclosed_filtered(fn, olo[rows], ohi[rows], lo[rows], hi[rows])
        ok[rows[dec]] = enc[dec]
        rows = rows[~dec]
    exact_tier[rows] = True
    for i in rows:
        ok[i], und[i] = transcendental_enclosed(fn, olo[i], ohi[i], lo[i], hi[i])
    return ok | und, und, exact_tier


def _enclosure_scores(
    ops: list[_Op], n: int, cache: dict, rows: np.ndarray | None = None
) -> np.ndarray:
    """Per case, the hunting score of ``interval.enclosure``: over the value operations, the
    signed distance of the exact result to the nearest bound in ulps of that bound, negative
    inside (-min(ex - low, high - ex) / ulp), positive outside (how far past the bound).
    Computed exactly and rounded once (+-inf past the float64 range); -inf where no operation
    has a finite interval. With
    ``rows``, only those cases are scored (NaN elsewhere): a batch scores its violations.

    Rounding is monotone, so the rounded maximum is the maximum of the two rounded
    distances, each the correctly rounded quotient ``(low den - num) / (ulp den)`` or
    ``(num - high den) / (ulp den)`` (:func:`~harness.oracle.xd.xd_quotient`); the
    exact tier (``mpq``) scores the rows where either is undecided, or every row under
    :func:`harness.oracle.force_exact`."""
    score = np.full(n, -np.inf)
    if rows is not None:
        score[np.setdiff1d(np.arange(n), rows)] = np.nan
    forced = fl.exact_forced()
    for op in ops:
        if op.kind != "value":
            continue
        lo = np.asarray(op.low, dtype=np.float64).ravel()
        hi = np.asarray(op.high, dtype=np.float64).ravel()
        with np.errstate(all="ignore"):  # ulp(+-inf) is NaN; those cases are skipped below
            ulo = np.abs(np.asarray(rf.ulp(np.asarray(op.low).ravel()), dtype=np.float64))
            uhi = np.abs(np.asarray(rf.ulp(np.asarray(op.high).ravel()), dtype=np.float64))
            good = np.isfinite(ulo) & (ulo > 0) & np.isfinite(uhi) & (uhi > 0)
        picked = op.defined if rows is None else op.defined & ~np.isnan(score)
        idx = np.flatnonzero(picked & good)
        if not idx.size:
            continue
        exact_rows = idx
        if not forced:
            num, den = op.exact.filtered(cache)
            num = num.take(idx)
            d = None if den is None else den[idx]

            def times_den(x, d=d):
                return xd.XD.of(x) if d is None else xd.XD.of(x) * d

            q_below, d_below = xd.xd_quotient(times_den(lo[idx]) - num, times_den(ulo[idx]))
            q_above, d_above = xd.xd_quotient(num - times_den(hi[idx]), times_den(uhi[idx]))
            known = d_below & d_above
            ki = idx[known]
            score[ki] = np.maximum(score[ki], np.maximum(q_below[known], q_above[known]))
            exact_rows = idx[~known]
        if not exact_rows.size:
            continue
        xs = op.exact.exact_at(exact_rows)
        for i, x in zip(exact_rows.tolist(), xs.tolist(), strict=True):
            below = (mpq(lo[i]) - x) / mpq(ulo[i])  # > 0: the exact value is under low
            above = (x - mpq(hi[i])) / mpq(uhi[i])  # > 0: over high
            s = _rounded(max(below, above))
            score[i] = max(score[i], s)
    return score


def _operands(batch: Any, k: int) -> tuple[np.ndarray, ...]:
    a = batch.arrays
    arity = a["value"].shape[1]
    j = k % arity
    return a["value"][:, j], a["error"][:, j], a["low"][:, j], a["high"][:, j], a["pick"][:, j]


# ---------------------------------------------------------------------------------------------
# efloat.enclosure


class EFloatEnclosure(ReferenceProperty):
    """pbrt-v3 EFloat operations enclose the exact result of their operands' exact values."""

    base_id = "efloat.enclosure"
    claim = (
        "Every pbrt-v3 EFloat operation (+ - * / neg abs sqrt, chains, and Quadratic on exact "
        "coefficients) returns [low, high] containing the exact result for any exact operand "
        "values in the operands' intervals."
    )
    families = ("interval_operands",)
    family_params = {"interval_operands": {"arity": 3}}
    metrics = {
        "position": "(exact - low) / (high - low) over every operation",
        "ratio": "|exact - midpoint| / half-width over every operation (<= 1 when enclosed)",
        "width_ulps.<op>": "result width in ulps per operation",
        "violated.<op>": "1 where the operation does not enclose",
    }
    score_description = (
        "how far past its nearer bound the exact result lies, in ulps of that bound, the "
        "largest over the value operations (exact, rounded once; negative when every value "
        "operation encloses and the violation is in Sqrt, Quadratic or Sin/Cos/ACos)"
    )

    def evaluate(self, batch: Any) -> Evaluation:
        prec = batch.prec
        (va, ea, _, _, pa), (vb, eb, _, _, pb), (vc, ec, _, _, pc) = (
            _operands(batch, k) for k in range(3)
        )
        with np.errstate(all="ignore"):
            A, B, C = ef.EFloat(va, ea, prec), ef.EFloat(vb, eb, prec), ef.EFloat(vc, ec, prec)
        n = batch.n_cases
        nz_b = pb != 0
        nz_a = pa != 0
        ops: list[_Op] = []
        cache: dict = {}

        def op(name, e, num, args, defined=None, kind="value", den=None):
            expr = _Expr(num, args, den)
            ok = expr.finite() if defined is None else defined & expr.finite()
            ops.append(_Op(name, np.asarray(e.low), np.asarray(e.high), expr, ok, kind))

        with np.errstate(all="ignore"):
            op("add", A + B, lambda v: v(pa) + v(pb), (pa, pb))
            op("sub", A - B, lambda v: v(pa) - v(pb), (pa, pb))
            op("mul", A * B, lambda v: v(pa) * v(pb), (pa, pb))
            op("div", A / B, lambda v: v(pa), (pa,), nz_b, den=pb)
            op("neg", -A, lambda v: -v(pa), (pa,))
            op("abs", abs(A), lambda v: v(np.abs(pa)), (pa,))
            # sqrt: pbrt's bound assumes low >= 0 (a negative low gives a NaN endpoint).
            sq_ok = np.asarray(A.low) >= 0
            op("sqrt", A.sqrt(), lambda v: v(pa), (pa,), sq_ok, kind="sqrt")
            chain = (A * B + C) * A - B
            op(
                "chain_mul_add",
                chain,
                lambda v: (v(pa) * v(pb) + v(pc)) * v(pa) - v(pb),
                (pa, pb, pc),
            )
            ratio_chain = (A - C) / B + abs(C)
            # (a - c) / b + |c| = ((a - c) + |c| b) / b
            abs_c = np.abs(pc)
            op(
                "chain_div_abs",
                ratio_chain,
                lambda v: (v(pa) - v(pc)) + v(abs_c) * v(pb),
                (pa, pc, pb),
                nz_b,
                den=pb,
            )
            # Quadratic on exact (point) coefficients, the domain of its documented bound; the
            # coefficient-error case is pbrt-v3#44 (docs/findings.md, "Numeric core").
            pa_, pb_, pc_ = (ef.EFloat(p, prec.type(0), prec) for p in (pa, pb, pc))
            # pbrt's EFloat is float32, whose Quadratic has an exact double discriminant; the
            # float64 extension rounds its discriminant unaccounted (robustray.efloat.quadratic
            # docstring), so only the float32 roots are claimed (float64: docs/findings.md).
            claimed = prec.name == "float32"
            quad, sent_disc = _quadratic_op(
                ef.quadratic(pa_, pb_, pc_), (pa, pb, pc), nz_a, claimed, cache
            )
            ops.append(quad)
        ev, sent = _enclosure_outcome(ops, n, cache)
        ev.score = _enclosure_scores(ops, n, cache, np.flatnonzero(ev.violated))
        ev.metrics["excluded.sqrt_negative_low"] = Metric.of((~sq_ok).astype(np.int64))
        if MEASURE.get():
            ev.metrics["oracle.filter_failed"] = Metric.of((sent | sent_disc).astype(np.int64))
        if DETAIL.get():
            ev.oracle = {"a": exact_or_none(pa), "b": exact_or_none(pb), "c": exact_or_none(pc)}
            ev.answer.update(
                {
                    "a_low": np.asarray(A.low),
                    "a_high": np.asarray(A.high),
                    "b_low": np.asarray(B.low),
                    "b_high": np.asarray(B.high),
                    "c_low": np.asarray(C.low),
                    "c_high": np.asarray(C.high),
                    "mul_low": np.asarray((A * B).low),
                    "mul_high": np.asarray((A * B).high),
                }
            )
        return ev


# ---------------------------------------------------------------------------------------------
# interval.enclosure


def _near_tie_b(low_a, high_a, b_low, prec) -> np.ndarray:
    """b.high making a.low * b.high nearly equal to a.high * b.low (the DoP near-tie).

    Rounded once to the working dtype; where it is not a valid upper end (not finite, or
    below b.low) b.low itself is used. These are the operands of the finding in
    docs/findings.md ("pbrt-v4 Interval DifferenceOfProducts is not an enclosure").
    """
    with np.errstate(all="ignore"):
        cand = (
            high_a.astype(np.float64) * b_low.astype(np.float64) / low_a.astype(np.float64)
        ).astype(prec.dtype)
        valid = np.isfinite(cand) & (cand >= b_low)
    return np.where(valid, cand, b_low).astype(prec.dtype)


_TRIG_ANCHORS = (0.0, 0.5, 1.0, 1.5, 2.0, 2.0001)  # multiples of pi; 2.0001*pi is the limit
_ACOS_ANCHORS = (-1.0, -0.5, 0.0, 0.5, 1.0)


def _anchored(anchor: np.ndarray, steps: np.ndarray, prec) -> np.ndarray:
    """anchor (rounded to the working dtype) moved `steps` spacings: operand generation only."""
    a = anchor.astype(prec.dtype)
    return (a.astype(np.float64) + steps * np.spacing(a).astype(np.float64)).astype(prec.dtype)


def _derived_operands(x: iv.Interval, y: iv.Interval, prec, fn: str) -> iv.Interval:
    """Endpoint-biased operands for Sin/Cos (in pbrt's domain [0, 2.0001*pi]) or ACos (around
    -1, -0.5, 0, 0.5, 1), derived deterministically from the bits of two batch operands: each
    end lies within 64 spacings of an anchor, or (a third of the cases) the interval is a
    point. The batch's own operands rarely fall in these domains."""
    bx = rf.float_to_bits(np.asarray(x.low)).astype(np.int64)
    by = rf.float_to_bits(np.asarray(y.high)).astype(np.int64)
    if fn == "acos":
        anchors = np.array(_ACOS_ANCHORS)
        a0, a1 = anchors[bx % 5], anchors[by % 5]
    else:
        pi = float(prec.type(np.pi))
        anchors = np.array(_TRIG_ANCHORS) * pi
        a0, a1 = anchors[bx % 6], anchors[by % 6]
    lo = _anchored(a0, (bx >> 4) % 129 - 64, prec)
    hi = _anchored(a1, (by >> 4) % 129 - 64, prec)
    hi = np.where(by % 3 == 0, lo, hi)
    if fn != "acos":
        limit = prec.type(2.0001) * prec.type(np.pi)
        lo, hi = (np.clip(v, prec.type(0), limit).astype(prec.dtype) for v in (lo, hi))
    return iv.Interval(lo, hi, prec)


class IntervalEnclosure(ReferenceProperty):
    """pbrt-v4 Interval operations enclose the exact result of their operands' exact values."""

    base_id = "interval.enclosure"
    has_corrected = True
    claim = (
        "Every pbrt-v4 Interval operation (+ - * / neg abs Sqr Sqrt FMA MulPow2 "
        "DifferenceOfProducts SumOfProducts SumSquares Quadratic, the Float shortcuts, "
        "chains, Floor/Ceil, Min/Max, and Sin/Cos/ACos over their whole operand interval) "
        "returns [low, high] containing the exact result for any exact operand values in the "
        "operands' intervals."
    )
    families = ("interval_operands",)
    family_params = {"interval_operands": {"arity": 4}}
    metrics = {
        **EFloatEnclosure.metrics,
        "oracle.filter_failed.<fn>": "1 per Sin, Cos or ACos case whose enclosure the "
        "double-double filter left to mpmath",
        "oracle.filter_failed.products_in_range": "1 per case with an endpoint product "
        "(DifferenceOfProducts, SumOfProducts, Quadratic) the float64 range filter left to "
        "mpq",
    }
    score_description = EFloatEnclosure.score_description

    def _dop(self) -> Callable:
        return (
            iv.difference_of_products
            if self.variant == "faithful"
            else iv.difference_of_products_conservative
        )

    def _sop(self) -> Callable:
        return iv.sum_of_products if self.variant == "faithful" else iv.sum_of_products_conservative

    hunt_family = "interval_operands"

    def hunt_strategy(self, prec: Any) -> Any:
        """One-case ``interval_operands`` batches (arity 4, mixed magnitudes)."""
        return self.hunt_family_strategy(prec)

    def score(self, case: Any, target: Any) -> float:
        """The exact result's signed distance to the nearest bound, in ulps (negative inside;
        > 0 is a violation): see :func:`_enclosure_scores`."""
        return float(self.evaluate(case, scores=True).oracle["enclosure_score"][0])

    def evaluate(self, batch: Any, *, scores: bool = False) -> Evaluation:
        prec = batch.prec
        parts = [_operands(batch, k) for k in range(4)]
        I = [iv.Interval(p[2], p[3], prec) for p in parts]
        picks = [p[4] for p in parts]
        pa, pb, pc, pd = picks
        a, b, c, d = I
        n = batch.n_cases
        nz = [p != 0 for p in picks]
        tiny = float(np.finfo(prec.dtype).tiny)
        ops: list[_Op] = []
        cache: dict = {}
        dop, sop = self._dop(), self._sop()

        def op(name, r, num, args, defined=None, kind="value", den=None):
            expr = _Expr(num, args, den)
            ok = expr.finite() if defined is None else defined & expr.finite()
            ops.append(_Op(name, np.asarray(r.low), np.asarray(r.high), expr, ok, kind))

        with np.errstate(all="ignore"):
            op("add", a + b, lambda v: v(pa) + v(pb), (pa, pb))
            op("sub", a - b, lambda v: v(pa) - v(pb), (pa, pb))
            op("mul", a * b, lambda v: v(pa) * v(pb), (pa, pb))
            op("div", a / b, lambda v: v(pa), (pa,), nz[1], den=pb)
            op("neg", -a, lambda v: -v(pa), (pa,))
            abs_a = np.abs(pa)
            op("abs", abs(a), lambda v: v(abs_a), (pa,))
            op("sqr", iv.sqr(a), lambda v: v(pa) * v(pa), (pa,))
            op("sqrt", iv.sqrt(a), lambda v: v(pa), (pa,), pa >= 0, kind="sqrt")
            op("fma", iv.fma(a, b, c), lambda v: v(pa) * v(pb) + v(pc), (pa, pb, pc))
            # MulPow2 is exact unless it underflows (documented: no nudge); check it where
            # the exact product stays normal or is zero: |a / 4| >= tiny, exactly |a| >= 4 tiny.
            s = prec.type(0.25)
            quarter = pa.astype(np.float64) * 0.25  # exact where normal (checked below)
            normal = (pa == 0) | (np.abs(pa.astype(np.float64)) >= 4 * tiny)
            op("mul_pow2", iv.mul_pow2(s, a), lambda v: v(quarter), (pa,), normal)
            in_range, sent = _products_in_range(prec, (a, b), (c, d))
            dop_r = dop(a, b, c, d)
            op(
                "difference_of_products",
                dop_r,
                lambda v: v(pa) * v(pb) - v(pc) * v(pd),
                (pa, pb, pc, pd),
                in_range,
            )
            op(
                "sum_of_products",
                sop(a, b, c, d),
                lambda v: v(pa) * v(pb) + v(pc) * v(pd),
                (pa, pb, pc, pd),
                in_range,
            )
            op(
                "sum_squares",
                iv.sum_squares(a, b, c),
                lambda v: v(pa) * v(pa) + v(pb) * v(pb) + v(pc) * v(pc),
                (pa, pb, pc),
            )
            # Float shortcuts: the other operand's exact pick is the Float.
            fb, fc = picks[1], picks[2]
            op("float_mul", fb * a, lambda v: v(pb) * v(pa), (pa, pb))
            op("float_add", a + fb, lambda v: v(pa) + v(pb), (pa, pb))
            op("float_sub", fb - a, lambda v: v(pb) - v(pa), (pa, pb))
            op("div_float", a / fb, lambda v: v(pa), (pa,), nz[1], den=pb)
            op("float_div", fc / a, lambda v: v(pc), (pc,), nz[0], den=pa)
            # (a - b)^2 c + d / c = ((a - b)^2 c^2 + d) / c
            op(
                "chain",
                iv.sqr(a - b) * c + d / fc,
                lambda v: ((v(pa) - v(pb)) * (v(pa) - v(pb))) * (v(pc) * v(pc)) + v(pd),
                (pa, pb, pd),
                nz[2],
                den=pc,
            )
            # The DoP near-tie (docs/findings.md): b's upper end chosen so that a.low * b.high
            # ~ a.high * b.low, and the point operands z = -a.low, w = -b.high cancel the pair
            # lo*hi exactly: x*y - z*w = 0 at x = a.low, y = b.high.
            bt_hi = _near_tie_b(a.low, a.high, b.low, prec)
            bt = iv.Interval(b.low, bt_hi, prec)
            a_lo = np.asarray(a.low)
            z = iv.Interval(-a_lo, None, prec)
            w = iv.Interval(-bt_hi, None, prec)
            tie_ok, sent_tie = _products_in_range(prec, (a, bt), (z, w))
            neg_lo, neg_bt = -a_lo, -bt_hi
            op(
                "difference_of_products_near_tie",
                dop(a, bt, z, w),
                lambda v: v(a_lo) * v(bt_hi) - v(neg_lo) * v(neg_bt),
                (a_lo, bt_hi),
                tie_ok,
            )
            # Floor/Ceil and Min/Max (Floats): exact bounds of the picks.
            ops.append(
                _Op(
                    "floor_ceil",
                    np.asarray(iv.floor(a)),
                    np.asarray(iv.ceil(a)),
                    _pick(pa),
                    _pick(pa).finite(),
                )
            )
            mn, mx = np.asarray(iv.minimum(a, b)), np.asarray(iv.maximum(a, b))
            both = np.isfinite(pa) & np.isfinite(pb)
            for name, pick in (("min", np.minimum), ("max", np.maximum)):
                ops.append(_Op(name, mn, mx, _pick(np.where(both, pick(pa, pb), 0)), both))
            # Sin, Cos, ACos on derived domain operands: the whole range {f(x) : x in I} is
            # checked (endpoints and critical points), certified with mpmath.
            for name in ("sin", "cos", "acos"):
                src = _derived_operands(
                    a if name != "cos" else c, b if name != "cos" else d, prec, name
                )
                f = getattr(iv, name if self.variant == "faithful" else f"{name}_conservative")
                r = f(src)
                ops.append(
                    _Op(
                        name,
                        np.asarray(r.low),
                        np.asarray(r.high),
                        (name, np.asarray(src.low), np.asarray(src.high)),
                        np.ones(n, dtype=bool),
                        "transcendental",
                    )
                )
            # Quadratic, with the exact picks as the coefficients of the equation to solve.
            four_a = iv.mul_pow2(prec.type(4), a)
            claimed, sent_quadratic = _products_in_range(prec, (b, b), (four_a, c))
            quad, sent_disc = _quadratic_op(
                iv.quadratic(a, b, c), (pa, pb, pc), nz[0], claimed, cache
            )
            ops.append(quad)
        ev, sent_values = _enclosure_outcome(ops, n, cache)
        ev.score = _enclosure_scores(ops, n, cache, np.flatnonzero(ev.violated))
        ev.metrics["excluded.products_out_of_range"] = Metric.of((~in_range).astype(np.int64))
        if MEASURE.get():
            ev.metrics["oracle.filter_failed.products_in_range"] = Metric.of(
                (sent | sent_tie | sent_quadratic).astype(np.int64)
            )
            ev.metrics["oracle.filter_failed"] = Metric.of(
                (sent_values | sent_disc).astype(np.int64)
            )
        if DETAIL.get() or scores:
            ev.oracle = {k: exact_or_none(p) for k, p in zip("abcd", picks, strict=True)}
        if scores:
            ev.oracle["enclosure_score"] = _enclosure_scores(ops, n, cache)
        if DETAIL.get():
            ev.answer.update(
                {
                    **{
                        f"{k}_{e}": np.asarray(getattr(i, e))
                        for k, i in zip("abcd", I, strict=True)
                        for e in ("low", "high")
                    },
                    "dop_low": np.asarray(dop_r.low),
                    "dop_high": np.asarray(dop_r.high),
                }
            )
        return ev


register_reference(NextUpDown, GammaBound, EFloatEnclosure, IntervalEnclosure)
