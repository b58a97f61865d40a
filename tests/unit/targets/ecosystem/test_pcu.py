"""The ``pcu`` target: each claim of harness/targets/pcu.py on explicit rays."""

from __future__ import annotations

import ecosystem_helpers as eco
import numpy as np

from harness.targets import Contract

pcu = eco.require("point_cloud_utils")
cast = eco.caster("pcu")


class TestSharedClaims(eco.SharedClaims):
    """point-cloud-utils' answers: float32 t and barycentrics, a closed interval at 0."""

    specs = ("pcu",)
    contract = Contract(t_min="closed", tmax="native", nonfinite="miss", precision="float32")
    capabilities = {"barycentrics"}
    distribution = "point-cloud-utils"
    t_dtype = b_dtype = np.float32
    closed_at_zero = True


def test_per_ray_tmax_through_one_call_per_value():
    pair = eco.stacked_pair()
    o = [[0.2, 0.3, 1]] * 6 + [[3, 3, 1]]
    tmax = [0.5, 1.5, 2.5, 1.5, np.nan, -1, np.inf]
    res = cast(pair, o, eco.DOWN * 7, tmax)
    assert res["prim"].tolist() == [-1, 1, 1, 1, -1, -1, -1]
    t = res["t"][1]
    # Embree's decision on its own rounded t: tmax = that t hits, the float below misses.
    res = cast(pair, o[:2], eco.DOWN * 2, [t, eco.next_down(t)])
    assert res["prim"].tolist() == [1, -1]


def test_nonfinite_rays_miss():
    res = cast(eco.one_triangle(), *eco.NONFINITE)
    assert res["prim"].tolist() == [-1] * 5


def test_one_ray_alone_is_answered_right():
    """A (1, 3) ray followed in memory by other values: RayMeshIntersector reads it right."""
    v, f = eco.one_triangle()
    buffer = np.array([[0.2, 0.3, 1], [99, 99, 99], [99, 99, 99]], np.float32)
    isect = pcu.RayMeshIntersector(v, f)
    fid, bc, t = isect.intersect_rays(buffer[:1], np.array(eco.DOWN, np.float32))
    assert int(fid) == 0 and abs(float(t) - 1) < 1e-6
    assert cast((v, f), *eco.ABOVE)["prim"].tolist() == [0]


@eco.defect(
    AssertionError,
    "point-cloud-utils 0.34.0: ray_mesh_intersection given one ray as (1, 3) arrays "
    "treats it as a single (3,) origin and reads it out of bounds (point-cloud-utils#101)",
)
def test_raw_ray_mesh_intersection_with_one_ray():
    v, f = eco.one_triangle()
    buffer = np.array([[0.2, 0.3, 1], [99, 99, 99], [99, 99, 99]], np.float32)
    fid, bc, t = pcu.ray_mesh_intersection(v, f, buffer[:1], np.array(eco.DOWN, np.float32))
    assert int(fid) == 0 and abs(float(t) - 1) < 1e-6, (fid, bc, t)


def test_empty_scene_and_empty_batch():
    eco.assert_empty_scene_and_batch(cast)


def test_verify_smoke(tmp_path):
    res = eco.smoke("pcu", tmp_path, ("tri.interior_hit", "ray.nonfinite", "tri.nearest"))
    assert res.exit_code == 0, res.report()
