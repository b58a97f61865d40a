"""The ``mitsuba`` target: each claim of harness/targets/mitsuba.py on explicit rays, in the
scalar and LLVM variants, with Embree's robust flag off (Mitsuba's default) and on."""

from __future__ import annotations

import ecosystem_helpers as eco
import numpy as np
import pytest

from harness.targets import Contract, TargetUnusable, load_target, split_spec
from harness.targets.mitsuba import factory
from robustray.errors import InvalidArgument

mi = eco.require("mitsuba")

VARIANTS = ["scalar_rgb", "llvm_ad_rgb"]


def _config(variant: str, robust: bool) -> dict:
    if variant not in mi.variants():
        pytest.skip(f"this Mitsuba build has no variant {variant}")
    return {"variant": variant, "robust": robust}


@pytest.fixture(params=[(v, r) for v in VARIANTS for r in (False, True)], ids=str)
def config(request):
    return _config(*request.param)


def cast(config, scene, o, d, tmax):
    return eco.build_cast(factory, scene, o, d, tmax, **config)


def test_declared_contract_follows_the_robust_flag(config):
    scene = factory(*eco.one_triangle(), **config)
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
        factory(*eco.one_triangle(), variant="rgb_ray")


@pytest.mark.parametrize(("key", "value"), [("robust", "yes"), ("robust", 1), ("variant", 3)])
def test_a_malformed_parameter_names_it(key, value):
    with pytest.raises(InvalidArgument, match=rf"parameter {key}="):
        factory(*eco.one_triangle(), **{key: value})


class TestSharedClaimsFast(eco.SharedClaims):
    """Mitsuba's default (robust off), in each variant: float32 t and barycentrics, an open
    interval at 0."""

    specs = tuple(f"mitsuba?variant={v}" for v in VARIANTS)
    contract = Contract(t_min="open", tmax="native", nonfinite="miss", precision="float32")
    capabilities = {"barycentrics", "occluded"}
    distribution = "mitsuba"
    t_dtype = b_dtype = np.float32
    closed_at_zero = False

    @pytest.fixture
    def spec(self, request) -> str:
        _config(split_spec(request.param)[1]["variant"], False)  # skips a missing variant
        return request.param


class TestSharedClaimsRobust(TestSharedClaimsFast):
    """Embree's robust mode (``robust=true``): the same, with a closed interval at 0."""

    specs = tuple(f"mitsuba?variant={v}&robust=true" for v in VARIANTS)
    contract = Contract(t_min="closed", tmax="native", nonfinite="miss", precision="float32")
    closed_at_zero = True


def test_tmax_is_native_and_inclusive(config):
    # Exact t = 1. Fast mode decides on the unrounded t: maxt = 1 hits, the float below
    # misses. Robust mode compares its rounded t with maxt (module docs of open3d/embree).
    t, res = eco.tmax_sweep(cast, config, at=1)
    below = config["robust"] and t <= eco.next_down(1)
    assert res["prim"].tolist() == [0, 0 if below else -1, -1, -1, 0]


def test_nonfinite_rays_miss(config):
    res = cast(config, eco.one_triangle(), *eco.NONFINITE)
    assert res["prim"].tolist() == [-1] * 5


def test_denormal_direction_is_a_valid_hit_with_nan_t_in_fast_mode(config):
    """Mitsuba's answer, passed through. The exact t, 1e40, exceeds the float32 range."""
    res = cast(config, eco.one_triangle(), [[0.2, 0.3, 1]] * 2, [[0, 0, -1e-40]] * 2, [np.inf, 10])
    if config["robust"]:
        assert res["prim"].tolist() == [-1, -1]
    else:
        assert res["prim"].tolist() == [0, -1] and np.isnan(res["t"][0])


def test_occluded_is_ray_test_as_mitsuba_answers_it(config):
    o = [[0.2, 0.3, 1]] * 4 + [[3, 3, 1], [3, 3, 1]]
    tmax = [0.5, 1.5, 2.5, np.nan, 10, -1]
    occ, hit = eco.occluded_and_hit(factory(*eco.stacked_pair(), **config), o, eco.DOWN * 6, tmax)
    assert hit == [False, True, True, False, False, False]
    # ray_test answers True for maxt < 0 whatever the geometry (the last ray meets nothing).
    assert occ == [False, True, True, False, False, True]


def test_empty_scene_and_empty_batch(config):
    eco.assert_empty_scene_and_batch(cast, config)


@eco.kills_the_process(
    "Dr.Jit 1.5.0 aborts the process on a ray batch of size 0 in an llvm variant "
    "(jit_var(r0): unknown variable!); the adapter answers empty batches itself"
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
    eco.assert_child_survived(eco.run_isolated(code))


def test_verify_smoke(tmp_path):
    eco.smoke("mitsuba", tmp_path, ("tri.interior_hit", "tri.tmax", "api.occluded_consistent"))
