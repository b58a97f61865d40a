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
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "U",
    "Value",
    "add",
    "cross3",
    "decided",
    "div_exact",
    "dot3",
    "exact",
    "mul",
    "safe_rows",
    "sign",
    "sub",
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
            good = good.all(axis=1)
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
