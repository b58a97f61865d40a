"""The ``mitsuba`` target: each claim of harness/targets/mitsuba.py on explicit rays, in the
scalar and LLVM variants, with Embree's robust flag off (Mitsuba's default) and on."""

from __future__ import annotations

import numpy as np
import pytest
from ecosystem_helpers import (
    NONFINITE,
    ChildKilled,
    assert_child_survived,
    next_down,
    one_triangle,
    permuted_triangle,
    rays,
    require,
    run_isolated,
    smoke,
    stacked_pair,
)

from harness.targets import Contract, TargetUnusable, load_target
from harness.targets.mitsuba import factory
from robustray.errors import InvalidArgument

mi = require("mitsuba")

DOWN = [[0, 0, -1]]
VARIANTS = ["scalar_rgb", "llvm_ad_rgb"]


@pytest.fixture(params=[(v, r) for v in VARIANTS for r in (False, True)], ids=str)
def config(request):
    variant, robust = request.param
    if variant not in mi.variants():
        pytest.skip(f"this Mitsuba build has no variant {variant}")
    return {"variant": variant, "robust": robust}


def cast(config, scene, o, d, tmax):
    return factory(*scene, **config).intersect(*rays(o, d, tmax))


def test_declared_contract_follows_the_robust_flag(config):
    scene = factory(*one_triangle(), **config)
    t_min = "closed" if config["robust"] else "open"
    assert scene.contract == Contract(t_min=t_min, tmax="native", precision="float32")
    assert factory.contract.t_min == "open"  # the defaults: scalar_rgb, robust off
    assert scene.version_info()["variant"] == config["variant"]
    assert scene.version_info()["mitsuba"].count(".") == 2


def test_robust_is_a_spec_parameter_that_sets_the_effective_contract():
    fast, robust = load_target("mitsuba"), load_target("mitsuba?robust=true")
    assert (fast.contract.t_min, robust.contract.t_min) == ("open", "closed")
    assert robust.spec == "mitsuba?robust=true" and robust.version["robust"] == "True"


def test_an_unknown_variant_is_unusable_naming_the_variants():
    with pytest.raises(TargetUnusable, match=r"variant='rgb_ray'.*it has: scalar_rgb"):
        factory(*one_triangle(), variant="rgb_ray")


@pytest.mark.parametrize(("key", "value"), [("robust", "yes"), ("robust", 1), ("variant", 3)])
def test_a_malformed_parameter_names_it(key, value):
    with pytest.raises(InvalidArgument, match=rf"parameter {key}="):
        factory(*one_triangle(), **{key: value})


def test_hit_dtypes_t_in_units_of_d_and_barycentrics(config):
    res = cast(config, one_triangle(), [[0.2, 0.3, 1]], [[0, 0, -2]], [10])
    assert res["t"].dtype == np.float32 and res["b1"].dtype == np.float32
    assert res["prim"].dtype.kind == "i" and res["prim"].tolist() == [0]
    np.testing.assert_allclose(res["t"], [0.5], rtol=3e-7)
    np.testing.assert_allclose([res["b1"][0], res["b2"][0]], [0.2, 0.3], atol=1e-6)


def test_prim_index_and_barycentrics_follow_the_face_vertex_order(config):
    res = cast(config, permuted_triangle(), [[0.2, 0.3, 1], [3, 3, 1]], DOWN * 2, [10, 10])
    assert res["prim"].tolist() == [2, -1]
    np.testing.assert_allclose([res["b1"][0], res["b2"][0]], [0.3, 0.5], atol=1e-6)
    assert np.isinf(res["t"][1]) and res["b1"][1] == 0


def test_t_at_zero_is_open_by_default_and_closed_when_robust(config):
    o = [[0.2, 0.3, 0], [0.2, 0.3, 0]]
    res = cast(config, one_triangle(), o, [[0, 0, -1], [0, 0, 1]], [10, 10])
    if config["robust"]:
        assert res["prim"].tolist() == [0, 0] and res["t"].tolist() == [0, 0]
    else:
        assert res["prim"].tolist() == [-1, -1]


def test_nearest_of_two_not_lowest_index(config):
    res = cast(config, stacked_pair(), [[0.2, 0.3, 1], [0.2, 0.3, -0.5]], DOWN * 2, [10, 10])
    assert res["prim"].tolist() == [1, 0]


def test_tmax_is_native_and_inclusive(config):
    # Exact t = 1. Fast mode decides on the unrounded t: maxt = 1 hits, the float below
    # misses. Robust mode compares its rounded t with maxt (module docs of open3d/embree).
    v, f = one_triangle()
    t = cast(config, (v, f), [[0.2, 0.3, 1]], DOWN, [np.inf])["t"][0]
    tmaxes = [1, next_down(1), np.nan, -1, np.inf]
    res = cast(config, (v, f), [[0.2, 0.3, 1]] * 5, DOWN * 5, tmaxes)
    below = config["robust"] and t <= next_down(1)
    assert res["prim"].tolist() == [0, 0 if below else -1, -1, -1, 0]


def test_nonfinite_rays_miss(config):
    res = cast(config, one_triangle(), *NONFINITE)
    assert res["prim"].tolist() == [-1] * 5


def test_denormal_direction_is_a_valid_hit_with_nan_t_in_fast_mode(config):
    """Mitsuba's answer, passed through. The exact t, 1e40, exceeds the float32 range."""
    res = cast(config, one_triangle(), [[0.2, 0.3, 1]] * 2, [[0, 0, -1e-40]] * 2, [np.inf, 10])
    if config["robust"]:
        assert res["prim"].tolist() == [-1, -1]
    else:
        assert res["prim"].tolist() == [0, -1] and np.isnan(res["t"][0])


def test_occluded_is_ray_test_as_mitsuba_answers_it(config):
    v, f = stacked_pair()
    o = [[0.2, 0.3, 1]] * 4 + [[3, 3, 1], [3, 3, 1]]
    tmax = [0.5, 1.5, 2.5, np.nan, 10, -1]
    scene = factory(v, f, **config)
    occ = scene.occluded(*rays(o, DOWN * 6, tmax))
    hit = scene.intersect(*rays(o, DOWN * 6, tmax))["prim"] >= 0
    assert occ.dtype == np.bool_
    assert hit.tolist() == [False, True, True, False, False, False]
    # ray_test answers True for maxt < 0 whatever the geometry (the last ray meets nothing).
    assert occ.tolist() == [False, True, True, False, False, True]


def test_empty_scene_and_empty_batch(config):
    v, _ = one_triangle()
    res = cast(config, (v, np.zeros((0, 3), np.int32)), [[0.2, 0.3, 1]], DOWN, [10])
    assert res["prim"].tolist() == [-1]
    empty = cast(config, one_triangle(), np.zeros((0, 3)), np.zeros((0, 3)), [])
    assert empty["t"].shape == (0,) and empty["prim"].shape == (0,)


@pytest.mark.xfail(
    strict=True,
    raises=ChildKilled,
    reason="Dr.Jit 1.5.0 aborts the process on a ray batch of size 0 in an llvm variant "
    "(jit_var(r0): unknown variable!); the adapter answers empty batches itself",
)
def test_raw_llvm_ray_intersect_on_an_empty_batch():
    if "llvm_ad_rgb" not in mi.variants():
        pytest.skip("no llvm_ad_rgb variant")
    code = """
import mitsuba as mi
mi.set_variant("llvm_ad_rgb")
scene = mi.load_dict({"type": "scene", "m": {"type": "sphere"}})
z = mi.Float([])
pi = scene.ray_intersect_preliminary(mi.Ray3f(mi.Point3f(z, z, z), mi.Vector3f(z, z, z)))
print(len(pi.t))
"""
    assert_child_survived(run_isolated(code))


def test_verify_smoke(tmp_path):
    smoke("mitsuba", tmp_path, ("tri.interior_hit", "tri.tmax", "api.occluded_consistent"))
