"""harness.oracle.nearest_hit with a BVH: the same exact answers as brute force, ties included;
cull_boxes never culls a box the exact slab test (harness.oracle.ray_box) says is hit; a BVH
whose layout fails bvh_layout_holds is not trusted."""

from __future__ import annotations

import numpy as np
import pytest

from harness.families.meshes import icosphere
from harness.oracle import nearest_hit, ray_box
from harness.oracle.mesh import BVH_MIN_FACES, bvh_layout_holds, cull_boxes
from robustray import InvalidArgument


def _grid_mesh(n: int = 6, seed: int = 0):
    """An n x n grid of unit cells with integer heights 0..3 (two triangles per cell)."""
    rng = np.random.default_rng(seed)
    i, j = np.meshgrid(np.arange(n + 1), np.arange(n + 1), indexing="ij")
    h = rng.integers(0, 4, i.shape)
    v = np.stack([i, j, h], -1).reshape(-1, 3).astype(np.float64)
    idx = np.arange((n + 1) ** 2).reshape(n + 1, n + 1)
    a, b, c, d = idx[:-1, :-1], idx[1:, :-1], idx[1:, 1:], idx[:-1, 1:]
    f = np.concatenate(
        [np.stack([a, b, c], -1).reshape(-1, 3), np.stack([a, c, d], -1).reshape(-1, 3)]
    )
    return v, f.astype(np.int32)


def _grid_rays(v, f, n_rays: int, seed: int):
    """Rays from dyadic points below the grid, exactly through vertices, exact edge midpoints
    and random points: every difference is exact (small dyadic coordinates)."""
    rng = np.random.default_rng(seed)
    o = np.round(rng.uniform(-1, 7, (n_rays, 3)) * 4) / 4
    o[:, 2] = np.round(rng.uniform(-3, -1, n_rays) * 4) / 4
    kind = rng.integers(0, 3, n_rays)
    vert = v[rng.integers(0, len(v), n_rays)]
    e = f[rng.integers(0, len(f), n_rays)]
    mid = (v[e[:, 0]] + v[e[:, 1]]) / 2  # exact: small integers halved
    target = np.where((kind == 0)[:, None], vert, mid)
    d = np.where((kind == 2)[:, None], rng.standard_normal((n_rays, 3)), target - o)
    return o, d


def _assert_same(a, b) -> None:
    np.testing.assert_array_equal(a.face, b.face)
    assert list(a.t) == list(b.t)
    np.testing.assert_array_equal(a.tie, b.tie)
    assert list(a.tie_faces) == list(b.tie_faces)
    assert list(a.kind) == list(b.kind)


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_bvh_equals_brute_force_on_grid_vertices_and_edges(dtype) -> None:
    v, f = _grid_mesh()
    o, d = _grid_rays(v, f, 300, seed=1)
    v, o, d = v.astype(dtype), o.astype(dtype), d.astype(dtype)
    tm = np.full(len(o), np.inf, dtype)
    tm[::4] = dtype(2.5)  # a finite range too
    brute = nearest_hit(v, f, o, d, tm, accel="brute")
    fast = nearest_hit(v, f, o, d, tm, accel="bvh")
    assert fast.accel == "bvh" and brute.accel == "brute"
    _assert_same(fast, brute)
    # The case is adversarial: many vertex/edge hits and ties, and the culling does work.
    assert brute.tie.sum() > 50
    assert {"vertex", "edge"} <= set(brute.kind[brute.hit])
    assert fast.cases < brute.cases / 3


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_bvh_equals_brute_force_on_icosphere_from_inside(dtype) -> None:
    v, f = icosphere(2)
    v = v.astype(dtype)
    rng = np.random.default_rng(2)
    n = 200
    o = ((rng.random((n, 3)) - 0.5) * 0.6).astype(dtype)
    d = rng.standard_normal((n, 3)).astype(dtype)
    # Rays from the centre exactly through vertices (d = vertex, exact).
    o[:80] = 0
    d[:80] = v[rng.integers(0, len(v), 80)]
    brute = nearest_hit(v, f, o, d, np.inf, accel="brute")
    fast = nearest_hit(v, f, o, d, np.inf)  # auto: above BVH_MIN_FACES
    assert fast.accel == "bvh"
    _assert_same(fast, brute)
    assert brute.hit.all() and brute.tie[:80].all()


def test_nonfinite_rays_and_empty_cases_miss_in_both_modes() -> None:
    v, f = _grid_mesh(3)
    v = v.astype(np.float32)
    o = np.array([[1.5, 1.5, -1], [np.nan, 1, -1], [1, 1, -1], [1.5, 1.5, -1]], np.float32)
    d = np.array([[0, 0, 1], [0, 0, 1], [0, np.inf, 1], [0, 0, 1]], np.float32)
    tm = np.array([np.inf, np.inf, np.inf, np.nan], np.float32)
    for accel in ("brute", "bvh"):
        r = nearest_hit(v, f, o, d, tm, accel=accel)
        np.testing.assert_array_equal(r.hit, [True, False, False, False])
    empty = nearest_hit(v, f[:0], o, d, tm, accel="bvh")
    assert not empty.hit.any() and empty.cases == 0
    assert BVH_MIN_FACES >= 1
    with pytest.raises(InvalidArgument, match="accel="):
        nearest_hit(v, f, o, d, tm, accel="kd")


def test_cull_boxes_is_conservative_against_the_exact_slab_test() -> None:
    rng = np.random.default_rng(3)
    n = 4000
    lo = np.round(rng.uniform(-4, 4, (n, 3)) * 8) / 8
    hi = lo + np.round(rng.uniform(0, 3, (n, 3)) * 8) / 8
    hi[::7, 0] = lo[::7, 0]  # flat boxes
    o = np.round(rng.uniform(-6, 6, (n, 3)) * 8) / 8
    # Rays exactly at corners, edges and faces of the boxes (touching cases), axis rays with
    # zero components, and random rays; some with a finite tmax that ends on a face.
    corner = np.where(rng.random((n, 3)) < 0.5, lo, hi)
    d = np.where((np.arange(n) % 3 == 0)[:, None], corner - o, rng.standard_normal((n, 3)))
    d[1::5, rng.integers(0, 3)] = 0.0
    d[2::11, :2] = -0.0
    tm = np.where(np.arange(n) % 4 == 0, 1.0, np.inf)
    o32, d32 = o.astype(np.float32), d.astype(np.float32)
    for prec_o, prec_d, dt in ((o, d, np.float64), (o32, d32, np.float32)):
        exact = ray_box(prec_o, prec_d, tm.astype(dt), lo.astype(dt), hi.astype(dt))
        cull = cull_boxes(prec_o.astype(np.float64), prec_d.astype(np.float64), tm, lo, hi)
        assert not (cull & exact.hit).any()
        # And it is not vacuous: it culls almost every exact miss.
        assert cull[~exact.hit].mean() > 0.95
        assert exact.touch.sum() > 100


def _leaf(nodes) -> int:
    """The first leaf with more than one face."""
    return int(np.flatnonzero(nodes["n_primitives"] > 1)[0])


def _shrink_leaf(nodes, prims):
    k = _leaf(nodes)
    nodes["pmax"][k] = nodes["pmin"][k]


def _drop_face(nodes, prims):
    """The last face of every leaf with several."""
    nodes["n_primitives"][nodes["n_primitives"] > 1] -= 1


def _shrink_root(nodes, prims):
    nodes["pmax"][0] = nodes["pmin"][0]


def _nan_box(nodes, prims):
    nodes["pmin"][_leaf(nodes)] = np.nan


def _cycle(nodes, prims):
    nodes["offset"][0] = 0


def _repeat_face(nodes, prims):
    prims[1] = prims[0]


_CORRUPTIONS = [_shrink_leaf, _drop_face, _shrink_root, _nan_box, _cycle, _repeat_face]


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_the_layout_check_accepts_robustrays_bvh(dtype) -> None:
    from robustray.bvh import BVH

    for v, f in (_grid_mesh(), icosphere(2), _grid_mesh(12, seed=4)):
        v = v.astype(dtype)
        with BVH(v, f) as bvh:
            assert bvh_layout_holds(bvh.nodes, bvh.primitives, v, f)


@pytest.mark.parametrize("corrupt", _CORRUPTIONS, ids=lambda c: c.__name__)
def test_a_bvh_whose_layout_fails_the_check_is_not_trusted(corrupt, monkeypatch) -> None:
    """The mesh oracle's BVH is the library's: a build defect must not become the oracle's.
    With each corrupted layout the check fails and the answer is brute force's; where the
    corruption loses hits, trusting it would have changed the answer."""
    import harness.oracle.mesh as om
    from robustray.bvh import BVH

    class Corrupted(BVH):
        def __init__(self, *args, **kwargs) -> None:
            super().__init__(*args, **kwargs)
            self._bad_nodes = super().nodes.copy()
            self._bad_prims = super().primitives.copy()
            corrupt(self._bad_nodes, self._bad_prims)

        @property
        def nodes(self):
            return self._bad_nodes

        @property
        def primitives(self):
            return self._bad_prims

    v, f = _grid_mesh()
    o, d = _grid_rays(v, f, 300, seed=5)
    brute = nearest_hit(v, f, o, d, np.inf, accel="brute")
    monkeypatch.setattr(om, "BVH", Corrupted)
    with Corrupted(v, f) as bad:
        assert not bvh_layout_holds(bad.nodes, bad.primitives, v, f)
    got = nearest_hit(v, f, o, d, np.inf, accel="bvh")
    assert got.accel == "brute"
    _assert_same(got, brute)
    if corrupt in (_shrink_leaf, _drop_face, _shrink_root):
        monkeypatch.setattr(om, "bvh_layout_holds", lambda *a: True)
        trusted = nearest_hit(v, f, o, d, np.inf, accel="bvh")
        assert trusted.accel == "bvh"
        with pytest.raises(AssertionError):
            _assert_same(trusted, brute)
