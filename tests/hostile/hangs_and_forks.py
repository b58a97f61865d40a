"""A target that passes the probe, then on its first batch starts a sleeping child and
hangs. After the runner is killed with kill -9, neither the worker nor its child may
survive; after a batch timeout, the child must die with the worker."""

import os
import subprocess
import time

from harness.targets import load_target

# robustray's own per-scene factory answers for the target (not probed: the target is).
_honest = load_target("robustray", probe=False).factory


def _note_pid(pid):
    """Append ``pid`` to the file named by $ROBUSTRAY_HOSTILE_PIDS (the test reads it)."""
    path = os.environ.get("ROBUSTRAY_HOSTILE_PIDS")
    if path:
        with open(path, "a", encoding="utf-8") as f:
            f.write(f"{pid}\n")


_calls = []


class _HangsAndForks:
    def __init__(self, inner):
        self.inner = inner

    def intersect(self, origins, directions, tmax):
        _calls.append(len(origins))
        if len(_calls) > 1:  # the probe (the first call) answers, the first batch hangs
            child = subprocess.Popen(["sleep", "600"])
            _note_pid(child.pid)
            time.sleep(3600)
        return self.inner.intersect(origins, directions, tmax)


def factory(vertices, faces):
    return _HangsAndForks(_honest(vertices, faces))
