"""intersect_sphere: shapes, dtypes, argument errors, pbrt's partial-sphere logic and quirks.

Verdicts about exact values use the exact helpers of tests/properties/test_sphere_vs_oracle.py
(gmpy2 rationals); the oracle-driven property checks live there.
"""

from __future__ import annotations

import numpy as np
import pytest

from robustray import (
    FLOAT32,
    FLOAT64,
    InvalidArgument,
    PrecisionMismatch,
    SphereHits,
    Transform,
    intersect_sphere,
    rotate,
    scale,
    translate,
)
from tests.properties.test_sphere_vs_oracle import (
    exact_quadratics,
    q,
    random_transform,
    reintersect_primaries,
    root_le,
    t_violations,
)

PRECS = [FLOAT32, FLOAT64]
VARIANTS = ["v4", "v3"]


def rays(prec):
    dt = prec.type
    o = np.array([[0, 0, -5], [0.5, 0.2, -5], [0, 0, 0], [3, 3, 3], [0, 2, -5]], prec.dtype)
    d = np.array([[0, 0, 1], [0, 0, 1], [1, 0, 0], [1, 0, 0], [0, 0, 1]], prec.dtype)
    return o, d, np.full(5, np.inf, prec.dtype), dt(1)


@pytest.mark.parametrize("variant", VARIANTS)
@pytest.mark.parametrize("prec", PRECS, ids=lambda p: p.name)
def test_shapes_dtypes_and_basic_answers(prec, variant):
    o, d, tmax, r = rays(prec)
    h = intersect_sphere(o, d, tmax, r, variant=variant)
    assert isinstance(h, SphereHits) and len(h) == 5
    for name in ("t", "t_low", "t_high", "t_offset", "phi"):
        assert getattr(h, name).dtype == prec.dtype and getattr(h, name).shape == (5,)
    for name in ("p", "p_error", "p_object", "p_error_object", "normal"):
        assert getattr(h, name).dtype == prec.dtype and getattr(h, name).shape == (5, 3)
    assert h.root.dtype == np.int8
    assert h.hit.tolist() == [True, True, True, False, False]
    assert h.root.tolist() == [0, 0, 1, -1, -1]  # the inside ray uses t1
    assert np.isinf(h.t[3:]).all() and np.isnan(h.p[3:]).all() and np.isnan(h.t_low[3:]).all()
    # Exact roots inside the intervals (t = 4, 1 and 5 - sqrt(1 - 0.29) along the rays).
    assert t_violations(h, exact_quadratics(o, d, r, None)) == {"no_root": [], "outside": []}
    # Outward unit normals, phi in [0, 2 pi).
    n = h.normal[:3].astype(np.float64)
    assert np.allclose(np.linalg.norm(n, axis=1), 1, rtol=1e-6)
    assert (np.sum(n * h.p[:3].astype(np.float64), axis=1) > 0).all()
    assert ((h.phi[:3] >= 0) & (h.phi[:3] < prec.type(2 * np.pi))).all()
    if variant == "v4":
        assert (h.t_offset[:3] == 0).all()
    else:
        # v3 measures t from the origin advanced by pbrt's dt = (|d|.oErr)/|d|^2 > 0.
        assert (h.t_offset[:2] > 0).all() and h.t_offset[2] == 0


@pytest.mark.parametrize("prec", PRECS, ids=lambda p: p.name)
def test_single_ray_and_per_ray_radius(prec):
    dt = prec.type
    h = intersect_sphere(
        np.array([0, 0, -5], prec.dtype), np.array([0, 0, 1], prec.dtype), dt(np.inf), dt(2)
    )
    assert h.hit.tolist() == [True] and h.t.dtype == prec.dtype
    o, d, tmax, _ = rays(prec)
    radii = np.array([1, 2, 3, 1, 3], prec.dtype)
    h = intersect_sphere(o, d, tmax, radii)
    assert h.hit.tolist() == [True, True, True, False, True]


def test_errors_name_the_argument():
    o, d, tmax, r = rays(FLOAT32)
    with pytest.raises(InvalidArgument, match="variant"):
        intersect_sphere(o, d, tmax, r, variant="v5")
    with pytest.raises(InvalidArgument, match="radius"):
        intersect_sphere(o, d, tmax, np.float32(-1))
    with pytest.raises(InvalidArgument, match="radius"):
        intersect_sphere(o, d, tmax, np.float32(np.nan))
    with pytest.raises(PrecisionMismatch, match="directions"):
        intersect_sphere(o, d.astype(np.float64), tmax, r, prec=FLOAT32)
    with pytest.raises(PrecisionMismatch, match="object_from_world"):
        intersect_sphere(o, d, tmax, r, object_from_world=translate(np.zeros(3)))
    with pytest.raises(InvalidArgument, match="object_from_world"):
        intersect_sphere(o, d, tmax, r, object_from_world=np.eye(4, dtype=np.float32))
    with pytest.raises(InvalidArgument, match="origins"):
        intersect_sphere(o[:, :2], d, tmax, r)
    with pytest.raises(InvalidArgument, match="z_min"):
        intersect_sphere(o, d, tmax, r, z_min=np.float32(np.inf))
    with pytest.raises(InvalidArgument, match="phi_max"):
        intersect_sphere(o, d, tmax, r, phi_max="90")
    with pytest.raises(InvalidArgument, match="tmax"):
        intersect_sphere(o, d, np.zeros((5, 2), np.float32), r)


@pytest.mark.parametrize("variant", VARIANTS)
@pytest.mark.parametrize("prec", PRECS, ids=lambda p: p.name)
def test_partial_sphere_retries_the_far_root(prec, variant):
    dt = prec.type
    # From below along +z: t0 hits z = -1 (clipped by z_min = -0.5), the retry takes t1 at
    # z = +1; with z_max = 0.5 as well both are clipped and the ray misses.
    o = np.array([[0.1, 0.1, -3]], prec.dtype)
    d = np.array([[0, 0, 1]], prec.dtype)
    h = intersect_sphere(o, d, dt(np.inf), dt(1), z_min=dt(-0.5))
    assert h.hit.tolist() == [True] and h.root.tolist() == [1] and h.p[0, 2] > 0.9
    h = intersect_sphere(o, d, dt(np.inf), dt(1), z_min=dt(-0.5), z_max=dt(0.5), variant=variant)
    assert h.hit.tolist() == [False]
    # The retry needs t1 <= tMax: with tMax between the roots there is no hit.
    h = intersect_sphere(o, d, dt(3), dt(1), z_min=dt(-0.5), variant=variant)
    assert h.hit.tolist() == [False]
    # phi_max: x > 0, y < 0 has phi near 2 pi, clipped by phi_max = 180; the far root at
    # x < 0, y < 0 has phi in (pi, 3 pi / 2), clipped too.
    o2 = np.array([[-3, -0.2, 0]], prec.dtype)
    d2 = np.array([[1, 0, 0]], prec.dtype)
    h = intersect_sphere(o2, d2, dt(np.inf), dt(1), phi_max=180, variant=variant)
    assert h.hit.tolist() == [False]
    h = intersect_sphere(o2, d2, dt(np.inf), dt(1), phi_max=359, variant=variant)
    assert h.hit.tolist() == [True] and h.root.tolist() == [0]
    # z_min/z_max are ordered and clamped like pbrt's constructor.
    h = intersect_sphere(o, d, dt(np.inf), dt(1), z_min=dt(7), z_max=dt(-0.5), variant=variant)
    assert h.hit.tolist() == [True] and h.root.tolist() == [1]


@pytest.mark.parametrize("variant", VARIANTS)
@pytest.mark.parametrize("prec", PRECS, ids=lambda p: p.name)
def test_pole_fix(prec, variant):
    dt = prec.type
    h = intersect_sphere(
        np.array([[0, 0, -4]], prec.dtype),
        np.array([[0, 0, 1]], prec.dtype),
        dt(np.inf),
        dt(2),
        variant=variant,
    )
    # pbrt sets x = 1e-5f * r when the refined x = y = 0 (the float literal in both builds).
    assert h.p_object[0, 0] == prec.type(np.float32(1e-5)) * dt(2)
    assert h.p_object[0, 1] == 0 and h.p_object[0, 2] == -2


@pytest.mark.parametrize("prec", PRECS, ids=lambda p: p.name)
def test_translated_sphere(prec):
    dt = prec.type
    c = np.array([10, -4, 2], prec.dtype)
    o = np.array([[10, -4, -8]], prec.dtype)
    d = np.array([[0, 0, 1]], prec.dtype)
    for variant in VARIANTS:
        h = intersect_sphere(
            o, d, dt(np.inf), dt(3), object_from_world=translate(-c), variant=variant
        )
        assert h.hit.tolist() == [True]
        # The pole fix moves x by 1e-5 r (and the normal by 1e-5).
        assert np.allclose(h.p[0], [10, -4, -1], atol=1e-4)
        assert np.allclose(h.normal[0], [0, 0, -1], atol=2e-5)


def _far_ray_through_the_centre():
    """A float32 ray 5.2e7 radii from a unit sphere at the origin, aimed exactly at its
    centre (the shrunk ``sphere.p_error`` counterexample of docs/findings.md)."""
    o = np.array([[-24572486, 42356712, 17299146]], np.float32)
    return o, -o, np.float32(2), np.float32(1)


def test_v3_reports_a_nan_point_when_the_root_lands_on_the_centre():
    """What pbrt-v3's arithmetic gives there: its root is the centre (t_offset + t is
    1 + 3 2^-46, the exact root 1 - 1/|d| = 1 - 1.93e-8), pHit = (0, 0, 0) before the
    reprojection, and r / 0 * 0 = NaN in every coordinate; the pole fix (x == 0 and y == 0)
    cannot fire on NaN."""
    h = intersect_sphere(*_far_ray_through_the_centre(), variant="v3")
    assert h.hit.tolist() == [True]
    t_sum = q(h.t_offset[0]) + q(h.t[0])
    assert t_sum - 1 == q(3 * 2.0**-46)  # the centre is t = 1 (d = -o)
    assert np.isnan(h.p_object).all() and np.isnan(h.p).all() and np.isnan(h.normal).all()
    # v4's conservative discriminant loses the far sphere instead (docs/findings.md).
    assert intersect_sphere(*_far_ray_through_the_centre(), variant="v4").hit.tolist() == [False]


NAN_POINT = (
    "pbrt reprojects pHit *= r / |pHit| before its pole fix: v3's root lands on the centre of a "
    "far sphere, pHit = (0, 0, 0), 0 * inf = NaN, and the hit is reported with a NaN point "
    "and p_error (docs/findings.md, Ray/sphere)"
)


@pytest.mark.xfail(strict=True, reason=NAN_POINT)
def test_v3_hit_point_is_finite_when_the_root_lands_on_the_centre():
    h = intersect_sphere(*_far_ray_through_the_centre(), variant="v3")
    assert h.hit.tolist() == [True]  # pinned by the test above, so only the point can fail
    assert np.isfinite(h.p).all() and np.isfinite(h.p_error).all()


TMAX_QUIRK = (
    "pbrt-v3 compares t from the advanced object-space origin with the unreduced tMax "
    "(the tMax decrement is commented out in src/core/transform.h) and its t interval is not an "
    "enclosure: it reports hits whose exact parameter on the caller's ray is beyond tMax "
    "(docs/findings.md)"
)


@pytest.mark.parametrize(
    "variant", ["v4", pytest.param("v3", marks=pytest.mark.xfail(strict=True, reason=TMAX_QUIRK))]
)
@pytest.mark.parametrize("prec", PRECS, ids=lambda p: p.name)
def test_no_hit_beyond_tmax(prec, variant):
    """tmax just below v4's t_low (so the exact root is beyond it): no hit may be reported."""
    rng = np.random.default_rng(0)
    dt = prec.type
    beyond = checked = 0
    for kw, o, d in reintersect_primaries(rng, prec, 120, transformed=True, partial=False):
        h = intersect_sphere(o, d, prec.infinity, variant="v4", **kw)
        if not h.hit[0]:
            continue
        tm = np.nextafter(h.t_low, dt(-np.inf))
        a, hh, disc = exact_quadratics(o, d, kw["radius"], kw["object_from_world"])[0]
        sign = -1 if h.root[0] == 0 else 1
        assert not root_le(sign, a, hh, disc, q(tm[0]))  # the exact root is beyond tmax
        checked += 1
        g = intersect_sphere(o, d, tm, variant=variant, **kw)
        beyond += int(g.hit[0] and g.root[0] == h.root[0])
    assert checked > 10
    assert beyond == 0


@pytest.mark.parametrize("variant", VARIANTS)
def test_nan_ray_is_not_rejected(variant):
    """pbrt rejects nothing on NaN: the kernel reports what pbrt's arithmetic gives (NaN t
    where it reports a hit), never an exception."""
    o = np.array([[np.nan, 0, -5]], np.float32)
    d = np.array([[0, 0, 1]], np.float32)
    h = intersect_sphere(o, d, np.float32(np.inf), np.float32(1), variant=variant)
    assert h.hit.dtype == np.bool_
    assert not h.hit[0] or np.isnan(h.t[0])


def test_random_transform_is_affine_and_invertible():
    rng = np.random.default_rng(3)
    otw = random_transform(rng, FLOAT64)
    assert np.array_equal(otw.m[3], [0, 0, 0, 1])
    assert np.allclose(otw.m @ otw.m_inv, np.eye(4), atol=1e-6 * np.abs(otw.m).max())


@pytest.mark.parametrize("prec", PRECS, ids=str)
@pytest.mark.parametrize("variant", VARIANTS)
def test_row_wise_transform_is_one_call_per_ray(prec, variant):
    """A row-wise object_from_world gives every field bit for bit as one call per ray with
    that ray's transform (placed, turned and scaled spheres, partial, hit and missed)."""
    rng = np.random.default_rng(7)
    n = 12
    # Placed, turned and scaled spheres (well conditioned: the rays below mostly hit).
    ts = [
        translate((rng.normal(size=3) * 100).astype(prec.dtype))
        @ rotate(float(rng.uniform(-180, 180)), rng.normal(size=3).astype(prec.dtype))
        @ scale(rng.uniform(0.5, 2, 3).astype(prec.dtype))
        for _ in range(n)
    ]
    rows = Transform(np.stack([t.m for t in ts]), np.stack([t.m_inv for t in ts]), prec=prec)
    r = np.abs(rng.normal(size=n)).astype(prec.dtype) + prec.type(0.5)
    # Rays aimed at each sphere in its object space, carried to world space.
    o_obj = np.stack([rng.normal(size=n) * 0.3, rng.normal(size=n) * 0.3, -5 * r], axis=1)
    d_obj = np.stack([rng.normal(size=n) * 0.05, rng.normal(size=n) * 0.05, np.ones(n)], axis=1)
    o = rows.inverse().apply_point(o_obj.astype(prec.dtype))
    d = rows.inverse().apply_vector(d_obj.astype(prec.dtype))
    tmax = np.full(n, np.inf, prec.dtype)
    kw = dict(z_min=-r * prec.type(0.5), phi_max=270.0, variant=variant, prec=prec)
    together = intersect_sphere(o, d, tmax, r, object_from_world=rows, **kw)
    for k, t in enumerate(ts):
        one = {"z_min": kw["z_min"][k : k + 1]}
        alone = intersect_sphere(
            o[k : k + 1],
            d[k : k + 1],
            tmax[k : k + 1],
            r[k : k + 1],
            object_from_world=t,
            **{**kw, **one},
        )
        for f in ("hit", "t", "t_low", "t_high", "t_offset", "root", "p", "p_error", "normal"):
            a, b = getattr(together, f)[k : k + 1], getattr(alone, f)
            assert a.dtype == b.dtype and a.tobytes() == b.tobytes(), (f, k)
    assert together.hit.sum() >= n // 2
    with pytest.raises(InvalidArgument, match="one matrix per ray"):
        intersect_sphere(o[:3], d[:3], tmax[:3], r[:3], object_from_world=rows, prec=prec)
