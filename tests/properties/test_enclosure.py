"""Enclosure properties of every EFloat and Interval operation (property ids efloat.enclosure,
interval.enclosure): the exact result of exactly representable inputs chosen anywhere in the
operand intervals (endpoints most of the time) lies inside the computed result, checked with
Fractions. Hypothesis drives single cases; numpy batches give volume."""

from __future__ import annotations

from fractions import Fraction

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from robustray import FLOAT32, FLOAT64
from robustray import interval as iv
from robustray.efloat import EFloat
from robustray.interval import Interval
from tests.exact import exact, in_interval

PRECS = [FLOAT32, FLOAT64]


def _floats(prec, lo_exp, hi_exp):
    t = prec.type

    @st.composite
    def one(draw):
        kind = draw(st.sampled_from(["normal", "normal", "normal", "tiny", "zero"]))
        sign = draw(st.sampled_from([-1.0, 1.0]))
        if kind == "zero":
            return t(0.0) * t(sign)
        if kind == "tiny":
            k = draw(st.integers(1, 50))
            return t(sign) * t(k) * np.finfo(prec.dtype).smallest_subnormal
        m = draw(st.floats(1.0, 2.0, exclude_max=True))
        e = draw(st.integers(lo_exp, hi_exp))
        return t(sign * m * 2.0**e)

    return one()


@st.composite
def intervals(draw, prec, lo_exp=-20, hi_exp=20):
    """(Interval, [picks]) where picks are exact floats inside it, biased to endpoints."""
    t = prec.type
    a = draw(_floats(prec, lo_exp, hi_exp))
    shape = draw(st.sampled_from(["point", "ulps", "wide", "straddle"]))
    if shape == "point":
        b = a
    elif shape == "ulps":
        b = a
        for _ in range(draw(st.integers(1, 4))):
            b = np.nextafter(b, t(np.inf))
    elif shape == "wide":
        b = draw(_floats(prec, lo_exp, hi_exp))
    else:
        b = t(abs(float(a))) if a != 0 else t(1)
        a = -t(abs(float(draw(_floats(prec, lo_exp, hi_exp)))))
    i = Interval(a, b)
    picks = []
    for _ in range(3):
        kind = draw(st.sampled_from(["lo", "hi", "lo", "hi", "mid"]))
        if kind == "lo":
            picks.append(i.low)
        elif kind == "hi":
            picks.append(i.high)
        else:
            f = draw(st.floats(0, 1))
            with np.errstate(all="ignore"):
                m = t(float(i.low) + f * (float(i.high) - float(i.low)))
            picks.append(min(max(m, i.low), i.high))
    return i, picks


def _ex(x):
    return exact(x)


def _ops2(prec):
    return {
        "add": (lambda a, b: a + b, lambda x, y: x + y),
        "sub": (lambda a, b: a - b, lambda x, y: x - y),
        "mul": (lambda a, b: a * b, lambda x, y: x * y),
        "div": (lambda a, b: a / b, lambda x, y: None if y == 0 else x / y),
    }


def _finite(*xs):
    return all(np.isfinite(x) for x in xs)


def _check(result_low, result_high, q):
    if q is None:
        return
    assert in_interval(q, result_low, result_high), (float(result_low), float(result_high), q)


@pytest.mark.parametrize("prec", PRECS, ids=str)
@pytest.mark.parametrize("op", ["add", "sub", "mul", "div"])
@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_interval_binary_ops(prec, op, data):
    (a, pa), (b, pb) = data.draw(intervals(prec)), data.draw(intervals(prec))
    f_iv, f_ex = _ops2(prec)[op]
    r = f_iv(a, b)
    assert r.low.dtype == prec.dtype and r.high.dtype == prec.dtype
    for x, y in zip(pa, pb, strict=True):
        _check(r.low, r.high, f_ex(_ex(x), _ex(y)))
    # Float operand on either side
    for x, y in zip(pa, pb, strict=True):
        r1 = f_iv(a, y)
        _check(r1.low, r1.high, f_ex(_ex(x), _ex(y)))
        r2 = f_iv(x, b)
        _check(r2.low, r2.high, f_ex(_ex(x), _ex(y)))


@pytest.mark.parametrize("prec", PRECS, ids=str)
@settings(max_examples=200, deadline=None)
@given(data=st.data())
def test_interval_unary_ops(prec, data):
    a, pa = data.draw(intervals(prec))
    for r, f in (
        (-a, lambda x: -x),
        (abs(a), abs),
        (iv.sqr(a), lambda x: x * x),
        (iv.mul_pow2(prec.type(4), a), lambda x: 4 * x),
        (iv.mul_pow2(prec.type(-0.5), a), lambda x: -x / 2),
    ):
        assert r.low.dtype == prec.dtype
        for x in pa:
            q = f(_ex(x))
            if r is not None and abs(q) >= exact(np.finfo(prec.dtype).tiny) or q == 0:
                _check(r.low, r.high, q)
    s = iv.sqrt(a)
    for x in pa:
        if x >= 0:
            # sqrt(x) in [lo, hi]  <=>  lo <= 0 or lo^2 <= x, and x <= hi^2 (hi >= 0)
            lo, hi = s.low, s.high
            assert lo <= 0 or _ex(lo) ** 2 <= _ex(x)
            assert np.isposinf(hi) or (hi >= 0 and _ex(x) <= _ex(hi) ** 2)


@pytest.mark.parametrize("prec", PRECS, ids=str)
@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_interval_fma_sum_squares_conservative_dop(prec, data):
    (a, pa), (b, pb), (c, pc), (d, pd) = (data.draw(intervals(prec, -12, 12)) for _ in range(4))
    r = iv.fma(a, b, c)
    ss = iv.sum_squares(a, b, c)
    dop = iv.difference_of_products_conservative(a, b, c, d)
    sop = iv.sum_of_products_conservative(a, b, c, d)
    for x, y, z, w in zip(pa, pb, pc, pd, strict=True):
        X, Y, Z, W = map(_ex, (x, y, z, w))
        _check(r.low, r.high, X * Y + Z)
        _check(ss.low, ss.high, X * X + Y * Y + Z * Z)
        _check(dop.low, dop.high, X * Y - Z * W)
        _check(sop.low, sop.high, X * Y + Z * W)


@pytest.mark.parametrize("prec", PRECS, ids=str)
@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_efloat_ops(prec, data):
    (a, pa), (b, pb) = data.draw(intervals(prec)), data.draw(intervals(prec))
    ea = EFloat._raw(a.low, a.low, a.high, prec)
    eb = EFloat._raw(b.high, b.low, b.high, prec)
    for name, (_, f) in _ops2(prec).items():
        if name == "div" and b.low <= 0 <= b.high:
            continue  # a divisor touching 0 gives IEEE endpoints (inf, or NaN for 0/0): pbrt's
            # documented strict-straddle quirk, pinned in tests/unit/test_efloat.py
        r = {"add": ea + eb, "sub": ea - eb, "mul": ea * eb, "div": ea / eb}[name]
        assert r.v.dtype == prec.dtype and r.low.dtype == prec.dtype
        for x, y in zip(pa, pb, strict=True):
            _check(r.low, r.high, f(_ex(x), _ex(y)))
    for r, f in ((-ea, lambda x: -x), (abs(ea), abs), (ea * 2, lambda x: 2 * x)):
        for x in pa:
            _check(r.low, r.high, f(_ex(x)))


@pytest.mark.parametrize("prec", PRECS, ids=str)
@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_interval_chains(prec, data):
    """((a + b) * c - a) / d: every intermediate encloses its exact counterpart."""
    (a, pa), (b, pb), (c, pc), (d, pd) = (data.draw(intervals(prec, -8, 8)) for _ in range(4))
    r = ((a + b) * c - a) / d
    for x, y, z, w in zip(pa, pb, pc, pd, strict=True):
        if w != 0:
            X, Y, Z, W = map(_ex, (x, y, z, w))
            _check(r.low, r.high, ((X + Y) * Z - X) / W)


# ---------------------------------------------------------------------------------------
# numpy batch: volume, and the pbrt-v4 Interval DifferenceOfProducts defect


def _near_tie_batch(dt, n, seed):
    """Mixed-sign A = [-x1, x2], B = [-y1, y2] with x2*y1 ~ x1*y2 (a near tie between the
    two negative products), and point C, D cancelling one of them exactly."""
    rng = np.random.default_rng(seed)
    x1, y1, y2 = (rng.uniform(1, 2, n).astype(dt) for _ in range(3))
    with np.errstate(all="ignore"):
        x2 = (x1.astype(np.float64) * y2 / y1).astype(dt)
    x2 = np.nextafter(x2, np.where(rng.random(n) < 0.5, dt(-np.inf), dt(np.inf)))
    sw = rng.random(n) < 0.5
    c = np.where(sw, x2, x1)
    d = np.where(sw, -y1, -y2)
    return Interval(-x1, x2), Interval(-y1, y2), Interval(c), Interval(d)


def _dop_violations(fn, a, b, c, d):
    r = fn(a, b, c, d)
    assert r.low.dtype == a.dtype
    bad = []
    for i in range(len(r.low)):
        ab = [_ex(x) * _ex(y) for x in (a.low[i], a.high[i]) for y in (b.low[i], b.high[i])]
        cd = [_ex(x) * _ex(y) for x in (c.low[i], c.high[i]) for y in (d.low[i], d.high[i])]
        if not (
            in_interval(min(ab) - max(cd), r.low[i], r.high[i])
            and in_interval(max(ab) - min(cd), r.low[i], r.high[i])
        ):
            bad.append(i)
    return bad


@pytest.mark.parametrize("prec", PRECS, ids=str)
def test_conservative_dop_batch(prec):
    batch = _near_tie_batch(prec.type, 3000, seed=1)
    assert _dop_violations(iv.difference_of_products_conservative, *batch) == []


@pytest.mark.parametrize("prec", PRECS, ids=str)
@pytest.mark.xfail(
    strict=True,
    reason="pbrt-v4 Interval DifferenceOfProducts picks endpoint "
    "pairs by rounded products: not an enclosure with mixed signs "
    "(docs/findings.md, Numeric core)",
)
def test_pbrt_dop_batch_is_enclosure(prec):
    batch = _near_tie_batch(prec.type, 3000, seed=1)
    assert _dop_violations(iv.difference_of_products, *batch) == []


@pytest.mark.xfail(
    strict=True,
    reason="pbrt-v4 Interval DifferenceOfProducts counterexample (docs/findings.md, Numeric core)",
)
def test_pbrt_dop_counterexample():
    f = np.float32
    h = float.fromhex
    a = Interval(f(h("-0x1.52b282p+0")), f(h("0x1.37e78cp+0")))
    b = Interval(f(h("-0x1.e0f858p+0")), f(h("0x1.baec3ap+0")))
    c = Interval(f(h("0x1.52b282p+0")))
    d = Interval(f(h("-0x1.baec3ap+0")))
    r = iv.difference_of_products(a, b, c, d)
    exact_low = min(_ex(x) * _ex(y) for x in (a.low, a.high) for y in (b.low, b.high)) - (
        _ex(c.low) * _ex(d.low)
    )
    assert in_interval(exact_low, r.low, r.high)


@pytest.mark.parametrize("prec", PRECS, ids=str)
def test_batch_mul_add_div_enclosure(prec):
    dt = prec.type
    rng = np.random.default_rng(9)
    n = 4000
    mid = (rng.uniform(-1, 1, (2, n)) * 10.0 ** rng.uniform(-6, 6, (2, n))).astype(dt)
    rad = (np.abs(mid) * rng.choice([0, 2**-20, 0.5, 3], (2, n))).astype(dt)
    A, B = Interval(mid[0] - rad[0], mid[0] + rad[0]), Interval(mid[1] - rad[1], mid[1] + rad[1])
    pick = rng.random((2, n)) < 0.5
    xa = np.where(pick[0], A.low, A.high)
    xb = np.where(pick[1], B.low, B.high)
    for r, f in (
        (A + B, lambda x, y: x + y),
        (A * B, lambda x, y: x * y),
        (A - B, lambda x, y: x - y),
        (A / B, lambda x, y: x / y if y else None),
    ):
        assert r.low.dtype == prec.dtype
        for i in range(0, n, 4):
            q = f(_ex(xa[i]), _ex(xb[i]))
            if q is not None:
                assert in_interval(q, r.low[i], r.high[i])


def test_efloat_quadratic_encloses_roots_of_exact_float32_coefficients():
    rng = np.random.default_rng(12)
    n = 500
    t0s, t1s = rng.uniform(-100, 100, n), rng.uniform(-100, 100, n)
    a = rng.uniform(0.5, 2, n).astype(np.float32)
    b = (-a * (t0s + t1s)).astype(np.float32)
    c = (a * t0s * t1s).astype(np.float32)
    ok, r0, r1 = __import__("robustray.efloat", fromlist=["quadratic"]).quadratic(
        EFloat(a), EFloat(b), EFloat(c)
    )
    assert r0.v.dtype == np.float32
    for i in np.nonzero(ok)[0]:
        roots = _exact_roots_in(_ex(a[i]), _ex(b[i]), _ex(c[i]), r0.element(i), r1.element(i))
        assert roots


def _sqrt_ge(D: Fraction, r: Fraction) -> bool:
    """sqrt(D) >= r, exactly (D >= 0)."""
    return r <= 0 or D >= r * r


def _root_in(a, b, D, sigma, lo, hi) -> bool:
    """(-b + sigma sqrt(D)) / (2a) in [lo, hi], decided exactly."""

    def ge(bound):  # root >= bound
        if not np.isfinite(bound):
            return bound < 0
        k = 2 * a * _ex(bound) + b  # root >= bound <=> sigma sqrt(D) >= k (a > 0)
        if a < 0:  # inequality flips
            return _sqrt_ge(D, -sigma * k) if sigma < 0 else not _sqrt_gt(D, k)
        return _sqrt_ge(D, k) if sigma > 0 else not _sqrt_gt(D, -k)

    def le(bound):
        if not np.isfinite(bound):
            return bound > 0
        k = 2 * a * _ex(bound) + b
        if a < 0:
            return _sqrt_ge(D, k) if sigma > 0 else not _sqrt_gt(D, -k)
        return not _sqrt_gt(D, k) if sigma > 0 else _sqrt_ge(D, -k)

    return ge(lo) and le(hi)


def _sqrt_gt(D: Fraction, r: Fraction) -> bool:
    return r < 0 or D > r * r


def _exact_roots_in(a, b, c, t0, t1) -> bool:
    D = b * b - 4 * a * c
    if D < 0:
        return True
    r_minus = (-1, t0.low, t0.high), (-1, t1.low, t1.high)
    plus = [_root_in(a, b, D, 1, lo, hi) for _, lo, hi in r_minus]
    minus = [_root_in(a, b, D, -1, lo, hi) for _, lo, hi in r_minus]
    return (plus[0] and minus[1]) or (plus[1] and minus[0])


@pytest.mark.xfail(
    strict=True,
    reason="pbrt-v3 EFloat Quadratic ignores the coefficients' "
    "error (pbrt-v3#44; docs/findings.md, Numeric core)",
)
def test_efloat_quadratic_with_coefficient_error_encloses_roots():
    from robustray.efloat import quadratic

    f = np.float32
    a, b, c = f(1), f(-2), f(1) - f(2.0**-20)  # roots 1 +- 2^-10
    err = f(2.0**-12)
    ok, t0, t1 = quadratic(EFloat(a), EFloat(b), EFloat(c, err))
    assert ok
    # c' = c - err is inside C's interval; its roots are 1 +- sqrt(2^-20 + 2^-12) ~ 1 +- 0.0157
    cp = _ex(c) - _ex(err)
    assert _exact_roots_in(_ex(a), _ex(b), cp, t0, t1)


# -- Interval Sin, Cos, ACos, Pi, Floor/Ceil/Min/Max: certified with mpmath ---------------
# harness.oracle.transcendental_enclosed decides each comparison at raised mpmath precision
# with a rigorous margin (undecided past its cap, never a pass).

from harness.oracle.transcendental import (  # noqa: E402
    certified_pi_multiple_sign,
    transcendental_enclosed,
)

_PI_MULTIPLES = (0.0, 0.5, 1.0, 1.5, 2.0)  # the critical points of sin and cos, over pi


def _bits_view(prec):
    return np.int32 if prec is FLOAT32 else np.int64


def _trig_limit(prec):
    return prec.type(2.0001) * prec.type(np.pi)


def _step(x, k, prec):
    """x moved k floats (k < 0: down), in the working dtype."""
    t = prec.type
    for _ in range(abs(int(k))):
        x = np.nextafter(x, t(np.inf) if k > 0 else t(-np.inf))
    return x


@st.composite
def trig_intervals(draw, prec):
    """Endpoint-biased Sin/Cos operands: ends within 64 ulps of 0, pi/2, pi, 3pi/2, 2pi or
    the 2.0001*pi limit, or anywhere; clipped into pbrt's domain [0, 2.0001*pi]."""
    t = prec.type
    lim = _trig_limit(prec)

    def end():
        kind = draw(st.sampled_from(["anchor", "anchor", "limit", "any"]))
        if kind == "any":
            return t(draw(st.floats(0, float(lim))))
        base = lim if kind == "limit" else t(draw(st.sampled_from(_PI_MULTIPLES)) * np.pi)
        return _step(base, draw(st.integers(-64, 64)), prec)

    a, b = end(), end()
    a, b = (min(max(x, t(0)), lim) for x in (a, b))
    return Interval(a, b)


@st.composite
def acos_intervals(draw, prec):
    t = prec.type

    def end():
        if draw(st.booleans()):
            return t(draw(st.floats(-1.0, 1.0)))
        base = t(draw(st.sampled_from([-1.0, -0.5, 0.0, 0.5, 1.0])))
        return _step(base, draw(st.integers(-64, 64)), prec)

    return Interval(end(), end())


def _enclosed(fn_name, i, r):
    ok, undecided = transcendental_enclosed(fn_name, i.low, i.high, r.low, r.high)
    assert not undecided, "undecided at the precision cap"
    return ok


_TRIG = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])


@pytest.mark.parametrize("prec", PRECS, ids=str)
@pytest.mark.parametrize("name", ["sin", "cos"])
@_TRIG
@given(data=st.data())
def test_conservative_sin_cos_enclose(prec, name, data):
    i = data.draw(trig_intervals(prec))
    r = getattr(iv, f"{name}_conservative")(i)
    assert r.low.dtype == prec.dtype and r.high.dtype == prec.dtype
    assert _enclosed(name, i, r), (i, r)


@pytest.mark.parametrize("name", ["sin", "cos"])
@_TRIG
@given(data=st.data())
def test_pbrt_sin_cos_enclose_with_numpy_libm_float64(name, data):
    """pbrt's one-ulp nudge with numpy's float64 sin/cos, on the domain where pbrt's logic is
    sound (low >= 0; for cos, no 2*pi strictly inside: that is the finding below). float32:
    test_pbrt_sin_cos_float32_counterexamples."""
    prec = FLOAT64
    i = data.draw(trig_intervals(prec))
    if name == "cos":
        # 2*pi inside is the separate logic finding (test_pbrt_cos_misses_2pi_in_float64).
        two_pi = float(2 * np.pi)
        if float(i.low) < two_pi and float(i.high) > two_pi:
            return
    r = getattr(iv, name)(i)
    assert r.low.dtype == prec.dtype
    assert _enclosed(name, i, r), (i, r)


def _endpoint_biased_points(prec, anchors, n, seed):
    rng = np.random.default_rng(seed)
    view = _bits_view(prec)
    pts = [
        (np.full(n, a, prec.dtype).view(view) + rng.integers(-40, 41, n)).view(prec.dtype)
        for a in anchors
    ]
    pts = np.concatenate(pts)
    return pts[np.isfinite(pts)]  # below 0 the stepped bit patterns are NaNs


def _batch_violations(name, fn, x, prec):
    r = fn(Interval(x, x, prec))
    bad = [
        float(x[j]).hex()
        for j in range(len(x))
        if not _enclosed(name, Interval(x[j], x[j], prec), r.element(j))
    ]
    return bad


@pytest.mark.parametrize("prec", PRECS, ids=str)
@pytest.mark.parametrize("name", ["sin", "cos"])
def test_pbrt_sin_cos_batch_near_critical_points(prec, name):
    """Point operands within 40 ulps of 0, k*pi/2 and 2.0001*pi: numpy's sin/cos plus pbrt's
    one-ulp nudge enclose every one (measured here; a libm with errors above one ulp at these
    points would fail this, which would be a finding, not a reason to switch it off)."""
    anchors = [a * np.pi for a in _PI_MULTIPLES[1:]] + [float(_trig_limit(prec)), 1.0, 3.0]
    x = _endpoint_biased_points(prec, anchors, 25, seed=7)
    x = x[(x >= 0) & (x <= _trig_limit(prec))]
    assert _batch_violations(name, getattr(iv, name), x, prec) == []


_ACOS_ANCHORS = [-1.0, -0.5, 0.0, 0.5, 1.0]


@pytest.mark.parametrize("prec", PRECS, ids=str)
def test_conservative_acos_batch(prec):
    x = _endpoint_biased_points(prec, _ACOS_ANCHORS, 60, seed=3)
    assert _batch_violations("acos", iv.acos_conservative, x, prec) == []


def test_pbrt_acos_batch_float64():
    x = _endpoint_biased_points(FLOAT64, _ACOS_ANCHORS, 60, seed=3)
    assert _batch_violations("acos", iv.acos, x, FLOAT64) == []


def _numpy_f32_nudge_misses(name, xs) -> bool:
    """Whether numpy's float32 ``name`` (sin, cos, arccos) rounded one float outward misses
    the exact value at any of the float32 points ``xs``, decided with mpmath at 120 bits,
    independently of robustray. numpy's float32 transcendentals are SIMD kernels chosen at
    run time by CPU: on an Intel Xeon (2026-12-13) arccos erred by more than one ulp near
    +-0.5; on an AVX2-only AMD EPYC (2026-12-17) it does not at these points, and pbrt's
    ACos nudge then holds (docs/findings.md, 'Interval transcendentals')."""
    import mpmath

    fn = {"sin": np.sin, "cos": np.cos, "acos": np.arccos}[name]
    ref = {"sin": mpmath.sin, "cos": mpmath.cos, "acos": mpmath.acos}[name]
    xs = np.atleast_1d(np.asarray(xs, np.float32))
    with np.errstate(all="ignore"):
        f = fn(xs)
    keep = np.isfinite(f)  # outside arccos's domain there is no exact value to miss
    xs, f = xs[keep], f[keep]
    lo, hi = np.nextafter(f, np.float32(-np.inf)), np.nextafter(f, np.float32(np.inf))
    with mpmath.workprec(120):
        return any(
            not (mpmath.mpf(float(a)) <= ref(mpmath.mpf(float(x))) <= mpmath.mpf(float(b)))
            for x, a, b in zip(xs, lo, hi, strict=True)
        )


_ACOS_F32_POINTS = _endpoint_biased_points(FLOAT32, _ACOS_ANCHORS, 60, seed=3)


# A strict xfail where this machine's numpy misses (the finding), a plain test where it does
# not: either way a change in robustray's ACos shows.
@pytest.mark.xfail(
    _numpy_f32_nudge_misses("acos", _ACOS_F32_POINTS),
    strict=True,
    reason="numpy's float32 arccos errs by more than one ulp near +-0.5 on "
    "this CPU (numpy's SIMD kernels), so pbrt's one-ulp ACos nudge misses acos(x) "
    "(docs/findings.md, 'Interval transcendentals')",
)
def test_pbrt_acos_batch_float32():
    assert _batch_violations("acos", iv.acos, _ACOS_F32_POINTS, FLOAT32) == []


# Point operands where numpy's float32 sin / cos / arccos err by more than one ulp, found by
# a uniform sweep (docs/findings.md, "Interval transcendentals"), with pbrt's function.
_F32_LIBM_CASES = [
    ("sin", iv.sin, iv.sin_conservative, "0x1.518p+1"),
    ("sin", iv.sin, iv.sin_conservative, "0x1.d2c11ap+1"),
    ("cos", iv.cos, iv.cos_conservative, "0x1.d23b42p+0"),
    ("acos", iv.acos, iv.acos_conservative, "0x1.ffffcp-2"),
    ("acos", iv.acos, iv.acos_conservative, "0x1.230166p-1"),
]


_LIBM_MISS = (
    "numpy's float32 sin/cos/arccos are not correctly rounded (errors above one "
    "ulp on this CPU), so pbrt's one-ulp nudge misses the exact value "
    "(docs/findings.md, 'Interval transcendentals')"
)


@pytest.mark.parametrize(
    ("name", "faithful", "corrected", "x"),
    [
        pytest.param(*c, marks=pytest.mark.xfail(strict=True, reason=_LIBM_MISS))
        if _numpy_f32_nudge_misses(c[0], [float.fromhex(c[3])])
        else c
        for c in _F32_LIBM_CASES
    ],
    ids=[c[3] for c in _F32_LIBM_CASES],
)
def test_pbrt_trig_float32_counterexamples(name, faithful, corrected, x):
    i = Interval(np.float32(float.fromhex(x)))
    assert _enclosed(name, i, corrected(i))  # the corrected variant encloses: not the xfail
    assert _enclosed(name, i, faithful(i))


@pytest.mark.parametrize(
    ("name", "faithful", "corrected", "x"), _F32_LIBM_CASES, ids=[c[3] for c in _F32_LIBM_CASES]
)
def test_conservative_trig_float32_counterexamples(name, faithful, corrected, x):
    i = Interval(np.float32(float.fromhex(x)))
    assert _enclosed(name, i, corrected(i))


@pytest.mark.parametrize("prec", PRECS, ids=str)
@settings(max_examples=100, deadline=None)
@given(data=st.data())
def test_acos_conservative_encloses(prec, data):
    i = data.draw(acos_intervals(prec))
    r = iv.acos_conservative(i)
    assert r.low.dtype == prec.dtype
    assert _enclosed("acos", i, r), (i, r)


@pytest.mark.xfail(
    strict=True,
    reason="pbrt-v4 Cos(Interval) tests only pi, not 2*pi: in "
    "float64 an interval with 2*pi inside gets high < 1 (docs/findings.md, "
    "'Interval transcendentals')",
)
def test_pbrt_cos_misses_2pi_in_float64():
    i = Interval(np.float64(6.0), np.float64(6.2833))
    assert _enclosed("cos", i, iv.cos(i))


def test_cos_2pi_float32_masked_and_corrected():
    """In float32 the same operand is enclosed: cos(high) is within one ulp of 1 for every
    high <= 2.0001*pi, so the nudge reaches 1; the corrected variant encloses in both."""
    i32 = Interval(np.float32(6.0), np.float32(6.2833))
    assert _enclosed("cos", i32, iv.cos(i32))
    for prec in PRECS:
        i = Interval(prec.type(6.0), prec.type(6.2833))
        assert _enclosed("cos", i, iv.cos_conservative(i))


@pytest.mark.parametrize("prec", PRECS, ids=str)
@pytest.mark.parametrize(
    "sin",
    [
        pytest.param(
            iv.sin,
            id="pbrt",
            marks=pytest.mark.xfail(
                strict=True,
                reason="pbrt-v4 Sin(Interval) allows low >= -1e-16 but "
                "evaluates sin(max(0, low)), losing sin(low) < 0 (docs/findings.md, "
                "'Interval transcendentals')",
            ),
        ),
        pytest.param(iv.sin_conservative, id="conservative"),
    ],
)
def test_sin_negative_low(prec, sin):
    i = Interval(prec.type(-9.9e-17), prec.type(1))
    assert _enclosed("sin", i, sin(i))


@pytest.mark.parametrize("prec", PRECS, ids=str)
def test_interval_pi_contains_pi(prec):
    p = Interval.pi(prec)
    assert certified_pi_multiple_sign(Fraction(1), float(p.low)) == -1
    assert certified_pi_multiple_sign(Fraction(1), float(p.high)) == 1


@pytest.mark.parametrize("prec", PRECS, ids=str)
@settings(max_examples=100, deadline=None)
@given(data=st.data())
def test_floor_ceil_min_max_bound_exact_values(prec, data):
    a, pa = data.draw(intervals(prec))
    b, pb = data.draw(intervals(prec))
    fl, ce, mn, mx = iv.floor(a), iv.ceil(a), iv.minimum(a, b), iv.maximum(a, b)
    for x in pa:
        assert exact(fl) <= exact(x) <= exact(ce)
        assert exact(fl) == int(np.floor(a.low))
    for x, y in zip(pa, pb, strict=True):
        assert exact(mn) <= min(exact(x), exact(y))
        assert exact(mx) >= max(exact(x), exact(y))
