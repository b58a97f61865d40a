"""recording_rays: what a counterexample stores as the rays the target received."""

from __future__ import annotations

import numpy as np

from harness.families import gen
from harness.properties import get_property, load_catalogue
from harness.properties.scenes import Flat, SceneRunner
from harness.targets import load_target
from harness.targets.validation import recording_rays
from robustray.precision import FLOAT32

load_catalogue()


class _Scribbler:
    """Writes into the rays it is given (as embreex writes hit distances into tmax)."""

    def __init__(self, vertices, faces):
        pass

    def intersect(self, origins, directions, tmax):
        tmax[...] = -1.0
        origins[...] = np.nan
        n = origins.shape[0]
        return {"t": np.full(n, np.inf, np.float32), "prim": np.full(n, -1, np.int32)}


def test_the_log_holds_the_rays_as_given_before_the_target_wrote_into_them():
    batch = gen("random", {}, 3, 0, 4, FLOAT32)
    with recording_rays() as calls:
        SceneRunner(batch, _Scribbler).intersect(batch.origins, batch.directions, batch.tmax)
    assert [c["method"] for c in calls] == ["intersect"] * batch.n_scenes
    o = np.concatenate([c["origins"] for c in calls])
    t = np.concatenate([c["tmax"] for c in calls])
    assert o.dtype == np.float32 and np.array_equal(o, batch.origins.reshape(-1, 3))
    assert np.array_equal(t, batch.tmax.reshape(-1))
    # Outside the block nothing is kept.
    SceneRunner(batch, _Scribbler).intersect(batch.origins, batch.directions, batch.tmax)
    assert len(calls) == batch.n_scenes


def test_derived_rays_are_logged_as_the_target_received_them():
    """tri.behind_origin reverses or moves rays: the log shows those, not the family's."""
    prop = get_property("tri.behind_origin")
    batch = gen("random", {}, 5, 0, 30, FLOAT32)
    target = load_target("robustray")
    for i in range(batch.n_cases):
        case = batch.take([i])
        with recording_rays() as calls:
            prop.describe_case(case, target)
        (call,) = calls
        assert call["origins"].shape == (1, 1, 3)  # the batched path: (S, R, 3)
        O, D, _ = prop.rays(case, Flat.of(case))
        assert np.array_equal(call["origins"].reshape(1, 3), O)
        assert np.array_equal(call["directions"].reshape(1, 3), D)
