"""The ``warp`` target: each claim of harness/targets/warp.py on explicit rays (device cpu)."""

from __future__ import annotations

import numpy as np
import pytest
from ecosystem_helpers import (
    NONFINITE,
    ChildKilled,
    assert_child_survived,
    assert_contract,
    cast,
    empty_scene_in_a_child,
    next_down,
    occlude,
    one_triangle,
    permuted_triangle,
    require,
    smoke,
    stacked_pair,
    target,
)

from harness.targets import TargetUnusable
from robustray.errors import InvalidArgument

require("warp")

DOWN = [[0, 0, -1]]


def test_declared_contract_precision_version_and_device():
    info = target("warp")
    assert info.precision == "float32"
    assert info.capabilities == {"barycentrics", "occluded"}
    assert info.version["warp-lang"].count(".") == 2
    assert info.version["device"] == "cpu"
    from harness.targets.warp import factory

    assert_contract(factory, "closed", "native", "miss", "float32")


def test_a_device_warp_lacks_is_unusable_naming_its_devices():
    from harness.targets.warp import factory

    v, f = one_triangle()
    with pytest.raises(TargetUnusable, match=r"no device 'nonesuch:7'.*devices: cpu"):
        factory(v, f, device="nonesuch:7")


def test_a_malformed_device_names_the_parameter():
    from harness.targets.warp import factory

    with pytest.raises(InvalidArgument, match=r"parameter device=0 must be a non-empty string"):
        factory(*one_triangle(), device=0)


def test_hit_dtypes_t_in_units_of_d_and_barycentrics_converted():
    res = cast("warp", *one_triangle(), [[0.2, 0.3, 1]], [[0, 0, -2]], [10])
    assert res["t"].dtype == np.float32 and res["prim"].dtype.kind == "i"
    assert res["b1"].dtype == np.float64 and res["b2"].dtype == np.float64
    assert res["prim"].tolist() == [0]
    np.testing.assert_allclose(res["t"], [0.5], rtol=3e-7)
    # Warp's (u, v) = (0.5, 0.2) here; robustray's (b1, b2) = (v, 1 - u - v).
    np.testing.assert_allclose([res["b1"][0], res["b2"][0]], [0.2, 0.3], atol=1e-6)


def test_prim_index_and_barycentrics_follow_the_face_vertex_order():
    res = cast("warp", *permuted_triangle(), [[0.2, 0.3, 1], [3, 3, 1]], DOWN * 2, [10, 10])
    assert res["prim"].tolist() == [2, -1]
    np.testing.assert_allclose([res["b1"][0], res["b2"][0]], [0.3, 0.5], atol=1e-6)
    assert np.isinf(res["t"][1]) and res["b1"][1] == 0 and res["b2"][1] == 0


def test_closed_at_zero_origin_on_the_triangle():
    o = [[0.2, 0.3, 0], [0.2, 0.3, 0]]
    res = cast("warp", *one_triangle(), o, [[0, 0, -1], [0, 0, 1]], [10, 10])
    assert res["prim"].tolist() == [0, 0]
    assert res["t"].tolist() == [0, 0]


def test_nearest_of_two_not_lowest_index():
    res = cast("warp", *stacked_pair(), [[0.2, 0.3, 1], [0.2, 0.3, -0.5]], DOWN * 2, [10, 10])
    assert res["prim"].tolist() == [1, 0]


def test_tmax_is_closed_through_the_nextafter_conversion():
    v, f = one_triangle()
    t = cast("warp", v, f, [[0.2, 0.3, 1]], DOWN, [np.inf])["t"][0]
    assert t == 1  # exact here: the hit point is exactly representable
    res = cast("warp", v, f, [[0.2, 0.3, 1]] * 5, DOWN * 5, [t, next_down(t), np.nan, -1, np.inf])
    assert res["prim"].tolist() == [0, -1, -1, -1, 0]
    # tmax = 0 with the origin on the triangle: [0, 0] holds t = 0.
    assert cast("warp", v, f, [[0.2, 0.3, 0]], DOWN, [0])["prim"].tolist() == [0]


def test_nonfinite_rays_as_warp_answers_them():
    """Warp's own answers, passed through: the direction (0, 0, -inf) is a hit at t = 0."""
    res = cast("warp", *one_triangle(), *NONFINITE)
    assert res["prim"].tolist() == [-1, -1, -1, -1, 0] and res["t"][4] == 0
    denormal = cast("warp", *one_triangle(), [[0.2, 0.3, 1]], [[0, 0, -1e-40]], [np.inf])
    assert denormal["prim"].tolist() == [-1]


def test_occluded_agrees_with_intersect():
    v, f = stacked_pair()
    o = [[0.2, 0.3, 1]] * 5 + [[3, 3, 1]]
    tmax = [0.5, 1.0, 2.5, np.nan, -1.0, 10]
    occ = occlude("warp", v, f, o, DOWN * 6, tmax)
    hit = cast("warp", v, f, o, DOWN * 6, tmax)["prim"] >= 0
    assert occ.dtype == np.bool_
    assert occ.tolist() == [False, True, True, False, False, False] == hit.tolist()


def test_empty_batch():
    empty = cast("warp", *one_triangle(), np.zeros((0, 3)), np.zeros((0, 3)), [])
    assert empty["t"].shape == (0,) and empty["prim"].shape == (0,)


@pytest.mark.xfail(
    strict=True,
    raises=ChildKilled,
    reason="Warp 1.20.1 builds a wp.Mesh of zero triangles, and mesh_query_ray on it kills the "
    "process with SIGSEGV (return code -11)",
)
def test_empty_scene_misses():
    assert_child_survived(empty_scene_in_a_child("warp", "factory"))


def test_verify_smoke(tmp_path):
    res = smoke("warp", tmp_path, ("tri.interior_hit", "tri.tmax", "api.occluded_consistent"))
    assert res.exit_code == 0, res.report()
