"""The reaper process of :class:`harness.campaign.procs.Reaper` (standard library only).

Run as ``python -I -S _reaper.py``: it reads ``+PGID`` and ``-PGID`` lines on stdin and, at
end of file (the runner closed the pipe or died), sends SIGKILL to every group still listed.
Terminal signals are ignored: it must outlive the runner to do its work.
"""

import os
import signal
import sys

__all__ = ["main"]


def main() -> None:
    """Collect the listed process groups until end of input, then kill those still listed."""
    for sig in (signal.SIGINT, signal.SIGHUP, signal.SIGTERM):
        signal.signal(sig, signal.SIG_IGN)
    groups: set[int] = set()
    for raw in sys.stdin.buffer:
        line = raw.strip()
        if len(line) < 2 or line[:1] not in (b"+", b"-") or not line[1:].isdigit():
            continue
        pgid = int(line[1:])
        if pgid <= 1:
            continue
        if line[:1] == b"+":
            groups.add(pgid)
        else:
            groups.discard(pgid)
    for pgid in groups:
        try:
            os.killpg(pgid, signal.SIGKILL)
        except OSError:
            pass


if __name__ == "__main__":
    main()
