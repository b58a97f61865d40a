"""A target that imports and builds, then never answers its first intersect call: the
one-triangle probe."""

import time

from harness.targets import load_target

# robustray's own per-scene factory answers for the target (not probed: the target is).
_honest = load_target("robustray", probe=False).factory


class _Hanging:
    def __init__(self, inner):
        self.inner = inner

    def intersect(self, origins, directions, tmax):
        time.sleep(3600)


def factory(vertices, faces):
    return _Hanging(_honest(vertices, faces))
