"""Reference-level numeric properties: next-float stepping, gamma(n), EFloat, Interval.

Properties (docs/design.md section 5): ``float.next_up_down``, ``gamma.bound``,
``efloat.enclosure``, ``interval.enclosure``. Every check is decided exactly, never against a
rounded double, in two tiers (docs/design.md section 3): a filter in float64 arithmetic with
a proven error bound (:class:`harness.oracle.xd.XD`, double-double with its own
exponent, so no input is outside its range) decides what it can, and exact rationals
(``gmpy2.mpq``, :mod:`harness.oracle.exact`) the rest, or every case under
:func:`harness.oracle.force_exact`. Each property records ``oracle.filter_failed``, 1 per
case sent to the exact tier. The enclosures' checks are in :mod:`.enclosure`. Each runs in
both precisions (``precisions = ("float32", "float64")``: the runner plans one task per
precision and the family builds operands in it).

``interval.enclosure`` has a faithful and a corrected variant (:mod:`.reference`): the
corrected one checks robustray's conservative DifferenceOfProducts, SumOfProducts, Sin, Cos
and ACos in place of pbrt-v4's (docs/findings.md).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from gmpy2 import mpq

import robustray.efloat as ef
import robustray.floats as rf
import robustray.interval as iv
from harness.oracle import filters as fl
from harness.oracle import xd

from .base import MEASURE
from .enclosure import (
    Op,
    Ops,
    enclosure_outcome,
    enclosure_scores,
    exact_pick,
    operands,
    products_in_range,
    quadratic_op,
)
from .metric import Metric
from .outcome import failed_labels
from .reference import (
    DETAIL,
    Evaluation,
    ReferenceProperty,
    exact_or_none,
    exact_ratio,
    filter_failed_per,
    finite_or_zero,
    register_reference,
    width_ulps,
)

__all__ = ["EFloatEnclosure", "GammaBound", "IntervalEnclosure", "NextUpDown"]


# ---------------------------------------------------------------------------------------------
# float.next_up_down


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
        steps = np.concatenate([width_ulps(flat, up), width_ulps(down, flat)])
        rel, sent = _relative_steps(flat, up, fin)
        first = (slice(None), 0)
        case_of = np.repeat(np.arange(batch.n_cases), vals.shape[1])  # the case of each value
        return Evaluation(
            violated=violated,
            metrics={
                "step_ulps": Metric.of(steps, rows=np.concatenate([case_of, case_of])),
                "relative_step": Metric.of(rel, rows=case_of),
                **(
                    {"oracle.filter_failed": Metric.of(sent[fin].astype(np.int64), per_case=False)}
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
                "ratio": Metric.of(ratio[keep], rows=np.flatnonzero(keep)),
                "error_ulps": Metric.of(ulps[keep], rows=np.flatnonzero(keep)),
                "excluded": Metric.of(excluded.astype(np.int64)),
            },
            # one claim; the chain length n (an integer the shrinker keeps) says which gamma(n)
            signature={
                "sub_claim": np.where(violated, "error_over_gamma_n", None),
                "length": np.where(violated, length.astype(object), None),
            },
        )
        if MEASURE.get():
            ev.metrics["oracle.filter_failed"] = Metric.of(
                sent[keep].astype(np.int64), rows=np.flatnonzero(keep)
            )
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
        xv = xd.XD.of(finite_or_zero(xk[rows]))
        p = finite_or_zero(prev[rows])
        c = xd.XD.of(finite_or_zero(cur[rows]))
        ax = xd.XD.of(np.abs(finite_or_zero(xk[rows])))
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
        "largest over the value operations (exact, rounded once; inf for a NaN bound, which "
        "encloses nothing; negative when every value operation encloses and the violation is "
        "in Sqrt, Quadratic or Sin/Cos/ACos)"
    )

    def evaluate(self, batch: Any) -> Evaluation:
        prec = batch.prec
        (va, ea, _, _, pa), (vb, eb, _, _, pb), (vc, ec, _, _, pc) = (
            operands(batch, k) for k in range(3)
        )
        with np.errstate(all="ignore"):
            A, B, C = ef.EFloat(va, ea, prec), ef.EFloat(vb, eb, prec), ef.EFloat(vc, ec, prec)
        n = batch.n_cases
        nz_b = pb != 0
        nz_a = pa != 0
        ops = Ops()
        op = ops.value
        cache: dict = {}
        with np.errstate(all="ignore"):
            ops.arithmetic(A, B, pa, pb)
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
            quad, sent_disc = quadratic_op(
                ef.quadratic(pa_, pb_, pc_), (pa, pb, pc), nz_a, claimed, cache
            )
            ops.append(quad)
        ev, sent = enclosure_outcome(ops, n, cache)
        ev.score = enclosure_scores(ops, n, cache, np.flatnonzero(ev.violated))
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
        "oracle.filter_failed.<fn>": filter_failed_per(
            "Sin, Cos or ACos case whose enclosure", by="double-double", to="mpmath"
        ),
        "oracle.filter_failed.products_in_range": filter_failed_per(
            "case with an endpoint product (DifferenceOfProducts, SumOfProducts, Quadratic)",
            by="float64 range",
            to="mpq",
        ),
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
        > 0 is a violation): see :func:`enclosure_scores`."""
        return float(self.evaluate(case, scores=True).oracle["enclosure_score"][0])

    def evaluate(self, batch: Any, *, scores: bool = False) -> Evaluation:
        prec = batch.prec
        parts = [operands(batch, k) for k in range(4)]
        I = [iv.Interval(p[2], p[3], prec) for p in parts]
        picks = [p[4] for p in parts]
        pa, pb, pc, pd = picks
        a, b, c, d = I
        n = batch.n_cases
        nz = [p != 0 for p in picks]
        tiny = float(np.finfo(prec.dtype).tiny)
        ops = Ops()
        op = ops.value
        cache: dict = {}
        dop, sop = self._dop(), self._sop()
        with np.errstate(all="ignore"):
            ops.arithmetic(a, b, pa, pb)
            op("sqr", iv.sqr(a), lambda v: v(pa) * v(pa), (pa,))
            op("sqrt", iv.sqrt(a), lambda v: v(pa), (pa,), pa >= 0, kind="sqrt")
            op("fma", iv.fma(a, b, c), lambda v: v(pa) * v(pb) + v(pc), (pa, pb, pc))
            # MulPow2 is exact unless it underflows (documented: no nudge); check it where
            # the exact product stays normal or is zero: |a / 4| >= tiny, exactly |a| >= 4 tiny.
            s = prec.type(0.25)
            quarter = pa.astype(np.float64) * 0.25  # exact where normal (checked below)
            normal = (pa == 0) | (np.abs(pa.astype(np.float64)) >= 4 * tiny)
            op("mul_pow2", iv.mul_pow2(s, a), lambda v: v(quarter), (pa,), normal)
            in_range, sent = products_in_range(prec, (a, b), (c, d))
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
            tie_ok, sent_tie = products_in_range(prec, (a, bt), (z, w))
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
                Op(
                    "floor_ceil",
                    np.asarray(iv.floor(a)),
                    np.asarray(iv.ceil(a)),
                    exact_pick(pa),
                    exact_pick(pa).finite(),
                )
            )
            mn, mx = np.asarray(iv.minimum(a, b)), np.asarray(iv.maximum(a, b))
            both = np.isfinite(pa) & np.isfinite(pb)
            for name, pick in (("min", np.minimum), ("max", np.maximum)):
                ops.append(Op(name, mn, mx, exact_pick(np.where(both, pick(pa, pb), 0)), both))
            # Sin, Cos, ACos on derived domain operands: the whole range {f(x) : x in I} is
            # checked (endpoints and critical points), certified with mpmath.
            for name in ("sin", "cos", "acos"):
                src = _derived_operands(
                    a if name != "cos" else c, b if name != "cos" else d, prec, name
                )
                f = getattr(iv, name if self.variant == "faithful" else f"{name}_conservative")
                r = f(src)
                ops.append(
                    Op(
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
            claimed, sent_quadratic = products_in_range(prec, (b, b), (four_a, c))
            quad, sent_disc = quadratic_op(
                iv.quadratic(a, b, c), (pa, pb, pc), nz[0], claimed, cache
            )
            ops.append(quad)
        ev, sent_values = enclosure_outcome(ops, n, cache)
        ev.score = enclosure_scores(ops, n, cache, np.flatnonzero(ev.violated))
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
            ev.oracle["enclosure_score"] = enclosure_scores(ops, n, cache)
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
