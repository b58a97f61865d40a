"""A target that prints on every call: a line per ray to stdout and 64 KiB to stderr, then
answers honestly. What it prints must change no verdict, wherever the harness's own output
goes, and its log file stays capped."""

import sys

from harness.targets import load_target

# robustray's own per-scene factory answers for the target (not probed: the target is).
_honest = load_target("robustray", probe=False).factory

_BLOCK = "x" * 65536


class _Chatty:
    def __init__(self, inner):
        self.inner = inner

    def intersect(self, origins, directions, tmax):
        for i in range(len(origins)):
            print(f"prints_a_lot: ray {i} of {len(origins)}")
        sys.stdout.flush()
        sys.stderr.write(_BLOCK)
        sys.stderr.flush()
        return self.inner.intersect(origins, directions, tmax)


def factory(vertices, faces):
    return _Chatty(_honest(vertices, faces))
