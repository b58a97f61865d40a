"""Mergeable statistics of one measured quantity: :class:`Metric`.

A property's check measures quantities per case (an error over its bound, a depth in ulps) and
reports each as a :class:`Metric`: a count, an exact sum, the extremes with the case holding
the largest, and a log2 histogram split by sign (docs/design.md section 5.1). Metrics of the
batches of a task are merged by the campaign runner; merging must not depend on the order
batches finish in, so that results do not depend on the number of workers. The sum is therefore
kept *exactly* (an integer multiple of 2^-1126, the smallest power of two below every float64
subnormal times 2^-53) instead of a rounded float, and the worst case is chosen by value with
ties broken by the case reference.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from fractions import Fraction
from typing import Any

import numpy as np

from robustray.errors import InvalidArgument, describe

__all__ = ["Metric", "json_float"]

# Every finite float64 is an integer times 2^-1074; frexp's mantissa scaled by 2^53 is an
# integer, so value = m53 * 2^(e - 53) with e - 53 >= -1126. Sums are integers in that unit.
_SUM_SHIFT = 1126
# m53 splits into a high part below 2^26 and a low part below 2^27 in magnitude; their
# sums over a chunk of at most 2^20 values stay below 2^47, exact in float64.
_LOW_BITS = 27
_CHUNK = 1 << 20
#: The histogram bin of the least float64 subnormal, 2^-1074.
_LOWEST_BIN = -1074


def _exact_sum_units(m: np.ndarray, e: np.ndarray) -> int:
    """The exact sum, in units of 2^-1126, of the finite float64 values whose ``np.frexp``
    is ``(m, e)``."""
    total = 0
    for start in range(0, m.size, _CHUNK):
        # m53 = m 2^53 splits as hi 2^27 + lo with hi = floor(m 2^26) (below 2^26 in
        # magnitude) and lo in [0, 2^27): each step is exact in float64, and float weights
        # are what bincount sums.
        m26 = m[start : start + _CHUNK] * float(1 << 26)
        hi = np.floor(m26)
        lo = (m26 - hi) * float(1 << _LOW_BITS)
        part_e = e[start : start + _CHUNK]
        # Group by exponent (the distinct exponents are few, the values many). bincount
        # sums its weights in float64, exactly here: every partial sum is an integer below
        # 2^27 * _CHUNK = 2^47 < 2^53. A group whose sums are both 0 adds nothing.
        low_exp = int(part_e.min())
        group = part_e - low_exp
        hi_sums = np.bincount(group, weights=hi)
        lo_sums = np.bincount(group, weights=lo)
        for k in np.flatnonzero((hi_sums != 0) | (lo_sums != 0)).tolist():
            units = (int(hi_sums[k]) << _LOW_BITS) + int(lo_sums[k])
            total += units << (k + low_exp - 53 + _SUM_SHIFT)
    return total


def _reference(i: int, case_rows: np.ndarray | None, per_case: bool) -> str | None:
    """The reference of value ``i``'s case (see :meth:`Metric.of`): its index, or
    ``case_rows[i]``; None for values that belong to no one case."""
    if not per_case:
        return None
    return str(i) if case_rows is None else str(int(case_rows[i]))


@dataclass
class Metric:
    """Mergeable statistics of one measured quantity (e.g. actual error / claimed bound).

    Attributes
    ----------
    count : int
        Number of values added, NaN and infinities included.
    sum_units : int
        Exact sum of the finite values, in units of 2^-1126 (see :attr:`sum`).
    min, max : float or None
        Extremes over the non-NaN values (infinities included); None when there are none.
    worst : str or None
        Reference of the case holding :attr:`max`: its index in the batch as a string when
        built by :meth:`of` (None for values that belong to no one case), prefixed by the
        batch key once the runner records it. Ties go to the smallest reference, so the
        choice does not depend on merge order.
    pos, neg : dict[int, int]
        Fixed log2 histogram: bin ``k`` counts values with ``2^k <= |x| < 2^(k+1)``
        (``k = floor(log2 |x|)``, -1074 <= k <= 1023 in float64), split by sign.
    zero, nan, pos_inf, neg_inf : int
        Counts of the special values.
    """

    count: int = 0
    sum_units: int = 0
    min: float | None = None
    max: float | None = None
    worst: str | None = None
    pos: dict[int, int] = field(default_factory=dict)
    neg: dict[int, int] = field(default_factory=dict)
    zero: int = 0
    nan: int = 0
    pos_inf: int = 0
    neg_inf: int = 0

    @classmethod
    def of(cls, values: object, *, rows: object = None, per_case: bool = True) -> Metric:
        """A metric over ``values`` (any float array, converted exactly to float64).

        The worst case is recorded as the flat index of the largest value, which names a case
        when ``values`` holds one value per case of the batch, in order. Otherwise pass
        ``rows``, the batch case of each value (values of a subset of the cases, or several
        per case), and the worst case is ``rows[i]``; or ``per_case=False`` for values that
        belong to no one case (oracle questions over several cases), and none is recorded
        (:attr:`worst` stays None).
        """
        m = cls()
        m.add(values, rows=rows, per_case=per_case)
        return m

    def add(self, values: object, *, rows: object = None, per_case: bool = True) -> None:
        """Add ``values``; the worst case is named as in :meth:`of`."""
        arr = np.asarray(values)
        if arr.dtype.kind not in "fiub":
            raise InvalidArgument(
                f"values={describe(values)} must be a numeric array; a Metric summarises numbers"
            )
        case_rows = None if rows is None else np.asarray(rows).ravel()
        if case_rows is not None and case_rows.size != arr.size:
            raise InvalidArgument(
                f"rows has {case_rows.size} entries for {arr.size} values: give the batch case "
                "of each value"
            )
        if arr.size == 0:
            return
        if arr.dtype.kind in "iub" and self._add_flags(arr.ravel(), case_rows, per_case):
            return
        x = arr.astype(np.float64).ravel()  # exact for float32 and for integers below 2^53
        self.count += int(x.size)
        isnan = np.isnan(x)
        n_nan = int(np.count_nonzero(isnan))
        n_pos_inf = int(np.count_nonzero(x == np.inf))
        n_neg_inf = int(np.count_nonzero(x == -np.inf))
        self.nan += n_nan
        self.pos_inf += n_pos_inf
        self.neg_inf += n_neg_inf
        finite = x if n_nan + n_pos_inf + n_neg_inf == 0 else x[np.isfinite(x)]
        nz = finite[finite != 0]
        self.zero += int(finite.size - nz.size)
        if nz.size:
            m, e = np.frexp(nz)  # one decomposition serves the sum and the histogram
            self.sum_units += _exact_sum_units(m, e)
            bins = e.astype(np.int64) - 1 - _LOWEST_BIN  # 0 for the least subnormal
            for target, sel in ((self.pos, nz > 0), (self.neg, nz < 0)):
                counts = np.bincount(bins[sel])
                for k in np.flatnonzero(counts).tolist():
                    key = k + _LOWEST_BIN
                    target[key] = target.get(key, 0) + int(counts[k])
        if n_nan < x.size:
            if n_nan:
                lo = float(np.where(isnan, np.inf, x).min())
                i = int(np.argmax(np.where(isnan, -np.inf, x)))  # first index of the maximum
            else:
                lo = float(x.min())
                i = int(np.argmax(x))
            self._merge_extremes(lo, float(x[i]), _reference(i, case_rows, per_case))

    def _add_flags(self, v: np.ndarray, case_rows: np.ndarray | None, per_case: bool) -> bool:
        """Add integer or bool values that are all 0 or 1, the commonest metric (a violation
        or an exact-tier flag per case), by counting; False, with nothing added, for any
        other values. The result is what the float path gives: 1 is m53 = 2^52 at exponent
        1, so its exact sum is one unit of 2^1126 and its histogram bin is 0."""
        if v.dtype != np.bool_ and (v.min() < 0 or v.max() > 1):
            return False
        ones = int(np.count_nonzero(v))
        self.count += int(v.size)
        self.zero += int(v.size) - ones
        self.sum_units += ones << _SUM_SHIFT
        if ones:
            self.pos[0] = self.pos.get(0, 0) + ones
        i = int(np.argmax(v))  # first index of the maximum
        lo, hi = 0.0 if ones < v.size else 1.0, 1.0 if ones else 0.0
        self._merge_extremes(lo, hi, _reference(i, case_rows, per_case))
        return True

    def _merge_extremes(self, lo: float, hi: float, ref: str | None) -> None:
        if self.min is None or lo < self.min:
            self.min = lo
        if self.max is None or hi > self.max:
            self.max, self.worst = hi, ref
        elif hi == self.max and ref is not None and (self.worst is None or ref < self.worst):
            self.worst = ref

    def merge(self, other: Metric) -> Metric:
        """A new metric holding both; associative and commutative."""
        out = Metric(
            count=self.count + other.count,
            sum_units=self.sum_units + other.sum_units,
            min=self.min,
            max=self.max,
            worst=self.worst,
            pos=dict(self.pos),
            neg=dict(self.neg),
            zero=self.zero + other.zero,
            nan=self.nan + other.nan,
            pos_inf=self.pos_inf + other.pos_inf,
            neg_inf=self.neg_inf + other.neg_inf,
        )
        for target, src in ((out.pos, other.pos), (out.neg, other.neg)):
            for k, c in src.items():
                target[k] = target.get(k, 0) + c
        if other.min is not None and other.max is not None:  # both set by the first value
            out._merge_extremes(other.min, other.max, other.worst)
        return out

    def relabel(self, prefix: str) -> Metric:
        """A copy whose worst-case reference is ``prefix:<reference>``."""
        out = self.merge(Metric())
        if out.worst is not None:
            out.worst = f"{prefix}:{out.worst}"
        return out

    def remap(self, indices: list[int]) -> Metric:
        """This metric of ``batch.take(indices)`` expressed in the full batch: its worst-case
        reference, an index of the part, becomes the index in the full batch."""
        if self.worst is None or not self.worst.isdigit():
            return self
        if int(self.worst) >= len(indices):
            raise InvalidArgument(
                f"metric worst={self.worst!r} is no case of a part of {len(indices)} cases: "
                "a metric whose values are not one per case must name each value's case "
                "(Metric.of(values, rows=...)) or none (Metric.of(values, per_case=False))"
            )
        out = self.merge(Metric())
        out.worst = str(indices[int(self.worst)])
        return out

    @property
    def sum(self) -> Fraction:
        """The exact sum of the finite values."""
        return Fraction(self.sum_units, 1 << _SUM_SHIFT)

    @property
    def finite_count(self) -> int:
        """How many measured values were finite."""
        return self.count - self.nan - self.pos_inf - self.neg_inf

    @property
    def mean(self) -> float | None:
        """Mean of the finite values, correctly rounded; None when there are none."""
        n = self.finite_count
        return float(self.sum / n) if n else None

    def to_json(self) -> dict[str, Any]:
        """JSON-safe form; floats are exact (``float.hex()``) with the decimal beside them."""
        return {
            "count": self.count,
            "sum": _fraction_float(self.sum),
            "sum_exact": _units_to_hex(self.sum_units),
            "mean": self.mean,
            "min": json_float(self.min),
            "max": json_float(self.max),
            "min_hex": None if self.min is None else float.hex(self.min),
            "max_hex": None if self.max is None else float.hex(self.max),
            "worst": self.worst,
            "histogram": {
                "log2_bins_pos": {str(k): v for k, v in sorted(self.pos.items())},
                "log2_bins_neg": {str(k): v for k, v in sorted(self.neg.items())},
                "zero": self.zero,
                "nan": self.nan,
                "pos_inf": self.pos_inf,
                "neg_inf": self.neg_inf,
            },
        }

    @classmethod
    def from_json(cls, data: Mapping[str, Any]) -> Metric:
        """The metric :meth:`to_json` wrote (exact: sums and bounds travel as hex)."""
        h = data["histogram"]
        return cls(
            count=int(data["count"]),
            sum_units=_hex_to_units(data["sum_exact"]),
            min=None if data["min_hex"] is None else float.fromhex(data["min_hex"]),
            max=None if data["max_hex"] is None else float.fromhex(data["max_hex"]),
            worst=data["worst"],
            pos={int(k): int(v) for k, v in h["log2_bins_pos"].items()},
            neg={int(k): int(v) for k, v in h["log2_bins_neg"].items()},
            zero=int(h["zero"]),
            nan=int(h["nan"]),
            pos_inf=int(h["pos_inf"]),
            neg_inf=int(h["neg_inf"]),
        )


def _units_to_hex(units: int) -> str:
    """An exact sum in units of 2^-1126 as ``[-]0x<odd hex integer>p<binary exponent>``."""
    if units == 0:
        return "0x0p+0"
    sign = "-" if units < 0 else ""
    mag = abs(units)
    tz = (mag & -mag).bit_length() - 1
    return f"{sign}{hex(mag >> tz)}p{tz - _SUM_SHIFT:+d}"


def _hex_to_units(text: str) -> int:
    """Inverse of :func:`_units_to_hex`."""
    body, _, exp = text.lstrip("-").partition("p")
    try:
        mag, shift = int(body, 16), int(exp) + _SUM_SHIFT
    except ValueError:
        raise InvalidArgument(f"sum_exact={text!r} must look like '0x3p-1'") from None
    if shift < 0:
        raise InvalidArgument(f"sum_exact={text!r} is finer than 2^-{_SUM_SHIFT}: not a float sum")
    units = mag << shift
    return -units if text.startswith("-") else units


def _fraction_float(q: Fraction) -> float | str:
    """``q`` rounded to a float; a sum beyond the float range is written "inf" / "-inf"."""
    try:
        return float(q)
    except OverflowError:
        return "inf" if q > 0 else "-inf"


def json_float(x: float | None) -> float | str | None:
    """JSON has no infinities: write them as the strings "inf" / "-inf"."""
    if x is None or math.isfinite(x):
        return x
    return "inf" if x > 0 else "-inf"
