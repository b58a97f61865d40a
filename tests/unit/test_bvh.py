"""robustray.bvh against brute force (robustray.mesh.nearest_hits) and pbrt's layout rules."""

from __future__ import annotations

import functools
import importlib.util
from pathlib import Path

import numpy as np
import pytest

from harness.oracle.memory import check_in_blocks
from robustray import FLOAT32, FLOAT64
from robustray.bvh import BVH, node_dtype
from robustray.errors import InvalidArgument, PrecisionMismatch, RobustRayError
from robustray.memory import MemoryArena, address_of
from robustray.mesh import nearest_hits

_spec = importlib.util.spec_from_file_location(
    "bench_bvh", Path(__file__).resolve().parents[2] / "bench" / "bvh.py"
)
bench_bvh = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(bench_bvh)
icosphere = bench_bvh.icosphere


def _soup(rng, n_faces: int, dtype) -> tuple[np.ndarray, np.ndarray]:
    centres = rng.random((n_faces, 1, 3)) * 4
    v = (centres + rng.standard_normal((n_faces, 3, 3)) * 0.4).reshape(-1, 3).astype(dtype)
    return v, np.arange(3 * n_faces, dtype=np.int32).reshape(n_faces, 3)


def _rays(rng, n: int, dtype, lo=-1.0, hi=5.0):
    o = (rng.random((n, 3)) * (hi - lo) + lo).astype(dtype)
    d = rng.standard_normal((n, 3)).astype(dtype)
    return o, d, np.full(n, np.inf, dtype)


def _brute(v, f, o, d, tm, prec):
    tri = v[f.astype(np.int64)]
    return nearest_hits(o, d, tm, tri[:, 0], tri[:, 1], tri[:, 2], prec=prec)


def _assert_same(got: dict, want: tuple, dtype) -> None:
    t, prim, b1, b2 = want
    assert got["t"].dtype == dtype and got["b1"].dtype == dtype and got["b2"].dtype == dtype
    assert got["prim"].dtype == np.int64
    np.testing.assert_array_equal(got["prim"], prim)
    np.testing.assert_array_equal(got["t"], t)
    np.testing.assert_array_equal(got["b1"], b1)
    np.testing.assert_array_equal(got["b2"], b2)


@pytest.mark.parametrize("prec", [FLOAT32, FLOAT64], ids=["f32", "f64"])
@pytest.mark.parametrize("n_faces", [1, 2, 7, 60, 400])
def test_closest_hit_equals_brute_force_on_soups(prec, n_faces: int) -> None:
    rng = np.random.default_rng(n_faces)
    v, f = _soup(rng, n_faces, prec.dtype)
    o, d, tm = _rays(rng, 3000, prec.dtype)
    # A third of the rays get a finite tmax, so the range test is exercised too.
    tm[::3] = prec.type(2.5)
    bvh = BVH(v, f)
    assert bvh.prec is prec
    _assert_same(bvh.intersect(o, d, tm), _brute(v, f, o, d, tm, prec), prec.dtype)


@functools.cache
def _icosphere_case(prec):
    """Icosphere(3) rays from outside and from inside, with brute-force answers (cached)."""
    v, f = icosphere(3)
    v = v.astype(prec.dtype)
    o, d, tm = bench_bvh.rays(1500, seed=1)
    # Rays from inside the closed mesh as well (each must hit it once, watertight).
    rng = np.random.default_rng(0)
    o = np.concatenate([o, (rng.random((500, 3)) - 0.5)]).astype(prec.dtype)
    d = np.concatenate([d, rng.standard_normal((500, 3))]).astype(prec.dtype)
    tm = np.full(2000, np.inf, prec.dtype)
    return v, f, o, d, tm, _brute(v, f, o, d, tm, prec)


@pytest.mark.parametrize("prec", [FLOAT32, FLOAT64], ids=["f32", "f64"])
@pytest.mark.parametrize("max_prims", [1, 4, 16])
def test_closest_hit_equals_brute_force_on_icosphere(prec, max_prims: int) -> None:
    v, f, o, d, tm, want = _icosphere_case(prec)
    got = BVH(v, f, max_prims_in_node=max_prims).intersect(o, d, tm)
    _assert_same(got, want, prec.dtype)
    assert np.all(got["prim"][-500:] >= 0)


def test_ties_go_to_the_lower_face_index() -> None:
    # Two copies of the same triangles: every hit is a tie between face k and k + F.
    rng = np.random.default_rng(4)
    v, f = _soup(rng, 50, np.float32)
    faces = np.concatenate([f[::-1], f[::-1]])
    o, d, tm = _rays(rng, 2000, np.float32)
    bvh = BVH(v, faces)
    got = bvh.intersect(o, d, tm)
    want = _brute(v, faces, o, d, tm, FLOAT32)
    _assert_same(got, want, np.float32)
    assert np.all(got["prim"][got["prim"] >= 0] < 50)


def _dyadic_icosphere():
    v, f = icosphere(2)
    return (np.round(v * 1024) / 1024).astype(np.float32), f


def test_rays_through_vertices_on_node_faces() -> None:
    # Node bounds are made of vertex coordinates, so a ray through a vertex crosses node
    # faces exactly there. o = v - 4 d is exact (dyadic coordinates, small integer d), so
    # each ray passes exactly through its vertex at t = 4.
    v, f = _dyadic_icosphere()
    rng = np.random.default_rng(2)
    k = np.repeat(np.arange(v.shape[0]), 8)
    d = rng.integers(1, 4, (k.size, 3)) * rng.choice([-1, 1], (k.size, 3))
    d = d.astype(np.float32)
    o = v[k] - np.float32(4) * d
    assert np.array_equal(o + np.float32(4) * d, v[k])
    tm = np.full(k.size, np.inf, np.float32)
    bvh = BVH(v, f, max_prims_in_node=2)
    got = bvh.intersect(o, d, tm)
    want = _brute(v, f, o, d, tm, FLOAT32)
    _assert_same(got, want, np.float32)
    assert np.all(got["prim"] >= 0)
    # Rays ending exactly at the vertex (tmax = 4) still find it: t = tmax is in range.
    tm4 = np.full(k.size, np.float32(4))
    _assert_same(bvh.intersect(o, d, tm4), _brute(v, f, o, d, tm4, FLOAT32), np.float32)


def _grid(n: int = 8):
    """An n x n grid of unit squares in z = 0, two triangles each, integer coordinates."""
    ii, jj = np.meshgrid(np.arange(n + 1), np.arange(n + 1), indexing="ij")
    v = np.stack([ii.ravel(), jj.ravel(), np.zeros(ii.size)], 1).astype(np.float32)
    idx = np.arange((n + 1) ** 2).reshape(n + 1, n + 1)
    a, b = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel()
    c, e = idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
    f = np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, e], 1)]).astype(np.int32)
    return v, f


def _axis_rays_on_grid_lines(sign_of_zero: float):
    # Rays along +z lying in the planes x = 1..7 (shared edges of the grid), d.x = +-0.
    rng = np.random.default_rng(9)
    x = np.repeat(np.arange(1, 8), 20).astype(np.float32)
    y = (rng.random(x.size) * 8).astype(np.float32)
    o = np.stack([x, y, np.full(x.size, -1, np.float32)], 1)
    d = np.tile(np.array([sign_of_zero * 0.0, 0.0, 1.0], np.float32), (x.size, 1))
    return o, d, np.full(x.size, np.inf, np.float32)


@pytest.mark.parametrize("zero", [1.0, -1.0], ids=["+0", "-0"])
def test_axis_rays_in_node_planes_corrected_box(zero: float) -> None:
    v, f = _grid()
    o, d, tm = _axis_rays_on_grid_lines(zero)
    want = _brute(v, f, o, d, tm, FLOAT32)
    assert np.all(want[1] >= 0)  # watertight kernel: every shared-edge ray hits
    got = BVH(v, f, box_variant="corrected").intersect(o, d, tm)
    _assert_same(got, want, np.float32)


@pytest.mark.xfail(
    strict=True,
    reason="pbrt's precomputed ray/box test computes 0 * inf = NaN for a ray lying in a "
    "node's x face plane with d.x = +-0 and rejects the node, so BVH traversal loses hits "
    "the watertight triangle test reports (docs/findings.md, Memory and BVH)",
)
@pytest.mark.parametrize("zero", [1.0, -1.0], ids=["+0", "-0"])
def test_axis_rays_in_node_planes_pbrt_box(zero: float) -> None:
    v, f = _grid()
    o, d, tm = _axis_rays_on_grid_lines(zero)
    want = _brute(v, f, o, d, tm, FLOAT32)
    got = BVH(v, f).intersect(o, d, tm)
    np.testing.assert_array_equal(got["prim"], want[1])


@pytest.mark.parametrize("prec", [FLOAT32, FLOAT64], ids=["f32", "f64"])
def test_occluded_agrees_with_intersect(prec) -> None:
    v, f = icosphere(2)
    v = v.astype(prec.dtype)
    o, d, _ = bench_bvh.rays(1000, seed=3)
    o, d = o.astype(prec.dtype), d.astype(prec.dtype)
    rng = np.random.default_rng(3)
    # Ranges ending before, at and after the nearest hit, and rays aimed away.
    bvh = BVH(v, f)
    t_full = bvh.intersect(o, d, np.full(1000, np.inf, prec.dtype))["t"]
    scale = rng.choice([0.5, 1.0, 2.0], 1000).astype(prec.dtype)
    tm = np.where(np.isfinite(t_full), t_full * scale, prec.type(10))
    d[::7] = -d[::7]
    occ = bvh.occluded(o, d, tm)
    hit = bvh.intersect(o, d, tm)
    assert occ.dtype == bool
    np.testing.assert_array_equal(occ, hit["prim"] >= 0)
    assert occ.any() and not occ.all()


def test_structure_follows_pbrt_layout() -> None:
    v, f = icosphere(3)
    bvh = BVH(v, f, max_prims_in_node=4)
    nodes = bvh.nodes
    assert nodes.dtype == node_dtype(FLOAT32) and nodes.dtype.itemsize == 32
    assert node_dtype(FLOAT64).itemsize == 64
    assert nodes["pmin"].dtype == np.float32
    assert sorted(bvh.primitives.tolist()) == list(range(f.shape[0]))
    tri = v[f]
    leaf = nodes["n_primitives"] > 0
    covered = np.zeros(f.shape[0], int)
    for i in np.flatnonzero(leaf):
        s, n = int(nodes["offset"][i]), int(nodes["n_primitives"][i])
        assert 1 <= n <= 4
        faces = bvh.primitives[s : s + n]
        covered[faces] += 1
        pts = tri[faces].reshape(-1, 3)
        # A leaf's bounds are exactly its primitives' bounds.
        np.testing.assert_array_equal(nodes["pmin"][i], pts.min(0))
        np.testing.assert_array_equal(nodes["pmax"][i], pts.max(0))
    assert np.all(covered == 1)
    for i in np.flatnonzero(~leaf):
        first, second = i + 1, int(nodes["offset"][i])
        assert i < first < second < nodes.size  # depth-first: first child follows
        lo = np.minimum(nodes["pmin"][first], nodes["pmin"][second])
        hi = np.maximum(nodes["pmax"][first], nodes["pmax"][second])
        np.testing.assert_array_equal(nodes["pmin"][i], lo)
        np.testing.assert_array_equal(nodes["pmax"][i], hi)
        assert nodes["axis"][i] < 3
    # Every node is reached exactly once from the root.
    seen, stack = np.zeros(nodes.size, int), [0]
    while stack:
        i = stack.pop()
        seen[i] += 1
        if not leaf[i]:
            stack += [i + 1, int(nodes["offset"][i])]
    assert np.all(seen == 1)


def test_coincident_centroids_make_one_leaf() -> None:
    # pbrt makes a leaf when all centroids coincide, whatever maxPrimsInNode says.
    tri = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], np.float32)
    v = np.concatenate([tri] * 9)
    f = np.arange(27, dtype=np.int32).reshape(9, 3)
    bvh = BVH(v, f, max_prims_in_node=2)
    assert bvh.nodes.size == 1 and bvh.nodes["n_primitives"][0] == 9
    o = np.array([[0.25, 0.25, 1]], np.float32)
    d = np.array([[0, 0, -1]], np.float32)
    assert bvh.intersect(o, d, np.array([np.inf], np.float32))["prim"][0] == 0


def test_arena_holds_the_bvh_and_is_reset() -> None:
    v, f = icosphere(3)
    arena = MemoryArena()
    bvh = BVH(v, f, arena=arena)
    assert check_in_blocks(arena, [bvh.nodes, bvh.primitives]) == []
    o, d, tm = bench_bvh.rays(200)
    first = bvh.intersect(o, d, tm)
    bvh.release()
    with pytest.raises(RobustRayError, match="released"):
        _ = bvh.nodes
    with pytest.raises(RobustRayError, match="released"):
        bvh.intersect(o, d, tm)
    # The nodes array is above block_size, so the first rebuild can need one new block (the
    # first-fit gap in docs/findings.md); from then on every rebuild reuses the arena.
    with BVH(v, f, arena=arena) as again:
        np.testing.assert_array_equal(again.intersect(o, d, tm)["prim"], first["prim"])
    capacity = arena.total_allocated()
    blocks = {b.address for b in arena.blocks()}
    for _ in range(3):
        with BVH(v, f, arena=arena) as b:
            addr = address_of(b.nodes)
            assert any(blk.contains(addr, b.nodes.nbytes) for blk in arena.blocks())
        assert arena.total_allocated() == capacity
        assert {b.address for b in arena.blocks()} == blocks


def test_small_bvh_reuses_the_same_addresses() -> None:
    rng = np.random.default_rng(1)
    v, f = _soup(rng, 40, np.float32)
    arena = MemoryArena()
    with BVH(v, f, arena=arena) as a:
        addr = (address_of(a.nodes), address_of(a.primitives))
    with BVH(v, f, arena=arena) as b:
        assert (address_of(b.nodes), address_of(b.primitives)) == addr


def test_empty_mesh_and_nan_rays_miss() -> None:
    bvh = BVH(np.zeros((0, 3), np.float32), np.zeros((0, 3), np.int32))
    # Its arrays are empty arrays of their dtypes (a fresh arena's Alloc(0) is pbrt's nullptr).
    assert bvh.nodes.shape == (0,) and bvh.nodes.dtype == node_dtype(FLOAT32)
    assert bvh.primitives.shape == (0,)
    o = np.zeros((3, 3), np.float32)
    d = np.ones((3, 3), np.float32)
    got = bvh.intersect(o, d, np.full(3, np.inf, np.float32))
    assert np.all(got["prim"] == -1) and np.all(np.isinf(got["t"]))
    v, f = icosphere(1)
    d[0] = np.nan
    d[1] = 0  # a zero direction: pbrt's kernel reports t = NaN, which is never selected
    got = BVH(v, f).intersect(o, d, np.full(3, np.inf, np.float32))
    assert got["prim"].tolist()[:2] == [-1, -1] and got["prim"][2] >= 0


@pytest.mark.parametrize(
    ("kwargs", "error", "match"),
    [
        ({"faces": np.array([[0, 1, 5]])}, InvalidArgument, "faces index vertices 0..5"),
        ({"faces": np.zeros((2, 2), int)}, InvalidArgument, "faces="),
        ({"vertices": np.zeros((3, 3))}, PrecisionMismatch, "float64 but this BVH"),
        ({"box_variant": "generic"}, InvalidArgument, "box_variant='generic'"),
        ({"max_prims_in_node": 0}, InvalidArgument, "max_prims_in_node=0"),
        ({"arena": "heap"}, InvalidArgument, "arena="),
    ],
)
def test_bad_arguments(kwargs, error, match: str) -> None:
    args = {
        "vertices": np.zeros((3, 3), np.float32),
        "faces": np.array([[0, 1, 2]]),
        "prec": FLOAT32,
    }
    args.update(kwargs)
    with pytest.raises(error, match=match):
        BVH(**args)


def test_bad_rays() -> None:
    bvh = BVH(*icosphere(1))
    o = np.zeros((2, 3), np.float32)
    with pytest.raises(InvalidArgument, match="tmax"):
        bvh.intersect(o, o, np.zeros(3, np.float32))
    with pytest.raises(PrecisionMismatch):
        bvh.occluded(o.astype(np.float64), o, np.zeros(2, np.float32))


def _slab_cases():
    """(ray, box) pairs for the slab test, NaN-producing and infinite cases included."""
    rng = np.random.default_rng(12)
    n = 20000
    lo = rng.integers(-4, 4, (n, 3)).astype(np.float32)
    hi = lo + rng.integers(0, 3, (n, 3)).astype(np.float32)  # some flat boxes
    o = rng.integers(-6, 6, (n, 3)).astype(np.float32)  # often on a face plane
    d = rng.integers(-2, 3, (n, 3)).astype(np.float32)  # often zero
    d[rng.random((n, 3)) < 0.1] *= np.float32(-0.0)  # signed zeros, -0 where 0
    d[rng.random(n) < 0.05, 1] = np.inf
    o[rng.random(n) < 0.02, 2] = np.nan
    tm = rng.choice(np.array([0.5, 1, 3, np.inf], np.float32), n)
    return o, d, tm, lo, hi


def test_traversal_slab_split_is_pbrts_precomputed_variant() -> None:
    # Traversal decides the range half of the test later, from the stored entry.
    from robustray.shapes import _slab
    from robustray.shapes.box import intersect_box

    o, d, tm, lo, hi = _slab_cases()
    want, _, _ = intersect_box(o, d, tm, lo, hi, variant="precomputed")
    with np.errstate(all="ignore"):
        inv = np.float32(1) / d
    neg = inv < 0
    near, far = np.where(neg, hi, lo), np.where(neg, lo, hi)
    slabs, entry, _ = _slab.precomputed(o.T, inv.T, near.T, far.T, FLOAT32.box_enlargement)
    assert entry.dtype == np.float32
    # The range half, as traversal applies it to the cull distance.
    got = slabs & (entry < tm)
    np.testing.assert_array_equal(got, want)
    assert want.any() and not want.all()


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_traversal_corrected_slab_split_is_the_public_corrected_variant(dtype) -> None:
    # The slabs alone (range [0, inf]), then the range test on the entry, as traversal
    # decides a node; the public kernel folds tmax into the far end instead.
    from robustray.shapes import _slab
    from robustray.shapes.box import intersect_box

    o, d, tm, lo, hi = (x.astype(dtype) for x in _slab_cases())
    # Tiny directions too: 1/d overflows there, the quotient does not.
    d[::97, 0] = dtype(np.finfo(dtype).smallest_subnormal)
    prec = FLOAT32 if dtype == np.float32 else FLOAT64
    want, _, _ = intersect_box(o, d, tm, lo, hi, variant="corrected", prec=prec)
    zero, inf = dtype(0), dtype(np.inf)
    slabs, entry, _ = _slab.corrected(o.T, d.T, lo.T, hi.T, prec.box_enlargement, zero, inf)
    assert entry.dtype == dtype
    got = slabs & (entry <= tm * prec.box_enlargement)
    np.testing.assert_array_equal(got, want)
    assert want.any() and not want.all()


def _finite_slab_cases(dtype):
    """Finite (ray, box) pairs: flat boxes, origins on face planes, tiny (but invertible)
    directions, huge boxes and origins whose slab distances overflow to +-inf."""
    rng = np.random.default_rng(13)
    n = 20000
    big = np.finfo(dtype).max
    lo = rng.integers(-4, 4, (n, 3)).astype(dtype)
    hi = lo + rng.integers(0, 3, (n, 3)).astype(dtype)
    o = rng.integers(-6, 6, (n, 3)).astype(dtype)
    d = rng.integers(-2, 3, (n, 3)).astype(dtype)
    d[d == 0] = rng.choice(np.array([1, -1], dtype), int(np.count_nonzero(d == 0)))
    scale = rng.random((n, 3)) < 0.05
    lo[scale], hi[scale] = -big, big
    far_o = scale & (rng.random((n, 3)) < 0.5)
    o[far_o] = dtype(0.75) * big * rng.choice(np.array([1, -1], dtype), int(far_o.sum()))
    d[rng.random((n, 3)) < 0.05] *= dtype(1e-30)
    tm = rng.choice(np.array([0.5, 1, 3, np.inf], dtype), n)
    with np.errstate(all="ignore"):
        inv = dtype(1) / d
    keep = np.isfinite(inv).all(axis=1)
    return o[keep], d[keep], inv[keep], tm[keep], lo[keep], hi[keep]


@pytest.mark.parametrize("prec", [FLOAT32, FLOAT64], ids=["f32", "f64"])
@pytest.mark.parametrize("variant", ["precomputed", "corrected"])
def test_finite_slab_test_equals_the_general_one(prec, variant: str) -> None:
    from robustray.shapes import _slab
    from robustray.shapes.box import intersect_box

    o, d, inv, tm, lo, hi = _finite_slab_cases(prec.type)
    neg = inv < 0
    near, far = np.where(neg, hi, lo).T, np.where(neg, lo, hi).T
    f = prec.box_enlargement
    corrected = variant == "corrected"
    v = d if corrected else inv
    slabs, entry = _slab.finite(o.T, v.T, lo.T, hi.T, f, corrected=corrected)
    if corrected:
        zero, inf = prec.type(0), prec.type(np.inf)
        g_slabs, g_entry, _ = _slab.corrected(o.T, v.T, lo.T, hi.T, f, zero, inf)
    else:
        g_slabs, g_entry, _ = _slab.precomputed(o.T, v.T, near, far, f)
    assert entry.dtype == prec.dtype
    in_range = entry <= tm * f if corrected else entry < tm
    g_in_range = g_entry <= tm * f if corrected else g_entry < tm
    np.testing.assert_array_equal(slabs & in_range, g_slabs & g_in_range)
    # Entries agree wherever the box is hit (traversal orders and culls by them).
    hit = slabs & in_range
    np.testing.assert_array_equal(entry[hit], g_entry[hit])
    want, _, _ = intersect_box(o, d, tm, lo, hi, variant=variant, prec=prec)
    np.testing.assert_array_equal(slabs & in_range, want)
    assert want.any() and not want.all()
    with np.errstate(all="ignore"):
        assert np.isinf(near - o.T).any()  # overflowing distances are exercised


@pytest.mark.parametrize("prec", [FLOAT32, FLOAT64], ids=["f32", "f64"])
@pytest.mark.parametrize("box_variant", ["precomputed", "corrected"])
def test_few_rays_in_flight_refill_and_reuse_stack_slots(monkeypatch, prec, box_variant) -> None:
    # With 64 rays in flight, 2000 rays go through many refills: finished rays' stack slots
    # are handed to fresh rays, which must not see their entries. One ray in 97 gets a zero
    # direction component, so the general (non-finite) slab test runs too.
    import robustray.bvh as bvh_module

    monkeypatch.setattr(bvh_module, "_ACTIVE_RAYS", 64)
    v, f, o, d, tm, want = _icosphere_case(prec)
    got = BVH(v, f, box_variant=box_variant).intersect(o, d, tm)
    _assert_same(got, want, prec.dtype)
    bvh = BVH(v, f, box_variant=box_variant)
    o0, d0, tm0 = o[::4], d[::4].copy(), tm[::4]
    d0[::97, 1] = 0
    _assert_same(bvh.intersect(o0, d0, tm0), _brute(v, f, o0, d0, tm0, prec), prec.dtype)
    assert bvh.stats["steps"] > 500 / 64
    tm_half = np.where(np.isfinite(want[0]), want[0] * prec.type(0.5), prec.type(np.inf))
    occ = bvh.occluded(o, d, tm_half)
    np.testing.assert_array_equal(occ, bvh.intersect(o, d, tm_half)["prim"] >= 0)


@pytest.mark.parametrize("prec", [FLOAT32, FLOAT64], ids=["f32", "f64"])
def test_coherent_order_is_a_permutation_whatever_the_rays(prec) -> None:
    # The traversal order of a large batch comes from _coherent_order; NaN and infinite
    # origins or directions, zero directions and all-equal origins must still give every
    # ray exactly one place, or a ray would be lost or answered twice.
    from robustray.bvh import _coherent_order

    rng = np.random.default_rng(5)
    o = rng.normal(size=(500, 3)).astype(prec.dtype)
    d = rng.normal(size=(500, 3)).astype(prec.dtype)
    o[::7, 0], o[::11, 1], d[::13] = np.nan, np.inf, 0
    d[::17, 2] = -np.inf
    for oo in (o, np.zeros_like(o), np.full_like(o, np.nan)):
        order = _coherent_order(oo, d, prec)
        np.testing.assert_array_equal(np.sort(order), np.arange(500))
    # And it is coherent: two interleaved clusters of origins, far apart, come out as two
    # runs, and within one origin cluster the rays pointing +x and -x come out as two runs.
    far = np.where(np.arange(500) % 2 == 1, prec.type(100), prec.type(0))
    oc = (rng.uniform(0, 1, size=(500, 3)) + far[:, None]).astype(prec.dtype)
    dc = rng.normal(size=(500, 3)).astype(prec.dtype)
    for labels, oo, dd in (
        (far > 0, oc, dc),
        (
            np.arange(500) % 2 == 1,
            np.zeros_like(oc),
            np.where((np.arange(500) % 2 == 1)[:, None], [[1, 0.1, 0.1]], [[-1, 0.1, 0.1]]).astype(
                prec.dtype
            ),
        ),
    ):
        runs = np.count_nonzero(np.diff(labels[_coherent_order(oo, dd, prec)].astype(int)))
        assert runs == 1
