"""A target that starts a long-sleeping child process on its first intersect call, then
answers honestly. Its child must not outlive the worker (or the throughput measurement)."""

import os
import subprocess

from harness.targets import load_target

# robustray's own per-scene factory answers for the target (not probed: the target is).
_honest = load_target("robustray", probe=False).factory


def _note_pid(pid):
    """Append ``pid`` to the file named by $ROBUSTRAY_HOSTILE_PIDS (the test reads it)."""
    path = os.environ.get("ROBUSTRAY_HOSTILE_PIDS")
    if path:
        with open(path, "a", encoding="utf-8") as f:
            f.write(f"{pid}\n")


_started = []


class _Forking:
    def __init__(self, inner):
        self.inner = inner

    def intersect(self, origins, directions, tmax):
        if not _started:
            # The child inherits the process's stdout and stderr, as a careless library's would.
            child = subprocess.Popen(["sleep", "600"])
            _started.append(child)
            _note_pid(child.pid)
        return self.inner.intersect(origins, directions, tmax)


def factory(vertices, faces):
    return _Forking(_honest(vertices, faces))
