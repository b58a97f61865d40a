"""The campaign runner: plan, run batches in isolated workers, narrow deaths, shrink, summarise.

Flow of :func:`run_campaign`:

1. import the catalogue and plugins; open (or resume) the results directory;
2. load every target in a worker (a crash or TargetUnusable there makes it unusable: exit 3);
3. plan (property, target, family, precision) tasks; the property's case count is split
   evenly over its tasks; each task is cut into seeded batches (:func:`spec.batch_seed`);
4. run every batch not already in results.jsonl, round-robin over tasks so a time budget
   leaves every property some cases; before a batch is sent its description is written to
   ``inflight/``; when a worker dies or overruns ``batch_timeout``, the batch is bisected over
   ``batch.take(...)`` in fresh workers down to the rays that kill it (at most
   ``max_crash_rays`` per batch; the rest of a still-dying part is recorded as unresolved),
   the parts that survive still count for the property, and each killing ray is stored as an
   ``api.no_crash`` / ``api.no_hang`` counterexample;
5. store an ``api.fp_environment`` counterexample per target whose calls changed the
   floating-point environment (the first such case, in batch order), then shrink the first
   violation of the first ``counterexamples_per_task`` violating batches of each task (in a
   worker, so a crash while shrinking is contained) and store it; beside them, the worst
   violation of each (property, target) row by the property's score, over every batch of
   every task: regenerated from its batch's seed and shrunk keeping its score
   (docs/design.md section 7.2). The shrink jobs run on every worker within one shared wall
   budget (:attr:`~.spec.CampaignSpec.shrink_phase_budget`): a job starting gets its share
   of the time left, and one stopped by it stores its best-so-far case, marked
   ``shrunk_partially``;
6. with ``hunt``, run hypothesis-guided hunting for properties with a score;
7. run every stored counterexample again on the built-in targets and record which answer it
   bit for bit the same way (same_answers.json, :mod:`.sameanswers`);
8. write summary.json from the stored records.

The time budget applies to the current run: on resume it starts again.

Two details of step 2 and step 4. A target whose worker dies or hangs on the one-triangle
probe (after it imported) is not unusable: the probe scene is stored as its ``api.no_crash``
/ ``api.no_hang`` counterexample, as a ray that kills it later in the run would be, and its
other properties are not run. The batch plan is generated as the run goes
(:meth:`_Run.batch_jobs`), so the runner's memory does not grow with ``--cases``.

One run per results directory (the store's lock), at most :func:`~.spec.max_workers` local
workers, and the throughput measurement (:meth:`CampaignResult.measure_throughput`) within
the run's limits: at most ``batch_timeout`` per target, and at most the time budget when
there is one.
"""

from __future__ import annotations

import hashlib
import math
import re
import shlex
import sys
import time
from collections import Counter, deque
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from harness.exitcodes import ERR, exit_code
from harness.properties import (
    MAX_FAILURES,
    REGISTRY,
    UNANSWERED_KINDS,
    BatchOutcome,
    Property,
    TargetInfo,
    get_property,
)
from harness.results import ResultsError, read_json
from harness.targets import BUILTIN_TARGETS

from .environment import environment
from .errors import ResultsNotWritable
from .jsonio import decimal_view
from .pool import Event, Pool
from .progress import Progress
from .registry import (
    case_granularity,
    check_family_kinds,
    get_family,
    import_plugins,
    precision_named,
)
from .sameanswers import BUILTINS
from .spec import CampaignSpec, batch_key, batch_seed, cpu_count, max_workers
from .store import FORMAT_VERSION, ResultsStore
from .summary import Entry, build_summary, kept_score, worst_violation

__all__ = [
    "PROBE_PROPERTY",
    "CampaignResult",
    "Executor",
    "counterexample_name",
    "replay_command",
    "run_campaign",
]

#: Builds the job runner of a campaign from (spec, worker log directory); None is the local Pool.
Executor = Callable[[CampaignSpec, Path], Any]


@dataclass
class CampaignResult:
    """What a campaign run produced."""

    root: Path
    summary: dict[str, Any]
    exit_code: int
    resumed: bool
    unusable: dict[str, str] = field(default_factory=dict)
    spec: CampaignSpec | None = None
    #: Targets whose throughput the report can show: those that loaded and passed the probe.
    measurable: list[str] = field(default_factory=list)
    #: Why the run stopped early, when a write to the results directory failed.
    write_error: str | None = None

    def measure_throughput(self, log: Callable[[str], None] | None = None) -> None:
        """Measure the throughput of :attr:`measurable` into throughput.json (targets already
        stored are skipped), each within the run's limits (module docs); nothing after a
        failed write (the directory cannot take it either)."""
        from .throughput import record

        if self.write_error is not None:
            return
        spec = self.spec or CampaignSpec()
        timeout = spec.batch_timeout
        if spec.budget is not None:
            timeout = min(timeout, spec.budget)
        record(
            self.root,
            self.measurable,
            plugins=spec.plugins,
            timeout=timeout,
            log=_stderr_log if log is None else log,
        )


#: The rows the runner reports itself for every target, from what the batches saw.
_RUNNER_ROWS = ("api.no_crash", "api.no_hang", *UNANSWERED_KINDS.values(), "api.fp_environment")


def _slug(text: str) -> str:
    short = re.sub(r"[^A-Za-z0-9._-]+", "_", text).strip("_")[:40]
    return f"{short}-{hashlib.sha256(text.encode()).hexdigest()[:6]}"


def replay_command(path: Path, target: str, plugins: tuple[str, ...]) -> str:
    """The command that replays a stored counterexample: ``robustray replay`` loads no target
    a file names but a built-in one, and no plugin, so the campaign's own are on its line."""
    words = ["robustray", "replay", str(path)]
    if target not in BUILTIN_TARGETS:
        words += ["--target", target]
    for plugin in plugins:
        words += ["--plugin", plugin]
    return shlex.join(words)


def counterexample_name(
    prop: str,
    target: str,
    family: str,
    precision: str,
    k: int | str,
    index: int,
    role: str = "first",
    via: str | None = None,
) -> str:
    """The file name of a counterexample (stable, so resuming never stores one twice); the
    worst violation of a row (``role="worst"``) is named apart from a first one, and a case
    of a runner row (``prop``: a crash, a hang, a raise, a refused scene, a changed
    floating-point environment) by the property whose check ran it (``via``): two
    properties' batches of one family, precision and batch number share family, batch and
    index but not the case, so without it one death's file would overwrite the other's."""
    tail = "__worst" if role == "worst" else ""
    head = prop if via is None else f"{prop}__{via}"
    return f"{head}__{_slug(target)}__{family}__{precision}__b{k}__i{index}{tail}.json"


@dataclass
class _Group:
    """A batch being run, possibly split into parts after a worker death."""

    key: str
    job: dict[str, Any]
    pending: int = 0
    outcome: BatchOutcome = field(default_factory=BatchOutcome)
    crashes: list[dict[str, Any]] = field(default_factory=list)
    unresolved: list[dict[str, Any]] = field(default_factory=list)
    parts: list[list[int]] = field(default_factory=list)  # still to run after a death
    #: The first death of each kind ("crash", "hang"): kept so that a death no part of the
    #: batch reproduces is still recorded (:meth:`_Run._finish`).
    deaths: dict[str, dict[str, Any]] = field(default_factory=dict)
    elapsed: float = 0.0
    fp_environment: dict[str, Any] | None = None  # cases whose calls changed it (merged)

    def add_fp(self, part: dict[str, Any] | None) -> None:
        """Merge one part's api.fp_environment report (the worker's) into the batch's."""
        if not part:
            return
        if self.fp_environment is None:
            self.fp_environment = dict(part)
            return
        fp = self.fp_environment
        fp["rows"] = sorted(set(fp["rows"]) | set(part["rows"]))[:MAX_FAILURES]
        fp["cases"] += part["cases"]
        fp["first"] = fp["first"] or part["first"]


class _Run:
    def __init__(
        self,
        spec: CampaignSpec,
        store: ResultsStore,
        log: Callable[[str], None],
        executor: Executor | None = None,
    ):
        self.spec = spec
        self.store = store
        self.log = log
        self.records = store.load_records()
        self.pool = (
            Pool(spec.n_workers, spec.plugins, store.workers)
            if executor is None
            else executor(spec, store.workers)
        )
        self.unusable: dict[str, str] = {}
        #: Targets that crashed or hung on the one-triangle probe: their runner-level fault.
        self.probe_faults: dict[str, dict[str, Any]] = {}
        self.infos: dict[str, TargetInfo] = {}
        self.start = time.monotonic()
        # The first write to the results directory that failed (a full disk): the run then
        # schedules nothing more, and what it could not store is run again on resume.
        self.write_error: str | None = None

    # -- helpers ---------------------------------------------------------------------------

    def submit(self, job_id: Any, job: dict[str, Any], timeout: float) -> None:
        """Send a job to the pool with the campaign's contract terms (--contract), which the
        worker applies over what each target declares."""
        if self.spec.contract:
            job = {**job, "contract": self.spec.contract}
        self.pool.submit(job_id, job, timeout)

    def remaining(self) -> float | None:
        budget = self.spec.budget
        return None if budget is None else budget - (time.monotonic() - self.start)

    def drain(self, handle: Callable[[Event], None], until: Callable[[], bool]) -> None:
        while not until():
            for ev in self.pool.wait(1.0):
                handle(ev)
            self.tick()

    def tick(self) -> None:
        """Periodic hook (progress lines)."""

    def stored(self, write: Callable[..., Any], *args: Any, **kwargs: Any) -> bool:
        """Run one write of the results directory; False (and the run stops scheduling)
        when it fails."""
        try:
            write(*args, **kwargs)
        except ResultsNotWritable as exc:
            if self.write_error is None:
                self.write_error = str(exc)
                self.log(f"{exc}; stopping this run")
            return False
        return True

    # -- 2. targets ------------------------------------------------------------------------

    def load_targets(self) -> None:
        for t in self.spec.targets:
            self.submit(("info", t), {"op": "info", "target": t}, self.spec.batch_timeout)

        def handle(ev: Event) -> None:
            t = ev.job_id[1]
            if ev.kind == "ok":
                self.infos[t] = TargetInfo.from_json(ev.reply["result"])
            elif ev.kind == "error":
                self.unusable[t] = ev.reply["error"]
            elif ev.stage == "probe":
                kind = "hang" if ev.kind == "timeout" else "crash"
                self.probe_faults[t] = {"kind": kind, "exitcode": ev.exitcode, "log": ev.log}
                self._probe_counterexample(t, self.probe_faults[t])
            else:
                how = "hung" if ev.kind == "timeout" else f"died (exit code {ev.exitcode})"
                self.unusable[t] = f"the worker {how} while loading target {t!r}\n{ev.log}"
            if t in self.unusable:
                self.log(f"target {t!r} is unusable: {self.unusable[t].splitlines()[0]}")

        def loaded() -> bool:
            known = len(self.infos) + len(self.unusable) + len(self.probe_faults)
            return known == len(self.spec.targets)

        self.drain(handle, loaded)
        self.store.write_targets({t: i.to_json() for t, i in self.infos.items()})

    def _probe_counterexample(self, target: str, fault: dict[str, Any]) -> None:
        """Store the probe scene as the target's api.no_crash / api.no_hang counterexample.

        The case is the probe's one triangle and two rays (harness.targets.info: a ray
        through its middle and one beside it), as a family "random" batch, so that ``robustray
        replay`` runs it under tri.interior_hit once the target no longer dies on it.
        """
        from harness.families import CaseBatch

        # The loader's own probe scene (read, never redefined here, so the stored case is
        # exactly what the target was given).
        from harness.targets import info
        from robustray.precision import FLOAT32

        case = CaseBatch(
            family="random",
            params={},
            seed=0,
            batch_index=0,
            prec=FLOAT32,
            vertices=info.PROBE_VERTICES[None].copy(),
            faces=info.PROBE_FACES.copy(),
            origins=info.PROBE_ORIGINS[None].copy(),
            directions=info.PROBE_DIRECTIONS[None].copy(),
            tmax=info.PROBE_TMAX[None].copy(),
            must_hit=np.array([[True, False]]),
        ).to_json()
        prop_id = _RUNNER_PROPERTY[fault["kind"]]
        name = counterexample_name(prop_id, target, "probe", "float32", "probe", 0)
        job = {"target": target, "family": "random", "params": {}, "precision": "float32"}
        what = self._fault_detail(fault) + " on the one-triangle probe scene, before any batch"
        self._write_cx(name, job, None, _fault_body(prop_id, PROBE_PROPERTY, case, fault, what))
        verb = "crashed" if fault["kind"] == "crash" else "hung"
        self.log(f"{prop_id}: {target} {verb} on the one-triangle probe: {name}")

    # -- 3. plan ---------------------------------------------------------------------------

    def plan(self, props: list[Property]) -> list[Entry]:
        entries = []
        for t in self.spec.targets:
            fault = self.probe_faults.get(t)
            not_run = None
            if fault is not None:
                verb = "crashed" if fault["kind"] == "crash" else "hung"
                not_run = (
                    f"not run: target {t!r} {verb} on the one-triangle probe scene "
                    f"({_RUNNER_PROPERTY[fault['kind']]})"
                )
            for prop in props:
                e = Entry(prop.id, t)
                entries.append(e)
                if t in self.unusable:
                    e.status, e.reason = "error", self.unusable[t].strip().splitlines()[0]
                    continue
                if not_run is not None:
                    e.status, e.reason = "skipped", not_run
                    continue
                e.reason = prop.skip_reason(self.infos[t])
                if e.reason is not None:
                    e.status = "skipped"
                    continue
                e.families = list(self.spec.families or prop.families)
                if not e.families:
                    e.status, e.reason = "skipped", f"{prop.id} names no case family"
                    continue
                combos = [(f, p) for f in e.families for p in prop.precisions]
                per_task = math.ceil(self.spec.cases_for(prop.cost) / len(combos))
                for fam, prec in combos:
                    g = case_granularity(fam, dict(prop.family_params.get(fam, {})))
                    n = -(-per_task // g) * g  # whole scenes only
                    bs = -(-self.spec.batch_size_for(n) // g) * g
                    e.tasks.append((fam, prec, n, bs))
            for runner_prop in _RUNNER_ROWS:
                if runner_prop in self.spec.exclude:
                    continue
                e = Entry(runner_prop, t)
                if t in self.unusable:
                    e.status, e.reason = "error", self.unusable[t].strip().splitlines()[0]
                elif fault is not None and runner_prop == _RUNNER_PROPERTY[fault["kind"]]:
                    # The probe's two rays: one violation isolated to the scene, the other
                    # ray undecided (as an unresolved part of a batch).
                    e.status, e.cases, e.violations, e.undecided = "fail", 2, 1, 1
                elif fault is not None:
                    e.status, e.reason = "skipped", not_run
                entries.append(e)
        return entries

    @staticmethod
    def _batch_counts(entries: list[Entry]) -> dict[tuple[str, str, str, str], int]:
        """Batches per task (property, target, family, precision) of the plan."""
        return {
            (e.prop, e.target, fam, prec): math.ceil(n / bs)
            for e in entries
            for fam, prec, n, bs in e.tasks
        }

    def batch_jobs(self, entries: list[Entry]) -> Iterator[dict[str, Any]]:
        """Every batch of the plan, round-robin over the tasks (batch 0 of every task first,
        then batch 1...), generated one at a time: the plan holds the tasks, never a list of
        their batches, so a campaign of 10^12 cases starts as fast as one of 10^3."""
        tasks = [
            (e, fam, prec, n, bs, math.ceil(n / bs), dict(REGISTRY[e.prop].family_params))
            for e in entries
            for fam, prec, n, bs in e.tasks
        ]
        k = 0
        while tasks:
            for e, fam, prec, n, bs, _, params in tasks:
                yield {
                    "op": "batch",
                    "property": e.prop,
                    "target": e.target,
                    "family": fam,
                    "params": dict(params.get(fam, {})),
                    "precision": prec,
                    "batch": k,
                    "seed": batch_seed(self.spec.seed, e.prop, fam, prec, k),
                    "n_cases": min(bs, n - k * bs),
                }
            k += 1
            tasks = [t for t in tasks if t[5] > k]

    # -- 4. batches ------------------------------------------------------------------------

    def run_batches(self, entries: list[Entry]) -> bool:
        """Run the batches of the plan not yet stored; True when all of them are stored."""
        counts = self._batch_counts(entries)
        stored = sum(
            1
            for r in self.records.values()
            if r["kind"] == "batch"
            and r["batch"]
            < counts.get((r["property"], r["target"], r["family"], r["precision"]), 0)
        )
        progress = Progress(sum(counts.values()), stored, "batches")
        self.tick = progress.tick
        groups: dict[str, _Group] = {}
        todo = self.batch_jobs(entries)
        state = {"exhausted": False, "skipped": False}

        def submit_ready() -> None:
            while not state["exhausted"] and self.pool.free:
                if self._stopped():
                    return
                job = next(todo, None)
                if job is None:
                    state["exhausted"] = True
                    return
                if self._key(job) in self.records:
                    continue
                if job["target"] in self.unusable:
                    state["skipped"] = True
                    continue
                key = self._key(job)
                if not self.stored(self.store.write_inflight, key, job):
                    return  # on disk before the worker sees it, or not at all
                groups[key] = _Group(key, job, pending=1)
                self.submit((key, None), job, self.spec.batch_timeout)

        def handle(ev: Event) -> None:
            key, indices = ev.job_id
            g = groups[key]
            g.pending -= 1
            if ev.kind == "ok":
                g.outcome = g.outcome.merge(BatchOutcome.from_json(ev.reply["result"]["outcome"]))
                g.elapsed += ev.reply["result"]["elapsed"]
                g.add_fp(ev.reply["result"].get("fp_environment"))
            elif ev.kind == "error":
                if ev.reply.get("unusable"):
                    self.unusable.setdefault(g.job["target"], ev.reply["error"])
                text = ev.reply.get("traceback") or ev.reply["error"]
                g.outcome = g.outcome.merge(BatchOutcome(errors=text))
            else:
                self._death(g, ev, list(range(g.job["n_cases"])) if indices is None else indices)
            if g.pending == 0 and g.parts:
                # One part in flight per batch, depth first in index order: the same rays are
                # isolated (and the same parts left unresolved) whatever the worker count.
                part = g.parts.pop()
                g.pending = 1
                self.submit((key, part), {**g.job, "indices": part}, self.spec.batch_timeout)
            if g.pending == 0:
                self._finish(g)
                counted = not REGISTRY[g.job["property"]].metric_only
                progress.update(g.outcome.violations if counted else 0)
                del groups[key]
            submit_ready()

        submit_ready()
        self.drain(handle, lambda: not groups and (state["exhausted"] or self._stopped()))
        progress.close()
        return state["exhausted"] and not state["skipped"]

    def mark_unfinished(self, entries: list[Entry]) -> None:
        """Say why a row's batches did not all run when its target became unusable during
        the run (the summary would otherwise blame the time budget)."""
        if not self.unusable:
            return
        counts = self._batch_counts(entries)
        stored = Counter(
            (r["property"], r["target"], r["family"], r["precision"])
            for r in self.records.values()
            if r["kind"] == "batch"
        )
        for e in entries:
            if e.status is not None or e.target not in self.unusable:
                continue
            if any(
                stored[(e.prop, e.target, f, p)] < counts[(e.prop, e.target, f, p)]
                for f, p, _, _ in e.tasks
            ):
                why = self.unusable[e.target].strip().splitlines()[0]
                e.unfinished = (
                    f"not every batch ran: target {e.target!r} became unusable during the "
                    f"run ({why})"
                )

    def _stopped(self) -> bool:
        rem = self.remaining()
        return self.write_error is not None or (rem is not None and rem <= 0)

    def _key(self, job: dict[str, Any]) -> str:
        return batch_key(
            job["property"], job["target"], job["family"], job["precision"], job["batch"]
        )

    def _death(self, g: _Group, ev: Event, indices: list[int]) -> None:
        kind = "hang" if ev.kind == "timeout" else "crash"
        g.deaths.setdefault(kind, {"kind": kind, "cases": len(indices), "exitcode": ev.exitcode})
        if len(g.crashes) >= self.spec.max_crash_rays:
            g.unresolved.append({"kind": kind, "cases": len(indices)})
        elif len(indices) == 1:
            g.crashes.append(
                {"kind": kind, "index": indices[0], "exitcode": ev.exitcode, "log": ev.log}
            )
        else:
            half = len(indices) // 2
            g.parts += [indices[half:], indices[:half]]  # a stack: the first half runs first

    def _finish(self, g: _Group) -> None:
        job = g.job
        for c in g.crashes:
            prop_id = "api.no_crash" if c["kind"] == "crash" else "api.no_hang"
            name = counterexample_name(
                prop_id,
                job["target"],
                job["family"],
                job["precision"],
                job["batch"],
                c["index"],
                via=job["property"],
            )
            case = self._case(job, c["index"])
            body = _fault_body(prop_id, job["property"], case, c, self._fault_detail(c))
            self._write_cx(name, job, c["index"], body)
            verb = "crashed" if c["kind"] == "crash" else "hung"
            self.log(
                f"{prop_id}: {job['target']} {verb} on case {c['index']} of "
                f"{job['property']}/{job['family']} batch {job['batch']}: {name}"
            )
        # A worker that died on the batch while none of its parts dies again alone (a crash
        # that depends on the process's state: what earlier calls built or leaked) is still
        # the target's api.no_crash / api.no_hang violation, never silently a pass.
        explained = {c["kind"] for c in g.crashes} | {u["kind"] for u in g.unresolved}
        unreproduced = [d for k, d in sorted(g.deaths.items()) if k not in explained]
        for d in unreproduced:
            self.log(
                f"{_RUNNER_PROPERTY[d['kind']]}: {job['target']}'s worker died "
                f"({d['kind']}, exit code {d['exitcode']}) on {job['property']}/"
                f"{job['family']} batch {job['batch']}, and no part of it dies again alone"
            )
        outcome = g.outcome
        outcome.metrics = {k: m.relabel(g.key) for k, m in outcome.metrics.items()}
        record = {
            "format_version": FORMAT_VERSION,
            "kind": "batch",
            "key": g.key,
            **{k: job[k] for k in ("property", "target", "family", "params", "precision")},
            "batch": job["batch"],
            "seed": job["seed"],
            "n_cases": job["n_cases"],
            "outcome": outcome.to_json(),
            "crashes": [{k: v for k, v in c.items() if k != "log"} for c in g.crashes],
            "unresolved": g.unresolved,
            "elapsed": round(g.elapsed, 6),
        }
        if unreproduced:
            record["unreproduced"] = unreproduced
        if g.fp_environment:
            record["fp_environment"] = g.fp_environment
        if self.stored(self.store.append, record):
            self.records[g.key] = record
            self.stored(self.store.clear_inflight, g.key)

    def _fault_detail(self, fault: dict[str, Any]) -> str:
        """What a worker death (``kind`` "crash" or "hang") was, in words."""
        if fault["kind"] == "crash":
            return f"the worker died (exit code {fault['exitcode']})"
        return f"the worker did not answer within {self.spec.batch_timeout:g} s"

    def _case(self, job: dict[str, Any], index: int) -> dict[str, Any]:
        """One case of a batch, regenerated in this process (families are harness code)."""
        src = get_family(job["family"])
        b = src.gen(
            job["family"],
            job["params"],
            job["seed"],
            job["batch"],
            job["n_cases"],
            precision_named(job["precision"]),
        )
        return b.take([index]).to_json()

    def _contract_of(self, target: str) -> dict[str, str] | None:
        info = self.infos.get(target)
        return None if info is None else info.contract.to_json()

    def _write_cx(
        self, name: str, job: dict[str, Any], index: int | None, body: dict[str, Any]
    ) -> None:
        path = self.store.counterexamples / name
        data = {
            "format_version": FORMAT_VERSION,
            "property": body["property"],
            "role": "first",
            "claim": get_property(body["property"]).claim,
            "target": job["target"],
            "family": job["family"],
            "params": job.get("params", {}),
            "precision": job["precision"],
            "seed": self.spec.seed,
            "batch": job.get("batch"),
            "batch_seed": job.get("seed"),
            "index": index,
            "plugins": list(self.spec.plugins),
            # The effective contract the case was judged by; replay judges it the same way.
            "contract": self._contract_of(job["target"]),
            "replay": replay_command(path, job["target"], self.spec.plugins),
            **body,
            "case_decimal": decimal_view(body["case"]),
        }
        self.stored(self.store.write_counterexample, name, data)

    # -- 5. unanswered cases, the floating-point environment, shrinking ---------------------

    def store_unanswered(self, entries: list[Entry]) -> None:
        """Store a counterexample for the first unanswered case (a raise, a refused scene) of
        the first ``counterexamples_per_task`` batches of each task that had one, under
        api.no_raise / api.builds with the property that ran it as ``via_property``.

        The case is regenerated here and stored as it was (a raise narrowed to one ray
        replays on that ray alone); the batches are taken in batch order, so which cases are
        stored does not depend on the number of workers.
        """
        # One pass over the records: the batches of each task with unanswered cases.
        by_task: dict[tuple[str, str, str, str], list[dict[str, Any]]] = {}
        for r in self.records.values():
            if r["kind"] == "batch" and r["outcome"].get("unanswered"):
                task = (r["property"], r["target"], r["family"], r["precision"])
                by_task.setdefault(task, []).append(r)
        for e in entries:
            if e.status is not None:
                continue
            for fam, prec, _, _ in e.tasks:
                recs = sorted(
                    by_task.get((e.prop, e.target, fam, prec), []), key=lambda r: r["batch"]
                )
                for kind, prop_id in UNANSWERED_KINDS.items():
                    found = [r for r in recs if kind in r["outcome"]["unanswered"]]
                    for r in found[: self.spec.counterexamples_per_task]:
                        self._write_unanswered(r, kind, prop_id)

    def _write_unanswered(self, rec: dict[str, Any], kind: str, prop_id: str) -> None:
        u = rec["outcome"]["unanswered"][kind]
        index = u["failures"][0]
        name = counterexample_name(
            prop_id,
            rec["target"],
            rec["family"],
            rec["precision"],
            rec["batch"],
            index,
            via=rec["property"],
        )
        if (self.store.counterexamples / name).exists() or self.write_error is not None:
            return
        what = "its intersect() or occluded() raised" if kind == "raise" else "its factory raised"
        job = _cx_job(rec, index)
        case = self._case(job, index)
        answer = {"outcome": kind, "detail": f"{what}: {u['error']}"}
        self._write_cx(name, job, index, _runner_body(prop_id, rec["property"], case, answer))
        self.log(
            f"{prop_id}: {rec['target']} {'raised' if kind == 'raise' else 'refused the scene'} "
            f"on case {index} of {rec['property']}/{rec['family']} batch {rec['batch']}: {name}"
        )

    def fp_counterexamples(self) -> None:
        """Store, per target, the first case (in batch-key order, so it does not depend on
        which worker finished first) whose answering call changed the floating-point
        environment, as an ``api.fp_environment`` counterexample; it is not shrunk."""
        first: dict[str, dict[str, Any]] = {}
        for key in sorted(self.records):
            rec = self.records[key]
            if rec["kind"] == "batch" and rec.get("fp_environment"):
                first.setdefault(rec["target"], rec)
        for target, rec in first.items():
            fp = rec["fp_environment"]
            index = fp["rows"][0]
            job = {k: rec[k] for k in ("property", "target", "family", "params", "precision")}
            job.update(batch=rec["batch"], seed=rec["seed"], n_cases=rec["n_cases"])
            name = counterexample_name(
                "api.fp_environment",
                target,
                job["family"],
                job["precision"],
                rec["batch"],
                index,
                via=job["property"],
            )
            if (self.store.counterexamples / name).exists() or self.write_error is not None:
                continue
            case = self._case(job, index)
            self._write_cx(
                name,
                job,
                index,
                {
                    "property": "api.fp_environment",
                    "via_property": job["property"],
                    "case": case,
                    "original_case": case,
                    "shrunk": False,
                    "shrink": None,
                    "still_violates": True,
                    "oracle_answer": {"expected": "the floating-point environment unchanged"},
                    "target_answer": {"changed": fp["first"]},
                },
            )
            self.log(f"api.fp_environment: {fp['first']}: {name}")

    def shrink_all(self, entries: list[Entry]) -> None:
        if self.write_error is not None:
            return  # nothing more can be stored; resume shrinks them
        # One pass over the records: the violating batches of each task, in batch order.
        violating: dict[tuple[str, str, str, str], list[dict[str, Any]]] = {}
        for r in self.records.values():
            if r["kind"] == "batch" and r["outcome"]["failures"]:
                task = (r["property"], r["target"], r["family"], r["precision"])
                violating.setdefault(task, []).append(r)
        firsts: dict[str, dict[str, Any]] = {}
        worsts: dict[str, dict[str, Any]] = {}
        for e in entries:
            if e.status is not None or e.prop not in REGISTRY or REGISTRY[e.prop].runner_level:
                continue
            if REGISTRY[e.prop].metric_only:
                continue
            for fam, prec, _, _ in e.tasks:
                recs = sorted(
                    violating.get((e.prop, e.target, fam, prec), []), key=lambda r: r["batch"]
                )
                for r in recs[: self.spec.counterexamples_per_task]:
                    index = r["outcome"]["failures"][0]
                    name = counterexample_name(e.prop, e.target, fam, prec, r["batch"], index)
                    if self._needs_shrinking(name):
                        firsts[name] = _cx_job(r, index)
            found = worst_violation(e, self.records)
            if found is not None:
                r, w = found
                where = (e.prop, e.target, r["family"], r["precision"], r["batch"], w.index)
                name = counterexample_name(*where, "worst")
                first = self.store.counterexamples / counterexample_name(*where)
                if not self._needs_shrinking(name) or (
                    first.exists() and kept_score(read_json(first))
                ):
                    continue  # stored, or a stored first that is the worst too
                worsts[name] = {**_cx_job(r, w.index), "role": "worst", "keep_score": True}
        if not firsts and not worsts:
            return
        self.log(
            f"shrinking {len(firsts)} first and {len(worsts)} worst counterexample(s)"
            if worsts
            else f"shrinking {len(firsts)} counterexample(s)"
        )
        failed: dict[str, str] = {}
        pending: dict[str, dict[str, Any]] = {}  # started on a worker, not yet answered
        ready: deque[tuple[str, dict[str, Any], bool]] = deque()  # not started yet
        # A worst violation that is also the first of its task waits for that shrink: when
        # it kept its score, the first is the worst too (build_summary names it so) and is
        # not shrunk again.
        waiting: dict[str, str] = {}
        # One wall budget for the whole phase, shared by every job on every worker.
        deadline = time.monotonic() + self.spec.shrink_phase_budget
        started: dict[str, float] = {}
        # Seconds of each answered job outside its shrink loop (regenerating the batch,
        # judging and describing the original and the shrunk case, the round trip): the
        # share of a job is its shrink loop's limit, so this cost is set aside for it.
        fixed_costs: list[float] = []

        def share() -> float:
            """The shrink loop's time limit of a job starting now: the workers' time left
            before the deadline split evenly over the jobs not finished (started ones hold
            a worker each), less a job's measured fixed cost, at most ``shrink_time`` and
            never past the deadline. A job that reaches its fixpoint early leaves its unused
            time to the jobs that start after it."""
            left = deadline - time.monotonic()
            jobs = len(ready) + len(pending) + len(waiting)
            fixed = sum(fixed_costs) / len(fixed_costs) if fixed_costs else 0.0
            even = left * self.pool.size / max(jobs, 1)
            return max(0.0, min(self.spec.shrink_time, left - fixed, even - fixed))

        def start_ready() -> None:
            while ready and self.pool.free:
                t = share()
                name, job, shrink = ready.popleft()
                full = {**job, "op": "shrink", "shrink": shrink, "shrink_time": t}
                pending[name] = job
                started[name] = time.monotonic()
                self.submit(("shrink", name, shrink), full, t + self.spec.batch_timeout)

        def submit(name: str, job: dict[str, Any], shrink: bool) -> None:
            ready.append((name, job, shrink))

        first_of = {_case_key(job): name for name, job in firsts.items()}
        for name, job in firsts.items():
            submit(name, job, True)
        for name, job in worsts.items():
            key = _case_key(job)
            if key in first_of:
                waiting[first_of[key]] = name
            else:
                submit(name, job, True)
        start_ready()

        def handle(ev: Event) -> None:
            _, name, shrink = ev.job_id
            job = pending.pop(name)
            if ev.kind == "ok":
                stats = ev.reply["result"]["shrink"]
                if stats is not None:
                    took = time.monotonic() - started[name]
                    fixed_costs.append(max(0.0, took - stats["elapsed"]))
                body = _shrunk_body(job, ev.reply["result"])
                if name in failed:  # stored unshrunk: a resumed campaign shrinks it again
                    body["shrink_failed"] = failed[name]
                self._write_cx(name, job, job["index"], body)
                if name in waiting:
                    worst = waiting.pop(name)
                    if not kept_score(body):
                        submit(worst, worsts[worst], True)
            elif shrink:
                failed[name] = _job_failure(ev, self.spec.shrink_time + self.spec.batch_timeout)
                self.log(f"shrinking {name} failed ({failed[name]}); storing it unshrunk")
                submit(name, job, False)
            else:
                detail = ev.reply.get("error") or f"worker {ev.kind} (exit code {ev.exitcode})"
                failed.setdefault(name, _job_failure(ev, self.spec.batch_timeout))
                case = self._case(job, job["index"])
                self._write_cx(
                    name,
                    job,
                    job["index"],
                    {
                        "property": job["property"],
                        "role": job.get("role", "first"),
                        "case": case,
                        "original_case": case,
                        "shrunk": False,
                        "shrink": None,
                        "still_violates": True,
                        "oracle_answer": {"error": f"describe_case failed: {detail}"},
                        "target_answer": {"error": f"describe_case failed: {detail}"},
                        "shrink_failed": failed[name],
                    },
                )
                if name in waiting:
                    worst = waiting.pop(name)
                    submit(worst, worsts[worst], True)

        def handle_and_start(ev: Event) -> None:
            handle(ev)
            start_ready()

        self.drain(handle_and_start, lambda: not pending and not ready)

    def _needs_shrinking(self, name: str) -> bool:
        """The counterexample is not stored yet, or was stored unshrunk because its shrinking
        failed (a worker killed or crashed mid-way): a resumed campaign tries again."""
        path = self.store.counterexamples / name
        if not path.exists():
            return True
        try:
            return bool(read_json(path).get("shrink_failed"))
        except (ResultsError, AttributeError):
            return True  # unreadable: write it again

    # -- 6. hunting ------------------------------------------------------------------------

    def hunt_all(self, entries: list[Entry]) -> bool:
        if self.write_error is not None:
            return False
        pending: dict[str, dict[str, Any]] = {}
        for e in entries:
            prop = REGISTRY.get(e.prop)
            if e.status is not None or prop is None or prop.runner_level:
                continue
            if type(prop).hunt_strategy is Property.hunt_strategy:
                continue
            for prec in prop.precisions:
                key = f"hunt|{e.prop}|{e.target}|{prec}"
                if key in self.records:
                    continue
                job = {
                    "op": "hunt",
                    "property": e.prop,
                    "target": e.target,
                    "precision": prec,
                    "family": prop.hunt_family or prop.families[0],
                    "examples": self.spec.preset_values.hunt_examples,
                    "seed": batch_seed(self.spec.seed, e.prop, "hunt", prec, 0),
                    "shrink_time": self.spec.shrink_time,
                }
                pending[key] = job
                self.submit(key, job, self.spec.batch_timeout * 10)

        def handle(ev: Event) -> None:
            key = ev.job_id
            job = pending.pop(key)
            if ev.kind != "ok":
                detail = ev.reply.get("error") or f"worker {ev.kind} (exit code {ev.exitcode})"
                outcome = BatchOutcome(errors=f"hunting failed: {detail}")
                worst = None
            else:
                res = ev.reply["result"]
                outcome = BatchOutcome.from_json(res["outcome"])
                worst = res["worst"]
            hunt_name = f"{job['property']}__{_slug(job['target'])}__{job['precision']}.json"
            ref = None
            if worst is not None and self.write_error is None:
                self.stored(
                    self.store.write_hunt,
                    hunt_name,
                    {
                        "format_version": FORMAT_VERSION,
                        **{k: job[k] for k in ("property", "target", "precision", "seed")},
                        **worst,
                        "case_decimal": decimal_view(worst["case"]),
                    },
                )
                ref = f"hunt/{hunt_name}"
                if worst["violates"] and not REGISTRY[job["property"]].metric_only:
                    name = counterexample_name(
                        job["property"], job["target"], "hunt", job["precision"], "hunt", 0
                    )
                    self._write_cx(
                        name,
                        {**job, "params": {}, "seed": job["seed"]},
                        None,
                        {
                            "property": job["property"],
                            "role": "hunt",
                            "case": worst["case"],
                            "original_case": worst["original_case"],
                            "shrunk": worst["shrink"] is not None,
                            "shrunk_partially": _shrunk_partially(worst["shrink"]),
                            "shrink": worst["shrink"],
                            "still_violates": True,
                            "signature": worst["signature"],
                            "oracle_answer": worst["oracle_answer"],
                            "target_answer": worst["target_answer"],
                            "family": job["family"],
                        },
                    )
            metrics = {k: m.relabel(ref or key) for k, m in outcome.metrics.items()}
            outcome.metrics = metrics
            record = {
                "format_version": FORMAT_VERSION,
                "kind": "hunt",
                "key": key,
                "property": job["property"],
                "target": job["target"],
                "family": "hunt",
                "precision": job["precision"],
                "seed": job["seed"],
                "n_cases": outcome.cases,
                "outcome": outcome.to_json(),
                "worst": None if worst is None else {"score": worst["score"], "file": ref},
            }
            if self.stored(self.store.append, record):
                self.records[key] = record

        self.drain(handle, lambda: not pending)
        return True

    # -- 7. same answers as a built-in target --------------------------------------------

    def same_answers(self) -> dict[str, Any]:
        """Compare every stored counterexample's calls on the built-in targets (in workers);
        record and return same_answers.json (:mod:`.sameanswers`); after a failed write,
        what is stored."""
        data = self.store.read_same_answers()
        if self.write_error is not None:
            return data
        done = data.setdefault("counterexamples", {})
        data["builtins"] = list(BUILTINS)
        unavailable = data.setdefault("unavailable", {})
        pending: dict[str, dict[str, Any]] = {}
        for rel, cx in self.store.list_counterexamples():
            prop = REGISTRY.get(cx.get("property"))
            if rel in done or prop is None or prop.level != "intersector" or prop.runner_level:
                continue
            if cx.get("via_property") or not isinstance(cx.get("case"), dict):
                continue
            builtins = [b for b in BUILTINS if b != cx["target"]]
            job = {
                "op": "same_answers",
                "property": cx["property"],
                "target": cx["target"],
                "family": cx["family"],
                "case": cx["case"],
                "builtins": builtins,
            }
            pending[rel] = {"property": cx["property"], "target": cx["target"]}
            self.submit(("same", rel), job, self.spec.batch_timeout)

        def handle(ev: Event) -> None:
            rel = ev.job_id[1]
            entry = pending.pop(rel)
            if ev.kind == "ok":
                entry["same_as"] = ev.reply["result"]["same_as"]
                unavailable.update(ev.reply["result"]["unavailable"])
            else:
                detail = ev.reply.get("error") or f"worker {ev.kind} (exit code {ev.exitcode})"
                entry["same_as"] = {}
                entry["error"] = detail.splitlines()[0]
            done[rel] = entry

        if pending:
            self.log(f"comparing {len(pending)} counterexample(s) with the built-in targets")
            self.drain(handle, lambda: not pending)
        data["counterexamples"] = {k: done[k] for k in sorted(done)}
        data["unavailable"] = {k: unavailable[k] for k in sorted(unavailable)}
        self.stored(self.store.write_same_answers, data)
        return data


#: The runner-level property of each kind of worker death.
_RUNNER_PROPERTY = {"crash": "api.no_crash", "hang": "api.no_hang"}
#: The property a stored probe fault replays under once the target survives the probe.
PROBE_PROPERTY = "tri.interior_hit"


def _fault_body(
    prop_id: str, via: str, case: dict[str, Any], fault: dict[str, Any], detail: str
) -> dict[str, Any]:
    """The counterexample of a worker death on ``case`` while running property ``via``:
    ``fault`` holds its ``kind`` ("crash" or "hang"), ``exitcode`` and ``log``."""
    answer = {"outcome": fault["kind"], "detail": detail, "exitcode": fault["exitcode"]}
    return {
        **_runner_body(prop_id, via, case, answer),
        "role": "crash",
        "worker_log": fault["log"],
    }


def _runner_body(
    prop_id: str, via: str, case: dict[str, Any], answer: dict[str, Any]
) -> dict[str, Any]:
    """The counterexample of a runner row (a death, a raise, a refused scene) on ``case``,
    unshrunk, while property ``via`` ran it; ``answer`` is what the target did instead of
    answering."""
    return {
        "property": prop_id,
        "via_property": via,
        "case": case,
        "original_case": case,
        "shrunk": False,
        "shrink": None,
        "still_violates": True,
        "oracle_answer": {"expected": "an answer"},
        "target_answer": answer,
    }


def _job_failure(ev: Event, timeout: float) -> str:
    """What went wrong with a job, for the record (a death, a timeout or an error)."""
    if ev.kind == "died":
        return f"the worker died (exit code {ev.exitcode})"
    if ev.kind == "timeout":
        return f"the worker did not answer within {timeout:g} s"
    return (ev.reply.get("error") or "the job failed").strip().splitlines()[0]


def _stderr_log(msg: str) -> None:
    """The default log: stderr, and nothing once stderr is closed (``... 2>&1 | head``), so
    a closed output never stops a run."""
    try:
        print(f"robustray: {msg}", file=sys.stderr, flush=True)
    except (OSError, ValueError):
        pass


def _cx_job(record: dict[str, Any], index: int) -> dict[str, Any]:
    """The shrink job of case ``index`` of the batch ``record``."""
    keys = ("property", "target", "family", "params", "precision", "batch", "seed", "n_cases")
    return {**{k: record[k] for k in keys}, "index": index}


def _case_key(job: dict[str, Any]) -> tuple:
    """What identifies a case of a campaign: its task, batch and index."""
    keys = ("property", "target", "family", "precision", "batch", "index")
    return tuple(job[k] for k in keys)


def _shrunk_partially(stats: dict[str, Any] | None) -> bool:
    """Whether a shrink stopped at its time or check limit before a fixpoint: the stored case
    is the simplest failing one it reached, still a violation, but maybe not the simplest."""
    return stats is not None and not stats["fixpoint"]


def _shrunk_body(job: dict[str, Any], res: dict[str, Any]) -> dict[str, Any]:
    """A counterexample file's content from a shrink job's answer."""
    body = {
        "property": job["property"],
        "role": job.get("role", "first"),
        "score_description": get_property(job["property"]).score_description,
        "original_score": res["original_score"],
        "score": res["score"],
        "case": res["case"],
        "original_case": res["original_case"],
        "shrunk": res["shrink"] is not None,
        "shrunk_partially": _shrunk_partially(res["shrink"]),
        "shrink": res["shrink"],
        "still_violates": res["violates"],
        "signature": res["signature"],
        "oracle_answer": res["oracle_answer"],
        "target_answer": res["target_answer"],
        "target_rays": res["target_rays"],
    }
    if "original" in res:
        body["original"] = res["original"]
    return body


def _resolve_properties(spec: CampaignSpec) -> list[Property]:
    for p in spec.exclude:
        get_property(p)  # an unknown id is an error, not silently nothing excluded
    ids = [p for p in spec.properties or sorted(REGISTRY) if p not in spec.exclude]
    props = [get_property(p) for p in ids]
    return [p for p in props if not p.runner_level]


def run_campaign(
    spec: CampaignSpec,
    out: str | Path,
    *,
    log: Callable[[str], None] | None = None,
    executor: Executor | None = None,
    measure: bool = True,
) -> CampaignResult:
    """Run (or resume) ``spec`` into the results directory ``out``; see the module docs.

    ``executor(spec, log_dir)`` builds what runs the jobs instead of the local :class:`Pool`:
    any object with the Pool's ``submit``, ``wait``, ``free``, ``busy`` and ``close`` (for
    example :func:`harness.campaign.dask_executor.dask_executor`). Records are keyed by batch
    and built from the jobs' answers only, so the executor never changes the results.

    ``measure=False`` leaves the throughput measurement to the caller
    (:meth:`CampaignResult.measure_throughput`), which can then print its verdict first.
    """
    if log is None:
        log = _stderr_log

    import_plugins(spec.plugins)
    props = _resolve_properties(spec)  # unknown ids fail here, before anything is written
    for fam in sorted({f for p in props for f in (spec.families or p.families)}):
        get_family(fam)
    check_family_kinds(props, spec.families)
    if executor is None and spec.workers is not None and spec.workers > spec.n_workers:
        log(
            f"--workers {spec.workers} capped at {spec.n_workers} ({max_workers() // cpu_count()}"
            f" per CPU on {cpu_count()} CPU(s)): more workers would only share the cores"
        )
    store = ResultsStore(out)
    try:
        resumed = store.open(spec, environment())
        run = _Run(spec, store, log, executor)
        if resumed:
            log(f"resuming {store.root}: {len(run.records)} stored record(s)")
        try:
            run.load_targets()
            entries = run.plan(props)
            complete = run.run_batches(entries)
            run.mark_unfinished(entries)
            run.store_unanswered(entries)
            run.fp_counterexamples()
            run.shrink_all(entries)
            if spec.hunt:
                run.hunt_all(entries)
            same = run.same_answers()
        finally:
            run.pool.close()
        summary = build_summary(
            spec, entries, run.records, store.list_counterexamples(), complete, run.infos, same
        )
        run.stored(store.write_summary, summary)
        code = exit_code((r["status"] for r in summary["properties"]), bool(run.unusable))
        if run.write_error is not None:
            code = max(code, ERR)  # an error, below violations and unusable targets (section 7.5)
        measurable = [
            t for t in spec.targets if t not in run.unusable and t not in run.probe_faults
        ]
        result = CampaignResult(
            store.root,
            summary,
            code,
            resumed,
            dict(run.unusable),
            spec,
            measurable,
            run.write_error,
        )
        # The report's accuracy-against-speed chart needs each target's throughput measured
        # in the same run; already stored targets are skipped, so a resumed campaign is cheap.
        if measure:
            try:
                result.measure_throughput(log)
            except ResultsNotWritable as exc:
                result.write_error = str(exc)
                result.exit_code = max(code, ERR)
    finally:
        store.close()
    return result
