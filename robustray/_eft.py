"""The array kernels behind :mod:`robustray.eft`: an exact fused multiply-add and the
error-free transforms built on it, on arrays already validated and broadcast to one dtype.

pbrt-v4 (``util/math.h``; PBR 4e section B.2.9) builds ``TwoProd``, ``DifferenceOfProducts``,
``SumOfProducts`` and ``InnerProduct`` on a hardware FMA. numpy has none and Python 3.11 has
no ``math.fma``, so :func:`fma` emulates a correctly rounded (single-rounding) fused
multiply-add:

* float32: ``a*b`` is exact in float64 (48 significant bits), ``TwoSum`` in float64 gives the
  exact ``a*b + c`` as an unevaluated pair, which is rounded to float64 *to odd* and then to
  float32 to nearest. Round-to-odd at 53 >= 24 + 2 bits makes the second rounding correct
  (Boldo and Melquiond, "Emulation of FMA and correctly rounded sums: proved algorithms using
  rounding to odd", IEEE Trans. Computers 57(4), 2008, theorem 1). This float64 step is the
  emulation device, not a change of working precision: the result is the float32 fma.
* float64: Dekker's exact product (Veltkamp split), ``TwoSum``, a round-to-odd addition and a
  final round-to-nearest addition (Boldo and Melquiond 2008, algorithm 5). The algorithm needs
  the error terms to be representable, so elements outside a safe exponent range (huge
  operands, a product so small that its error term would underflow, an addend near overflow)
  are computed on operands scaled by powers of two, and the few results below 2^-1021 (where
  the quantum is fixed at 2^-1074) exactly with Python integers, rounded once: the result is
  correctly rounded everywhere, the fallbacks are only slower.

Nothing here validates: the public functions of :mod:`robustray.eft` do, and the other
kernels (``interval``, ``shapes._watertight``) call these directly on their working-dtype
operands.
"""

from __future__ import annotations

import numpy as np

from .precision import FLOAT32, FLOAT64, Precision

__all__ = [
    "difference_of_products",
    "difference_of_products32",
    "fma",
    "fma32",
    "fma64",
    "round_to_odd_sum",
    "sum_of_products",
    "two_prod_dekker",
    "two_sum",
]


# ----------------------------------------------------------------------------------------
# Building blocks in one dtype


def two_sum(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    # Knuth's branch-free TwoSum (TAOCP vol. 2, 4.2.2, theorem B): s + e == a + b exactly
    # unless s overflows.
    s = a + b
    d = s - a
    e = (a - (s - d)) + (b - d)
    return s, e


def round_to_odd_sum(s: np.ndarray, e: np.ndarray, uint: np.dtype) -> np.ndarray:
    """RO(s + e) given s = RN(s + e) and the exact error e (Boldo-Melquiond 2008, sec. 3.2).

    If the sum was inexact and s has an even last bit, the odd neighbour lies on e's side.
    """
    bits = s.view(uint)
    fix = (e != 0) & ((bits & uint.type(1)) == 0) & np.isfinite(s)
    away = (np.signbit(s) == np.signbit(e)) & (s != 0)
    step = np.where(away, uint.type(1), np.iinfo(uint).max)  # +1, or -1 by wrap-around
    out = np.where(fix, bits + step, bits)
    return out.view(s.dtype)


_SPLITTER = np.float64(134217729.0)  # 2^27 + 1, Veltkamp's splitting constant for binary64


def two_prod_dekker(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    # Dekker (1971) / Veltkamp: exact a*b = p + e for binary64 when |a|, |b| < 2^995 and the
    # exponents are high enough that e is representable (checked by the caller).
    p = a * b
    t = _SPLITTER * a
    ah = t - (t - a)
    al = a - ah
    t = _SPLITTER * b
    bh = t - (t - b)
    bl = b - bh
    e = ((ah * bh - p) + ah * bl + al * bh) + al * bl
    return p, e


def fma32(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    a64 = a.astype(np.float64)
    p = a64 * b.astype(np.float64)  # exact: 24 + 24 bits, exponents far inside binary64's
    s, e = two_sum(p, c.astype(np.float64))  # exact: the sum of float32-range values
    # cannot overflow binary64
    ro = round_to_odd_sum(s, e, FLOAT64.uint)
    return ro.astype(np.float32)


_F64_BIG = np.float64(2.0**995)  # below this the Veltkamp split cannot overflow
_F64_PROD_MIN = np.float64(2.0**-960)  # above this the product's error term is representable
_F64_PROD_MAX = np.float64(2.0**1000)
_F64_ADD_MAX = np.float64(2.0**1020)  # |th|, |c| stay far from overflow


def fma64(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    uh, ul = two_prod_dekker(a, b)
    th, tl = two_sum(c, uh)
    vs, ve = two_sum(tl, ul)
    v = round_to_odd_sum(vs, ve, FLOAT64.uint)
    z = th + v
    plain = a * b + c
    aa, ab, ap, ac = np.abs(a), np.abs(b), np.abs(uh), np.abs(c)
    finite_in = np.isfinite(a) & np.isfinite(b) & np.isfinite(c)
    # A zero product makes fma(a, b, c) = RN(0 + c) with the IEEE signed-zero rule, which
    # plain arithmetic reproduces exactly.
    zero_product = (a == 0) | (b == 0)
    safe = (
        finite_in
        & (aa < _F64_BIG)
        & (ab < _F64_BIG)
        & (ap < _F64_PROD_MAX)
        & (ac < _F64_ADD_MAX)
        & ((ap >= _F64_PROD_MIN) | zero_product)
    )
    out = np.where(zero_product, plain, z)
    # Non-finite inputs: IEEE fma semantics. a, b finite with c = +-inf or NaN gives c (the
    # exact product is finite, even when a*b overflows); otherwise a*b is inf or NaN exactly
    # and plain arithmetic gives the IEEE answer.
    ab_finite = np.isfinite(a) & np.isfinite(b)
    out = np.where(~finite_in, np.where(ab_finite, c, plain), out)
    slow = finite_in & ~safe & ~zero_product
    if np.any(slow):
        idx = np.flatnonzero(slow)
        r, done = _fma64_scaled(a[idx], b[idx], c[idx])
        out[idx[done]] = r[done]
        idx = idx[~done]
        if idx.size:
            out[idx] = _fma64_small(a[idx], b[idx], c[idx])
    return out


_QUANTUM_EXP = -1074  # float64's quantum below 2^-1021: subnormals and the least normal binade


def _fma64_small(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """fma of finite float64 whose exact result ``X = ab + c`` is nonzero and below 2^-1021
    in magnitude (the rows :func:`_fma64_scaled` leaves), by exact integer arithmetic on
    every row at once.

    Below 2^-1021 every float64 is a multiple of ``2^-1074``, so ``RN(X)`` is ``X 2^1074``
    rounded to the nearest integer (ties to even) times ``2^-1074``. With the significands
    as 53-bit integers (``frexp``, exact), ``X 2^1074 = N 2^L`` for the Python integer
    ``N = ma mb 2^(sp - L) + mc 2^(sc - L)`` (``sp = ea + eb + 968``, ``sc = ec + 1021``,
    ``L = min(sp, sc)``); ``N >> -L`` (floor) and the remainder against half of ``2^-L``
    round it once. The integer has at most 53 bits, so it converts to float64 and scales by
    ``2^-1074`` exactly; a result that rounds to zero keeps the sign of X (IEEE 754 6.3).
    """
    fa, ea = np.frexp(a)
    fb, eb = np.frexp(b)
    fc, ec = np.frexp(c)
    ma, mb, mc = ((f * 2.0**53).astype(np.int64).astype(object) for f in (fa, fb, fc))
    sp = ea.astype(np.int64) + eb.astype(np.int64) + (2 * -53 - _QUANTUM_EXP)
    sc = ec.astype(np.int64) + (-53 - _QUANTUM_EXP)
    low = np.minimum(sp, sc)
    n = (ma * mb << (sp - low).astype(object)) + (mc << (sc - low).astype(object))
    # X 2^1074 = n 2^low: an integer already where low >= 0, else rounded at bit -low.
    shift = np.maximum(low, 0).astype(object)
    q = np.maximum(-low, 0).astype(object)
    m = n >> q
    rest = n - (m << q)
    half = np.left_shift(1, np.maximum(q - 1, 0))  # where q = 0, rest = 0 < half = 1
    up = (rest > half) | ((rest == half) & ((m & 1) == 1))
    m = (m + up.astype(np.int64).astype(object)) << shift
    value = np.ldexp(m.astype(np.float64), _QUANTUM_EXP)
    return np.where(value == 0, np.where((n < 0).astype(bool), -0.0, 0.0), value)


_STICKY = np.float64(2.0**-1000)


def _fma64_scaled(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """fma of finite float64 with a nonzero product outside :func:`fma64`'s safe range,
    computed on operands scaled by powers of two: ``(result, done)``, done False where the
    result is subnormal (the rounding then depends on the unscaled exponent: those go to
    :func:`_fma64_small`).

    With ``a = ma 2^ea``, ``b = mb 2^eb``, ``c = mc 2^ec`` (``frexp``, exact) and the
    product's exponent ``E = ea + eb`` (``|ab| < 2^E``):

    * ``E <= ec - 56``: ``|ab|`` is below a quarter of the gap between c and either
      neighbour (at least ``2^(ec - 54)``, subnormal c included), so ``RN(ab + c) = c``;
    * ``ec < E - 900`` (or c = 0): c lies below half the last bit of ``ma mb`` (a multiple
      of 2^-106) scaled to ``2^(ec - E) < 2^-900``, so it acts only as a sticky bit and
      ``sign(c) 2^-1000`` (or 0) rounds the same;
    * otherwise both are scaled by ``2^-K``, ``K = max(E, ec)``: ``mb 2^(E - K)`` and
      ``mc 2^(ec - K)`` are exact (exponents above -902), Dekker's product of ``ma`` by the
      former is exact (exponent sum above -970), and every error term is a multiple of
      2^-1010, representable.

    The Boldo-Melquiond sum (as in :func:`fma64`) then gives ``z = RN(X 2^-K)`` for the
    exact ``X = ab + c``, and ``z 2^K`` is ``RN(X)`` wherever it is a normal float64 (scaling
    by a power of two commutes with rounding) and the IEEE overflow to infinity where
    ``|z| 2^K >= 2^1024`` (the same test); below half the least subnormal it is a zero of
    X's sign. ``z = 0`` only for ``X = 0`` (+0, as IEEE's round to nearest gives for a
    nonzero product)."""
    ma, ea = np.frexp(a)
    mb, eb = np.frexp(b)
    mc, ec = np.frexp(c)
    ea, eb, ec = (e.astype(np.int64) for e in (ea, eb, ec))
    e_prod = ea + eb
    c_zero = c == 0
    negligible = ~c_zero & (e_prod <= ec - 56)
    sticky = c_zero | (ec < e_prod - 900)
    k = np.where(sticky, e_prod, np.maximum(e_prod, ec))
    b2 = np.ldexp(mb, np.clip(e_prod - k, -900, 0))
    c2 = np.where(
        c_zero,
        0.0,
        np.where(sticky, np.copysign(_STICKY, c), np.ldexp(mc, np.clip(ec - k, -902, 0))),
    )
    uh, ul = two_prod_dekker(ma, b2)
    th, tl = two_sum(c2, uh)
    vs, ve = two_sum(tl, ul)
    z = th + round_to_odd_sum(vs, ve, FLOAT64.uint)
    r = np.ldexp(z, np.clip(k, -2200, 2200))
    # |X| < 2^(e_z + k) (1 + 2^-52) <= 2^-1075 rounds to a zero of X's sign (ties to even)
    _, e_z = np.frexp(z)
    vanishes = (z != 0) & (e_z.astype(np.int64) + k <= -1076)
    r = np.where(vanishes, np.copysign(0.0, z), r)
    r = np.where(negligible, c, r)
    done = negligible | vanishes | (z == 0) | (np.abs(r) >= 2.0**-1022)
    return r, done


def fma(a: np.ndarray, b: np.ndarray, c: np.ndarray, prec: Precision) -> np.ndarray:
    """fma on already validated, broadcast arrays of the working dtype."""
    with np.errstate(all="ignore"):
        shape = a.shape
        a1, b1, c1 = (np.ravel(x) for x in (a, b, c))
        out = fma32(a1, b1, c1) if prec is FLOAT32 else fma64(a1, b1, c1)
        return out.reshape(shape)


def difference_of_products(a, b, c, d, prec: Precision) -> np.ndarray:
    """Kahan's ``a*b - c*d`` (pbrt-v4 ``DifferenceOfProducts``) on working-dtype arrays of
    one shape; float32 goes through :func:`difference_of_products32` (the same bits)."""
    if prec is FLOAT32:
        shape = np.shape(a)
        with np.errstate(all="ignore"):  # signalling NaNs warn when widened
            wide = [np.ravel(x).astype(np.float64) for x in (a, b, c, d)]
        return difference_of_products32(*wide).reshape(shape)
    with np.errstate(all="ignore"):
        w = c * d
        r = fma(a, b, -w, prec)
        e = fma(-c, d, w, prec)
        return r + e


# A float64 whose low 29 significand bits are 1 followed by 28 zeros lies exactly halfway
# between two float32 neighbours (when it is in float32's normal range); below 2^-126 the
# float32 quantum is fixed at 2^-149 and the pattern differs, so every such value is treated
# as a possible midpoint.
_LOW29 = np.uint64(2**29 - 1)
_HALF29 = np.uint64(2**28)
_F32_MIN_NORMAL = np.float64(2.0**-126)


def difference_of_products32(a: np.ndarray, b: np.ndarray, c: np.ndarray, d: np.ndarray):
    """pbrt-v4 ``DifferenceOfProducts`` in float32, from exact float64 copies of the operands.

    ``a, b, c, d`` are 1-d float64 arrays holding float32 values (the widening is exact); the
    result is the float32 array that ``w = c*d; r = fma(a, b, -w); e = fma(-c, d, w); r + e``
    gives in float32 with a correctly rounded fma, bit for bit (tests/unit/test_eft_dop32.py
    compares it with that composition of :func:`fma` on millions of random bit patterns).
    The float64 steps are the emulation device, as in :func:`fma32`. Why each step is exact:

    * ``cd = c*d`` and ``ab = a*b`` are exact in float64 (24 + 24 significand bits, exponents
      in [-298, 256]), so ``w = float32(cd)`` is pbrt's ``RN(c*d)``.
    * ``fma(-c, d, w) = RN32(w - cd)``: ``w - cd`` in float64 is exact (Sterbenz: ``w`` is
      ``cd`` rounded, so ``cd/2 <= w <= 2 cd``, or ``w = 0``), and the cast rounds it once.
      Signed zeros agree (``w + (-cd)`` in both), and inf/NaN propagate as IEEE fma does.
    * ``fma(a, b, -w) = RN32(ab - w)``: ``s = RN64(ab - w)`` then ``float32(s)`` is a double
      rounding, which equals the single rounding unless ``s`` is a float32 rounding boundary
      (a midpoint of two float32 neighbours, including the overflow threshold): every boundary
      is a float64, RN64 is monotone and fixes float64 values, so an exact value strictly
      between two boundaries stays between (or on) them. Those elements (flagged by their
      bit pattern, and every nonzero ``|s| < 2^-126``) are recomputed with :func:`fma32`,
      which rounds to odd first. ``s = 0`` only when ``ab = w`` exactly (the exact difference
      is a multiple of 2^-298, far above float64's underflow).
    """
    with np.errstate(all="ignore"):
        cd = c * d
        w = cd.astype(np.float32)
        w64 = w.astype(np.float64)
        e = np.subtract(w64, cd, out=cd).astype(np.float32)
        s = a * b
        np.subtract(s, w64, out=s)
        r = s.astype(np.float32)
        bits = s.view(np.uint64)
        midpoint = np.bitwise_and(bits, _LOW29) == _HALF29
        np.abs(s, out=w64)
        tiny = (w64 < _F32_MIN_NORMAL) & (w64 != 0)
        np.logical_or(midpoint, tiny, out=midpoint)
        if midpoint.any():
            idx = np.flatnonzero(midpoint)
            f32 = np.float32
            r[idx] = fma32(a[idx].astype(f32), b[idx].astype(f32), -w[idx])
        return np.add(r, e, out=r)


def sum_of_products(a, b, c, d, prec: Precision) -> np.ndarray:
    """pbrt-v4 ``SumOfProducts`` ``a*b + c*d`` on working-dtype arrays of one shape."""
    with np.errstate(all="ignore"):
        w = c * d
        r = fma(a, b, w, prec)
        e = fma(c, d, -w, prec)
        return r + e
