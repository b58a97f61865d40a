"""Bit-level float manipulation: pbrt's FloatToBits, BitsToFloat, NextFloatUp/Down.

pbrt-v3 ``src/core/pbrt.h``, pbrt-v4 ``src/pbrt/util/float.h``; PBR 3e section 3.9.1. Works on
numpy scalars and arrays of float32 and float64; the result has the input's dtype and, for a
scalar input, is a numpy scalar.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .errors import PrecisionMismatch, describe
from .precision import FLOAT32, FLOAT64, precision_of

__all__ = [
    "bits_to_float",
    "float_to_bits",
    "next_float_down",
    "next_float_up",
    "ordered_int",
    "ulp",
    "ulp_distance",
]


def _as_float(value: object, name: str) -> np.ndarray:
    if isinstance(value, np.ndarray | np.floating):
        precision_of(value, name)
        return np.asarray(value)
    raise PrecisionMismatch(
        f"{name}={describe(value)} must be a float32 or float64 numpy array or scalar; "
        f"wrap it as np.float32({name}) or np.asarray({name}, np.float64)"
    )


def _out(result: np.ndarray, like: Any) -> Any:
    # The array, or its element (a numpy scalar of the array's dtype) for a 0-d ``like``.
    return result[()] if np.ndim(like) == 0 else result


def float_to_bits(v: object) -> np.ndarray | np.unsignedinteger:
    """The IEEE bit pattern of ``v`` as uint32 (float32) or uint64 (float64)."""
    a = _as_float(v, "v")
    prec = precision_of(a)
    return _out(np.ascontiguousarray(a).view(prec.uint).copy(), v)


def bits_to_float(bits: object) -> np.ndarray | np.floating:
    """The float whose bit pattern is ``bits`` (uint32 gives float32, uint64 gives float64)."""
    if isinstance(bits, np.ndarray | np.unsignedinteger) and bits.dtype in (
        np.dtype(np.uint32),
        np.dtype(np.uint64),
    ):
        dtype = FLOAT32.dtype if bits.dtype == np.uint32 else FLOAT64.dtype
        return _out(np.ascontiguousarray(bits).view(dtype).copy(), bits)
    raise PrecisionMismatch(
        f"bits={describe(bits)} must be a uint32 or uint64 numpy array or scalar; "
        "use np.uint32(...) for float32 patterns and np.uint64(...) for float64"
    )


def next_float_up(v: object) -> np.ndarray | np.floating:
    """pbrt's NextFloatUp: the next float toward +inf, with pbrt's special cases.

    +inf is returned unchanged; both zeros step to the smallest positive subnormal; NaN is
    not special-cased (pbrt subtracts one from its bits, since NaN >= 0 is false). Agrees
    with ``np.nextafter(v, inf)`` on every non-NaN input (what pbrt-v3's test
    ``FloatingPoint.NextUpDownFloat``, ``src/tests/fp_tests.cpp``, checks against ``nextafter``).
    """
    return _step(v, up=True)


def next_float_down(v: object) -> np.ndarray | np.floating:
    """pbrt's NextFloatDown: the next float toward -inf (mirror of :func:`next_float_up`).

    -inf is returned unchanged and both zeros step to the negative smallest subnormal.
    """
    return _step(v, up=False)


def _step(v: Any, *, up: bool) -> np.ndarray | np.floating:
    a = _as_float(v, "v")
    prec = precision_of(a)
    a = np.array(a, dtype=prec.dtype, copy=True, ndmin=1)
    # Both zeros become +0 going up and -0 going down (pbrt's v == -0 test is true for +0).
    a[a == 0] = 0.0 if up else -0.0
    one = prec.uint.type(1)
    minus_one = prec.uint.type(np.iinfo(prec.uint).max)  # adding it wraps to bits - 1
    if up:
        step = np.where(a >= 0, one, minus_one)
        frozen = np.isposinf(a)
    else:
        step = np.where(a > 0, minus_one, one)
        frozen = np.isneginf(a)
    step = np.where(frozen, prec.uint.type(0), step)
    bits = a.view(prec.uint) + step
    return _out(bits.view(prec.dtype).reshape(np.shape(v)), v)


def ordered_int(v: Any) -> np.ndarray | np.integer:
    """A signed integer that orders like ``v`` and steps by one per float (-0 maps like +0).

    Used to count ulps between floats, the way Herbie counts "floats apart".
    """
    a = _as_float(v, "v")
    prec = precision_of(a)
    a = np.array(a, dtype=prec.dtype, copy=True, ndmin=1)
    a[a == 0] = 0
    sint = np.dtype(f"int{prec.bits}")
    raw = a.view(sint)
    sign_mask = np.iinfo(sint).min
    ordered = np.where(raw < 0, sign_mask - raw, raw)
    return _out(ordered.reshape(np.shape(v)), v)


def ulp_distance(a: object, b: object) -> np.ndarray | np.integer:
    """How many floats of the working precision lie between ``a`` and ``b`` (0 if equal).

    Returned as int64 for float32 inputs and as Python-int-safe uint64 for float64 inputs.
    NaN inputs give the largest representable distance.
    """
    pa = precision_of(_as_float(a, "a"), "a")
    pb = precision_of(_as_float(b, "b"), "b")
    if pa is not pb:
        raise PrecisionMismatch(f"a is {pa.name} but b is {pb.name}; compare like with like")
    ia = np.asarray(ordered_int(a)).astype(np.int64)
    ib = np.asarray(ordered_int(b)).astype(np.int64)
    if pa is FLOAT32:
        d = np.abs(ia - ib)
    else:
        hi = np.maximum(ia, ib)
        lo = np.minimum(ia, ib)
        d = hi.astype(np.uint64) - lo.astype(np.uint64)
    nan = np.isnan(np.asarray(a)) | np.isnan(np.asarray(b))
    d = np.where(nan, np.iinfo(d.dtype).max, d)
    return d[()] if np.ndim(d) == 0 else d


def ulp(v: object) -> np.ndarray | np.floating:
    """The gap from |v| to the next float up (pbrt's test-helper definition of an ulp)."""
    a = np.abs(_as_float(v, "v"))
    return next_float_up(a) - a
