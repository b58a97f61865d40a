"""The campaign runner: plan, run batches in isolated workers, narrow deaths, shrink, summarise.

The runner holds the orchestration: the order of the phases, the jobs it sends to the
workers and what it stores from their answers. Each concept it orchestrates has its module:
:mod:`.planning` (rows, tasks, batches), :mod:`.narrowing` (bisecting a batch a worker died
on), :mod:`.counterexamples` (names, content and choice of the stored cases),
:mod:`.shrinkjobs` (what is shrunk, within one shared budget) and :mod:`.summary`.

Flow of :func:`run_campaign`:

1. import the catalogue and plugins; open (or resume) the results directory;
2. load every target in a worker (a crash or TargetUnusable there makes it unusable: exit 3);
3. plan (property, target, family, precision) tasks; the property's case count is split
   evenly over its tasks; each task is cut into seeded batches (:func:`.spec.batch_seed`);
4. run every batch not already in results.jsonl, round-robin over tasks so a time budget
   leaves every property some cases (the same batch of a case group's tasks runs as one job,
   :func:`.planning.batch_jobs`); before a batch is sent its description is written to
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
(:func:`.planning.batch_jobs`), so the runner's memory does not grow with ``--cases``.

One run per results directory (the store's lock), at most :func:`~.spec.max_workers` local
workers, and the throughput measurement (:meth:`CampaignResult.measure_throughput`) within
the run's limits: at most ``batch_timeout`` per target, and at most the time budget when
there is one.
"""

from __future__ import annotations

import sys
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from harness.exitcodes import ERR, exit_code
from harness.properties import REGISTRY, BatchOutcome, Property, TargetInfo

from .counterexamples import (
    PROBE_PROPERTY,
    counterexample_data,
    counterexample_name,
    cx_job,
    describe_failed_body,
    fault_body,
    fp_body,
    fp_cases,
    hunt_body,
    probe_case,
    regenerate_case,
    runner_body,
    runner_name,
    shrunk_body,
    slug,
    unanswered_cases,
)
from .environment import environment
from .errors import ResultsNotWritable
from .jsonio import decimal_view
from .narrowing import DEATH_PROPERTY, BatchGroup, death_detail, death_kind
from .planning import batch_counts, batch_jobs, job_key, plan, resolve_properties
from .pool import Event, Pool
from .progress import Progress
from .registry import check_family_kinds, get_family, import_plugins
from .sameanswers import BUILTINS
from .shrinkjobs import ShrinkQueue, shrink_selection
from .spec import CampaignSpec, batch_seed, cpu_count, max_workers
from .store import FORMAT_VERSION, ResultsStore
from .summary import Entry, build_summary, kept_score

__all__ = ["CampaignResult", "Executor", "run_campaign"]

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
                kind = death_kind(ev.kind)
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
        """Store the probe scene (:func:`~.counterexamples.probe_case`) as the target's
        api.no_crash / api.no_hang counterexample, so that ``robustray replay`` runs it
        under tri.interior_hit once the target no longer dies on it."""
        prop_id = DEATH_PROPERTY[fault["kind"]]
        name = counterexample_name(prop_id, target, "probe", "float32", "probe", 0)
        job = {"target": target, "family": "random", "params": {}, "precision": "float32"}
        what = self._death_detail(fault) + " on the one-triangle probe scene, before any batch"
        body = fault_body(prop_id, PROBE_PROPERTY, probe_case(), fault, what)
        self._write_cx(name, job, None, body)
        verb = "crashed" if fault["kind"] == "crash" else "hung"
        self.log(f"{prop_id}: {target} {verb} on the one-triangle probe: {name}")

    # -- 3. plan (:mod:`.planning`) ----------------------------------------------------------

    def plan(self, props: list[Property]) -> list[Entry]:
        return plan(self.spec, props, self.infos, self.unusable, self.probe_faults)

    # -- 4. batches, deaths narrowed (:mod:`.narrowing`) -------------------------------------

    def run_batches(self, entries: list[Entry]) -> bool:
        """Run the batches of the plan not yet stored; True when all of them are stored."""
        counts = batch_counts(entries)
        stored = sum(
            1
            for r in self.records.values()
            if r["kind"] == "batch"
            and r["batch"]
            < counts.get((r["property"], r["target"], r["family"], r["precision"]), 0)
        )
        progress = Progress(sum(counts.values()), stored, "batches")
        self.tick = progress.tick
        groups: dict[str, BatchGroup] = {}
        # The units run as one job (their jobs by key), until their answer comes.
        together: dict[tuple[str, ...], dict[str, dict[str, Any]]] = {}
        todo = batch_jobs(self.spec, entries)
        state = {"exhausted": False, "skipped": False}

        def run_alone(key: str, job: dict[str, Any]) -> None:
            groups[key] = BatchGroup(key, job, pending=1)
            self.submit((key, None), job, self.spec.batch_timeout)

        def submit_ready() -> None:
            while not state["exhausted"] and self.pool.free:
                if self._stopped():
                    return
                unit = next(todo, None)
                if unit is None:
                    state["exhausted"] = True
                    return
                jobs = {}
                for job in unit:
                    key = job_key(job)
                    if key in self.records:
                        continue
                    if job["target"] in self.unusable:
                        state["skipped"] = True
                        continue
                    if not self.stored(self.store.write_inflight, key, job):
                        return  # on disk before the worker sees it, or not at all
                    jobs[key] = job
                if len(jobs) == 1:
                    run_alone(*next(iter(jobs.items())))
                elif jobs:
                    keys = tuple(jobs)
                    together[keys] = jobs
                    first = jobs[keys[0]]
                    props = [j["property"] for j in jobs.values()]
                    timeout = self.spec.batch_timeout * len(jobs)
                    self.submit(("together", keys), {**first, "properties": props}, timeout)

        def finished(g: BatchGroup) -> None:
            self._finish(g)
            counted = not REGISTRY[g.job["property"]].metric_only
            progress.update(g.outcome.violations if counted else 0)

        def handle_together(ev: Event) -> None:
            jobs = together.pop(ev.job_id[1])
            if ev.kind != "ok":
                # Each job again on its own, where an error is its property's alone and a
                # death is narrowed as any batch's is.
                for key, job in jobs.items():
                    run_alone(key, job)
                return
            for (key, job), res in zip(jobs.items(), ev.reply["result"]["outcomes"], strict=True):
                g = BatchGroup(key, job, outcome=BatchOutcome.from_json(res["outcome"]))
                g.elapsed = res["elapsed"]
                g.add_fp(res.get("fp_environment"))
                finished(g)

        def handle(ev: Event) -> None:
            if ev.job_id[0] == "together":
                handle_together(ev)
                submit_ready()
                return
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
                dead = list(range(g.job["n_cases"])) if indices is None else indices
                g.died(death_kind(ev.kind), dead, ev.exitcode, ev.log, self.spec.max_crash_rays)
            part = g.next_part()
            if part is not None:
                self.submit((key, part), {**g.job, "indices": part}, self.spec.batch_timeout)
            if g.pending == 0:
                finished(g)
                del groups[key]
            submit_ready()

        submit_ready()
        self.drain(
            handle,
            lambda: not groups and not together and (state["exhausted"] or self._stopped()),
        )
        progress.close()
        return state["exhausted"] and not state["skipped"]

    def mark_unfinished(self, entries: list[Entry]) -> None:
        """Say why a row's batches did not all run when its target became unusable during
        the run (the summary would otherwise blame the time budget)."""
        if not self.unusable:
            return
        counts = batch_counts(entries)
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

    def _finish(self, g: BatchGroup) -> None:
        """Store the rays that killed workers on the batch, then the batch's record."""
        job = g.job
        for c in g.crashes:
            prop_id = DEATH_PROPERTY[c["kind"]]
            name = runner_name(prop_id, job, c["index"])
            case = regenerate_case(job, c["index"])
            body = fault_body(prop_id, job["property"], case, c, self._death_detail(c))
            self._write_cx(name, job, c["index"], body)
            verb = "crashed" if c["kind"] == "crash" else "hung"
            self.log(
                f"{prop_id}: {job['target']} {verb} on case {c['index']} of "
                f"{job['property']}/{job['family']} batch {job['batch']}: {name}"
            )
        for d in g.unreproduced():
            self.log(
                f"{DEATH_PROPERTY[d['kind']]}: {job['target']}'s worker died "
                f"({d['kind']}, exit code {d['exitcode']}) on {job['property']}/"
                f"{job['family']} batch {job['batch']}, and no part of it dies again alone"
            )
        record = g.record()
        if self.stored(self.store.append, record):
            self.records[g.key] = record
            self.stored(self.store.clear_inflight, g.key)

    def _death_detail(self, fault: dict[str, Any]) -> str:
        return death_detail(fault, self.spec.batch_timeout)

    # -- counterexample files (:mod:`.counterexamples`) --------------------------------------

    def _write_cx(
        self, name: str, job: dict[str, Any], index: int | None, body: dict[str, Any]
    ) -> None:
        path = self.store.counterexamples / name
        info = self.infos.get(job["target"])
        data = counterexample_data(
            path,
            job,
            index,
            body,
            seed=self.spec.seed,
            plugins=self.spec.plugins,
            contract=None if info is None else info.contract.to_json(),
        )
        self.stored(self.store.write_counterexample, name, data)

    def _unstored(self, name: str) -> bool:
        """The counterexample ``name`` is still to store, and the directory can take it."""
        return not (self.store.counterexamples / name).exists() and self.write_error is None

    # -- 5. unanswered cases, the floating-point environment, shrinking ---------------------

    def store_unanswered(self, entries: list[Entry]) -> None:
        """Store a counterexample for the first unanswered case (a raise, a refused scene) of
        the first ``counterexamples_per_task`` batches of each task that had one
        (:func:`~.counterexamples.unanswered_cases`), under api.no_raise / api.builds with
        the property that ran it as ``via_property``; the case is regenerated here and
        stored as it was (a raise narrowed to one ray replays on that ray alone)."""
        per_task = self.spec.counterexamples_per_task
        for rec, kind, prop_id in unanswered_cases(entries, self.records, per_task):
            u = rec["outcome"]["unanswered"][kind]
            index = u["failures"][0]
            name = runner_name(prop_id, rec, index)
            if not self._unstored(name):
                continue
            what = (
                "its intersect() or occluded() raised" if kind == "raise" else "its factory raised"
            )
            job = cx_job(rec, index)
            answer = {"outcome": kind, "detail": f"{what}: {u['error']}"}
            body = runner_body(prop_id, rec["property"], regenerate_case(job, index), answer)
            self._write_cx(name, job, index, body)
            did = "raised" if kind == "raise" else "refused the scene"
            self.log(
                f"{prop_id}: {rec['target']} {did} on case {index} of "
                f"{rec['property']}/{rec['family']} batch {rec['batch']}: {name}"
            )

    def fp_counterexamples(self) -> None:
        """Store, per target, the first case whose answering call changed the floating-point
        environment (:func:`~.counterexamples.fp_cases`), as an ``api.fp_environment``
        counterexample; it is not shrunk."""
        for rec in fp_cases(self.records).values():
            fp = rec["fp_environment"]
            index = fp["rows"][0]
            job = cx_job(rec, index)
            name = runner_name("api.fp_environment", rec, index)
            if not self._unstored(name):
                continue
            body = fp_body(job["property"], regenerate_case(job, index), fp["first"])
            self._write_cx(name, job, index, body)
            self.log(f"api.fp_environment: {fp['first']}: {name}")

    def shrink_all(self, entries: list[Entry]) -> None:
        """Shrink the violations :func:`~.shrinkjobs.shrink_selection` picks, on every
        worker within the phase's one wall budget (:class:`~.shrinkjobs.ShrinkQueue`), and
        store each; a job whose shrinking fails is described again unshrunk."""
        if self.write_error is not None:
            return  # nothing more can be stored; resume shrinks them
        firsts, worsts = shrink_selection(
            entries, self.records, self.spec.counterexamples_per_task, self.store.counterexamples
        )
        if not firsts and not worsts:
            return
        self.log(
            f"shrinking {len(firsts)} first and {len(worsts)} worst counterexample(s)"
            if worsts
            else f"shrinking {len(firsts)} counterexample(s)"
        )
        jobs = ShrinkQueue(
            firsts,
            worsts,
            budget=self.spec.shrink_phase_budget,
            shrink_time=self.spec.shrink_time,
            workers=self.pool.size,
        )
        failed = jobs.failed

        def start_ready() -> None:
            while jobs.ready and self.pool.free:
                name, job, shrink, t = jobs.start()
                full = {**job, "op": "shrink", "shrink": shrink, "shrink_time": t}
                self.submit(("shrink", name, shrink), full, t + self.spec.batch_timeout)

        start_ready()

        def handle(ev: Event) -> None:
            _, name, shrink = ev.job_id
            if ev.kind == "ok":
                job = jobs.answered(name, ev.reply["result"]["shrink"])
                body = shrunk_body(job, ev.reply["result"])
                if name in failed:  # stored unshrunk: a resumed campaign shrinks it again
                    body["shrink_failed"] = failed[name]
                self._write_cx(name, job, job["index"], body)
                jobs.first_stored(name, kept_score(body))
            elif shrink:
                job = jobs.answered(name, None)
                failed[name] = _job_failure(ev, self.spec.shrink_time + self.spec.batch_timeout)
                self.log(f"shrinking {name} failed ({failed[name]}); storing it unshrunk")
                jobs.queue(name, job, False)
            else:
                job = jobs.answered(name, None)
                detail = ev.reply.get("error") or f"worker {ev.kind} (exit code {ev.exitcode})"
                failed.setdefault(name, _job_failure(ev, self.spec.batch_timeout))
                case = regenerate_case(job, job["index"])
                body = describe_failed_body(job, case, detail, failed[name])
                self._write_cx(name, job, job["index"], body)
                jobs.first_stored(name, False)

        def handle_and_start(ev: Event) -> None:
            handle(ev)
            start_ready()

        self.drain(handle_and_start, jobs.done)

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
            hunt_name = f"{job['property']}__{slug(job['target'])}__{job['precision']}.json"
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
                    cx = {**job, "params": {}, "seed": job["seed"]}
                    self._write_cx(name, cx, None, hunt_body(job, worst))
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
    props = resolve_properties(spec)  # unknown ids fail here, before anything is written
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
