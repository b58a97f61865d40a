"""Child processes that end with the run: sessions, group kills, death with the parent.

Every process that runs a target (a campaign worker, the throughput measurement) is started
in a session of its own (``start_new_session=True``), so it leads a process group holding
whatever the target starts (a ``subprocess``, a ``fork``). Ending such a process means ending
its group (:func:`kill_group`). Three things make sure nothing outlives the run, even when
the runner itself is killed with ``kill -9``:

- the child asks the kernel to kill it when its parent dies (:func:`die_with_parent`,
  Linux ``prctl(PR_SET_PDEATHSIG)``, prctl(2)); the signal follows the parent *thread* that
  started the child, so a pool running in another thread (a Dask worker's) does without;
- the child watches its control pipe (:func:`watch_parent`): when the runner's end closes,
  the child ends its own group, on every POSIX system;
- a :class:`Reaper`, one small process per pool outside every worker group, is told each
  group the runner starts; when its pipe from the runner closes (the runner exited or died)
  it kills the groups still listed. It covers what the other two cannot: the kernel's
  parent-death signal kills the worker alone, not the processes its target started.
"""

from __future__ import annotations

import ctypes
import os
import select
import signal
import subprocess
import sys
import threading
from collections.abc import Callable
from pathlib import Path

__all__ = ["Reaper", "die_with_parent", "end_own_group", "kill_group", "watch_parent"]

#: prctl option: the signal a process gets when its parent thread dies (linux/prctl.h).
_PR_SET_PDEATHSIG = 1
_REAPER_SCRIPT = Path(__file__).with_name("_reaper.py")


def die_with_parent() -> bool:
    """Have the kernel send SIGKILL to this process when its parent dies (Linux only).

    Returns True when the request was accepted. Elsewhere (or without a usable libc) it
    returns False and :func:`watch_parent` is the fallback.
    """
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        return libc.prctl(_PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0) == 0
    except (OSError, AttributeError):
        return False


def kill_group(pgid: int) -> None:
    """SIGKILL every process of group ``pgid``; a group already gone is not an error."""
    try:
        os.killpg(pgid, signal.SIGKILL)
    except (ProcessLookupError, PermissionError):
        pass


def end_own_group() -> None:
    """Kill this process and its group when it leads one (else this process only)."""
    if os.getpgrp() == os.getpid():
        kill_group(os.getpid())
    os.kill(os.getpid(), signal.SIGKILL)


def watch_parent(
    control_fd: int, tick: Callable[[], None] | None = None, interval: float = 0.25
) -> threading.Thread:
    """Start a daemon thread that ends this process's group when ``control_fd`` hangs up.

    ``control_fd`` is the read end of the pipe from the parent: poll(2) reports POLLHUP on
    it once no writer is left, that is when the parent has closed it or died (only the parent
    holds the write end). ``tick`` runs every ``interval`` seconds meanwhile (the worker caps
    its output file and enforces its own deadline there). The thread stops when the
    descriptor is closed (POLLNVAL: the process is exiting normally).
    """
    poller = select.poll()
    poller.register(control_fd, 0)  # POLLHUP, POLLERR and POLLNVAL are always reported

    def run() -> None:
        while True:
            events = poller.poll(int(interval * 1000))
            for _, ev in events:
                if ev & select.POLLNVAL:
                    return
                if ev & (select.POLLHUP | select.POLLERR):
                    end_own_group()
            if tick is not None:
                tick()

    thread = threading.Thread(target=run, name="robustray-watchdog", daemon=True)
    thread.start()
    return thread


class Reaper:
    """Kills the process groups it was told about when the runner goes away.

    The reaper is a separate interpreter (``_reaper.py``, standard library only) in a session
    of its own, reading ``+PGID`` / ``-PGID`` lines on its stdin; at end of file it kills the
    groups still listed and exits. Only this object holds the pipe's write end (the runner's
    other children are started with ``close_fds``), so end of file means the runner closed
    it or died. Started on the first :meth:`track`.
    """

    def __init__(self) -> None:
        self._proc: subprocess.Popen[bytes] | None = None

    def _send(self, line: str) -> None:
        if self._proc is None or self._proc.stdin is None:
            return
        try:
            self._proc.stdin.write(line.encode())
            self._proc.stdin.flush()
        except (BrokenPipeError, OSError, ValueError):
            pass  # the reaper is gone: die_with_parent and watch_parent remain

    def track(self, pgid: int) -> None:
        """Kill group ``pgid`` if the runner dies before :meth:`untrack`."""
        if self._proc is None:
            self._proc = subprocess.Popen(
                [sys.executable, "-I", "-S", str(_REAPER_SCRIPT)],
                stdin=subprocess.PIPE,
                stdout=subprocess.DEVNULL,
                stderr=subprocess.DEVNULL,
                start_new_session=True,
            )
        self._send(f"+{pgid}\n")

    def untrack(self, pgid: int) -> None:
        """Group ``pgid`` has been ended by the runner itself."""
        self._send(f"-{pgid}\n")

    def close(self) -> None:
        """Stop the reaper (it kills any group still tracked) and wait for it."""
        if self._proc is None:
            return
        try:
            if self._proc.stdin is not None:
                self._proc.stdin.close()
        except OSError:
            pass
        try:
            self._proc.wait(5)
        except subprocess.TimeoutExpired:
            self._proc.kill()
            self._proc.wait()
        self._proc = None
