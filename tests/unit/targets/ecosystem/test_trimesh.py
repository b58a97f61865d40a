"""The ``trimesh`` (numpy engine) and ``trimesh:embree`` targets: each claim of
harness/targets/trimesh.py on explicit rays."""

from __future__ import annotations

import ecosystem_helpers as eco
import numpy as np
import pytest

from harness.targets import Contract
from harness.targets.trimesh import CHUNK, embree_factory, factory
from robustray.errors import InvalidArgument

eco.require("trimesh")
eco.require("rtree")
eco.require("embreex")

FACTORIES = {"trimesh": factory, "trimesh:embree": embree_factory}
name, cast = eco.by_name(FACTORIES)


class TestSharedClaimsNumpy(eco.SharedClaims):
    """The numpy engine: t from trimesh's hit location in float64 (exact here), no
    barycentrics, the face index as prim, a closed interval at 0; a NaN ray may raise."""

    specs = ("trimesh",)
    contract = Contract(t_min="closed", tmax="clipped", nonfinite="may_raise", precision="float64")
    distribution = "trimesh"
    t_dtype, b_dtype = np.float64, None
    exact_t = True
    closed_at_zero = True


class TestSharedClaimsEmbree(TestSharedClaimsNumpy):
    """The embreex engine: the same answers, in float32, and a NaN ray misses."""

    specs = ("trimesh:embree",)
    contract = Contract(t_min="closed", tmax="clipped", nonfinite="miss", precision="float32")


def test_tmax_clipped_on_the_computed_t(name):
    _, res = eco.tmax_sweep(cast, name, at=1)
    assert res["prim"].tolist() == [0, -1, -1, -1, 0]


def test_short_direction_misses_in_the_numpy_engine_only(name):
    """|d . n| = 1e-6 <= 1e-5: the numpy engine's plane test calls the ray parallel; the
    embree engine normalises d first and hits at t = 1e6."""
    res = cast(name, eco.one_triangle(), [[0.2, 0.3, 1]], [[0, 0, -1e-6]], [np.inf])
    if name == "trimesh":
        assert res["prim"].tolist() == [-1]
    else:
        assert res["prim"].tolist() == [0]
        np.testing.assert_allclose(res["t"], [1e6], rtol=1e-6)


def test_grazing_hit_dropped_by_the_location_step(name):
    """d . n = 5e-6 with |d| = 1: both engines drop the hit (planes_lines' 1e-5 threshold)."""
    v = np.array([[-1, -1, 0], [3, -1, 0], [-1, 3, 0]], np.float32)
    f = np.array([[0, 1, 2]], np.int32)
    d = np.array([[1, 0, -5e-6]])
    res = cast(name, (v, f), [[0, 0.3, 5e-6]], d, [10])
    assert res["prim"].tolist() == [-1]
    if name == "trimesh:embree":  # Embree itself found the face
        first = embree_factory(v, f)._ray.intersects_first(np.array([[0, 0.3, 5e-6]]), d)
        assert first.tolist() == [0]


def test_nonfinite_rays(name):
    o = [[0.2, 0.3, 1], [np.inf, 0.3, 1], [0.2, 0.3, 1], [0.2, 0.3, 1]]
    d = [[0, 0, -1], [0, 0, -1], [0, 0, 0], [0, 0, -np.inf]]
    res = cast(name, eco.one_triangle(), o, d, [10] * 4)
    assert res["prim"].tolist() == [0, -1, -1, -1]
    nan_rays = ([[np.nan, 0.3, 1], [0.2, 0.3, 1]], [[0, 0, -1], [0, 0, -1]], [10, 10])
    if name == "trimesh":
        from rtree.exceptions import RTreeError

        # One NaN ray makes the numpy engine raise for the whole call (contract may_raise).
        with pytest.raises(RTreeError, match="minimums more than maximums"):
            cast(name, eco.one_triangle(), *nan_rays)
    else:
        assert cast(name, eco.one_triangle(), *nan_rays)["prim"].tolist() == [-1, 0]


def test_numpy_engine_answers_do_not_depend_on_the_chunks():
    rng = np.random.default_rng(3)
    v, f = eco.stacked_pair()
    n = CHUNK + 37
    o = np.column_stack([rng.uniform(-0.2, 1, (n, 2)), np.ones(n)])
    whole = factory(v, f)
    whole._chunk = None  # one call for every ray
    r = eco.rays(o, eco.DOWN * n, [10] * n)
    one_call = whole.intersect(*r)
    chunked = factory(v, f).intersect(*r)
    assert 0 < (chunked["prim"] >= 0).sum() < n
    np.testing.assert_array_equal(chunked["prim"], one_call["prim"])
    np.testing.assert_array_equal(chunked["t"], one_call["t"])


def test_embree_engine_scale_to_box_parameter():
    info = eco.target("trimesh:embree")
    assert info.version.get("scale_to_box") == "True"
    res = cast(
        "trimesh:embree", eco.one_triangle(), [[0.2, 0.3, 1]], eco.DOWN, [10], scale_to_box=False
    )
    assert res["prim"].tolist() == [0]


def test_a_malformed_scale_to_box_names_the_parameter():
    with pytest.raises(InvalidArgument, match=r"parameter scale_to_box='no' must be true"):
        embree_factory(*eco.one_triangle(), scale_to_box="no")


@eco.defect(
    ValueError,
    "trimesh 5.2.5's numpy engine raises ValueError 'Bounds must be (n, dimension * 2)!' "
    "(from rtree) for a mesh without faces instead of missing",
)
def test_numpy_engine_empty_scene_misses():
    assert cast("trimesh", eco.empty_scene(), *eco.ABOVE)["prim"].tolist() == [-1]


def test_embree_engine_empty_scene_and_empty_batches(name):
    if name == "trimesh:embree":
        eco.assert_empty_scene_and_batch(cast, name)
    else:
        eco.assert_empty_batch(cast(name, eco.one_triangle(), *eco.EMPTY_BATCH))


def test_verify_smoke(tmp_path):
    eco.smoke("trimesh", tmp_path, ("tri.interior_hit", "tri.tmax"))


@eco.kills_the_process(
    "trimesh 5.2.5's embree engine (trimesh.ray.ray_pyembree) builds each scene with "
    "embreex 4.4.0.post1's EmbreeScene() and no device, so each makes its own Embree device, "
    "and the process dies of SIGSEGV once about 1013 are alive (measured: the 1014th scene's "
    "first intersect; embreex scenes sharing one device: 1100 run); a campaign batch of 2000 "
    "cases builds 2000 scenes"
)
def test_embree_engine_many_scenes_alive_in_one_process():
    # trimesh builds its Embree scene on the first query: each scene is asked a ray.
    eco.assert_child_survived(eco.many_scenes_in_a_child("trimesh", "embree_factory"))


@pytest.mark.parametrize("spec", ["trimesh:embree", "trimesh:embree?scale_to_box=false"])
def test_embree_batched_answers_are_the_per_scene_answers(spec):
    eco.assert_batched_is_per_scene(spec)


def test_embree_batch_of_thousands_of_scenes_keeps_few_alive():
    # The per-scene loop dies past ~1013 live scenes (above); build_batch keeps 256 alive.
    eco.assert_child_survived(eco.batch_of_many_scenes_in_a_child("trimesh:embree"))
