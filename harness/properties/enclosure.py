"""The enclosure checks of ``efloat.enclosure`` and ``interval.enclosure``.

Each operation's exact result is a rational function of the operands' exact picks (floats),
written once as an expression (:class:`Expr`) and evaluated two ways: in
:class:`~harness.oracle.xd.XD` (double-double with its own exponent, the whole float
range, a proven error bound) for every case, and in exact rationals (``mpq``) for the cases
the filter leaves undecided, or every case under :func:`harness.oracle.force_exact`.
Comparisons with an endpoint ``e`` are signs of ``num - e den`` (``den`` an exact nonzero
pick or 1), the position metric the correctly rounded quotient of
``num - low den`` by ``(high - low) den`` (:func:`~harness.oracle.xd.xd_quotient`).
Square roots are decided by comparing squares, a quadratic's roots by
:func:`harness.oracle.compare_root`, and Sin, Cos and ACos by the oracle's certified
comparisons (:mod:`harness.oracle.transcendental`, its own double-double filter in front of
mpmath), which leave a case undecided rather than guess.

A property lists its operations in an :class:`Ops` (the order names the first failing one
in the failure signature) and reads them with :func:`enclosure_outcome` (verdicts, metrics,
signature) and :func:`enclosure_scores` (its hunting score).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from gmpy2 import mpq

import robustray.floats as rf
from harness.oracle import compare_root, contains, transcendental_enclosed, xd
from harness.oracle import filters as fl
from harness.oracle.transcendental import enclosed_filtered

from .base import MEASURE
from .metric import Metric
from .reference import Evaluation, exact_or_none, finite_or_zero, width_ulps

__all__ = [
    "Expr",
    "Op",
    "Ops",
    "enclosure_outcome",
    "enclosure_scores",
    "exact_pick",
    "exact_positions",
    "operands",
    "products_in_range",
    "quadratic_op",
]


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


class Expr:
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
                    cache[key] = (a, xd.XD.of(finite_or_zero(a)))
                return cache[key][1]

            den = None if self.den is None else finite_or_zero(self.den)
            self._xd = (xd.XD.of(self.num(conv)), den)
        return self._xd


def _vs_bound(num: xd.XD, den, bound: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(sign of num / den - bound, decided) for finite float64 bounds (den: floats or None)."""
    b = finite_or_zero(bound)
    if den is None:
        return (num - b).sign()
    s, d = (num - xd.XD.of(b) * den).sign()
    return (s * np.sign(den)).astype(np.int8), d


def _value_filter(op: Op, cache: dict, measure: bool):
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
        width = xd.XD.of(finite_or_zero(hi)) - xd.XD.of(finite_or_zero(lo))
        l0 = finite_or_zero(lo)
        if den is None:
            q, d = xd.xd_quotient(num - l0, width)
        else:
            q, d = xd.xd_quotient(num - xd.XD.of(l0) * den, width * den)
        pos = np.where(keep, q, np.nan)
        dec &= ~keep | d
    return ok, pos, dec


def _value_outcome(op: Op, cache: dict, measure: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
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


def _sqrt_ends(low, high, radicand: Expr, defined, cache) -> tuple[np.ndarray, ...]:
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
        l0, h0 = xd.XD.of(finite_or_zero(lo)), xd.XD.of(finite_or_zero(hi))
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


def _failed_end(op: Op, rows: np.ndarray, cache: dict) -> list[str]:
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
    w = -(B + (A * finite_or_zero(t)).ldexp(1))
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


def products_in_range(prec, *pairs) -> tuple[np.ndarray, np.ndarray]:
    """Cases where every exact endpoint product x*y of the given interval pairs is 0 or lies
    in [tiny / u, max]: the "no underflow or overflow" assumption of Kahan's
    DifferenceOfProducts (its fma residual must be exact) and of everything built on it.
    Returns (in range, sent to the exact tier), (N,) bool each.

    Filter: the float64 product ``p = fl(x y)`` is within a relative ``2^-53`` of the exact
    one when it is normal, so ``2 tiny/u <= |p| <= max / 2`` (or an exact zero factor)
    certifies the product inside, and ``|p| < tiny/u / 2`` (p subnormal or zero included: the
    exact product is then below the least normal) or ``|p| > 2 max`` certifies it outside,
    as does an overflowed ``p`` of float64 operands (round to nearest overflows only for an
    exact magnitude of at least ``2^1024 - 2^970``, above the largest float64); only
    products within a factor 2 of either end are compared exactly (``mpq``), and every
    product under :func:`harness.oracle.force_exact`. Products of float32 operands are exact
    in float64 and compared with both ends directly."""
    tiny_f = float(np.finfo(prec.dtype).tiny) / float(prec.unit_roundoff)  # a power of two
    big_f = float(np.finfo(prec.dtype).max)
    tiny, big = mpq(tiny_f), mpq(big_f)
    forced = fl.exact_forced()
    # A product of two float32 values (24 significant bits each, exponents within float32's
    # range) is exact in float64: it is compared with the ends directly.
    exact_products = prec.dtype == np.float32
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
                if exact_products:
                    inside = zero | ((mag >= tiny_f) & (mag <= big_f))
                    outside = ~inside
                else:
                    inside = zero | ((mag >= 2 * tiny_f) & (mag <= big_f / 2))
                    outside = ~zero & ((mag < tiny_f / 2) | (mag > 2 * big_f) | np.isinf(mag))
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
class Op:
    """One operation checked for enclosure: the result interval and how to decide it."""

    name: str
    low: Any  # (N,) floats; a quadratic's (t0.low, t1.low)
    high: Any
    exact: Any  # Expr (value; sqrt: the radicand), the coefficients' Expr (roots) or
    # (fn, operand low, operand high) (transcendental)
    defined: np.ndarray  # bool: there is an exact value to enclose
    kind: str = "value"  # "value" | "sqrt" | "roots" | "transcendental"


def exact_pick(a: np.ndarray) -> Expr:
    """The exact value of one pick."""
    return Expr(lambda v: v(a), (a,))


class Ops(list):
    """The operations an enclosure property checks, in order: the first that fails on a case
    names it in the failure signature."""

    def value(
        self,
        name: str,
        result: Any,
        num: Callable,
        args: tuple,
        defined: np.ndarray | None = None,
        kind: str = "value",
        den: np.ndarray | None = None,
    ) -> None:
        """Check ``result`` (an EFloat or Interval) against the exact ``num(args) / den``
        (:class:`Expr`), on the rows where ``defined`` holds (every row if None) and every pick
        is finite; ``kind="sqrt"`` makes ``num`` the radicand of a square root."""
        expr = Expr(num, args, den)
        ok = expr.finite() if defined is None else defined & expr.finite()
        self.append(Op(name, np.asarray(result.low), np.asarray(result.high), expr, ok, kind))

    def arithmetic(self, a: Any, b: Any, pa: np.ndarray, pb: np.ndarray) -> None:
        """+ - * / neg abs of ``a`` and ``b`` (EFloat or Interval operands, whose exact picks
        are ``pa`` and ``pb``): the operations pbrt-v3's EFloat and pbrt-v4's Interval share."""
        abs_a = np.abs(pa)
        self.value("add", a + b, lambda v: v(pa) + v(pb), (pa, pb))
        self.value("sub", a - b, lambda v: v(pa) - v(pb), (pa, pb))
        self.value("mul", a * b, lambda v: v(pa) * v(pb), (pa, pb))
        self.value("div", a / b, lambda v: v(pa), (pa,), pb != 0, den=pb)
        self.value("neg", -a, lambda v: -v(pa), (pa,))
        self.value("abs", abs(a), lambda v: v(abs_a), (pa,))


def quadratic_op(solved, coefficients, nonzero_a, claimed, cache) -> tuple[Op, np.ndarray]:
    """The "quadratic" check of ``solved = (ok, t0, t1)`` (EFloat or Interval Quadratic) for
    the equation with exact ``coefficients`` (picks a, b, c): claimed where a != 0, the exact
    roots are real, the routine reported them, and ``claimed`` (the routine's assumptions)
    holds. Also returns the rows whose discriminant sign went to the exact tier."""
    ok, t0, t1 = solved
    exprs = tuple(exact_pick(c) for c in coefficients)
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
    op = Op(
        "quadratic",
        (np.asarray(t0.low), np.asarray(t0.high)),
        (np.asarray(t1.low), np.asarray(t1.high)),
        exprs,
        real,
        "roots",
    )
    return op, sent


def enclosure_outcome(ops: list[Op], n: int, cache: dict) -> tuple[Evaluation, np.ndarray]:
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
                metrics[name] = Metric.of(sent[op.defined].astype(np.int64), per_case=False)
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
                positions.append((pos, np.flatnonzero(op.defined)))
        bad = ~ok & ~undecided
        new = np.flatnonzero(bad & (first_bad == ""))
        first_bad[new] = op.name
        if new.size:
            endpoint[new] = _failed_end(op, new, cache)
        violated |= bad
        if not measure:
            continue
        # The readings of the cases where the operation is defined name those cases.
        on = np.flatnonzero(op.defined)
        metrics[f"violated.{op.name}"] = Metric.of(bad[op.defined].astype(np.int64), rows=on)
        if op.kind not in ("roots", "transcendental"):
            metrics[f"width_ulps.{op.name}"] = Metric.of(
                width_ulps(np.asarray(op.low).ravel(), np.asarray(op.high).ravel())[op.defined],
                rows=on,
            )
    if positions:
        pos = np.concatenate([p for p, _ in positions])
        rows = np.concatenate([r for _, r in positions])
        metrics["position"] = Metric.of(pos, rows=rows)
        # Tightness: distance of the exact value from the midpoint over the half-width
        # (<= 1 inside the interval), the "actual error over claimed bound" the report draws.
        metrics["ratio"] = Metric.of(np.abs(2 * pos - 1), rows=rows)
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
        # float32 bounds lie far enough from the exact values for the float64 stage
        coarse = lo.dtype == np.float32
        enc, dec = enclosed_filtered(
            fn, olo[rows], ohi[rows], lo[rows], hi[rows], float64_first=coarse
        )
        ok[rows[dec]] = enc[dec]
        rows = rows[~dec]
    exact_tier[rows] = True
    for i in rows:
        ok[i], und[i] = transcendental_enclosed(fn, olo[i], ohi[i], lo[i], hi[i])
    return ok | und, und, exact_tier


def enclosure_scores(
    ops: list[Op], n: int, cache: dict, rows: np.ndarray | None = None
) -> np.ndarray:
    """Per case, the hunting score of ``interval.enclosure``: over the value operations, the
    signed distance of the exact result to the nearest bound in ulps of that bound, negative
    inside (-min(ex - low, high - ex) / ulp), positive outside (how far past the bound).
    Computed exactly and rounded once (+-inf past the float64 range); -inf where no operation
    has a finite interval. A NaN bound of an operation claimed on the case encloses nothing:
    +inf, the worst score, so that such a violation ranks first rather than by its case's
    other operations. With ``rows``, only those cases are scored (NaN elsewhere): a batch
    scores its violations.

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
        # Only the asked rows are read: a batch asks for its few violations, and reading
        # the ulps of every row of every operation would cost more than scoring them.
        cand = np.flatnonzero(op.defined & ~np.isnan(score))
        if not cand.size:
            continue
        lo = np.asarray(op.low, dtype=np.float64).ravel()
        hi = np.asarray(op.high, dtype=np.float64).ravel()
        with np.errstate(all="ignore"):  # ulp(+-inf) is NaN; those cases are skipped below
            ulo = np.abs(np.asarray(rf.ulp(np.asarray(op.low).ravel()[cand]), dtype=np.float64))
            uhi = np.abs(np.asarray(rf.ulp(np.asarray(op.high).ravel()[cand]), dtype=np.float64))
            good = np.isfinite(ulo) & (ulo > 0) & np.isfinite(uhi) & (uhi > 0)
        score[cand[np.isnan(lo[cand]) | np.isnan(hi[cand])]] = np.inf
        sel = np.flatnonzero(good)
        if not sel.size:
            continue
        idx, ulo, uhi = cand[sel], ulo[sel], uhi[sel]
        exact = np.arange(idx.size)  # positions in idx left to the exact tier
        if not forced:
            num, den = op.exact.filtered(cache)
            num = num.take(idx)
            d = None if den is None else den[idx]

            def times_den(x, d=d):
                return xd.XD.of(x) if d is None else xd.XD.of(x) * d

            q_below, d_below = xd.xd_quotient(times_den(lo[idx]) - num, times_den(ulo))
            q_above, d_above = xd.xd_quotient(num - times_den(hi[idx]), times_den(uhi))
            known = d_below & d_above
            ki = idx[known]
            score[ki] = np.maximum(score[ki], np.maximum(q_below[known], q_above[known]))
            exact = np.flatnonzero(~known)
        exact_rows = idx[exact]
        if not exact_rows.size:
            continue
        xs = op.exact.exact_at(exact_rows)
        for i, j, x in zip(exact_rows.tolist(), exact.tolist(), xs.tolist(), strict=True):
            below = (mpq(lo[i]) - x) / mpq(ulo[j])  # > 0: the exact value is under low
            above = (x - mpq(hi[i])) / mpq(uhi[j])  # > 0: over high
            s = _rounded(max(below, above))
            score[i] = max(score[i], s)
    return score


def operands(batch: Any, k: int) -> tuple[np.ndarray, ...]:
    """Operand ``k`` (modulo the arity) of an ``interval_operands`` batch: its value, error,
    low, high and exact pick, (N,) each."""
    a = batch.arrays
    arity = a["value"].shape[1]
    j = k % arity
    return a["value"][:, j], a["error"][:, j], a["low"][:, j], a["high"][:, j], a["pick"][:, j]
