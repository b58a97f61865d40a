"""pbrt-v4 ``Interval`` (``src/pbrt/util/math.h``, ``math.cpp``), vectorised over numpy arrays.

An :class:`Interval` holds ``low`` and ``high``, numpy arrays (or numpy scalars) of one float
dtype, the working ``Float`` (float32 or float64; pbrt-v4's ``Interval`` uses the build's
``Float``). Every operation follows pbrt-v4's CPU semantics bit for bit: the endpoint operation
is rounded to nearest and then nudged one ulp outward with ``NextFloatUp`` / ``NextFloatDown``
(``AddRoundUp`` and its siblings in ``src/pbrt/util/float.h``), even when it was exact. Results
built with pbrt's two-argument constructor (``Interval(a, b)`` or a braced ``{a, b}``) are
re-ordered with ``std::min`` / ``std::max`` exactly as pbrt does, including their NaN behaviour
(``std::min(a, b)`` is ``b < a ? b : a``).

Where the harness found a pbrt routine that is not an enclosure, the faithful routine keeps
pbrt's name and a corrected variant carries its own name (``*_conservative``); see
docs/findings.md, section "Numeric core".

The module is one concept, as ``math.h`` has it: the ``Interval`` class with its operators,
and the free functions pbrt-v4 defines on it (``Sqr``, ``Sqrt``, ``FMA``,
``DifferenceOfProducts``, ``SumOfProducts``, ``Quadratic``, the trigonometric functions),
each beside its corrected variant. It is kept whole although it is long: the operators and
the free functions share the precision checks and the outward-rounding steps, and a reader
checks them against the one pbrt-v4 section they follow.
"""

from __future__ import annotations

import numpy as np

from . import _eft
from ._enclosure import (
    Enclosure,
    next_down,
    next_up,
    std_max,
    std_max_list,
    std_min,
    std_min_list,
)
from .errors import InvalidArgument, PrecisionMismatch, describe
from .precision import Precision, resolve_precision
from .validate import as_float_array, float_operands, scalar_as_array

__all__ = [
    "LIBM_ERROR_ULPS",
    "Interval",
    "acos",
    "acos_conservative",
    "ceil",
    "cos",
    "cos_conservative",
    "difference_of_products",
    "difference_of_products_conservative",
    "floor",
    "fma",
    "in_range",
    "maximum",
    "minimum",
    "mul_pow2",
    "quadratic",
    "sin",
    "sin_conservative",
    "sqr",
    "sqrt",
    "sum_of_products",
    "sum_of_products_conservative",
    "sum_squares",
]


def _float_operand(x: object, name: str, prec: Precision) -> np.ndarray:
    return as_float_array(scalar_as_array(x), name, prec)


def _pow2_check(s: object, name: str, prec: Precision) -> np.ndarray:
    s = _float_operand(s, name, prec)
    with np.errstate(all="ignore"):
        mant, _ = np.frexp(np.abs(s))
    if not np.all(np.isfinite(s) & (mant == prec.type(0.5))):
        raise InvalidArgument(
            f"{name}={describe(s)} must be a (signed) power of two: mul_pow2 scales exactly "
            "(pbrt's MulPow2 asserts IsPowerOf2(abs(s)))"
        )
    return s


class Interval(Enclosure):
    """pbrt-v4 ``Interval``: [low, high] of the working Float, no separate value.

    Parameters
    ----------
    low, high : array_like
        Endpoints; stored as [min(low, high), max(low, high)] with C++ std::min/std::max
        semantics, as pbrt's two-argument constructor does. With ``high`` omitted the interval
        is the point [low, low] (pbrt's explicit ``Interval(v)``).
    prec : Precision, optional
        Inferred from the arrays when omitted.

    Operators ``+ - * /`` (with an Interval or a Float on either side), unary ``-``, ``abs``
    follow pbrt-v4's CPU code; a Float operand is anything that is not an Interval: a numpy
    array or scalar of the working dtype, or a Python number (converted to the working dtype,
    as C++ converts a double literal to float). ``==`` and ``!=`` are deliberately not
    overloaded: pbrt's ``operator==(Float)`` (Exactly) and ``operator!=(Float)`` ("outside")
    are not negations of each other; use :meth:`exactly`, :meth:`excludes`, :meth:`same_as`.
    """

    __slots__ = ("high", "low", "prec")

    def __init__(self, low: object, high: object = None, prec: Precision | None = None):
        prec, (lo, hi), _ = float_operands(prec, low=low, high=low if high is None else high)
        self.prec = prec
        self.low = std_min(lo, hi)[()]
        self.high = std_max(lo, hi)[()]

    @classmethod
    def _raw(cls, low: np.ndarray, high: np.ndarray, prec: Precision) -> Interval:
        """An interval from endpoints already in order (pbrt's field-wise assignment)."""
        i = object.__new__(cls)
        i.prec = prec
        i.low = low[()] if isinstance(low, np.ndarray) else low
        i.high = high[()] if isinstance(high, np.ndarray) else high
        return i

    @classmethod
    def _ordered(cls, a: np.ndarray, b: np.ndarray, prec: Precision) -> Interval:
        """pbrt's ``Interval(a, b)`` / ``{a, b}``: reorder with std::min / std::max."""
        return cls._raw(std_min(a, b), std_max(a, b), prec)

    @classmethod
    def from_value_and_error(cls, v: object, err: object, prec: Precision | None = None):
        """pbrt ``FromValueAndError``: the point v if err == 0, else
        [SubRoundDown(v, err), AddRoundUp(v, err)].

        Error bound
        -----------
        Encloses [v - err, v + err] exactly for finite v, err >= 0 (round to nearest, then one
        ulp outward). Source: pbrt-v4 ``Interval::FromValueAndError``, 4e section 6.8.1.
        """
        v, err = scalar_as_array(v), scalar_as_array(err)
        prec = resolve_precision(prec, v=v, err=err)
        v = as_float_array(v, "v", prec)
        err = as_float_array(err, "err", prec)
        with np.errstate(all="ignore"):
            point = err == 0
            lo = np.where(point, v, next_down(v - err))
            hi = np.where(point, v, next_up(v + err))
        return cls._raw(lo, hi, prec)

    @classmethod
    def pi(cls, prec: Precision) -> Interval:
        """pbrt-v4 ``Interval::Pi()``: the two floats around pi.

        binary32: [3.1415925, 3.14159274] (the C++ double literals converted to float, the
        float just below and the float just above pi); binary64: [3.1415926535897931,
        3.1415926535897936] (the double just below pi and the one above it).

        Error bound
        -----------
        Contains pi exactly (each end is within one ulp of pi, on its side). Source:
        pbrt-v4 ``Interval::Pi``, ``util/math.h``.
        """
        if not isinstance(prec, Precision):
            raise InvalidArgument(f"prec={describe(prec)} must be FLOAT32 or FLOAT64")
        if prec.dtype == np.float32:
            lo, hi = prec.type(3.1415925), prec.type(3.14159274)
        else:
            lo, hi = prec.type(3.1415926535897931), prec.type(3.1415926535897936)
        return cls._raw(np.asarray(lo), np.asarray(hi), prec)

    # -- accessors (dtype, shape, lower_bound, upper_bound: Enclosure) -----------------

    def __getitem__(self, k: int):
        """pbrt ``operator[]``: 0 gives low, 1 gives high (not element indexing)."""
        if k == 0:
            return self.low
        if k == 1:
            return self.high
        raise InvalidArgument(f"k={k!r}: an Interval has endpoints 0 (low) and 1 (high)")

    def element(self, index) -> Interval:
        """The sub-interval(s) at ``index`` of the endpoint arrays."""
        return Interval._raw(np.asarray(self.low)[index], np.asarray(self.high)[index], self.prec)

    def midpoint(self):
        """pbrt ``Midpoint()`` = (low + high) / 2, round to nearest in the working dtype.

        Overflows (or is NaN for [-inf, inf]) as in pbrt. Also pbrt's ``(Float)`` conversion.
        """
        with np.errstate(all="ignore"):
            return (self.low + self.high) / self.prec.type(2)

    def width(self):
        """pbrt ``Width()`` = high - low, round to nearest (not rounded up)."""
        with np.errstate(all="ignore"):
            return self.high - self.low

    def __float__(self) -> float:
        return float(self.midpoint())

    def exactly(self, v: object):
        """pbrt ``Exactly(v)`` (and ``operator==(Float)``): low == v == high."""
        v = _float_operand(v, "v", self.prec)
        return (self.low == v) & (self.high == v)

    def excludes(self, v: object):
        """pbrt ``operator!=(Float f)``: f < low or f > high (not the negation of exactly)."""
        v = _float_operand(v, "v", self.prec)
        return (v < self.low) | (v > self.high)

    def same_as(self, other: Interval):
        """pbrt ``operator==(Interval)``: both endpoints equal."""
        o = self._other(other, "other")
        return (self.low == o.low) & (self.high == o.high)

    def is_exact(self):
        """Width 0 (pbrt's ``IsExact`` on Point3fi/Vector3fi components)."""
        return self.width() == 0

    # -- three-way comparisons (explicit; intervals have no total order) ----------------

    def _bounds_of(self, x: object) -> tuple[np.ndarray, np.ndarray]:
        if isinstance(x, Interval):
            o = self._other(x, "other")
            return o.low, o.high
        v = _float_operand(x, "other", self.prec)
        return v, v

    def certainly_lt(self, other):
        """Every value of self is < every value of other: high < other.low."""
        return self.high < self._bounds_of(other)[0]

    def possibly_lt(self, other):
        """Some value of self is < some value of other: low < other.high."""
        return self.low < self._bounds_of(other)[1]

    def certainly_le(self, other):
        """Every value of self is <= every value of other: high <= other.low."""
        return self.high <= self._bounds_of(other)[0]

    def possibly_le(self, other):
        """Some value of self is <= some value of other: low <= other.high."""
        return self.low <= self._bounds_of(other)[1]

    def certainly_gt(self, other):
        """Every value of self is > every value of other: low > other.high."""
        return self.low > self._bounds_of(other)[1]

    def possibly_gt(self, other):
        """Some value of self is > some value of other: high > other.low."""
        return self.high > self._bounds_of(other)[0]

    def certainly_ge(self, other):
        """Every value of self is >= every value of other: low >= other.high."""
        return self.low >= self._bounds_of(other)[1]

    def possibly_ge(self, other):
        """Some value of self is >= some value of other: high >= other.low."""
        return self.high >= self._bounds_of(other)[0]

    def certainly_eq(self, other):
        """Both are the same single point."""
        lo, hi = self._bounds_of(other)
        return (self.low == self.high) & (lo == hi) & (self.low == lo)

    def possibly_eq(self, other):
        """The two overlap (pbrt ``InRange(Interval, Interval)``)."""
        lo, hi = self._bounds_of(other)
        return (self.low <= hi) & (self.high >= lo)

    # -- arithmetic ---------------------------------------------------------------------

    def _other(self, other: Interval, name: str) -> Interval:
        if other.prec is not self.prec:
            raise PrecisionMismatch(
                f"{name} is a {other.prec.name} Interval but self is {self.prec.name}; "
                "convert one of them (no silent promotion)"
            )
        return other

    def _point(self, f: object, name: str) -> Interval:
        """pbrt's explicit Interval(f) promotion of a Float operand."""
        v = _float_operand(f, name, self.prec)
        return Interval._raw(v, v, self.prec)

    def __neg__(self) -> Interval:
        # pbrt: return {-high, -low} (braced: reordered).
        return Interval._ordered(-self.high, -self.low, self.prec)

    def __pos__(self) -> Interval:
        return self

    def __add__(self, other) -> Interval:
        if not isinstance(other, Interval):
            other = self._point(other, "other")
        o = self._other(other, "other")
        with np.errstate(all="ignore"):
            return Interval._ordered(
                next_down(self.low + o.low), next_up(self.high + o.high), self.prec
            )

    def __radd__(self, other) -> Interval:
        return self._point(other, "other") + self

    def __sub__(self, other) -> Interval:
        if not isinstance(other, Interval):
            other = self._point(other, "other")
        o = self._other(other, "other")
        with np.errstate(all="ignore"):
            return Interval._ordered(
                next_down(self.low - o.high), next_up(self.high - o.low), self.prec
            )

    def __rsub__(self, other) -> Interval:
        return self._point(other, "other") - self

    def __mul__(self, other) -> Interval:
        if not isinstance(other, Interval):
            return self._mul_float(other)
        o = self._other(other, "other")
        a, b = self, o
        with np.errstate(all="ignore"):
            prods = [a.low * b.low, a.high * b.low, a.low * b.high, a.high * b.high]
            lo = std_min_list([next_down(p) for p in prods])
            hi = std_max_list([next_up(p) for p in prods])
        return Interval._ordered(lo, hi, self.prec)

    def __rmul__(self, other) -> Interval:
        return self._mul_float(other)

    def _mul_float(self, f: object) -> Interval:
        # pbrt-v4 operator*(Float f, Interval i): sign-based two-product shortcut; f = 0 goes
        # to the second branch and gives [dn(0), up(0)] = [-denorm_min, +denorm_min].
        f = _float_operand(f, "f", self.prec)
        with np.errstate(all="ignore"):
            pos = f > 0
            a = np.where(pos, next_down(f * self.low), next_down(f * self.high))
            b = np.where(pos, next_up(f * self.high), next_up(f * self.low))
        return Interval._ordered(a, b, self.prec)

    def __truediv__(self, other) -> Interval:
        if not isinstance(other, Interval):
            return self._div_float(other)
        o = self._other(other, "other")
        a = self
        inf = self.prec.type(np.inf)
        with np.errstate(all="ignore"):
            quots = [a.low / o.low, a.high / o.low, a.low / o.high, a.high / o.high]
            lo = std_min_list([next_down(q) for q in quots])
            hi = std_max_list([next_up(q) for q in quots])
            zero = (o.low <= 0) & (0 <= o.high)  # InRange(0, i): inclusive
            lo = np.where(zero, -inf, lo)
            hi = np.where(zero, inf, hi)
        return Interval._ordered(lo, hi, self.prec)

    def _div_float(self, f: object) -> Interval:
        f = _float_operand(f, "f", self.prec)
        inf = self.prec.type(np.inf)
        with np.errstate(all="ignore"):
            pos = f > 0
            a = np.where(pos, next_down(self.low / f), next_down(self.high / f))
            b = np.where(pos, next_up(self.high / f), next_up(self.low / f))
            zero = f == 0
            a = np.where(zero, -inf, a)
            b = np.where(zero, inf, b)
        return Interval._ordered(a, b, self.prec)

    def __rtruediv__(self, other) -> Interval:
        # pbrt-v4 operator/(Float f, Interval i).
        f = _float_operand(other, "f", self.prec)
        inf = self.prec.type(np.inf)
        with np.errstate(all="ignore"):
            pos = f > 0
            a = np.where(pos, next_down(f / self.high), next_down(f / self.low))
            b = np.where(pos, next_up(f / self.low), next_up(f / self.high))
            zero = (self.low <= 0) & (0 <= self.high)
            a = np.where(zero, -inf, a)
            b = np.where(zero, inf, b)
        return Interval._ordered(a, b, self.prec)

    def __abs__(self) -> Interval:
        # pbrt-v4 Abs: unchanged if low >= 0; negated if high <= 0; else [0, max(-low, high)].
        lo, hi = self.low, self.high
        zero = self.prec.type(0)
        nonneg = lo >= 0
        nonpos = hi <= 0
        new_lo = np.where(nonneg, lo, np.where(nonpos, -hi, zero))
        new_hi = np.where(nonneg, hi, np.where(nonpos, -lo, std_max(-lo, hi)))
        return Interval._raw(new_lo, new_hi, self.prec)

    def __bool__(self) -> bool:
        raise TypeError("an Interval has no truth value; use certainly_*/possibly_* methods")

    def __repr__(self) -> str:
        return f"Interval(low={self.low!r}, high={self.high!r})"


def _interval(x: object, name: str) -> Interval:
    if not isinstance(x, Interval):
        raise InvalidArgument(f"{name}={describe(x)} must be a robustray.interval.Interval")
    return x


def _same_prec(**intervals: Interval) -> Precision:
    items = [(n, _interval(i, n)) for n, i in intervals.items()]
    prec = items[0][1].prec
    for n, i in items[1:]:
        if i.prec is not prec:
            raise PrecisionMismatch(
                f"{n} is a {i.prec.name} Interval but {items[0][0]} is {prec.name}; "
                "use one precision (no silent promotion)"
            )
    return prec


def in_range(v: object, i: Interval):
    """pbrt ``InRange``: low <= v <= high for a Float v; overlap for an Interval v.

    Error bound
    -----------
    Exact: comparisons of the endpoints with v, no rounding. Source: pbrt-v4 ``InRange``,
    ``util/math.h``.
    """
    i = _interval(i, "i")
    if isinstance(v, Interval):
        return i.possibly_eq(v)
    v = _float_operand(v, "v", i.prec)
    return (v >= i.low) & (v <= i.high)


def sqr(i: Interval) -> Interval:
    """pbrt-v4 ``Sqr(Interval)``.

    With m <= M the sorted absolute endpoints: [0, MulRoundUp(M, M)] when 0 is in I
    (inclusive), else [MulRoundDown(m, m), MulRoundUp(M, M)].

    Error bound
    -----------
    Encloses {x^2 : x in I} for finite endpoints (each product rounded to nearest then nudged
    one ulp: |fl(x) - x| <= u|x| < ulp(x)); an overflowing M*M gives +inf. Source: pbrt-v4
    ``Sqr``, 4e section 6.8.1 (Interval arithmetic).
    """
    i = _interval(i, "i")
    a_lo, a_hi = np.abs(i.low), np.abs(i.high)
    swap = a_lo > a_hi
    m = np.where(swap, a_hi, a_lo)
    big = np.where(swap, a_lo, a_hi)
    with np.errstate(all="ignore"):
        hi = next_up(big * big)
        lo = np.where((i.low <= 0) & (0 <= i.high), i.prec.type(0), next_down(m * m))
    return Interval._ordered(lo, hi, i.prec)


def sqrt(i: Interval) -> Interval:
    """pbrt-v4 ``Sqrt(Interval)`` = [SqrtRoundDown(low), SqrtRoundUp(high)].

    SqrtRoundDown(x) = max(0, dn(sqrt(x))): the clamp turns the NaN of a negative low into 0
    (std::max(0, NaN) is 0). A negative high still gives a NaN high.

    Error bound
    -----------
    Encloses {sqrt(x) : x in I, x >= 0} for finite endpoints (sqrt is correctly rounded, then
    nudged one ulp). Source: pbrt-v4 ``Sqrt``, ``SqrtRoundDown``, 4e section 6.8.1.
    """
    i = _interval(i, "i")
    zero = i.prec.type(0)
    with np.errstate(all="ignore"):
        d = next_down(np.sqrt(i.low))
        lo = np.where(zero < d, d, zero)  # std::max(0, d): (0 < d) ? d : 0
        hi = next_up(np.sqrt(i.high))
    return Interval._ordered(lo, hi, i.prec)


def mul_pow2(s: object, i: Interval) -> Interval:
    """pbrt-v4 ``MulPow2(s, i)``: exact scaling by a power of two, no nudge.

    Raises InvalidArgument unless every |s| is a power of two (pbrt asserts it).

    Error bound
    -----------
    Exact (scaling by 2^k is error-free) unless the product overflows or underflows into the
    subnormal range, where it is rounded to nearest with no outward nudge: then it is NOT an
    enclosure (e.g. 2^-1 * [denorm_min, denorm_min] rounds to [0, 0] under ties-to-even; pbrt
    makes the same assumption). Source: pbrt-v4 ``MulPow2``, 4e section 6.8.1.
    """
    i = _interval(i, "i")
    s = _pow2_check(s, "s", i.prec)
    with np.errstate(all="ignore"):
        a, b = i.low * s, i.high * s
    return Interval._ordered(std_min(a, b), std_max(a, b), i.prec)


def fma(a: Interval, b: Interval, c: Interval) -> Interval:
    """pbrt-v4 ``FMA(Interval a, b, c)``.

    low = min over the four (a, b) endpoint pairs of FMARoundDown(a_i, b_j, c.low), high =
    max of FMARoundUp(a_i, b_j, c.high), with a correctly rounded fma (:func:`robustray.eft.fma`).

    Error bound
    -----------
    Encloses {x*y + z : x in a, y in b, z in c} for finite endpoints without overflow: x*y + z
    is bilinear in (x, y) and increasing in z, so its extremes are at endpoint pairs, and each
    fma is rounded once then nudged one ulp. Source: pbrt-v4 ``FMA(Interval, ...)``, 4e
    section 6.8.1.
    """
    prec = _same_prec(a=a, b=b, c=c)
    pairs = [(a.low, b.low), (a.high, b.low), (a.low, b.high), (a.high, b.high)]
    shape = np.broadcast_shapes(a.shape, b.shape, c.shape)
    with np.errstate(all="ignore"):
        lows, highs = [], []
        for x, y in pairs:
            x, y, cl, ch = np.broadcast_arrays(x, y, c.low, c.high)
            lows.append(next_down(_eft.fma(x, y, cl, prec)))
            highs.append(next_up(_eft.fma(x, y, ch, prec)))
        lo = std_min_list(lows).reshape(shape)
        hi = std_max_list(highs).reshape(shape)
    return Interval._ordered(lo, hi, prec)


def sum_squares(*intervals: Interval) -> Interval:
    """pbrt-v4 ``SumSquares(i, ...)``: Sqr(i) for one argument; otherwise
    FMA(i, i, SumSquares(rest)) with its low clamped to max(0, low).

    Error bound
    -----------
    Encloses {sum x_k^2 : x_k in I_k} for finite endpoints without overflow (interval FMA
    encloses x*y + z for independent x, y in I, so in particular x*x + z; the clamp only
    removes negative values a sum of squares cannot take). Source: pbrt-v4 ``SumSquares``.
    """
    if not intervals:
        raise InvalidArgument("sum_squares needs at least one Interval")
    _same_prec(**{f"i{k}": iv for k, iv in enumerate(intervals)})
    acc = sqr(intervals[-1])
    for iv in reversed(intervals[:-1]):
        ss = fma(iv, iv, acc)
        zero = iv.prec.type(0)
        acc = Interval._ordered(std_max(zero, ss.low), ss.high, iv.prec)
    return acc


def _products_and_indices(a: Interval, b: Interval):
    # pbrt-v4 Interval DifferenceOfProducts: the four plain round-to-nearest products in the
    # order (lo*lo, hi*lo, lo*hi, hi*hi); the index of the min / max is the first equal one.
    p = [a.low * b.low, a.high * b.low, a.low * b.high, a.high * b.high]
    p_lo, p_hi = std_min_list(p), std_max_list(p)

    def index_of(m):
        return np.where(m == p[0], 0, np.where(m == p[1], 1, np.where(m == p[2], 2, 3)))

    return index_of(p_lo), index_of(p_hi)


def _endpoint(i: Interval, bit: np.ndarray) -> np.ndarray:
    return np.where(bit == 0, i.low, i.high)


def _dop_at(a, b, c, d, i_ab, i_cd, shape, prec: Precision) -> np.ndarray:
    """Scalar DifferenceOfProducts ``x*y - z*w`` of the endpoints that product indices
    ``i_ab`` (of a, b) and ``i_cd`` (of c, d) name, in pbrt's order (bit 0: the first
    factor's endpoint, bit 1: the second's)."""
    x = _endpoint(a, i_ab & 1)
    y = _endpoint(b, i_ab >> 1)
    z = _endpoint(c, i_cd & 1)
    w = _endpoint(d, i_cd >> 1)
    x, y, z, w = (np.broadcast_to(t, shape) for t in (x, y, z, w))
    return _eft.difference_of_products(x, y, z, w, prec)


def difference_of_products(a: Interval, b: Interval, c: Interval, d: Interval) -> Interval:
    """pbrt-v4 ``DifferenceOfProducts(Interval a, b, c, d)`` ~ {x*y - z*w}, faithful.

    1. The four plain (round-to-nearest) products of a's and b's endpoints, in the order
       (lo*lo, hi*lo, lo*hi, hi*hi); the indices of their min and max (ties: first index).
       The same for c and d.
    2. low = scalar DifferenceOfProducts (:func:`robustray.eft.difference_of_products`) of the
       a/b pair behind the min and the c/d pair behind the max; high = the a/b pair behind the
       max and the c/d pair behind the min.
    3. [dn(dn(low)), up(up(high))].

    Error bound
    -----------
    pbrt claims an enclosure of {x*y - z*w : x in a, y in b, z in c, w in d}, from the scalar
    bound |DoP - (xy - zw)| <= 2u|xy - zw| (about 1.5 ulp, hence the 2-ulp nudge) for finite
    inputs without overflow or underflow. **It is not an enclosure in general**: choosing the
    endpoint pair by *rounded* products can pick a pair whose exact product is not the extreme
    one when two products round to the same float or to the wrong order, and the difference
    is then lost under cancellation (counterexample and measurement in docs/findings.md,
    "Numeric core"). :func:`difference_of_products_conservative` is the corrected variant.
    Source: pbrt-v4 ``DifferenceOfProducts(Interval...)``, ``util/math.h``.
    """
    prec = _same_prec(a=a, b=b, c=c, d=d)
    shape = np.broadcast_shapes(a.shape, b.shape, c.shape, d.shape)
    with np.errstate(all="ignore"):
        ab_lo, ab_hi = _products_and_indices(a, b)
        cd_lo, cd_hi = _products_and_indices(c, d)

        low = _dop_at(a, b, c, d, ab_lo, cd_hi, shape, prec)
        high = _dop_at(a, b, c, d, ab_hi, cd_lo, shape, prec)
        return Interval._ordered(next_down(next_down(low)), next_up(next_up(high)), prec)


def sum_of_products(a: Interval, b: Interval, c: Interval, d: Interval) -> Interval:
    """pbrt-v4 ``SumOfProducts(Interval a, b, c, d)`` = DifferenceOfProducts(a, b, -c, d).

    Error bound
    -----------
    As :func:`difference_of_products` (same algorithm; not an enclosure in general). Source:
    pbrt-v4 ``SumOfProducts(Interval...)``.
    """
    return difference_of_products(a, b, -_interval(c, "c"), d)


def _exact_extreme_indices(a: Interval, b: Interval, prec: Precision):
    """Indices (pbrt's order) of the exact min and max of the four endpoint products.

    Each product is held as TwoProd (p, e), p + e exact; since p = RN(xy) is monotonic in xy,
    comparing (p, e) lexicographically orders the exact products. Also returns a mask of
    elements with a NaN product (0 * inf).
    """
    pairs = [(a.low, b.low), (a.high, b.low), (a.low, b.high), (a.high, b.high)]
    shape = np.broadcast_shapes(a.shape, b.shape)
    ps, es = [], []
    for x, y in pairs:
        x, y = np.broadcast_arrays(x, y)
        p = x * y
        ps.append(p.reshape(shape))
        es.append(_eft.fma(x, y, -p, prec).reshape(shape))
    nan = np.zeros(shape, dtype=bool)
    for p in ps:
        nan = nan | np.isnan(p)
    lo_i = np.zeros(shape, dtype=np.int64)
    hi_i = np.zeros(shape, dtype=np.int64)
    lo_p, lo_e, hi_p, hi_e = ps[0], es[0], ps[0], es[0]
    for k in range(1, 4):
        p, e = ps[k], es[k]
        below = (p < lo_p) | ((p == lo_p) & (e < lo_e))
        above = (p > hi_p) | ((p == hi_p) & (e > hi_e))
        lo_i, lo_p, lo_e = (
            np.where(below, k, lo_i),
            np.where(below, p, lo_p),
            np.where(below, e, lo_e),
        )
        hi_i, hi_p, hi_e = (
            np.where(above, k, hi_i),
            np.where(above, p, hi_p),
            np.where(above, e, hi_e),
        )
    return lo_i, hi_i, nan


def difference_of_products_conservative(a: Interval, b: Interval, c: Interval, d: Interval):
    """Corrected interval DifferenceOfProducts: an enclosure of {x*y - z*w}.

    pbrt's algorithm with two changes: the endpoint pairs behind the minimum and maximum
    products are chosen by the *exact* products (TwoProd pairs compared lexicographically)
    instead of the rounded ones, which is the defect of pbrt's version; and after the 2-ulp
    nudge the endpoints move 4 more subnormal quanta outward, which covers the absolute error
    of Kahan's algorithm when a product's error term underflows (a no-op for normal values).
    A NaN product (0 * inf) gives [-inf, inf].

    Error bound
    -----------
    Encloses {x*y - z*w : x in a, y in b, z in c, w in d} for finite endpoints without
    overflow. The extremes of the bilinear x*y - z*w are min(xy) - max(zw) and
    max(xy) - min(zw) at endpoint pairs, which the exact selection finds; the scalar Kahan
    result r' satisfies |r' - r| <= 2u|r| (Jeannerod, Louvet, Muller, Math. Comp. 82, 2013),
    so r >= r'/(1 + 2u) > dn(dn(r')) (one ulp of r' is >= 2u|r'| / 2 in r''s binade and at
    least half that just below a power of two); underflow adds at most about two subnormal
    quanta. Costs 8 extra fma per call. Source: this project (docs/findings.md, "Numeric
    core"), correcting pbrt-v4 ``DifferenceOfProducts(Interval...)``.
    """
    prec = _same_prec(a=a, b=b, c=c, d=d)
    shape = np.broadcast_shapes(a.shape, b.shape, c.shape, d.shape)
    inf = prec.type(np.inf)
    guard = prec.type(4) * prec.type(np.finfo(prec.dtype).smallest_subnormal)
    with np.errstate(all="ignore"):
        ab_lo, ab_hi, nan_ab = _exact_extreme_indices(a, b, prec)
        cd_lo, cd_hi, nan_cd = _exact_extreme_indices(c, d, prec)

        low = next_down(next_down(_dop_at(a, b, c, d, ab_lo, cd_hi, shape, prec))) - guard
        high = next_up(next_up(_dop_at(a, b, c, d, ab_hi, cd_lo, shape, prec))) + guard
        nan = np.broadcast_to(nan_ab, shape) | np.broadcast_to(nan_cd, shape)
        nan = nan | np.isnan(low) | np.isnan(high)
        low = np.where(nan, -inf, low)
        high = np.where(nan, inf, high)
    return Interval._ordered(low, high, prec)


def sum_of_products_conservative(a: Interval, b: Interval, c: Interval, d: Interval):
    """Corrected SumOfProducts: :func:`difference_of_products_conservative` (a, b, -c, d).

    Error bound
    -----------
    As :func:`difference_of_products_conservative`.
    """
    return difference_of_products_conservative(a, b, -_interval(c, "c"), d)


def quadratic(a: Interval, b: Interval, c: Interval):
    """pbrt-v4 ``Quadratic(Interval a, b, c, *t0, *t1)``, vectorised.

    discrim = DifferenceOfProducts(b, b, MulPow2(4, a), c); ok = not (discrim.low < 0);
    r = Sqrt(discrim); q = MulPow2(-0.5, b - r) where Float(b) (the midpoint) < 0, else
    MulPow2(-0.5, b + r); t0 = q / a, t1 = c / q, swapped where t0.low > t1.low.

    Returns
    -------
    ok : bool array (or numpy bool)
    t0, t1 : Interval; meaningful only where ok.

    Error bound
    -----------
    Where ok, t0 and t1 are meant to enclose the two roots of every a x^2 + b x + c with
    coefficients in the intervals; that relies on the interval DifferenceOfProducts being an
    enclosure (see :func:`difference_of_products` for where it is not). Unused by pbrt-v4 at
    HEAD. Source: pbrt-v4 ``Quadratic(Interval...)``, ``util/math.h``.
    """
    prec = _same_prec(a=a, b=b, c=c)
    four = prec.type(4)
    half = prec.type(-0.5)
    discrim = difference_of_products(b, b, mul_pow2(four, a), c)
    ok = ~(discrim.low < 0)
    r = sqrt(discrim)
    neg = b.midpoint() < 0
    qm, qp = mul_pow2(half, b - r), mul_pow2(half, b + r)
    q = Interval._raw(np.where(neg, qm.low, qp.low), np.where(neg, qm.high, qp.high), prec)
    t0 = q / a
    t1 = c / q
    swap = t0.low > t1.low
    n0 = Interval._raw(np.where(swap, t1.low, t0.low), np.where(swap, t1.high, t0.high), prec)
    n1 = Interval._raw(np.where(swap, t0.low, t1.low), np.where(swap, t0.high, t1.high), prec)
    return ok[()] if isinstance(ok, np.ndarray) else ok, n0, n1


# ----------------------------------------------------------------------------------------
# Floor, Ceil, Min, Max (Float results) and the transcendental operations: pbrt-v4
# ``src/pbrt/util/math.h`` (the Interval overloads of these functions).


def floor(i: Interval):
    """pbrt-v4 ``Floor(Interval)`` = floor(low), a Float of the working dtype.

    Error bound
    -----------
    Exact (floor of a float is a float): a lower bound of floor(x) (and of x) for every x in
    I. Source: pbrt-v4 ``Floor(Interval)``, ``util/math.h``.
    """
    i = _interval(i, "i")
    return np.floor(i.low)[()]


def ceil(i: Interval):
    """pbrt-v4 ``Ceil(Interval)`` = ceil(high), a Float of the working dtype.

    Error bound
    -----------
    Exact: an upper bound of ceil(x) (and of x) for every x in I. Source: pbrt-v4
    ``Ceil(Interval)``, ``util/math.h``.
    """
    i = _interval(i, "i")
    return np.ceil(i.high)[()]


def minimum(a: Interval, b: Interval):
    """pbrt-v4 ``Min(Interval a, Interval b)`` = std::min(a.low, b.low), a Float.

    ``std::min(x, y)`` is ``y < x ? y : x``: a NaN in b.low is ignored, one in a.low kept.

    Error bound
    -----------
    Exact: a lower bound of min(x, y) for every x in a, y in b. Source: pbrt-v4
    ``Min(Interval, Interval)``, ``util/math.h``.
    """
    _same_prec(a=a, b=b)
    return std_min(a.low, b.low)[()]


def maximum(a: Interval, b: Interval):
    """pbrt-v4 ``Max(Interval a, Interval b)`` = std::max(a.high, b.high), a Float.

    Error bound
    -----------
    Exact: an upper bound of max(x, y) for every x in a, y in b. Source: pbrt-v4
    ``Max(Interval, Interval)``, ``util/math.h``.
    """
    _same_prec(a=a, b=b)
    return std_max(a.high, b.high)[()]


#: The error bound, in ulps, assumed of numpy's sin, cos and arccos by the ``*_conservative``
#: variants. numpy's vectorised float64 sin/cos are documented "within ... <4ULP" (numpy PR
#: #23399, which also reports cos(np.pi) = -0.9999999999999998, 2 ulps from -1); its float32
#: SIMD sin/cos and SVML arccos are within that too. pbrt's one-ulp nudge assumes a correctly
#: rounded libm, which numpy (and C's sinf/cosf) is not: docs/findings.md, "Interval
#: transcendentals".
LIBM_ERROR_ULPS = 4


def _nudge_down(x: np.ndarray, steps: int) -> np.ndarray:
    for _ in range(steps):
        x = next_down(x)
    return x


def _nudge_up(x: np.ndarray, steps: int) -> np.ndarray:
    for _ in range(steps):
        x = next_up(x)
    return x


def _libm_steps(conservative: bool) -> int:
    # An error of k ulps of the exact value can be 2k ulps of the computed one when the two
    # lie on either side of a power of two (the spacing halves below it), so the corrected
    # variants step 2k floats outward; pbrt steps one.
    return 2 * LIBM_ERROR_ULPS if conservative else 1


def _check_trig_domain(i: Interval, fn: str) -> None:
    """pbrt's ``CHECK_GE(low, -1e-16)`` and ``CHECK_LE(high, 2.0001 * Pi)``.

    Both are comparisons in double in either build (the literals are doubles; Pi is the
    Float constant), so the endpoints are widened exactly to float64 for the comparison only;
    no result is computed in float64. A NaN endpoint fails, as it fails the CHECK.
    """
    limit = np.float64(2.0001) * np.float64(i.prec.type(np.pi))
    lo = np.asarray(i.low).astype(np.float64)
    hi = np.asarray(i.high).astype(np.float64)
    for name, arr, ok, want in (
        ("i.low", lo, lo >= np.float64(-1e-16), ">= -1e-16"),
        ("i.high", hi, hi <= limit, f"<= 2.0001*pi = {float(limit)!r}"),
    ):
        if not np.all(ok):
            k = int(np.flatnonzero(~np.ravel(ok))[0])
            where = f" (element {k} of shape {arr.shape})" if arr.ndim else ""
            raise InvalidArgument(
                f"{fn}: {name}={float(np.ravel(arr)[k])!r}{where} must be {want} "
                f"(pbrt-v4 CHECKs it: {fn}(Interval) is defined on [-1e-16, 2.0001*pi])"
            )


def _sin_cos(i: Interval, fn: str, conservative: bool) -> Interval:
    i = _interval(i, "i")
    _check_trig_domain(i, fn)
    prec = i.prec
    t = prec.type
    zero, one = t(0), t(1)
    steps = _libm_steps(conservative)
    with np.errstate(all="ignore"):
        if conservative and fn == "sin":
            # sin increases through [-1e-16, 0]: evaluate the true low end instead of pbrt's
            # clamp to 0, which loses sin(low) < 0 for a negative low.
            lo_arg = i.low
        else:
            lo_arg = np.where(zero < i.low, i.low, zero)  # std::max<Float>(0, low)
        f = np.sin if fn == "sin" else np.cos
        a, b = f(lo_arg), f(i.high)
        swap = a > b  # pbrt: if (low > high) swap(low, high)
        a, b = np.where(swap, b, a), np.where(swap, a, b)
        a = std_max(-one, _nudge_down(a, steps))  # std::max<Float>(-1, NextFloatDown(low))
        b = std_min(one, _nudge_up(b, steps))  # std::min<Float>(1, NextFloatUp(high))
        if conservative:
            # Critical points k*pi/2 tested against Interval::Pi scaled outward, so that a
            # point is taken whenever I may contain it; cos also peaks at 2*pi (<= 2.0001*pi),
            # which pbrt does not test.
            pi = Interval.pi(prec)

            def possibly_in(k):
                c_lo = next_down(t(k) * pi.low)
                c_hi = next_up(t(k) * pi.high)
                return (i.low <= c_hi) & (i.high >= c_lo)

            if fn == "sin":
                b = np.where(possibly_in(0.5), one, b)
                a = np.where(possibly_in(1.5), -one, a)
            else:
                a = np.where(possibly_in(1), -one, a)
                b = np.where(possibly_in(2), one, b)
        else:
            pi_float = t(np.pi)  # pbrt's Float constant Pi
            if fn == "sin":
                b = np.where(in_range(pi_float / t(2), i), one, b)  # InRange(Pi / 2, i)
                a = np.where(in_range(t(1.5) * pi_float, i), -one, a)  # InRange((3.f/2.f) * Pi, i)
            else:
                a = np.where(in_range(pi_float, i), -one, a)  # InRange(Pi, i)
    return Interval._ordered(a, b, prec)


def sin(i: Interval) -> Interval:
    """pbrt-v4 ``Sin(Interval)``, faithful.

    Requires low >= -1e-16 and high <= 2.0001*pi (pbrt CHECKs; InvalidArgument here). low' =
    sin(max(0, low)), high' = sin(high), swapped if low' > high'; then [max(-1, dn(low')),
    min(1, up(high'))]; high = 1 if Pi/2 is in I, low = -1 if (3/2)*Pi is in I (Pi the
    working-dtype constant, inclusive InRange); the result re-ordered by Interval(low, high).

    Error bound
    -----------
    pbrt claims an enclosure of {sin x : x in I}: sin is monotonic between pi/2 and 3pi/2 in
    the allowed domain, so its extremes are at the endpoints or those points, and each
    endpoint value is nudged one ulp, which assumes a correctly rounded (error < 1 ulp) sin.
    **Not an enclosure** where numpy's sin errs by more than that, and where low < 0 (the
    clamp to 0 drops sin(low) < 0): docs/findings.md, "Interval transcendentals";
    :func:`sin_conservative` is the corrected variant. Source: pbrt-v4 ``Sin(Interval)``,
    ``util/math.h``.
    """
    return _sin_cos(i, "sin", conservative=False)


def cos(i: Interval) -> Interval:
    """pbrt-v4 ``Cos(Interval)``, faithful.

    Same preconditions as :func:`sin`. low' = cos(max(0, low)), high' = cos(high), swapped if
    low' > high', [max(-1, dn(low')), min(1, up(high'))], low = -1 if Pi is in I.

    Error bound
    -----------
    pbrt claims an enclosure of {cos x : x in I} for a correctly rounded cos. **Not an
    enclosure** where numpy's cos errs by more than one ulp, nor, in float64, when I contains
    2*pi in its interior (cos peaks there at 1 and pbrt tests only pi; in float32 the
    2.0001*pi limit keeps cos(high) within one ulp of 1, so the nudge reaches 1):
    docs/findings.md, "Interval transcendentals"; :func:`cos_conservative` is the corrected
    variant. Source: pbrt-v4 ``Cos(Interval)``, ``util/math.h``.
    """
    return _sin_cos(i, "cos", conservative=False)


def sin_conservative(i: Interval) -> Interval:
    """Corrected ``Sin(Interval)``: an enclosure of {sin x : x in I} with numpy's sin.

    pbrt's algorithm with three changes: the endpoint values are nudged 2 *
    :data:`LIBM_ERROR_ULPS` floats outward (numpy's documented sin error, across a binade
    boundary); a negative low (allowed down to -1e-16) is evaluated, not clamped to 0; the
    critical points pi/2 and 3pi/2 are taken whenever I may contain them, tested against
    :meth:`Interval.pi` scaled with outward rounding.

    Error bound
    -----------
    Encloses {sin x : x in I} for low >= -1e-16, high <= 2.0001*pi, provided numpy's sin is
    within LIBM_ERROR_ULPS ulps (the harness checks it over endpoint-biased inputs, certified
    with mpmath). Source: this project (docs/findings.md, "Interval transcendentals"),
    correcting pbrt-v4 ``Sin(Interval)``.
    """
    return _sin_cos(i, "sin", conservative=True)


def cos_conservative(i: Interval) -> Interval:
    """Corrected ``Cos(Interval)``: an enclosure of {cos x : x in I} with numpy's cos.

    pbrt's algorithm with the 2 * :data:`LIBM_ERROR_ULPS` nudge, the minimum -1 taken when I
    may contain pi, and the maximum 1 taken when I may contain 2*pi (pbrt omits it).

    Error bound
    -----------
    As :func:`sin_conservative`, for cos. Source: this project, correcting pbrt-v4
    ``Cos(Interval)``.
    """
    return _sin_cos(i, "cos", conservative=True)


def _acos(i: Interval, conservative: bool) -> Interval:
    i = _interval(i, "i")
    t = i.prec.type
    one, zero = t(1), t(0)
    steps = _libm_steps(conservative)
    with np.errstate(all="ignore"):
        lo = np.arccos(std_min(one, i.high))  # std::acos(std::min<Float>(1, high))
        hi = np.arccos(std_max(-one, i.low))  # std::acos(std::max<Float>(-1, low))
        d = _nudge_down(lo, steps)
        lo = np.where(zero < d, d, zero)  # std::max<Float>(0, NextFloatDown(low))
        hi = _nudge_up(hi, steps)
    return Interval._ordered(lo, hi, i.prec)


def acos(i: Interval) -> Interval:
    """pbrt-v4 ``ACos(Interval)`` = [max(0, dn(acos(min(1, high)))), up(acos(max(-1, low)))].

    No precondition (pbrt has none): an I entirely above 1 gives low = acos(1) = 0 and a NaN
    high, which Interval(low, high) turns into [0, 0] (std::max(0, NaN) is 0).

    Error bound
    -----------
    pbrt claims an enclosure of {acos x : x in I, -1 <= x <= 1} (acos decreases, so its
    extremes are at the clamped endpoints), assuming acos is correctly rounded before the
    one-ulp nudge. Where numpy's arccos errs by more, it is not an enclosure:
    :func:`acos_conservative`. Source: pbrt-v4 ``ACos(Interval)``, ``util/math.h``.
    """
    return _acos(i, conservative=False)


def acos_conservative(i: Interval) -> Interval:
    """Corrected ``ACos(Interval)``: pbrt's algorithm with a 2 * :data:`LIBM_ERROR_ULPS`
    outward nudge.

    Error bound
    -----------
    Encloses {acos x : x in I, -1 <= x <= 1} provided numpy's arccos is within
    LIBM_ERROR_ULPS ulps. Source: this project, correcting pbrt-v4 ``ACos(Interval)``.
    """
    return _acos(i, conservative=True)
