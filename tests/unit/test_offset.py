"""Ray-origin offsetting and spawned rays: the correct side exactly, and no re-hits.

pbrt's Triangle.Reintersect in spirit: hit a triangle, spawn rays from the hit point and
check with the same kernel that none re-hits the triangle; coordinates log-uniform over
1e-8..1e8 and random transforms of the triangle.
"""

from __future__ import annotations

import numpy as np
import pytest
from transform_helpers import PRECS, q

from robustray import (
    FLOAT64,
    PrecisionMismatch,
    intersect_triangle,
    offset_ray_origin,
    rotate,
    scale,
    spawn_ray,
    spawn_ray_to,
    spawn_ray_to_interaction,
    translate,
)


def pexp(rng, size, e=8):
    return 10.0 ** rng.uniform(-e, e, size)


def hit_points(rng, n, prec, transformed):
    """Triangles with coordinates pExp(8) (optionally under a random transform), hit by
    rays from 3 pExp(8) toward a random point inside; returns the hits and their normals."""
    dt = prec.dtype
    p = pexp(rng, (n, 3, 3)) * rng.choice([-1, 1], (n, 3, 3))
    if transformed:
        t = (
            translate((rng.choice([-1, 1], 3) * pexp(rng, 3)).astype(dt))
            @ rotate(float(rng.uniform(-200, 200)), rng.normal(size=3).astype(dt))
            @ scale(pexp(rng, 3, 4).astype(dt))
        )
        p = t.apply_point(p.reshape(-1, 3).astype(dt)).reshape(n, 3, 3)
    p = p.astype(dt)
    b = rng.dirichlet([1, 1, 1], n)
    target = np.einsum("ni,nij->nj", b, p.astype(np.float64))
    o = (rng.choice([-1, 1], (n, 3)) * pexp(rng, (n, 3))).astype(dt)
    d = (target - o).astype(dt)
    h = intersect_triangle(o, d, prec.infinity, p[:, 0], p[:, 1], p[:, 2])
    keep = h.hit & np.isfinite(h.p).all(axis=1)
    ng = np.cross((p[:, 2] - p[:, 0]).astype(np.float64), (p[:, 1] - p[:, 0]).astype(np.float64))
    norm = np.linalg.norm(ng, axis=1, keepdims=True)
    keep &= (norm[:, 0] > 0) & np.isfinite(norm[:, 0])
    n_hat = (ng / np.where(norm > 0, norm, 1)).astype(dt)
    return p[keep], h.p[keep], h.p_error[keep], n_hat[keep]


def exact_side(point, p0, p1, p2):
    """Sign of (point - p0) . N with N = (p2 - p0) x (p1 - p0) exactly (pbrt's ng order)."""
    a = [q(p2[k]) - q(p0[k]) for k in range(3)]
    b = [q(p1[k]) - q(p0[k]) for k in range(3)]
    n = [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
    s = sum((q(point[k]) - q(p0[k])) * n[k] for k in range(3))
    return (s > 0) - (s < 0)


@pytest.mark.parametrize("prec", PRECS, ids=str)
def test_dtypes_shapes_and_tmax(prec):
    dt = prec.dtype
    p = np.ones((3, 3), dt)
    e = np.full((3, 3), 1e-6, dt)
    n = np.array([0, 0, 1], dt)
    po = offset_ray_origin(p, e, n, -n)
    assert po.dtype == dt and po.shape == (3, 3) and (po[:, 2] < 1).all()
    o, d, tmax = spawn_ray(p, e, n, n)
    assert o.dtype == d.dtype == tmax.dtype == dt and np.isinf(tmax).all()
    o, d, tmax = spawn_ray_to(p, e, n, p + n)
    assert np.array_equal(d, np.broadcast_to(n, (3, 3)))  # d = p_to - p (un-offset p)
    assert (tmax == dt.type(1) - dt.type(0.0001)).all() and tmax.dtype == dt
    o, d, tmax = spawn_ray_to_interaction(p, e, n, p + n, e, -n)
    assert o.dtype == d.dtype == tmax.dtype == dt and (d[:, 2] < 1).all()
    assert offset_ray_origin(p[0], e[0], n, n).shape == (3,)
    with pytest.raises(PrecisionMismatch, match="w"):
        other = np.float32 if prec is FLOAT64 else np.float64
        offset_ray_origin(p, e, n, np.zeros(3, other))


def test_offset_is_pbrts_arithmetic():
    f = np.float32
    p = np.array([1, 2, 3], f)
    e = np.array([1e-3, 2e-3, 4e-3], f)
    n = np.array([0.6, 0, -0.8], f)
    dd = np.abs(n[0]) * e[0] + np.abs(n[1]) * e[1] + np.abs(n[2]) * e[2]
    off = dd * n
    expect = p + off
    expect[0] = np.nextafter(expect[0], f(np.inf))
    expect[2] = np.nextafter(expect[2], f(-np.inf))
    assert np.array_equal(offset_ray_origin(p, e, n, n), expect)
    # w . n == 0 keeps the +n side (pbrt's test is strict).
    assert np.array_equal(offset_ray_origin(p, e, n, np.array([0, 1, 0], f)), expect)


@pytest.mark.parametrize("prec", PRECS, ids=str)
@pytest.mark.parametrize("transformed", [False, True], ids=["identity", "random_transform"])
def test_offset_origin_is_strictly_on_ws_side(prec, transformed):
    rng = np.random.default_rng(10 + transformed)
    tris, p, e, n = hit_points(rng, 300, prec, transformed)
    assert len(p) > 50
    w = rng.normal(size=p.shape).astype(prec.dtype)
    po = offset_ray_origin(p, e, n, w)
    for i in range(len(p)):
        side = 1 if float(np.dot(w[i].astype(np.float64), n[i])) >= 0 else -1
        # n points along pbrt's ng = (p2 - p0) x (p1 - p0).
        assert exact_side(po[i], *tris[i]) == side, i


@pytest.mark.parametrize("prec", PRECS, ids=str)
@pytest.mark.parametrize("transformed", [False, True], ids=["identity", "random_transform"])
def test_spawned_rays_never_rehit_the_triangle(prec, transformed):
    rng = np.random.default_rng(20 + transformed)
    tris, p, e, n = hit_points(rng, 200, prec, transformed)
    k = 20  # spawned rays per hit point
    rep = lambda a: np.repeat(a, k, axis=0)  # noqa: E731
    P, E, N, T = rep(p), rep(e), rep(n), rep(tris)
    w = rng.normal(size=P.shape).astype(prec.dtype)
    o, d, tmax = spawn_ray(P, E, N, w)
    h = intersect_triangle(o, d, tmax, T[:, 0], T[:, 1], T[:, 2])
    assert not h.hit.any()
    p_to = (rng.choice([-1, 1], P.shape) * 3 * pexp(rng, P.shape)).astype(prec.dtype)
    o, d, tmax = spawn_ray_to(P, E, N, p_to)
    h = intersect_triangle(o, d, tmax, T[:, 0], T[:, 1], T[:, 2])
    assert not h.hit.any()
    # pbrt-v4's variant of the test uses tMax = 1.
    h = intersect_triangle(o, d, prec.type(1), T[:, 0], T[:, 1], T[:, 2])
    assert not h.hit.any()
