"""What pbrt's two enclosure types share: outward nudges, C++ min/max, endpoint accessors.

pbrt-v3 ``EFloat`` (:mod:`robustray.efloat`) and pbrt-v4 ``Interval`` (:mod:`robustray.interval`)
both round an endpoint operation to nearest and then move it one ulp outward with ``NextFloatDown``
/ ``NextFloatUp`` (pbrt-v3 ``efloat.h``, pbrt-v4 ``util/math.h``), and both order endpoints with C++
``std::min`` / ``std::max``, whose NaN behaviour is part of the semantics. These are the unvalidated
helpers, in the working dtype.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from .precision import Precision

__all__ = [
    "Enclosure",
    "next_down",
    "next_up",
    "std_max",
    "std_max_list",
    "std_min",
    "std_min_list",
]


def next_up(x: np.ndarray) -> np.ndarray:
    """pbrt ``NextFloatUp``; ``np.nextafter`` agrees with it on every non-NaN input (-0 goes
    to the smallest subnormal, +inf stays)."""
    return np.nextafter(x, x.dtype.type(np.inf))


def next_down(x: np.ndarray) -> np.ndarray:
    """pbrt ``NextFloatDown`` (see :func:`next_up`)."""
    return np.nextafter(x, x.dtype.type(-np.inf))


def std_min(a: np.ndarray | np.floating, b: np.ndarray | np.floating) -> np.ndarray:
    """C++ ``std::min(a, b)`` = ``b < a ? b : a`` (a NaN in b is ignored, a NaN in a kept)."""
    return np.where(b < a, b, a)


def std_max(a: np.ndarray | np.floating, b: np.ndarray | np.floating) -> np.ndarray:
    """C++ ``std::max(a, b)`` = ``a < b ? b : a``."""
    return np.where(a < b, b, a)


def std_min_list(values: list[np.ndarray]) -> np.ndarray:
    """``std::min({...})``: min_element keeps the first of the smallest (strict <)."""
    m = values[0]
    for v in values[1:]:
        m = np.where(v < m, v, m)
    return m


def std_max_list(values: list[np.ndarray]) -> np.ndarray:
    """``std::max({...})``: max_element keeps the first of the largest (``largest < v``)."""
    m = values[0]
    for v in values[1:]:
        m = np.where(m < v, v, m)
    return m


class Enclosure:
    """The accessors of an enclosure ``[low, high]`` held in ``prec``'s dtype.

    Subclasses define ``low``, ``high`` and ``prec``. numpy operands defer to their reflected
    operators (``__array_ufunc__ = None``), and, being mutable arrays, they are unhashable.
    """

    # Declared for the accessors below; the subclasses hold them.
    prec: Precision
    low: Any
    high: Any

    __slots__ = ()
    __array_ufunc__ = None
    __hash__ = None  # type: ignore[assignment]  # unhashable, as Python's own mutable types

    @property
    def dtype(self) -> np.dtype:
        """The working dtype of the endpoints."""
        return self.prec.dtype

    @property
    def shape(self) -> tuple[int, ...]:
        """The shape of the endpoint arrays (``()`` for a scalar enclosure)."""
        return np.shape(self.low)

    def lower_bound(self):
        """pbrt ``LowerBound()``: the low endpoint."""
        return self.low

    def upper_bound(self):
        """pbrt ``UpperBound()``: the high endpoint."""
        return self.high
