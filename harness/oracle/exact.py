"""Exact rational evaluation: floats to ``gmpy2.mpq``, exact sums, products, quotients, chains.

Every finite float32 or float64 value is a dyadic rational ``m * 2^k`` and converts exactly.
The number type is ``gmpy2.mpq`` (bench/oracle.py measures it against ``fractions.Fraction``
and ``mpmath.mpf``: mpq is the fastest exact type, and mpmath's fixed-precision ``mpf`` is not
exact at all). Two internal representations are used:

- object arrays of ``mpq`` for values returned to callers;
- for the triangle's exact tier, object arrays of Python ``int`` sharing one power-of-two scale
  per case (:func:`scaled_ints`): homogeneous polynomials of equal degree then compare and
  divide without any rational normalisation, which is several times cheaper than mpq.
"""

from __future__ import annotations

import ast
import math
import operator
from fractions import Fraction
from typing import Any

import numpy as np
from gmpy2 import mpq

from robustray import InvalidArgument, PrecisionMismatch
from robustray.errors import describe

__all__ = [
    "evaluate",
    "exact",
    "exact_product",
    "exact_quotient",
    "exact_sum",
    "float_quotient",
    "mpq_array",
    "scaled_ints",
    "scaled_ints_and_scale",
    "sign_of",
    "to_float64",
    "transform_point",
]

_MPQ = type(mpq(0))


def _scalar_to_mpq(x: object, name: str = "x") -> mpq:
    if isinstance(x, _MPQ):
        return x
    if isinstance(x, bool):
        raise InvalidArgument(f"{name}={x!r} is a bool; expected a float or an exact number")
    if isinstance(x, (int, np.integer)):
        return mpq(int(x))
    if isinstance(x, Fraction):
        return mpq(x.numerator, x.denominator)
    if isinstance(x, (float, np.floating)):
        f = float(x)  # float32 -> float exact
        if not np.isfinite(f):
            raise InvalidArgument(
                f"{name}={describe(x)} is not finite; exact values exist only for finite floats"
            )
        return mpq(f)
    if hasattr(x, "numerator") and hasattr(x, "denominator"):  # gmpy2.mpz and friends
        return mpq(int(x.numerator), int(x.denominator))
    raise InvalidArgument(
        f"{name}={describe(x)} must be a float, an int, a Fraction or a gmpy2.mpq"
    )


def exact(x: object) -> mpq | np.ndarray:
    """The exact rational value of ``x``.

    A Python or numpy float (scalar) gives one ``mpq``; an array gives an object array of
    ``mpq`` of the same shape. Ints, ``Fraction`` and ``mpq`` pass through exactly.
    Non-finite floats raise :class:`~robustray.InvalidArgument`.
    """
    if isinstance(x, np.ndarray):
        return mpq_array(x)
    return _scalar_to_mpq(x)


def mpq_array(a: np.ndarray, name: str = "a") -> np.ndarray:
    """Object array of ``mpq``, elementwise exact, for a float32/float64/int/object array."""
    a = np.asarray(a)
    out = np.empty(a.shape, dtype=object)
    if a.dtype.kind == "f":
        if not np.isfinite(a).all():
            bad = a[~np.isfinite(a)].ravel()[0]
            raise InvalidArgument(
                f"{name} contains the non-finite value {bad!r}; exact values exist only for "
                "finite floats"
            )
        flat = a.astype(np.float64).ravel().tolist()
        out.ravel()[:] = [mpq(f) for f in flat]
        return out
    flat = a.ravel().tolist()
    out.ravel()[:] = [_scalar_to_mpq(v, name) for v in flat]
    return out


def scaled_ints(rows: np.ndarray) -> np.ndarray:
    """Exact integers ``I`` with ``rows[r, k] = I[r, k] * 2^S_r`` for one scale per row.

    ``rows`` is a finite float64 array of shape (N, K). ``S_r`` (not returned) is the
    smallest binary exponent of the row's nonzero entries, so every entry of a row is an
    integer multiple of ``2^S_r``. Ratios of homogeneous polynomials of equal degree (the
    triangle's t and barycentrics) and the signs of any homogeneous polynomial are the same
    for ``I`` as for ``rows``.
    """
    return scaled_ints_and_scale(rows)[0]


def scaled_ints_and_scale(rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:func:`scaled_ints` and the scales: ``(I, S)`` with ``rows[r, k] = I[r, k] * 2^S[r]``
    (``S`` (N,) int64, 0 for a row of zeros)."""
    mant, ex = np.frexp(rows)  # rows = mant * 2^ex, 0.5 <= |mant| < 1 (exact)
    m = (mant * 2.0**53).astype(np.int64)  # an integer below 2^53: exact
    e = ex.astype(np.int64) - 53
    big = np.iinfo(np.int64).max
    e_nonzero = np.where(m != 0, e, big)
    s = e_nonzero.min(axis=1, keepdims=True)
    s = np.where(s == big, 0, s)
    shift = np.where(m != 0, e - s, 0)
    return m.astype(object) << shift.astype(object), s[:, 0]


def sign_of(x: np.ndarray) -> np.ndarray:
    """int8 signs of an object array of exact numbers (ints or mpq)."""
    x = np.asarray(x, dtype=object)
    return ((x > 0).astype(np.int8) - (x < 0).astype(np.int8)).astype(np.int8)


def to_float64(x: np.ndarray) -> np.ndarray:
    """Nearest float64 (round to nearest even) of each exact value; NaN where None.

    ``float(mpq)`` in gmpy2 rounds correctly (checked against ``Fraction.__float__`` in the
    tests); values beyond the float64 range give +-inf.
    """
    x = np.asarray(x, dtype=object)
    out = np.full(x.shape, np.nan)
    flat = x.ravel()
    res = out.ravel()
    for i, v in enumerate(flat):
        if v is not None:
            try:
                res[i] = float(v)
            except OverflowError:
                res[i] = np.inf if v > 0 else -np.inf
    return out


def _reduce(values, name, op):
    if len(values) == 1 and isinstance(values[0], (list, tuple, np.ndarray)):
        values = values[0]
    if len(values) == 0:
        raise InvalidArgument(f"{name}() needs at least one operand")
    converted = [exact(v) for v in values]
    acc = converted[0]
    for v in converted[1:]:
        acc = op(acc, v)
    return acc


def exact_sum(*values: object) -> mpq | np.ndarray:
    """Exact sum of the operands (floats, exact numbers or arrays, broadcast elementwise).

    ``exact_sum([a, b, c])`` and ``exact_sum(a, b, c)`` are the same.
    """
    return _reduce(values, "exact_sum", operator.add)


def exact_product(*values: object) -> mpq | np.ndarray:
    """Exact product of the operands (floats, exact numbers or arrays, elementwise)."""
    return _reduce(values, "exact_product", operator.mul)


def exact_quotient(numerator: object, denominator: object) -> mpq | np.ndarray:
    """Exact quotient; a zero denominator raises :class:`~robustray.InvalidArgument`."""
    n = exact(numerator)
    d = exact(denominator)
    zero = np.asarray(d == 0, dtype=bool)
    if zero.any():
        raise InvalidArgument(
            f"denominator={describe(denominator)} is zero (in some element); an exact quotient "
            "needs a nonzero denominator"
        )
    return n / d


def float_quotient(num: Any, den: Any) -> float:
    """float64 of the exact quotient ``num / den`` of non-negative rationals, rounded once
    (``float`` of an ``mpq`` rounds correctly): 0 where num == 0 (also over 0), inf for a
    positive num over 0 or when the quotient overflows: how the metrics read a ratio of
    exact distances."""
    if num == 0:
        return 0.0
    if den == 0:
        return math.inf
    try:
        return float(num / den)
    except OverflowError:
        return math.inf


_BINOPS = {ast.Add: operator.add, ast.Sub: operator.sub, ast.Mult: operator.mul}


def evaluate(expression: str, **values: object) -> mpq | np.ndarray:
    """Exact value of an arithmetic ``expression`` over named float (or exact) values.

    The grammar is Python's, restricted to ``+ - * /``, unary ``-``, parentheses, names and
    numeric literals. Names are bound from ``values`` (floats convert exactly from their binary
    value; arrays evaluate elementwise as object arrays). Numeric literals are read as exact
    decimals: ``0.1`` means 1/10, not the double nearest to it. Division by an exact zero
    raises :class:`~robustray.InvalidArgument`.

    Examples
    --------
    >>> evaluate("a * b - c * d", a=0.1, b=3.0, c=0.3, d=1.0)   # doctest: +SKIP
    """
    if not isinstance(expression, str):
        raise InvalidArgument(f"expression={describe(expression)} must be a string")
    try:
        tree = ast.parse(expression, mode="eval")
    except SyntaxError as exc:
        raise InvalidArgument(f"expression={expression!r} is not valid syntax: {exc.msg}") from None
    bound = {k: exact(v) for k, v in values.items()}

    def ev(node):
        if isinstance(node, ast.Expression):
            return ev(node.body)
        if isinstance(node, ast.BinOp) and type(node.op) in _BINOPS:
            return _BINOPS[type(node.op)](ev(node.left), ev(node.right))
        if isinstance(node, ast.BinOp) and isinstance(node.op, ast.Div):
            den = ev(node.right)
            if np.asarray(den == 0, dtype=bool).any():
                raise InvalidArgument(
                    f"expression={expression!r}: the divisor {ast.unparse(node.right)!r} is "
                    "exactly zero"
                )
            return ev(node.left) / den
        if isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.USub, ast.UAdd)):
            v = ev(node.operand)
            return -v if isinstance(node.op, ast.USub) else v
        if isinstance(node, ast.Name):
            if node.id not in bound:
                raise InvalidArgument(
                    f"expression={expression!r} uses the name {node.id!r}, which was not given "
                    f"(given: {sorted(bound)})"
                )
            return bound[node.id]
        if (
            isinstance(node, ast.Constant)
            and isinstance(node.value, (int, float))
            and not (isinstance(node.value, bool))
        ):
            text = ast.get_source_segment(expression, node) or repr(node.value)
            return mpq(Fraction(text).numerator, Fraction(text).denominator)
        raise InvalidArgument(
            f"expression={expression!r}: {ast.unparse(node)!r} is not allowed (only + - * /, "
            "unary minus, names and numbers)"
        )

    return ev(tree)


def transform_point(m: np.ndarray, p: np.ndarray) -> np.ndarray:
    """The exact image of points ``p`` under the 4x4 homogeneous matrix ``m``.

    Parameters
    ----------
    m : (4, 4) or (N, 4, 4) float array (float32 or float64; exact values are used).
    p : (3,) or (N, 3) float array.

    Returns
    -------
    object array (N, 3) (or (3,) for a single point and matrix) of ``mpq``: ``(x', y', z')
    / w'`` with ``[x', y', z', w'] = m [x, y, z, 1]`` evaluated exactly, and ``None`` in every
    component of a row whose exact ``w'`` is 0 (the point maps to infinity).
    """
    m_arr = np.asarray(m)
    p_arr = np.asarray(p)
    if m_arr.shape[-2:] != (4, 4) or m_arr.ndim not in (2, 3):
        raise InvalidArgument(f"m={describe(m)} must have shape (4, 4) or (N, 4, 4)")
    if p_arr.shape[-1:] != (3,) or p_arr.ndim not in (1, 2):
        raise InvalidArgument(f"p={describe(p)} must have shape (3,) or (N, 3)")
    if m_arr.dtype.kind != "f" or p_arr.dtype.kind != "f":
        raise InvalidArgument(
            f"m={describe(m)} and p={describe(p)} must be float arrays (float32 or float64)"
        )
    if m_arr.dtype != p_arr.dtype:
        raise PrecisionMismatch(
            f"m has dtype {m_arr.dtype} but p has dtype {p_arr.dtype}; use one precision"
        )
    single = m_arr.ndim == 2 and p_arr.ndim == 1
    n = max(m_arr.shape[0] if m_arr.ndim == 3 else 1, p_arr.shape[0] if p_arr.ndim == 2 else 1)
    try:
        mm = np.broadcast_to(m_arr if m_arr.ndim == 3 else m_arr[None], (n, 4, 4))
        pp = np.broadcast_to(p_arr if p_arr.ndim == 2 else p_arr[None], (n, 3))
    except ValueError:
        raise InvalidArgument(
            f"m={describe(m)} and p={describe(p)} have different row counts"
        ) from None
    me = mpq_array(mm, "m")
    pe = mpq_array(pp, "p")
    hom = np.empty((n, 4), dtype=object)
    for i in range(4):
        hom[:, i] = (
            me[:, i, 0] * pe[:, 0] + me[:, i, 1] * pe[:, 1] + me[:, i, 2] * pe[:, 2] + (me[:, i, 3])
        )
    out = np.full((n, 3), None, dtype=object)
    w = hom[:, 3]
    ok = np.asarray(w != 0, dtype=bool)
    for i in range(3):
        out[ok, i] = hom[ok, i] / w[ok]
    return out[0] if single else out
