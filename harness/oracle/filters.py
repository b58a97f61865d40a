"""The filtered tier: float64 evaluation with a rigorous running error bound.

A value is carried as a pair ``(v, e)`` of float64 arrays with ``|v - x| <= e`` for the exact
value ``x`` of the expression (``e = None`` means ``v`` is an exact input). Each operation
returns the rounded result and a bound built from the standard model of floating-point
arithmetic. The filter decides a sign where ``|v| > e`` (the exact value lies in
``[v - e, v + e]``, which excludes 0) or where ``e == 0`` (every step was exact). Anything else
is sent to the exact tier. This is the dynamic-filter idea of CGAL's ``Filtered_predicate``
and stage A of Shewchuk's adaptive predicates (Shewchuk 1997, ``predicates.c``),
with a running bound in place of a static constant.

Error bound
-----------
For round to nearest without underflow or overflow, ``fl(z) = z / (1 + d)`` with
``|d| <= u = 2^-53`` (Higham, *Accuracy and Stability of Numerical Algorithms*, 2nd ed.,
eq. 2.5), so ``|fl(z) - z| <= u |fl(z)|``. With ``|x^ - x| <= ex`` and ``|y^ - y| <= ey``:

- ``fl(x^ +- y^)``: error ``<= ex + ey + u |v|``;
- ``fl(x^ * y^)``: ``x^ y^ - x y = x^ (y^ - y) + y^ (x^ - x) - (x^ - x)(y^ - y)``, so the error
  is ``<= (|x^| + ex) ey + |y^| ex + u |v|``;
- ``fl(x^ / y)`` with ``y`` exact: error ``<= ex / |y| + u |v|``.

The bound itself is computed in float64 from non-negative terms; every rounding of that
computation loses at most a factor ``(1 - u)``, fewer than 256 roundings are chained in any
expression used here, so :func:`decided` multiplies ``e`` by ``1 + 2^-45`` before comparing.

No underflow, no overflow (the assumption of the model): :func:`safe_rows` admits a case only
when every nonzero input magnitude lies in ``[2^-150, 2^200]`` (float64 inputs; every finite
float32 qualifies, since float32 values are multiples of 2^-149 and below 2^128). Every input
is then a multiple of ``G = 2^-202`` (2^-149 for float32); a rounded product or sum of
multiples of ``G^a`` and ``G^b`` is a multiple of ``G^(a+b)`` (rounding to 53 bits keeps a
multiple of ``G^(a+b)`` a multiple of it), so every nonzero intermediate of degree <= 4 (the
largest used: ``tmax * det - num`` in the triangle test) has magnitude in
``[2^-808, 2^820]``, and every nonzero error term (at most three factors of ``u`` times such a
magnitude) is above ``2^-967``: no quantity leaves the normal range. Cases outside the safe
range (float64 subnormals, huge coordinates) go to the exact tier.

Double-double values
--------------------
Where float64 is too coarse (metrics that must be the correctly rounded float64 of an exact
quotient, comparisons whose margin is below an ulp of float64), :class:`DD` carries a value
as ``hi + lo`` (two float64 arrays, ``lo`` often None: zero) with a running bound ``err`` on
``|hi + lo - x|`` (None: exact). Sums and products of the leading parts are error-free
(:func:`two_sum`, :func:`two_prod`); only the low parts are rounded, so each operation's own
error is of order ``u^2`` relative (bounds derived at each operation). :func:`DD.sign`
decides where ``|hi| > 2 (err + |lo|)`` or the value is exact, and :func:`round_quotient`
gives the correctly rounded float64 of an exact quotient by deciding the signs of
``num - m den`` at the two rounding midpoints ``m`` around a candidate. The range
assumptions are checked per expression degree by :func:`safe_degree`. Exact sums of many
float64 terms, whose low parts DD arithmetic would round away, are
:mod:`harness.oracle.expansions`; double-doubles over the whole float64 range, beyond
:func:`safe_degree`, are :mod:`harness.oracle.xd`.

The switch
----------
:func:`force_exact` (a context manager) or the environment variable ``ROBUSTRAY_FORCE_EXACT``
(any value but "" and "0") sends every oracle question through the exact tier, as
``force_exact=True`` does for one call: the filters' answers are then never used, which is
how tests/unit/oracle/test_force_exact_equivalence.py checks that they change nothing.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from contextvars import ContextVar
from typing import cast

import numpy as np

from ._rows import row_all, row_min

__all__ = [
    "DD",
    "ENV_FORCE_EXACT",
    "U",
    "Value",
    "add",
    "certify_zero",
    "cross3",
    "decided",
    "div_exact",
    "dot3",
    "exact",
    "exact_forced",
    "force_exact",
    "grid_exponent",
    "mul",
    "midpoint_step",
    "resolve_force",
    "round_quotient",
    "safe_degree",
    "safe_rows",
    "sign",
    "sub",
    "two_prod",
    "two_sum",
    "two_tiers",
    "zero_threshold",
]

#: Unit roundoff of float64, the arithmetic of the filter.
U = 2.0**-53
_INFLATE = 1.0 + 2.0**-45
_LOW = 2.0**-150
_HIGH = 2.0**200

#: A filtered value: its float64 approximation and the rigorous bound on its error (None
#: where the value is exact).
Value = tuple[np.ndarray, np.ndarray | None]


def safe_rows(*arrays: np.ndarray, float32: bool) -> np.ndarray:
    """Rows (first axis) whose entries are all finite and in the filter's safe range.

    ``arrays`` are float64 arrays of shape (N,) or (N, k) holding the case's inputs (already
    widened from the working precision; ``float32`` says whether they came from float32).
    """
    ok: np.ndarray | None = None
    for a in arrays:
        mag = np.abs(a)
        good = mag <= _HIGH
        if not float32:
            good &= (mag >= _LOW) | (mag == 0)
        if good.ndim == 2:
            good = row_all(good)
        ok = good if ok is None else ok & good
    assert ok is not None, "safe_rows takes at least one array"
    return ok


def exact(v: np.ndarray) -> Value:
    """An exact input."""
    return v, None


def add(x: Value, y: Value) -> Value:
    """Rounded sum with its error bound."""
    v = x[0] + y[0]
    return v, _sum_err(x[1], y[1], v)


def sub(x: Value, y: Value) -> Value:
    """Rounded difference with its error bound."""
    v = x[0] - y[0]
    return v, _sum_err(x[1], y[1], v)


# The error terms below are built with in-place operations (fewer temporaries); each is the
# same sequence of roundings as the formula written beside it.


def _sum_err(ex, ey, v):
    # e = U |v| + ex + ey (left to right)
    e = np.abs(v)
    e *= U
    if ex is not None:
        e += ex
    if ey is not None:
        e += ey
    return e


def mul(x: Value, y: Value) -> Value:
    """Rounded product with its error bound."""
    xv, ex = x
    yv, ey = y
    v = xv * yv
    # e = U |v| + (|xv| + ex) ey + |yv| ex (left to right)
    e = np.abs(v)
    e *= U
    if ey is not None:
        t = np.abs(xv)
        if ex is not None:
            t += ex
        t *= ey
        e += t
    if ex is not None:
        t = np.abs(yv)
        t *= ex
        e += t
    return v, e


def div_exact(x: Value, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rounded quotient by an exact nonzero divisor, with its error bound."""
    xv, ex = x
    v = xv / y
    e = U * np.abs(v)
    if ex is not None:
        e = e + ex / np.abs(y)
    return v, e


def dot3(a: list[Value], b: list[Value]) -> Value:
    """Left-to-right dot product of two 3-vectors of values."""
    return add(add(mul(a[0], b[0]), mul(a[1], b[1])), mul(a[2], b[2]))


def cross3(a: list[Value], b: list[Value]) -> list[Value]:
    """Cross product of two 3-vectors of values."""
    return [
        sub(mul(a[1], b[2]), mul(a[2], b[1])),
        sub(mul(a[2], b[0]), mul(a[0], b[2])),
        sub(mul(a[0], b[1]), mul(a[1], b[0])),
    ]


def decided(x: Value) -> np.ndarray:
    """Where the sign of the exact value is certain."""
    v, e = x
    if e is None:
        return np.ones(np.shape(v), dtype=bool)
    with np.errstate(invalid="ignore", over="ignore"):
        return (np.abs(v) > e * _INFLATE) | (e == 0)


def sign(x: Value) -> np.ndarray:
    """The sign (int8) of the computed value; the exact sign where :func:`decided` holds."""
    return np.sign(x[0]).astype(np.int8)


# ---------------------------------------------------------------------------------------------
# The switch: every oracle question through the exact tier.

#: Environment variable that forces the exact tier in this process and its workers.
ENV_FORCE_EXACT = "ROBUSTRAY_FORCE_EXACT"
_FORCED: ContextVar[bool] = ContextVar("robustray_force_exact", default=False)


@contextmanager
def force_exact(on: bool = True) -> Iterator[None]:
    """Within the block, every filtered oracle question is answered by the exact tier."""
    token = _FORCED.set(bool(on))
    try:
        yield
    finally:
        _FORCED.reset(token)


def exact_forced() -> bool:
    """Whether the exact tier is forced (:func:`force_exact` or ``ROBUSTRAY_FORCE_EXACT``)."""
    return _FORCED.get() or os.environ.get(ENV_FORCE_EXACT, "") not in ("", "0")


def resolve_force(flag: bool | None) -> bool:
    """An oracle function's ``force_exact`` argument: None follows the switch."""
    return exact_forced() if flag is None else bool(flag)


def two_tiers(
    answered: np.ndarray,
    safe: Callable[[], np.ndarray],
    filtered: Callable[[np.ndarray], tuple[np.ndarray, ...]],
    exact_tier: Callable[[np.ndarray], tuple[np.ndarray, ...]],
    outs: tuple[np.ndarray, ...],
    *,
    force_exact: bool,
) -> np.ndarray:
    """Answer an oracle question on the rows not yet ``answered``: the filter first, then
    the exact tier on what it leaves.

    ``answered`` (N,) bool marks rows settled without either tier (non-finite input, an
    empty box); ``safe()`` gives the (N,) rows the filter may take (called only when the
    exact tier is not forced); ``filtered(rows)`` returns ``(decided, *answers)`` on an index
    array of rows, ``exact_tier(rows)`` the answers on the rows left. ``outs`` are the
    (N, ...) answer arrays, in the order of the answers, filled in place. Returns the (N,)
    rows answered before or by the filter (a result's ``filter_decided``).
    """
    by_filter = answered.copy()
    todo = ~answered
    if not force_exact:
        cand = np.flatnonzero(todo & safe())
        if cand.size:
            decided_rows, *answers = filtered(cand)
            got = cand[decided_rows]
            for out, value in zip(outs, answers, strict=True):
                out[got] = value[decided_rows]
            by_filter[got] = True
            todo[got] = False
    rest = np.flatnonzero(todo)
    if rest.size:
        for out, value in zip(outs, exact_tier(rest), strict=True):
            out[rest] = value
    return by_filter


# ---------------------------------------------------------------------------------------------
# Error-free transforms (the oracle's own: the library under test does not grade itself).

_SPLITTER = 134217729.0  # 2^27 + 1, Veltkamp's splitting constant for binary64


def two_sum(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(s, e)`` with ``s = fl(a + b)`` and ``s + e = a + b`` exactly.

    Knuth's branch-free TwoSum (TAOCP vol. 2, 4.2.2, theorem B): exact for all finite
    float64 (subnormals included) unless ``s`` overflows.
    """
    s = a + b
    z = s - a
    e = (a - (s - z)) + (b - z)
    return s, e


def two_prod(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(p, e)`` with ``p = fl(a b)`` and ``p + e = a b`` exactly.

    Dekker's product with Veltkamp's split (Dekker 1971): exact when ``|a|, |b| < 2^995``
    (the split does not overflow) and the exponents of ``a`` and ``b`` sum to at least
    -970 (``e`` is representable; Boldo, "Pitfalls of a full floating-point proof", 2006).
    :func:`safe_degree` guarantees both for every product the filters form.
    """
    p = a * b
    t = _SPLITTER * a
    ah = t - (t - a)
    al = a - ah
    t = _SPLITTER * b
    bh = t - (t - b)
    bl = b - bh
    e = ((ah * bh - p) + ah * bl + al * bh) + al * bl
    return p, e


def safe_degree(*arrays: np.ndarray, degree: int, float32: bool) -> np.ndarray:
    """Rows (first axis) whose inputs keep every :class:`DD` expression of ``degree`` exact.

    ``arrays`` are float64 arrays (N,) or (N, k) of the inputs (widened from float32 when
    ``float32``). Every finite float64 input with ``|x| >= 2^-L`` is a multiple of
    ``G = 2^-(L + 52)`` (a float32 one of ``max(2^-149, 2^-(L + 23))``); sums, products and
    roundings to 53 bits of multiples of ``G^a`` and ``G^b`` are multiples of ``G^(a+b)``, so
    every nonzero quantity of degree <= ``degree`` (leading and low parts alike) has
    magnitude at least ``G^degree``. ``L`` is chosen so that ``G^degree >= 2^-960``: every
    product of such quantities then has exponents summing above -970 (:func:`two_prod`
    exact). The upper end ``2^H`` with ``H degree <= 980`` keeps sums of up to 2^10 such
    products below 2^990 (no overflow, Veltkamp splits below 2^995). Error terms may still
    underflow; :meth:`DD.sign` allows for that.
    Exact zeros are always admitted.
    """
    if float32:
        low_exp = min(149, 960 // degree)
        low = 0.0 if 149 * degree <= 960 else 2.0 ** (23 - low_exp)
    else:
        low = 2.0 ** (52 - 960 // degree)
    high = 2.0 ** (980 // degree)
    ok = None
    for a in arrays:
        mag = np.abs(a)
        good = (mag <= high) & ((mag >= low) | (mag == 0))
        if good.ndim == 2:
            good = row_all(good)
        ok = good if ok is None else ok & good
    return cast(np.ndarray, ok)  # callers pass at least one array


# ---------------------------------------------------------------------------------------------
# Exact zeros: the grid of the inputs.

_NO_BIT = np.iinfo(np.int64).max


def grid_exponent(*arrays: np.ndarray) -> np.ndarray:
    """Per row (first axis), the smallest exponent g of a set bit of any nonzero input:
    every input of the row is an integer multiple of ``2^g`` (int64; a huge value for a row
    of zeros). ``arrays`` are finite float64 arrays (N,) or (N, k)."""
    g = None
    for a in arrays:
        a2 = a.reshape(a.shape[0], -1)
        m, e = np.frexp(a2)
        mant = (m * 2.0**53).astype(np.int64)  # exact: 53 significant bits
        low = mant & -mant  # the lowest set bit (0 for a zero input)
        _, tz = np.frexp(low.astype(np.float64))  # low = 2^(tz - 1): exact
        bit = row_min(np.where(mant != 0, e.astype(np.int64) - 54 + tz, _NO_BIT))
        g = bit if g is None else np.minimum(g, bit)
    return cast(np.ndarray, g)  # callers pass at least one array


def zero_threshold(g: np.ndarray, low_degree: int, high_degree: int) -> np.ndarray:
    """``2^(g k)`` (float64, 0 where it underflows): every value of a polynomial whose
    monomials have degrees in [low_degree, high_degree] in inputs that are multiples of
    ``2^g`` is an integer multiple of it (``k`` = high_degree where g < 0, low_degree
    otherwise), so such a value below it in magnitude is exactly 0. Thresholds below
    2^-1000 are returned as 0 (no certificate): :meth:`DD.sign` and :func:`certify_zero`
    rely on ``u`` times the threshold exceeding every underflow loss of their bounds."""
    k = np.where(g < 0, high_degree, low_degree)
    exp = np.clip(np.where(g == _NO_BIT, 0, g) * k, -1100, 1100)
    # Below 2^-1000 the tests that use it could not absorb the underflow of error terms.
    return np.where(exp < -1000, 0.0, np.ldexp(1.0, exp.astype(np.int64)))


def certify_zero(x: Value, threshold: np.ndarray) -> Value:
    """``x`` with ``(0, 0)`` where ``|v| + e < threshold`` (see :func:`zero_threshold`):
    then the exact value, a multiple of the threshold, is 0. The test is strict after
    rounding ``|v| + e (1 + 2^-45)`` (which is at least the exact bound); the threshold is a
    power of two, so a computed sum below it stays below it by a relative u."""
    v, e = x
    if e is None:
        return x
    with np.errstate(invalid="ignore", over="ignore"):
        zero = np.abs(v) + e * _INFLATE < threshold
    if not zero.any():
        return x
    return np.where(zero, 0.0, v), np.where(zero, 0.0, e)


# ---------------------------------------------------------------------------------------------
# Double-double values with a running error bound.


def _abs_sum(*terms):
    """Sum of the non-None non-negative terms (None when there are none)."""
    out = None
    for t in terms:
        if t is not None:
            out = t if out is None else out + t
    return out


class DD:
    """``hi + lo`` with ``|hi + lo - x| <= err`` for the exact value ``x`` (see module docs).

    ``lo`` None means 0 and ``err`` None means exact. Every operation keeps ``hi`` the
    float64 nearest to ``hi + lo`` (the last step is :func:`two_sum` or :func:`two_prod`),
    so ``hi = 0`` only where ``hi + lo = 0``. Operands are DD or float64 arrays (exact).

    Error bound of each operation (u = 2^-53; ``|fl(z) - z| <= u |fl(z)|`` for each
    rounding, Higham 2nd ed. eq. 2.5; the bound's own roundings are absorbed by the factor 2
    of :meth:`sign`, which tolerates a bound low by a factor ``(1 - u)^k`` for any k below
    2^51):

    - ``x + y``: ``(s, t) = two_sum(x.hi, y.hi)`` is exact; ``v1 = fl(t + x.lo)``,
      ``v = fl(v1 + y.lo)`` lose exactly ``r1`` and ``r2``, the errors :func:`two_sum`
      returns beside them; ``(hi, lo) = two_sum(s, v)`` is exact. err = ``ex + ey + |r1| +
      |r2|`` (terms of absent low parts dropped): an exact addition adds nothing.
    - ``x y``: ``(p, q) = two_prod(x.hi, y.hi)`` exact; ``c = fl(x.hi y.lo)``,
      ``d = fl(x.lo y.hi)``, ``v = fl(fl(q + c) + d)`` add ``u (|c| + |d| + |q + c| + |v|)``;
      the dropped ``x.lo y.lo`` adds ``|x.lo| |y.lo|``; propagation adds
      ``(|x.hi| + |x.lo| + ex) ey + (|y.hi| + |y.lo|) ex`` (from
      ``XY - x y = x (Y - y) + y (X - x) + (X - x)(Y - y)``).
    - scaling by a power of two: exact.

    Assumptions: round to nearest, no overflow, no underflow of a leading part or of a
    product's error term: :func:`safe_degree` of the expression's degree.
    """

    __slots__ = ("err", "hi", "lo")

    def __init__(self, hi: np.ndarray, lo: np.ndarray | None = None, err=None) -> None:
        self.hi = hi
        self.lo = lo
        self.err = err

    @staticmethod
    def of(x: DD | np.ndarray) -> DD:
        """``x`` as a double-double (a float64 array gets a zero low part)."""
        return x if isinstance(x, DD) else DD(np.asarray(x, dtype=np.float64))

    def __neg__(self) -> DD:
        return DD(-self.hi, None if self.lo is None else -self.lo, self.err)

    def __add__(self, other: DD | np.ndarray) -> DD:
        y = DD.of(other)
        s, t = two_sum(self.hi, y.hi)
        if self.lo is None and y.lo is None:
            return DD(s, t, _abs_sum(self.err, y.err))
        v = t
        rounding = None
        for low in (self.lo, y.lo):
            if low is not None:
                v, r = two_sum(v, low)  # the rounding error itself, exactly
                r = np.abs(r)
                rounding = r if rounding is None else rounding + r
        hi, lo = two_sum(s, v)
        return DD(hi, lo, _abs_sum(self.err, y.err, rounding))

    __radd__ = __add__

    def __sub__(self, other: DD | np.ndarray) -> DD:
        return self + (-DD.of(other))

    def __rsub__(self, other: DD | np.ndarray) -> DD:
        return DD.of(other) + (-self)

    def __mul__(self, other: DD | np.ndarray) -> DD:
        y = DD.of(other)
        x = self
        p, q = two_prod(x.hi, y.hi)
        prop = None
        if y.err is not None:
            mag = np.abs(x.hi)
            if x.lo is not None:
                mag = mag + np.abs(x.lo)
            if x.err is not None:
                mag = mag + x.err
            prop = mag * y.err
        if x.err is not None:
            mag = np.abs(y.hi)
            if y.lo is not None:
                mag = mag + np.abs(y.lo)
            prop = _abs_sum(prop, mag * x.err)
        if x.lo is None and y.lo is None:
            return DD(p, q, prop)
        v = q
        rounding = None
        for part in (
            None if y.lo is None else x.hi * y.lo,
            None if x.lo is None else x.lo * y.hi,
        ):
            if part is not None:
                v = v + part
                r = np.abs(part) + np.abs(v)
                r *= U
                rounding = r if rounding is None else rounding + r
        if x.lo is not None and y.lo is not None:
            rounding = rounding + np.abs(x.lo) * np.abs(y.lo)
        hi, lo = two_sum(p, v)
        return DD(hi, lo, _abs_sum(prop, rounding))

    __rmul__ = __mul__

    def scale(self, power_of_two: float) -> DD:
        """``x * power_of_two`` (exact: a power of two, no underflow or overflow)."""
        f = float(power_of_two)
        return DD(
            self.hi * f,
            None if self.lo is None else self.lo * f,
            None if self.err is None else self.err * abs(f),
        )

    def times_sign(self, s: np.ndarray) -> DD:
        """``x * s`` for signs ``s`` in {-1, 0, 1} (exact: the error bound is unchanged)."""
        f = s.astype(np.float64)
        return DD(self.hi * f, None if self.lo is None else self.lo * f, self.err)

    def take(self, idx) -> DD:
        """The rows ``idx`` (an index or mask) of every part."""
        return DD(
            self.hi[idx],
            None if self.lo is None else self.lo[idx],
            None if self.err is None else self.err[idx],
        )

    def sign(self, zero_below: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """``(sign, decided)``: int8 signs, exact where ``decided``.

        ``zero_below``: a :func:`zero_threshold` of the expression: where ``|hi| + |lo| +
        2 err`` is below it, the exact value is 0 (decided, sign 0).

        An exact value (``err`` None: no rounding happened) is decided everywhere: ``hi``
        has the sign of ``hi + lo``. Otherwise decided where ``|hi| > 2 (err + |lo|) +
        2^-1000`` (computed in float64): then ``|hi + lo| >= |hi| - |lo|`` exceeds ``2 err^
        (1 - u)^2 + 2^-1000 (1 - u)^2``, which is above the exact bound, since the computed
        ``err^`` is at most a factor ``(1 - u)^-k`` (k < 2^51 roundings) plus the underflow
        losses of its terms (each below 2^-1074) below it.
        """
        s = np.sign(self.hi).astype(np.int8)
        if self.err is None:
            return s, np.ones(np.shape(self.hi), dtype=bool)
        slack = self.err if self.lo is None else self.err + np.abs(self.lo)
        with np.errstate(invalid="ignore", over="ignore"):
            dec = np.abs(self.hi) > 2.0 * slack + _TINY
            if zero_below is not None:
                zero = ~dec & (np.abs(self.hi) + 2.0 * slack < zero_below)
                s = np.where(zero, 0, s).astype(np.int8)
                dec |= zero
        return s, dec


#: Absolute floor of :meth:`DD.sign`: covers the underflow losses of the error terms.
_TINY = 2.0**-1000


_LEAST = 2.0**-960


def midpoint_step(qt, up, down, s_hi, d_hi, s_lo, d_lo):
    """One step of the rounding search: the signs (decided where ``d_*``) of ``quotient -
    m`` at the upper and lower midpoints of the candidates ``qt`` (neighbours ``up``,
    ``down``) give ``(next candidates, final, retry)``: final where ``qt`` is the rounding
    (ties settled by parity: to the even neighbour), retry where the quotient is past a
    midpoint and the candidate moved one float toward it."""
    known = d_hi & d_lo
    odd = (qt.view(np.int64) & 1) == 1
    go_up = known & ((s_hi > 0) | ((s_hi == 0) & odd))
    go_down = known & ~go_up & ((s_lo < 0) | ((s_lo == 0) & odd))
    final = known & (s_hi <= 0) & (s_lo >= 0)  # includes the ties, settled by parity
    return np.where(go_up, up, np.where(go_down, down, qt)), final, known & ~final


def round_quotient(
    num: DD, den: DD, num_zero_below: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """``(q, decided)``: the float64 nearest to ``num / den`` (ties to even) where decided.

    A candidate ``q = fl(num.hi / den.hi)`` is correct iff the exact quotient lies between
    the midpoints ``m- = q - (q - q-)/2`` and ``m+ = q + (q+ - q)/2`` (``q-``, ``q+`` its
    float64 neighbours), ties going to the even one. The midpoints are exact double-doubles
    ``(q, +-half spacing)``, so the test is the sign of ``num - m den`` (times sign(den)),
    decided by :meth:`DD.sign`; a candidate found outside is moved one float toward the
    quotient and tested again (at most three times). Undecided: a sign the filter cannot
    decide, ``den`` not certainly nonzero, ``|num.hi|`` or ``|den.hi|`` below 2^-960 (then
    the products with the midpoints could lose their error terms to underflow), or ``|q|``
    outside ``[2^-960, 2^960]`` (subnormal spacings and overflow are left to the exact
    tier). ``q = 0`` exactly where ``num`` is certainly 0 (``num_zero_below`` as for
    :meth:`DD.sign`).
    """
    sn, dn = num.sign(num_zero_below)
    sd, dd = den.sign()
    n = np.shape(num.hi)[0] if np.ndim(num.hi) else 1
    ok = dn & dd & (sd != 0) & (np.abs(den.hi) >= _LEAST)
    with np.errstate(all="ignore"):
        q = np.asarray(num.hi / den.hi, dtype=np.float64).reshape(n)
        zero = ok & (sn == 0)
        mag = np.abs(q)
        ok &= zero | ((mag >= _LEAST) & (mag <= 2.0**960) & (np.abs(num.hi) >= _LEAST))
    q = np.where(zero, 0.0, q)
    decided = zero.copy()
    todo = np.flatnonzero(ok & ~zero)
    for _ in range(3):
        if not todo.size:
            break
        qt = q[todo]
        num_t, den_t = num.take(todo), den.take(todo)
        sdt = sd[todo]
        up = np.nextafter(qt, np.inf)
        down = np.nextafter(qt, -np.inf)
        s_hi, d_hi = (num_t - den_t * DD(qt, (up - qt) * 0.5)).sign()
        s_lo, d_lo = (num_t - den_t * DD(qt, (down - qt) * 0.5)).sign()
        q[todo], final, retry = midpoint_step(qt, up, down, s_hi * sdt, d_hi, s_lo * sdt, d_lo)
        decided[todo[final]] = True
        todo = todo[retry]  # moved one float: test the new candidate
    return q, decided
