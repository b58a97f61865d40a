"""The ``open3d`` target: each claim of harness/targets/open3d.py on explicit rays."""

from __future__ import annotations

import ecosystem_helpers as eco
import numpy as np

from harness.targets import Contract

eco.require("open3d")
cast = eco.caster("open3d")


class TestSharedClaims(eco.SharedClaims):
    """Open3D's answers: float32 t and barycentrics, a closed interval at 0."""

    specs = ("open3d",)
    contract = Contract(t_min="closed", tmax="clipped", nonfinite="miss", precision="float32")
    capabilities = {"barycentrics", "occluded"}
    distribution = "open3d"
    t_dtype = b_dtype = np.float32
    closed_at_zero = True


def test_tmax_clipped_exactly_on_the_returned_t():
    _, res = eco.tmax_sweep(cast)
    assert res["prim"].tolist() == [0, -1, -1, -1, 0]
    assert np.isinf(res["t"][1:4]).all()


def test_nonfinite_rays_miss_and_leave_the_others_alone():
    o, d, tmax = eco.NONFINITE
    res = cast(eco.one_triangle(), [*o, [0.2, 0.3, 1]], [*d, [0, 0, -1]], [*tmax, 10])
    assert res["prim"].tolist() == [-1, -1, -1, -1, -1, 0]


def test_occluded_groups_tmax_and_agrees_with_intersect():
    scene = eco.target("open3d").build(*eco.stacked_pair())
    occ, hit = eco.occluded_and_hit(scene, *eco.OCCLUSION)
    assert occ == [False, True, True, False, False, False] == hit


def test_empty_scene_and_empty_batch():
    eco.assert_empty_scene_and_batch(cast)


def test_verify_smoke(tmp_path):
    res = eco.smoke("open3d", tmp_path, ("tri.interior_hit", "ray.nonfinite", "tri.tmax"))
    assert res.exit_code == 0, res.report()


@eco.kills_the_process(
    "Open3D 0.20.0 kills the process with SIGSEGV in the RaycastingScene constructor "
    "once about 1011 scenes are alive in it (measured: the 1012th call; file descriptors, "
    "threads and memory maps stay flat); a campaign batch of 2000 cases builds 2000 scenes"
)
def test_many_scenes_alive_in_one_process():
    eco.assert_child_survived(eco.many_scenes_in_a_child("open3d", "factory"))


def test_batched_answers_are_the_per_scene_answers():
    eco.assert_batched_is_per_scene("open3d")


def test_a_batch_of_thousands_of_scenes_keeps_few_alive():
    # The per-scene loop dies past ~1011 live scenes (above); build_batch keeps 256 alive.
    eco.assert_child_survived(eco.batch_of_many_scenes_in_a_child("open3d"))
