"""The ``libigl``, ``libigl:ray_mesh_intersect`` and ``libigl:embree`` targets: each claim of
harness/targets/libigl.py on explicit rays."""

from __future__ import annotations

import ecosystem_helpers as eco
import numpy as np
import pytest

from harness.targets import Contract
from harness.targets.libigl import embree_factory, factory, ray_mesh_intersect_factory

igl = eco.require("igl")

FACTORIES = {
    "libigl": factory,
    "libigl:ray_mesh_intersect": ray_mesh_intersect_factory,
    "libigl:embree": embree_factory,
}
OWN_TEST = ["libigl", "libigl:ray_mesh_intersect"]  # libigl's Moller-Trumbore, not Embree
name, cast = eco.by_name(FACTORIES)


class TestSharedClaimsOwnTest(eco.SharedClaims):
    """libigl's own ray-triangle test (``libigl``, ``libigl:ray_mesh_intersect``): float64 t
    and barycentrics, an open interval at 0."""

    specs = tuple(OWN_TEST)
    contract = Contract(t_min="open", tmax="clipped", nonfinite="miss", precision="float64")
    capabilities = {"barycentrics"}
    distribution = "libigl"
    t_dtype = b_dtype = np.float64
    closed_at_zero = False


class TestSharedClaimsEmbree(TestSharedClaimsOwnTest):
    """``libigl:embree``: Embree's float32 t and barycentrics, a closed interval at 0."""

    specs = ("libigl:embree",)
    contract = Contract(t_min="closed", tmax="native", nonfinite="miss", precision="float32")
    t_dtype = b_dtype = np.float32
    closed_at_zero = True


@pytest.mark.parametrize("name", OWN_TEST)
def test_results_are_float32_numbers_in_float64(name):
    """igl::Hit stores t, u, v as float: the double results are rounded once to float32."""
    res = cast(name, eco.one_triangle(), [[0.2, 0.3, 1.1]], eco.DOWN, [10])
    for key in ("t", "b1", "b2"):
        assert res[key][0] == np.float64(np.float32(res[key][0]))
    assert res["b2"][0] == np.float64(np.float32(0.3))


def test_tmax(name):
    t, res = eco.tmax_sweep(cast, name, at=1)
    # Clipped on libigl's exact t = 1; Embree compares its own rounded t with tfar.
    below = name == "libigl:embree" and t <= eco.next_down(1)
    assert res["prim"].tolist() == [0, 0 if below else -1, -1, -1, 0]


def test_nonfinite_rays_miss(name):
    res = cast(name, eco.one_triangle(), *eco.NONFINITE)
    assert res["prim"].tolist() == [-1] * 5


def test_absolute_determinant_epsilon_hides_small_triangles(name):
    """det = e1 . (d x e2) ~ 1e-8 < 1e-6 here: libigl's own test calls it parallel."""
    v, f = eco.one_triangle()
    res = cast(name, (v * np.float32(1e-4), f), [[2e-5, 3e-5, 1]], eco.DOWN, [10])
    assert res["prim"].tolist() == ([0] if name == "libigl:embree" else [-1])


def test_empty_scene_and_empty_batch(name):
    eco.assert_empty_scene_and_batch(cast, name)


@eco.defect(
    AssertionError,
    "libigl 2.6.3's binding of ray_mesh_intersect(first=True) ignores the C++ call's "
    "result: on a miss it returns [(0, <uninitialised t>, ...)]",
)
def test_raw_ray_mesh_intersect_first_true_on_a_miss():
    v, f = eco.one_triangle()
    hits = igl.ray_mesh_intersect(
        np.array([3.0, 3, 1]),
        np.array([0.0, 0, -1]),
        v.astype(np.float64),
        f.astype(np.int64),
        True,
    )
    assert not hits, hits


def test_verify_smoke(tmp_path):
    eco.smoke("libigl", tmp_path, ("tri.interior_hit", "tri.tmax", "tri.nearest"))
