"""pbrt-v4 Interval semantics (pbrt-robustness.md section 3.3), both precisions."""

from __future__ import annotations

import numpy as np
import pytest

from robustray import FLOAT32, FLOAT64, InvalidArgument, PrecisionMismatch
from robustray import interval as iv
from robustray.interval import Interval

PRECS = [FLOAT32, FLOAT64]


def up(x):
    return np.nextafter(x, type(x)(np.inf))


def dn(x):
    return np.nextafter(x, type(x)(-np.inf))


@pytest.mark.parametrize("prec", PRECS, ids=str)
def test_constructor_orders_and_point(prec):
    t = prec.type
    i = Interval(t(3), t(-1))
    assert (i.low, i.high) == (-1, 3) and i.low.dtype == prec.dtype
    p = Interval(t(2))
    assert p.exactly(t(2)) and p.width() == 0
    e = Interval.from_value_and_error(t(1), t(0.5))
    assert e.low == dn(t(0.5)) and e.high == up(t(1.5))  # nudged even though exact
    assert Interval.from_value_and_error(t(1), t(0)).exactly(t(1))


@pytest.mark.parametrize("prec", PRECS, ids=str)
def test_arithmetic_nudges(prec):
    t = prec.type
    a, b = Interval(t(1), t(2)), Interval(t(3), t(4))
    s = a + b
    assert (s.low, s.high) == (dn(t(4)), up(t(6)))
    d = a - b
    assert (d.low, d.high) == (dn(t(-3)), up(t(-1)))
    m = a * b
    assert (m.low, m.high) == (dn(t(3)), up(t(8)))
    q = a / b
    assert (q.low, q.high) == (dn(t(0.25)), up(t(2) / t(3)))
    for r in (s, d, m, q):
        assert r.low.dtype == prec.dtype and r.high.dtype == prec.dtype


@pytest.mark.parametrize("prec", PRECS, ids=str)
def test_scalar_shortcuts(prec):
    t = prec.type
    a = Interval(t(1), t(2))
    z = t(0) * a
    tiny = np.finfo(prec.dtype).smallest_subnormal
    assert (z.low, z.high) == (-tiny, tiny)
    n = t(-2) * a
    assert (n.low, n.high) == (dn(t(-4)), up(t(-2)))
    inf = a / t(0)
    assert (inf.low, inf.high) == (-np.inf, np.inf)
    touch = t(1) / Interval(t(0), t(1))  # InRange(0, i) is inclusive
    assert (touch.low, touch.high) == (-np.inf, np.inf)
    assert ((a / Interval(t(0), t(1))).low, (a / Interval(t(0), t(1))).high) == (-np.inf, np.inf)
    r = t(1) / Interval(t(2), t(4))
    assert (r.low, r.high) == (dn(t(0.25)), up(t(0.5)))
    p = t(1) + a
    assert (p.low, p.high) == (dn(t(2)), up(t(3)))


@pytest.mark.parametrize("prec", PRECS, ids=str)
def test_sqr_sqrt_abs_mulpow2(prec):
    t = prec.type
    s = iv.sqr(Interval(t(-1), t(3)))
    assert (s.low, s.high) == (0, up(t(9)))
    s2 = iv.sqr(Interval(t(-3), t(-2)))
    assert (s2.low, s2.high) == (dn(t(4)), up(t(9)))
    r = iv.sqrt(Interval(t(-1), t(4)))
    assert r.low == 0 and r.high == up(t(2))  # max(0, dn(NaN)) = 0
    a = abs(Interval(t(-3), t(2)))
    assert (a.low, a.high) == (0, 3)
    a2 = abs(Interval(t(-3), t(-2)))
    assert (a2.low, a2.high) == (2, 3)
    m = iv.mul_pow2(t(-0.5), Interval(t(1), t(3)))
    assert (m.low, m.high) == (-1.5, -0.5)  # exact, no nudge
    with pytest.raises(InvalidArgument, match="power of two"):
        iv.mul_pow2(t(3), Interval(t(1)))


@pytest.mark.parametrize("prec", PRECS, ids=str)
def test_midpoint_width_comparisons(prec):
    t = prec.type
    a = Interval(t(1), t(2))
    assert a.midpoint() == 1.5 and a.midpoint().dtype == prec.dtype
    assert a.width() == 1 and float(a) == 1.5
    assert a.certainly_lt(t(3)) and not a.certainly_lt(t(2)) and a.possibly_lt(t(1.5))
    assert a.certainly_le(t(2)) and a.certainly_gt(t(0)) and a.possibly_ge(t(2))
    assert a.possibly_eq(Interval(t(2), t(5))) and not a.certainly_eq(t(1))
    assert Interval(t(1)).certainly_eq(t(1))
    assert a.excludes(t(3)) and not a.excludes(t(1))  # pbrt operator!= (not the negation of ==)
    assert not a.exactly(t(1.5))
    assert iv.in_range(t(1), a) and not iv.in_range(t(2.5), a)
    big = Interval(t(-np.inf), t(np.inf))
    with np.errstate(invalid="ignore"):
        assert np.isnan(big.midpoint())


@pytest.mark.parametrize("prec", PRECS, ids=str)
def test_dop_tie_rule_and_nudge(prec):
    t = prec.type
    a, b = Interval(t(2)), Interval(t(3))
    c, d = Interval(t(1)), Interval(t(5))
    r = iv.difference_of_products(a, b, c, d)
    assert (r.low, r.high) == (dn(dn(t(1))), up(up(t(1))))  # 2-ulp nudge of the exact 1
    s = iv.sum_of_products(a, b, c, d)
    assert (s.low, s.high) == (dn(dn(t(11))), up(up(t(11))))


@pytest.mark.parametrize("prec", PRECS, ids=str)
def test_fma_and_sum_squares(prec):
    t = prec.type
    f = iv.fma(Interval(t(-1), t(2)), Interval(t(3)), Interval(t(1)))
    assert (f.low, f.high) == (dn(t(-2)), up(t(7)))
    ss = iv.sum_squares(Interval(t(-1), t(2)), Interval(t(3)))
    # FMA(I, I, Sqr(3)): Sqr gives [dn(9), up(9)]; the cross pair (-1)(2) sets the low.
    assert ss.high == up(t(4) + up(t(9))) and ss.low == dn(t(-2) + dn(t(9)))
    clamp = iv.sum_squares(Interval(t(-3), t(2)), Interval(t(1)))
    assert clamp.low == 0  # FMA's low fma(-3, 2, dn(1)) < 0 is clamped to 0


@pytest.mark.parametrize("prec", PRECS, ids=str)
def test_quadratic(prec):
    t = prec.type
    ok, t0, t1 = iv.quadratic(Interval(t(1)), Interval(t(-3)), Interval(t(2)))
    assert ok and t0.low <= 1 <= t0.high and t1.low <= 2 <= t1.high
    assert t0.low.dtype == prec.dtype
    ok, *_ = iv.quadratic(Interval(t(1)), Interval(t(0)), Interval(t(1)))
    assert not ok
    okv, v0, v1 = iv.quadratic(
        Interval(np.array([1, 1], prec.dtype)),
        Interval(np.array([-3, 0], prec.dtype)),
        Interval(np.array([2, 1], prec.dtype)),
    )
    assert okv.tolist() == [True, False] and v0.low.shape == (2,)


def test_vectorised_shapes_and_errors():
    a = Interval(np.zeros(3, np.float32), np.ones(3, np.float32))
    assert (a * a).low.shape == (3,)
    with pytest.raises(PrecisionMismatch, match="float64 Interval"):
        a + Interval(np.zeros(3))
    with pytest.raises(PrecisionMismatch, match="high has dtype float64"):
        Interval(np.zeros(3, np.float32), np.ones(3))
    with pytest.raises(PrecisionMismatch, match="low="):
        Interval(np.arange(3))
    with pytest.raises(InvalidArgument, match="do not broadcast"):
        Interval(np.zeros(3, np.float32), np.ones(2, np.float32))
    with pytest.raises(InvalidArgument, match="must be a robustray.interval.Interval"):
        iv.sqr(np.float32(1))
    with pytest.raises(InvalidArgument, match="other="):
        a + [1.0]
