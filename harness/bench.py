"""Campaign speed: cases per second of each property through the runner.

What ``robustray bench campaign`` and ``bench/campaign.py`` measure. :func:`bench_campaign`
runs each property alone through :func:`harness.campaign.run_campaign` (one fresh results
directory per property and run) and reports two rates per property:

- *check rate*: cases / the sum of the per-batch ``elapsed`` seconds stored in results.jsonl.
  That is the time workers spent generating and checking batches, so it is a per-worker rate:
  K workers can reach about K times it;
- *wall rate*: cases / the wall time of the whole ``run_campaign`` call (worker start-up,
  target loading, scheduling, the store's fsyncs, shrinking of counterexamples, summary).

``run_campaign`` ends by measuring each target's standard-batch throughput unless the results
directory already holds it (:func:`harness.campaign.throughput.record`); a fixed cost of
seconds per run that says nothing about the property. So the throughput is measured once per
target first (it is printed: that figure is wanted anyway), stored in every results directory
before the run, and the wall rate leaves that cost out. The figures are medians over ``runs``
runs (default 3); properties are run in an interleaved order, round by round, so a change of
the (shared) machine's load touches every property alike.

Speed is measured here and in bench/, never asserted in tests (project rule).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from harness.campaign.pool import SAFE_PATH
from harness.results import read_records
from harness.tables import text_table
from robustray.errors import InvalidArgument, RobustRayError

__all__ = [
    "DEFAULT_CASES",
    "DEFAULT_RUNS",
    "CLOCKS",
    "BenchError",
    "CampaignBench",
    "PropertyTiming",
    "applicable_properties",
    "bench_campaign",
    "format_timings",
    "add_clock_argument",
    "array_arguments",
    "load_average",
    "median_seconds",
    "run_property",
    "time_properties",
]

#: Cases per property of ``bench campaign``.
DEFAULT_CASES = 10_000
#: Runs per property; figures are medians.
DEFAULT_RUNS = 3

# The loader runs in a fresh interpreter: a target is foreign code, and a crash or hang while
# loading it must not take this process down (docs/design.md section 6).
_APPLICABLE = """
import json, sys
from harness.campaign.registry import import_plugins, load_target, target_info
from harness.properties import REGISTRY
spec, plugins = sys.argv[1], json.loads(sys.argv[2])
import_plugins(plugins)
info = target_info(spec, load_target(spec))
print(json.dumps(sorted(k for k, p in REGISTRY.items()
                        if not p.runner_level and p.skip_reason(info) is None)))
"""

_Echo = Callable[[str], None]


class BenchError(RobustRayError):
    """The benchmark cannot run on the target (it does not load, or its throughput cannot
    be measured): exit code 3."""


#: The clocks a benchmark may time with: wall time, or this process's CPU time (steadier than
#: wall time on a loaded machine, blind to time spent waiting).
CLOCKS: dict[str, Callable[[], float]] = {"wall": time.perf_counter, "cpu": time.process_time}


def add_clock_argument(parser: argparse.ArgumentParser) -> None:
    """Give a benchmark script's ``parser`` the ``--clock {wall,cpu}`` option (a key of
    :data:`CLOCKS`, default ``wall``)."""
    parser.add_argument(
        "--clock",
        choices=sorted(CLOCKS),
        default="wall",
        help="cpu: this process's CPU time (steadier than wall time on a loaded machine)",
    )


def array_arguments(description: str) -> argparse.Namespace:
    """The command line of a benchmark script that times vectorised kernels on ``--n``
    elements (default 10^6), ``--runs`` times (default 5; figures are medians)."""
    ap = argparse.ArgumentParser(description=description)
    ap.add_argument("--n", type=int, default=1_000_000)
    ap.add_argument("--runs", type=int, default=5)
    return ap.parse_args()


def median_seconds(fn: Callable[[], object], runs: int) -> float:
    """The median wall time (``time.perf_counter``) of ``runs`` calls of ``fn``, after one
    untimed warm-up call (first-call costs: imports, caches, page faults)."""
    fn()
    times = []
    for _ in range(runs):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def load_average() -> str:
    """The 1, 5 and 15 minute load averages, e.g. ``"5.12 4.80 3.90"`` (``"n/a"`` if unknown)."""
    try:
        return " ".join(f"{x:.2f}" for x in os.getloadavg())
    except OSError:
        return "n/a"


def applicable_properties(
    target: str, plugins: tuple[str, ...] = (), timeout: float = 300.0
) -> list[str]:
    """Ids of the scheduled properties that apply to ``target`` (loaded in a fresh process)."""
    cmd = [sys.executable, *SAFE_PATH, "-c", _APPLICABLE, target, json.dumps(list(plugins))]
    try:
        proc = subprocess.run(
            cmd, capture_output=True, text=True, timeout=timeout, stdin=subprocess.DEVNULL
        )
    except subprocess.TimeoutExpired as exc:
        raise BenchError(f"target={target!r} did not load within {timeout:g} s") from exc
    if proc.returncode != 0:
        tail = (proc.stderr or "").strip().splitlines()[-1:] or [f"exit code {proc.returncode}"]
        raise BenchError(f"target={target!r} cannot be loaded: {tail[0]}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


@dataclass
class PropertyTiming:
    """One property's runs: cases, stored check seconds and wall seconds of each run."""

    prop: str
    target: str
    cases: list[int] = field(default_factory=list)
    check_seconds: list[float] = field(default_factory=list)
    wall_seconds: list[float] = field(default_factory=list)
    status: str = ""

    @property
    def median_cases(self) -> int:
        """The median number of cases a round checked."""
        return int(statistics.median(self.cases))

    @property
    def check_rate(self) -> float | None:
        """Cases per second of check time (the median round), or None for a zero time."""
        s = statistics.median(self.check_seconds)
        return self.median_cases / s if s > 0 else None

    @property
    def wall_rate(self) -> float | None:
        """Cases per second of wall time (the median round), or None for a zero time."""
        s = statistics.median(self.wall_seconds)
        return self.median_cases / s if s > 0 else None

    def to_json(self) -> dict[str, Any]:
        """The record as the bench JSON writes it."""
        return {
            "property": self.prop,
            "target": self.target,
            "status": self.status,
            "cases": self.cases,
            "check_seconds": self.check_seconds,
            "wall_seconds": self.wall_seconds,
            "check_rate": self.check_rate,
            "wall_rate": self.wall_rate,
        }


def _batch_figures(root: Path, prop: str) -> tuple[int, float]:
    """(cases, summed elapsed seconds) of the batch records of ``prop`` in results.jsonl."""
    recs = [r for r in read_records(root) if r.kind == "batch" and r.property == prop]
    return sum(r.cases for r in recs), sum(r.elapsed or 0.0 for r in recs)


def run_property(
    prop: str,
    target: str,
    cases: int,
    out: Path,
    *,
    workers: int | None = None,
    seed: int = 0,
    throughput: dict[str, Any] | None = None,
    plugins: tuple[str, ...] = (),
) -> tuple[int, float, float, str]:
    """Run one property alone into the fresh directory ``out``.

    Returns (cases run, summed per-batch elapsed seconds, wall seconds, status). A
    ``throughput`` dict (a throughput.json body holding ``target``) is stored in ``out``
    first, so the runner's closing throughput measurement is skipped (see module docs).
    """
    from harness.campaign import CampaignSpec, run_campaign
    from harness.campaign.jsonio import atomic_write_json

    spec = CampaignSpec(
        targets=(target,),
        properties=(prop,),
        cases=cases,
        seed=seed,
        workers=workers,
        plugins=plugins,
        # "standard": no time budget (quick's 50 s would cut the run short)
        # and 5,000-case batches, so 10^4 cases keep two workers busy.
        preset="standard",
    )
    out.mkdir(parents=True, exist_ok=False)
    if throughput is not None:
        atomic_write_json(out / "throughput.json", throughput)
    t0 = time.perf_counter()
    result = run_campaign(spec, out, log=lambda _msg: None)
    wall = time.perf_counter() - t0
    if result.unusable:
        raise BenchError(
            f"target={target!r} is unusable: {next(iter(result.unusable.values())).splitlines()[0]}"
        )
    row = next(r for r in result.summary["properties"] if r["id"] == prop)
    n, check = _batch_figures(out, prop)
    return n, check, wall, row["status"]


def time_properties(
    props: list[str],
    target: str,
    cases: int,
    root: Path,
    *,
    runs: int = DEFAULT_RUNS,
    workers: int | None = None,
    plugins: tuple[str, ...] = (),
    throughput: dict[str, Any] | None = None,
    echo: _Echo | None = None,
) -> list[PropertyTiming]:
    """Run every property ``runs`` times (interleaved round by round) under ``root``."""
    timings = {p: PropertyTiming(p, target) for p in props}
    for r in range(runs):
        for p in props:
            n, check, wall, status = run_property(
                p,
                target,
                cases,
                root / f"run{r}" / p.replace("/", "_"),
                workers=workers,
                throughput=throughput,
                plugins=plugins,
            )
            t = timings[p]
            t.cases.append(n)
            t.check_seconds.append(check)
            t.wall_seconds.append(wall)
            t.status = status if not t.status or t.status == status else f"{t.status}/{status}"
            if echo is not None:
                echo(
                    f"run {r + 1}/{runs} {p}: {n} cases, check {check:.2f} s, "
                    f"wall {wall:.2f} s, {status} (load {load_average()})"
                )
    return list(timings.values())


def _rate(x: float | None) -> str:
    return "n/a" if x is None else f"{x:,.0f}"


def format_timings(timings: list[PropertyTiming]) -> str:
    """A table of per-property medians and rates."""
    rows = [("property", "status", "cases", "check s", "check cases/s", "wall s", "wall cases/s")]
    for t in timings:
        rows.append(
            (
                t.prop,
                t.status,
                str(t.median_cases),
                f"{statistics.median(t.check_seconds):.2f}",
                _rate(t.check_rate),
                f"{statistics.median(t.wall_seconds):.2f}",
                _rate(t.wall_rate),
            )
        )
    return text_table(rows, range(2, 7))


@dataclass
class CampaignBench:
    """What :func:`bench_campaign` measured."""

    target: str
    cases: int
    runs: int
    workers: int | None
    throughput: dict[str, Any]
    load_before: str
    load_after: str
    total_wall_seconds: float
    timings: list[PropertyTiming]

    def to_json(self) -> dict[str, Any]:
        """The body of bench.json."""
        return {
            "target": self.target,
            "cases": self.cases,
            "runs": self.runs,
            "workers": self.workers,
            "throughput": self.throughput,
            "load_before": self.load_before,
            "load_after": self.load_after,
            "total_wall_seconds": self.total_wall_seconds,
            "properties": [t.to_json() for t in self.timings],
        }

    def text(self) -> str:
        """The table of rates, the total times and how to read the two rates."""
        one_pass = sum(statistics.median(t.wall_seconds) for t in self.timings)
        return "\n".join(
            [
                format_timings(self.timings),
                "",
                f"total wall time {self.total_wall_seconds:.1f} s for {self.runs} run(s); one "
                f"pass over the properties (sum of median wall times) {one_pass:.1f} s; "
                f"load average {self.load_before} -> {self.load_after}",
                "check cases/s: per worker (summed batch time); wall cases/s: whole "
                "run_campaign call, throughput measurement excluded",
            ]
        )


def bench_campaign(
    target: str,
    properties: tuple[str, ...] = (),
    *,
    cases: int = DEFAULT_CASES,
    runs: int = DEFAULT_RUNS,
    workers: int | None = None,
    plugins: tuple[str, ...] = (),
    out: Path | None = None,
    echo: _Echo = print,
    progress: _Echo | None = None,
) -> CampaignBench:
    """Time ``properties`` (default: every one applicable to ``target``); see module docs.

    ``out`` keeps the results directories and bench.json (it must be empty or absent);
    without it they go to a temporary directory, removed afterwards. ``echo`` gets the
    opening lines (the load and the target's throughput), ``progress`` one line per run.
    """
    from harness.campaign.registry import import_plugins
    from harness.campaign.throughput import measure
    from harness.properties import get_property

    import_plugins(plugins)
    for p in properties:
        get_property(p)
    props = list(properties) or applicable_properties(target, plugins)
    if out is not None and out.exists() and any(out.iterdir()):
        raise InvalidArgument(
            f"out={str(out)!r} is not empty; benchmarks need fresh results directories"
        )
    root = out or Path(tempfile.mkdtemp(prefix="robustray-bench-"))
    start_load = load_average()
    echo(
        f"target {target}: {len(props)} properties x {runs} runs, {cases} cases each; "
        f"load average {start_load} on {os.cpu_count()} cores"
    )
    try:
        tp = measure(target, plugins=plugins)
        if not tp["ok"]:
            raise BenchError(f"throughput of {target!r}: {tp['error']}")
        echo(
            f"standard-batch throughput: {tp['rays_per_second']:,.0f} rays/s "
            f"(median of {tp['runs']} runs on {tp['rays']} rays)"
        )
        t0 = time.perf_counter()
        timings = time_properties(
            props,
            target,
            cases,
            root,
            runs=runs,
            workers=workers,
            plugins=plugins,
            throughput={"format_version": 1, "targets": {target: tp}},
            echo=progress,
        )
        result = CampaignBench(
            target,
            cases,
            runs,
            workers,
            tp,
            start_load,
            load_average(),
            time.perf_counter() - t0,
            timings,
        )
    finally:
        if out is None:
            shutil.rmtree(root, ignore_errors=True)
    if out is not None:
        (root / "bench.json").write_text(json.dumps(result.to_json(), indent=1), encoding="utf-8")
    return result
