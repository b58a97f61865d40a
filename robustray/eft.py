"""Error-free transforms and an exact fused multiply-add, vectorised over numpy arrays.

pbrt-v4's ``FMA``, ``TwoProd``, ``TwoSum``, ``DifferenceOfProducts``, ``SumOfProducts``,
``InnerProduct`` and ``CompensatedSum`` (``src/pbrt/util/math.h``). numpy has no fused
multiply-add, so :func:`fma` is emulated with a single rounding (the algorithms and their
proofs are in :mod:`robustray._eft`, the array kernels these functions validate their
arguments for).

Every function accepts numpy arrays or numpy scalars of one float dtype (Python ``int`` /
``float`` are converted to it), broadcasts its arguments, and returns the working dtype (a
numpy scalar when every argument is 0-d).
"""

from __future__ import annotations

import numpy as np

from . import _eft
from .errors import InvalidArgument
from .precision import Precision, resolve_precision
from .validate import as_float_array, float_operands

__all__ = [
    "compensated_sum",
    "difference_of_products",
    "fma",
    "inner_product",
    "sum_of_products",
    "two_prod",
    "two_sum",
]


def _out(a: np.ndarray, scalar: bool) -> np.ndarray | np.floating:
    return a[()] if scalar else a


# ----------------------------------------------------------------------------------------
# Public kernels


def fma(a: object, b: object, c: object, prec: Precision | None = None):
    """Fused multiply-add a*b + c with a single rounding to nearest (IEEE 754 fusedMultiplyAdd).

    Parameters
    ----------
    a, b, c : array_like of float32 or float64 (numpy arrays or scalars; broadcast)
    prec : Precision, optional
        The working precision; inferred from the arguments if omitted.

    Returns
    -------
    numpy array or scalar of the working dtype.

    Error bound
    -----------
    Correctly rounded: the error is at most half an ulp of the result, i.e.
    |fma(a,b,c) - (a*b + c)| <= u |a*b + c| (u = 2^-p, pbrt's MachineEpsilon) when the result
    is normal, and half the subnormal quantum when it is subnormal; overflow gives infinity.
    The result is bit-identical to C ``fma``. Non-finite inputs follow IEEE 754 (0*inf + c
    is NaN, finite*finite + inf is inf). Assumptions: the process runs in round-to-nearest
    (numpy's default). Source: pbrt-v4 ``FMA`` (4e section B.2.9), emulated after Boldo and
    Melquiond 2008. Limits: float64 elements outside the fast path's exponent window
    (|a| or |b| >= 2^995, |a*b| < 2^-960 or >= 2^1000, |c| >= 2^1020) go through an exact
    integer fallback, correct but much slower per element.

    References
    ----------
    S. Boldo, G. Melquiond, "Emulation of FMA and correctly rounded sums: proved algorithms
    using rounding to odd", IEEE Trans. Computers 57(4), 2008.
    """
    prec, (a, b, c), scalar = float_operands(prec, a=a, b=b, c=c)
    return _out(_eft.fma(a, b, c, prec), scalar)


def two_prod(a: object, b: object, prec: Precision | None = None):
    """pbrt-v4 ``TwoProd``: (p, e) with p = RN(a*b) and e = fma(a, b, -p).

    Returns
    -------
    (p, e) : two arrays or scalars of the working dtype.

    Error bound
    -----------
    Error-free: p + e == a*b exactly when no underflow occurs (the product's error term is
    representable when the exponent sum is at least emin + p - 1; otherwise e is the correctly
    rounded error) and a*b does not overflow. Source: pbrt-v4 ``TwoProd``, 4e section B.2.9;
    Ogita, Rump, Oishi, "Accurate sum and dot product", SIAM J. Sci. Comput. 26(6), 2005.
    """
    prec, (a, b), scalar = float_operands(prec, a=a, b=b)
    with np.errstate(all="ignore"):
        p = a * b
        e = _eft.fma(a, b, -p, prec)
    return _out(p, scalar), _out(e, scalar)


def two_sum(a: object, b: object, prec: Precision | None = None):
    """pbrt-v4 ``TwoSum`` (Knuth's branch-free form): (s, e) with s = RN(a + b).

    Error bound
    -----------
    Error-free: s + e == a + b exactly for all finite a, b unless s overflows (no underflow
    condition: the error of a sum is always representable). Source: pbrt-v4 ``TwoSum``, 4e
    section B.2.9; Knuth, TAOCP vol. 2, section 4.2.2.
    """
    prec, (a, b), scalar = float_operands(prec, a=a, b=b)
    with np.errstate(all="ignore"):
        s, e = _eft.two_sum(a, b)
    return _out(s, scalar), _out(e, scalar)


def difference_of_products(a: object, b: object, c: object, d: object, prec=None):
    """pbrt-v4 ``DifferenceOfProducts``: a*b - c*d by Kahan's algorithm.

    w = c*d; r = fma(a, b, -w); e = fma(-c, d, w); return r + e.

    Error bound
    -----------
    |result - (a*b - c*d)| <= 2u |a*b - c*d| (at most about 1.5 ulp, even under catastrophic
    cancellation), for finite inputs without overflow or underflow, with a correctly rounded
    fma (:func:`fma`). Source: pbrt-v4 ``DifferenceOfProducts``, 4e section B.2.9;
    Jeannerod, Louvet, Muller, "Further analysis of Kahan's algorithm for the accurate
    computation of 2x2 determinants", Math. Comp. 82, 2013 (bound 2u).
    """
    prec, (a, b, c, d), scalar = float_operands(prec, a=a, b=b, c=c, d=d)
    return _out(_eft.difference_of_products(a, b, c, d, prec), scalar)


def sum_of_products(a: object, b: object, c: object, d: object, prec=None):
    """pbrt-v4 ``SumOfProducts``: a*b + c*d.

    w = c*d; r = fma(a, b, w); e = fma(c, d, -w); return r + e.

    Error bound
    -----------
    |result - (a*b + c*d)| <= 2u |a*b + c*d| under the assumptions of
    :func:`difference_of_products` (it is the same algorithm with c negated). Source: pbrt-v4
    ``SumOfProducts``, 4e section B.2.9.
    """
    prec, (a, b, c, d), scalar = float_operands(prec, a=a, b=b, c=c, d=d)
    return _out(_eft.sum_of_products(a, b, c, d, prec), scalar)


def inner_product(*terms: object, prec: Precision | None = None):
    """pbrt-v4 ``InnerProduct(a0, b0, a1, b1, ...)``: sum of a_i*b_i, compensated.

    The pairs are given flat, as in pbrt. pbrt's recursion: the last pair is ``TwoProd``;
    each earlier pair's ``TwoProd`` value is combined with the rest's value by ``TwoSum``, and
    the errors accumulate as ab.err + (rest.err + sum.err); the result is v + err.

    Error bound
    -----------
    |result - sum a_i b_i| <= u |sum a_i b_i| + gamma(n)^2 sum |a_i b_i| (n pairs; Ogita, Rump,
    Oishi 2005, proposition 5.5 with K = 2, the "Dot2" algorithm Graillat et al. use), for
    finite inputs without overflow or underflow. Source: pbrt-v4 ``InnerProduct``, 4e section
    B.2.9.
    """
    if len(terms) < 2 or len(terms) % 2:
        raise InvalidArgument(
            f"inner_product got {len(terms)} arguments; expected an even number >= 2 "
            "(a0, b0, a1, b1, ...)"
        )
    names = {f"{'ab'[i % 2]}{i // 2}": t for i, t in enumerate(terms)}
    prec, arrays, scalar = float_operands(prec, **names)
    with np.errstate(all="ignore"):
        a, b = arrays[-2], arrays[-1]
        v = a * b
        err = _eft.fma(a, b, -v, prec)
        for i in range(len(arrays) - 4, -1, -2):
            a, b = arrays[i], arrays[i + 1]
            p = a * b
            pe = _eft.fma(a, b, -p, prec)
            s, se = _eft.two_sum(p, v)
            err = pe + (err + se)
            v = s
        return _out(v + err, scalar)


def compensated_sum(values: object, axis: int = 0, prec: Precision | None = None):
    """pbrt-v4 ``CompensatedSum``: Kahan summation of ``values`` along ``axis``.

    For each x: delta = x - c; s' = sum + delta; c = (s' - sum) - delta; sum = s'. Returns
    the running sum (pbrt's conversion operator returns ``sum``, dropping the last c).

    Error bound
    -----------
    |result - sum x_i| <= (2u + O(n u^2)) sum |x_i| (Goldberg 1991, theorem 8; Higham 2002,
    eq. 4.8), for finite inputs without overflow. Source: pbrt-v4 ``CompensatedSum``,
    4e section B.2.9.
    """
    prec = resolve_precision(prec, values=values)
    x = as_float_array(values, "values", prec, allow_scalar=False)
    if x.ndim == 0:
        raise InvalidArgument("values must have at least one axis to sum along")
    if not -x.ndim <= axis < x.ndim:
        raise InvalidArgument(f"axis={axis!r} is out of range for values of shape {x.shape}")
    x = np.moveaxis(x, axis, 0)
    total = np.zeros(x.shape[1:], dtype=prec.dtype)
    comp = np.zeros(x.shape[1:], dtype=prec.dtype)
    with np.errstate(all="ignore"):
        for xi in x:
            delta = xi - comp
            new = total + delta
            comp = (new - total) - delta
            total = new
    return total[()] if total.ndim == 0 else total
