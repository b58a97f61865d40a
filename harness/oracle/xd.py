"""Double-doubles with their own binary exponent: the whole float64 range, no safe range.

:class:`XD` is a :class:`~harness.oracle.filters.DD` mantissa scaled by a per-row power of
two, so that the filtered tier's double-double arithmetic also serves inputs outside
:func:`~harness.oracle.filters.safe_degree` (subnormals, values near overflow), and
:func:`xd_quotient` rounds the quotient of two such values correctly, the subnormal range
included. The error bounds are those of :class:`~harness.oracle.filters.DD` plus the
underflow terms derived in the class's docstring.
"""

from __future__ import annotations

import numpy as np

from .filters import DD, midpoint_step, round_quotient

__all__ = ["XD", "xd_quotient"]

#: Added to an error bound wherever a low part, a partial product or the bound itself may
#: have underflowed (each such loss is below 2^-1074, in the units of the mantissa).
_XD_FLOOR = 2.0**-1000
#: Alignment shifts below this replace the smaller operand by a bound on its magnitude.
_XD_FAR = -900


def _pow2(k: np.ndarray) -> np.ndarray:
    """``2^k`` (float64) for integer ``k`` in [-1022, 1023], from its bits (exact; a
    product by it is several times cheaper than numpy's ``ldexp``)."""
    return ((k.astype(np.int64) + 1023) << 52).view(np.float64)


def _scaled(x: np.ndarray | None, f: np.ndarray) -> tuple[np.ndarray | None, np.ndarray | None]:
    """``(x f, possibly lost)`` for a power of two ``f``: the product is exact unless it
    is subnormal, so a nonzero product below 2^-1022 flags a possible loss (None: none)."""
    if x is None:
        return None, None
    y = x * f
    lost = (np.abs(y) < 2.0**-1022) & (x != 0)
    return y, (lost if lost.any() else None)


def _with_floor(err: np.ndarray | None, *lost: np.ndarray | None) -> np.ndarray | None:
    """``err`` plus 2^-1000 in every row flagged by any of ``lost``."""
    for flags in lost:
        if flags is not None:
            add = flags * _XD_FLOOR
            err = add if err is None else err + add
    return err


class XD:
    """``(m.hi + m.lo) 2^exp`` with ``|(m.hi + m.lo) 2^exp - x| <= m.err 2^exp``: a
    :class:`DD` mantissa ``m`` scaled by a per-row power of two ``exp`` (int32, as
    ``frexp`` gives it: numpy's ``ldexp`` is faster with int32 exponents; the exponents
    of the expressions used here stay far inside its range).

    The scale lifts :class:`DD`'s range assumptions
    (:func:`~harness.oracle.filters.safe_degree`): every finite float64, subnormals and
    values near overflow included, enters exactly (``frexp``), and the mantissa is
    renormalised after each operation so that ``|m.hi|`` lies in ``[1/2, 1)`` (or is 0),
    where the DD operations neither overflow nor lose a leading part to underflow. Operands
    are XD or float64 arrays (exact).

    Error bound
    -----------
    The mantissa operations carry :class:`DD`'s bounds. Beyond them:

    - scaling a mantissa by ``2^k`` (renormalising, aligning two operands) is exact unless
      a part underflows; a part that may have lost bits (scaled into the subnormals)
      adds ``2^-1000`` to the bound, far above any such loss (below ``2^-1074``);
    - a product with a low part or an error bound may round a partial product or an error
      term into the subnormals (``DD``'s own bound assumes it does not): it adds
      ``2^-1000`` as well, above the few such losses (each below ``2^-1074``);
    - aligning for a sum, an operand ``2^s`` below the other with ``s < -900`` is replaced
      by 0 and its magnitude ``(|hi| + |lo| + err) 2^s`` (rounded up by ``1 + 2^-50``, plus
      ``2^-1000`` for its own underflow) goes into the bound.

    With ``|m.hi| >= 1/2`` after renormalisation, ``2^-1000`` is negligible beside any
    decided sign, and :meth:`sign` decides where ``|hi| > 2 (err + |lo|)`` (the factor 2
    absorbs the roundings of the bound's own computation, as in :meth:`DD.sign`) or the
    value is exact: ``err`` None, or 0 in a row (every step of that row was error-free;
    the terms added above are never 0). An exact zero (``hi = 0``, exact) keeps no scale.
    """

    __slots__ = ("exp", "m")

    def __init__(self, m: DD, exp: np.ndarray) -> None:
        self.m = m
        self.exp = exp

    @staticmethod
    def of(x: XD | np.ndarray | float) -> XD:
        """``x`` (finite float64 values) as an exact XD."""
        if isinstance(x, XD):
            return x
        mant, e = np.frexp(np.asarray(x, dtype=np.float64))
        return XD(DD(mant), e)

    def _exact_zero(self) -> np.ndarray:
        m = self.m
        z = m.hi == 0
        if m.lo is not None:
            z &= m.lo == 0
        if m.err is not None:
            z &= m.err == 0
        return z

    @staticmethod
    def _normalised(m: DD, exp: np.ndarray) -> XD:
        hi, k = np.frexp(m.hi)  # hi = 0 gives k = 0: the scale of an inexact zero is kept
        # (the mantissa is hi 2^-k, exact: hi is never lost to underflow)
        if m.lo is None and m.err is None:
            return XD(DD(hi), exp + k)
        if not k.size or np.abs(k).max() <= 1022:
            f = _pow2(-k)
            lo, lost_lo = _scaled(m.lo, f)
            err, lost_err = _scaled(m.err, f)
        else:  # a cancellation of more than 2^-1022: rare enough for ldexp
            lo = lost_lo = err = lost_err = None
            if m.lo is not None:
                lo = np.ldexp(m.lo, -k)
                lost_lo = (np.abs(lo) < 2.0**-1022) & (m.lo != 0)
            if m.err is not None:
                err = np.ldexp(m.err, -k)
                lost_err = (np.abs(err) < 2.0**-1022) & (m.err != 0)
        return XD(DD(hi, lo, _with_floor(err, lost_lo, lost_err)), exp + k)

    def __neg__(self) -> XD:
        return XD(-self.m, self.exp)

    def _aligned(self, shift: np.ndarray) -> DD:
        """The mantissa scaled by ``2^shift`` (shift <= 0), with the bounds above."""
        m = self.m
        if not shift.any():
            return m
        far = (shift < _XD_FAR) & ~self._exact_zero()
        f = _pow2(np.maximum(shift, _XD_FAR))
        hi = m.hi * f  # exact: |hi| >= 1/2 and f >= 2^-900
        lo, lost_lo = _scaled(m.lo, f)
        err, lost_err = _scaled(m.err, f)
        err = _with_floor(err, lost_lo, lost_err)
        if far.any():
            mag = np.abs(m.hi)
            if m.lo is not None:
                mag = mag + np.abs(m.lo)
            if m.err is not None:
                mag = mag + m.err
            bound = np.ldexp(mag * (1 + 2.0**-50), shift) + _XD_FLOOR
            hi = np.where(far, 0.0, hi)
            lo = None if lo is None else np.where(far, 0.0, lo)
            err = np.where(far, bound, 0.0 if err is None else err)
        return DD(hi, lo, err)

    def __add__(self, other: XD | np.ndarray) -> XD:
        y = XD.of(other)
        zx, zy = self._exact_zero(), y._exact_zero()
        e = np.where(zx, y.exp, np.where(zy, self.exp, np.maximum(self.exp, y.exp)))
        m = self._aligned(np.minimum(self.exp - e, 0)) + y._aligned(np.minimum(y.exp - e, 0))
        return XD._normalised(m, e)

    __radd__ = __add__

    def __sub__(self, other: XD | np.ndarray) -> XD:
        return self + (-XD.of(other))

    def __rsub__(self, other: XD | np.ndarray | float) -> XD:
        return XD.of(other) + (-self)

    def __mul__(self, other: XD | np.ndarray) -> XD:
        y = XD.of(other)
        m = self.m * y.m
        rounded = any(p is not None for p in (self.m.lo, self.m.err, y.m.lo, y.m.err))
        if rounded and m.err is not None:
            m = DD(m.hi, m.lo, m.err + _XD_FLOOR)
        return XD._normalised(m, self.exp + y.exp)

    __rmul__ = __mul__

    @staticmethod
    def where(mask: np.ndarray, a: XD, b: XD) -> XD:
        """Rows of ``a`` where ``mask``, of ``b`` elsewhere (an absent low part or bound
        reads as 0, which means the same)."""

        def part(p, q):
            if p is None and q is None:
                return None
            return np.where(mask, 0.0 if p is None else p, 0.0 if q is None else q)

        m = DD(np.where(mask, a.m.hi, b.m.hi), part(a.m.lo, b.m.lo), part(a.m.err, b.m.err))
        return XD(m, np.where(mask, a.exp, b.exp))

    def abs_by(self, s: np.ndarray) -> XD:
        """``x s`` for its signs ``s`` in {-1, 0, 1}: ``|x|`` where the signs are exact."""
        return XD(self.m.times_sign(s), self.exp)

    def ldexp(self, k: int) -> XD:
        """``x 2^k`` (exact: only the exponent changes)."""
        return XD(self.m, self.exp + k)

    def take(self, idx) -> XD:
        """The rows ``idx`` (an index or mask)."""
        return XD(self.m.take(idx), self.exp[idx])

    def sign(self) -> tuple[np.ndarray, np.ndarray]:
        """``(sign, decided)``: int8 signs, exact where ``decided`` (see the class)."""
        m = self.m
        s = np.sign(m.hi).astype(np.int8)
        if m.err is None:
            return s, np.ones(np.shape(m.hi), dtype=bool)
        slack = m.err if m.lo is None else m.err + np.abs(m.lo)
        with np.errstate(invalid="ignore", over="ignore"):
            dec = (np.abs(m.hi) > 2.0 * slack) | (m.err == 0)
        return s, dec


def xd_quotient(num: XD, den: XD) -> tuple[np.ndarray, np.ndarray]:
    """``(q, decided)``: the float64 nearest to ``num / den`` (ties to even) where decided.

    :func:`round_quotient` of the mantissas, scaled by ``2^(num.exp - den.exp)``: exact, and
    so still the nearest float64, where the result is a normal float64; a quotient below
    half the least subnormal is a signed zero, other subnormal quotients are decided by
    their own midpoints (:func:`_subnormal_quotient`), overflowing ones are undecided. An
    exact zero numerator gives 0, over any denominator (0 / 0 included, as the metrics
    read it).
    """
    zero = num._exact_zero()
    q, dec = round_quotient(num.m, den.m, np.where(zero, 1.0, 0.0))
    with np.errstate(all="ignore"):
        shift = num.exp - den.exp
        q = np.ldexp(q, np.clip(shift, -2200, 2200))
        mag = np.abs(q)
        dec &= (mag >= 2.0**-1022) & (mag < np.inf)  # an exact zero is decided below
    # Where both signs are certain, |hi| > 2 (|lo| + err) with |hi| in [1/2, 1) bounds the
    # numerator's mantissa below 3/2 and the denominator's above 1/4: the quotient is below
    # 6 * 2^shift, so with shift <= -1080 below 2^-1075, and rounds to a zero of its sign.
    s_n, d_n = num.sign()
    s_d, d_d = den.sign()
    signs = d_n & d_d & (s_n != 0) & (s_d != 0)
    vanish = (shift <= -1080) & signs
    q = np.where(vanish, np.where(s_n * s_d < 0, -0.0, 0.0), q)
    sub = np.flatnonzero(signs & ~dec & ~vanish & ~zero & (mag < 2.0**-1022))
    if sub.size:
        q_sub, d_sub = _subnormal_quotient(num.take(sub), den.take(sub), s_n[sub] * s_d[sub])
        q[sub] = np.where(d_sub, q_sub, q[sub])
        dec[sub] = d_sub
    q = np.where(zero, 0.0, q)
    return q, dec | zero | vanish


_LEAST_SUBNORMAL = 2.0**-1074


def _subnormal_quotient(num: XD, den: XD, sign: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(q, decided)`` for quotients expected in the subnormals (``sign`` their certain
    sign): the candidate ``c`` (the mantissas' quotient scaled, within a few spacings) is
    the nearest float64 iff the exact quotient lies between the midpoints ``c +- 2^-1075``
    (the spacing is 2^-1074 on both sides of every float up to 2^-1022), ties to the even
    one; the midpoints are exact XD (``(2c +- 2^-1074) / 2``), so each test is the sign of
    ``num - m den`` (times sign(den)). A candidate found outside moves one spacing toward
    the quotient and is tested again, at most three times. A zero result takes the
    quotient's sign."""
    s_d, _ = den.sign()
    with np.errstate(all="ignore"):
        c = np.ldexp(num.m.hi / den.m.hi, np.clip(num.exp - den.exp, -2200, 2200))
    c = np.where(np.abs(c) <= 2.0**-1022, c, np.copysign(2.0**-1022, c))
    decided = np.zeros(c.shape, dtype=bool)
    todo = np.arange(c.size)
    for _ in range(3):
        if not todo.size:
            break
        ct = c[todo]
        n_t, d_t, sd = num.take(todo), den.take(todo), s_d[todo]
        twice = XD.of(2.0 * ct)  # exact: |c| <= 2^-1022
        step = np.full(ct.shape, _LEAST_SUBNORMAL)
        s_hi, k_hi = (n_t - d_t * (twice + step).ldexp(-1)).sign()
        s_lo, k_lo = (n_t - d_t * (twice - step).ldexp(-1)).sign()
        c[todo], final, retry = midpoint_step(
            ct, ct + step, ct - step, s_hi * sd, k_hi, s_lo * sd, k_lo
        )
        decided[todo[final]] = True
        todo = todo[retry]
    c = np.where(c == 0, np.where(sign < 0, -0.0, 0.0), c)
    return c, decided
