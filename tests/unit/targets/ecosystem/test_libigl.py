"""The ``libigl``, ``libigl:ray_mesh_intersect`` and ``libigl:embree`` targets: each claim of
harness/targets/libigl.py on explicit rays."""

from __future__ import annotations

import ecosystem_helpers as eco
import numpy as np
import pytest

from harness.targets.libigl import embree_factory, factory, ray_mesh_intersect_factory

igl = eco.require("igl")

FACTORIES = {
    "libigl": factory,
    "libigl:ray_mesh_intersect": ray_mesh_intersect_factory,
    "libigl:embree": embree_factory,
}
OWN_TEST = ["libigl", "libigl:ray_mesh_intersect"]  # libigl's Moller-Trumbore, not Embree
name, cast = eco.by_name(FACTORIES)


def test_declared_contract_precision_and_version(name):
    embree = name == "libigl:embree"
    eco.assert_declared(
        FACTORIES[name],
        {"barycentrics"},
        "libigl",
        t_min="closed" if embree else "open",
        tmax="native" if embree else "clipped",
        nonfinite="miss",
        precision="float32" if embree else "float64",
    )


def test_hit_dtypes_t_in_units_of_d_and_barycentrics(name):
    want = np.float32 if name == "libigl:embree" else np.float64
    eco.assert_hit_at_half(cast(name, eco.one_triangle(), *eco.HIT_AT_HALF), want, want)


@pytest.mark.parametrize("name", OWN_TEST)
def test_results_are_float32_numbers_in_float64(name):
    """igl::Hit stores t, u, v as float: the double results are rounded once to float32."""
    res = cast(name, eco.one_triangle(), [[0.2, 0.3, 1.1]], eco.DOWN, [10])
    for key in ("t", "b1", "b2"):
        assert res[key][0] == np.float64(np.float32(res[key][0]))
    assert res["b2"][0] == np.float64(np.float32(0.3))


def test_prim_index_and_barycentrics_follow_the_face_vertex_order(name):
    eco.assert_permuted_answer(cast(name, eco.permuted_triangle(), *eco.PERMUTED))


def test_t_at_zero_is_open_for_libigls_test_and_closed_for_embree(name):
    res = cast(name, eco.one_triangle(), *eco.AT_ZERO)
    if name == "libigl:embree":
        eco.assert_closed_at_zero(res)
    else:
        assert res["prim"].tolist() == [-1, -1]


def test_nearest_of_two_not_lowest_index(name):
    assert cast(name, eco.stacked_pair(), *eco.NEAREST_OF_TWO)["prim"].tolist() == [1, 0]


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


@pytest.mark.xfail(
    strict=True,
    raises=AssertionError,
    reason="libigl 2.6.3's binding of ray_mesh_intersect(first=True) ignores the C++ call's "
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
