"""Hostile targets against the runner's processes: children, orphans, output, limits, locks.

Each test runs a small hostile target of this folder (or a toy one) and checks what the
run leaves behind: no process of the target outlives its worker or the runner, output goes
to capped files and changes no verdict, and the run keeps its own limits.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from click.testing import CliRunner

from harness.campaign import CampaignSpec, ResultsStore, run_campaign, worker
from harness.campaign import spec as spec_module
from harness.campaign.throughput import measure
from harness.campaign.worker import OUTPUT_CAP
from harness.cli import main

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
TOYS = str(ROOT / "tests" / "unit" / "campaign" / "toys.py")


def _target(name: str, factory: str = "factory") -> str:
    return f"{HERE / name}:{factory}"


def _alive(pid: int) -> bool:
    """The process exists and is not a zombie (a zombie has ended; only its entry is left)."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat.rsplit(")", 1)[1].split()[0] != "Z"


def _wait_dead(pids, timeout: float = 10.0) -> list[int]:
    """The pids still alive after ``timeout`` seconds."""
    end = time.monotonic() + timeout
    left = [p for p in pids if _alive(p)]
    while left and time.monotonic() < end:
        time.sleep(0.1)
        left = [p for p in left if _alive(p)]
    return left


def _pids_with(text: str) -> list[int]:
    """Processes whose command line mentions ``text``."""
    out = []
    for d in Path("/proc").iterdir():
        if not d.name.isdigit() or int(d.name) == os.getpid():
            continue
        try:
            cmd = (d / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
        except OSError:
            continue
        if text in cmd and _alive(int(d.name)):
            out.append(int(d.name))
    return out


def _noted(path: Path) -> list[int]:
    return [int(x) for x in path.read_text().split()] if path.exists() else []


def _cleanup(pids) -> None:
    for p in pids:
        try:
            os.kill(p, signal.SIGKILL)
        except OSError:
            pass


def _cli(*args: str, timeout: float = 120) -> tuple[subprocess.CompletedProcess[str], float]:
    start = time.monotonic()
    proc = subprocess.run(
        [sys.executable, "-m", "harness.cli", *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        cwd=ROOT,
    )
    return proc, time.monotonic() - start


@pytest.fixture
def pid_file(tmp_path, monkeypatch):
    path = tmp_path / "pids.txt"
    monkeypatch.setenv("ROBUSTRAY_HOSTILE_PIDS", str(path))
    yield path
    _cleanup(_noted(path))


def _run_forks_child(factory: str, out: Path, cases: int, **kw):
    """tri.tmax on the random family against a forks_child.py target, on one worker, quiet
    and with no throughput measurement."""
    spec = CampaignSpec(
        targets=(_target("forks_child.py", factory),),
        properties=("tri.tmax",),
        families=("random",),
        cases=cases,
        workers=1,
        **kw,
    )
    return run_campaign(spec, out, log=lambda m: None, measure=False)


def test_a_targets_children_end_with_its_worker(tmp_path, pid_file):
    res = _run_forks_child("factory", tmp_path / "run", 20)
    assert res.exit_code == 0
    children = _noted(pid_file)
    assert children, "the target started no child"
    assert _wait_dead(children) == [], "a process the target started outlived its worker"


def test_the_throughput_measurement_ends_the_targets_children(pid_file):
    # Before, the measurement captured the child's output through pipes and waited for the
    # child (sleep 600) to close them.
    start = time.monotonic()
    res = measure(_target("forks_child.py"), repeats=1, timeout=60)
    assert time.monotonic() - start < 30
    assert res["ok"], res
    assert _wait_dead(_noted(pid_file)) == []


def test_kill_9_of_the_runner_leaves_no_worker_and_no_target_child(tmp_path, pid_file):
    out = tmp_path / "run"
    driver = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "harness.cli",
            "campaign",
            "--target",
            _target("forks_child.py", "hangs_and_forks"),
            "--property",
            "tri.tmax",
            "--family",
            "random",
            "--cases",
            "4",
            "--workers",
            "1",
            "--batch-timeout",
            "600",
            "--out",
            str(out),
        ],
        cwd=ROOT,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
    workers: list[int] = []
    try:
        end = time.monotonic() + 90
        while not _noted(pid_file) and time.monotonic() < end and driver.poll() is None:
            time.sleep(0.2)
        assert _noted(pid_file), "the hanging batch never started"
        workers = _pids_with(str(out / "workers"))
        assert workers, "no worker process found"
        driver.kill()  # SIGKILL: the runner gets no chance to clean up
        driver.wait()
        survivors = _wait_dead(workers + _noted(pid_file))
        assert survivors == [], f"processes outlived the killed runner: {survivors}"
    finally:
        if driver.poll() is None:
            driver.kill()
        _cleanup(workers)


def test_the_watchdog_ends_the_group_when_the_control_pipe_hangs_up():
    # The portable fallback of the parent-death signal, alone: a process whose control pipe
    # loses its writer ends itself and the processes it started.
    r, w = os.pipe()
    code = (
        "import subprocess, sys, time\n"
        "from harness.campaign.procs import watch_parent\n"
        "watch_parent(int(sys.argv[1]))\n"
        "child = subprocess.Popen(['sleep', '600'])\n"
        "print(child.pid, flush=True)\n"
        "time.sleep(600)\n"
    )
    proc = subprocess.Popen(
        [sys.executable, "-c", code, str(r)],
        pass_fds=(r,),
        stdout=subprocess.PIPE,
        text=True,
        cwd=ROOT,
        start_new_session=True,
    )
    os.close(r)
    child = int(proc.stdout.readline())
    try:
        assert _alive(child)
        os.close(w)  # the runner's end of the pipe closes: the runner is gone
        assert proc.wait(10) == -signal.SIGKILL
        assert _wait_dead([child]) == []
    finally:
        proc.stdout.close()
        _cleanup([proc.pid, child])


def test_a_timed_out_batch_ends_its_worker_and_what_the_target_started(tmp_path, pid_file):
    res = _run_forks_child(
        "hangs_and_forks", tmp_path / "run", 2, batch_timeout=2.0, max_crash_rays=1
    )
    rows = {r["id"]: r for r in res.summary["properties"]}
    assert rows["api.no_hang"]["status"] == "fail"
    children = _noted(pid_file)
    assert children
    assert _wait_dead(children) == []


def test_target_output_goes_to_capped_files_and_changes_no_verdict(tmp_path):
    # `verify ... | head -c 100`: before, the target's prints shared the runner's stdout,
    # raised BrokenPipeError inside the checks once head exited, and a passing tri.tmax was
    # stored as failing on every case.
    out = tmp_path / "run"
    cmd = (
        f"{sys.executable} -m harness.cli verify {_target('prints_a_lot.py')} "
        f"--property tri.tmax --cases 300 --workers 1 --out {out} | head -c 100"
    )
    proc = subprocess.run(
        ["bash", "-o", "pipefail", "-c", cmd],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=300,
    )
    summary = json.loads((out / "summary.json").read_text())
    row = next(r for r in summary["properties"] if r["id"] == "tri.tmax")
    assert (row["status"], row["violations"], row["cases"]) == ("pass", 0, 300)
    assert proc.returncode == 0, proc.stderr[-2000:]  # the run's own code, not a broken pipe
    logs = sorted((out / "workers").glob("worker-*.out"))
    assert logs
    assert all(p.stat().st_size <= OUTPUT_CAP for p in logs)
    assert any("prints_a_lot: ray" in p.read_text(errors="replace") for p in logs)


def test_the_watchdog_and_the_job_end_capping_at_once_leave_the_file_at_the_cap(
    tmp_path, monkeypatch
):
    # Both saw the file over the cap, both cut it, then both appended the mark: the log
    # ended a mark over the cap (seen once under load). Slowed calls make the overlap certain.
    real_truncate, real_write = os.ftruncate, os.write

    def slow_truncate(fd, length):
        time.sleep(0.05)
        real_truncate(fd, length)

    def slow_write(fd, data):
        time.sleep(0.1)
        return real_write(fd, data)

    path = tmp_path / "worker-0.out"
    with open(path, "ab") as f:
        f.write(b"x" * 5000)
        f.flush()
        capping = [
            threading.Thread(target=worker.cap_output, args=(f.fileno(), 1000)) for _ in range(2)
        ]
        monkeypatch.setattr(worker.os, "ftruncate", slow_truncate)
        monkeypatch.setattr(worker.os, "write", slow_write)
        try:
            for t in capping:
                t.start()
            for t in capping:
                t.join()
        finally:
            monkeypatch.undo()
    assert path.stat().st_size == 1000


def test_the_throughput_measurement_keeps_the_runs_limits(tmp_path):
    # Before: a fixed 300 s timeout, with the verdict printed only after it.
    out = tmp_path / "run"
    proc, took = _cli(
        "verify",
        _target("hangs_on_big_scenes.py"),
        "--property",
        "tri.tmax",
        "--family",
        "random",
        "--cases",
        "50",
        "--workers",
        "1",
        "--batch-timeout",
        "3",
        "--out",
        str(out),
    )
    assert "verdict: pass" in proc.stdout, proc.stderr[-2000:]
    assert took < 60
    (entry,) = json.loads((out / "throughput.json").read_text())["targets"].values()
    assert not entry["ok"] and "over 3 s" in entry["error"]


# Runs a command and prints, on its last stdout line, the largest resident set (MiB) among
# the command's process tree: ru_maxrss of RUSAGE_CHILDREN in a process of its own, so that
# the figure is the campaign's and not that of every child the test session started.
_PEAK_RSS = """
import resource, subprocess, sys
rc = subprocess.run(sys.argv[1:]).returncode
print(resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024)
sys.exit(rc)
"""


def test_the_plan_does_not_grow_with_the_case_count(tmp_path):
    out = tmp_path / "run"
    start = time.monotonic()
    proc = subprocess.run(
        [sys.executable, "-c", _PEAK_RSS, sys.executable, "-m", "harness.cli", "campaign"]
        + ["--property", "tri.tmax", "--family", "random", "--cases", "1000000000000"]
        + ["--time-budget", "10", "--workers", "1", "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=240,
        cwd=ROOT,
    )
    took = time.monotonic() - start
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert took < 120
    records = (out / "results.jsonl").read_text().splitlines()
    assert records, "no batch ran within the budget"
    peak_mib = float(proc.stdout.strip().splitlines()[-1])
    assert peak_mib < 500, f"peak resident set {peak_mib:.0f} MiB"
    assert json.loads((out / "summary.json").read_text())["complete"] is False


def test_workers_are_capped_at_a_multiple_of_the_cpus(toys, tmp_path, monkeypatch):
    monkeypatch.setattr(spec_module, "cpu_count", lambda: 1)
    assert CampaignSpec(workers=1000).n_workers == spec_module.MAX_WORKERS_PER_CPU
    said: list[str] = []
    spec = CampaignSpec(
        targets=("toy:ok",),
        properties=("toy.small",),
        cases=16,
        batch_size=1,
        workers=1000,
        plugins=(toys,),
    )
    res = run_campaign(spec, tmp_path, log=said.append, measure=False)
    assert res.exit_code == 0
    assert any("--workers 1000 capped at 4" in m for m in said), said
    started = list((tmp_path / "workers").glob("worker-*.log"))
    assert 1 <= len(started) <= spec_module.MAX_WORKERS_PER_CPU


def test_a_second_run_on_one_directory_refuses(toys, tmp_path):
    first = ResultsStore(tmp_path / "run")
    (tmp_path / "run").mkdir()
    first.lock()  # another run holds the directory
    try:
        res = CliRunner().invoke(
            main,
            [
                "campaign",
                "--target",
                "toy:ok",
                "--property",
                "toy.small",
                "--cases",
                "8",
                "--plugin",
                toys,
                "--out",
                str(tmp_path / "run"),
            ],
        )
        assert res.exit_code == 1, res.output
        assert "in use by another robustray run" in res.output
        assert f"pid {os.getpid()}" in res.output
        assert not (tmp_path / "run" / "results.jsonl").exists()
    finally:
        first.close()
    # Released: the directory is usable again.
    spec = CampaignSpec(targets=("toy:ok",), properties=("toy.small",), cases=8, plugins=(toys,))
    assert run_campaign(spec, tmp_path / "run", log=lambda m: None, measure=False).exit_code == 0
