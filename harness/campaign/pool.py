"""A pool of worker processes that survives their deaths.

Not ``concurrent.futures.ProcessPoolExecutor``: one dead worker breaks that whole pool
(``BrokenProcessPool``). Each worker is a fresh interpreter (``python -c`` calling
:func:`harness.campaign.worker.main`, like multiprocessing's "spawn" but without re-importing the
caller's ``__main__``, so a script without a ``__main__`` guard works) talking over two pipes
of its own. A worker that dies (segfault, abort, ``os._exit``) or overruns its job's deadline
(then it is killed) is reported as an event for that job only and replaced by a fresh process
on the next submission.

Processes (:mod:`.procs`): each worker leads a session of its own, so whatever its target
starts belongs to its process group, and ending a worker ends that group. Its stdout and
stderr are a file, ``workers/worker-N.out`` (the worker caps its size), never a pipe of the
runner: a target's prints cannot block on a full or closed pipe, and its children cannot keep
one open. Workers die with the runner (the kernel's parent-death signal, a watchdog on the
control pipe, and the pool's :class:`~.procs.Reaper` for the groups).

Besides its one answer per job, a worker may send progress messages
``{"progress": {...}}``: ``{"stage": NAME}`` names the step it is in (reported with a death,
so the runner can tell a crash while importing a target from one on the probe ray), and, for
a job submitted with ``clock="target"``, ``{"clock": "start", "left": SECONDS}`` /
``{"clock": "stop"}`` around each call into the target, so that only the target's own time
counts against the job's timeout.
"""

from __future__ import annotations

import json
import multiprocessing.connection
import os
import subprocess
import sys
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from multiprocessing.connection import Connection
from pathlib import Path
from typing import Any

from .errors import CampaignError
from .jsonio import dumps
from .procs import Reaper, kill_group

__all__ = [
    "HARNESS_TIME_LIMIT",
    "KILL_GRACE",
    "LOG_TAIL",
    "SAFE_PATH",
    "STARTUP_TIMEOUT",
    "Event",
    "Pool",
]

#: Seconds a fresh worker may take to import numpy, the harness and the plugins.
STARTUP_TIMEOUT = 120.0
#: Seconds after a job's timeout before the kill, so faulthandler's dump lands in the log.
KILL_GRACE = 1.0
# ``-c`` rather than ``-m harness.campaign.worker``: running a package's submodule as
# __main__ imports it twice (runpy warns).
#: Interpreter options of every process that loads targets: ``-P`` keeps the working
#: directory off ``sys.path`` (Python documentation, "Command line and environment"), as it
#: is for the ``robustray`` command, so a file there named like an installed package (a
#: target's ``pybullet.py``) cannot shadow it.
SAFE_PATH = ("-P",)
_ENTRY = "import sys; from harness.campaign.worker import main; main(sys.argv[1:])"
#: Bytes of a dead worker's log kept in the record.
LOG_TAIL = 4000
#: With ``clock="target"``, seconds the harness's own code (a check, the oracle) may run
#: between two target calls before the worker counts as hung: it bounds a defect of the
#: harness, not of the target, so it is far above any check's time.
HARNESS_TIME_LIMIT = 3600.0


@dataclass
class Event:
    """What happened to a job: ``kind`` is "ok", "error", "died" or "timeout"."""

    job_id: Any
    kind: str
    reply: dict[str, Any] = field(default_factory=dict)
    exitcode: int | None = None
    log: str = ""
    #: The last stage the worker announced for this job (None when it announced none).
    stage: str | None = None


class _Handle:
    def __init__(self, plugins: Sequence[str], log_path: Path, reaper: Reaper) -> None:
        self.log_path = log_path
        self.reaper = reaper
        to_child_r, to_child_w = os.pipe()
        from_child_r, from_child_w = os.pipe()
        # Append mode: the worker truncates the file in place to cap it, and later writes
        # land at the new end instead of leaving a hole.
        with open(log_path.with_suffix(".out"), "ab") as out:
            self.proc = subprocess.Popen(
                [
                    sys.executable,
                    *SAFE_PATH,
                    "-c",
                    _ENTRY,
                    str(to_child_r),
                    str(from_child_w),
                    str(log_path),
                    json.dumps(list(plugins)),
                    # The kernel's parent-death signal follows the *thread* that started the
                    # child (prctl(2)): only the main thread lives as long as the runner.
                    "1" if threading.current_thread() is threading.main_thread() else "0",
                ],
                pass_fds=(to_child_r, from_child_w),
                stdin=subprocess.DEVNULL,
                stdout=out,
                stderr=out,
                start_new_session=True,
            )
        reaper.track(self.proc.pid)
        # Close the child's ends here so that its death reads as EOF on our end.
        os.close(to_child_r)
        os.close(from_child_w)
        self.send = Connection(to_child_w, readable=False)
        self.conn = Connection(from_child_r, writable=False)
        self.ready = False
        self.started = time.monotonic()
        self.job_id: Any = None
        self.deadline = float("inf")
        self.stage: str | None = None

    def log_tail(self) -> str:
        try:
            text = self.log_path.read_text(encoding="utf-8", errors="replace")
        except OSError:
            return ""
        return text[-LOG_TAIL:]

    def alive(self) -> bool:
        return self.proc.poll() is None

    def kill(self) -> None:
        """End the worker and its process group (what its target started), then reap it."""
        kill_group(self.proc.pid)
        if self.alive():
            self.proc.kill()
        try:
            self.proc.wait(5)
        except subprocess.TimeoutExpired:
            pass  # unkillable (stuck in the kernel): leave it to the OS, drop our ends
        kill_group(self.proc.pid)  # a child forked while the worker was being killed
        self.reaper.untrack(self.proc.pid)
        self.conn.close()
        self.send.close()


class Pool:
    """``size`` workers; submit jobs with :meth:`submit`, collect events with :meth:`wait`."""

    def __init__(self, size: int, plugins: Sequence[str], log_dir: Path) -> None:
        self.size = size
        self.plugins = list(plugins)
        self.log_dir = Path(log_dir)
        self.log_dir.mkdir(parents=True, exist_ok=True)
        self._handles: list[_Handle] = []
        self._queue: list[tuple[Any, dict[str, Any], float, str]] = []
        self._spawned = 0
        self._reaper = Reaper()

    # -- public ----------------------------------------------------------------------------

    @property
    def busy(self) -> int:
        """Jobs submitted and not yet reported."""
        return len(self._queue) + sum(h.job_id is not None for h in self._handles)

    @property
    def free(self) -> int:
        """How many more jobs can start now without waiting."""
        return max(0, self.size - self.busy)

    def submit(self, job_id: Any, job: dict[str, Any], timeout: float, clock: str = "wall") -> None:
        """Queue ``job``; it starts on the next ready worker, with ``timeout`` seconds.

        ``clock="wall"`` counts the job's whole time; ``clock="target"`` only the time spent
        inside the target's calls (the worker reports them; module docs).
        """
        if clock not in ("wall", "target"):
            raise ValueError(f"clock={clock!r} must be 'wall' or 'target'")
        self._queue.append((job_id, job, timeout, clock))
        self._fill()

    def wait(self, timeout: float) -> list[Event]:
        """Events that arrive within ``timeout`` seconds (maybe none)."""
        self._fill()
        events: list[Event] = []
        now = time.monotonic()
        deadlines = [h.deadline for h in self._handles if h.job_id is not None]
        deadlines += [h.started + STARTUP_TIMEOUT for h in self._handles if not h.ready]
        limit = max(0.0, min([now + timeout, *deadlines]) - now)
        waitables: list[Any] = []
        for h in self._handles:
            waitables.append(h.conn)
        if waitables:
            multiprocessing.connection.wait(waitables, timeout=limit)
        elif limit:
            time.sleep(limit)
        for h in list(self._handles):
            events += self._poll(h)
        self._fill()
        return events

    def close(self) -> None:
        """Stop idle workers politely, then kill every worker still alive."""
        for h in self._handles:
            try:
                if h.alive() and h.job_id is None:
                    h.send.send_bytes(b'{"op": "stop"}')
                    h.proc.wait(2)
            except (OSError, ValueError, subprocess.TimeoutExpired):
                pass  # already gone: kill() below cleans up
            h.kill()
        self._handles.clear()
        self._reaper.close()

    # -- internals -------------------------------------------------------------------------

    def _fill(self) -> None:
        """Start queued jobs on idle ready workers; spawn workers for the rest (up to size)."""
        for h in self._handles:
            if not self._queue:
                break
            if h.ready and h.job_id is None:
                job_id, job, timeout, clock = self._queue.pop(0)
                h.job_id, h.stage = job_id, None
                limit = timeout if clock == "wall" else HARNESS_TIME_LIMIT
                h.deadline = time.monotonic() + limit + KILL_GRACE
                message = {**job, "timeout": timeout, "clock": clock}
                try:
                    h.send.send_bytes(dumps(message).encode())
                except (OSError, ValueError):
                    pass  # the worker died meanwhile: _poll reports it against this job
        starting = sum(not h.ready for h in self._handles)
        while len(self._handles) < self.size and starting < len(self._queue):
            self._spawn()
            starting += 1

    def _spawn(self) -> None:
        self._spawned += 1
        log = self.log_dir / f"worker-{self._spawned}.log"
        self._handles.append(_Handle(self.plugins, log, self._reaper))

    def _drop(self, h: _Handle) -> None:
        h.kill()
        self._handles.remove(h)

    def _poll(self, h: _Handle) -> list[Event]:
        events: list[Event] = []
        eof = False
        try:
            while h.conn.poll():
                msg = json.loads(h.conn.recv_bytes())
                if not h.ready:
                    if not msg.get("ready"):
                        self._drop(h)
                        raise CampaignError(
                            f"a worker could not start (plugins {self.plugins}):\n"
                            f"{msg.get('error', '')}"
                        )
                    h.ready = True
                    continue
                if "progress" in msg:
                    self._progress(h, msg["progress"])
                    continue
                kind = "ok" if msg.get("ok") else "error"
                events.append(Event(h.job_id, kind, msg, stage=h.stage))
                h.job_id, h.deadline, h.stage = None, float("inf"), None
        except (EOFError, OSError):
            eof = True  # the pipe closed: the process is dead or dying
        now = time.monotonic()
        if eof or not h.alive():
            try:
                code = h.proc.wait(5)
            except subprocess.TimeoutExpired:
                code = None
            log = h.log_tail()
            if not h.ready and h.job_id is None:
                self._drop(h)
                raise CampaignError(
                    f"a worker died while starting (exit code {code}); its log:\n{log}"
                )
            if h.job_id is not None:
                # Dead past its deadline: the worker ended itself on its own timeout (the
                # runner could not kill it in time, e.g. while stopped): a hang, not a crash.
                kind = "timeout" if now > h.deadline else "died"
                events.append(Event(h.job_id, kind, exitcode=code, log=log, stage=h.stage))
            self._drop(h)
        elif h.job_id is not None and now > h.deadline:
            log = h.log_tail()
            job_id, stage = h.job_id, h.stage
            self._drop(h)
            events.append(Event(job_id, "timeout", log=log, stage=stage))
        elif not h.ready and now > h.started + STARTUP_TIMEOUT:
            self._drop(h)
            raise CampaignError(f"a worker did not start within {STARTUP_TIMEOUT:.0f} s")
        return events

    @staticmethod
    def _progress(h: _Handle, note: Any) -> None:
        """A progress message of the job running on ``h`` (module docs)."""
        if not isinstance(note, dict) or h.job_id is None:
            return
        if isinstance(note.get("stage"), str):
            h.stage = note["stage"]
        now = time.monotonic()
        if note.get("clock") == "start":
            left = note.get("left")
            if isinstance(left, (int, float)) and not isinstance(left, bool):
                h.deadline = now + max(0.0, float(left)) + KILL_GRACE
        elif note.get("clock") == "stop":
            h.deadline = now + HARNESS_TIME_LIMIT + KILL_GRACE
