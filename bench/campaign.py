"""Campaign speed: cases/s per property, the quick preset's wall time, 10^6 triangle cases.

Run: python bench/campaign.py [WHAT] [--target T] [--property P ...]
     [--cases N] [--workers K] [--runs R] [--out DIR]

WHAT is one of

- ``table`` (default): ``robustray bench campaign`` as a script: every property applicable
  to the target (or the --property ones) alone through the runner at N cases (default 10^4),
  check cases/s (summed per-batch elapsed) and wall cases/s, medians of R runs;
- ``quick``: the wall time of ``robustray campaign --preset quick`` (the CLI in a fresh
  process, everything included: worker start-up, shrinking, the throughput measurement), the
  median of R runs (the preset's target: < 60 s on two cores);
- ``triangles``: every ``tri.*`` property on the target in one ``robustray campaign`` at 10^5
  cases per property (``--preset deep``: no time budget, 20,000-case batches), and the time
  for 10^6 per property (the target: < 10 minutes). The rule: the 10^6 time is estimated
  as ten times the 10^5 run's batch phase plus its fixed costs (shrinking one counterexample
  per violating task, the throughput measurement, the report, start-up: they do not grow with
  the cases); if that is at most 15 minutes, 10^6 per property is run and measured, otherwise
  the figure is the estimate and the output says so;
- ``deep``: ``robustray campaign --preset deep --cases N --target T`` (N default 10^6: every
  property applicable to the target, no time budget, 20,000-case batches), its wall and CPU
  time, the worker time of each case group and of the other properties, and the check rate
  of every property (the preset's target: < 15 minutes on two cores);
- ``headline``: quick, then triangles, then quick again if the 1-minute load average is
  lower than at the first quick run (the machine is shared; a less loaded rerun is the
  better figure, both are printed).

``quick`` and ``deep`` also print the check rate of every property, cases over its summed
per-batch ``elapsed`` in results.jsonl: a per-worker rate, in which each property of a case
group (checked together, one replay of each case for the group) has an even share of the
group's time. ``quick`` gives each property's median over the runs.

Every figure is printed with the ``uptime`` load averages before and after it, and the CLI
figures (quick, triangles) with their CPU seconds (user + system of the whole process tree),
which depend much less on the machine's other users than wall time does. Speed is only
ever measured here, never asserted in tests.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from harness.bench import (
    DEFAULT_CASES,
    DEFAULT_RUNS,
    applicable_properties,
    bench_campaign,
    load_average,
)
from harness.results import read_records, read_summary

QUICK_TARGET_SECONDS = 30.0
TRIANGLE_TARGET_SECONDS = 600.0
DEEP_TARGET_SECONDS = 900.0
DEEP_CASES = 1_000_000
#: Above this estimated time, 10^6 cases per triangle property are extrapolated, not run.
MEASURE_LIMIT_SECONDS = 900.0


def _children_cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def _cli(args: list[str]) -> tuple[int, float, str, str, float]:
    """Run ``robustray ARGS`` in a fresh interpreter.

    Returns (exit code, wall s, load before, load after, CPU s). The CPU seconds (user +
    system of the process and every worker it reaped) depend much less on the other users
    of a shared machine than the wall time does; CPU s / cores is a floor for the wall time
    on an idle machine (never reached: the runner has serial parts).
    """
    before = load_average()
    cpu0 = _children_cpu()
    t0 = time.perf_counter()
    proc = subprocess.run(
        [sys.executable, "-m", "harness.cli", *args],
        stdin=subprocess.DEVNULL,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    wall = time.perf_counter() - t0
    if proc.returncode not in (0, 2):  # 2: violations found, which is no failure to run
        raise SystemExit(
            f"robustray {' '.join(args)} exited with {proc.returncode}:\n{proc.stderr[-2000:]}"
        )
    return proc.returncode, wall, before, load_average(), _children_cpu() - cpu0


def quick(out: Path, runs: int, workers: int | None) -> dict:
    walls = []
    for r in range(runs):
        args = ["campaign", "--preset", "quick", "--out", str(out / f"quick{r}")]
        if workers:
            args += ["--workers", str(workers)]
        code, wall, before, after, cpu = _cli(args)
        complete = read_summary(out / f"quick{r}").complete
        walls.append(
            {
                "seconds": wall,
                "cpu_seconds": cpu,
                "exit_code": code,
                "load_before": before,
                "load_after": after,
                "complete": complete,
            }
        )
        print(
            f"quick run {r + 1}/{runs}: {wall:.1f} s wall, {cpu:.1f} s CPU (exit {code}, "
            f"complete {complete}), load {before} -> {after}",
            flush=True,
        )
    med = statistics.median(w["seconds"] for w in walls)
    verdict = "met" if med < QUICK_TARGET_SECONDS else "NOT met"
    print(
        f"robustray campaign --preset quick: median {med:.1f} s over {runs} run(s) "
        f"(target < {QUICK_TARGET_SECONDS:.0f} s: {verdict})",
        flush=True,
    )
    per_run = [_per_property(out / f"quick{r}") for r in range(runs)]
    rates = {
        p: statistics.median(
            rows[p]["cases"] / rows[p]["check_seconds"] for rows in per_run if p in rows
        )
        for p in sorted(set().union(*per_run))
    }
    print("check rate per property (cases/s per worker, median over the runs):")
    _print_rates(
        {p: (per_run[0][p]["cases"], rate) for p, rate in rates.items() if p in per_run[0]}
    )
    return {"median_seconds": med, "runs": walls, "check_rates": rates}


def _print_rates(rows: dict[str, tuple[int, float]]) -> None:
    """``rows``: property -> (cases, cases/s), printed slowest first."""
    for p, (cases, rate) in sorted(rows.items(), key=lambda kv: kv[1][1]):
        print(f"  {p:<30} {cases:>9} cases {rate:>12,.0f} cases/s", flush=True)


def _tri_properties(target: str) -> list[str]:
    return [p for p in applicable_properties(target) if p.startswith("tri.")]


def _per_property(root: Path) -> dict[str, dict]:
    rows: dict[str, dict] = {}
    for rec in read_records(root):
        if rec.kind != "batch":
            continue
        r = rows.setdefault(rec.property, {"cases": 0, "check_seconds": 0.0})
        r["cases"] += rec.cases
        r["check_seconds"] += rec.elapsed
    return rows


def _tri_campaign(
    target: str, props: list[str], cases: int, out: Path, workers: int | None
) -> dict:
    args = [
        "campaign",
        "--preset",
        "deep",
        "--cases",
        str(cases),
        "--target",
        target,
        "--out",
        str(out),
    ]
    for p in props:
        args += ["--property", p]
    if workers:
        args += ["--workers", str(workers)]
    code, wall, before, after, cpu = _cli(args)
    rows = _per_property(out)
    print(
        f"{len(props)} tri.* properties x {cases} cases: wall {wall:.1f} s, CPU {cpu:.1f} s "
        f"(exit {code}), load {before} -> {after}",
        flush=True,
    )
    for p, r in sorted(rows.items()):
        print(
            f"  {p:<22} {r['cases']:>8} cases  check {r['check_seconds']:8.1f} s  "
            f"{r['cases'] / r['check_seconds']:>9,.0f} cases/s per worker",
            flush=True,
        )
    return {
        "cases_per_property": cases,
        "seconds": wall,
        "cpu_seconds": cpu,
        "exit_code": code,
        "load_before": before,
        "load_after": after,
        "properties": rows,
        "command": "robustray " + " ".join(args),
    }


def triangles(target: str, out: Path, workers: int | None) -> dict:
    props = _tri_properties(target)
    first = _tri_campaign(target, props, 100_000, out / "tri_1e5", workers)
    # Only the batch phase grows with the cases; shrinking (one counterexample per violating
    # task), the throughput measurement and the report do not. The batch phase ends with the
    # last append to results.jsonl; campaign.json is written when the store opens.
    root = out / "tri_1e5"
    batches = (root / "results.jsonl").stat().st_mtime - (root / "campaign.json").stat().st_mtime
    fixed = first["seconds"] - batches
    estimate = 10 * batches + fixed
    result = {
        "measured_1e5": first,
        "batch_phase_1e5_seconds": batches,
        "fixed_seconds": fixed,
        "estimated_1e6_seconds": estimate,
        "naive_estimate_1e6_seconds": 10 * first["seconds"],
    }
    print(
        f"10^5 run: batch phase {batches:.1f} s, the rest (shrinking, throughput, report, "
        f"start-up) {fixed:.1f} s; estimate for 10^6: 10 x {batches:.1f} + {fixed:.1f} = "
        f"{estimate / 60:.1f} min (10 x the whole run: {first['seconds'] / 6:.1f} min)",
        flush=True,
    )
    if estimate <= MEASURE_LIMIT_SECONDS:
        full = _tri_campaign(target, props, 1_000_000, out / "tri_1e6", workers)
        result.update(method="measured", measured_1e6=full, seconds_1e6=full["seconds"])
    else:
        result.update(method="extrapolated", seconds_1e6=estimate)
    how = (
        "measured"
        if result["method"] == "measured"
        else "extrapolated (10 x the 10^5 batch phase + its fixed costs; measuring would take "
        f"over {MEASURE_LIMIT_SECONDS / 60:.0f} min)"
    )
    ok = result["seconds_1e6"] < TRIANGLE_TARGET_SECONDS
    print(
        f"10^6 cases of every tri.* property: {result['seconds_1e6'] / 60:.1f} min, {how} "
        f"(target < {TRIANGLE_TARGET_SECONDS / 60:.0f} min: {'met' if ok else 'NOT met'})",
        flush=True,
    )
    return result


def _group_of(prop: str) -> str:
    """The share of the deep preset's worker time ``prop`` is counted in."""
    head = prop.split(".", 1)[0]
    return f"{head}.*" if head in ("arena", "blocked") else "the other properties"


def worker_time(root: Path) -> tuple[dict[str, dict], dict[str, float], float]:
    """A results directory's per-property cases and check seconds, the worker seconds of
    ``arena.*``, ``blocked.*`` and the other properties, and their total."""
    rows = _per_property(root)
    groups: dict[str, float] = {}
    for p, r in rows.items():
        groups[_group_of(p)] = groups.get(_group_of(p), 0.0) + r["check_seconds"]
    return rows, groups, sum(groups.values())


def deep(target: str, cases: int, out: Path, workers: int | None) -> dict:
    args = ["campaign", "--preset", "deep", "--cases", str(cases), "--target", target]
    args += ["--out", str(out)]
    if workers:
        args += ["--workers", str(workers)]
    code, wall, before, after, cpu = _cli(args)
    rows, groups, total = worker_time(out)
    ok = wall < DEEP_TARGET_SECONDS
    print(
        f"robustray {' '.join(args)}: {len(rows)} properties, "
        f"{sum(r['cases'] for r in rows.values()):,} cases, wall {wall / 60:.1f} min "
        f"({wall:.0f} s), CPU {cpu:.0f} s, exit {code}, load {before} -> {after} "
        f"(target < {DEEP_TARGET_SECONDS / 60:.0f} min: {'met' if ok else 'NOT met'})",
        flush=True,
    )
    print(f"worker time (summed elapsed) {total:.0f} s:")
    for g, sec in sorted(groups.items(), key=lambda kv: -kv[1]):
        print(f"  {g:<22} {sec:8.0f} s  {sec / total:6.1%}", flush=True)
    print("check rate per property (cases/s per worker):")
    _print_rates({p: (r["cases"], r["cases"] / r["check_seconds"]) for p, r in rows.items()})
    return {
        "seconds": wall,
        "cpu_seconds": cpu,
        "exit_code": code,
        "load_before": before,
        "load_after": after,
        "worker_seconds": total,
        "groups": groups,
        "properties": rows,
        "command": "robustray " + " ".join(args),
    }


def table(args: argparse.Namespace, out: Path) -> dict:
    result = bench_campaign(
        args.target,
        tuple(args.property or ()),
        cases=args.cases,
        runs=args.runs,
        workers=args.workers,
        out=out / "table",
        progress=lambda m: print(m, file=sys.stderr, flush=True),
    )
    print(result.text())
    return result.to_json()


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "what",
        nargs="?",
        default="table",
        choices=["table", "quick", "triangles", "deep", "headline"],
    )
    ap.add_argument("--target", default="robustray")
    ap.add_argument("--property", action="append", help="property id (repeatable; table)")
    ap.add_argument(
        "--cases",
        type=int,
        default=None,
        help=f"cases per property (table: {DEFAULT_CASES}, deep: {DEEP_CASES})",
    )
    ap.add_argument("--workers", type=int, default=None, help="worker processes [cpu count]")
    ap.add_argument(
        "--runs",
        type=int,
        default=DEFAULT_RUNS,
        help="runs per figure (table, quick); figures are medians",
    )
    ap.add_argument(
        "--out",
        type=Path,
        default=None,
        help="directory for the results directories and bench_campaign.json",
    )
    args = ap.parse_args(argv)
    out = args.out or Path(tempfile.mkdtemp(prefix="bench_campaign_"))
    out.mkdir(parents=True, exist_ok=True)
    print(f"{os.cpu_count()} cores; load average {load_average()}; results in {out}", flush=True)
    report: dict = {
        "what": args.what,
        "cores": os.cpu_count(),
        "date": time.strftime("%Y-%m-%d %H:%M:%S %Z"),
    }
    if args.what == "table":
        args.cases = args.cases or DEFAULT_CASES
        report["table"] = table(args, out)
    if args.what == "deep":
        report["deep"] = deep(args.target, args.cases or DEEP_CASES, out / "deep", args.workers)
    if args.what in ("quick", "headline"):
        report["quick"] = quick(out / "quick", args.runs, args.workers)
    if args.what in ("triangles", "headline"):
        report["triangles"] = triangles(args.target, out, args.workers)
    if args.what == "headline":
        first_load = float(report["quick"]["runs"][0]["load_before"].split()[0])
        now = float(load_average().split()[0])
        if now < first_load:
            print(f"load dropped ({first_load:.2f} -> {now:.2f}): quick preset again", flush=True)
            report["quick_rerun"] = quick(out / "quick_rerun", args.runs, args.workers)
        else:
            print(f"load did not drop ({first_load:.2f} -> {now:.2f}): no quick rerun")
    (out / "bench_campaign.json").write_text(json.dumps(report, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
