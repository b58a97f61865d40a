"""A target that answers scenes of a few faces honestly and hangs on larger ones: every
batch of the one-triangle families passes, and the throughput measurement (an 80-face
icosphere) never ends unless the run's limits end it."""

import time

from harness.targets import load_target

# robustray's own per-scene factory answers for the target (not probed: the target is).
_honest = load_target("robustray", probe=False).factory


class _HangsOnBig:
    def __init__(self, inner, n_faces):
        self.inner, self.n_faces = inner, n_faces

    def intersect(self, origins, directions, tmax):
        if self.n_faces > 8:
            time.sleep(3600)
        return self.inner.intersect(origins, directions, tmax)


def factory(vertices, faces):
    return _HangsOnBig(_honest(vertices, faces), len(faces))
