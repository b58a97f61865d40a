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
5. shrink the first violation of the first ``counterexamples_per_task`` violating batches of
   each task (in a worker, so a crash while shrinking is contained) and store it;
6. with ``hunt``, run hypothesis-guided hunting for properties with a score;
7. write summary.json from the stored records.

The time budget applies to the current run: on resume it starts again.
"""

from __future__ import annotations

import hashlib
import math
import re
import shlex
import sys
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from harness.exitcodes import ERR, exit_code
from harness.properties import (
    REGISTRY,
    UNANSWERED_KINDS,
    BatchOutcome,
    Property,
    TargetInfo,
    get_property,
)
from harness.targets import BUILTIN_TARGETS

from .environment import environment
from .errors import ResultsNotWritable
from .jsonio import decimal_view
from .pool import Event, Pool
from .progress import Progress
from .registry import case_granularity, get_family, import_plugins, precision_named
from .spec import CampaignSpec, batch_key, batch_seed
from .store import FORMAT_VERSION, ResultsStore
from .summary import Entry, build_summary

__all__ = ["CampaignResult", "Executor", "counterexample_name", "replay_command", "run_campaign"]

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
    #: Why the run stopped early, when a write to the results directory failed.
    write_error: str | None = None


#: The rows the runner reports itself for every target, from what the batches saw.
RUNNER_ROWS = ("api.no_crash", "api.no_hang", *UNANSWERED_KINDS.values())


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
    prop: str, target: str, family: str, precision: str, k: int | str, index: int
) -> str:
    """The file name of a counterexample (stable, so resuming never stores one twice)."""
    return f"{prop}__{_slug(target)}__{family}__{precision}__b{k}__i{index}.json"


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
    elapsed: float = 0.0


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
        self.infos: dict[str, TargetInfo] = {}
        self.start = time.monotonic()
        # The first write to the results directory that failed (a full disk): the run then
        # schedules nothing more, and what it could not store is run again on resume.
        self.write_error: str | None = None

    # -- helpers ---------------------------------------------------------------------------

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
            self.pool.submit(("info", t), {"op": "info", "target": t}, self.spec.batch_timeout)

        def handle(ev: Event) -> None:
            t = ev.job_id[1]
            if ev.kind == "ok":
                self.infos[t] = TargetInfo.from_json(ev.reply["result"])
            elif ev.kind == "error":
                self.unusable[t] = ev.reply["error"]
            else:
                how = "hung" if ev.kind == "timeout" else f"died (exit code {ev.exitcode})"
                self.unusable[t] = f"the worker {how} while loading target {t!r}\n{ev.log}"
            if t in self.unusable:
                self.log(f"target {t!r} is unusable: {self.unusable[t].splitlines()[0]}")

        self.drain(handle, lambda: len(self.infos) + len(self.unusable) == len(self.spec.targets))

    # -- 3. plan ---------------------------------------------------------------------------

    def plan(self, props: list[Property]) -> list[Entry]:
        entries = []
        for t in self.spec.targets:
            for prop in props:
                e = Entry(prop.id, t)
                entries.append(e)
                if t in self.unusable:
                    e.status, e.reason = "error", self.unusable[t].strip().splitlines()[0]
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
            for runner_prop in RUNNER_ROWS:
                e = Entry(runner_prop, t)
                if t in self.unusable:
                    e.status, e.reason = "error", self.unusable[t].strip().splitlines()[0]
                entries.append(e)
        return entries

    def batch_jobs(self, entries: list[Entry]) -> list[dict[str, Any]]:
        rounds: list[list[dict[str, Any]]] = []
        for e in entries:
            prop = REGISTRY[e.prop]
            for fam, prec, n, bs in e.tasks:
                for k in range(math.ceil(n / bs)):
                    job = {
                        "op": "batch",
                        "property": e.prop,
                        "target": e.target,
                        "family": fam,
                        "params": dict(prop.family_params.get(fam, {})),
                        "precision": prec,
                        "batch": k,
                        "seed": batch_seed(self.spec.seed, e.prop, fam, prec, k),
                        "n_cases": min(bs, n - k * bs),
                    }
                    while len(rounds) <= k:
                        rounds.append([])
                    rounds[k].append(job)
        return [j for r in rounds for j in r]  # round-robin: batch 0 of every task first

    # -- 4. batches ------------------------------------------------------------------------

    def run_batches(self, jobs: list[dict[str, Any]]) -> bool:
        """Run the batches not yet stored; True when all of them are stored."""
        todo = deque(j for j in jobs if self._key(j) not in self.records)
        progress = Progress(len(jobs), len(jobs) - len(todo), "batches")
        self.tick = progress.tick
        groups: dict[str, _Group] = {}

        def submit_ready() -> None:
            while todo and self.pool.free and not self._stopped():
                job = todo.popleft()
                if job["target"] in self.unusable:
                    continue
                key = self._key(job)
                if not self.stored(self.store.write_inflight, key, job):
                    return  # on disk before the worker sees it, or not at all
                groups[key] = _Group(key, job, pending=1)
                self.pool.submit((key, None), job, self.spec.batch_timeout)

        def handle(ev: Event) -> None:
            key, indices = ev.job_id
            g = groups[key]
            g.pending -= 1
            if ev.kind == "ok":
                g.outcome = g.outcome.merge(BatchOutcome.from_json(ev.reply["result"]["outcome"]))
                g.elapsed += ev.reply["result"]["elapsed"]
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
                self.pool.submit((key, part), {**g.job, "indices": part}, self.spec.batch_timeout)
            if g.pending == 0:
                self._finish(g)
                counted = not REGISTRY[g.job["property"]].metric_only
                progress.update(g.outcome.violations if counted else 0)
                del groups[key]
            submit_ready()

        submit_ready()
        self.drain(handle, lambda: not groups and (not todo or self._stopped()))
        progress.close()
        return all(self._key(j) in self.records for j in jobs)

    def _stopped(self) -> bool:
        rem = self.remaining()
        return self.write_error is not None or (rem is not None and rem <= 0)

    def _key(self, job: dict[str, Any]) -> str:
        return batch_key(
            job["property"], job["target"], job["family"], job["precision"], job["batch"]
        )

    def _death(self, g: _Group, ev: Event, indices: list[int]) -> None:
        kind = "hang" if ev.kind == "timeout" else "crash"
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
                prop_id, job["target"], job["family"], job["precision"], job["batch"], c["index"]
            )
            case = self._case(job, c["index"])
            what = (
                f"the worker died (exit code {c['exitcode']})"
                if c["kind"] == "crash"
                else f"the worker did not answer within {self.spec.batch_timeout:g} s"
            )
            self._write_cx(
                name,
                job,
                c["index"],
                {
                    "property": prop_id,
                    "via_property": job["property"],
                    "case": case,
                    "original_case": case,
                    "shrunk": False,
                    "shrink": None,
                    "still_violates": True,
                    "oracle_answer": {"expected": "an answer"},
                    "target_answer": {
                        "outcome": c["kind"],
                        "detail": what,
                        "exitcode": c["exitcode"],
                    },
                    "worker_log": c["log"],
                },
            )
            verb = "crashed" if c["kind"] == "crash" else "hung"
            self.log(
                f"{prop_id}: {job['target']} {verb} on case {c['index']} of "
                f"{job['property']}/{job['family']} batch {job['batch']}: {name}"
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
        if self.stored(self.store.append, record):
            self.records[g.key] = record
            self.stored(self.store.clear_inflight, g.key)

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

    def _write_cx(
        self, name: str, job: dict[str, Any], index: int | None, body: dict[str, Any]
    ) -> None:
        path = self.store.counterexamples / name
        data = {
            "format_version": FORMAT_VERSION,
            "property": body["property"],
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
            "replay": replay_command(path, job["target"], self.spec.plugins),
            **body,
            "case_decimal": decimal_view(body["case"]),
        }
        self.stored(self.store.write_counterexample, name, data)

    # -- 5. unanswered cases and shrinking ---------------------------------------------------

    def store_unanswered(self, entries: list[Entry]) -> None:
        """Store a counterexample for the first unanswered case (a raise, a refused scene) of
        the first ``counterexamples_per_task`` batches of each task that had one, under
        api.no_raise / api.builds with the property that ran it as ``via_property``.

        The case is regenerated here and stored as it was (a raise narrowed to one ray
        replays on that ray alone); the batches are taken in batch order, so which cases are
        stored does not depend on the number of workers.
        """
        for e in entries:
            if e.status is not None:
                continue
            for fam, prec, _, _ in e.tasks:
                recs = sorted(
                    (
                        r
                        for r in self.records.values()
                        if r["kind"] == "batch"
                        and (r["property"], r["target"], r["family"], r["precision"])
                        == (e.prop, e.target, fam, prec)
                        and r["outcome"].get("unanswered")
                    ),
                    key=lambda r: r["batch"],
                )
                for kind, prop_id in UNANSWERED_KINDS.items():
                    found = [r for r in recs if kind in r["outcome"]["unanswered"]]
                    for r in found[: self.spec.counterexamples_per_task]:
                        self._write_unanswered(r, kind, prop_id)

    def _write_unanswered(self, rec: dict[str, Any], kind: str, prop_id: str) -> None:
        u = rec["outcome"]["unanswered"][kind]
        index = u["failures"][0]
        name = counterexample_name(
            prop_id, rec["target"], rec["family"], rec["precision"], rec["batch"], index
        )
        if (self.store.counterexamples / name).exists() or self.write_error is not None:
            return
        what = "its intersect() or occluded() raised" if kind == "raise" else "its factory raised"
        case = self._case(rec, index)
        self._write_cx(
            name,
            rec,
            index,
            {
                "property": prop_id,
                "via_property": rec["property"],
                "case": case,
                "original_case": case,
                "shrunk": False,
                "shrink": None,
                "still_violates": True,
                "oracle_answer": {"expected": "an answer"},
                "target_answer": {"outcome": kind, "detail": f"{what}: {u['error']}"},
            },
        )
        self.log(
            f"{prop_id}: {rec['target']} {'raised' if kind == 'raise' else 'refused the scene'} "
            f"on case {index} of {rec['property']}/{rec['family']} batch {rec['batch']}: {name}"
        )

    def shrink_all(self, entries: list[Entry]) -> None:
        if self.write_error is not None:
            return  # nothing more can be stored; resume shrinks them
        wanted: list[tuple[str, dict[str, Any]]] = []
        for e in entries:
            if e.status is not None or e.prop not in REGISTRY or REGISTRY[e.prop].runner_level:
                continue
            if REGISTRY[e.prop].metric_only:
                continue
            for fam, prec, _, _ in e.tasks:
                recs = sorted(
                    (
                        r
                        for r in self.records.values()
                        if r["kind"] == "batch"
                        and r["property"] == e.prop
                        and r["target"] == e.target
                        and r["family"] == fam
                        and r["precision"] == prec
                        and r["outcome"]["failures"]
                    ),
                    key=lambda r: r["batch"],
                )
                for r in recs[: self.spec.counterexamples_per_task]:
                    index = r["outcome"]["failures"][0]
                    name = counterexample_name(e.prop, e.target, fam, prec, r["batch"], index)
                    if not (self.store.counterexamples / name).exists():
                        wanted.append(
                            (
                                name,
                                {
                                    **{
                                        k: r[k]
                                        for k in (
                                            "property",
                                            "target",
                                            "family",
                                            "params",
                                            "precision",
                                            "batch",
                                            "seed",
                                            "n_cases",
                                        )
                                    },
                                    "index": index,
                                },
                            )
                        )
        if not wanted:
            return
        self.log(f"shrinking {len(wanted)} counterexample(s)")
        pending = {}

        def submit(name: str, job: dict[str, Any], shrink: bool) -> None:
            rem = self.remaining()
            t = self.spec.shrink_time if rem is None else max(1.0, min(self.spec.shrink_time, rem))
            full = {**job, "op": "shrink", "shrink": shrink, "shrink_time": t}
            pending[name] = job
            self.pool.submit(("shrink", name, shrink), full, t + self.spec.batch_timeout)

        for name, job in wanted:
            submit(name, job, True)

        def handle(ev: Event) -> None:
            _, name, shrink = ev.job_id
            job = pending.pop(name)
            if ev.kind == "ok":
                res = ev.reply["result"]
                self._write_cx(
                    name,
                    job,
                    job["index"],
                    {
                        "property": job["property"],
                        "case": res["case"],
                        "original_case": res["original_case"],
                        "shrunk": res["shrink"] is not None,
                        "shrink": res["shrink"],
                        "still_violates": res["violates"],
                        "oracle_answer": res["oracle_answer"],
                        "target_answer": res["target_answer"],
                    },
                )
            elif shrink:
                self.log(f"shrinking {name} failed ({ev.kind}); storing it unshrunk")
                submit(name, job, False)
            else:
                detail = ev.reply.get("error") or f"worker {ev.kind} (exit code {ev.exitcode})"
                case = self._case(job, job["index"])
                self._write_cx(
                    name,
                    job,
                    job["index"],
                    {
                        "property": job["property"],
                        "case": case,
                        "original_case": case,
                        "shrunk": False,
                        "shrink": None,
                        "still_violates": True,
                        "oracle_answer": {"error": f"describe_case failed: {detail}"},
                        "target_answer": {"error": f"describe_case failed: {detail}"},
                    },
                )

        self.drain(handle, lambda: not pending)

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
                self.pool.submit(key, job, self.spec.batch_timeout * 10)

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
                            "case": worst["case"],
                            "original_case": worst["original_case"],
                            "shrunk": worst["shrink"] is not None,
                            "shrink": worst["shrink"],
                            "still_violates": True,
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


def _resolve_properties(spec: CampaignSpec) -> list[Property]:
    ids = spec.properties or sorted(REGISTRY)
    props = [get_property(p) for p in ids]
    return [p for p in props if not p.runner_level]


def run_campaign(
    spec: CampaignSpec,
    out: str | Path,
    *,
    log: Callable[[str], None] | None = None,
    executor: Executor | None = None,
) -> CampaignResult:
    """Run (or resume) ``spec`` into the results directory ``out``; see the module docs.

    ``executor(spec, log_dir)`` builds what runs the jobs instead of the local :class:`Pool`:
    any object with the Pool's ``submit``, ``wait``, ``free``, ``busy`` and ``close`` (for
    example :func:`harness.campaign.dask_executor.dask_executor`). Records are keyed by batch
    and built from the jobs' answers only, so the executor never changes the results.
    """
    if log is None:

        def log(msg: str) -> None:
            print(f"robustray: {msg}", file=sys.stderr, flush=True)

    import_plugins(spec.plugins)
    props = _resolve_properties(spec)  # unknown ids fail here, before anything is written
    for fam in sorted({f for p in props for f in (spec.families or p.families)}):
        get_family(fam)
    store = ResultsStore(out)
    resumed = store.open(spec, environment())
    run = _Run(spec, store, log, executor)
    if resumed:
        log(f"resuming {store.root}: {len(run.records)} stored record(s)")
    try:
        run.load_targets()
        entries = run.plan(props)
        jobs = run.batch_jobs(entries)
        complete = run.run_batches(jobs)
        run.store_unanswered(entries)
        run.shrink_all(entries)
        if spec.hunt:
            run.hunt_all(entries)
    finally:
        run.pool.close()
    summary = build_summary(spec, entries, run.records, store.list_counterexamples(), complete)
    if run.stored(store.write_summary, summary) and run.write_error is None:
        # The report's accuracy-against-speed chart needs each target's throughput measured
        # in the same run; record() skips targets already stored, so a resume is cheap.
        from .throughput import record

        usable = [t for t in spec.targets if t not in run.unusable]
        run.stored(record, store.root, usable, plugins=spec.plugins)
    code = exit_code((r["status"] for r in summary["properties"]), bool(run.unusable))
    if run.write_error is not None:
        code = max(code, ERR)  # an error, below violations and unusable targets (section 7.5)
    return CampaignResult(store.root, summary, code, resumed, dict(run.unusable), run.write_error)
