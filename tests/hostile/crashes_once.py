"""A target whose crash depends on its process's state, not on the rays: it segfaults on its
second intersect call in a process (the first is the loader's probe) while the file named by
$ROBUSTRAY_HOSTILE_FLAG exists (removing the file first), so that no part of the batch dies
again when run alone."""

import ctypes
import os

from harness.targets import load_target

_honest = load_target("robustray", probe=False).factory
_calls = [0]


class _CrashesOnce:
    def __init__(self, inner):
        self.inner = inner

    def intersect(self, origins, directions, tmax):
        _calls[0] += 1
        flag = os.environ.get("ROBUSTRAY_HOSTILE_FLAG")
        if _calls[0] > 1 and flag and os.path.exists(flag):
            os.unlink(flag)
            ctypes.string_at(0)  # SIGSEGV
        return self.inner.intersect(origins, directions, tmax)


def factory(vertices, faces):
    return _CrashesOnce(_honest(vertices, faces))
