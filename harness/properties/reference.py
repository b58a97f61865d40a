"""The base of the reference-level properties: :class:`ReferenceProperty` and its helpers.

A reference property checks robustray's own routines (so it applies only to the built-in
target) and decides its claim exactly (:mod:`harness.oracle`). It computes an
:class:`Evaluation` of a batch (per-case verdicts, metrics, and the values that
:meth:`~harness.properties.base.Property.describe_case` shows), and the base turns it into a
:class:`~harness.properties.outcome.BatchOutcome`. The catalogue modules
(:mod:`.reference_numeric`, :mod:`.reference_arena`, :mod:`.reference_blocked`,
:mod:`.reference_box`, :mod:`.reference_triangle`, :mod:`.reference_edge_sign`,
:mod:`.reference_offset`, :mod:`.reference_sphere`, :mod:`.reference_transform`) define the
properties and register them with :func:`register_reference`. Each property runs in both
precisions and reports the oracle's filter-failure rate as the metric
``oracle.filter_failed`` (1 per case the float filter sent to the exact tier) where a
filtered oracle is used.

The shape properties (box, triangle, offsetting and spawning, sphere) call robustray's
routines through their modules at call time
(``robustray.shapes.triangle.intersect_triangle`` ...), and the kernels resolve their step
functions (``_watertight.delta_t``, ``_enlargement``, ``_offset`` ...) at call time, so the
planted bugs of ``tests/quality`` (monkeypatched step functions) are what these checks see.

Variants. Where robustray keeps a faithful pbrt routine and a corrected one because pbrt is
not conservative (docs/findings.md), the property class takes ``variant="faithful"``
(default, registered under the stable id) or ``variant="corrected"`` (id suffixed
``.corrected``, registered beside the faithful one). The faithful property then *fails*
in a campaign with the documented counterexample, a finding about pbrt, not a bug of the
harness, and the corrected one holds.

Exact readings. :func:`exact_or_none` converts floats to exact rationals (``gmpy2.mpq``,
None where a value is not finite) and :func:`exact_ratio` reads an exact quotient as a
float64 metric value, rounded once; :func:`width_ulps` counts the floats of an interval.

Scene batches. :func:`batch_rays` and :func:`face_vertices` give a batch's rays and a face's
vertices row by row (one row per ray), :func:`filter_metric` the ``oracle.filter_failed``
metric of the oracle results a check asked; :data:`FILTER_FAILED_PER_CASE` and
:func:`filter_failed_per` word its description in the properties' ``metrics``, as
:func:`violated_per` words that of a ``violated.<part>`` metric.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from contextvars import ContextVar
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np
from gmpy2 import mpq

from harness.oracle import collect_results, filter_failed, ray_triangle
from harness.oracle.exact import float_quotient as exact_quotient
from harness.oracle.exact import mpq_array
from harness.targets import TargetInfo
from robustray.floats import ulp_distance
from robustray.shapes.triangle import TriangleHits, intersect_triangle

from .base import MEASURE, Property, register
from .metric import Metric
from .outcome import BatchOutcome, Judged, first_signature, judged_cases

__all__ = [
    "DETAIL",
    "FILTER_FAILED_PER_CASE",
    "Evaluation",
    "FaceStack",
    "ReferenceProperty",
    "batch_rays",
    "exact_or_none",
    "exact_quotient",
    "exact_ratio",
    "face_vertices",
    "filter_failed_per",
    "questions_sent",
    "filter_metric",
    "finite_or_zero",
    "int_ratio",
    "jsonable",
    "register_reference",
    "violated_per",
    "width_ulps",
]

_VARIANTS = ("faithful", "corrected")

#: False while :meth:`ReferenceProperty.check` runs: an evaluation may then leave out the
#: per-case ``oracle`` and ``answer`` values that only :meth:`ReferenceProperty.describe_case`
#: shows (the exact t of every row, say), which can cost more than the verdicts.
DETAIL: ContextVar[bool] = ContextVar("robustray_detail", default=True)

#: What a reference property's evaluate() owes every violated case.
_FILL = "must fill Evaluation.signature for every violated case"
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
        return self.outcomes([self], lambda: [self.evaluate(batch)])[0]

    @staticmethod
    def outcomes(
        props: Sequence[ReferenceProperty], evaluate: Callable[[], list[Evaluation]]
    ) -> list[BatchOutcome]:
        """The outcomes of ``evaluate()``'s evaluations (one per property of ``props``),
        evaluated without per-case detail. The oracle questions asked are counted into
        ``oracle.filter_failed`` only when one property asked them all; properties checked
        together (:meth:`~.base.Property.check_group`) report their own."""
        token = DETAIL.set(False)
        try:
            with collect_results() as asked:
                evs = evaluate()
        finally:
            DETAIL.reset(token)
        out = []
        for ev in evs:
            if asked and len(props) == 1:
                # Every filtered oracle question of the check (docs/design.md section 3),
                # unless the property reports its own: 1 per case the filter sent exact.
                ev.metrics.setdefault("oracle.filter_failed", filter_metric(*asked))
            out.append(BatchOutcome.from_mask(ev.violated, ev.undecided, ev.metrics, ev.score))
        return out

    def _judged(self, batch: Any) -> Evaluation:
        """:meth:`evaluate` with the metrics and the per-case oracle detail off."""
        measure, detail = MEASURE.set(False), DETAIL.set(False)
        try:
            return self.evaluate(batch)
        finally:
            DETAIL.reset(detail)
            MEASURE.reset(measure)

    def judge_signed(self, case: Any, target: Any) -> tuple[BatchOutcome, dict[str, Any] | None]:
        """One :meth:`evaluate` (metrics off): the outcome and case 0's signature columns."""
        ev = self._judged(case)
        outcome = BatchOutcome.from_mask(ev.violated, ev.undecided, ev.metrics, ev.score)
        violated = bool(np.asarray(ev.violated).ravel()[0])
        return outcome, first_signature(self.id, violated, ev.signature, _FILL)

    def judge_cases(self, batch: Any, target: Any) -> list[Judged]:
        ev = self._judged(batch)
        return judged_cases(self.id, ev.violated, ev.score, ev.signature, _FILL)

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


def width_ulps(low: np.ndarray, high: np.ndarray) -> np.ndarray:
    """Floats from low to high (float64 counts; NaN where an endpoint is NaN)."""
    bad = np.isnan(low) | np.isnan(high)
    lo = np.where(bad, 0, low).astype(low.dtype)
    hi = np.where(bad, 0, high).astype(high.dtype)
    d = np.asarray(ulp_distance(lo, hi)).astype(np.float64)
    return np.where(bad, np.nan, d)


def finite_or_zero(a: np.ndarray) -> np.ndarray:
    """float64 copy of ``a`` with non-finite entries 0: a filter's input, on rows it never
    decides."""
    a = np.asarray(a, dtype=np.float64).ravel()
    return np.where(np.isfinite(a), a, 0.0)


#: The description of ``oracle.filter_failed`` where the check asks a filtered oracle once per
#: case (:func:`filter_metric`).
FILTER_FAILED_PER_CASE = "1 where the float filter sent the case to the exact tier"


def filter_failed_per(what: str, by: str = "float", to: str = "the exact tier") -> str:
    """The description of an ``oracle.filter_failed`` metric counted per ``what`` rather than
    per case (``"judged hit whose verdict and readings"``, say): 1 per such one that the ``by``
    filter (float, double-double, float64 range) left to the exact tier ``to`` (mpq, mpmath)."""
    return f"1 per {what} the {by} filter left to {to}"


def violated_per(part: str) -> str:
    """The description of the ``violated.<part>`` metrics of a property that judges several
    parts (kernel variants, edge forms) of each case, each part on its own."""
    return f"1 where the claim fails for that {part}"


def filter_metric(*results: Any) -> Metric:
    """``oracle.filter_failed`` of the oracle results a check asked: 1 per case the float
    filter sent to the exact tier. The results are concatenated (a check may ask several
    questions per case), so the metric names no worst case."""
    return Metric.of(filter_failed(list(results)), per_case=False)


def questions_sent(parts: list[np.ndarray]) -> Metric:
    """``oracle.filter_failed.*`` over the oracle questions of several calls: 1 per question
    (one bool array per call) that went to the exact tier. The questions are no cases of the
    batch, so the metric names no worst case."""
    return Metric.of(np.concatenate(parts).astype(np.int64), per_case=False)


def batch_rays(batch: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A scene batch's rays, one row per ray: origins (N, 3), directions (N, 3), tmax (N,)."""
    n = batch.n_cases
    return (batch.origins.reshape(n, 3), batch.directions.reshape(n, 3), batch.tmax.reshape(n))


def face_vertices(batch: Any, f: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Face f's vertices for every ray, (N, 3) each."""
    r = batch.rays_per_scene
    tri = batch.vertices[:, batch.faces[f]]  # (S, 3, 3)
    rep = np.repeat(tri, r, axis=0)
    return rep[:, 0], rep[:, 1], rep[:, 2]


@dataclass(frozen=True)
class FaceStack:
    """Every face of a scene batch against every ray, as one set of rows: face ``f``'s rows
    are ``[f n, (f + 1) n)`` (:meth:`face`), row ``f n + i`` ray ``i`` against face ``f``.

    The kernel, the oracle and the judgement are row by row, so one call on the stack gives
    each face's rows what a call per face gives them, at one call's fixed cost: the
    ``vertex`` family's fans have 6 faces, the ``edge`` family's pairs 2."""

    n: int
    faces: int
    o: np.ndarray
    d: np.ndarray
    tm: np.ndarray
    p0: np.ndarray
    p1: np.ndarray
    p2: np.ndarray

    @classmethod
    def of(cls, batch: Any) -> FaceStack:
        """The stack of a scene batch: its rays repeated once per face, beside each face's
        vertices for every ray."""
        o, d, tm = batch_rays(batch)
        faces = batch.faces.shape[0]
        verts = [face_vertices(batch, f) for f in range(faces)]
        p0, p1, p2 = (np.concatenate([v[k] for v in verts]) for k in range(3))
        rep = (np.tile(x, (faces, 1)) for x in (o, d))
        return cls(batch.n_cases, faces, *rep, np.tile(tm, faces), p0, p1, p2)

    def face(self, f: int) -> slice:
        """Face ``f``'s rows."""
        return slice(f * self.n, (f + 1) * self.n)

    def hits(self, edge_form: str, prec: Any) -> TriangleHits:
        """robustray's watertight test of every row."""
        return intersect_triangle(
            self.o, self.d, self.tm, self.p0, self.p1, self.p2, edge_form=edge_form, prec=prec
        )

    def oracle(self, prec: Any) -> Any:
        """The exact answer of every row (:func:`harness.oracle.ray_triangle`)."""
        return ray_triangle(self.o, self.d, self.p0, self.p1, self.p2, self.tm, prec=prec)
