"""The ``interruptions`` part: the reference campaign killed (SIGKILL of its whole session,
SIGTERM, SIGINT) at different moments, then resumed.

Handled: the resumed directory's summary and records equal an uninterrupted run's, and no
process of the interrupted run is left 10 s after the signal.
"""

from __future__ import annotations

import os
import signal
import subprocess
import time
from collections.abc import Callable
from pathlib import Path

from .reference_run import CAMPAIGN, records, reference, resume, same
from .tally import CLI, Attempt, Tally, kill_survivors


def _start(out: Path) -> subprocess.Popen:
    return subprocess.Popen(
        [*CLI, *CAMPAIGN, "--out", str(out)],
        cwd=out.parent,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        start_new_session=True,
    )


def _group(pid: int) -> list[int]:
    """The pids of process group ``pid`` (the runner's session: it and its workers)."""
    ps = subprocess.run(
        ["ps", "-o", "pid=", "-g", str(pid)], capture_output=True, text=True, check=False
    )
    return [int(x) for x in ps.stdout.split()]


def _interrupt(
    out: Path, when: Callable[[Path, list[str]], bool], sig: int, whole_group: bool = True
) -> tuple[bool, list[int]]:
    """Start the campaign, send ``sig`` when ``when(out, stderr lines)`` holds; whether the
    signal landed before the run ended, and the pids of its group at that moment."""
    proc = _start(out)
    lines: list[str] = []
    os.set_blocking(proc.stderr.fileno(), False)
    landed, group = False, []
    while proc.poll() is None:
        chunk = proc.stderr.read()  # bytes, or None when nothing is waiting
        if chunk:
            lines.extend(chunk.decode(errors="replace").splitlines())
        if when(out, lines):
            group = _group(proc.pid)
            if whole_group:
                os.killpg(proc.pid, sig)
            else:
                os.kill(proc.pid, sig)
            landed = True
            break
        time.sleep(0.02)
    # Keep draining stderr while the run winds down (a full pipe would stall its exit).
    end = time.monotonic() + 60
    while proc.poll() is None and time.monotonic() < end:
        proc.stderr.read()
        time.sleep(0.05)
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(30)
    return landed, group


def _after_records(k: int) -> Callable[[Path, list[str]], bool]:
    def when(out: Path, lines: list[str]) -> bool:
        path = out / "results.jsonl"
        return path.exists() and path.read_bytes().count(b"\n") >= k

    return when


def _after_line(word: str) -> Callable[[Path, list[str]], bool]:
    return lambda out, lines: any(word in ln for ln in lines)


def run(tally: Tally, work: Path) -> None:
    ref, ref_code = reference(work)
    total = len(records(ref))
    print(f"reference: exit {ref_code}, {total} batches", flush=True)
    kill, term, intr = signal.SIGKILL, signal.SIGTERM, signal.SIGINT
    plan: list[tuple[str, list[tuple[Callable, int, bool]]]] = [
        ("SIGKILL before the first batch", [(lambda o, ls: True, kill, True)]),
        ("SIGKILL after 1 batch", [(_after_records(1), kill, True)]),
        ("SIGKILL after 3 batches", [(_after_records(3), kill, True)]),
        ("SIGKILL after a third of the batches", [(_after_records(total // 3), kill, True)]),
        ("SIGKILL after two thirds", [(_after_records(2 * total // 3), kill, True)]),
        ("SIGKILL while shrinking", [(_after_line("shrink"), kill, True)]),
        ("SIGKILL while measuring the throughput", [(_after_line("throughput"), kill, True)]),
        ("SIGKILL of the runner alone (workers orphaned)", [(_after_records(3), kill, False)]),
        (
            "SIGKILL twice, then resume",
            [(_after_records(2), kill, True), (_after_records(total // 2), kill, True)],
        ),
        ("SIGTERM after 3 batches", [(_after_records(3), term, False)]),
        ("SIGTERM while shrinking", [(_after_line("shrink"), term, False)]),
        ("SIGINT (Ctrl-C) after 3 batches", [(_after_records(3), intr, True)]),
        ("SIGINT while shrinking", [(_after_line("shrink"), intr, True)]),
        (
            "SIGKILL after half, SIGINT after more",
            [
                (_after_records(total // 2), kill, True),
                (_after_records(3 * total // 4), intr, True),
            ],
        ),
        (
            "SIGKILL when the summary is written",
            [(lambda o, ls: (o / "summary.json").exists(), kill, True)],
        ),
    ]
    for n, (label, steps) in enumerate(plan):
        out = work / f"int{n}"
        start = time.monotonic()
        problems, landed = [], []
        for when, sig, group in steps:
            ok, pids = _interrupt(out, when, sig, group)
            landed.append(ok)
            left = kill_survivors(pids)
            if left:
                problems.append(f"processes alive 10 s after the signal: {left}")
        code = resume(out).returncode
        if code != ref_code:
            problems.append(f"resume exit {code}, reference {ref_code}")
        problems += same(ref, out)
        where = "landed" if all(landed) else "the run ended before the signal"
        detail = "; ".join(problems) or f"identical to the uninterrupted run ({where})"
        tally.add(Attempt("interruptions", label, not problems, detail, time.monotonic() - start))
