"""A target that imports and builds, then segfaults on its first intersect call: the
one-triangle probe."""

import ctypes

from harness.targets import load_target

# robustray's own per-scene factory answers for the target (not probed: the target is).
_honest = load_target("robustray", probe=False).factory


class _Crashing:
    def __init__(self, inner):
        self.inner = inner

    def intersect(self, origins, directions, tmax):
        ctypes.string_at(0)  # SIGSEGV


def factory(vertices, faces):
    return _Crashing(_honest(vertices, faces))
