"""What every part of the hostile tally records into, and what the parts share: the paths of
the misbehaving targets, the command line of a fresh ``robustray`` process, and the check that
nothing a run started is left running."""

from __future__ import annotations

import contextlib
import os
import signal
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
HOSTILE = ROOT / "tests" / "hostile"
BAD = ROOT / "tests" / "unit" / "targets" / "bad_targets.py"
BAD_C = ROOT / "tests" / "unit" / "targets" / "bad_c"
CLI = [sys.executable, "-c", "from harness.cli import main; main()"]


@dataclass
class Attempt:
    """One attack and what came of it."""

    part: str
    label: str
    handled: bool
    detail: str
    seconds: float = 0.0


@dataclass
class Tally:
    attempts: list[Attempt] = field(default_factory=list)

    def add(self, attempt: Attempt) -> None:
        self.attempts.append(attempt)
        mark = "ok  " if attempt.handled else "FAIL"
        print(f"{mark} {attempt.part:13s} {attempt.label}: {attempt.detail}", flush=True)

    def counts(self) -> dict[str, tuple[int, int]]:
        out: dict[str, tuple[int, int]] = {}
        for a in self.attempts:
            ok, n = out.get(a.part, (0, 0))
            out[a.part] = (ok + a.handled, n + 1)
        return out


def _running(pid: int) -> bool:
    """The process exists and is not a zombie (a zombie has ended: only its entry is left,
    and a container's init may never reap it)."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat.rsplit(")", 1)[1].split()[0] != "Z"


def kill_survivors(pids: list[int], wait: float = 10.0) -> list[int]:
    """The pids still running after ``wait`` seconds; each is then killed, so that one
    attack's leftovers do not weigh on the next."""
    end = time.monotonic() + wait
    left = [p for p in pids if _running(p)]
    while left and time.monotonic() < end:
        time.sleep(0.1)
        left = [p for p in left if _running(p)]
    for pid in left:
        with contextlib.suppress(ProcessLookupError):
            os.kill(pid, signal.SIGKILL)
    return left
