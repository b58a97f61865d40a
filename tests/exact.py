"""Exact evaluation helpers for tests, with :class:`fractions.Fraction`.

Every finite float is a dyadic rational, so ``exact(x)`` is the float's value with no
rounding. ``round_to(q, dtype)`` rounds a rational to float32 or float64 correctly (nearest,
ties to even, subnormals and overflow included) with ONE rounding: it takes a candidate from
CPython's conversion and then settles the result by exact comparisons with the neighbouring
floats of the target format, so a double rounding through float64 (or a CPython corner case)
cannot leak into a reference value.

Deliberately independent of robustray's own rounding code (robustray.eft has its own integer
rounding for the float64 fma fallback), so that tests compare two different derivations.
"""

from __future__ import annotations

from fractions import Fraction

import numpy as np

__all__ = [
    "cross",
    "dot",
    "exact",
    "exact_array",
    "float_of",
    "in_interval",
    "round_to",
    "round_array",
    "sub",
]


def exact(x: object) -> Fraction:
    """The exact rational value of a finite float (numpy scalar or Python float)."""
    f = float(x)
    if f != f or f in (float("inf"), float("-inf")):
        raise ValueError(f"exact() needs a finite float, got {x!r}")
    return Fraction(f)


def exact_array(a: object) -> list[Fraction]:
    """The exact values of the elements of an array, flattened, as Fractions."""
    return [exact(v) for v in np.ravel(np.asarray(a))]


def _neighbours(x: np.floating) -> tuple[np.floating, np.floating]:
    t = type(x)
    return np.nextafter(x, t(-np.inf)), np.nextafter(x, t(np.inf))


def _even(x: np.floating) -> bool:
    bits = np.asarray(x).view(np.uint32 if x.dtype == np.float32 else np.uint64)
    return int(bits) % 2 == 0


def round_to(q: Fraction | int, dtype: object, *, negative_zero: bool = False) -> np.floating:
    """``q`` rounded to nearest (ties to even) in ``dtype`` (np.float32 or np.float64).

    Overflow follows IEEE 754: a value at or beyond MAX + ulp(MAX)/2 becomes a signed
    infinity (the tie at exactly that threshold goes to infinity, whose "significand" is
    even). A zero ``q`` gives +0 unless ``negative_zero``; a nonzero value that rounds to zero
    keeps its sign.
    """
    dt = np.dtype(dtype)
    t = dt.type
    q = Fraction(q)
    if q == 0:
        return t(-0.0) if negative_zero else t(0.0)
    fmax = exact(np.finfo(dt).max)
    half_ulp_max = (fmax - exact(np.nextafter(np.finfo(dt).max, t(0)))) / 2
    if abs(q) >= fmax + half_ulp_max:
        return t(np.inf) if q > 0 else t(-np.inf)
    # A candidate within an ulp or two: CPython rounds to binary64 correctly away from the
    # overflow edge; the cast to float32 may double-round, which the search below repairs.
    try:
        cand = t(float(q))
    except OverflowError:
        cand = t(np.finfo(dt).max) if q > 0 else t(-np.finfo(dt).max)
    if not np.isfinite(cand):
        cand = t(np.finfo(dt).max) if q > 0 else t(-np.finfo(dt).max)
    # Walk to the pair of consecutive floats lo <= q <= hi.
    while exact(cand) > q:
        cand = _neighbours(cand)[0]
    while True:
        up = _neighbours(cand)[1]
        if not np.isfinite(up) or exact(up) > q:
            break
        cand = up
    lo = cand
    if exact(lo) == q:
        return _signed_zero_fix(lo, q)
    hi = _neighbours(lo)[1]
    d_lo, d_hi = q - exact(lo), exact(hi) - q
    if d_lo < d_hi:
        res = lo
    elif d_hi < d_lo:
        res = hi
    else:
        res = lo if _even(lo) else hi
    return _signed_zero_fix(res, q)


def _signed_zero_fix(x: np.floating, q: Fraction) -> np.floating:
    if x == 0:
        return type(x)(-0.0) if q < 0 else type(x)(0.0)
    return x


def round_array(values: list[Fraction], dtype: object, shape: tuple = ()) -> np.ndarray:
    """Round a list of rationals element-wise; returns an array of ``dtype`` and ``shape``."""
    out = np.array([round_to(q, dtype) for q in values], dtype=dtype)
    return out.reshape(shape) if shape else out


def float_of(q: Fraction, dtype: object) -> np.floating:
    """Alias of :func:`round_to` for readability at call sites."""
    return round_to(q, dtype)


def in_interval(q: Fraction, low: object, high: object) -> bool:
    """Whether the exact value q lies in [low, high] (infinite endpoints allowed, NaN never).

    Compared exactly: finite endpoints are converted to Fractions, never ``q`` to a float.
    """
    lo, hi = float(low), float(high)
    if lo != lo or hi != hi:
        return False
    lo_ok = lo == float("-inf") or (lo != float("inf") and exact(lo) <= q)
    hi_ok = hi == float("inf") or (hi != float("-inf") and q <= exact(hi))
    return lo_ok and hi_ok


# ---- exact 3-vectors: lists of rationals (Fraction, or gmpy2's mpq) ---------------------------


def sub(a: list, b: list) -> list:
    """The vector a - b, exactly."""
    return [x - y for x, y in zip(a, b, strict=True)]


def cross(a: list, b: list) -> list:
    """The cross product a x b, exactly."""
    return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]


def dot(a: list, b: list):
    """The dot product a . b, exactly (rationals: the order of the sum does not matter)."""
    return sum(x * y for x, y in zip(a, b, strict=True))
