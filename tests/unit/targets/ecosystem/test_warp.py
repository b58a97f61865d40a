"""The ``warp`` target: each claim of harness/targets/warp.py on explicit rays (device cpu)."""

from __future__ import annotations

import ecosystem_helpers as eco
import numpy as np
import pytest

from harness.targets import TargetUnusable
from robustray.errors import InvalidArgument

eco.require("warp")
cast = eco.caster("warp")


def test_declared_contract_precision_version_and_device():
    from harness.targets.warp import factory

    info = eco.assert_declared(
        factory,
        {"barycentrics", "occluded"},
        "warp-lang",
        t_min="closed",
        tmax="native",
        nonfinite="miss",
        precision="float32",
    )
    assert info.version["device"] == "cpu"


def test_a_device_warp_lacks_is_unusable_naming_its_devices():
    from harness.targets.warp import factory

    v, f = eco.one_triangle()
    with pytest.raises(TargetUnusable, match=r"no device 'nonesuch:7'.*devices: cpu"):
        factory(v, f, device="nonesuch:7")


def test_a_malformed_device_names_the_parameter():
    from harness.targets.warp import factory

    with pytest.raises(InvalidArgument, match=r"parameter device=0 must be a non-empty string"):
        factory(*eco.one_triangle(), device=0)


def test_hit_dtypes_t_in_units_of_d_and_barycentrics_converted():
    # Warp's (u, v) = (0.5, 0.2) here; robustray's (b1, b2) = (v, 1 - u - v).
    eco.assert_hit_at_half(cast(eco.one_triangle(), *eco.HIT_AT_HALF), np.float32, np.float64)


def test_prim_index_and_barycentrics_follow_the_face_vertex_order():
    res = cast(eco.permuted_triangle(), *eco.PERMUTED)
    eco.assert_permuted_answer(res)
    assert res["b2"][1] == 0


def test_closed_at_zero_origin_on_the_triangle():
    eco.assert_closed_at_zero(cast(eco.one_triangle(), *eco.AT_ZERO))


def test_nearest_of_two_not_lowest_index():
    assert cast(eco.stacked_pair(), *eco.NEAREST_OF_TWO)["prim"].tolist() == [1, 0]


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


@pytest.mark.xfail(
    strict=True,
    raises=eco.ChildKilled,
    reason="Warp 1.20.1 builds a wp.Mesh of zero triangles, and mesh_query_ray on it kills the "
    "process with SIGSEGV (return code -11)",
)
def test_empty_scene_misses():
    eco.assert_child_survived(eco.empty_scene_in_a_child("warp", "factory"))


def test_verify_smoke(tmp_path):
    res = eco.smoke("warp", tmp_path, ("tri.interior_hit", "tri.tmax", "api.occluded_consistent"))
    assert res.exit_code == 0, res.report()
