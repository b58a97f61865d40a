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
from typing import Any, SupportsFloat

from gmpy2 import mpq

__all__ = [
    "TRIG_MAX_BITS",
    "TRIG_START_BITS",
    "certified_pi_multiple_sign",
    "certified_sign",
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
