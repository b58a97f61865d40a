"""The cheap t questions of harness.oracle.triangle and the segment box of harness.oracle.mesh.

``TriangleResult.t_sign`` (the exact sign of t - c), ``plane_t_above`` (a float64 bound at or
above the exact t) and ``segment_box`` (a box around each segment) are checked against exact
rationals on every case family of oracle_cases in both precisions, with exact ties (c the
float64 reading of t itself, or its neighbours), zeros, points on edges and vertices,
subnormals and huge exponents among them. The filters must decide most cases of the ordinary
families (so that they are tested at all), and the exact tier, forced, must give the same
signs. ``TriangleResult.take`` selects answers without asking a new question.
"""

from __future__ import annotations

from fractions import Fraction

import numpy as np
import pytest
from gmpy2 import mpq
from oracle_cases import FAMILIES, F, triangle_cases

from harness.oracle import collect_results, force_exact, ray_triangle, to_float64
from harness.oracle.mesh import segment_box
from harness.oracle.triangle import plane_t_above
from robustray.precision import FLOAT32, FLOAT64

_PRECS = {np.float32: FLOAT32, np.float64: FLOAT64}
_ORDINARY = ("random", "grazing", "edge", "vertex", "axis")


def _result(family, dtype, n=300):
    o, d, p0, p1, p2, _ = triangle_cases(family, n, dtype, seed=11)
    return ray_triangle(o, d, p0, p1, p2, None, prec=_PRECS[dtype]), (o, d, p0, p1, p2)


def _sign(x) -> int:
    return (x > 0) - (x < 0)


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
@pytest.mark.parametrize("family", FAMILIES)
def test_t_sign_is_the_exact_sign_of_t_minus_c(family, dtype):
    res, _ = _result(family, dtype)
    rows = np.arange(res.code.size)
    t = res.t
    t64 = to_float64(t)
    # c at the reading itself (exact ties wherever t is a float64), one float below and
    # above it, and a non-finite c on some rows
    for c in (t64, np.nextafter(t64, -np.inf), np.nextafter(t64, np.inf)):
        c = c.copy()
        c[::17] = np.inf
        with collect_results() as got:
            s = res.t_sign(rows, c)
        assert s.dtype == np.int8
        want = [
            0 if x is None or not np.isfinite(y) else _sign(x - mpq(float(y)))
            for x, y in zip(t, c, strict=True)
        ]
        np.testing.assert_array_equal(s, want)
        rate = got[-1].stats()["filter_failure_rate"]
        # (float64 axis rows with exact ties lie on a grid too fine to certify their zero)
        if family in _ORDINARY and (dtype == np.float32 or family != "axis"):
            assert rate is not None and rate < 0.1, rate  # the filter decides, and is tested
        with force_exact():
            np.testing.assert_array_equal(res.t_sign(rows, c), s)


def test_t_sign_certifies_exact_ties_on_the_lattice():
    """Rays along z from integer points to axis-aligned faces at integer heights: t is
    dyadic, so t - RN(t) = 0 exactly, and the neighbours of RN(t) are on either side."""
    rng = np.random.default_rng(8)
    n = 200
    o = rng.integers(-50, 50, (n, 3)).astype(np.float32)
    d = np.zeros((n, 3), np.float32)
    d[:, 2] = 2.0 ** rng.integers(-3, 4, n)
    z = o[:, 2] + rng.integers(1, 100, n)
    p0 = np.stack([o[:, 0] - 1, o[:, 1] - 1, z], axis=1).astype(np.float32)
    p1 = np.stack([o[:, 0] + 3, o[:, 1] - 1, z], axis=1).astype(np.float32)
    p2 = np.stack([o[:, 0] - 1, o[:, 1] + 3, z], axis=1).astype(np.float32)
    res = ray_triangle(o, d, p0, p1, p2, None, prec=FLOAT32)
    rows = np.arange(n)
    t64 = res.t_minus64(rows)
    with collect_results() as got:
        s = res.t_sign(rows, t64)
    np.testing.assert_array_equal(s, 0)
    assert got[-1].stats()["filter_failure_rate"] == 0.0  # certified by the grid
    np.testing.assert_array_equal(res.t_sign(rows, np.nextafter(t64, np.inf)), -1)
    np.testing.assert_array_equal(res.t_sign(rows, np.nextafter(t64, -np.inf)), 1)


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
@pytest.mark.parametrize("family", FAMILIES)
def test_plane_t_above_bounds_the_exact_t(family, dtype):
    res, arrs = _result(family, dtype)
    W = [np.asarray(a, np.float64) for a in arrs]
    up = plane_t_above(*W, float32=dtype == np.float32)
    assert up.dtype == np.float64
    t = res.t
    gaps = []
    for i, x in enumerate(t):
        if np.isnan(up[i]):
            continue
        assert x is not None, i  # a bound only where the line meets the plane in one point
        assert x <= mpq(float(up[i])) or np.isposinf(up[i]), (i, x, up[i])
        if np.isfinite(up[i]) and x != 0:
            gaps.append(abs(float((mpq(float(up[i])) - x) / x)))
    if family in ("random", "edge", "vertex"):  # (axis rays are often parallel: no t)
        assert len(gaps) > 0.9 * len(t), len(gaps)
        # a bound close enough to prune with (the running bound of the float64 filter)
        assert np.median(gaps) < 1e-9, np.median(gaps)
    with force_exact():
        assert np.isnan(plane_t_above(*W, float32=dtype == np.float32)).all()


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
@pytest.mark.parametrize("family", FAMILIES)
def test_segment_box_holds_the_exact_segment(family, dtype):
    o, d, *_ = triangle_cases(family, 300, dtype, seed=4)
    O, D = np.asarray(o, np.float64), np.asarray(d, np.float64)
    rng = np.random.default_rng(2)
    tend = np.abs(rng.standard_normal(O.shape[0])) * 10.0 ** rng.integers(-30, 30, O.shape[0])
    tend[::13] = 0.0
    tend[1::29] = -1.0
    lo, hi, ok = segment_box(O, D, tend)
    assert lo.dtype == hi.dtype == np.float64 and ok.dtype == bool
    assert not ok[tend < 0].any()
    assert ok[np.isfinite(O).all(1) & np.isfinite(D).all(1) & (tend >= 0)].mean() > 0.9
    for i in np.flatnonzero(ok):
        te = Fraction(float(tend[i]))
        for k in range(3):
            a = F(O[i, k])
            b = a + te * F(D[i, k])
            assert F(lo[i, k]) <= min(a, b) and max(a, b) <= F(hi[i, k]), (i, k)


def test_take_selects_answers_without_a_new_question():
    res, _ = _result("edge", np.float32, 50)
    pick = np.array([7, 3, 3, 40])
    with collect_results() as got:
        sub = res.take(pick)
    assert got == []  # not a question: the filter statistics count each answer once
    for name in ("code", "which", "bary_sign", "in_plane", "in_range", "filter_decided"):
        np.testing.assert_array_equal(getattr(sub, name), getattr(res, name)[pick])
    np.testing.assert_array_equal(sub.t_minus64(np.arange(4)), res.t_minus64(pick))
    assert list(sub.t_at(np.arange(4))) == list(res.t_at(pick))
