"""The worker process: loads targets (cached per worker), runs jobs, answers in JSON.

Jobs and answers cross the pipe as JSON bytes, never pickles: a worker runs foreign code, and
the runner never unpickles what such a process sends (docs/design.md section 9).

faulthandler writes into the worker's log file: on SIGSEGV, SIGABRT, SIGBUS, SIGFPE or
SIGILL it dumps the Python stacks, and each job arms ``dump_traceback_later(timeout)`` so a
hang leaves its stacks there too before the runner kills the process (a process killed
without a dump leaves no trace of where it hung).
The log is truncated when a job starts, so after a death it holds that job's story only.
"""

from __future__ import annotations

import faulthandler
import json
import os
import time
import traceback
from multiprocessing.connection import Connection
from typing import Any

from harness.properties import BatchOutcome, Metric, get_property

from .errors import TargetUnusable
from .jsonio import dumps
from .registry import get_family, import_plugins, load_target, precision_named, target_info
from .shrink import shrink_json

__all__ = ["main", "worker_main"]


class _Worker:
    def __init__(self) -> None:
        self.targets: dict[str, Any] = {}

    def target(self, spec: str) -> Any:
        if spec not in self.targets:
            self.targets[spec] = load_target(spec)
        return self.targets[spec]

    def batch(self, job: dict[str, Any]) -> Any:
        src = get_family(job["family"])
        b = src.gen(
            job["family"],
            job["params"],
            job["seed"],
            job["batch"],
            job["n_cases"],
            precision_named(job["precision"]),
        )
        if b.n_cases != job["n_cases"]:
            raise RuntimeError(
                f"family {job['family']!r} generated {b.n_cases} cases; {job['n_cases']} "
                "were asked for"
            )
        return b

    # -- operations ------------------------------------------------------------------------

    def op_info(self, job: dict[str, Any]) -> dict[str, Any]:
        return target_info(job["target"], self.target(job["target"])).to_json()

    def op_batch(self, job: dict[str, Any]) -> dict[str, Any]:
        prop = get_property(job["property"])
        target = self.target(job["target"])
        b = self.batch(job)
        indices = job.get("indices")
        if indices is not None:
            b = b.take(indices)
        start = time.perf_counter()
        outcome = _checked(prop, b, target)
        if indices is not None:
            outcome = outcome.remap(indices)
        return {"outcome": outcome.to_json(), "elapsed": time.perf_counter() - start}

    def op_shrink(self, job: dict[str, Any]) -> dict[str, Any]:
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
        from harness.families.domain import admits, features

        keep = features(case)
        # Property.violates: check() with the metrics off (the shrinker asks thousands of times)
        violated = prop.violates

        def still_fails(tree: dict[str, Any]) -> bool:
            try:
                c = src.from_json(tree)
                return c.n_cases == 1 and admits(c, keep) and violated(c, target)
            except TargetUnusable:
                raise
            except Exception:
                return False  # a candidate the family or the check rejects is not simpler

        violates = still_fails(original)
        stats = None
        shrunk = original
        if violates and job.get("shrink", True):
            shrunk, stats = shrink_json(original, still_fails, time_limit=job["shrink_time"])
            case = src.from_json(shrunk)
            # Re-serialise: the shrinker edits the exact leaves only, and a family may write
            # derived text (decimals) beside them.
            shrunk = case.to_json()
        oracle, answer = prop.describe_case(case, target)
        return {
            "case": shrunk,
            "original_case": original,
            "violates": violates,
            "shrink": None if stats is None else stats.to_json(),
            "oracle_answer": oracle,
            "target_answer": answer,
        }

    def op_replay(self, job: dict[str, Any]) -> dict[str, Any]:
        prop = get_property(job["property"])
        target = self.target(job["target"])
        case = get_family(job["family"]).from_json(job["case"])
        outcome = prop.check(case, target)
        oracle, answer = prop.describe_case(case, target)
        return {"outcome": outcome.to_json(), "oracle_answer": oracle, "target_answer": answer}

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


def _checked(prop: Any, batch: Any, target: Any) -> BatchOutcome:
    """Run the check; an exception (other than TargetUnusable) becomes the outcome's error."""
    try:
        outcome = prop.check(batch, target)
    except TargetUnusable:
        raise
    except Exception as exc:
        return BatchOutcome(errors=f"{type(exc).__name__}: {exc}\n{traceback.format_exc()}")
    if not isinstance(outcome, BatchOutcome):
        raise TypeError(f"{prop.id}.check returned {type(outcome).__name__}, not BatchOutcome")
    if outcome.cases != batch.n_cases and outcome.errors is None:
        raise ValueError(
            f"{prop.id}.check counted {outcome.cases} cases on a batch of {batch.n_cases}"
        )
    return outcome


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


def worker_main(conn: Any, plugins: list[str], log_path: str) -> None:
    """Serve jobs read from ``conn`` until "stop" or EOF; answers go to ``conn`` too.

    ``conn`` needs ``recv_bytes`` and ``send_bytes``; :func:`main` builds it from two pipe
    descriptors.
    """
    # Kept open for the life of the process: faulthandler writes into its descriptor.
    log = open(log_path, "w", encoding="utf-8")
    faulthandler.enable(file=log, all_threads=True)
    try:
        import_plugins(plugins)
    except Exception:
        conn.send_bytes(json.dumps({"ready": False, "error": traceback.format_exc()}).encode())
        return
    worker = _Worker()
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
        timeout = job.get("timeout")
        if timeout:
            faulthandler.dump_traceback_later(timeout, exit=False, file=log)
        try:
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
    """Worker entry point; ``argv`` is ``READ_FD WRITE_FD LOG_PATH PLUGINS_JSON``."""
    rfd, wfd, log_path, plugins = argv
    worker_main(_Duplex(int(rfd), int(wfd)), json.loads(plugins), log_path)
