"""The ``open3d`` target: each claim of harness/targets/open3d.py on explicit rays."""

from __future__ import annotations

import ecosystem_helpers as eco
import numpy as np
import pytest

eco.require("open3d")


def test_declared_contract_precision_and_version():
    info = eco.target("open3d")
    assert info.precision == "float32"
    assert info.capabilities == {"barycentrics", "occluded"}
    assert info.version["open3d"].count(".") == 2
    from harness.targets.open3d import factory

    eco.assert_contract(factory, "closed", "clipped", "miss", "float32")


def test_hit_dtypes_barycentrics_and_t_in_units_of_d():
    res = eco.cast("open3d", *eco.one_triangle(), *eco.HIT_AT_HALF)
    eco.assert_hit_at_half(res, np.float32, np.float32)


def test_prim_index_and_barycentrics_follow_the_face_vertex_order():
    eco.assert_permuted_answer(eco.cast("open3d", *eco.permuted_triangle(), *eco.PERMUTED))


def test_closed_at_zero_origin_on_the_triangle():
    eco.assert_closed_at_zero(eco.cast("open3d", *eco.one_triangle(), *eco.AT_ZERO))


def test_nearest_of_two_not_lowest_index():
    assert eco.cast("open3d", *eco.stacked_pair(), *eco.NEAREST_OF_TWO)["prim"].tolist() == [1, 0]


def test_tmax_clipped_exactly_on_the_returned_t():
    v, f = eco.one_triangle()
    t = eco.cast("open3d", v, f, [[0.2, 0.3, 1]], eco.DOWN, [np.inf])["t"][0]
    tmaxes = [t, eco.next_down(t), np.nan, -1.0, np.inf]
    res = eco.cast("open3d", v, f, [[0.2, 0.3, 1]] * 5, eco.DOWN * 5, tmaxes)
    assert res["prim"].tolist() == [0, -1, -1, -1, 0]
    assert np.isinf(res["t"][1:4]).all()


def test_nonfinite_rays_miss_and_leave_the_others_alone():
    o, d, tmax = eco.NONFINITE
    res = eco.cast(
        "open3d", *eco.one_triangle(), [*o, [0.2, 0.3, 1]], [*d, [0, 0, -1]], [*tmax, 10]
    )
    assert res["prim"].tolist() == [-1, -1, -1, -1, -1, 0]


def test_occluded_groups_tmax_and_agrees_with_intersect():
    v, f = eco.stacked_pair()
    o = [[0.2, 0.3, 1]] * 5 + [[3, 3, 1]]
    tmax = [0.5, 1.0, 2.5, np.nan, -1.0, 10]
    occ = eco.occlude("open3d", v, f, o, eco.DOWN * 6, tmax)
    hit = eco.cast("open3d", v, f, o, eco.DOWN * 6, tmax)["prim"] >= 0
    assert occ.dtype == np.bool_
    assert occ.tolist() == [False, True, True, False, False, False]
    assert occ.tolist() == hit.tolist()


def test_empty_scene_and_empty_batch():
    v, _ = eco.one_triangle()
    assert eco.cast("open3d", v, np.zeros((0, 3), np.int32), [[0.2, 0.3, 1]], eco.DOWN, [10])[
        "prim"
    ].tolist() == [-1]
    eco.assert_empty_batch(eco.cast("open3d", *eco.one_triangle(), *eco.EMPTY_BATCH))


def test_verify_smoke(tmp_path):
    res = eco.smoke("open3d", tmp_path, ("tri.interior_hit", "ray.nonfinite", "tri.tmax"))
    assert res.exit_code == 0, res.report()


@pytest.mark.xfail(
    strict=True,
    raises=eco.ChildKilled,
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
    eco.assert_child_survived(eco.run_isolated(code))
