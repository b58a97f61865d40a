"""The ``warp`` target: each claim of harness/targets/warp.py on explicit rays (device cpu)."""

from __future__ import annotations

import ecosystem_helpers as eco
import numpy as np
import pytest

from harness.targets import Contract, TargetUnusable
from robustray.errors import InvalidArgument

eco.require("warp")
cast = eco.caster("warp")


def test_a_device_warp_lacks_is_unusable_naming_its_devices():
    from harness.targets.warp import factory

    v, f = eco.one_triangle()
    with pytest.raises(TargetUnusable, match=r"no device 'nonesuch:7'.*devices: cpu"):
        factory(v, f, device="nonesuch:7")


def test_a_malformed_device_names_the_parameter():
    from harness.targets.warp import factory

    with pytest.raises(InvalidArgument, match=r"parameter device=0 must be a non-empty string"):
        factory(*eco.one_triangle(), device=0)


class TestSharedClaims(eco.SharedClaims):
    """Warp's answers: float32 t, float64 barycentrics (robustray's (b1, b2) = (v, 1 - u - v)
    of Warp's (u, v), computed in float64), a closed interval at 0."""

    specs = ("warp",)
    contract = Contract(t_min="closed", tmax="native", nonfinite="miss", precision="float32")
    capabilities = {"barycentrics", "occluded"}
    distribution = "warp-lang"
    t_dtype, b_dtype = np.float32, np.float64
    closed_at_zero = True


def test_the_device_is_part_of_the_version():
    assert eco.target("warp").version["device"] == "cpu"


def test_tmax_is_closed_through_the_nextafter_conversion():
    t, res = eco.tmax_sweep(cast)
    assert t == 1  # exact here: the hit point is exactly representable
    assert res["prim"].tolist() == [0, -1, -1, -1, 0]
    # tmax = 0 with the origin on the triangle: [0, 0] holds t = 0.
    assert cast(eco.one_triangle(), [[0.2, 0.3, 0]], eco.DOWN, [0])["prim"].tolist() == [0]


def test_nonfinite_rays_as_warp_answers_them():
    """Warp's own answers, passed through: the direction (0, 0, -inf) is a hit at t = 0."""
    res = cast(eco.one_triangle(), *eco.NONFINITE)
    assert res["prim"].tolist() == [-1, -1, -1, -1, 0] and res["t"][4] == 0
    denormal = cast(eco.one_triangle(), [[0.2, 0.3, 1]], [[0, 0, -1e-40]], [np.inf])
    assert denormal["prim"].tolist() == [-1]


def test_occluded_agrees_with_intersect():
    scene = eco.target("warp").build(*eco.stacked_pair())
    occ, hit = eco.occluded_and_hit(scene, *eco.OCCLUSION)
    assert occ == [False, True, True, False, False, False] == hit


def test_empty_batch():
    eco.assert_empty_batch(cast(eco.one_triangle(), *eco.EMPTY_BATCH))


@eco.kills_the_process(
    "Warp 1.20.1 builds a wp.Mesh of zero triangles, and mesh_query_ray on it kills the "
    "process with SIGSEGV (return code -11)"
)
def test_empty_scene_misses():
    eco.assert_child_survived(eco.empty_scene_in_a_child("warp", "factory"))


def test_verify_smoke(tmp_path):
    res = eco.smoke("warp", tmp_path, ("tri.interior_hit", "tri.tmax", "api.occluded_consistent"))
    assert res.exit_code == 0, res.report()
