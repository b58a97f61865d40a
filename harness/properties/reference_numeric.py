"""Reference-level numeric properties: next-float stepping, gamma(n), EFloat, Interval.

Properties (docs/design.md section 5): ``float.next_up_down``, ``gamma.bound``,
``efloat.enclosure``, ``interval.enclosure``. Every check is decided with exact rationals
(``gmpy2.mpq``, :mod:`harness.oracle.exact`), never against a rounded double; these quantities
need no filter, so the oracle's filter-failure rate is not a metric here (every case is
decided exactly; Sin, Cos and ACos by the oracle's certified comparisons,
:mod:`harness.oracle.transcendental`, which leave a case undecided rather than guess). Each
runs in both precisions (``precisions = ("float32", "float64")``: the runner plans one task
per precision and the family builds operands in it).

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
from harness.oracle import compare_root, contains, transcendental_enclosed
from harness.oracle import filters as fl
from harness.oracle.transcendental import enclosed_filtered

from .base import MEASURE, Metric
from .reference import Evaluation, ReferenceProperty, exact_or_none, exact_ratio, register_reference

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
    """(exact - low) / (high - low) as float64 (computed exactly, rounded once); NaN where an
    endpoint is not finite, the interval is a point, or there is no exact value."""
    out = np.full(low.shape, np.nan)
    with np.errstate(invalid="ignore"):
        keep = np.isfinite(low) & np.isfinite(high) & (low < high)
    keep &= np.array([x is not None for x in ex.tolist()], dtype=bool)
    idx = np.flatnonzero(keep)
    if idx.size:
        a = [mpq(v) for v in low[idx].tolist()]
        b = [mpq(v) for v in high[idx].tolist()]
        x = ex[idx].tolist()
        out[idx] = [float((xi - ai) / (bi - ai)) for xi, ai, bi in zip(x, a, b, strict=True)]
    return out


def _width_ulps(low: np.ndarray, high: np.ndarray) -> np.ndarray:
    """Floats from low to high (float64 counts; NaN where an endpoint is NaN)."""
    bad = np.isnan(low) | np.isnan(high)
    lo = np.where(bad, 0, low).astype(low.dtype)
    hi = np.where(bad, 0, high).astype(high.dtype)
    d = np.asarray(rf.ulp_distance(lo, hi)).astype(np.float64)
    return np.where(bad, np.nan, d)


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
        ex_v, ex_up, ex_dn = exact_or_none(flat), exact_or_none(up), exact_or_none(down)
        fin = np.isfinite(flat) & np.isfinite(up) & np.isfinite(down)
        ordered = np.ones(flat.shape, dtype=bool)
        for i in np.flatnonzero(fin):
            ordered[i] = ex_dn[i] < ex_v[i] < ex_up[i]
        good = ok_up & ok_down & ordered & (up.dtype == prec.dtype) & (down.dtype == prec.dtype)
        violated = ~good.reshape(vals.shape).all(axis=1)
        steps = np.concatenate([_width_ulps(flat, up), _width_ulps(down, flat)])
        diff = np.full(flat.shape, None, dtype=object)
        mag = np.full(flat.shape, None, dtype=object)
        for i in np.flatnonzero(fin):
            diff[i], mag[i] = ex_up[i] - ex_v[i], abs(ex_v[i])
        rel = exact_ratio(diff, mag)
        first = (slice(None), 0)
        return Evaluation(
            violated=violated,
            metrics={"step_ulps": Metric.of(steps), "relative_step": Metric.of(rel)},
            oracle={
                "v": vals[first],
                "next_up": ref_up.reshape(vals.shape)[first],
                "next_down": ref_down.reshape(vals.shape)[first],
            },
            answer={
                "next_float_up": up.reshape(vals.shape)[first],
                "next_float_down": down.reshape(vals.shape)[first],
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
        with np.errstate(all="ignore"):
            acc = x[:, 0].copy()
            ex = exact_or_none(x[:, 0])
            ex_abs = np.abs(ex)
            excluded = ~np.isfinite(acc) | ((acc != 0) & (np.abs(acc) < tiny))
            for k in range(1, x.shape[1]):
                live = length >= k
                if not live.any():
                    break
                xk = x[:, k]
                is_mul = ops[:, k - 1] == 1
                nxt = np.where(is_mul, acc * xk, acc + xk).astype(prec.dtype)
                acc = np.where(live, nxt, acc)
                exk = exact_or_none(xk)
                for i in np.flatnonzero(live):
                    if ex[i] is None or exk[i] is None:
                        excluded[i] = True
                        continue
                    if is_mul[i]:
                        ex[i], ex_abs[i] = ex[i] * exk[i], ex_abs[i] * abs(exk[i])
                    else:
                        ex[i], ex_abs[i] = ex[i] + exk[i], ex_abs[i] + abs(exk[i])
                excluded |= live & (~np.isfinite(acc) | ((acc != 0) & (np.abs(acc) < tiny)))
        gammas = np.array([mpq(float(prec.gamma(int(m)))) for m in length.tolist()], dtype=object)
        fl = exact_or_none(acc)
        err = np.full(n, None, dtype=object)
        bound = np.full(n, None, dtype=object)
        violated = np.zeros(n, dtype=bool)
        for i in np.flatnonzero(~excluded):
            err[i] = abs(fl[i] - ex[i])
            bound[i] = gammas[i] * ex_abs[i]
            violated[i] = err[i] > bound[i]
        spacing = exact_or_none(np.abs(np.asarray(rf.ulp(acc))))
        ratio = exact_ratio(err, bound)
        return Evaluation(
            violated=violated,
            score=np.where(violated, ratio, np.nan),
            metrics={
                "ratio": Metric.of(ratio[~excluded]),
                "error_ulps": Metric.of(exact_ratio(err, spacing)[~excluded]),
                "excluded": Metric.of(excluded.astype(np.int64)),
            },
            oracle={"exact": ex, "bound": bound, "excluded": excluded},
            answer={"computed": acc, "length": length, "error": err},
        )


# ---------------------------------------------------------------------------------------------
# Enclosure checks shared by EFloat and Interval.


def _contained(low, high, ex, defined) -> np.ndarray:
    """Exact low <= ex <= high where defined (True elsewhere: nothing to enclose)."""
    lo = np.asarray(low, dtype=np.float64).ravel()
    hi = np.asarray(high, dtype=np.float64).ravel()
    ok = np.ones(lo.shape, dtype=bool)
    ok[defined] = contains(lo[defined], hi[defined], ex[defined])
    return ok


def _sqrt_contained(low, high, ex, defined) -> np.ndarray:
    """Exact low <= sqrt(ex) <= high (ex >= 0) by comparing squares."""
    lo = np.asarray(low, dtype=np.float64).ravel()
    hi = np.asarray(high, dtype=np.float64).ravel()
    ok = np.ones(lo.shape, dtype=bool)
    for i in np.flatnonzero(defined):
        a, b, x = lo[i], hi[i], ex[i]
        lo_ok = a == -math.inf or (math.isfinite(a) and (a <= 0 or mpq(a) * mpq(a) <= x))
        hi_ok = b == math.inf or (math.isfinite(b) and b >= 0 and mpq(b) * mpq(b) >= x)
        ok[i] = lo_ok and hi_ok
    return ok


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


def _roots_contained(lo0, hi0, lo1, hi1, A, B, C, defined) -> np.ndarray:
    """Exact: the two real roots of A x^2 + B x + C (A != 0) lie one in [lo0, hi0] and the
    other in [lo1, hi1]. Either pairing is accepted: pbrt orders t0, t1 by their low ends
    (``t0.low > t1.low`` swaps), which need not order overlapping enclosures by their roots."""
    n = len(A)
    ok = np.ones(n, dtype=bool)
    arrays = [np.asarray(a, dtype=np.float64).ravel() for a in (lo0, hi0, lo1, hi1)]
    for i in np.flatnonzero(defined):
        a, b, c = A[i], B[i], C[i]
        D = b * b - 4 * a * c
        l0, h0, l1, h1 = (arr[i] for arr in arrays)
        ok[i] = (_root_in(l0, h0, a, b, D, -1) and _root_in(l1, h1, a, b, D, 1)) or (
            _root_in(l0, h0, a, b, D, 1) and _root_in(l1, h1, a, b, D, -1)
        )
    return ok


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
    low: np.ndarray
    high: np.ndarray
    exact: np.ndarray  # object array of mpq (None where undefined)
    defined: np.ndarray  # bool: there is an exact value to enclose
    kind: str = "value"  # "value" | "sqrt" (exact holds the radicand)


def _quadratic_op(solved, coefficients, nonzero_a, claimed) -> _Op:
    """The "quadratic" check of ``solved = (ok, t0, t1)`` (EFloat or Interval Quadratic) for
    the equation with exact ``coefficients`` (a, b, c): claimed where a != 0, the exact roots
    are real, the routine reported them, and ``claimed`` (the routine's assumptions) holds."""
    ok, t0, t1 = solved
    xa, xb, xc = coefficients
    disc = xb * xb - 4 * xa * xc
    real = np.array([d >= 0 for d in disc], dtype=bool) & nonzero_a & np.asarray(ok) & claimed
    return _Op(
        "quadratic",
        (np.asarray(t0.low), np.asarray(t0.high)),
        (np.asarray(t1.low), np.asarray(t1.high)),
        coefficients,
        real,
        "roots",
    )


def _enclosure_outcome(ops: list[_Op], n: int) -> Evaluation:
    violated = np.zeros(n, dtype=bool)
    first_bad = np.full(n, "", dtype=object)
    metrics: dict[str, Metric] = {}
    positions = []
    undecided = np.zeros(n, dtype=bool)
    measure = MEASURE.get()  # off in Property.violates: the metrics are most of the time
    for op in ops:
        if op.kind == "transcendental":
            ok, und, sent = _transcendental_contained(op.low, op.high, op.exact, op.defined)
            undecided |= und
            if measure:
                name = f"oracle.filter_failed.{op.name}"
                metrics[name] = Metric.of(sent[op.defined].astype(np.int64))
        elif op.kind == "sqrt":
            ok = _sqrt_contained(op.low, op.high, op.exact, op.defined)
        elif op.kind == "roots":
            ok = _roots_contained(*op.low, *op.high, *op.exact, op.defined)
        else:
            ok = _contained(op.low, op.high, op.exact, op.defined)
            if measure:
                positions.append(
                    exact_positions(
                        np.asarray(op.low, np.float64).ravel(),
                        np.asarray(op.high, np.float64).ravel(),
                        op.exact,
                    )[op.defined]
                )
        bad = ~ok & ~undecided
        first_bad[bad & (first_bad == "")] = op.name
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
    return Evaluation(
        violated=violated & ~undecided,
        undecided=undecided,
        metrics=metrics,
        answer={"first_bad": first_bad},
    )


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


def _enclosure_scores(ops: list[_Op], n: int, rows: np.ndarray | None = None) -> np.ndarray:
    """Per case, the hunting score of ``interval.enclosure``: over the value operations, the
    signed distance of the exact result to the nearest bound in ulps of that bound, negative
    inside (-min(ex - low, high - ex) / ulp), positive outside (how far past the bound).
    Computed exactly and rounded once; -inf where no operation has a finite interval. With
    ``rows``, only those cases are scored (NaN elsewhere): a batch scores its violations."""
    score = np.full(n, -np.inf)
    if rows is not None:
        score[np.setdiff1d(np.arange(n), rows)] = np.nan
    for op in ops:
        if op.kind != "value":
            continue
        lo = np.asarray(op.low, dtype=np.float64).ravel()
        hi = np.asarray(op.high, dtype=np.float64).ravel()
        with np.errstate(all="ignore"):  # ulp(+-inf) is NaN; those cases are skipped below
            ulo = np.abs(np.asarray(rf.ulp(np.asarray(op.low).ravel()), dtype=np.float64))
            uhi = np.abs(np.asarray(rf.ulp(np.asarray(op.high).ravel()), dtype=np.float64))
        picked = op.defined if rows is None else op.defined & ~np.isnan(score)
        for i in np.flatnonzero(picked):
            x = op.exact[i]
            if x is None or not all(math.isfinite(v) and v > 0 for v in (ulo[i], uhi[i])):
                continue
            below = (mpq(lo[i]) - x) / mpq(ulo[i])  # > 0: the exact value is under low
            above = (x - mpq(hi[i])) / mpq(uhi[i])  # > 0: over high
            s = float(max(below, above))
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
        xa, xb, xc = exact_or_none(pa), exact_or_none(pb), exact_or_none(pc)
        n = batch.n_cases
        every = np.ones(n, dtype=bool)
        nz_b = np.array([x != 0 for x in xb], dtype=bool)
        nz_a = np.array([x != 0 for x in xa], dtype=bool)
        ops: list[_Op] = []

        def op(name, e, exact, defined=every, kind="value"):
            ops.append(_Op(name, np.asarray(e.low), np.asarray(e.high), exact, defined, kind))

        with np.errstate(all="ignore"):
            op("add", A + B, xa + xb)
            op("sub", A - B, xa - xb)
            op("mul", A * B, xa * xb)
            op("div", A / B, np.where(nz_b, xa / np.where(nz_b, xb, 1), None), nz_b)
            op("neg", -A, -xa)
            op("abs", abs(A), np.abs(xa))
            # sqrt: pbrt's bound assumes low >= 0 (a negative low gives a NaN endpoint).
            sq_ok = np.asarray(A.low) >= 0
            op("sqrt", A.sqrt(), xa, sq_ok, kind="sqrt")
            chain = (A * B + C) * A - B
            op("chain_mul_add", chain, (xa * xb + xc) * xa - xb)
            ratio_chain = (A - C) / B + abs(C)
            op(
                "chain_div_abs",
                ratio_chain,
                np.where(nz_b, (xa - xc) / np.where(nz_b, xb, 1) + np.abs(xc), None),
                nz_b,
            )
            # Quadratic on exact (point) coefficients, the domain of its documented bound; the
            # coefficient-error case is pbrt-v3#44 (docs/findings.md, "Numeric core").
            pa_, pb_, pc_ = (ef.EFloat(p, prec.type(0), prec) for p in (pa, pb, pc))
            # pbrt's EFloat is float32, whose Quadratic has an exact double discriminant; the
            # float64 extension rounds its discriminant unaccounted (robustray.efloat.quadratic
            # docstring), so only the float32 roots are claimed (float64: docs/findings.md).
            claimed = prec.name == "float32"
            ops.append(_quadratic_op(ef.quadratic(pa_, pb_, pc_), (xa, xb, xc), nz_a, claimed))
        ev = _enclosure_outcome(ops, n)
        ev.score = _enclosure_scores(ops, n, np.flatnonzero(ev.violated))
        ev.metrics["excluded.sqrt_negative_low"] = Metric.of((~sq_ok).astype(np.int64))
        ev.oracle = {"a": xa, "b": xb, "c": xc}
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
        X = [exact_or_none(p[4]) for p in parts]
        picks = [p[4] for p in parts]
        a, b, c, d = I
        xa, xb, xc, xd = X
        n = batch.n_cases
        every = np.ones(n, dtype=bool)
        nz = [np.array([x != 0 for x in xs], dtype=bool) for xs in X]
        tiny = mpq(float(np.finfo(prec.dtype).tiny))
        ops: list[_Op] = []
        dop, sop = self._dop(), self._sop()

        def op(name, r, exact, defined=every, kind="value"):
            ops.append(_Op(name, np.asarray(r.low), np.asarray(r.high), exact, defined, kind))

        def safe_div(num, den, ok):
            return np.where(ok, num / np.where(ok, den, 1), None)

        with np.errstate(all="ignore"):
            op("add", a + b, xa + xb)
            op("sub", a - b, xa - xb)
            op("mul", a * b, xa * xb)
            op("div", a / b, safe_div(xa, xb, nz[1]), nz[1])
            op("neg", -a, -xa)
            op("abs", abs(a), np.abs(xa))
            op("sqr", iv.sqr(a), xa * xa)
            op("sqrt", iv.sqrt(a), xa, np.array([x >= 0 for x in xa], dtype=bool), kind="sqrt")
            op("fma", iv.fma(a, b, c), xa * xb + xc)
            # MulPow2 is exact unless it underflows (documented: no nudge); check it where
            # the exact product stays normal or is zero.
            s = prec.type(0.25)
            prod = xa * mpq(0.25)
            normal = np.array([p == 0 or abs(p) >= tiny for p in prod], dtype=bool)
            op("mul_pow2", iv.mul_pow2(s, a), prod, normal)
            in_range, sent = _products_in_range(prec, (a, b), (c, d))
            op("difference_of_products", dop(a, b, c, d), xa * xb - xc * xd, in_range)
            op("sum_of_products", sop(a, b, c, d), xa * xb + xc * xd, in_range)
            op("sum_squares", iv.sum_squares(a, b, c), xa * xa + xb * xb + xc * xc)
            # Float shortcuts: the other operand's exact pick is the Float.
            fb, fc = picks[1], picks[2]
            op("float_mul", fb * a, xb * xa)
            op("float_add", a + fb, xa + xb)
            op("float_sub", fb - a, xb - xa)
            op("div_float", a / fb, safe_div(xa, xb, nz[1]), nz[1])
            op("float_div", fc / a, safe_div(xc, xa, nz[0]), nz[0])
            op(
                "chain",
                iv.sqr(a - b) * c + d / fc,
                np.where(nz[2], (xa - xb) ** 2 * xc + xd / np.where(nz[2], xc, 1), None),
                nz[2],
            )
            # The DoP near-tie (docs/findings.md): b's upper end chosen so that a.low * b.high
            # ~ a.high * b.low, and the point operands z = -a.low, w = -b.high cancel the pair
            # lo*hi exactly: x*y - z*w = 0 at x = a.low, y = b.high.
            bt_hi = _near_tie_b(a.low, a.high, b.low, prec)
            bt = iv.Interval(b.low, bt_hi, prec)
            z = iv.Interval(-np.asarray(a.low), None, prec)
            w = iv.Interval(-bt_hi, None, prec)
            tie_ok, sent_tie = _products_in_range(prec, (a, bt), (z, w))
            op(
                "difference_of_products_near_tie",
                dop(a, bt, z, w),
                exact_or_none(np.asarray(a.low)) * exact_or_none(bt_hi)
                - exact_or_none(-np.asarray(a.low)) * exact_or_none(-bt_hi),
                tie_ok,
            )
            # Floor/Ceil and Min/Max (Floats): exact bounds of the picks.
            ops.append(
                _Op("floor_ceil", np.asarray(iv.floor(a)), np.asarray(iv.ceil(a)), xa, every)
            )
            mn, mx = np.asarray(iv.minimum(a, b)), np.asarray(iv.maximum(a, b))
            both = np.array([p is not None and q is not None for p, q in zip(xa, xb, strict=True)])
            for name, pick in (("min", min), ("max", max)):
                ex = np.array(
                    [pick(p, q) if ok_ else None for p, q, ok_ in zip(xa, xb, both, strict=True)],
                    dtype=object,
                )
                ops.append(_Op(name, mn, mx, ex, both))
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
                        every,
                        "transcendental",
                    )
                )
            # Quadratic, with the exact picks as the coefficients of the equation to solve.
            four_a = iv.mul_pow2(prec.type(4), a)
            claimed, sent_quadratic = _products_in_range(prec, (b, b), (four_a, c))
            ops.append(_quadratic_op(iv.quadratic(a, b, c), (xa, xb, xc), nz[0], claimed))
        ev = _enclosure_outcome(ops, n)
        ev.score = _enclosure_scores(ops, n, np.flatnonzero(ev.violated))
        ev.metrics["excluded.products_out_of_range"] = Metric.of((~in_range).astype(np.int64))
        if MEASURE.get():
            ev.metrics["oracle.filter_failed.products_in_range"] = Metric.of(
                (sent | sent_tie | sent_quadratic).astype(np.int64)
            )
        ev.oracle = {"a": xa, "b": xb, "c": xc, "d": xd}
        if scores:
            ev.oracle["enclosure_score"] = _enclosure_scores(ops, n)
        ev.answer.update(
            {
                **{
                    f"{k}_{e}": np.asarray(getattr(i, e))
                    for k, i in zip("abcd", I, strict=True)
                    for e in ("low", "high")
                },
                "dop_low": np.asarray(dop(a, b, c, d).low),
                "dop_high": np.asarray(dop(a, b, c, d).high),
            }
        )
        return ev


register_reference(NextUpDown, GammaBound, EFloatEnclosure, IntervalEnclosure)
