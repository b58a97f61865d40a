"""The base of the memory properties: every case replayed on robustray's classes, then
judged in two tiers.

``arena.*`` (:mod:`.reference_arena`) replays request sequences on
:mod:`robustray.memory`'s MemoryArena and ScratchBuffer, ``blocked.*``
(:mod:`.reference_blocked`) builds and reads BlockedArrays; both decide their claims with
:mod:`harness.oracle.memory`'s checks, which compare real addresses and exact integer offsets
(nothing here is rounded). The working precision enters as the float field of the structured
element type and the float allocations (both precisions run, as for every reference
property).

Memory cases hold integers only, so the generic shrinker has nothing to shrink: a
counterexample is the generated sequence itself, replayed exactly by ``describe_case``.
"""

from __future__ import annotations

import contextlib
import functools
import gc
from collections.abc import Iterator, Sequence
from typing import Any, ClassVar

import numpy as np

import harness.oracle.memory as omem
from harness.families.extra import KIND_INT, KIND_STRUCT, KIND_WORKING, structured_dtype
from harness.oracle.filters import exact_forced

from .metric import Metric
from .reference import Evaluation, ReferenceProperty

__all__ = ["ReplayedProperty", "collector_paused", "element_dtype"]


@functools.cache
def element_dtype(kind: int, prec) -> np.dtype:
    """The dtype of a family's element kind (raw requests and raw elements are bytes);
    cached, since building the structured dtype costs more than a whole allocation."""
    if kind == KIND_WORKING:
        return np.dtype(prec.dtype)
    if kind == KIND_STRUCT:
        return structured_dtype(prec)
    if kind == KIND_INT:
        return np.dtype(np.int64)
    return np.dtype(np.uint8)


class ReplayedProperty(ReferenceProperty):
    """A memory property: every case is replayed on robustray's classes, then judged.

    :meth:`replay` rebuilds case ``i`` of a batch and runs it. Two tiers judge the replays
    (:mod:`harness.oracle.memory`): :meth:`clear`, the filter, takes every replay of the
    batch at once and returns the cases it certifies free of violations (vectorised integer
    checks) with their metric values; :meth:`judge_replay`, the exact tier, takes one replay and
    returns every violation found there (the first one's message is the case's oracle
    answer) and its metric values. Cases the filter does not clear, and every case when
    the exact tier is forced (:func:`harness.oracle.force_exact`), are judged one by one;
    ``oracle.filter_failed`` is 1 for those. The answer shown for a case is its family
    arrays :attr:`answer_keys`.

    The properties of one :attr:`case_group` (the four ``arena.*``, the two ``blocked.*``)
    replay each case once for all of them (:meth:`check_group`): :meth:`replay_shared`
    records what every one of them reads, and each judges the same replays in turn, after
    adding what it alone needs (:meth:`extend`). The one property of a group that changes
    the allocator or array while it reads (:attr:`mutates`) judges last, so the others see
    the replay as it was made, as they do when each replays on its own.
    """

    cost = 4.0
    answer_keys: ClassVar[tuple[str, ...]]
    score_description = None  # an allocator invariant holds, or it does not
    #: Whether :meth:`extend` or the property's part of :meth:`replay_shared` changes the
    #: replayed allocator or array (at most one property of a group does).
    mutates: ClassVar[bool] = False

    def replay(self, arrays: dict[str, np.ndarray], i: int, prec, *, vectorised: bool) -> Any:
        """Case ``i`` of the batch's ``arrays`` rebuilt and run for this property alone
        (``vectorised``: its read-backs made with whole-array operations, as the filter's
        side does)."""
        rep = self.replay_shared((self,), arrays, i, prec, vectorised=vectorised)
        self.extend(rep)
        return rep

    @classmethod
    def replay_shared(
        cls,
        props: Sequence[ReplayedProperty],
        arrays: dict[str, np.ndarray],
        i: int,
        prec,
        *,
        vectorised: bool,
    ) -> Any:
        """Case ``i`` rebuilt and run once, recording what each of ``props`` (one case
        group, the one that :attr:`mutates` last) reads."""
        raise NotImplementedError(f"{cls.__name__} must implement replay_shared()")

    def extend(self, rep: Any) -> None:
        """Add to the replay ``rep`` what this property alone needs, once the properties
        before it in its group have judged it (default: nothing)."""

    def judge_replay(self, replayed: Any) -> tuple[list[omem.Violation], dict[str, float]]:
        """The violations found in one replayed case and the metric values measured there."""
        raise NotImplementedError(f"{type(self).__name__} must implement judge_replay()")

    def clear(self, replays: list[Any]) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """(N,) bool: the cases certified free of violations; and per metric its (N,) values
        (read where cleared)."""
        raise NotImplementedError(f"{type(self).__name__} must implement clear()")

    def evaluate(self, batch: Any) -> Evaluation:
        return self.evaluate_group([self], batch)[0]

    @classmethod
    def check_group(cls, props, batch, target):
        return cls.outcomes(props, lambda: cls.evaluate_group(props, batch))

    @classmethod
    def evaluate_group(cls, props: Sequence[ReplayedProperty], batch: Any) -> list[Evaluation]:
        """The evaluations of ``props`` (one case group) on ``batch``, from one replay of
        each case; each is what that property's own :meth:`evaluate` returns."""
        if sum(p.mutates for p in props) > 1:
            raise ValueError(
                f"properties={[p.id for p in props]} holds more than one property that "
                "changes its replays; check them in separate groups"
            )
        forced = exact_forced()
        n = batch.n_cases
        ordered = sorted(props, key=lambda p: p.mutates)  # stable: the mutating one last
        outs = {id(p): _Verdicts(n, p.metrics) for p in props}
        # Chunks bound the memory the replays hold (a BlockedArray case keeps several
        # arrays of its elements) while each batch check still spans hundreds of cases.
        with collector_paused():
            for lo in range(0, n, _CHUNK):
                replays = [
                    cls.replay_shared(ordered, batch.arrays, i, batch.prec, vectorised=not forced)
                    for i in range(lo, min(n, lo + _CHUNK))
                ]
                for p in ordered:
                    for rep in replays:
                        p.extend(rep)
                    p._decide_chunk(replays, forced, outs[id(p)], lo)
        return [outs[id(p)].evaluation(batch, p.answer_keys) for p in props]

    def decide(self, batch: Any, replays: list[Any], *, forced: bool) -> Evaluation:
        """The evaluation of ``batch`` from its ``replays`` (one per case, from
        :meth:`replay`): the filter first unless ``forced``, then the exact tier on every
        case the filter did not clear."""
        out = _Verdicts(len(replays), self.metrics)
        self._decide_chunk(replays, forced, out, 0)
        return out.evaluation(batch, self.answer_keys)

    def _decide_chunk(self, replays: list[Any], forced: bool, out: _Verdicts, lo: int) -> None:
        n = len(replays)
        if forced:
            cleared = np.zeros(n, dtype=bool)
        else:
            cleared, values = self.clear(replays)
            for k, v in values.items():
                out.values[k][lo : lo + n] = v
        out.cleared[lo : lo + n] = cleared
        for i in np.flatnonzero(~cleared).tolist():
            found, measured = self.judge_replay(replays[i])
            if found:
                out.violated[lo + i] = True
                out.first[lo + i] = found[0].message
                out.kinds[lo + i] = "+".join(sorted({v.kind for v in found}))
            for k, v in measured.items():
                out.values[k][lo + i] = v


#: Cases replayed and judged together by a memory property.
_CHUNK = 256


@contextlib.contextmanager
def collector_paused() -> Iterator[None]:
    """Python's cyclic garbage collector off for the block, then as it was.

    A chunk of arena replays makes some 30,000 small objects (views, tuples, lists, states).
    Reference counting frees every one of them (none is part of a cycle), but making them
    triggers collections that traverse every one that is still alive: about a tenth of the
    ``arena.*`` group's time. Any cycle made meanwhile is collected once the collector is
    back on.
    """
    was_on = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if was_on:
            gc.enable()


class _Verdicts:
    """What a memory property has found so far on the N cases of a batch."""

    def __init__(self, n: int, metrics: dict[str, str]) -> None:
        self.violated = np.zeros(n, dtype=bool)
        self.cleared = np.zeros(n, dtype=bool)
        self.first = np.full(n, "", dtype=object)
        self.kinds = np.full(n, None, dtype=object)
        self.values = {k: np.zeros(n, dtype=np.float64) for k in metrics}

    def evaluation(self, batch: Any, answer_keys: tuple[str, ...]) -> Evaluation:
        metrics = {k: Metric.of(v) for k, v in self.values.items()}
        metrics["oracle.filter_failed"] = Metric.of((~self.cleared).astype(np.int64))
        return Evaluation(
            violated=self.violated,
            metrics=metrics,
            oracle={"first_violation": self.first},
            answer={k: batch.arrays[k] for k in answer_keys},
            # the kinds of violation found (overlap, alignment, clobbered, accounting, ...)
            signature={"violation_kinds": self.kinds},
        )
