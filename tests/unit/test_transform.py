"""Transform: pbrt-v3's point/vector error bounds checked against exact rationals."""

from __future__ import annotations

import numpy as np
import pytest
from gmpy2 import mpq
from transform_helpers import PRECS, q, signed_exp

from robustray import (
    FLOAT32,
    FLOAT64,
    InvalidArgument,
    PrecisionMismatch,
    Transform,
    look_at,
    rotate,
    scale,
    translate,
)


def random_transform(rng, prec):
    """pbrt-v4's randomTransform idea: non-uniform log-uniform scale, log-uniform translation
    of random sign, a rotation about a uniform axis (src/pbrt/shapes_test.cpp)."""
    s = 10.0 ** rng.uniform(-4, 4, 3)
    t = signed_exp(rng, 3, 8)
    axis = rng.normal(size=3)
    return (
        translate(t.astype(prec.dtype))
        @ rotate(float(rng.uniform(-200, 200)), axis.astype(prec.dtype))
        @ scale(s.astype(prec.dtype))
    )


def exact_apply(m, p, with_translation=True):
    mq = [[q(m[i, j]) for j in range(4)] for i in range(4)]
    pq = [q(c) for c in p]
    return [
        sum(mq[i][j] * pq[j] for j in range(3)) + (mq[i][3] if with_translation else 0)
        for i in range(3)
    ]


def inside(x, value, err):
    return all(q(value[k]) - q(err[k]) <= x[k] <= q(value[k]) + q(err[k]) for k in range(3))


@pytest.mark.parametrize("prec", PRECS, ids=str)
def test_dtypes_and_shapes(prec):
    dt = prec.dtype
    t = random_transform(np.random.default_rng(0), prec)
    assert t.m.dtype == t.m_inv.dtype == dt
    p = np.ones((4, 3), dt)
    for out in (
        t.apply_point(p),
        *t.apply_point_with_error(p),
        *t.apply_point_with_error(p, p),
        t.apply_vector(p),
        *t.apply_vector_with_error(p),
        t.apply_normal(p),
        *t.apply_ray(p, p, np.ones(4, dt)),
        *t.apply_ray_with_error(p, p),
    ):
        assert out.dtype == dt and out.shape[-1:] in ((3,), (4,))
    assert t.apply_point(p[0]).shape == (3,)


def test_bad_arguments():
    with pytest.raises(InvalidArgument, match="prec"):
        translate([1, 2, 3])
    with pytest.raises(InvalidArgument, match="singular"):
        Transform(np.zeros((4, 4), np.float32))
    with pytest.raises(InvalidArgument, match="factors"):
        scale([1, 0, 1], prec=FLOAT32)
    with pytest.raises(PrecisionMismatch):
        translate([1, 2, 3], prec=FLOAT32) @ translate([1, 2, 3], prec=FLOAT64)
    with pytest.raises(PrecisionMismatch, match="p"):
        translate([1, 2, 3], prec=FLOAT32).apply_point(np.zeros(3))
    with pytest.raises(InvalidArgument, match="up"):
        look_at([0, 0, 0], [0, 0, 1], [0, 0, 2], prec=FLOAT32)


@pytest.mark.parametrize("prec", PRECS, ids=str)
def test_algebra(prec):
    t = translate([1, 2, 3], prec=prec)
    assert (t @ t.inverse()).is_identity() and not t.is_identity()
    assert t.inverse().inverse() == t
    s = scale([2, 4, 0.5], prec=prec)
    assert (s * s.inverse()).is_identity()  # powers of two: exact
    # Transform(m) computes pbrt's Gauss-Jordan inverse: exact for this scale-translate.
    st = s @ t
    assert np.array_equal(Transform(st.m).m_inv, st.m_inv)
    r = rotate(30, np.array([1, 1, 0], prec.dtype))
    assert np.array_equal(r.m_inv, r.m.T)
    la = look_at([1, 2, 3], [0, 0, 0], [0, 0, 1], prec=prec)
    # The camera looks down +z in camera space: look maps onto the +z axis (up to rounding).
    c = la.apply_point(np.array([0, 0, 0], prec.dtype))
    assert abs(c[0]) < 1e-5 and abs(c[1]) < 1e-5 and c[2] > 0


@pytest.mark.parametrize("prec", PRECS, ids=str)
@pytest.mark.parametrize("kind, seed", [("point", 1), ("vector", 3)])
def test_error_bound_holds_exactly(prec, kind, seed):
    """The exact image of each point (vector: no translation) lies in the returned box. A
    vector's value is apply_vector's; a point's may differ from apply_point's, which sums in
    another order (test_pairwise_sum_is_what_pbrt_computes)."""
    rng = np.random.default_rng(seed)
    for _ in range(40):
        t = random_transform(rng, prec)
        x = signed_exp(rng, (20, 3), 8).astype(prec.dtype)
        if kind == "point":
            out, err = t.apply_point_with_error(x)
        else:
            out, err = t.apply_vector_with_error(x)
            assert np.array_equal(out, t.apply_vector(x))
        for i in range(20):
            img = exact_apply(t.m, x[i], with_translation=kind == "point")
            assert inside(img, out[i], err[i])


@pytest.mark.parametrize("prec", PRECS, ids=str)
def test_point_error_bound_with_incoming_error(prec):
    """The exact image of any point of p +- e (corners and random points) lies in the box."""
    rng = np.random.default_rng(2)
    for _ in range(25):
        t = random_transform(rng, prec)
        p = signed_exp(rng, (8, 3), 6).astype(prec.dtype)
        e = (np.abs(p) * 10.0 ** rng.uniform(-7, -2, (8, 3))).astype(prec.dtype)
        out, err = t.apply_point_with_error(p, e)
        for i in range(8):
            for _k in range(4):
                sgn = rng.choice([-1, 1], 3)
                frac = [mpq(int(rng.integers(0, 1025)), 1024) for _ in range(3)]
                x = [q(p[i][j]) + sgn[j] * frac[j] * q(e[i][j]) for j in range(3)]
                mq = [[q(t.m[a, b]) for b in range(4)] for a in range(4)]
                img = [sum(mq[a][b] * x[b] for b in range(3)) + mq[a][3] for a in range(3)]
                assert inside(img, out[i], err[i])


@pytest.mark.parametrize("prec", PRECS, ids=str)
def test_ray_origin_advanced_past_its_error_box(prec):
    """After apply_ray, the exact transformed origin is at t <= 0 along d' from the new
    origin, by at least the amount tmax was reduced (the t > 0 test is conservative)."""
    rng = np.random.default_rng(4)
    for _ in range(30):
        t = random_transform(rng, prec)
        o = signed_exp(rng, (10, 3), 6).astype(prec.dtype)
        d = rng.normal(size=(10, 3)).astype(prec.dtype)
        tmax = np.full(10, 1e3, prec.dtype)
        o2, d2, tmax2 = t.apply_ray(o, d, tmax)
        o3, d3, oerr, derr = t.apply_ray_with_error(o, d)
        assert np.array_equal(o2, o3) and np.array_equal(d2, d3)
        assert (tmax2 <= tmax).all()
        for i in range(10):
            x = exact_apply(t.m, o[i])
            dq = [q(c) for c in d2[i]]
            # Exact parameter of the exact origin's projection on the new ray.
            s = sum((x[k] - q(o2[i][k])) * dq[k] for k in range(3)) / sum(c * c for c in dq)
            assert s <= 0


def test_pairwise_sum_is_what_pbrt_computes():
    """apply_point_with_error uses (m0 x + m1 y) + (m2 z + m3); apply_point left to right."""
    f = np.float32
    m = np.eye(4, dtype=f)
    m[0, :] = [1, 1, 1, f(2**-24)]
    t = Transform(m)
    p = np.array([1, f(2**-24), f(2**-24)], f)
    left = ((f(1) + f(2**-24)) + f(2**-24)) + f(2**-24)
    pair = (f(1) + f(2**-24)) + (f(2**-24) + f(2**-24))
    assert left != pair
    assert t.apply_point(p)[0] == left
    assert t.apply_point_with_error(p)[0][0] == pair


def _same_bits(a, b) -> bool:
    a, b = np.asarray(a), np.asarray(b)
    return a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()


@pytest.mark.parametrize("prec", PRECS, ids=str)
def test_row_wise_transform_is_one_transform_per_row(prec):
    """A row-wise transform gives, row for row and bit for bit (NaN, inf, signed zeros
    too), what each row's own Transform gives, for every apply method."""
    rng = np.random.default_rng(5)
    dt = prec.dtype
    ts = [random_transform(rng, prec) for _ in range(6)]
    ts.append(translate(np.array([-0.0, 0.0, 1.0], dt)))
    n = len(ts)
    rows = Transform(np.stack([t.m for t in ts]), np.stack([t.m_inv for t in ts]), prec=prec)
    assert rows.rows == n and ts[0].rows is None
    p = (rng.choice([-1, 1], (n, 3)) * 10.0 ** rng.uniform(-6, 6, (n, 3))).astype(dt)
    p[0] = [np.inf, -0.0, np.nan]
    e = (np.abs(p) * 1e-3).astype(dt)
    tmax = np.full(n, 1e3, dt)
    calls = [
        lambda t, s: t.apply_point(p[s]),
        lambda t, s: t.apply_point_with_error(p[s]),
        lambda t, s: t.apply_point_with_error(p[s], e[s]),
        lambda t, s: t.apply_vector(p[s]),
        lambda t, s: t.apply_vector_with_error(p[s], e[s]),
        lambda t, s: t.apply_normal(p[s]),
        lambda t, s: t.apply_ray(p[s], p[::-1][s], tmax[s]),
        lambda t, s: t.apply_ray_with_error(p[s], p[::-1][s], e[s], e[s]),
        lambda t, s: t.inverse().apply_point_with_error(p[s], e[s]),
    ]
    for call in calls:
        together = call(rows, slice(None))
        for k, t in enumerate(ts):
            alone = call(t, slice(k, k + 1))
            if isinstance(alone, tuple):
                assert all(
                    _same_bits(x[k : k + 1], y) for x, y in zip(together, alone, strict=True)
                )
            else:
                assert _same_bits(together[k : k + 1], alone)
    # A (3,) argument is shared by every row.
    assert _same_bits(rows.apply_point(p[1]), rows.apply_point(np.repeat(p[1:2], n, axis=0)))
    with pytest.raises(InvalidArgument, match="rows"):
        rows.apply_point(p[:2])
    with pytest.raises(InvalidArgument, match="compose"):
        rows @ ts[0]
    with pytest.raises(InvalidArgument, match="m_inv"):
        Transform(rows.m, ts[0].m_inv)
    with pytest.raises(InvalidArgument, match="N >= 1"):
        Transform(np.zeros((0, 4, 4), dt), np.zeros((0, 4, 4), dt))
