"""The base of the reference-level properties: :class:`ReferenceProperty` and its helpers.

A reference property checks robustray's own routines (so it applies only to the built-in
target) and decides its claim exactly (:mod:`harness.oracle`). It computes an
:class:`Evaluation` of a batch (per-case verdicts, metrics, and the values that
:meth:`~harness.properties.base.Property.describe_case` shows), and the base turns it into a
:class:`~harness.properties.base.BatchOutcome`. The catalogue modules
(:mod:`.reference_numeric`, :mod:`.reference_shapes`, :mod:`.reference_sphere`,
:mod:`.reference_transform`, :mod:`.reference_memory`) define the properties and register them with
:func:`register_reference`.

Variants. Where robustray keeps a faithful pbrt routine and a corrected one because pbrt is
not conservative (docs/findings.md), the property class takes ``variant="faithful"``
(default, registered under the stable id) or ``variant="corrected"`` (id suffixed
``.corrected``, registered beside the faithful one). The faithful property then *fails*
in a campaign with the documented counterexample, a finding about pbrt, not a bug of the
harness, and the corrected one holds.

Exact readings. :func:`exact_or_none` converts floats to exact rationals (``gmpy2.mpq``,
None where a value is not finite) and :func:`exact_ratio` reads an exact quotient as a
float64 metric value, rounded once.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from contextvars import ContextVar
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np
from gmpy2 import mpq

from harness.oracle import collect_results, filter_failed
from harness.oracle.exact import float_quotient as exact_quotient
from harness.oracle.exact import mpq_array
from harness.targets import TargetInfo

from .base import MEASURE, BatchOutcome, Metric, Property, first_signature, register

__all__ = [
    "DETAIL",
    "Evaluation",
    "ReferenceProperty",
    "exact_or_none",
    "exact_quotient",
    "exact_ratio",
    "int_ratio",
    "jsonable",
    "register_reference",
]

_VARIANTS = ("faithful", "corrected")

#: False while :meth:`ReferenceProperty.check` runs: an evaluation may then leave out the
#: per-case ``oracle`` and ``answer`` values that only :meth:`ReferenceProperty.describe_case`
#: shows (the exact t of every row, say), which can cost more than the verdicts.
DETAIL: ContextVar[bool] = ContextVar("robustray_detail", default=True)
_MPQ = type(mpq(0))


@dataclass
class Evaluation:
    """What a reference property found on a batch of N cases.

    ``violated`` and ``undecided`` are (N,) bool; ``metrics`` name -> Metric; ``oracle`` and
    ``answer`` name -> (N, ...) arrays (float, int, bool or object arrays of mpq / None) of the
    exact answer and of robustray's answer, shown for one case by ``describe_case``;
    ``score`` (N,) float64 ranks the violations (:attr:`Property.score_description`; NaN
    where a case has none), or None for a claim without a magnitude; ``signature`` name ->
    (N,) columns of the failure signature
    (:meth:`~harness.properties.base.Property.failure_signature`: str, int or bool per
    violated case, None where a column says nothing).
    """

    violated: np.ndarray
    undecided: np.ndarray | None = None
    metrics: dict[str, Metric] = field(default_factory=dict)
    oracle: dict[str, Any] = field(default_factory=dict)
    answer: dict[str, Any] = field(default_factory=dict)
    score: np.ndarray | None = None
    signature: dict[str, Any] = field(default_factory=dict)


def _json_value(x: Any) -> Any:
    if x is None:
        return None
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (int, np.integer)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        return float(x).hex()
    if isinstance(x, _MPQ):
        try:
            approx = float(x).hex()
        except OverflowError:
            approx = "inf" if x > 0 else "-inf"
        return {"exact": f"{x.numerator}/{x.denominator}", "nearest_float64": approx}
    if isinstance(x, str):
        return x
    if isinstance(x, np.ndarray):
        return (
            [_json_value(v) for v in x.tolist()]
            if x.dtype != object
            else [_json_value(v) for v in x.ravel()]
        )
    if isinstance(x, (list, tuple)):
        return [_json_value(v) for v in x]
    return str(x)


def jsonable(values: Mapping[str, Any], index: int) -> dict[str, Any]:
    """Case ``index`` of per-case arrays, JSON-safe: floats as ``float.hex()``, mpq as p/q."""
    out = {}
    for k, a in values.items():
        arr = np.asarray(a, dtype=object) if not isinstance(a, np.ndarray) else a
        out[k] = _json_value(arr[index]) if arr.ndim else _json_value(arr[()])
    return out


class ReferenceProperty(Property):
    """Base of the reference-level properties: robustray's own routines, built-in target only.

    Subclasses implement :meth:`evaluate`. ``variant`` selects the faithful pbrt routine
    (default) or robustray's corrected one where both exist (:attr:`has_corrected`).
    """

    level = "reference"
    precisions: ClassVar[tuple[str, ...]] = ("float32", "float64")
    has_corrected: ClassVar[bool] = False
    base_id: ClassVar[str]

    def __init__(self, variant: str = "faithful") -> None:
        if variant not in _VARIANTS or (variant == "corrected" and not self.has_corrected):
            allowed = _VARIANTS if self.has_corrected else ("faithful",)
            raise ValueError(f"variant={variant!r} must be one of {allowed} for {self.base_id}")
        self.variant = variant
        self.id = self.base_id if variant == "faithful" else f"{self.base_id}.corrected"

    def applies_to(self, target: TargetInfo) -> bool:
        return target.builtin

    def evaluate(self, batch: Any) -> Evaluation:
        """The routine's answers on ``batch`` judged against the oracle, case by case."""
        raise NotImplementedError(f"{type(self).__name__} must implement evaluate()")

    def check(self, batch: Any, target: Any) -> BatchOutcome:
        token = DETAIL.set(False)
        try:
            with collect_results() as asked:
                ev = self.evaluate(batch)
        finally:
            DETAIL.reset(token)
        if asked:
            # Every filtered oracle question of the check (docs/design.md section 3), unless
            # the property reports its own: 1 per case the filter sent to the exact tier.
            ev.metrics.setdefault("oracle.filter_failed", Metric.of(filter_failed(asked)))
        return BatchOutcome.from_mask(ev.violated, ev.undecided, ev.metrics, ev.score)

    def judge_signed(self, case: Any, target: Any) -> tuple[BatchOutcome, dict[str, Any] | None]:
        """One :meth:`evaluate` (metrics off): the outcome and case 0's signature columns."""
        token = MEASURE.set(False)
        try:
            ev = self.evaluate(case)
        finally:
            MEASURE.reset(token)
        outcome = BatchOutcome.from_mask(ev.violated, ev.undecided, ev.metrics, ev.score)
        violated = bool(np.asarray(ev.violated).ravel()[0])
        fill = "must fill Evaluation.signature for every violated case"
        return outcome, first_signature(self.id, violated, ev.signature, fill)

    def describe_case(self, case: Any, target: Any) -> tuple[dict, dict]:
        ev = self.evaluate(case)
        oracle = {"violated": bool(np.asarray(ev.violated).ravel()[0]), **jsonable(ev.oracle, 0)}
        return oracle, {"variant": self.variant, **jsonable(ev.answer, 0)}


def register_reference(*classes: type[ReferenceProperty]) -> None:
    """Register the faithful property of each class and, beside it, the corrected one where
    the class has one: a campaign shows both, so a reader sees the defect and its fix side
    by side."""
    for cls in classes:
        register(cls())
        if cls.has_corrected:
            register(cls("corrected"))


def exact_or_none(a: np.ndarray) -> np.ndarray:
    """Object array of exact mpq values; non-finite entries become None."""
    a = np.asarray(a)
    out = np.full(a.shape, None, dtype=object)
    fin = np.isfinite(a)
    if fin.any():
        out[fin] = mpq_array(a[fin])
    return out


def int_ratio(a: int, b: int) -> float:
    """``a / b`` of integers (``a >= 0``) rounded once: 0 or inf for ``b == 0``, +-inf past
    the float64 range (Python's int true division rounds correctly)."""
    if b == 0:
        return math.inf if a else 0.0
    try:
        return a / b
    except OverflowError:
        return math.inf if b > 0 else -math.inf


def exact_ratio(num: np.ndarray, den: np.ndarray) -> np.ndarray:
    """:func:`exact_quotient` elementwise over object arrays; NaN where either is None."""
    out = np.full(num.shape, np.nan)
    for i, (a, b) in enumerate(zip(num.tolist(), den.tolist(), strict=True)):
        if a is not None and b is not None:
            out[i] = exact_quotient(a, b)
    return out
