"""Targets that start a long-sleeping child process (as a careless library might) and note its
pid in the file named by $ROBUSTRAY_HOSTILE_PIDS, which the tests read:

- ``factory`` starts it on its first intersect call, then answers honestly: the child must not
  outlive the worker (or the throughput measurement);
- ``hangs_and_forks`` passes the probe, then on its first batch starts the child and hangs:
  after the runner is killed with kill -9, neither the worker nor its child may survive, and
  after a batch timeout the child must die with the worker.
"""

import os
import subprocess
import time

from harness.targets import load_target

# robustray's own per-scene factory answers for the target (not probed: the target is).
_honest = load_target("robustray", probe=False).factory


def _start_child() -> subprocess.Popen:
    # The child inherits the process's stdout and stderr, as a careless library's would.
    child = subprocess.Popen(["sleep", "600"])
    path = os.environ.get("ROBUSTRAY_HOSTILE_PIDS")
    if path:
        with open(path, "a", encoding="utf-8") as f:
            f.write(f"{child.pid}\n")
    return child


_started = []
_calls = []


class _Forking:
    def __init__(self, inner):
        self.inner = inner

    def intersect(self, origins, directions, tmax):
        if not _started:
            _started.append(_start_child())
        return self.inner.intersect(origins, directions, tmax)


class _HangsAndForks:
    def __init__(self, inner):
        self.inner = inner

    def intersect(self, origins, directions, tmax):
        _calls.append(len(origins))
        if len(_calls) > 1:  # the probe (the first call) answers, the first batch hangs
            _start_child()
            time.sleep(3600)
        return self.inner.intersect(origins, directions, tmax)


def factory(vertices, faces):
    return _Forking(_honest(vertices, faces))


def hangs_and_forks(vertices, faces):
    return _HangsAndForks(_honest(vertices, faces))
