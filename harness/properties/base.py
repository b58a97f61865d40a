"""The model every property implements: :class:`Property`, :class:`BatchOutcome`, :class:`Metric`.

A property states one claim (docs/design.md section 5) and checks it on a batch of cases against a
target. The campaign runner (:mod:`harness.campaign`) schedules it over seeded batches, merges
the :class:`BatchOutcome` of every batch, shrinks violations and writes ``summary.json``.

Order independence
------------------
Merging must not depend on the order batches finish in, so results do not depend on the number
of workers. Counts are integers; :class:`Metric` keeps its sum *exactly* (an integer multiple of
2^-1126, the smallest power of two below every float64 subnormal times 2^-53) instead of a
rounded float, and its worst case is chosen by value with ties broken by the case reference.
A :class:`BatchOutcome`'s worst violation (:class:`Worst`) is chosen the same way: by score,
ties to the smaller case index.

Scores
------
Every property that can fail ranks its violations by a per-case score, larger is worse
(:attr:`Property.score_description` says what it measures: an error over its tolerance, a
bound ratio, a depth behind the origin). The runner stores the first violation of a task and,
beside it, the worst one over all the batches of the property and target
(docs/design.md section 7.2). A claim without a magnitude (a hit on a degenerate face, two
calls that answer differently) scores nothing: its violations rank equally, and the first one
is also the worst.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from contextvars import ContextVar
from dataclasses import dataclass, field
from fractions import Fraction
from typing import Any, ClassVar, Literal, NoReturn, TypeVar

import numpy as np

from harness.targets import Contract, TargetInfo, contract_of
from robustray.errors import InvalidArgument, describe

__all__ = [
    "MAX_FAILURES",
    "MEASURE",
    "REGISTRY",
    "RUNNER_PROPERTIES",
    "UNANSWERED_KINDS",
    "BatchOutcome",
    "FpEnvironment",
    "Metric",
    "NoCrash",
    "NoHang",
    "Property",
    "Unanswered",
    "Worst",
    "get_property",
    "Builds",
    "NoRaise",
    "failed_labels",
    "first_signature",
    "register",
    "signature_of",
    "unregister",
]

#: How many violating case indices a :class:`BatchOutcome` keeps (the first ones, ascending).
MAX_FAILURES = 16

# Every finite float64 is an integer times 2^-1074; frexp's mantissa scaled by 2^53 is an
# integer, so value = m53 * 2^(e - 53) with e - 53 >= -1126. Sums are integers in that unit.
_SUM_SHIFT = 1126
# int64 partial sums of the 27 high and 26-bit low halves of m53 cannot overflow before
# 2^36 values per exponent; add() splits larger inputs into chunks below that.
_LOW_BITS = 27
_CHUNK = 1 << 30


def _exact_sum_units(x: np.ndarray) -> int:
    """The exact sum of the finite float64 values ``x`` in units of 2^-1126."""
    total = 0
    for start in range(0, x.size, _CHUNK):
        part = x[start : start + _CHUNK]
        m, e = np.frexp(part)
        m53 = (m * float(1 << 53)).astype(np.int64)  # exact: m has 53 significant bits
        hi = m53 >> _LOW_BITS  # floor shift: m53 == hi * 2^27 + lo for either sign
        lo = m53 & ((1 << _LOW_BITS) - 1)
        # Group by exponent: the distinct exponents are few, the values many.
        exps, inverse = np.unique(e, return_inverse=True)
        hi_sums = np.zeros(exps.size, dtype=np.int64)
        lo_sums = np.zeros(exps.size, dtype=np.int64)
        np.add.at(hi_sums, inverse, hi)
        np.add.at(lo_sums, inverse, lo)
        for k, ex in enumerate(exps.tolist()):
            units = (int(hi_sums[k]) << _LOW_BITS) + int(lo_sums[k])
            total += units << (ex - 53 + _SUM_SHIFT)
    return total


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
        Reference of the case holding :attr:`max`: the in-batch flat index as a string when
        built by :meth:`of`, prefixed by the batch key once the runner records it. Ties go to
        the smallest reference, so the choice does not depend on merge order.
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
    def of(cls, values: object) -> Metric:
        """A metric over ``values`` (any float array, converted exactly to float64)."""
        m = cls()
        m.add(values)
        return m

    def add(self, values: object) -> None:
        """Add ``values``; the worst case is recorded as its flat index in ``values``."""
        arr = np.asarray(values)
        if arr.dtype.kind not in "fiub":
            raise InvalidArgument(
                f"values={describe(values)} must be a numeric array; a Metric summarises numbers"
            )
        x = arr.astype(np.float64).ravel()  # exact for float32 and for integers below 2^53
        self.count += int(x.size)
        if x.size == 0:
            return
        isnan = np.isnan(x)
        self.nan += int(isnan.sum())
        self.pos_inf += int(np.isposinf(x).sum())
        self.neg_inf += int(np.isneginf(x).sum())
        finite = x[np.isfinite(x)]
        self.zero += int((finite == 0).sum())
        self.sum_units += _exact_sum_units(finite)
        nz = finite[finite != 0]
        if nz.size:
            _, e = np.frexp(nz)
            bins = e - 1
            for target, sel in ((self.pos, nz > 0), (self.neg, nz < 0)):
                ks, counts = np.unique(bins[sel], return_counts=True)
                for k, c in zip(ks.tolist(), counts.tolist(), strict=True):
                    target[k] = target.get(k, 0) + c
        if not isnan.all():
            masked = np.where(isnan, np.inf, x)
            lo = float(masked.min())
            masked = np.where(isnan, -np.inf, x)
            i = int(np.argmax(masked))  # first index of the maximum
            self._merge_extremes(lo, float(x[i]), str(i))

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
            "min": _json_float(self.min),
            "max": _json_float(self.max),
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


def _json_float(x: float | None) -> float | str | None:
    """JSON has no infinities: write them as the strings "inf" / "-inf"."""
    if x is None or math.isfinite(x):
        return x
    return "inf" if x > 0 else "-inf"


#: The kinds of case a target gave no answer for, and the runner property reporting each.
UNANSWERED_KINDS: dict[str, str] = {"raise": "api.no_raise", "build": "api.builds"}


@dataclass
class Unanswered:
    """Cases of a batch the target gave no answer for, of one kind (:data:`UNANSWERED_KINDS`):
    "raise", its ``intersect``/``occluded`` raised on the ray (narrowed to the ray by
    bisection); "build", its factory refused the ray's scene.

    They are not evaluated by the property that ran them (neither held nor violated); the
    runner reports them under ``api.no_raise`` / ``api.builds``.

    Attributes
    ----------
    count : int
        How many cases.
    failures : list[int]
        Flat batch indices of the first ones, ascending, at most :data:`MAX_FAILURES`.
    error : str or None
        The first message (the exception the target raised).
    """

    count: int = 0
    failures: list[int] = field(default_factory=list)
    error: str | None = None

    def __post_init__(self) -> None:
        c = self.count
        if isinstance(c, bool) or not isinstance(c, (int, np.integer)) or c < 0:
            raise InvalidArgument(f"count={describe(c)} must be a non-negative int")
        self.count = int(c)
        self.failures = sorted(int(i) for i in self.failures)[:MAX_FAILURES]

    @classmethod
    def from_mask(cls, mask: object, error: str | None) -> Unanswered:
        """The unanswered cases of a batch from a per-case bool ``mask`` (flattened in C
        order) and the first message."""
        m = np.asarray(mask, dtype=bool).ravel()
        return cls(int(m.sum()), np.flatnonzero(m)[:MAX_FAILURES].tolist(), error)

    def merge(self, other: Unanswered) -> Unanswered:
        """Both together; the message is the one of the smaller first index (then the smaller
        text), so that merging does not depend on the order the parts come in."""
        first = min(
            (u for u in (self, other) if u.count),
            key=lambda u: (u.failures[0] if u.failures else math.inf, u.error or ""),
            default=self,
        )
        return Unanswered(
            self.count + other.count,
            sorted(set(self.failures) | set(other.failures)),
            first.error,
        )

    def to_json(self) -> dict[str, Any]:
        """The stored form (in a results.jsonl record's outcome)."""
        return {"count": self.count, "failures": list(self.failures), "error": self.error}

    @classmethod
    def from_json(cls, data: Mapping[str, Any]) -> Unanswered:
        """The inverse of :meth:`to_json`."""
        return cls(data["count"], list(data["failures"]), data["error"])


def _remap_worst(m: Metric, indices: list[int]) -> Metric:
    """A copy of ``m`` whose worst-case reference, an index into ``batch.take(indices)``, is
    the index in the full batch."""
    if m.worst is None or not m.worst.isdigit():
        return m
    out = m.merge(Metric())
    out.worst = str(indices[int(m.worst)])
    return out


@dataclass(frozen=True)
class Worst:
    """The worst violating case of a batch: its flat index and its score.

    ``score`` is None for a violation the property gives no score (a claim without a
    magnitude, or a scene whose call raised): such a violation ranks below every scored one.
    Ties go to the smaller index, so merging parts of a batch does not depend on their order.
    """

    index: int
    score: float | None

    def rank(self) -> tuple[bool, float, int]:
        """Sort key, larger is worse: scored before unscored, then the score, then the
        smaller index."""
        return (
            self.score is not None,
            -math.inf if self.score is None else self.score,
            -self.index,
        )

    def worse(self, other: Worst | None) -> Worst:
        """The worse of the two (``other`` may be None)."""
        return self if other is None or self.rank() >= other.rank() else other

    def to_json(self) -> dict[str, Any]:
        """JSON-safe form (the score as exact hex)."""
        return {
            "index": self.index,
            "score": None if self.score is None else float.hex(self.score),
            "score_decimal": _json_float(self.score),
        }

    @classmethod
    def from_json(cls, data: Mapping[str, Any] | None) -> Worst | None:
        """The record :meth:`to_json` wrote; None for None."""
        if data is None:
            return None
        score = data["score"]
        return cls(int(data["index"]), None if score is None else float.fromhex(score))


def _worst_of(violated: np.ndarray, score: object | None) -> Worst | None:
    """The worst of the violating cases ``violated`` (flat bool) by ``score`` (one per case,
    NaN where there is none; None: no case has one)."""
    rows = np.flatnonzero(violated)
    if not rows.size:
        return None
    if score is not None:
        s = np.asarray(score, dtype=np.float64).ravel()
        if s.shape != violated.shape:
            raise InvalidArgument(
                f"score has {s.size} values but violated has {violated.size}; give one score "
                "per case (NaN where the case has none)"
            )
        sv = s[rows]
        scored = ~np.isnan(sv)
        if scored.any():
            k = int(rows[scored][np.argmax(sv[scored])])  # argmax: the first of equal maxima
            return Worst(k, float(s[k]))
    return Worst(int(rows[0]), None)


@dataclass
class BatchOutcome:
    """What one property check found on one batch.

    Attributes
    ----------
    cases : int
        Cases checked.
    violations : int
        Cases where the claim failed (decided by the oracle).
    undecided : int
        Cases the oracle could not decide within its precision cap (counted, never guessed).
    conventions : int
        Cases where the only thing wrong was a convention the target's contract declares
        (a hit at exactly t = 0 on a target whose interval is closed at 0): counted apart,
        never violations (docs/design.md section 6.6).
    metrics : dict[str, Metric]
        Measured quantities, merged across batches.
    failures : list[int]
        Flat indices (in the batch, ``s * R + r``) of the first violating cases, ascending,
        at most :data:`MAX_FAILURES`.
    errors : str or None
        Text of the exception if the check raised (a raise of the target is ``unanswered``).
    unanswered : dict[str, Unanswered]
        Cases the target gave no answer for, by kind ("raise", "build"); they are not among
        ``cases``, so ``cases`` plus their counts is the batch's size.
    worst : Worst or None
        The violating case with the largest score (module docs), None without violations.
    """

    cases: int = 0
    violations: int = 0
    undecided: int = 0
    metrics: dict[str, Metric] = field(default_factory=dict)
    failures: list[int] = field(default_factory=list)
    errors: str | None = None
    unanswered: dict[str, Unanswered] = field(default_factory=dict)
    worst: Worst | None = None
    conventions: int = 0

    def __post_init__(self) -> None:
        for name in ("cases", "violations", "undecided", "conventions"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 0:
                raise InvalidArgument(f"{name}={describe(v)} must be a non-negative int")
            setattr(self, name, int(v))
        if self.violations + self.undecided + self.conventions > self.cases:
            raise InvalidArgument(
                f"violations={self.violations} + undecided={self.undecided} + "
                f"conventions={self.conventions} exceed cases={self.cases}; each case is one "
                "of held, violated, undecided, convention event"
            )
        self.failures = sorted(int(i) for i in self.failures)[:MAX_FAILURES]
        unknown = set(self.unanswered) - set(UNANSWERED_KINDS)
        if unknown:
            raise InvalidArgument(
                f"unanswered kinds {sorted(unknown)}; expected {sorted(UNANSWERED_KINDS)}"
            )
        self.unanswered = {k: u for k, u in sorted(self.unanswered.items()) if u.count}

    @property
    def n_unanswered(self) -> int:
        """Cases the target gave no answer for (every kind)."""
        return sum(u.count for u in self.unanswered.values())

    @classmethod
    def from_mask(
        cls,
        violated: object,
        undecided: object | None = None,
        metrics: Mapping[str, Metric] | None = None,
        score: object | None = None,
        conventions: object | None = None,
    ) -> BatchOutcome:
        """Build an outcome from boolean per-case arrays (flattened in C order).

        ``score`` (one float per case, NaN where a case has none) ranks the violations; the
        outcome's :attr:`worst` is the violating case with the largest one.
        """
        v = np.asarray(violated, dtype=bool).ravel()
        flags = {}
        for name, a in (("undecided", undecided), ("conventions", conventions)):
            flags[name] = np.zeros_like(v) if a is None else np.asarray(a, dtype=bool).ravel()
            if flags[name].shape != v.shape:
                raise InvalidArgument(
                    f"{name} has {flags[name].size} cases but violated has {v.size}; give "
                    "one flag per case"
                )
        u, c = flags["undecided"], flags["conventions"]
        if (v & u).any() or (v & c).any() or (u & c).any():
            raise InvalidArgument(
                "a case cannot be both: it is one of violated, undecided or a convention event"
            )
        idx = np.flatnonzero(v)[:MAX_FAILURES].tolist()
        return cls(
            cases=int(v.size),
            violations=int(v.sum()),
            undecided=int(u.sum()),
            metrics=dict(metrics or {}),
            failures=idx,
            worst=_worst_of(v, score),
            conventions=int(c.sum()),
        )

    def merge(self, other: BatchOutcome) -> BatchOutcome:
        """Both outcomes together (counts added, metrics merged, failures united).

        Failure indices only make sense within one batch: merge parts of the same batch
        after :meth:`remap`; the runner keeps failures per batch line, not across batches.
        """
        metrics = dict(self.metrics)
        for k, m in other.metrics.items():
            metrics[k] = metrics[k].merge(m) if k in metrics else m
        errors = "\n".join(e for e in (self.errors, other.errors) if e) or None
        failures = sorted(set(self.failures) | set(other.failures))
        unanswered = dict(self.unanswered)
        for k, u in other.unanswered.items():
            unanswered[k] = unanswered[k].merge(u) if k in unanswered else u
        return BatchOutcome(
            cases=self.cases + other.cases,
            violations=self.violations + other.violations,
            undecided=self.undecided + other.undecided,
            metrics=metrics,
            failures=failures,
            errors=errors,
            unanswered=unanswered,
            worst=self.worst.worse(other.worst) if self.worst is not None else other.worst,
            conventions=self.conventions + other.conventions,
        )

    def remap(self, indices: list[int]) -> BatchOutcome:
        """This outcome of ``batch.take(indices)`` expressed in the full batch's indices: the
        failures and each metric's worst case (a case index of the part) alike."""
        return BatchOutcome(
            cases=self.cases,
            violations=self.violations,
            undecided=self.undecided,
            metrics={k: _remap_worst(m, indices) for k, m in self.metrics.items()},
            failures=[indices[i] for i in self.failures],
            errors=self.errors,
            unanswered={
                k: Unanswered(u.count, [indices[i] for i in u.failures], u.error)
                for k, u in self.unanswered.items()
            },
            worst=None
            if self.worst is None
            else Worst(indices[self.worst.index], self.worst.score),
            conventions=self.conventions,
        )

    def to_json(self) -> dict[str, Any]:
        """The stored form; ``unanswered`` only when some case was (so a batch the target
        answered in full is stored as it was before the key existed)."""
        out = {
            "cases": self.cases,
            "violations": self.violations,
            "undecided": self.undecided,
            "conventions": self.conventions,
            "metrics": {k: m.to_json() for k, m in sorted(self.metrics.items())},
            "failures": list(self.failures),
            "errors": self.errors,
            "worst": None if self.worst is None else self.worst.to_json(),
        }
        if self.unanswered:
            out["unanswered"] = {k: u.to_json() for k, u in self.unanswered.items()}
        return out

    @classmethod
    def from_json(cls, data: Mapping[str, Any]) -> BatchOutcome:
        """The outcome :meth:`to_json` wrote."""
        return cls(
            cases=data["cases"],
            violations=data["violations"],
            undecided=data["undecided"],
            metrics={k: Metric.from_json(v) for k, v in data["metrics"].items()},
            failures=list(data["failures"]),
            errors=data["errors"],
            unanswered={
                k: Unanswered.from_json(v) for k, v in (data.get("unanswered") or {}).items()
            },
            worst=Worst.from_json(data.get("worst")),
            # Records written before convention events were counted have none.
            conventions=data.get("conventions", 0),
        )


def failed_labels(checks: Iterable[tuple[str, np.ndarray]]) -> np.ndarray:
    """A signature column: per case, the names of the checks that fail there (each check a
    name and an (N,) bool array of failures), joined by "+" in the given order; None where
    none fails."""
    out: np.ndarray | None = None
    for name, failed in checks:
        failed = np.asarray(failed, dtype=bool)
        if out is None:
            out = np.full(failed.shape, None, dtype=object)
        for i in np.flatnonzero(failed).tolist():
            out[i] = name if out[i] is None else f"{out[i]}+{name}"
    if out is None:
        raise InvalidArgument("checks must name at least one check")
    return out


def signature_of(columns: Mapping[str, Any], i: int) -> dict[str, Any]:
    """Case ``i``'s failure signature from per-case signature columns: each column an (N,)
    array (or list) of JSON-safe scalars, None where it says nothing about a case."""
    out: dict[str, Any] = {}
    for name, col in columns.items():
        v = col[i]
        if v is None:
            continue
        if isinstance(v, np.generic):
            v = v.item()
        if not isinstance(v, (bool, int, str)):
            raise InvalidArgument(
                f"signature column {name!r} holds {describe(v)} at case {i}; a signature "
                "holds bools, ints and strings only (exact and comparable)"
            )
        out[name] = v
    return out


def first_signature(
    prop_id: str, violated: bool, columns: Mapping[str, Any], fill: str
) -> dict[str, Any] | None:
    """Case 0's failure signature from the signature ``columns`` (:func:`signature_of`), None
    when case 0 holds; a violation without one is the property's bug (``fill`` says how its
    evaluation must record one)."""
    if not violated:
        return None
    sig = signature_of(columns, 0)
    if not sig:
        raise RuntimeError(
            f"{prop_id} flagged a violation without a failure signature; its evaluate() {fill}"
        )
    return sig


#: False while :meth:`Property.violates` runs: checks may then skip their metrics (a Metric
#: costs ~0.1 ms to build, more than judging a one-case batch, and the shrinker asks
#: hundreds to thousands of times per counterexample whether a case still violates).
MEASURE: ContextVar[bool] = ContextVar("robustray_measure", default=True)


class Property:
    """Base class of every property; subclass it and :func:`register` an instance.

    Class attributes
    ----------------
    id : str
        Stable id (docs/design.md section 5), e.g. ``"tri.watertight_edge"``.
    claim : str
        The claim, one sentence.
    families : tuple[str, ...]
        Default case families.
    level : "reference" or "intersector"
        Reference properties check robustray's own routines and apply only to the built-in
        target (:attr:`TargetInfo.builtin`); intersector properties apply to any target.
    requires : frozenset[str]
        Target capabilities the check needs; a target lacking one gets status "skipped" with
        the missing capabilities as the reason.
    metrics : Mapping[str, str]
        Name -> description of each metric the check reports.
    metric_only : bool
        True for properties that measure rather than claim (``spawn.self_hit_rate``): the
        check's ``violations`` count *events* the property measures (e.g. self hits), they are
        reported as counted, no counterexample is shrunk for them and the status is "pass"
        unless the check raised. Their verdict never fails a campaign.
    precisions : tuple[str, ...]
        Working precisions to generate cases in (``"float32"``, ``"float64"``).
    cost : float
        Relative cost of one case (1.0 = a cheap vectorised check). Presets divide their
        per-property case counts by it, so the quick preset stays within its time.
    family_params : Mapping[str, Mapping[str, Any]]
        Parameters passed to each family's generator (default: none).
    hunt_family : str or None
        The family whose ``from_json`` rebuilds the cases :meth:`hunt_strategy` draws
        (default: the first of :attr:`families`).
    score_description : str or None
        What the per-case score of a violation measures (larger is worse), which the check
        passes to :meth:`BatchOutcome.from_mask`; None for a claim without a magnitude, whose
        violations rank equally (module docs). Every property that can fail states it in its
        own class, even when it is None.

    Methods to implement: :meth:`check` and :meth:`describe_case`; optionally
    :meth:`hunt_strategy` and :meth:`score` for hunting mode.
    """

    id: ClassVar[str]
    claim: ClassVar[str]
    families: ClassVar[tuple[str, ...]]
    level: ClassVar[Literal["reference", "intersector"]]
    requires: ClassVar[frozenset[str]] = frozenset()
    metrics: ClassVar[Mapping[str, str]] = {}
    metric_only: ClassVar[bool] = False
    precisions: ClassVar[tuple[str, ...]] = ("float32",)
    cost: ClassVar[float] = 1.0
    family_params: ClassVar[Mapping[str, Mapping[str, Any]]] = {}
    hunt_family: ClassVar[str | None] = None
    score_description: ClassVar[str | None] = None
    #: Properties the runner reports itself instead of scheduling (api.no_crash, api.no_hang,
    #: api.no_raise, api.builds, api.fp_environment).
    runner_level: ClassVar[bool] = False

    def judge(self, batch: Any, target: Any) -> BatchOutcome:
        """``check(batch, target)`` with :data:`MEASURE` off, so that checks which read it
        skip their metrics; the verdicts and the worst violation's score are computed all
        the same (what the shrinker asks, thousands of times per counterexample)."""
        token = MEASURE.set(False)
        try:
            return self.check(batch, target)
        finally:
            MEASURE.reset(token)

    def violates(self, batch: Any, target: Any) -> bool:
        """``judge(batch, target).violations > 0``."""
        return self.judge(batch, target).violations > 0

    def failure_signature(self, case: Any, target: Any) -> dict[str, Any] | None:
        """How a one-case batch violates the claim, or None when the claim holds on it.

        The *failure signature* is a JSON-safe dict of scalars: the sub-claim that fails
        (which operation and endpoint, which component, which derivation of the ray...), the
        oracle's kind of the case and, for a claim about a ray that must hit, the exact
        crossing certificate (:func:`harness.oracle.crossing`). Two cases with equal
        signatures fail the same way. The shrinker accepts a step only if the smaller case
        has the original's signature, and the stored counterexamples are re-checked against
        theirs (docs/design.md section 7). It is :meth:`judge_signed`'s second half.
        """
        return self.judge_signed(case, target)[1]

    def judge_signed(self, case: Any, target: Any) -> tuple[BatchOutcome, dict[str, Any] | None]:
        """:meth:`judge` of a one-case batch and its :meth:`failure_signature`, from one
        check (the shrinker asks both of every candidate). This default names no sub-claim:
        ``{}`` when the case violates; the catalogue's properties override it."""
        outcome = self.judge(case, target)
        return outcome, ({} if outcome.violations else None)

    def applies_to(self, target: TargetInfo) -> bool:
        """Whether the property is about this target (default: by :attr:`level`)."""
        return target.builtin if self.level == "reference" else True

    def contract_reason(self, contract: Contract) -> str | None:
        """Why the property does not apply to a target with this contract (docs/design.md
        section 6.6), e.g. ``"contract: tmax none"``; None when it applies (default)."""
        return None

    def skip_reason(self, target: TargetInfo) -> str | None:
        """Why the property is skipped on ``target``, or None when it runs."""
        if not self.applies_to(target):
            if self.level == "reference":
                return (
                    f"{self.id} checks robustray's own routines; it applies only to the "
                    f"built-in robustray target, not {target.spec!r}"
                )
            return f"{self.id} does not apply to target {target.spec!r}"
        reason = self.contract_reason(contract_of(target))
        if reason is not None:
            return reason
        offered = target.capabilities or frozenset()  # None: not probed, nothing known
        missing = sorted(self.requires - offered)
        if missing:
            return (
                f"target {target.spec!r} lacks capability {', '.join(missing)} "
                f"(it offers: {', '.join(sorted(offered)) or 'nothing extra'})"
            )
        return None

    def check(self, batch: Any, target: Any) -> BatchOutcome:
        """Check the claim on every case of ``batch`` against ``target``."""
        raise NotImplementedError(f"{type(self).__name__} must implement check()")

    def describe_case(self, case: Any, target: Any) -> tuple[dict[str, Any], dict[str, Any]]:
        """(oracle answer, target answer) for a one-case batch, JSON-safe, floats as hex."""
        raise NotImplementedError(f"{type(self).__name__} must implement describe_case()")

    def hunt_strategy(self, prec: Any) -> Any:
        """A hypothesis strategy of one-case batches for hunting mode, or None (default)."""
        return None

    def hunt_family_strategy(self, prec: Any) -> Any:
        """The hypothesis strategy of one-case batches of :attr:`hunt_family` (default: the
        first of :attr:`families`) with this property's parameters for it: what a
        :meth:`hunt_strategy` usually returns."""
        from harness.families import FAMILIES

        name = self.hunt_family or self.families[0]
        return FAMILIES[name].strategy(self.family_params.get(name, {}), prec)

    def score(self, case: Any, target: Any) -> float:
        """Hunting score of a one-case batch: larger is worse (e.g. error / bound)."""
        raise NotImplementedError(f"{type(self).__name__} exposes no hunting score")

    def __repr__(self) -> str:
        return f"<Property {self.id}>"


class _RunnerProperty(Property):
    """A property the runner reports from what it sees of a target rather than from a check:
    worker deaths (api.no_crash, api.no_hang), the cases other checks found unanswered
    (api.no_raise, api.builds), the floating-point environment (api.fp_environment)."""

    level = "intersector"
    families = ()
    runner_level = True

    def check(self, batch: Any, target: Any) -> NoReturn:
        raise InvalidArgument(
            f"{self.id} is reported by the campaign runner from what the other checks see; it "
            "has no check() of its own: run any other property on the target to exercise it"
        )

    def describe_case(self, case: Any, target: Any) -> tuple[dict[str, Any], dict[str, Any]]:
        return self.check(case, target)  # raises the same explanation


class NoCrash(_RunnerProperty):
    id = "api.no_crash"
    claim = "The target never kills its process (segfault, abort, exit) on any input."
    metrics = {}


class NoHang(_RunnerProperty):
    id = "api.no_hang"
    claim = "The target answers every batch within the per-batch timeout."
    metrics = {}


class NoRaise(_RunnerProperty):
    """Reported from the rays whose ``intersect``/``occluded`` call raised, in any property's
    check (narrowed to the ray by bisection); those rays count for no other property."""

    id = "api.no_raise"
    claim = "The target's intersect() and occluded() answer every ray without raising."
    metrics = {}


class Builds(_RunnerProperty):
    """Reported from the scenes whose factory call raised, in any property's check, once the
    target built the one-triangle probe; their rays count for no other property."""

    id = "api.builds"
    claim = "The target's factory builds every scene it is given."
    metrics = {}


class FpEnvironment(_RunnerProperty):
    """Reported by the worker from :mod:`harness.targets.fpenv`: the cases answered by a
    target call (build, intersect, occluded) after which the floating-point environment
    differed from the harness's. The harness restores it before judging anything, so the
    other properties' verdicts on those cases stand."""

    id = "api.fp_environment"
    claim = (
        "No call into the target leaves the floating-point environment changed "
        "(flush-to-zero, denormals-are-zero, rounding mode, exception masks)."
    )
    metrics = {}


#: Registered properties by id.
REGISTRY: dict[str, Property] = {}


# A Property instance or subclass: register returns what it is given (a class decorator).
_P = TypeVar("_P", bound="Property | type[Property]")


def register(prop: _P) -> _P:
    """Register a property (an instance, or a class instantiated with no arguments).

    Usable as a class decorator. Ids are unique: registering an id twice is an error.
    """
    inst = prop() if isinstance(prop, type) else prop
    if not isinstance(inst, Property):
        raise InvalidArgument(f"prop={describe(prop)} must be a Property subclass or instance")
    for attr in ("id", "claim", "families", "level"):
        if not hasattr(inst, attr):
            raise InvalidArgument(f"property {type(inst).__name__} must define {attr!r}")
    if inst.level not in ("reference", "intersector"):
        raise InvalidArgument(
            f"{inst.id}: level={inst.level!r} must be 'reference' or 'intersector'"
        )
    if inst.id in REGISTRY:
        raise InvalidArgument(f"property id {inst.id!r} is already registered")
    REGISTRY[inst.id] = inst
    return prop  # the class for a class decorator, else the instance registered


def get_property(prop_id: str) -> Property:
    """The registered property ``prop_id``, or an error listing the known ids."""
    try:
        return REGISTRY[prop_id]
    except KeyError:
        known = ", ".join(sorted(REGISTRY)) or "none registered"
        raise InvalidArgument(f"property={prop_id!r} is not registered; known: {known}") from None


def unregister(prop_ids: Iterable[str]) -> None:
    """Remove properties (for tests that register toy properties)."""
    for pid in prop_ids:
        REGISTRY.pop(pid, None)


#: Properties the runner reports itself (never scheduled as tasks).
RUNNER_PROPERTIES: tuple[Property, ...] = (
    NoCrash(),
    NoHang(),
    NoRaise(),
    Builds(),
    FpEnvironment(),
)
for _p in RUNNER_PROPERTIES:
    register(_p)
