"""What a property check found on a batch: :class:`BatchOutcome` and its parts.

A :class:`BatchOutcome` counts the cases of one batch that held, were violated, undecided or
convention events, keeps the first violating indices, the worst violation (:class:`Worst`),
the cases the target gave no answer for (:class:`Unanswered`) and the check's metrics
(:class:`~harness.properties.metric.Metric`). The campaign runner merges the outcomes of every
batch; merging does not depend on the order batches finish in (counts are integers, the worst
violation is chosen by score with ties to the smaller case index). A violation is described by
its *failure signature* (:func:`failed_labels`, :func:`signature_of`, :func:`first_signature`;
:meth:`Property.failure_signature <harness.properties.base.Property.failure_signature>`).

Scores
------
Every property that can fail ranks its violations by a per-case score, larger is worse
(:attr:`Property.score_description <harness.properties.base.Property.score_description>` says
what it measures: an error over its tolerance, a bound ratio, a depth behind the origin). The
runner stores the first violation of a task and, beside it, the worst one over all the batches
of the property and target (docs/design.md section 7.2). A claim without a magnitude (a hit on
a degenerate face, two calls that answer differently) scores nothing: its violations rank
equally, and the first one is also the worst.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np

from robustray.errors import InvalidArgument, describe

from .metric import Metric, json_float

__all__ = [
    "MAX_FAILURES",
    "UNANSWERED_KINDS",
    "BatchOutcome",
    "Judged",
    "Unanswered",
    "Worst",
    "failed_labels",
    "first_signature",
    "judged_cases",
    "signature_of",
]

#: How many violating case indices a :class:`BatchOutcome` keeps (the first ones, ascending).
MAX_FAILURES = 16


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
            "score_decimal": json_float(self.score),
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
            metrics={k: m.remap(indices) for k, m in self.metrics.items()},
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


class Judged(NamedTuple):
    """One case's verdict as the shrinker asks for it: whether it violates the claim, its
    score (None where the property gives none) and its failure signature (None where the
    claim holds)."""

    violated: bool
    score: float | None
    signature: dict[str, Any] | None


def _violation_signature(
    prop_id: str, columns: Mapping[str, Any], i: int, fill: str
) -> dict[str, Any]:
    sig = signature_of(columns, i)
    if not sig:
        raise RuntimeError(
            f"{prop_id} flagged a violation without a failure signature; its evaluate() {fill}"
        )
    return sig


def first_signature(
    prop_id: str, violated: bool, columns: Mapping[str, Any], fill: str
) -> dict[str, Any] | None:
    """Case 0's failure signature from the signature ``columns`` (:func:`signature_of`), None
    when case 0 holds; a violation without one is the property's bug (``fill`` says how its
    evaluation must record one)."""
    return _violation_signature(prop_id, columns, 0, fill) if violated else None


def judged_cases(
    prop_id: str,
    violated: object,
    score: object | None,
    columns: Mapping[str, Any],
    fill: str,
) -> list[Judged]:
    """Every case's :class:`Judged` from an evaluation's per-case ``violated`` flags,
    ``score`` (NaN where a case has none; None: no case has one) and signature ``columns``,
    as :func:`first_signature` and a one-case outcome's worst violation would give them."""
    v = np.asarray(violated, dtype=bool).ravel()
    s = None if score is None else np.asarray(score, dtype=np.float64).ravel()
    out = []
    for i, bad in enumerate(v.tolist()):
        if not bad:
            out.append(Judged(False, None, None))
            continue
        si = None if s is None or math.isnan(s[i]) else float(s[i])
        out.append(Judged(True, si, _violation_signature(prop_id, columns, i, fill)))
    return out
