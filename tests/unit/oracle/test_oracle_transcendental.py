"""harness.oracle.certified_sign and certified_pi_multiple_sign against mpmath at 4000 bits.

The bounds are the floats on either side of f(x) (and f(x) rounded to float64 itself), the
comparisons that need the most precision a float bound can ask for.
"""

from __future__ import annotations

import math

import mpmath
import numpy as np
import pytest
from gmpy2 import mpq
from hypothesis import given, settings
from hypothesis import strategies as st

from harness.oracle import certified_pi_multiple_sign, certified_sign

_FUNCTIONS = {"sin": mpmath.sin, "cos": mpmath.cos, "acos": mpmath.acos}


def _reference_sign(fn: str, x: float, bound: float) -> int:
    with mpmath.mp.workprec(4000):
        diff = _FUNCTIONS[fn](mpmath.mpf(x)) - mpmath.mpf(bound)
    return (diff > 0) - (diff < 0)


@settings(max_examples=60, deadline=None)
@given(
    fn=st.sampled_from(sorted(_FUNCTIONS)),
    x=st.floats(-7.0, 7.0, allow_nan=False).filter(lambda v: v != 0),
)
def test_certified_sign_matches_high_precision(fn, x):
    if fn == "acos":
        x = math.fmod(x, 1.0)
    y = float(_FUNCTIONS[fn](mpmath.mpf(x)))
    for bound in (np.nextafter(y, -np.inf), y, np.nextafter(y, np.inf)):
        got = certified_sign(fn, x, float(bound))
        assert got == _reference_sign(fn, x, float(bound)), (fn, x.hex(), float(bound).hex())


@pytest.mark.parametrize(("fn", "x", "value"), [("sin", 0.0, 0), ("cos", 0.0, 1), ("acos", 1.0, 0)])
def test_exact_special_values_compare_as_rationals(fn, x, value):
    # f(x) is rational here: equal to the bound is sign 0, and the nearest floats either side
    # are decided without mpmath's margin ever shrinking to zero.
    assert certified_sign(fn, x, value) == 0
    assert certified_sign(fn, x, np.nextafter(value, np.inf)) == -1
    assert certified_sign(fn, x, np.nextafter(value, -np.inf)) == 1


@pytest.mark.parametrize("k", [mpq(1, 2), mpq(1), mpq(3, 2), mpq(2)])
def test_pi_multiple_sign_at_the_floats_around_k_pi(k):
    with mpmath.mp.workprec(4000):
        c = mpmath.pi * k.numerator / k.denominator
    near = float(c)
    for x in (np.nextafter(near, -np.inf), near, np.nextafter(near, np.inf)):
        with mpmath.mp.workprec(4000):
            want = (mpmath.mpf(float(x)) > c) - (mpmath.mpf(float(x)) < c)
        assert certified_pi_multiple_sign(k, float(x)) == want


# ---- the double-double filter in front of mpmath ---------------------------------------------


def _anchored_points(rng, n):
    anchors = np.pi * np.array([0.0, 0.5, 1.0, 1.5, 2.0, 2.0001])
    near = anchors[rng.integers(0, 6, n)]
    steps = rng.integers(-64, 65, n)
    pts = near + steps * np.spacing(near + 1e-300)
    return np.concatenate([np.clip(pts, 0, None), rng.uniform(0, 6.3, n)])


def test_pi_parts_are_pi():
    from harness.oracle import transcendental as tr

    with mpmath.mp.workprec(400):
        s = sum(mpmath.mpf(c) for c in tr._PI)
        assert abs(s - mpmath.pi) < mpmath.mpf(2) ** -162


def test_sin_cos_dd_bounds_hold():
    from harness.oracle.transcendental import sin_cos_dd

    rng = np.random.default_rng(3)
    x = _anchored_points(rng, 150)
    s, c, valid = sin_cos_dd(x)
    assert valid.all()
    with mpmath.mp.workprec(300):
        for i in range(x.size):
            xi = mpmath.mpf(float(x[i]))
            for f, d in ((mpmath.sin, s), (mpmath.cos, c)):
                got = mpmath.mpf(float(d.hi[i])) + mpmath.mpf(float(d.lo[i]))
                assert abs(got - f(xi)) <= mpmath.mpf(float(d.err[i])), (f, float(x[i]))
                # accurate to far below an ulp of float64, also at the zeros of sin and cos
                assert float(d.err[i]) <= 2.0**-100 * max(float(abs(f(xi))), 2.0**-60)


def test_enclosed_filtered_agrees_with_mpmath():
    from harness.oracle.transcendental import enclosed_filtered, transcendental_enclosed

    rng = np.random.default_rng(4)
    for fn in ("sin", "cos", "acos"):
        if fn == "acos":
            lo = rng.uniform(-1.2, 1.2, 120)
            hi = lo + rng.choice([0.0, 1e-9, 0.5], 120)
            fl_ = np.arccos(np.clip(lo, -1, 1))
            fh_ = np.arccos(np.clip(hi, -1, 1))
            rl, rh = np.minimum(fl_, fh_), np.maximum(fl_, fh_)
        else:
            lo = _anchored_points(rng, 60)
            hi = lo + rng.choice([0.0, 1e-12, 1.0], lo.size)
            f = np.sin if fn == "sin" else np.cos
            rl, rh = np.minimum(f(lo), f(hi)), np.maximum(f(lo), f(hi))
        # around the float results: exactly them, one spacing out, one spacing in
        step = rng.integers(-1, 2, lo.size)
        rl = rl - step * np.spacing(rl)
        rh = rh + step * np.spacing(rh)
        enc, dec = enclosed_filtered(fn, lo, hi, rl, rh)
        assert dec.mean() > 0.9
        for i in np.flatnonzero(dec):
            want, und = transcendental_enclosed(fn, lo[i], hi[i], rl[i], rh[i])
            assert not und and enc[i] == want, (fn, i)


def test_sin_cos_64_bounds_hold():
    # The float64 stage: every valid value within its bound of the exact sin and cos, near
    # the multiples of pi/2 (tiny reduced arguments), at float32 points over the whole
    # reduced range, at tiny arguments (left out) and beyond |x| = 16 (left out).
    from harness.oracle.transcendental import sin_cos_64

    rng = np.random.default_rng(5)
    x = np.concatenate(
        [
            _anchored_points(rng, 150),
            rng.uniform(-16, 16, 200).astype(np.float32).astype(np.float64),
            [2.0**-41, -(2.0**-39), 1e-300, 16.0, 17.0, -16.5],
        ]
    )
    s, c, valid = sin_cos_64(x)
    assert valid[150:350].all()  # reduced float32 points lie far above 2^-40 from 0
    assert not valid[np.abs(x) > 16].any() and not valid[np.abs(x) < 2.0**-40].any()
    with mpmath.mp.workprec(300):
        for i in np.flatnonzero(valid):
            xi = mpmath.mpf(float(x[i]))
            for f, (v, e) in ((mpmath.sin, s), (mpmath.cos, c)):
                assert abs(mpmath.mpf(float(v[i])) - f(xi)) <= mpmath.mpf(float(e[i])), float(x[i])
                # a few ulps of float64: enough for float32 bounds, far from the double-double
                assert float(e[i]) <= 2.0**-48 * max(float(abs(f(xi))), 2.0**-40)


def test_the_float64_stage_changes_no_answer(monkeypatch):
    # float64_first only changes which stage decides: every decided answer is mpmath's, and
    # it decides at least what the double-double alone does, on float32 bounds around the
    # results as well as on float64 ones; on float32 bounds it leaves the double-double
    # most rows.
    from harness.oracle import transcendental as tr
    from harness.oracle.transcendental import enclosed_filtered, transcendental_enclosed

    dd_rows = []

    def counted(x):
        dd_rows.append(np.size(x))
        return sin_cos_dd(x)

    sin_cos_dd = tr.sin_cos_dd
    monkeypatch.setattr(tr, "sin_cos_dd", counted)

    rng = np.random.default_rng(6)
    for fn in ("sin", "cos", "acos"):
        if fn == "acos":
            lo = rng.uniform(-1.2, 1.2, 150).astype(np.float32).astype(np.float64)
            hi = lo + rng.choice([0.0, 2.0**-20, 0.5], lo.size)
            f_lo, f_hi = np.arccos(np.clip(lo, -1, 1)), np.arccos(np.clip(hi, -1, 1))
        else:
            lo = np.concatenate([_anchored_points(rng, 40), rng.uniform(-16, 16, 80)])
            lo = lo.astype(np.float32).astype(np.float64)
            hi = lo + rng.choice([0.0, 2.0**-20, 1.0], lo.size)
            f = np.sin if fn == "sin" else np.cos
            f_lo, f_hi = f(lo), f(hi)
        rl, rh = np.minimum(f_lo, f_hi), np.maximum(f_lo, f_hi)
        for dtype in (np.float32, np.float64):
            step = rng.integers(-1, 2, lo.size)
            bl = rl.astype(dtype).astype(np.float64)
            bh = rh.astype(dtype).astype(np.float64)
            bl = bl - step * np.spacing(bl.astype(dtype)).astype(np.float64)
            bh = bh + step * np.spacing(bh.astype(dtype)).astype(np.float64)
            dd_rows.clear()
            enc0, dec0 = enclosed_filtered(fn, lo, hi, bl, bh)
            alone = sum(dd_rows)
            dd_rows.clear()
            enc1, dec1 = enclosed_filtered(fn, lo, hi, bl, bh, float64_first=True)
            if dtype is np.float32:
                assert sum(dd_rows) < alone / 4, (fn, sum(dd_rows), alone)
            assert (dec1 | ~dec0).all()
            assert (enc1 == enc0)[dec0].all()
            for i in np.flatnonzero(dec1 & ~dec0)[:40]:
                want, und = transcendental_enclosed(fn, lo[i], hi[i], bl[i], bh[i])
                assert not und and enc1[i] == want, (fn, i)


def test_taylor_brackets_decide_tiny_arguments():
    # Tiny and subnormal arguments: f(x) lies within far less than 2^-106 of x (sin) or of 1
    # (cos), past the double-double filter; the Taylor brackets decide against the floats
    # around x, around 1 and 0 (every decided sign checked at 4400 bits).
    from harness.oracle.transcendental import _taylor_signs

    xs = [5e-324, -5e-324, 3 * 5e-324, 2.0**-1022, -(2.0**-600), 2.0**-30, 1e-5, 0.5, 3.0]
    decided = 0
    for fn in ("sin", "cos"):
        for x in xs:
            near = [x, np.nextafter(x, -np.inf), np.nextafter(x, np.inf), -x]
            bounds = near + [1.0, np.nextafter(1.0, 0.0), 0.0] if fn == "cos" else near
            b = np.array(bounds, dtype=np.float64)
            s, d = _taylor_signs(fn, np.full(b.size, x), b)
            for sign, known, bound in zip(s.tolist(), d.tolist(), bounds, strict=True):
                if known:
                    with mpmath.mp.workprec(4400):
                        diff = _FUNCTIONS[fn](mpmath.mpf(x)) - mpmath.mpf(float(bound))
                    assert sign == (diff > 0) - (diff < 0), (fn, x, bound)
                    decided += 1
    assert decided > 40
