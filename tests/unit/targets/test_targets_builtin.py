"""Every built-in target (and the C example) on scenes whose answers are known exactly."""

from __future__ import annotations

import numpy as np
import pytest
from targets_helpers import EXAMPLE_C, one_triangle, rays

from harness.targets import BUILTIN_TARGETS, ECOSYSTEM_TARGETS, load_target

# The third-party adapters have their own tests (tests/unit/targets/ecosystem/), which check
# each library's declared conventions rather than the default contract these tests assume.
CORE = [name for name in BUILTIN_TARGETS if name not in ECOSYSTEM_TARGETS]
SPECS = [*CORE, "c-example"]
FLOAT64_TARGETS = {"mt64", "exact"}


# Embree computes t with its SIMD reciprocal plus a Newton step, whose last bit depends on the
# CPU's kernels: exact on an Intel Xeon (2026-12-13), one float below on an AVX2-only AMD EPYC
# (2026-12-17: 0.99999994 for t = 1). The other targets divide once and are exact here.
EMBREE_T_ULPS = 2


def _assert_t(target, got, want) -> None:
    got = np.asarray(got)
    want = np.asarray(want, got.dtype)
    if target.spec.startswith("embree"):
        step = np.spacing(np.abs(want))
        assert (np.abs(got - want) <= EMBREE_T_ULPS * step).all(), (got.tolist(), want.tolist())
    else:
        assert got.tolist() == want.tolist()


@pytest.fixture(params=SPECS)
def target(request):
    spec = request.param
    if spec == "c-example":
        spec = "c:" + str(request.getfixturevalue("c_build")(EXAMPLE_C))
    return load_target(spec)


def test_builtin_registry_lists_the_documented_names():
    assert set(CORE) == {
        "robustray",
        "mt32",
        "mt32-exact",
        "mt64",
        "embree",
        "embree-fast",
        "exact",
    }


def test_info_and_dtypes(target):
    expected = "float64" if target.spec in FLOAT64_TARGETS else "float32"
    assert target.precision == expected
    assert target.capabilities >= {"barycentrics"}
    scene = target.build(*one_triangle())
    res = scene.intersect(*rays([[0.25, 0.25, 1], [2, 2, 1]], [[0, 0, -1]] * 2, [10, 10]))
    assert res["t"].dtype == np.dtype(expected)
    assert res["b1"].dtype == np.dtype(expected)
    assert res["prim"].dtype.kind == "i"


def test_hit_in_the_middle_and_miss_beside(target):
    scene = target.build(*one_triangle())
    o = [[0.25, 0.25, 1], [0.6, 0.6, 1], [-0.1, 0.5, 1], [0.25, 0.25, 1]]
    d = [[0, 0, -1], [0, 0, -1], [0, 0, -1], [0, 0, 1]]  # the last points away
    res = scene.intersect(*rays(o, d, [10] * 4))
    assert res["prim"].tolist() == [0, -1, -1, -1]
    _assert_t(target, res["t"][:1], [1])
    assert np.isinf(res["t"][1:]).all()
    np.testing.assert_allclose([res["b1"][0], res["b2"][0]], [0.25, 0.25], rtol=1e-6)


def test_nearest_of_two_not_lowest_index(target):
    v = np.array([[0, 0, -1], [1, 0, -1], [0, 1, -1], [0, 0, 0], [1, 0, 0], [0, 1, 0]], np.float32)
    f = np.array([[0, 1, 2], [3, 4, 5]], np.int32)  # face 0 is the farther one
    scene = target.build(v, f)
    res = scene.intersect(*rays([[0.2, 0.3, 1], [0.2, 0.3, -0.5]], [[0, 0, -1]] * 2, [10, 10]))
    assert res["prim"].tolist() == [1, 0]
    _assert_t(target, res["t"], [1, 0.5])


def test_tmax_is_inclusive_and_respected(target):
    scene = target.build(*one_triangle())
    res = scene.intersect(*rays([[0.25, 0.25, 1]] * 3, [[0, 0, -1]] * 3, [1, 0.5, np.inf]))
    assert res["prim"].tolist() == [0, -1, 0]


def test_nan_rays_miss(target):
    scene = target.build(*one_triangle())
    o = [[np.nan, 0.25, 1], [0.25, 0.25, 1]]
    d = [[0, 0, -1], [0, np.nan, -1]]
    res = scene.intersect(*rays(o, d, [10, 10]))
    assert res["prim"].tolist() == [-1, -1]


def test_nan_tmax_misses(target, request):
    if target.spec == "robustray":
        request.applymarker(
            pytest.mark.xfail(
                strict=True,
                reason="pbrt's range test 'tScaled > tMax * det' is false for a NaN tMax, so "
                "NaN is no bound and the ray hits (docs/findings.md, targets section)",
            )
        )
    scene = target.build(*one_triangle())
    res = scene.intersect(*rays([[0.25, 0.25, 1]], [[0, 0, -1]], [np.nan]))
    assert res["prim"].tolist() == [-1]


def test_occluded_agrees_with_intersect(target):
    rng = np.random.default_rng(7)
    v = rng.normal(size=(9, 3)).astype(np.float32)
    f = np.arange(9, dtype=np.int32).reshape(3, 3)
    n = 300
    o = rng.normal(size=(n, 3)) * 2
    # Aim at points of the triangles' planes, half of the rays short of them.
    aim = v[rng.integers(0, 9, n)] + rng.normal(size=(n, 3)) * 0.3
    d = aim - o
    tmax = np.where(rng.random(n) < 0.5, 0.5, 2.0)
    scene = target.build(v, f)
    if "occluded" not in target.capabilities:
        assert target.kind == "c"  # only the C ABI lacks occluded() among these
        pytest.skip("the C target ABI (docs/design.md section 6) has no occluded query")
    r = rays(o, d, tmax)
    occ = scene.occluded(*r)
    hit = scene.intersect(*r)["prim"] >= 0
    assert occ.dtype == np.bool_
    assert 0 < hit.sum() < n
    np.testing.assert_array_equal(occ, hit)


def test_agrees_with_exact_on_easy_rays(target):
    """Rays through well-inside points, far from grazing: every target must agree."""
    rng = np.random.default_rng(11)
    v = np.array(
        [[0, 0, 0], [2, 0, 0.5], [0, 2, 0.25], [2, 2, 1], [1, 3, 2], [3, 1, -1]], np.float32
    )
    f = np.array([[0, 1, 2], [1, 3, 2], [2, 3, 4], [1, 5, 3]], np.int32)
    n = 400
    face = rng.integers(0, 4, n)
    w = rng.uniform(0.1, 0.8, size=(n, 2))
    w[w.sum(1) > 0.9] *= 0.45
    p = v[f[face]].astype(np.float64)
    point = p[:, 0] + w[:, :1] * (p[:, 1] - p[:, 0]) + w[:, 1:] * (p[:, 2] - p[:, 0])
    d = np.column_stack([rng.normal(size=(n, 2)) * 0.3, -np.ones(n)])
    o = point - 3 * d
    r = rays(o, d, np.full(n, 100))
    exact = load_target("exact").build(v, f).intersect(*r)
    got = target.build(v, f).intersect(*r)
    np.testing.assert_array_equal(got["prim"], exact["prim"])
    np.testing.assert_allclose(got["t"], exact["t"], rtol=1e-5)
    np.testing.assert_allclose(got["b1"], exact["b1"], atol=1e-5)


def test_empty_scene_and_empty_batch(target):
    v, _ = one_triangle()
    scene = target.build(v, np.zeros((0, 3), np.int32))
    res = scene.intersect(*rays([[0.25, 0.25, 1]], [[0, 0, -1]], [10]))
    assert res["prim"].tolist() == [-1]
    empty = target.build(*one_triangle()).intersect(*rays(np.zeros((0, 3)), np.zeros((0, 3)), []))
    assert empty["t"].shape == (0,) and empty["prim"].shape == (0,)


def test_mt32_epsilons_reject_what_mt32_exact_accepts():
    """The planted difference between the two float32 variants: t <= 1e-6 and tiny det."""
    v, f = one_triangle()
    r = rays([[0.25, 0.25, 5e-7]], [[0, 0, -1]], [10])
    assert load_target("mt32").build(v, f).intersect(*r)["prim"].tolist() == [-1]
    assert load_target("mt32-exact").build(v, f).intersect(*r)["prim"].tolist() == [0]
    tiny = (v * np.float32(1e-4)).astype(np.float32)  # det ~ 1e-8 * |d|: below mt32's epsilon
    r = rays([[2.5e-5, 2.5e-5, 1]], [[0, 0, -1]], [10])
    assert load_target("mt32").build(tiny, f).intersect(*r)["prim"].tolist() == [-1]
    assert load_target("mt32-exact").build(tiny, f).intersect(*r)["prim"].tolist() == [0]


def test_embree_versions_and_flags_are_recorded():
    info = load_target("embree")
    assert info.version["embree"].count(".") == 2
    assert info.version["robust_flag"] == "True"
    assert info.version["embreex_robust_default"] in {"True", "False"} or info.version[
        "embreex_robust_default"
    ].startswith("undetermined")
    assert load_target("embree-fast").version["robust_flag"] == "False"


def test_embree_does_not_write_into_callers_tmax():
    scene = load_target("embree").build(*one_triangle())
    o, d, tmax = rays([[0.25, 0.25, 1]], [[0, 0, -1]], [10])
    scene.intersect(o, d, tmax)
    assert tmax.tolist() == [10]


def test_embree_negative_tmax_is_not_occluded():
    """embreex's OCCLUDED query calls tmax < 0 occluded; the adapter must not."""
    for spec in ("embree", "embree-fast"):
        scene = load_target(spec).build(*one_triangle())
        r = rays([[5, 5, 1], [0.25, 0.25, 1]], [[0, 0, -1]] * 2, [-1, -1])
        assert scene.occluded(*r).tolist() == [False, False]


def test_embree_reports_a_hit_at_t_zero():
    """Embree's tnear = 0 test is inclusive: an origin on the surface hits it at t = 0.

    Recorded in docs/findings.md; the semantics of docs/design.md section 5 need t > 0, so
    tri.behind_origin is expected to flag it. This pins the behaviour the adapter documents.
    """
    scene = load_target("embree").build(*one_triangle())
    res = scene.intersect(*rays([[0.25, 0.25, 0]], [[0, 0, -1]], [10]))
    assert res["prim"].tolist() == [0] and res["t"][0] == 0


def test_python_example_loads_and_agrees_with_mt32_exact():
    from targets_helpers import REPO

    info = load_target(f"{REPO / 'examples' / 'python_intersector.py'}:factory")
    assert info.name == "python-example" and info.precision == "float32"
    assert info.capabilities == {"occluded", "barycentrics"}
    rng = np.random.default_rng(1)
    v = rng.normal(size=(12, 3)).astype(np.float32)
    f = np.arange(12, dtype=np.int32).reshape(4, 3)
    o = rng.normal(size=(300, 3)) * 2
    r = rays(o, v[rng.integers(0, 12, 300)] * 0.9 - o, np.full(300, 5))
    got = info.build(v, f).intersect(*r)
    ref = load_target("mt32-exact").build(v, f).intersect(*r)
    np.testing.assert_array_equal(got["prim"], ref["prim"])
    np.testing.assert_allclose(got["t"], ref["t"], rtol=1e-5)
    assert got["t"].dtype == np.float32


# A ray that crosses a planar fan 2e-7 from its surrounded centre vertex, inside face 4 (the
# exact target: t = 80752721/40376360, b1 ~ 6.2e-8, b2 ~ 1.9e-7). Exact float32 values.
_FAN_V = [
    ["0x1.333334p-2", "0x1.666666p-1", "0x1.99999ap-4"],
    ["0x1.162308p+0", "0x1.514feep+0", "0x1.99999ap-4"],
    ["0x1.0f267ap-2", "0x1.b30a94p+0", "0x1.99999ap-4"],
    ["-0x1.11249ep-5", "0x1.a48eeap+0", "0x1.99999ap-4"],
    ["-0x1.4a93f6p-1", "0x1.0670aep+0", "0x1.99999ap-4"],
    ["-0x1.027254p-2", "-0x1.1195b2p-3", "0x1.99999ap-4"],
    ["0x1.59486ap-2", "-0x1.327ddap-2", "0x1.99999ap-4"],
    ["0x1.85d272p-1", "-0x1.7f667ep-3", "0x1.99999ap-4"],
]
_FAN_O = ["-0x1.275db2p+1", "0x1.7ecef2p+2", "0x1.e7abb8p+0"]
_FAN_D = ["0x1.4dc418p+0", "-0x1.520226p+1", "-0x1.ce121ep-1"]


def _hex32(rows):
    return np.array([[float.fromhex(x) for x in r] for r in rows], np.float32)


@pytest.mark.parametrize(
    "spec",
    [
        pytest.param(
            "embree",
            marks=pytest.mark.xfail(
                strict=True,
                reason="Embree 4.4.0 robust mode misses a ray 2e-7 from a surrounded vertex "
                "of a planar fan that fast mode hits (docs/findings.md, targets section); "
                "Embree's answers are ISA-dependent (RenderKit/embree issue #423), measured on "
                "x86-64",
            ),
        ),
        "embree-fast",
        "exact",
        "robustray",
    ],
)
def test_ray_near_a_surrounded_vertex_hits(spec):
    v = _hex32(_FAN_V)
    f = np.array([[0, 1 + i, 1 + (i + 1) % 7] for i in range(7)], np.int32)
    r = (_hex32([_FAN_O]), _hex32([_FAN_D]), np.array([np.inf], np.float32))
    assert load_target("exact").build(v, f).intersect(*r)["prim"].tolist() == [4]
    assert load_target(spec).build(v, f).intersect(*r)["prim"].tolist() != [-1]


@pytest.mark.xfail(
    strict=True,
    reason="embreex's OCCLUDED query reports every ray with tfar < 0 as occluded, geometry "
    "or not (docs/findings.md, targets section); the adapter masks it",
)
def test_raw_embreex_occluded_query_with_negative_tmax():
    from embreex import mesh_construction, rtcore_scene

    scene = rtcore_scene.EmbreeScene(robust=True)
    mesh_construction.TriangleMesh(scene, *one_triangle())
    o, d, _ = rays([[5, 5, 1]], [[0, 0, -1]], [0])
    ids = scene.run(o, d, dists=np.array([-1], np.float32), query="OCCLUDED")
    assert ids.tolist() == [-1]  # the ray passes beside the triangle: nothing occludes it
