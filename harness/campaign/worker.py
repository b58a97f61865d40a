"""The worker process: loads targets (cached per worker), runs jobs, answers in JSON.

Jobs and answers cross the pipe as JSON bytes, never pickles: a worker runs foreign code, and
the runner never unpickles what such a process sends (docs/design.md section 9).

faulthandler writes into the worker's log file: on SIGSEGV, SIGABRT, SIGBUS, SIGFPE or
SIGILL it dumps the Python stacks, and each job arms ``dump_traceback_later(timeout)`` so a
hang leaves its stacks there too before the runner kills the process (a process killed
without a dump leaves no trace of where it hung).
The log is truncated when a job starts, so after a death it holds that job's story only.

The target's prints go to the worker's stdout and stderr, a file of the results directory
(``workers/worker-N.out``, opened by the pool), truncated when a job starts and capped at
:data:`OUTPUT_CAP` bytes per job: a target that prints a lot fills neither the disk nor a
pipe, and where the harness's own output goes never reaches a check.

The worker ends with the runner (:mod:`.procs`): the kernel kills it when its parent dies
(Linux), and a watchdog thread ends its process group when the control pipe hangs up or when
a job overruns its timeout by :data:`SELF_KILL_AFTER` seconds without the runner having
killed it. The same thread enforces the output cap.

With ``"clock": "target"`` (``robustray replay``) only the target's own calls count against
the job's timeout: the worker times every call into the target (loading it, building
scenes, ``intersect``, ``occluded``, a plugin target's methods) and tells the runner when one
starts, with the time left, and when it ends.
"""

from __future__ import annotations

import contextlib
import dataclasses
import faulthandler
import json
import os
import stat
import sys
import threading
import time
import traceback
from collections.abc import Callable, Iterator
from multiprocessing.connection import Connection
from typing import Any, TextIO

import numpy as np

from harness.allocator import keep_freed_memory
from harness.families import array_to_json
from harness.properties import MAX_FAILURES, BatchOutcome, Metric, Worst, get_property
from harness.targets import fpenv
from harness.targets.validation import recording_rays

from .errors import TargetUnusable
from .jsonio import dumps
from .procs import die_with_parent, end_own_group, watch_parent
from .registry import (
    get_family,
    import_plugins,
    job_batch,
    load_target,
    precision_named,
    target_info,
)
from .sameanswers import compare_case
from .shrink import shrink_json

__all__ = ["OUTPUT_CAP", "SELF_KILL_AFTER", "cap_output", "main", "worker_main"]

#: Bytes of a job's stdout and stderr kept in workers/worker-N.out; the rest is discarded.
OUTPUT_CAP = 1 << 20
#: Seconds past a job's timeout after which the worker ends itself (the runner kills it one
#: second after the timeout; this only acts when the runner cannot).
SELF_KILL_AFTER = 10.0
_DISCARDED = f"\n[robustray: output beyond {OUTPUT_CAP} bytes discarded]\n".encode()


class _Guard:
    """State the watchdog thread acts on: the job's own deadline and the output cap."""

    def __init__(self, log: TextIO) -> None:
        self.log = log
        self.deadline: float | None = None  # time.monotonic() after which the worker ends

    def tick(self) -> None:
        cap_output()
        deadline = self.deadline
        if deadline is not None and time.monotonic() > deadline:
            with contextlib.suppress(Exception):
                self.log.write("robustray: the job overran its timeout; the worker ends\n")
                self.log.flush()
                faulthandler.dump_traceback(file=self.log, all_threads=True)
            end_own_group()


#: The watchdog thread and the job's own end both cap the file: one at a time, or both would
#: see it over the cap, both truncate and both append the mark, leaving it over the cap.
_CAP_LOCK = threading.Lock()


def cap_output(fd: int = 1, cap: int = OUTPUT_CAP) -> None:
    """Cut the output file on ``fd`` back to ``cap`` bytes (keeping the first ones) and
    mark the cut; the file is in append mode, so later writes follow the mark."""
    with _CAP_LOCK:
        try:
            st = os.fstat(fd)
            if not stat.S_ISREG(st.st_mode) or st.st_size <= cap:
                return
            os.ftruncate(fd, cap - len(_DISCARDED))
            os.write(fd, _DISCARDED)
        except OSError:
            pass  # the target closed or replaced its stdout: nothing of ours to cap


def _reset_output() -> None:
    """Empty the output file when a job starts, as the log is."""
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(Exception):
            stream.flush()
    with contextlib.suppress(OSError):
        if stat.S_ISREG(os.fstat(1).st_mode):
            os.ftruncate(1, 0)


class _TargetClock:
    """The target's share of a ``"clock": "target"`` job (module docs)."""

    def __init__(
        self, limit: float, note: Callable[[dict[str, Any]], None], log: TextIO, guard: _Guard
    ) -> None:
        self.left = limit
        self.note, self.log, self.guard = note, log, guard
        self.depth = 0
        self.t0 = 0.0

    @contextlib.contextmanager
    def running(self) -> Iterator[None]:
        if self.depth == 0:
            self.note({"clock": "start", "left": self.left})
            faulthandler.dump_traceback_later(max(self.left, 1e-3), exit=False, file=self.log)
            self.guard.deadline = time.monotonic() + max(self.left, 0.0) + SELF_KILL_AFTER
            self.t0 = time.perf_counter()
        self.depth += 1
        try:
            yield
        finally:
            self.depth -= 1
            if self.depth == 0:
                self.left -= time.perf_counter() - self.t0
                faulthandler.cancel_dump_traceback_later()
                self.guard.deadline = None
                self.note({"clock": "stop"})


class _TimedObject:
    """A target object whose method calls run on the target clock.

    ``builds``: the object is a factory, so what its calls return (an intersector) is timed
    too; an intersector's answers are data and are returned as they are.
    """

    def __init__(self, obj: Any, clock: _TargetClock, builds: bool) -> None:
        object.__setattr__(self, "_obj", obj)
        object.__setattr__(self, "_clock", clock)
        object.__setattr__(self, "_builds", builds)

    def __getattr__(self, name: str) -> Any:
        value = getattr(self._obj, name)
        return _TimedCallable(value, self._clock, self._builds) if callable(value) else value


class _TimedCallable(_TimedObject):
    """A target callable (a factory, a method) that runs on the target clock."""

    def __call__(self, *args: Any, **kwargs: Any) -> Any:
        with self._clock.running():
            out = self._obj(*args, **kwargs)
        return _timed_object(out, self._clock) if self._builds else out


def _timed_object(obj: Any, clock: _TargetClock) -> Any:
    """What a factory built, with its methods on ``clock`` (plain data is returned as is)."""
    if obj is None or isinstance(obj, (dict, list, tuple, str, bytes, int, float, np.ndarray)):
        return obj
    cls = _TimedCallable if callable(obj) else _TimedObject
    return cls(obj, clock, builds=False)


def _timed(target: Any, clock: _TargetClock) -> Any:
    """``target`` with every call into foreign code on ``clock``."""
    from harness.targets import TargetInfo as LoadedTarget

    if isinstance(target, LoadedTarget):
        # Harness code (validation, the scene runner) stays outside; the raw factory is timed.
        return dataclasses.replace(target, factory=_TimedCallable(target.factory, clock, True))
    cls = _TimedCallable if callable(target) else _TimedObject
    return cls(target, clock, builds=True)


class _Worker:
    def __init__(self, note: Callable[[dict[str, Any]], None]) -> None:
        self.targets: dict[tuple[str, str], Any] = {}
        self.note = note
        self.clock: _TargetClock | None = None
        self.contract: dict[str, str] | None = None

    def _timing(self) -> contextlib.AbstractContextManager[None]:
        return contextlib.nullcontext() if self.clock is None else self.clock.running()

    def _key(self, spec: str) -> tuple[str, str]:
        return (spec, json.dumps(self.contract, sort_keys=True))

    def target(self, spec: str) -> Any:
        """The loaded target, with the contract terms of the current job over its own."""
        key = self._key(spec)
        if key not in self.targets:
            with self._timing():  # loading runs the target's code (import, probe)
                self.targets[key] = load_target(spec, self.contract)
        t = self.targets[key]
        return t if self.clock is None else _timed(t, self.clock)

    def batch(self, job: dict[str, Any]) -> Any:
        b = job_batch(job)
        if b.n_cases != job["n_cases"]:
            raise RuntimeError(
                f"family {job['family']!r} generated {b.n_cases} cases; {job['n_cases']} "
                "were asked for"
            )
        return b

    # -- operations ------------------------------------------------------------------------

    def op_info(self, job: dict[str, Any]) -> dict[str, Any]:
        """Load a target in two announced stages, so that a death tells which one it was:
        "import" (import and resolve the factory) and "probe" (build the one-triangle probe
        scene and call it: a crash there is the target's ``api.no_crash`` on that ray)."""
        from harness.targets import TargetInfo as LoadedTarget

        spec = job["target"]
        key = self._key(spec)
        if key not in self.targets:
            self.note({"stage": "import"})
            loaded = load_target(spec, self.contract, probe=False)
            if isinstance(loaded, LoadedTarget):
                self.note({"stage": "probe"})
                loaded.probe()
            self.targets[key] = loaded
        return target_info(spec, self.targets[key]).to_json()

    def op_batch(self, job: dict[str, Any]) -> dict[str, Any]:
        if "properties" in job:
            return self._batch_together(job)
        prop = get_property(job["property"])
        target = self.target(job["target"])
        b = self.batch(job)
        indices = job.get("indices")
        if indices is not None:
            b = b.take(indices)
        start = time.perf_counter()
        with fpenv.collect() as changed:
            outcome = _checked(prop, b, target)
        if indices is not None:
            outcome = outcome.remap(indices)
        result = {"outcome": outcome.to_json(), "elapsed": time.perf_counter() - start}
        fp = _fp_report(changed, indices)
        if fp is not None:
            result["fp_environment"] = fp
        return result

    def _batch_together(self, job: dict[str, Any]) -> dict[str, Any]:
        """The batch checked by every property of ``job["properties"]`` (one case group) in
        one :meth:`~harness.properties.Property.check_group`: one outcome per property, each
        with an even share of the time. An exception fails the whole job (the runner then
        runs each property's job on its own)."""
        props = [get_property(p) for p in job["properties"]]
        if len({p.case_group for p in props}) != 1 or props[0].case_group is None:
            raise ValueError(
                f"properties={job['properties']} must share one case group to be checked together"
            )
        target = self.target(job["target"])
        b = self.batch(job)
        start = time.perf_counter()
        with fpenv.collect() as changed:
            outcomes = type(props[0]).check_group(props, b, target)
        share = (time.perf_counter() - start) / len(props)
        fp = _fp_report(changed, None)
        out = []
        for prop, outcome in zip(props, outcomes, strict=True):
            _counted(prop, b, outcome)
            res = {"outcome": outcome.to_json(), "elapsed": share}
            if fp is not None:
                res["fp_environment"] = fp
            out.append(res)
        return {"outcomes": out}

    def op_shrink(self, job: dict[str, Any]) -> dict[str, Any]:
        """Shrink one case (``job["case"]``, or case ``index`` of the job's batch) and describe
        the original and the shrunk form. With ``keep_score`` a step is kept only if the
        shrunk case scores at least as high as the original (the worst counterexample of a
        row, docs/design.md section 7.2: shrinking toward simpler values must not trade its
        magnitude for simplicity). ``joined: false`` judges each candidate alone instead of
        joined with the leaf's others (what ``bench/shrink.py`` compares against)."""
        prop = get_property(job["property"])
        target = self.target(job["target"])
        src = get_family(job["family"])
        if "case" in job:
            case = src.from_json(job["case"])
        else:
            case = self.batch(job).take([job["index"]])
        original = case.to_json()
        # A shrunk case keeps the original's non-degeneracy (harness.families.domain): a
        # violation on a point box with a zero direction is true but unreadable.
        from harness.families import concat
        from harness.families.domain import admits, features

        keep = features(case)
        floor: list[float] = []  # the original's score, when the shrunk case must keep it

        def case_of(tree: dict[str, Any]) -> Any:
            """The one case ``tree`` rebuilds that keeps the original's features; None when
            the family rejects the tree or it is no such case."""
            try:
                c = src.from_json(tree)
                return c if c.n_cases == 1 and admits(c, keep) else None
            except TargetUnusable:
                raise
            except Exception:
                return None  # a candidate the family rejects is not simpler

        def verdict(c: Any) -> tuple[Worst, dict[str, Any]] | None:
            """The violation of case ``c`` (from :func:`case_of`) with its score, and its
            failure signature; None when it holds or is no case."""
            if c is None:
                return None
            try:
                # Property.judge_signed: one check() with the metrics off (asked thousands of
                # times), its outcome and the case's failure signature.
                outcome, sig = prop.judge_signed(c, target)
            except TargetUnusable:
                raise
            except Exception:
                return None  # a candidate the check rejects is not simpler
            return (outcome.worst, sig) if outcome.violations else None

        first = verdict(case_of(original))
        violates = first is not None
        original_score = None if first is None else first[0].score
        # A shrunk case must fail the same way, not merely fail: the same sub-claim, oracle
        # kind and crossing certificate (Property.failure_signature).
        signature = None if first is None else first[1]
        if job.get("keep_score") and original_score is not None:
            floor.append(original_score)

        def kept(violated: bool, score: float | None, sig: dict[str, Any] | None) -> bool:
            """A verdict that fails the original's way (and keeps its score if it must)."""
            if not violated or sig != signature:
                return False
            return not floor or (score is not None and score >= floor[0])

        def fails(c: Any) -> bool:
            """Whether case ``c`` (from :func:`case_of`) fails as the original does."""
            v = verdict(c)
            return v is not None and kept(True, v[0].score, v[1])

        def still_fails(tree: dict[str, Any]) -> bool:
            return fails(case_of(tree))

        def judge_many(trees: list[dict[str, Any]]) -> list[bool]:
            """:func:`still_fails` of every tree, from one check of the trees' cases joined
            into one batch (:func:`harness.families.concat`); tree by tree where they cannot
            be joined or the joined check raises."""
            cases = [case_of(tree) for tree in trees]
            rows = [i for i, c in enumerate(cases) if c is not None]
            joined = concat([cases[i] for i in rows]) if rows else None
            judged = None
            if joined is not None:
                try:
                    judged = prop.judge_cases(joined, target)
                except TargetUnusable:
                    raise
                except Exception:
                    judged = None  # some candidate the check rejects: judged alone below
            if judged is None:
                return [fails(c) for c in cases]
            out = [False] * len(trees)
            for i, j in zip(rows, judged, strict=True):
                out[i] = kept(*j)
            return out

        stats = None
        shrunk = original
        if violates and job.get("shrink", True):
            shrunk, stats = shrink_json(
                original,
                still_fails,
                judge_many=judge_many if job.get("joined", True) else None,
                time_limit=job["shrink_time"],
            )
            case = src.from_json(shrunk)
            # Re-serialise: the shrinker edits the exact leaves only, and a family may write
            # derived text (decimals) beside them.
            shrunk = case.to_json()
        oracle, answer, rays = _described(prop, case, target)
        result = {
            "case": shrunk,
            "original_case": original,
            "violates": violates,
            "signature": signature,
            "shrink": None if stats is None else stats.to_json(),
            "oracle_answer": oracle,
            "target_answer": answer,
            "target_rays": rays,
            "original_score": _hex(original_score),
            "score": _hex(original_score),
        }
        if stats is not None and stats.accepted == 0:
            # Nothing accepted: the shrunk form is the original, judged and described above
            # (a shrink stopped early by the shared budget often ends so: not twice the work).
            result["original"] = {
                "oracle_answer": oracle,
                "target_answer": answer,
                "target_rays": rays,
            }
        elif stats is not None:
            now = verdict(case_of(shrunk))
            result["score"] = _hex(None if now is None else now[0].score)
            oracle0, answer0, rays0 = _described(prop, src.from_json(original), target)
            result["original"] = {
                "oracle_answer": oracle0,
                "target_answer": answer0,
                "target_rays": rays0,
            }
        return result

    def op_replay(self, job: dict[str, Any]) -> dict[str, Any]:
        prop = get_property(job["property"])
        target = self.target(job["target"])
        case = get_family(job["family"]).from_json(job["case"])
        outcome = prop.check(case, target)
        oracle, answer, rays = _described(prop, case, target)
        return {
            "outcome": outcome.to_json(),
            "signature": prop.failure_signature(case, target),
            "oracle_answer": oracle,
            "target_answer": answer,
            "target_rays": rays,
        }

    def op_same_answers(self, job: dict[str, Any]) -> dict[str, Any]:
        """Whether each built-in target of ``job["builtins"]`` answers the stored case's calls
        as the target did (:mod:`harness.campaign.sameanswers`)."""
        from harness.targets import load_target as load_builtin

        prop = get_property(job["property"])
        target = self.target(job["target"])
        case = get_family(job["family"]).from_json(job["case"])
        others: dict[str, Any] = {}
        unavailable: dict[str, str] = {}
        for name in job["builtins"]:
            key = (name, "builtin")
            try:
                if key not in self.targets:
                    self.targets[key] = load_builtin(name)
                others[name] = self.targets[key]
            except TargetUnusable as exc:
                others[name] = None
                unavailable[name] = str(exc).splitlines()[0]
        return {"same_as": compare_case(prop, case, target, others), "unavailable": unavailable}

    def op_hunt(self, job: dict[str, Any]) -> dict[str, Any]:
        prop = get_property(job["property"])
        target = self.target(job["target"])
        result = _hunt(
            prop, target, precision_named(job["precision"]), job["examples"], job["seed"]
        )
        worst = result["worst"]
        if worst is not None:
            # Shrink a violating worst case like any counterexample, then describe it.
            described = self.op_shrink({**job, "case": worst["case"], "shrink": worst["violates"]})
            worst.update(described)
        return result


def _hex(x: float | None) -> str | None:
    return None if x is None else float.hex(x)


def _described(prop: Any, case: Any, target: Any) -> tuple[Any, Any, list[dict[str, Any]]]:
    """``prop.describe_case`` and the rays the target received while it ran
    (:func:`harness.targets.validation.recording_rays`), arrays in exact JSON form."""
    with recording_rays() as calls:
        oracle, answer = prop.describe_case(case, target)
    rays = [
        {
            "method": c["method"],
            **{k: array_to_json(c[k]) for k in ("origins", "directions", "tmax")},
        }
        for c in calls
    ]
    return oracle, answer, rays


def _checked(prop: Any, batch: Any, target: Any) -> BatchOutcome:
    """Run the check; an exception (other than TargetUnusable) becomes the outcome's error."""
    try:
        outcome = prop.check(batch, target)
    except TargetUnusable:
        raise
    except Exception as exc:
        return BatchOutcome(errors=f"{type(exc).__name__}: {exc}\n{traceback.format_exc()}")
    _counted(prop, batch, outcome)
    return outcome


def _fp_report(changed: Any, indices: list[int] | None) -> dict[str, Any] | None:
    """api.fp_environment: the cases (of the whole batch, when the job ran the part
    ``indices``) answered by calls that changed the environment; None when none did."""
    if not changed.rows:
        return None
    rows = sorted(changed.rows)
    if indices is not None:
        rows = sorted(indices[i] for i in rows)
    return {"cases": len(rows), "rows": rows[:MAX_FAILURES], "first": changed.first}


def _counted(prop: Any, batch: Any, outcome: Any) -> None:
    """Refuse a check's answer that is no BatchOutcome or does not count every case."""
    if not isinstance(outcome, BatchOutcome):
        raise TypeError(f"{prop.id}.check returned {type(outcome).__name__}, not BatchOutcome")
    if outcome.cases + outcome.n_unanswered != batch.n_cases and outcome.errors is None:
        raise ValueError(
            f"{prop.id}.check counted {outcome.cases} cases and {outcome.n_unanswered} "
            f"unanswered on a batch of {batch.n_cases}"
        )


def _hunt(prop: Any, target: Any, prec: Any, examples: int, seed: int) -> dict[str, Any]:
    """Hypothesis-guided search for the case with the largest score (hypothesis.target)."""
    import hypothesis
    from hypothesis import HealthCheck, Phase, settings

    strategy = prop.hunt_strategy(prec)
    state: dict[str, Any] = {"outcome": BatchOutcome(), "scores": [], "worst": None}

    @settings(
        max_examples=examples,
        database=None,
        deadline=None,
        derandomize=False,
        phases=[Phase.generate, Phase.target],
        suppress_health_check=list(HealthCheck),
        verbosity=hypothesis.Verbosity.quiet,
    )
    @hypothesis.seed(seed)
    @hypothesis.given(strategy)
    def search(case: Any) -> None:
        outcome = prop.check(case, target)
        score = float(prop.score(case, target))
        if score == score and abs(score) != float("inf"):  # target() needs a finite score
            hypothesis.target(score, label=f"{prop.id} score")
        state["outcome"] = state["outcome"].merge(
            BatchOutcome(
                cases=outcome.cases,
                violations=outcome.violations,
                undecided=outcome.undecided,
                metrics=outcome.metrics,
            )
        )
        state["scores"].append(score)
        worst = state["worst"]
        if worst is None or score > worst[0]:
            state["worst"] = (score, case.to_json(), outcome.violations > 0)

    search()
    metric = Metric.of(state["scores"]) if state["scores"] else Metric()
    outcome = state["outcome"]
    outcome.metrics["hunt.score"] = metric
    worst = state["worst"]
    result: dict[str, Any] = {"outcome": outcome.to_json(), "worst": None}
    if worst is not None:
        score, case_json, violates = worst
        result["worst"] = {"score": score, "case": case_json, "violates": violates}
    return result


def worker_main(
    conn: Any,
    plugins: list[str],
    log_path: str,
    control_fd: int | None = None,
    parent_death_signal: bool = False,
) -> None:
    """Serve jobs read from ``conn`` until "stop" or EOF; answers go to ``conn`` too.

    ``conn`` needs ``recv_bytes`` and ``send_bytes``; :func:`main` builds it from two pipe
    descriptors and passes the reading one as ``control_fd`` for the watchdog.
    ``parent_death_signal``: the parent started this worker from its main thread, so the
    kernel's parent-death signal may be used (:func:`~.procs.die_with_parent`).
    """
    if parent_death_signal:
        die_with_parent()
    keep_freed_memory()  # before any job: the checks' numpy temporaries reuse freed pages
    # Kept open for the life of the process: faulthandler writes into its descriptor.
    log = open(log_path, "w", encoding="utf-8")
    faulthandler.enable(file=log, all_threads=True)
    guard = _Guard(log)
    if control_fd is not None:
        watch_parent(control_fd, guard.tick)
    try:
        import_plugins(plugins)
    except Exception:
        conn.send_bytes(json.dumps({"ready": False, "error": traceback.format_exc()}).encode())
        return

    def note(progress: dict[str, Any]) -> None:
        conn.send_bytes(json.dumps({"progress": progress}).encode())

    worker = _Worker(note)
    conn.send_bytes(json.dumps({"ready": True, "pid": os.getpid()}).encode())
    while True:
        try:
            job = json.loads(conn.recv_bytes())
        except EOFError:
            return  # the runner went away
        if job["op"] == "stop":
            return
        log.seek(0)
        log.truncate()
        log.flush()
        _reset_output()
        timeout = job.get("timeout")
        worker.clock = None
        if timeout and job.get("clock") == "target":
            worker.clock = _TargetClock(timeout, note, log, guard)
        elif timeout:
            faulthandler.dump_traceback_later(timeout, exit=False, file=log)
            guard.deadline = time.monotonic() + timeout + SELF_KILL_AFTER
        try:
            worker.contract = job.get("contract")
            result = getattr(worker, f"op_{job['op']}")(job)
            reply = {"ok": True, "result": result}
        except TargetUnusable as exc:
            reply = {"ok": False, "unusable": True, "error": str(exc)}
        except Exception as exc:
            reply = {
                "ok": False,
                "unusable": False,
                "error": f"{type(exc).__name__}: {exc}",
                "traceback": traceback.format_exc(),
            }
        finally:
            faulthandler.cancel_dump_traceback_later()
            guard.deadline = None
            for stream in (sys.stdout, sys.stderr):
                with contextlib.suppress(Exception):
                    stream.flush()
            cap_output()
        conn.send_bytes(dumps(reply).encode())


class _Duplex:
    """Two one-way pipe connections seen as one."""

    def __init__(self, rfd: int, wfd: int) -> None:
        self._r = Connection(rfd, writable=False)
        self._w = Connection(wfd, readable=False)

    def recv_bytes(self) -> bytes:
        return self._r.recv_bytes()

    def send_bytes(self, data: bytes) -> None:
        self._w.send_bytes(data)


def main(argv: list[str]) -> None:
    """Worker entry point; ``argv`` is ``READ_FD WRITE_FD LOG_PATH PLUGINS_JSON PDEATHSIG``
    (PDEATHSIG "1": ask the kernel to kill the worker when its parent dies)."""
    rfd, wfd, log_path, plugins, pdeathsig = argv
    worker_main(
        _Duplex(int(rfd), int(wfd)),
        json.loads(plugins),
        log_path,
        int(rfd),
        parent_death_signal=pdeathsig == "1",
    )
