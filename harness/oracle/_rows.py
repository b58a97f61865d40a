"""Reductions over the short last axis of ``(N, k)`` arrays, made column by column.

numpy reduces a short last axis row by row: at 100,000 rows of 3, ``max(axis=1)`` takes
about 4 ms and ``all(axis=1)`` about 2.3 ms, against 0.15 and 0.2 ms for the same answers
from elementwise operations on the columns. Each function returns what numpy's reduction
returns, of the same dtype and shape, combining the columns with the same ufunc (so NaN
propagates). One difference: numpy's reduction may pair the columns in another order, so a
row whose extreme is a zero of both signs may get the other zero; callers compare the
extremes, where the two zeros are equal. Arrays that are not 2-D, or whose rows are empty
or long, go to numpy's reduction.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

__all__ = ["row_all", "row_any", "row_max", "row_min"]

# Up to this many columns, one elementwise operation per column beats the row loop.
_SHORT = 16


def _by_columns(x: np.ndarray, op: np.ufunc, reduce: Callable[[np.ndarray], Any]) -> np.ndarray:
    x = np.asarray(x)
    if x.ndim != 2 or not 2 <= x.shape[1] <= _SHORT:
        return np.asarray(reduce(x))
    out = op(x[:, 0], x[:, 1])
    for j in range(2, x.shape[1]):
        op(out, x[:, j], out=out)
    return out


def row_all(m: np.ndarray) -> np.ndarray:
    """``m.all(axis=1)``."""
    return _by_columns(m, np.logical_and, lambda a: a.all(axis=1))


def row_any(m: np.ndarray) -> np.ndarray:
    """``m.any(axis=1)``."""
    return _by_columns(m, np.logical_or, lambda a: a.any(axis=1))


def row_max(x: np.ndarray) -> np.ndarray:
    """``x.max(axis=1)``."""
    return _by_columns(x, np.maximum, lambda a: a.max(axis=1))


def row_min(x: np.ndarray) -> np.ndarray:
    """``x.min(axis=1)``."""
    return _by_columns(x, np.minimum, lambda a: a.min(axis=1))
