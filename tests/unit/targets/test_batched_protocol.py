"""The optional batched target protocol (``factory.build_batch``) and SceneRunner's use of it.

The robustray target's batched answers must be its per-scene answers bit for bit (a target
whose two paths differ is a bug in that target); malformed batched answers must be rejected
as strictly as per-scene ones; a raise in a batched call stays confined to its scenes.
"""

from __future__ import annotations

import numpy as np
import pytest
from targets_helpers import one_triangle, per_scene_info

from harness.families import gen
from harness.properties.scenes import SceneRunner
from harness.targets import TargetInfo, TargetUnusable, load_target
from robustray.errors import InvalidArgument
from robustray.precision import FLOAT32

F32 = np.float32

FAMILIES = [
    ("random", {}),
    ("random", {"rays_per_scene": 16}),
    ("edge", {}),
    ("vertex", {}),
    ("inside_mesh", {}),
    ("degenerate", {}),
    ("nonfinite", {}),
]


def _bits(a: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(a).view(np.uint8)


@pytest.mark.parametrize(("family", "params"), FAMILIES, ids=lambda x: str(x))
def test_robustray_batched_answers_are_the_per_scene_answers(family, params):
    batch = gen(family, params, 11, 0, 150, FLOAT32)
    info = load_target("robustray")
    batched = SceneRunner(batch, info)
    single = SceneRunner(batch, per_scene_info(info))
    assert batched.batched is not None and single.batched is None
    O, D, T = batch.origins, batch.directions, batch.tmax
    a, b = batched.intersect(O, D, T), single.intersect(O, D, T)
    assert a.t.dtype == np.float64 and a.prim.dtype == np.int64 and a.b1.dtype == np.float64
    for key in ("t", "prim", "b1", "b2", "raised"):
        assert np.array_equal(_bits(getattr(a, key)), _bits(getattr(b, key))), key
    assert a.error is None and b.error is None
    assert batched.has_occluded and single.has_occluded
    # occluded at the batch's tmax and at the target's own t (api.occluded_consistent's two).
    own = np.where(a.hit, a.t, batch.tmax.reshape(-1)).astype(F32).reshape(T.shape)
    for tm in (T, own):
        occ_a, raised_a, err_a = batched.occluded(O, D, tm)
        occ_b, raised_b, err_b = single.occluded(O, D, tm)
        assert occ_a.dtype == np.bool_ and np.array_equal(occ_a, occ_b)
        assert not raised_a.any() and not raised_b.any() and err_a is err_b is None


class _Batched:
    """A batched mt32 whose answers can be spoiled in one way (``how``)."""

    def __init__(self, vertices, faces, how):
        mt32 = load_target("mt32").factory
        self.scenes = [mt32(v, faces) for v in vertices]
        self.how = how
        self.seen = None

    def intersect(self, o, d, t):
        if self.how == "raise":
            raise RuntimeError("planted batched raise")
        parts = [sc.intersect(o[s], d[s], t[s]) for s, sc in enumerate(self.scenes)]
        res = {k: np.stack([p[k] for p in parts]) for k in parts[0]}
        o[:], d[:], t[:] = 7, 7, 7  # a target may write into its inputs
        if self.how == "flat":
            res["t"] = res["t"].reshape(-1)
        elif self.how == "half_miss":
            res["prim"][0, 0] = -1
            res["t"][0, 0] = F32(0.5)
        elif self.how == "bad_prim":
            res["prim"][-1, 0] = 5
        elif self.how == "float_prim":
            res["prim"] = res["prim"].astype(np.float32)
        elif self.how == "not_a_mapping":
            return [res["t"], res["prim"]]
        return res

    def occluded(self, o, d, t):
        res = self.intersect(o, d, t)
        occ = res["prim"] >= 0
        return occ.reshape(-1) if self.how == "flat_occ" else occ


def _info(how: str, *, per_scene_raises: bool = False) -> TargetInfo:
    mt32 = load_target("mt32").factory

    def factory(vertices, faces):
        if per_scene_raises and vertices[0, 0] < 0:

            class Raiser:
                def intersect(self, o, d, t):
                    raise RuntimeError("planted per-scene raise")

                occluded = intersect

            return Raiser()
        return mt32(vertices, faces)

    factory.build_batch = lambda V, f: _Batched(V, f, how)
    return TargetInfo(spec=f"planted-{how}", kind="module", name=f"planted-{how}", factory=factory)


def test_a_good_batched_target_is_used_and_matches_per_scene():
    batch = gen("random", {"rays_per_scene": 4}, 5, 0, 30, FLOAT32)
    keep = [a.copy() for a in (batch.vertices, batch.origins, batch.directions, batch.tmax)]
    info = _info("good").probe()
    runner = SceneRunner(batch, info)
    assert runner.batched is not None and runner._scenes is None  # no per-scene build
    a = runner.intersect(batch.origins, batch.directions, batch.tmax)
    b = SceneRunner(batch, load_target("mt32")).intersect(
        batch.origins, batch.directions, batch.tmax
    )
    for key in ("t", "prim", "b1", "b2"):
        assert np.array_equal(getattr(a, key), getattr(b, key), equal_nan=True), key
    for x, y in zip(
        keep, (batch.vertices, batch.origins, batch.directions, batch.tmax), strict=True
    ):
        assert np.array_equal(x, y, equal_nan=True)  # nothing the target wrote leaked back


@pytest.mark.parametrize(
    ("how", "match"),
    [
        ("flat", r"batched intersect\(\) returned 't' of shape \(32,\).*expected \(8, 4\)"),
        ("half_miss", r"batched answer .*t=0.5 with prim=-1 at ray 0"),
        ("bad_prim", r"batched answer .*prim=5 at ray 28.*\[0, 1\)"),
        ("float_prim", r"'prim' of shape \(32,\) and dtype float32; expected \(32,\) signed int"),
        (
            "not_a_mapping",
            r"(?s)batched answer .*intersect\(\) returned .*list.*expected a mapping",
        ),
        ("flat_occ", r"batched occluded\(\) returned .*expected \(8, 4\) bool"),
    ],
)
def test_malformed_batched_answers_are_target_unusable(how, match):
    batch = gen("random", {"rays_per_scene": 4}, 5, 0, 32, FLOAT32)
    assert batch.tmax.shape == (8, 4)
    runner = SceneRunner(batch, _info(how))
    with pytest.raises(TargetUnusable, match=match):
        if how == "flat_occ":
            runner.occluded(batch.origins, batch.directions, batch.tmax)
        else:
            runner.intersect(batch.origins, batch.directions, batch.tmax)


def test_the_probe_checks_the_batched_path():
    with pytest.raises(TargetUnusable, match=r"'t' of shape \(4,\).*expected \(2, 2\)"):
        _info("flat").probe()

    info = _info("good")
    mt32 = load_target("mt32").factory

    class NoOccluded:
        def __init__(self, V, f):
            self.inner = _Batched(V, f, "good")

        def intersect(self, o, d, t):
            return self.inner.intersect(o, d, t)

    info.factory.build_batch = NoOccluded
    assert callable(getattr(mt32(*one_triangle()), "occluded", None))
    with pytest.raises(TargetUnusable, match="lacks occluded.*per-scene one has it"):
        info.probe()


def test_a_batched_raise_is_redone_per_scene_and_confined():
    batch = gen("random", {}, 5, 0, 40, FLOAT32)
    bad = batch.vertices[:, 0, 0] < 0
    assert bad.any() and not bad.all()
    runner = SceneRunner(batch, _info("raise", per_scene_raises=True))
    ans = runner.intersect(batch.origins, batch.directions, batch.tmax)
    assert np.array_equal(ans.raised, bad) and "planted per-scene raise" in ans.error
    ref = SceneRunner(batch, load_target("mt32")).intersect(
        batch.origins, batch.directions, batch.tmax
    )
    assert np.array_equal(ans.prim[~bad], ref.prim[~bad])
    assert np.array_equal(ans.t[~bad], ref.t[~bad])
    occ, raised, err = runner.occluded(batch.origins, batch.directions, batch.tmax)
    assert np.array_equal(raised, bad) and "planted per-scene raise" in err
    assert np.array_equal(occ[~bad], ref.hit[~bad])


def test_batched_build_errors_and_bad_rays():
    batch = gen("random", {}, 5, 0, 8, FLOAT32)
    info = _info("good")

    def broken(V, f):
        raise ValueError("planted build_batch failure")

    info.factory.build_batch = broken
    with pytest.raises(TargetUnusable, match="build_batch raised ValueError.*8 scenes"):
        info.build_batch(batch.vertices, batch.faces)
    # The runner then builds scene by scene, where a refusal is the scene's own (api.builds).
    runner = SceneRunner(batch, info)
    assert runner.batched is None and len(runner.scenes) == 8
    info.factory.build_batch = lambda V, f: object()
    with pytest.raises(TargetUnusable, match="build_batch returned .*no intersect"):
        SceneRunner(batch, info)
    # Rays of another dtype: the per-scene path's InvalidArgument, batched target or not.
    runner = SceneRunner(batch, load_target("robustray"))
    with pytest.raises(InvalidArgument, match="origins has dtype float64"):
        runner.intersect(batch.origins.astype(np.float64), batch.directions, batch.tmax)


def test_targets_without_build_batch_run_per_scene():
    batch = gen("random", {}, 5, 0, 8, FLOAT32)
    for spec in ("mt32", "embree"):
        runner = SceneRunner(batch, load_target(spec))
        assert runner.batched is None and len(runner.scenes) == 8
    # A bare factory is always run per scene (the batched path is TargetInfo's).
    raw = load_target("robustray").factory
    assert SceneRunner(batch, raw).batched is None
