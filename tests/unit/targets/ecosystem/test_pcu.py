"""The ``pcu`` target: each claim of harness/targets/pcu.py on explicit rays."""

from __future__ import annotations

import numpy as np
import pytest
from ecosystem_helpers import (
    NONFINITE,
    assert_contract,
    cast,
    next_down,
    one_triangle,
    permuted_triangle,
    require,
    smoke,
    stacked_pair,
    target,
)

pcu = require("point_cloud_utils")

DOWN = [[0, 0, -1]]


def test_declared_contract_precision_and_version():
    info = target("pcu")
    assert info.precision == "float32" and info.capabilities == {"barycentrics"}
    assert info.version["point-cloud-utils"].count(".") == 2
    from harness.targets.pcu import factory

    assert_contract(factory, "closed", "native", "miss", "float32")


def test_hit_dtypes_t_in_units_of_d_and_barycentrics():
    res = cast("pcu", *one_triangle(), [[0.2, 0.3, 1]], [[0, 0, -2]], [10])
    assert res["t"].dtype == np.float32 and res["b1"].dtype == np.float32
    assert res["prim"].dtype.kind == "i" and res["prim"].tolist() == [0]
    np.testing.assert_allclose(res["t"], [0.5], rtol=3e-7)
    np.testing.assert_allclose([res["b1"][0], res["b2"][0]], [0.2, 0.3], atol=1e-6)


def test_prim_index_and_barycentrics_follow_the_face_vertex_order():
    res = cast("pcu", *permuted_triangle(), [[0.2, 0.3, 1], [3, 3, 1]], DOWN * 2, [10, 10])
    assert res["prim"].tolist() == [2, -1]
    np.testing.assert_allclose([res["b1"][0], res["b2"][0]], [0.3, 0.5], atol=1e-6)
    assert np.isinf(res["t"][1]) and res["b1"][1] == 0


def test_closed_at_zero_origin_on_the_triangle():
    o = [[0.2, 0.3, 0], [0.2, 0.3, 0]]
    res = cast("pcu", *one_triangle(), o, [[0, 0, -1], [0, 0, 1]], [10, 10])
    assert res["prim"].tolist() == [0, 0] and res["t"].tolist() == [0, 0]


def test_nearest_of_two_not_lowest_index():
    res = cast("pcu", *stacked_pair(), [[0.2, 0.3, 1], [0.2, 0.3, -0.5]], DOWN * 2, [10, 10])
    assert res["prim"].tolist() == [1, 0]


def test_per_ray_tmax_through_one_call_per_value():
    v, f = stacked_pair()
    o = [[0.2, 0.3, 1]] * 6 + [[3, 3, 1]]
    tmax = [0.5, 1.5, 2.5, 1.5, np.nan, -1, np.inf]
    res = cast("pcu", v, f, o, DOWN * 7, tmax)
    assert res["prim"].tolist() == [-1, 1, 1, 1, -1, -1, -1]
    t = res["t"][1]
    # Embree's decision on its own rounded t: tmax = that t hits, the float below misses.
    res = cast("pcu", v, f, o[:2], DOWN * 2, [t, next_down(t)])
    assert res["prim"].tolist() == [1, -1]


def test_nonfinite_rays_miss():
    res = cast("pcu", *one_triangle(), *NONFINITE)
    assert res["prim"].tolist() == [-1] * 5


def test_one_ray_alone_is_answered_right():
    """A (1, 3) ray followed in memory by other values: RayMeshIntersector reads it right."""
    v, f = one_triangle()
    buffer = np.array([[0.2, 0.3, 1], [99, 99, 99], [99, 99, 99]], np.float32)
    isect = pcu.RayMeshIntersector(v, f)
    fid, bc, t = isect.intersect_rays(buffer[:1], np.array(DOWN, np.float32))
    assert int(fid) == 0 and abs(float(t) - 1) < 1e-6
    res = cast("pcu", v, f, [[0.2, 0.3, 1]], DOWN, [10])
    assert res["prim"].tolist() == [0]


@pytest.mark.xfail(
    strict=True,
    raises=AssertionError,
    reason="point-cloud-utils 0.34.0: ray_mesh_intersection given one ray as (1, 3) arrays "
    "treats it as a single (3,) origin and reads it out of bounds (point-cloud-utils#101)",
)
def test_raw_ray_mesh_intersection_with_one_ray():
    v, f = one_triangle()
    buffer = np.array([[0.2, 0.3, 1], [99, 99, 99], [99, 99, 99]], np.float32)
    fid, bc, t = pcu.ray_mesh_intersection(v, f, buffer[:1], np.array(DOWN, np.float32))
    assert int(fid) == 0 and abs(float(t) - 1) < 1e-6, (fid, bc, t)


def test_empty_scene_and_empty_batch():
    v, _ = one_triangle()
    res = cast("pcu", v, np.zeros((0, 3), np.int32), [[0.2, 0.3, 1]], DOWN, [10])
    assert res["prim"].tolist() == [-1]
    empty = cast("pcu", *one_triangle(), np.zeros((0, 3)), np.zeros((0, 3)), [])
    assert empty["t"].shape == (0,) and empty["prim"].shape == (0,)


def test_verify_smoke(tmp_path):
    res = smoke("pcu", tmp_path, ("tri.interior_hit", "ray.nonfinite", "tri.nearest"))
    assert res.exit_code == 0, res.report()
