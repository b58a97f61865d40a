"""A deep campaign under load: the runner's memory, and report and compare of its results.

Run: python bench/scale.py [--cases 10000000] [--plan-budget 20] [--work DIR] [--keep]

Four measurements, each a ``robustray`` command in a fresh process, timed on the wall clock
with the resident set of that process alone (its peak, ``VmHWM`` of /proc/PID/status, read
every 50 ms until it exits) and of the process with its workers (``ru_maxrss`` of
``os.wait4``: the largest peak among the process and the children it waited for):

1. plan: ``campaign --preset deep --cases N --time-budget B``, a real campaign start: the
   seconds until the first batch is stored, and the runner's peak during the budget.
2. resume: the same command on a results directory holding every batch of that campaign
   (N = 10^7 is 18,038 batches on the robustray target). Running them all would take days
   on two cores, so the directory is synthesised: a real quick campaign of every property
   gives one stored batch per task (property, family, precision), and each task's batch is
   written again under every batch key of the deep plan (seed and key changed, outcome and
   metrics kept), with the template's counterexamples and throughput. The resumed runner
   loads every record, plans, skips every batch, writes the summary and the report.
3. report: ``report DIR`` on that directory.
4. compare: ``compare DIR COPY`` of two such directories.

Figures are printed with the 1-minute load average before and after (the machine is shared);
nothing is asserted (speed and memory are measured, never asserted in tests).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _load() -> float:
    return float(Path("/proc/loadavg").read_text().split()[0])


def _hwm_kib(pid: int) -> int | None:
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmHWM:"):
                return int(line.split()[1])
    except OSError:
        return None
    return None


def run(args: list[str], *, until_file: Path | None = None) -> dict[str, float | int | None]:
    """Run ``robustray ARGS``; wall seconds, peaks (MiB) and exit code; with ``until_file``
    also the seconds until that file first holds a line."""
    start = time.monotonic()
    proc = subprocess.Popen(
        [sys.executable, "-m", "harness.cli", *args],
        cwd=ROOT,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    hwm = 0
    first = None
    # waitid with WNOWAIT sees the exit without reaping, so wait4 below still gets the rusage.
    while os.waitid(os.P_PID, proc.pid, os.WEXITED | os.WNOHANG | os.WNOWAIT) is None:
        hwm = max(hwm, _hwm_kib(proc.pid) or 0)
        if first is None and until_file is not None and until_file.exists():
            if until_file.stat().st_size > 0:
                first = time.monotonic() - start
        time.sleep(0.05)
    # The process has exited but is not reaped yet: wait4 gives its rusage.
    _, status, usage = os.wait4(proc.pid, 0)
    proc.returncode = os.waitstatus_to_exitcode(status)
    err = proc.stderr.read() if proc.stderr else ""
    return {
        "seconds": time.monotonic() - start,
        "first_batch_seconds": first,
        "peak_mib": hwm / 1024,
        "peak_with_children_mib": usage.ru_maxrss / 1024,
        "exit_code": proc.returncode,
        "stderr_tail": err.strip().splitlines()[-1:] or [""],
    }


def _template(work: Path) -> Path:
    """A real quick campaign of every property: one stored batch (or more) per task."""
    out = work / "template"
    if not (out / "summary.json").exists():
        subprocess.run(
            [
                sys.executable,
                "-m",
                "harness.cli",
                "campaign",
                "--preset",
                "quick",
                "--cases",
                "40",
                "--shrink-time",
                "1",
                "--time-budget",
                "600",
                "--out",
                str(out),
            ],
            cwd=ROOT,
            check=False,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
    return out


def synthesise(template: Path, dest: Path, cases: int) -> int:
    """Write the results directory of a finished deep campaign of ``cases`` per property
    into ``dest`` from ``template`` (module docs); the number of batch records."""
    from harness.campaign import CampaignSpec, ResultsStore, batch_key, batch_seed
    from harness.campaign.counterexamples import counterexample_name
    from harness.campaign.environment import environment
    from harness.campaign.planning import plan, resolve_properties
    from harness.campaign.registry import import_plugins
    from harness.properties import TargetInfo
    from harness.targets import load_target

    spec = CampaignSpec(preset="deep", cases=cases)
    import_plugins(())
    props = resolve_properties(spec)
    caps = load_target("robustray").capabilities
    infos = {"robustray": TargetInfo("robustray", "robustray", caps, True, "float32")}
    entries = plan(spec, props, infos, {}, {})

    by_task: dict[tuple[str, str, str], dict] = {}
    for line in (template / "results.jsonl").read_text().splitlines():
        rec = json.loads(line)
        if rec["kind"] == "batch":
            by_task.setdefault((rec["property"], rec["family"], rec["precision"]), rec)
    cx_by_task: dict[tuple[str, str, str], Path] = {}
    for p in sorted((template / "counterexamples").glob("*.json")):
        d = json.loads(p.read_text())
        cx_by_task.setdefault((d["property"], d["family"], d["precision"]), p)

    if dest.exists():
        shutil.rmtree(dest)
    store = ResultsStore(dest)
    store.open(spec, environment())
    store.close()
    n = 0
    with open(dest / "results.jsonl", "w", encoding="utf-8") as f:
        for e in entries:
            for fam, prec, total, bs in e.tasks:
                tpl = by_task.get((e.prop, fam, prec))
                if tpl is None:
                    continue
                for k in range(-(-total // bs)):
                    key = batch_key(e.prop, e.target, fam, prec, k)
                    rec = dict(tpl, key=key, batch=k, seed=batch_seed(0, e.prop, fam, prec, k))
                    rec["n_cases"] = min(bs, total - k * bs)
                    metrics = {
                        name: dict(
                            m,
                            worst=None
                            if m["worst"] is None
                            else f"{key}:{m['worst'].rsplit(':', 1)[-1]}",
                        )
                        for name, m in tpl["outcome"]["metrics"].items()
                    }
                    rec["outcome"] = dict(tpl["outcome"], metrics=metrics)
                    f.write(json.dumps(rec, sort_keys=True) + "\n")
                    n += 1
                failures = tpl["outcome"]["failures"]
                src = cx_by_task.get((e.prop, fam, prec))
                if failures and src is not None:
                    name = counterexample_name(e.prop, e.target, fam, prec, 0, failures[0])
                    shutil.copy(src, dest / "counterexamples" / name)
    shutil.copy(template / "throughput.json", dest / "throughput.json")
    return n


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", type=int, default=10_000_000)
    ap.add_argument("--plan-budget", type=float, default=20.0)
    ap.add_argument("--work", type=Path, default=None)
    ap.add_argument("--keep", action="store_true", help="keep the work directory")
    args = ap.parse_args()
    work = args.work or Path(tempfile.mkdtemp(prefix="robustray-scale-"))
    work.mkdir(parents=True, exist_ok=True)
    deep = ["campaign", "--preset", "deep", "--cases", str(args.cases), "--workers", "2"]
    results: dict[str, dict] = {"load_before": {"load1": _load()}}
    try:
        plan_dir = work / "plan"
        shutil.rmtree(plan_dir, ignore_errors=True)
        results["plan"] = run(
            [*deep, "--time-budget", str(args.plan_budget), "--out", str(plan_dir)],
            until_file=plan_dir / "results.jsonl",
        )
        template = _template(work)
        big = work / "big"
        t0 = time.monotonic()
        n = synthesise(template, big, args.cases)
        results["synthesise"] = {"batches": n, "seconds": time.monotonic() - t0}
        results["synthesise"]["results_mib"] = (big / "results.jsonl").stat().st_size / 2**20
        results["resume"] = run([*deep, "--out", str(big)])
        results["report"] = run(["report", str(big)])
        copy = work / "big2"
        shutil.rmtree(copy, ignore_errors=True)
        shutil.copytree(big, copy)
        results["compare"] = run(["compare", str(big), str(copy)])
        results["load_after"] = {"load1": _load()}
    finally:
        if not args.keep and args.work is None:
            shutil.rmtree(work, ignore_errors=True)
    for name, r in results.items():
        cells = ", ".join(
            f"{k}={v:.2f}" if isinstance(v, float) else f"{k}={v}" for k, v in r.items()
        )
        print(f"{name}: {cells}")


if __name__ == "__main__":
    main()
