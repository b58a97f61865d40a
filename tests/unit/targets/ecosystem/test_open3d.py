"""The ``open3d`` target: each claim of harness/targets/open3d.py on explicit rays."""

from __future__ import annotations

import numpy as np
import pytest
from ecosystem_helpers import (
    NONFINITE,
    ChildKilled,
    assert_child_survived,
    assert_contract,
    cast,
    next_down,
    occlude,
    one_triangle,
    permuted_triangle,
    require,
    run_isolated,
    smoke,
    stacked_pair,
    target,
)

require("open3d")

DOWN = [[0, 0, -1]]


def test_declared_contract_precision_and_version():
    info = target("open3d")
    assert info.precision == "float32"
    assert info.capabilities == {"barycentrics", "occluded"}
    assert info.version["open3d"].count(".") == 2
    from harness.targets.open3d import factory

    assert_contract(factory, "closed", "clipped", "miss", "float32")


def test_hit_dtypes_barycentrics_and_t_in_units_of_d():
    res = cast("open3d", *one_triangle(), [[0.2, 0.3, 1]], [[0, 0, -2]], [10])
    assert res["t"].dtype == np.float32 and res["b1"].dtype == np.float32
    assert res["prim"].dtype.kind == "i"
    assert res["prim"].tolist() == [0]
    np.testing.assert_allclose(res["t"], [0.5], rtol=3e-7)  # |d| = 2: t is 0.5, not 1
    np.testing.assert_allclose([res["b1"][0], res["b2"][0]], [0.2, 0.3], atol=1e-6)


def test_prim_index_and_barycentrics_follow_the_face_vertex_order():
    res = cast("open3d", *permuted_triangle(), [[0.2, 0.3, 1], [3, 3, 1]], DOWN * 2, [10, 10])
    assert res["prim"].tolist() == [2, -1]
    # Face 2 is (1, 2, 0): b1 weights vertex 2 = (0, 1, 0), b2 weights vertex 0 = (0, 0, 0).
    np.testing.assert_allclose([res["b1"][0], res["b2"][0]], [0.3, 0.5], atol=1e-6)
    assert np.isinf(res["t"][1]) and res["b1"][1] == 0


def test_closed_at_zero_origin_on_the_triangle():
    res = cast(
        "open3d", *one_triangle(), [[0.2, 0.3, 0], [0.2, 0.3, 0]], [[0, 0, -1], [0, 0, 1]], [10, 10]
    )
    assert res["prim"].tolist() == [0, 0]
    assert res["t"].tolist() == [0, 0]


def test_nearest_of_two_not_lowest_index():
    res = cast("open3d", *stacked_pair(), [[0.2, 0.3, 1], [0.2, 0.3, -0.5]], DOWN * 2, [10, 10])
    assert res["prim"].tolist() == [1, 0]


def test_tmax_clipped_exactly_on_the_returned_t():
    v, f = one_triangle()
    t = cast("open3d", v, f, [[0.2, 0.3, 1]], DOWN, [np.inf])["t"][0]
    tmaxes = [t, next_down(t), np.nan, -1.0, np.inf]
    res = cast("open3d", v, f, [[0.2, 0.3, 1]] * 5, DOWN * 5, tmaxes)
    assert res["prim"].tolist() == [0, -1, -1, -1, 0]
    assert np.isinf(res["t"][1:4]).all()


def test_nonfinite_rays_miss_and_leave_the_others_alone():
    o, d, tmax = NONFINITE
    res = cast("open3d", *one_triangle(), [*o, [0.2, 0.3, 1]], [*d, [0, 0, -1]], [*tmax, 10])
    assert res["prim"].tolist() == [-1, -1, -1, -1, -1, 0]


def test_occluded_groups_tmax_and_agrees_with_intersect():
    v, f = stacked_pair()
    o = [[0.2, 0.3, 1]] * 5 + [[3, 3, 1]]
    tmax = [0.5, 1.0, 2.5, np.nan, -1.0, 10]
    occ = occlude("open3d", v, f, o, DOWN * 6, tmax)
    hit = cast("open3d", v, f, o, DOWN * 6, tmax)["prim"] >= 0
    assert occ.dtype == np.bool_
    assert occ.tolist() == [False, True, True, False, False, False]
    assert occ.tolist() == hit.tolist()


def test_empty_scene_and_empty_batch():
    v, _ = one_triangle()
    assert cast("open3d", v, np.zeros((0, 3), np.int32), [[0.2, 0.3, 1]], DOWN, [10])[
        "prim"
    ].tolist() == [-1]
    empty = cast("open3d", *one_triangle(), np.zeros((0, 3)), np.zeros((0, 3)), [])
    assert empty["t"].shape == (0,) and empty["prim"].shape == (0,)


def test_verify_smoke(tmp_path):
    res = smoke("open3d", tmp_path, ("tri.interior_hit", "ray.nonfinite", "tri.tmax"))
    assert res.exit_code == 0, res.report()


@pytest.mark.xfail(
    strict=True,
    raises=ChildKilled,
    reason="Open3D 0.20.0 kills the process with SIGSEGV in the RaycastingScene constructor "
    "once about 1011 scenes are alive in it (measured: the 1012th call; file descriptors, "
    "threads and memory maps stay flat); a campaign batch of 2000 cases builds 2000 scenes",
)
def test_many_scenes_alive_in_one_process():
    code = """
from harness.targets.open3d import factory
import numpy as np
v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], np.float32)
f = np.array([[0, 1, 2]], np.int32)
scenes = [factory(v, f) for _ in range(1100)]
o, d = np.array([[0.2, 0.3, 1]], np.float32), np.array([[0, 0, -1]], np.float32)
assert scenes[-1].intersect(o, d, np.full(1, 10, np.float32))["prim"].tolist() == [0]
"""
    assert_child_survived(run_isolated(code))
