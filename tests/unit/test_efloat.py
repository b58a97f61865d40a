"""pbrt-v3 EFloat and Quadratic(EFloat) semantics (src/core/efloat.h), both precisions."""

from __future__ import annotations

import numpy as np
import pytest

from robustray import FLOAT32, FLOAT64, InvalidArgument, PrecisionMismatch
from robustray import next_float_down as dn
from robustray import next_float_up as up
from robustray.efloat import EFloat, quadratic

PRECS = [FLOAT32, FLOAT64]


@pytest.mark.parametrize("prec", PRECS, ids=str)
def test_construction(prec):
    t = prec.type
    e = EFloat(t(1))
    assert e.low == e.high == e.v == 1 and e.v.dtype == prec.dtype
    e = EFloat(t(1), t(0.5))
    assert (e.low, e.high) == (dn(t(0.5)), up(t(1.5)))


@pytest.mark.parametrize("prec", PRECS, ids=str)
def test_ops_table(prec):
    t = prec.type
    a, b = EFloat(t(1), t(0.5)), EFloat(t(4))
    s = a + b
    assert s.v == 5 and (s.low, s.high) == (dn(a.low + t(4)), up(a.high + t(4)))
    d = a - b
    assert (d.low, d.high) == (dn(a.low - t(4)), up(a.high - t(4)))
    m = a * b
    assert (m.low, m.high) == (dn(a.low * t(4)), up(a.high * t(4)))
    two = EFloat(t(2)) * 2  # scalar promoted to an exact EFloat: widens 1 ulp each side
    assert (two.low, two.high) == (dn(t(4)), up(t(4)))
    n = -a
    assert (n.low, n.high, n.v) == (-a.high, -a.low, -1)
    for r in (s, d, m, n):
        assert r.v.dtype == r.low.dtype == r.high.dtype == prec.dtype


@pytest.mark.parametrize("prec", PRECS, ids=str)
def test_division_strict_straddle(prec):
    t = prec.type
    one = EFloat(t(1))
    straddle = one / EFloat(t(0), t(1))  # [-1+, 1+]: strictly straddles 0
    assert (straddle.low, straddle.high) == (-np.inf, np.inf)
    touch = one / EFloat._raw(t(0.5), t(0), t(1), prec)  # touches 0: IEEE endpoints
    assert touch.high == np.inf and touch.low == dn(t(1))
    zero_over_touch = EFloat._raw(t(0), t(0), t(1), prec) / EFloat._raw(t(1), t(0), t(1), prec)
    assert np.isnan(zero_over_touch.low)  # 0/0 endpoint: NaN, faithful to pbrt


@pytest.mark.parametrize("prec", PRECS, ids=str)
def test_sqrt_abs_abs_error(prec):
    t = prec.type
    r = EFloat._raw(t(1), t(-1), t(4), prec).sqrt()
    assert np.isnan(r.low) and r.high == up(t(2))
    a = abs(EFloat._raw(t(-1), t(-3), t(2), prec))
    assert (a.v, a.low, a.high) == (1, 0, 3)
    a2 = abs(EFloat._raw(t(-2), t(-3), t(-1), prec))
    assert (a2.v, a2.low, a2.high) == (2, 1, 3)
    e = EFloat._raw(t(1), t(0.5), t(3), prec)
    assert e.get_absolute_error() == up(t(2))  # max(|3-1|, |1-0.5|), not high - low = 2.5
    assert float(e) == 1 and e.lower_bound() == 0.5 and e.upper_bound() == 3


@pytest.mark.parametrize("prec", PRECS, ids=str)
def test_quadratic(prec):
    t = prec.type
    ok, t0, t1 = quadratic(EFloat(t(1)), EFloat(t(-3)), EFloat(t(2)))
    assert ok and t0.v == 1 and t1.v == 2
    assert t0.low <= 1 <= t0.high and t1.low <= 2 <= t1.high
    assert t0.v.dtype == prec.dtype and t0.low.dtype == prec.dtype
    ok, *_ = quadratic(EFloat(t(1)), EFloat(t(0)), EFloat(t(1)))
    assert not ok
    okv, v0, _ = quadratic(
        EFloat(np.array([1, 1], prec.dtype)),
        EFloat(np.array([-3, 0], prec.dtype)),
        EFloat(np.array([2, 1], prec.dtype)),
    )
    assert okv.tolist() == [True, False] and v0.v.shape == (2,)


def test_errors():
    a = EFloat(np.float32([1, 2]))
    with pytest.raises(PrecisionMismatch, match="float64 EFloat"):
        a + EFloat(np.float64(1))
    with pytest.raises(PrecisionMismatch, match="err has dtype float64"):
        EFloat(np.float32(1), np.float64(0.1))
    with pytest.raises(PrecisionMismatch, match="v="):
        EFloat(np.arange(2))
    with pytest.raises(InvalidArgument, match="must be a robustray.efloat.EFloat"):
        quadratic(1.0, a, a)
    # A negative error would make an empty enclosure (pbrt only CHECKs it in debug builds).
    with pytest.raises(InvalidArgument, match=r"err=.* must be >= 0"):
        EFloat(np.float64(1), np.float64(-1))
    with pytest.raises(InvalidArgument, match=r"err=.* must be >= 0"):
        EFloat(np.float32([1, 2]), np.float32([0.5, -0.5]))
