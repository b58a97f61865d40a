"""robustray.transform.compose: pbrt-v3 and pbrt-v4 matrix products, checked exactly."""

from __future__ import annotations

import numpy as np
import pytest
from gmpy2 import mpq
from transform_helpers import PRECS, q, signed_exp

from robustray import (
    InvalidArgument,
    PrecisionMismatch,
    Transform,
    rotate,
    scale,
    translate,
)
from robustray.transform import compose


def random_factors(rng, prec):
    dt = prec.dtype
    s = (10.0 ** rng.uniform(-4, 4, 3)).astype(dt)
    t = signed_exp(rng, 3, 8).astype(dt)
    axis = rng.normal(size=3).astype(dt)
    return [scale(s), translate(t), rotate(float(rng.uniform(-200, 200)), axis)]


def random_matrices(rng, prec, n):
    """Dense affine 4x4 pairs with entries of mixed signs and magnitudes (cancellation)."""
    out = []
    for _ in range(n):
        a, b = (np.eye(4, dtype=prec.dtype) for _ in range(2))
        for m in (a, b):
            m[:3, :] = signed_exp(rng, (3, 4), 3)
        out.append((Transform(a, a, prec=prec), Transform(b, b, prec=prec)))
    return out


def exact_product(a, b):
    aq = [[q(x) for x in row] for row in a]
    bq = [[q(x) for x in row] for row in b]
    return [[sum(aq[i][k] * bq[k][j] for k in range(4)) for j in range(4)] for i in range(4)]


def abs_product(a, b):
    return [
        [sum(abs(q(a[i, k]) * q(b[k, j])) for k in range(4)) for j in range(4)] for i in range(4)
    ]


@pytest.mark.parametrize("prec", PRECS, ids=str)
def test_v3_is_the_matmul_operator(prec):
    rng = np.random.default_rng(1)
    for a, b in random_matrices(rng, prec, 20):
        c = compose(a, b, variant="v3")
        d = a @ b
        assert c.m.dtype == c.m_inv.dtype == prec.dtype
        assert np.array_equal(c.m, d.m) and np.array_equal(c.m_inv, d.m_inv)


@pytest.mark.parametrize("prec", PRECS, ids=str)
def test_entries_within_their_bounds_exactly(prec):
    """v3: |entry - exact| <= gamma(4) sum|a b|; v4 (InnerProduct):
    <= u |exact| + gamma(4)^2 sum|a b|. Also the inverse pair (b.mInv a.mInv)."""
    rng = np.random.default_rng(2)
    u, g4 = q(prec.unit_roundoff), q(prec.gamma(4))
    for a, b in random_matrices(rng, prec, 30):
        for variant in ("v3", "v4"):
            c = compose(a, b, variant=variant)
            assert c.m.dtype == c.m_inv.dtype == prec.dtype
            for got, x, y in ((c.m, a.m, b.m), (c.m_inv, b.m_inv, a.m_inv)):
                ex, ab = exact_product(x, y), abs_product(x, y)
                for i in range(4):
                    for j in range(4):
                        err = abs(q(got[i, j]) - ex[i][j])
                        if variant == "v3":
                            bound = g4 * ab[i][j]
                        else:
                            bound = u * abs(ex[i][j]) + g4 * g4 * ab[i][j]
                        assert err <= bound, (variant, i, j)


@pytest.mark.parametrize("prec", PRECS, ids=str)
def test_v4_is_more_accurate_than_v3(prec):
    """InnerProduct entries are nearer the exact product than pbrt-v3's plain sums on
    cancelling dense matrices (and differ from them): the variant is really applied."""
    rng = np.random.default_rng(3)
    err3 = err4 = mpq(0)
    differ = 0
    for a, b in random_matrices(rng, prec, 30):
        c3, c4 = compose(a, b, variant="v3"), compose(a, b, variant="v4")
        ex = exact_product(a.m, b.m)
        differ += int((c3.m != c4.m).sum())
        for i in range(3):
            for j in range(4):
                err3 += abs(q(c3.m[i, j]) - ex[i][j])
                err4 += abs(q(c4.m[i, j]) - ex[i][j])
    assert differ > 0
    assert err4 < err3


@pytest.mark.parametrize("prec", PRECS, ids=str)
def test_v4_on_pbrt_factors_is_single_products(prec):
    """pbrt-v4's randomTransform S T R: every entry of the matrix is one rounded product
    s_i R_ij or s_i t_i, so both variants agree on it bit for bit (only the inverse's
    translation column, -R^T t, is a true sum)."""
    rng = np.random.default_rng(4)
    for _ in range(10):
        s, t, r = random_factors(rng, prec)
        eye = np.eye(4, dtype=prec.dtype)
        outs = {}
        for variant in ("v3", "v4"):
            out = Transform(eye, eye, prec=prec)
            for f in (s, t, r):
                out = compose(out, f, variant=variant)
            outs[variant] = out
        sv, tv = np.diag(s.m)[:3], t.m[:3, 3]
        with np.errstate(all="ignore"):
            assert np.array_equal(outs["v4"].m[:3, :3], sv[:, None] * r.m[:3, :3])
            assert np.array_equal(outs["v4"].m[:3, 3], sv * tv)
        assert np.array_equal(outs["v3"].m, outs["v4"].m)


def test_bad_arguments():
    a = translate(np.ones(3, np.float32))
    b = translate(np.ones(3, np.float64))
    with pytest.raises(PrecisionMismatch, match="float32 transform with a float64"):
        compose(a, b)
    with pytest.raises(InvalidArgument, match="variant='v5' must be one of"):
        compose(a, a, variant="v5")
    with pytest.raises(InvalidArgument, match="must both be robustray Transforms"):
        compose(a, np.eye(4, dtype=np.float32))
