"""The shrink phase of a campaign: which violations are shrunk, and each job's share of one
wall budget (docs/design.md section 7.2).

:func:`shrink_selection` picks the first violation of the first ``counterexamples_per_task``
violating batches of each task, and the worst violation of each (property, target) row by
the property's score, over every batch of every task, shrunk keeping its score. Shrinking
itself (:mod:`.shrink`) runs in workers; :class:`ShrinkQueue` orders the jobs and gives each
one, as it starts, its share of the time left of the phase's budget
(:attr:`~.spec.CampaignSpec.shrink_phase_budget`). A job stopped by its share stores its
best-so-far case, marked ``shrunk_partially``.
"""

from __future__ import annotations

import time
from collections import deque
from pathlib import Path
from typing import Any

from harness.properties import REGISTRY
from harness.results import read_json

from .counterexamples import case_key, counterexample_name, cx_job, needs_shrinking
from .summary import Entry, kept_score, worst_violation

__all__ = ["ShrinkQueue", "shrink_selection"]

#: A shrink job by its counterexample file name.
_Jobs = dict[str, dict[str, Any]]


def shrink_selection(
    entries: list[Entry], records: dict[str, dict[str, Any]], per_task: int, directory: Path
) -> tuple[_Jobs, _Jobs]:
    """The shrink jobs (first, worst) of the rows ``entries`` whose counterexample is not
    stored in ``directory`` yet (:func:`~.counterexamples.needs_shrinking`); a worst
    violation is left out when the stored first counterexample of the same case kept its
    score (that file is the worst too)."""
    # One pass over the records: the violating batches of each task, in batch order.
    violating: dict[tuple[str, str, str, str], list[dict[str, Any]]] = {}
    for r in records.values():
        if r["kind"] == "batch" and r["outcome"]["failures"]:
            task = (r["property"], r["target"], r["family"], r["precision"])
            violating.setdefault(task, []).append(r)
    firsts: _Jobs = {}
    worsts: _Jobs = {}
    for e in entries:
        if e.status is not None or e.prop not in REGISTRY or REGISTRY[e.prop].runner_level:
            continue
        if REGISTRY[e.prop].metric_only:
            continue
        for fam, prec, _, _ in e.tasks:
            recs = sorted(
                violating.get((e.prop, e.target, fam, prec), []), key=lambda r: r["batch"]
            )
            for r in recs[:per_task]:
                index = r["outcome"]["failures"][0]
                name = counterexample_name(e.prop, e.target, fam, prec, r["batch"], index)
                if needs_shrinking(directory / name):
                    firsts[name] = cx_job(r, index)
        found = worst_violation(e, records)
        if found is not None:
            r, w = found
            where = (e.prop, e.target, r["family"], r["precision"], r["batch"], w.index)
            name = counterexample_name(*where, "worst")
            first = directory / counterexample_name(*where)
            if not needs_shrinking(directory / name) or (
                first.exists() and kept_score(read_json(first))
            ):
                continue  # stored, or a stored first that is the worst too
            worsts[name] = {**cx_job(r, w.index), "role": "worst", "keep_score": True}
    return firsts, worsts


class ShrinkQueue:
    """The shrink jobs of a phase: those not started yet, those running, and the worst
    violations that wait for the first counterexample of the same case.

    A worst violation that is also the first of its task waits for that shrink: when it kept
    its score, the first is the worst too (build_summary names it so) and is not shrunk
    again (:meth:`first_stored`).
    """

    def __init__(
        self, firsts: _Jobs, worsts: _Jobs, *, budget: float, shrink_time: float, workers: int
    ):
        self.worsts = worsts
        self.shrink_time = shrink_time
        self.workers = workers
        self.pending: _Jobs = {}  # started on a worker, not yet answered
        self.ready: deque[tuple[str, dict[str, Any], bool]] = deque()  # not started yet
        self.waiting: dict[str, str] = {}  # a first's name -> the worst that waits for it
        #: Why a job's shrinking failed, by name: it is stored unshrunk, and shrunk on resume.
        self.failed: dict[str, str] = {}
        # One wall budget for the whole phase, shared by every job on every worker.
        self.deadline = time.monotonic() + budget
        self.started: dict[str, float] = {}
        # Seconds of each answered job outside its shrink loop (regenerating the batch,
        # judging and describing the original and the shrunk case, the round trip): the
        # share of a job is its shrink loop's limit, so this cost is set aside for it.
        self.fixed_costs: list[float] = []
        first_of = {case_key(job): name for name, job in firsts.items()}
        for name, job in firsts.items():
            self.queue(name, job, True)
        for name, job in worsts.items():
            key = case_key(job)
            if key in first_of:
                self.waiting[first_of[key]] = name
            else:
                self.queue(name, job, True)

    def queue(self, name: str, job: dict[str, Any], shrink: bool) -> None:
        """Queue a job: shrink it, or (``shrink=False``) only describe it."""
        self.ready.append((name, job, shrink))

    def share(self) -> float:
        """The shrink loop's time limit of a job starting now: the workers' time left
        before the deadline split evenly over the jobs not finished (started ones hold
        a worker each), less a job's measured fixed cost, at most ``shrink_time`` and
        never past the deadline. A job that reaches its fixpoint early leaves its unused
        time to the jobs that start after it."""
        left = self.deadline - time.monotonic()
        jobs = len(self.ready) + len(self.pending) + len(self.waiting)
        fixed = sum(self.fixed_costs) / len(self.fixed_costs) if self.fixed_costs else 0.0
        even = left * self.workers / max(jobs, 1)
        return max(0.0, min(self.shrink_time, left - fixed, even - fixed))

    def start(self) -> tuple[str, dict[str, Any], bool, float]:
        """The next job to start (name, job, shrink, its share of time), now running."""
        t = self.share()
        name, job, shrink = self.ready.popleft()
        self.pending[name] = job
        self.started[name] = time.monotonic()
        return name, job, shrink, t

    def answered(self, name: str, stats: dict[str, Any] | None) -> dict[str, Any]:
        """The job ``name`` answered (with its shrink statistics when it shrank); its job."""
        if stats is not None:
            took = time.monotonic() - self.started[name]
            self.fixed_costs.append(max(0.0, took - stats["elapsed"]))
        return self.pending.pop(name)

    def first_stored(self, name: str, kept: bool) -> None:
        """The counterexample ``name`` is stored: a worst violation that waits for it runs
        now, unless the first kept its score (``kept``) and so is the worst too."""
        if name in self.waiting:
            worst = self.waiting.pop(name)
            if not kept:
                self.queue(worst, self.worsts[worst], True)

    def done(self) -> bool:
        """Every job has answered."""
        return not self.pending and not self.ready
