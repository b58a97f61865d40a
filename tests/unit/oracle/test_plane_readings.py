"""The double-double readings and second stage of harness.oracle.triangle against exact rationals.

``TriangleResult.readings`` (t, t - c, barycentrics), ``point32`` and the double-double
second stage of ``ray_triangle``, plus ``interior_margins``, are checked against the exact
answers (gmpy2 ``mpq``, gmpy2's correctly rounded ``float``; Fractions for the point) on
every case family of oracle_cases in both precisions, with exact ties, zeros, points on edges
and vertices, subnormals and huge exponents among them. The filter must decide most cases of
the ordinary families (so that it is tested at all) and the exact tier, forced, must give
the same readings.
"""

from __future__ import annotations

from fractions import Fraction

import numpy as np
import pytest
from gmpy2 import mpq
from oracle_cases import FAMILIES, F, triangle_cases

from harness.oracle import collect_results, force_exact, ray_triangle, to_float64
from harness.properties.tolerances import edge_margins, interior_margins
from robustray.precision import FLOAT32, FLOAT64

_PRECS = {np.float32: FLOAT32, np.float64: FLOAT64}


def _cases(family, dtype, n=300):
    o, d, p0, p1, p2, tmax = triangle_cases(family, n, dtype, seed=3)
    return (o, d, p0, p1, p2), tmax


def _filter_rate(fn):
    with collect_results() as got:
        out = fn()
    assert got, "the question is recorded for oracle.filter_failed"
    return out, got[-1].stats()["filter_failure_rate"]


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
@pytest.mark.parametrize("family", FAMILIES)
def test_readings_are_the_correctly_rounded_exact_values(family, dtype):
    arrs, tmax = _cases(family, dtype)
    res = ray_triangle(*arrs, None, prec=_PRECS[dtype])
    rows = np.arange(res.code.size)
    c = np.where(np.isfinite(tmax), tmax, np.nan).astype(np.float64)
    (t64, off, b64), rate = _filter_rate(lambda: res.readings(rows, c))
    t = res.t
    np.testing.assert_array_equal(t64, to_float64(t))
    want = [
        None if x is None or np.isnan(y) else x - mpq(float(y)) for x, y in zip(t, c, strict=True)
    ]
    np.testing.assert_array_equal(off, to_float64(np.array(want, dtype=object)))
    np.testing.assert_array_equal(b64, to_float64(res.barycentrics()))
    assert t64.dtype == off.dtype == b64.dtype == np.float64
    if family in ("random", "grazing", "edge", "vertex", "axis"):
        assert rate is not None and rate < 0.05, rate  # the filter decides, and is tested
    with force_exact():
        forced = res.readings(rows, c)
    for a, b in zip((t64, off, b64), forced, strict=True):
        np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
@pytest.mark.parametrize("family", FAMILIES)
def test_point32_is_the_exact_point_where_it_is_a_float32_point(family, dtype):
    arrs, _ = _cases(family, dtype, 200)
    res = ray_triangle(*arrs, None, prec=_PRECS[dtype])
    got = res.point32(np.arange(res.code.size))
    assert got.dtype == np.float32
    o, d = arrs[0], arrs[1]
    for i, t in enumerate(res.t):
        if t is None:
            assert np.isnan(got[i]).all()
            continue
        tq = Fraction(int(t.numerator), int(t.denominator))
        P = [F(o[i, k]) + tq * F(d[i, k]) for k in range(3)]
        big = Fraction(float(np.finfo(np.float32).max))
        is32 = all(abs(x) <= big and F(np.float32(float(x))) == x for x in P)
        if is32:
            np.testing.assert_array_equal(got[i], np.array([float(x) for x in P], np.float32))
        else:
            assert np.isnan(got[i]).all(), (i, P)
    with force_exact():
        np.testing.assert_array_equal(res.point32(np.arange(res.code.size)), got)


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
@pytest.mark.parametrize("family", FAMILIES)
def test_second_stage_gives_the_exact_classification(family, dtype):
    arrs, tmax = _cases(family, dtype)
    got = ray_triangle(*arrs, tmax, prec=_PRECS[dtype])
    exact = ray_triangle(*arrs, tmax, prec=_PRECS[dtype], force_exact=True)
    for name in ("code", "which", "bary_sign", "in_plane", "in_range"):
        np.testing.assert_array_equal(getattr(got, name), getattr(exact, name), err_msg=name)


def test_second_stage_decides_exact_zeros_off_the_lattice():
    """Rays exactly through an edge point of a face whose coordinates are not small
    integers: the float64 filter cannot certify the zero edge function, the double-doubles
    (exact here) can."""
    rng = np.random.default_rng(5)
    n = 400
    p = (rng.standard_normal((3, n, 3)) * 3).astype(np.float32)
    # an edge point with a float32 midpoint of p1, p2 when their sum is exact
    mid = ((p[1].astype(np.float64) + p[2]) / 2).astype(np.float32)
    exact_mid = mid.astype(np.float64) * 2 == p[1].astype(np.float64) + p[2]
    o = (mid + rng.standard_normal((n, 3)).astype(np.float32)).astype(np.float32)
    d = (mid.astype(np.float64) - o).astype(np.float32)
    with collect_results() as got:
        res = ray_triangle(o, d, p[0], p[1], p[2], None, prec=FLOAT32)
    exact = ray_triangle(o, d, p[0], p[1], p[2], None, prec=FLOAT32, force_exact=True)
    np.testing.assert_array_equal(res.code, exact.code)
    assert got[0].stats()["filter_failure_rate"] < 0.01
    from harness.oracle.triangle import EDGE

    assert (exact.code[exact_mid.all(axis=1)] == EDGE).mean() > 0.05  # some edge zeros occur


@pytest.mark.parametrize("family", ["random", "grazing", "edge", "vertex", "far", "wide"])
def test_interior_margins_equal_the_exact_margins(family):
    arrs, _ = _cases(family, np.float32, 300)
    res = ray_triangle(*arrs, None, prec=FLOAT32)
    from harness.oracle.triangle import INTERIOR

    rows = np.flatnonzero(res.code == INTERIOR)
    sub = [a[rows] for a in arrs]
    mag = np.abs(np.concatenate([sub[0], *sub[2:]], axis=1).astype(np.float64)).max(axis=1)
    for tol in (
        np.spacing(mag.astype(np.float32)).astype(np.float64) * 8,
        np.full(rows.size, 1e-3),
    ):
        tol = tol.copy()
        tol[::7] = np.inf  # no tolerance condition
        want = edge_margins(*sub, tol)
        (inside, dist), _ = _filter_rate(lambda tol=tol: interior_margins(*sub, tol, FLOAT32))
        np.testing.assert_array_equal(inside, want.inside)
        np.testing.assert_array_equal(dist, want.distance)
        with force_exact():
            f_inside, f_dist = interior_margins(*sub, tol, FLOAT32)
        np.testing.assert_array_equal(f_inside, inside)
        np.testing.assert_array_equal(f_dist, dist)


def test_interior_margins_at_the_tolerance_itself():
    """A tolerance equal to an edge's exact distance is not exceeded (strict comparison)."""
    o = np.array([[0.25, 0.25, -1.0]], np.float32)
    d = np.array([[0.0, 0.0, 1.0]], np.float32)
    p0, p1, p2 = (np.array([v], np.float32) for v in ([0, 0, 0], [1, 0, 0], [0, 1, 0]))
    for tol, inside in ((0.25, False), (np.nextafter(0.25, 0), True)):
        got, dist = interior_margins(o, d, p0, p1, p2, np.array([tol]), FLOAT32)
        assert bool(got[0]) is inside
        assert dist[0] == -0.25
