"""Certified comparisons of sin, cos and acos with exact bounds (Interval Sin, Cos, ACos).

sin, cos and acos of a nonzero rational are irrational (Lindemann-Weierstrass), so they never
equal a float bound and raising the precision eventually decides every comparison; the exact
special values (sin 0, cos 0, acos 1) are compared as rationals. mpmath's ``iv`` context is not
used: its author states that almost nothing beyond basic arithmetic is guaranteed in it
(mpmath issue #445), and ``iv.exp`` can return an interval that misses exp(x) (mpmath issue
#1181). Instead each comparison evaluates f(x) in ``mp`` at ``bits``, takes a margin of 2^4
ulps at that precision around it, and doubles the precision while the bound is inside the
margin, up to a cap; past the cap the comparison is undecided, never a pass.

mpmath is imported on first use: the rest of the oracle does not need it.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from fractions import Fraction
from typing import Any, SupportsFloat, cast

import numpy as np
from gmpy2 import mpq

from . import filters as fl
from . import xd

__all__ = [
    "TRIG_MAX_BITS",
    "TRIG_START_BITS",
    "certified_pi_multiple_sign",
    "certified_sign",
    "enclosed_filtered",
    "sin_cos_64",
    "sin_cos_dd",
    "transcendental_enclosed",
]

#: Working precision (bits) of the first evaluation.
TRIG_START_BITS = 200
#: The precision (bits) past which a comparison is reported undecided.
TRIG_MAX_BITS = 6400

_TRIG_EXACT = {("sin", 0): mpq(0), ("cos", 0): mpq(1), ("acos", 1): mpq(0)}

# Critical points of each function in the domain pbrt allows (low >= -1e-16, high <=
# 2.0001*pi), as multiples of pi, with the extreme value taken there.
_TRIG_CRITICAL = {
    "sin": ((mpq(1, 2), mpq(1)), (mpq(3, 2), mpq(-1))),
    "cos": ((mpq(0), mpq(1)), (mpq(1), mpq(-1)), (mpq(2), mpq(1))),
}


def _mp_eval(fn: str, x: mpq, bits: int):
    import mpmath

    with mpmath.mp.workprec(bits):
        arg = mpmath.mpf(x.numerator) / x.denominator  # floats: a dyadic, exact at these bits
        return {"sin": mpmath.sin, "cos": mpmath.cos, "acos": mpmath.acos}[fn](arg)


def _mp_rational(q: mpq):
    import mpmath

    return mpmath.mpf(q.numerator) / q.denominator


def _sign_of_difference(terms: Callable[[int], tuple[Any, Any]]) -> int | None:
    """Sign of a - b where ``terms(bits)`` evaluates (a, b) in mpmath at ``bits``.

    Decided once |a - b| exceeds the margin (|a| + |b|) 2^(4 - bits); the precision doubles
    from :data:`TRIG_START_BITS` while it does not, and None is returned past
    :data:`TRIG_MAX_BITS`.
    """
    import mpmath

    bits = TRIG_START_BITS
    while bits <= TRIG_MAX_BITS:
        with mpmath.mp.workprec(bits):
            a, b = terms(bits)
            margin = (abs(a) + abs(b)) * mpmath.ldexp(1, 4 - bits)
            diff = a - b
            if diff > margin:
                return 1
            if diff < -margin:
                return -1
        bits *= 2
    return None


def certified_sign(fn: str, x: object, bound: object) -> int | None:
    """Sign of f(x) - bound for f in sin, cos, acos, x and bound exact (floats or mpq).

    Returns -1, 0 or +1, or None when the cap (:data:`TRIG_MAX_BITS`) is reached undecided.
    """
    xq, b = mpq(x), mpq(bound)
    special = _TRIG_EXACT.get((fn, xq))
    if special is not None:
        return (special > b) - (special < b)
    return _sign_of_difference(lambda bits: (_mp_eval(fn, xq, bits + 16), _mp_rational(b)))


def certified_pi_multiple_sign(k: mpq, x: object) -> int | None:
    """Sign of x - k*pi (k rational, nonzero), raising precision as :func:`certified_sign`."""
    import mpmath

    x = mpq(x)
    return _sign_of_difference(
        lambda bits: (_mp_rational(x), mpmath.pi * k.numerator / k.denominator)
    )


def transcendental_enclosed(
    fn: str,
    low: SupportsFloat,
    high: SupportsFloat,
    res_low: SupportsFloat,
    res_high: SupportsFloat,
) -> tuple[bool, bool]:
    """Whether [res_low, res_high] contains {f(x) : x in [low, high]} (acos: x also in
    [-1, 1]), decided exactly. Returns (enclosed, undecided); undecided cases are not passes.

    The extremes of f over [low, high] are at the endpoints and at the critical points
    inside (f is monotonic between them), so the check compares res_low <= f(p) <= res_high
    at each such p; f at a critical point is an exact +-1. A NaN result endpoint fails.
    """
    lo, hi = float(low), float(high)
    rl, rh = float(res_low), float(res_high)
    if math.isnan(rl) or math.isnan(rh):
        return False, False
    if fn == "acos":
        lo, hi = max(lo, -1.0), min(hi, 1.0)
        if lo > hi:
            return True, False  # no x of I in acos's domain: nothing to enclose
    points = [lo, hi]
    extremes = []
    for k, value in _TRIG_CRITICAL.get(fn, ()):
        if k == 0:
            inside = lo <= 0 <= hi
        else:
            s_lo = certified_pi_multiple_sign(k, lo)
            s_hi = certified_pi_multiple_sign(k, hi)
            if s_lo is None or s_hi is None:
                return False, True
            inside = s_lo <= 0 <= s_hi
        if inside:
            extremes.append(value)
    for v in extremes:
        if not (_float_le(rl, v) and _float_le(-rh, -v)):
            return False, False
    for p in points:
        for bound, want in ((rl, 1), (rh, -1)):
            if math.isinf(bound):
                if (bound < 0) != (want == 1):
                    return False, False
                continue
            s = certified_sign(fn, p, bound)
            if s is None:
                return False, True
            if s == -want:
                return False, False
    return True, False


def _float_le(a: float, b: mpq) -> bool:
    """Exact a <= b for a float a (-inf holds, NaN and +inf fail) and a rational b."""
    return a == -math.inf or (math.isfinite(a) and mpq(a) <= b)


# ---------------------------------------------------------------------------------------------
# The filtered tier: double-double sin and cos with a proven bound, in front of mpmath.

#: pi as a sum of three float64 (|pi - sum| < 1.2e-49 < 2^-162, checked against mpmath in the
#: tests); pi/2 is the same parts halved (exact).
_PI = (
    float.fromhex("0x1.921fb54442d18p+1"),
    float.fromhex("0x1.1a62633145c07p-53"),
    float.fromhex("-0x1.f1976b7ed8fbcp-109"),
)
_PI_TAIL = 2.0**-162
#: Taylor terms kept: sin to r^29, cos to r^30 (15 and 16 coefficients).
_SIN_TERMS, _COS_TERMS = 15, 16
#: Largest |x| reduced (j = rint(2x / pi) <= 11: the two_prod of j with the parts of pi / 2
#: is exact and |r| <= pi/4 + 2^-40).
_MAX_ARG = 16.0


def _coefficients(first: int, count: int) -> list[tuple[float, float, float]]:
    """(hi, lo, err) of (-1)^k / (first + 2k)! for k < count: hi + lo within err of it."""
    out = []
    f = Fraction(1, math.factorial(first))
    for k in range(count):
        c = f * (-1) ** k
        hi = float(c)
        lo = float(c - Fraction(hi))
        err = abs(c - Fraction(hi) - Fraction(lo))
        out.append((hi, lo, float(err) * (1 + 2.0**-50)))  # float(err) rounded up a little
        f /= (first + 2 * k + 1) * (first + 2 * k + 2)
    return out


_SIN_C = _coefficients(1, _SIN_TERMS)
_COS_C = _coefficients(0, _COS_TERMS)
_SIN_REST = 1.0 / math.factorial(2 * _SIN_TERMS + 1)
_COS_REST = 1.0 / math.factorial(2 * _COS_TERMS)


def _series(r2: fl.DD, coeffs) -> fl.DD:
    """Horner's sum_k c_k r2^k in double-double, each coefficient with its own error."""
    acc = None
    for hi, lo, err in reversed(coeffs):
        c = fl.DD(np.full(r2.hi.shape, hi), np.full(r2.hi.shape, lo), np.full(r2.hi.shape, err))
        acc = c if acc is None else acc * r2 + c
    return cast(fl.DD, acc)  # coeffs is never empty


def _with_extra_error(x: fl.DD, extra: np.ndarray) -> fl.DD:
    return fl.DD(x.hi, x.lo, extra if x.err is None else x.err + extra)


def _quadrant(x: np.ndarray):
    """The start of both reductions: ``(valid, xs, j, (a, b), (P2, P3))`` with ``valid``
    where ``|x| <= 16``, ``xs`` x there (0 elsewhere), ``j = rint(2 xs / pi)`` and ``a + b =
    j P1`` exactly (:func:`~harness.oracle.filters.two_prod`; pi/2 = P1 + P2 + P3 + tau)."""
    x = np.asarray(x, dtype=np.float64)
    valid = np.abs(x) <= _MAX_ARG
    xs = np.where(valid, x, 0.0)
    p1, p2, p3 = (c * 0.5 for c in _PI)
    j = np.rint(xs * (2.0 / math.pi))
    return valid, xs, j, fl.two_prod(j, np.full(x.shape, p1)), (p2, p3)


def sin_cos_dd(x: np.ndarray) -> tuple[fl.DD, fl.DD, np.ndarray]:
    """sin(x) and cos(x) as double-doubles with error bounds, and the rows where they hold.

    Error bound
    -----------
    Reduction: ``j = rint(2x / pi)`` (any integer is correct; this one gives ``|r| <= pi/4``
    up to its rounding), ``r = x - j P1 - j P2 - j P3`` with ``pi/2 = P1 + P2 + P3 + tau``,
    ``|tau| < 2^-163``: ``j P1`` and ``j P2`` are exact :func:`~harness.oracle.filters.
    two_prod` pairs and the sum is a :class:`~harness.oracle.filters.DD` (its bound), plus
    ``|j| (|tau| + u |P3|)`` for the tail and the rounding of ``j P3``. Series: ``sin r =
    r sum_k (-1)^k r^2k / (2k+1)!`` for k < 15 and ``cos r = sum_k (-1)^k r^2k / (2k)!`` for
    k < 16, evaluated by Horner in DD with coefficients ``hi + lo`` within their stated error
    of the exact rationals (each coefficient's error enters the DD bound as an input error);
    the truncated alternating tails are below their first terms ``|r|^31 / 31!`` and
    ``r^32 / 32!`` (|r| < 1), rounded up by a factor ``1 + 2^-40``. The input error of ``r``
    propagates as ``|d sin| <= |dr|``, ``|d cos| <= |dr|`` (both derivatives are at most 1
    in magnitude). Then sin x and cos x are +-sin r or +-cos r by ``j mod 4``. Rows with
    ``|x| > 16`` are left out (``valid`` False). Source: Cody and Waite's additive
    reduction with a three-part pi/2 (Muller, *Elementary Functions*, 3rd ed., ch. 11);
    Taylor remainders of alternating series (Leibniz).
    """
    valid, xs, j, (a, b), (p2, p3) = _quadrant(x)
    c, d = fl.two_prod(j, np.full(xs.shape, p2))
    r = (fl.DD(xs) - fl.DD(a, b)) - fl.DD(c, d)
    e3 = j * p3
    r = r - e3
    tail = np.abs(j) * (_PI_TAIL + fl.U * abs(p3) * 2.0)
    r_err = tail if r.err is None else r.err + tail
    r = fl.DD(r.hi, r.lo, r_err)
    r2 = r * r
    sin_r = r * _series(r2, _SIN_C)
    cos_r = _series(r2, _COS_C)
    mag = np.abs(r.hi) + np.abs(cast(np.ndarray, r.lo)) + r_err  # a difference has a low part
    # r's own error is already inside sin_r (products propagate it) and enters cos only
    # through r2, which also propagates it: nothing more to add for it. The truncated tails:
    sin_r = _with_extra_error(sin_r, mag**31 * _SIN_REST * (1 + 2.0**-40))
    cos_r = _with_extra_error(cos_r, mag**32 * _COS_REST * (1 + 2.0**-40))
    q = j.astype(np.int64) % 4
    valid &= mag < 1.0

    def pick(a_: fl.DD, b_: fl.DD, sa: np.ndarray, sb: np.ndarray, use_a: np.ndarray) -> fl.DD:
        hi = np.where(use_a, a_.hi * sa, b_.hi * sb)
        lo = np.where(use_a, a_.lo * sa, b_.lo * sb)
        err = np.where(use_a, a_.err, b_.err)
        return fl.DD(hi, lo, err)

    one = np.ones(x.shape)
    # sin x: q = 0: sin r, 1: cos r, 2: -sin r, 3: -cos r; cos x: q = 0: cos r, 1: -sin r,
    # 2: -cos r, 3: sin r.
    sign_s = np.where(q >= 2, -one, one)
    sin_x = pick(sin_r, cos_r, sign_s, sign_s, (q % 2) == 0)
    sign_c = np.where((q == 1) | (q == 2), -one, one)
    cos_x = pick(cos_r, sin_r, sign_c, sign_c, (q % 2) == 0)
    return sin_x, cos_x, valid


#: Taylor terms of the float64 stage: sin to r^21, cos to r^22 (11 and 12 coefficients).
_SIN_TERMS_64, _COS_TERMS_64 = 11, 12
_SIN_C64 = _coefficients(1, _SIN_TERMS_64)
_COS_C64 = _coefficients(0, _COS_TERMS_64)
_SIN_REST_64 = 1.0 / math.factorial(2 * _SIN_TERMS_64 + 1)
_COS_REST_64 = 1.0 / math.factorial(2 * _COS_TERMS_64)
#: Least reduced argument the float64 stage takes: above it no intermediate or error term of
#: the series underflows (the filters' model assumes none), and the tails' own underflow is
#: far below the other error terms.
_MIN_R_64 = 2.0**-40


def _series64(r2: fl.Value, coeffs) -> fl.Value:
    """Horner's sum_k c_k r2^k in float64 with the running error bound of :mod:`.filters`,
    each coefficient entering as an input within its stated error of the exact rational."""
    acc: fl.Value | None = None
    for hi, lo, err in reversed(coeffs):
        # The coefficient is hi, within |lo| + err of the exact rational.
        c = (np.full(r2[0].shape, hi), np.full(r2[0].shape, abs(lo) + err))
        acc = c if acc is None else fl.add(fl.mul(acc, r2), c)
    return cast(fl.Value, acc)  # coeffs is never empty


def sin_cos_64(x: np.ndarray) -> tuple[fl.Value, fl.Value, np.ndarray]:
    """sin(x) and cos(x) as float64 values with error bounds (:mod:`.filters` values), and
    the rows where they hold: the float64 stage in front of :func:`sin_cos_dd`, three to four
    times cheaper and enough where the margin to a bound is far above 2^-50 (float32
    bounds).

    Error bound
    -----------
    As :func:`sin_cos_dd`, with float64 arithmetic and the filters' running bound for every
    rounding (:func:`~harness.oracle.filters.add`, :func:`~harness.oracle.filters.mul`):
    ``j = rint(2x / pi)``, ``r = ((x - a) - b) - j P2 - j P3`` with ``(a, b)`` the exact
    :func:`~harness.oracle.filters.two_prod` of ``j`` and ``P1``, plus ``|j| (|tau| + 2u |P3|)``
    for pi/2's tail; sin to ``r^21`` and cos to ``r^22`` by Horner, each coefficient ``hi``
    within ``|lo| + err`` of the exact rational, the truncated alternating tails below
    ``|r|^23 / 23!`` and ``r^24 / 24!`` (``|r| < 1``), rounded up by ``1 + 2^-40``; the error of
    ``r`` propagates through the products. Rows with ``|x| > 16`` or a reduced ``|r|`` below
    ``2^-40`` are left out (``valid`` False): no quantity then underflows, which the model
    assumes. Source: as :func:`sin_cos_dd`.
    """
    valid, xs, j, (a, b), (p2, p3) = _quadrant(x)
    r = fl.sub(fl.sub(fl.exact(xs), fl.exact(a)), fl.exact(b))
    r = fl.sub(r, fl.mul(fl.exact(j), fl.exact(np.full(xs.shape, p2))))
    r = fl.sub(r, fl.mul(fl.exact(j), fl.exact(np.full(xs.shape, p3))))
    r_err = cast(np.ndarray, r[1]) + np.abs(j) * (_PI_TAIL + fl.U * abs(p3) * 2.0)
    r = (r[0], r_err)
    r2 = fl.mul(r, r)
    sin_r = fl.mul(r, _series64(r2, _SIN_C64))
    cos_r = _series64(r2, _COS_C64)
    mag = np.abs(r[0]) + r_err
    # the products carry r's error, so both values have error arrays; plus the tails
    sin_e = cast(np.ndarray, sin_r[1]) + mag**23 * _SIN_REST_64 * (1 + 2.0**-40)
    cos_e = cast(np.ndarray, cos_r[1]) + mag**24 * _COS_REST_64 * (1 + 2.0**-40)
    valid &= (mag < 1.0) & (np.abs(r[0]) - r_err >= _MIN_R_64)
    q = j.astype(np.int64) % 4
    even = (q % 2) == 0
    # sin x: q = 0: sin r, 1: cos r, 2: -sin r, 3: -cos r; cos x: q = 0: cos r, 1: -sin r,
    # 2: -cos r, 3: sin r (negation is exact).
    sign_s = np.where(q >= 2, -1.0, 1.0)
    sign_c = np.where((q == 1) | (q == 2), -1.0, 1.0)
    sin_x = (np.where(even, sin_r[0], cos_r[0]) * sign_s, np.where(even, sin_e, cos_e))
    cos_x = (np.where(even, cos_r[0], sin_r[0]) * sign_c, np.where(even, cos_e, sin_e))
    return sin_x, cos_x, valid


def _pi_multiple_sign(k: float, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(sign of x - k pi, decided) for a float k (a multiple of 1/2 up to 2) and floats x:
    ``k pi`` is ``two_prod(k, P1) + two_prod(k, P2) + k P3`` (the first two exact), within
    ``k (2^-162 + u |P3|)`` of it; x - k pi is never 0 for x rational and k != 0."""
    n = x.shape
    a, b = fl.two_prod(np.full(n, k), np.full(n, _PI[0]))
    c, d = fl.two_prod(np.full(n, k), np.full(n, _PI[1]))
    diff = ((fl.DD(x) - fl.DD(a, b)) - fl.DD(c, d)) - np.full(n, k * _PI[2])
    extra = np.full(n, abs(k) * (_PI_TAIL + 2.0 * fl.U * abs(_PI[2])))
    return _with_extra_error(diff, extra).sign()


def _float_le_value(a: np.ndarray, v: float) -> np.ndarray:
    """Exact ``a <= v`` for float arrays a (-inf holds, NaN and +inf fail), rational v."""
    return (a == -np.inf) | (np.isfinite(a) & (a <= v))


def enclosed_filtered(
    fn: str, low, high, res_low, res_high, *, float64_first: bool = False
) -> tuple[np.ndarray, np.ndarray]:
    """Vectorised :func:`transcendental_enclosed`: (enclosed, decided) per case.

    Follows :func:`transcendental_enclosed` step by step (NaN result, acos domain, critical
    points, endpoints against each bound) and settles a case at the first step that decides
    it; a case reaching a comparison the filter cannot certify is left undecided (for
    :func:`transcendental_enclosed` itself). Comparisons of f(p) with a float bound use
    :func:`sin_cos_dd` (acos through cos: acos is decreasing on [-1, 1], so for a bound b in
    (0, pi), ``sign(acos(p) - b) = sign(cos(b) - p)``; bounds outside are decided against 0
    and pi directly); a decided sign is certain, and the mpmath tier, whose margin at 200
    bits is far below the filter's, would find the same one. The exact special values (sin 0,
    cos 0, acos 1) are compared exactly. ``float64_first`` puts :func:`sin_cos_64` in front
    of the double-double (cheaper where the bounds are float32 values, whose margins it
    resolves; the answers do not depend on it).
    """
    lo = np.asarray(low, dtype=np.float64).ravel().copy()
    hi = np.asarray(high, dtype=np.float64).ravel().copy()
    rl = np.asarray(res_low, dtype=np.float64).ravel()
    rh = np.asarray(res_high, dtype=np.float64).ravel()
    n = lo.size
    enclosed = np.ones(n, dtype=bool)
    decided = np.zeros(n, dtype=bool)
    open_ = np.ones(n, dtype=bool)  # not settled yet

    def settle(mask: np.ndarray, value: bool | np.ndarray, known: bool = True) -> None:
        m = mask & open_
        enclosed[m] = value if np.isscalar(value) else cast(np.ndarray, value)[m]
        decided[m] = known
        open_[m] = False

    settle(np.isnan(rl) | np.isnan(rh), False)
    if fn == "acos":
        lo, hi = np.maximum(lo, -1.0), np.minimum(hi, 1.0)
        settle(lo > hi, True)
    extremes = []
    for k, value in _TRIG_CRITICAL.get(fn, ()):
        if k == 0:
            inside = (lo <= 0) & (hi >= 0)
        else:
            s_lo, d_lo = _pi_multiple_sign(float(k), lo)
            s_hi, d_hi = _pi_multiple_sign(float(k), hi)
            settle(~(d_lo & d_hi), False, known=False)
            inside = (s_lo <= 0) & (s_hi >= 0)
        extremes.append((inside, float(value)))
    for inside, v in extremes:
        settle(inside & ~(_float_le_value(rl, v) & _float_le_value(-rh, -v)), False)
    bounds: dict[Any, Any] = {}  # acos: the bounds' own certified values, shared by both endpoints
    for p in (lo, hi):
        signs = _signs_at(fn, p, rl, rh, bounds, float64_first)
        for bound, want, (s, d) in zip((rl, rh), (1, -1), signs, strict=True):
            inf = np.isinf(bound)
            settle(inf & ((bound < 0) != (want == 1)), False)
            live = ~inf
            settle(live & ~d, False, known=False)
            settle(live & d & (s == -want), False)
    settle(open_, True)
    return enclosed, decided


def _signs_at(
    fn: str,
    p: np.ndarray,
    rl: np.ndarray,
    rh: np.ndarray,
    bounds: dict[Any, Any],
    float64_first: bool = False,
):
    """[(sign(f(p) - rl), decided), (sign(f(p) - rh), decided)] (infinite bounds: unused).
    ``bounds`` holds what acos computes of rl and rh alone, for the next p on the same
    bounds. ``float64_first``: :func:`sin_cos_64` first, :func:`sin_cos_dd` only on the rows
    it leaves (a decided sign is certain either way, so only the cost depends on it)."""
    fin_l = np.where(np.isfinite(rl), rl, 0.0)
    fin_h = np.where(np.isfinite(rh), rh, 0.0)
    if fn in ("sin", "cos"):
        exact_zero = p == 0  # sin 0 = 0 and cos 0 = 1 exactly
        special = 0.0 if fn == "sin" else 1.0
        ends = (fin_l, fin_h)
        out = [(np.zeros(p.size, np.int8), np.zeros(p.size, bool)) for _ in ends]
        todo = ~exact_zero
        if float64_first:
            sin64, cos64, valid64 = sin_cos_64(p)
            f64 = sin64 if fn == "sin" else cos64
            both = valid64.copy()
            for (s, d), b in zip(out, ends, strict=True):
                diff = fl.sub(f64, fl.exact(b))
                s[:] = fl.sign(diff)
                d[:] = fl.decided(diff) & valid64
                both &= d
            todo &= ~both
        rows = np.flatnonzero(todo)
        if rows.size:
            sin_p, cos_p, valid = sin_cos_dd(p[rows])
            f = sin_p if fn == "sin" else cos_p
            for (s, d), b in zip(out, ends, strict=True):
                s_r, d_r = (f - b[rows]).sign()
                d_r = d_r & valid
                und = np.flatnonzero(~d_r)
                if und.size:
                    s_small, d_small = _taylor_signs(fn, p[rows[und]], b[rows[und]])
                    s_r[und] = np.where(d_small, s_small, s_r[und])
                    d_r[und] = d_small
                s[rows], d[rows] = s_r, d_r
        for (s, d), b in zip(out, ends, strict=True):
            s[exact_zero] = np.sign(special - b[exact_zero])
            d[exact_zero] = True
        return out
    out = []
    for key, b in (("low", fin_l), ("high", fin_h)):
        # acos(p) - b: b <= 0 and p = 1 -> sign(-b) (acos 1 = 0); b < 0 -> +1; b = 0 -> +1
        # unless p = 1; b >= pi -> -1 (acos <= pi, and b != pi); else sign(cos b - p).
        if key not in bounds:
            bounds[key] = (*_pi_multiple_sign(1.0, b), *_cos_of(b, float64_first))
        s_pi, d_pi, cos_b, valid = bounds[key]
        s_cos, d_cos = cos_b(p)
        at_one = p == 1.0
        s = np.where(
            at_one,
            np.sign(-b),
            np.where(b <= 0, 1, np.where(s_pi > 0, -1, s_cos)),
        ).astype(np.int8)
        d = at_one | (b <= 0) | (d_pi & ((s_pi > 0) | (d_cos & valid)))
        out.append((s, d))
    return out


def _cos_of(
    b: np.ndarray, float64_first: bool
) -> tuple[Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]], np.ndarray]:
    """``(signs, valid)``: ``signs(p)`` gives (sign of cos(b) - p, decided) for floats ``p``,
    ``valid`` where cos(b) was evaluated. With ``float64_first`` the float64 stage decides
    first and the double-double value is computed on the rows it leaves, once per row across
    calls (``valid`` is then folded into the decisions)."""
    if not float64_first:
        _, cos_dd, valid_dd = sin_cos_dd(b)
        return (lambda p: (cos_dd - p).sign()), valid_dd
    _, cos64, valid64 = sin_cos_64(b)
    n = b.size
    have = np.zeros(n, bool)
    hi, lo, err = np.zeros(n), np.zeros(n), np.zeros(n)
    valid_dd = np.zeros(n, bool)

    def signs(p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        diff = fl.sub(cos64, fl.exact(p))
        d = fl.decided(diff) & valid64
        s = fl.sign(diff)
        need = np.flatnonzero(~d)
        new = need[~have[need]]
        if new.size:
            _, c, v = sin_cos_dd(b[new])
            hi[new] = c.hi
            lo[new] = 0.0 if c.lo is None else c.lo
            err[new] = 0.0 if c.err is None else c.err
            valid_dd[new] = v
            have[new] = True
        if need.size:
            s_n, d_n = (fl.DD(hi[need], lo[need], err[need]) - p[need]).sign()
            s[need] = s_n
            d[need] = d_n & valid_dd[need]
        return s, d

    return signs, np.ones(n, bool)


def _taylor_signs(fn: str, p: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(sign of f(p) - b, decided) for f in sin, cos and nonzero float64 ``p`` from the
    Taylor brackets ``x - x^3/6 < sin x < x`` and ``1 - x^2/2 < cos x < 1`` for x > 0 (sin
    is odd, cos even): integrating ``sin t < t`` (t > 0) from 0 to x gives
    ``1 - cos x < x^2/2``, and integrating that gives ``x - sin x < x^3/6``.

    They decide where the double-double filter cannot: tiny and subnormal arguments,
    where f(p) lies within far less than 2^-106 of p or of 1. sin: ``b' >= x`` gives -1
    and ``6 (x - b') >= x^3`` gives +1 (x = |p|, b' = b sign(p), the sign then times
    sign(p)); cos: ``b >= 1`` gives -1 and ``2 (1 - b) >= x^2`` gives +1. The polynomial
    signs are :class:`~harness.oracle.xd.XD` signs (a proven bound); the rest stays
    undecided."""
    x = np.abs(p)
    if fn == "sin":
        sg = np.where(p < 0, -1.0, 1.0)
        bb = b * sg  # exact: a sign change
        s_lo, d_lo = ((xd.XD.of(x) - bb) * 6.0 - xd.XD.of(x) * x * x).sign()
        below = bb >= x  # sin x < x <= b'
        above = d_lo & (s_lo >= 0)  # b' <= x - x^3/6 < sin x
        s = np.where(below, -1, np.where(above, 1, 0)) * sg
    else:
        s_lo, d_lo = ((1.0 - xd.XD.of(b)).ldexp(1) - xd.XD.of(x) * x).sign()
        below = b >= 1.0  # cos x < 1 <= b
        above = d_lo & (s_lo >= 0)  # b <= 1 - x^2/2 < cos x
        s = np.where(below, -1, np.where(above, 1, 0))
    return s.astype(np.int8), (below | above) & (p != 0)
