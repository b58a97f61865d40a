"""Targets that import and build, then die on their first intersect call, the one-triangle
probe: ``crashes`` segfaults, ``hangs`` never answers."""

import ctypes
import time

from harness.targets import load_target

# robustray's own per-scene factory answers for the targets (not probed: the targets are).
_honest = load_target("robustray", probe=False).factory


class _Dying:
    def __init__(self, inner, die):
        self.inner = inner
        self.die = die

    def intersect(self, origins, directions, tmax):
        self.die()


def crashes(vertices, faces):
    return _Dying(_honest(vertices, faces), lambda: ctypes.string_at(0))  # SIGSEGV


def hangs(vertices, faces):
    return _Dying(_honest(vertices, faces), lambda: time.sleep(3600))
