"""ray_box and ray_sphere against Fraction references (sampled and exact-touch families)."""

from __future__ import annotations

from fractions import Fraction

import numpy as np
import pytest
from gmpy2 import mpq
from hypothesis import given, settings
from hypothesis import strategies as st
from oracle_cases import F, _rand_bits

from harness.oracle import compare_root, ray_box, ray_sphere, sqrt_enclosure
from harness.properties.reference import exact_quotient
from robustray import InvalidArgument

DTYPES = [np.float32, np.float64]
BOX_FAMILIES = ("random", "face", "edge", "corner", "axis", "far", "wide")


def ref_box(o, d, T, lo, hi):
    """Fraction reference: test candidate parameters by direct evaluation of o + t d.

    The closed (open) feasible set of t is an interval; if it is nonempty it contains one of
    the candidates 0, T, max(0, L), min(T, R) or the midpoint of the last two, where L and R
    are the slab bounds. Membership of each candidate is checked directly, not via L and R.
    """
    if not np.isfinite([*o, *d, *lo, *hi]).all() or np.isnan(T) or T == -np.inf:
        return "nonfinite", False, False
    if any(lo[k] > hi[k] for k in range(3)):
        return "empty", False, False
    if T < 0:
        return "ok", False, False
    o, d, lo, hi = ([F(x) for x in v] for v in (o, d, lo, hi))
    Tf = None if np.isinf(T) else F(T)
    L, R = Fraction(0), Tf
    for k in range(3):
        if d[k] != 0:
            t1, t2 = sorted(((lo[k] - o[k]) / d[k], (hi[k] - o[k]) / d[k]))
            L = max(L, t1)
            R = t2 if R is None else min(R, t2)
    cands = [Fraction(0), L]
    if Tf is not None:
        cands.append(Tf)
    if R is not None:
        cands += [R, (L + R) / 2]
    else:
        cands.append(L + 1)

    def inside(t, strict):
        if t < 0 or (Tf is not None and t > Tf):
            return False
        for k in range(3):
            x = o[k] + t * d[k]
            if strict and not lo[k] < x < hi[k]:
                return False
            if not strict and not lo[k] <= x <= hi[k]:
                return False
        return True

    hit = any(inside(t, False) for t in cands)
    inner = any(inside(t, True) for t in cands)
    return "ok", hit, hit and not inner


def box_cases(family, n, dtype, seed=0):
    rng = np.random.default_rng([seed, BOX_FAMILIES.index(family), np.dtype(dtype).itemsize])
    dt = np.dtype(dtype)
    lo = rng.integers(-4, 1, size=(n, 3)).astype(dt)
    hi = lo + rng.integers(0, 4, size=(n, 3)).astype(dt)  # includes flat boxes
    T = rng.choice([np.inf, 0.0, 1.0, 2.0, 0.5, -1.0], size=n).astype(dt)
    if family == "random":
        o = (rng.standard_normal((n, 3)) * 4).astype(dt)
        d = ((lo + hi) / 2 - o + rng.standard_normal((n, 3))).astype(dt)
        return o, d, T, lo, hi
    if family in ("face", "edge", "corner"):
        # rays through an exact boundary point at t = 1 (integer coordinates)
        target = rng.integers(-4, 4, size=(n, 3)).astype(np.int64)
        lo_i = lo.astype(np.int64)
        hi_i = hi.astype(np.int64)
        m = {"face": 1, "edge": 2, "corner": 3}[family]
        for k in range(3):
            on = rng.random(n) < m / 3
            target[:, k] = np.where(
                on,
                np.where(rng.random(n) < 0.5, lo_i[:, k], hi_i[:, k]),
                np.clip(target[:, k], lo_i[:, k], hi_i[:, k]),
            )
        o = target + rng.integers(-5, 6, size=(n, 3))
        d = target - o
        return o.astype(dt), d.astype(dt), T, lo, hi
    if family == "axis":
        o = rng.integers(-6, 4, size=(n, 3)).astype(dt)
        d = np.zeros((n, 3), dt)
        d[np.arange(n), rng.integers(0, 3, n)] = rng.choice([-1.0, 1.0, 2.0], size=n)
        d = np.where((d == 0) & (rng.random((n, 3)) < 0.5), -0.0, d).astype(dt)
        return o, d, T, lo, hi
    if family == "far":
        s = (10.0 ** rng.integers(3, 8, size=(n, 1))).astype(dt)
        o = (rng.standard_normal((n, 3)) * 4 * s).astype(dt)
        d = (-o + rng.standard_normal((n, 3)) * s).astype(dt)
        return o, d, T, (lo * s).astype(dt), (hi * s).astype(dt)
    if family == "wide":
        o, d = _rand_bits(rng, (n, 3), dt), _rand_bits(rng, (n, 3), dt)
        a, b = _rand_bits(rng, (n, 3), dt), _rand_bits(rng, (n, 3), dt)
        return o, d, T, np.minimum(a, b), np.maximum(a, b)
    raise ValueError(family)


@pytest.mark.parametrize("dtype", DTYPES)
@pytest.mark.parametrize("family", BOX_FAMILIES)
def test_box_matches_reference(family, dtype):
    cases = box_cases(family, 800, dtype, seed=1)
    res = ray_box(*cases)
    forced = ray_box(*cases, force_exact=True)
    np.testing.assert_array_equal(res.hit, forced.hit)
    np.testing.assert_array_equal(res.touch, forced.touch)
    o, d, T, lo, hi = cases
    for i in range(len(o)):
        status, hit, touch = ref_box(o[i], d[i], float(T[i]), lo[i], hi[i])
        assert (bool(res.hit[i]), bool(res.touch[i])) == (hit, touch), (i, status)
    assert res.hit.dtype == bool and res.touch.dtype == bool
    assert not res.undecided.any()


def test_box_families_exercise_touches():
    res = ray_box(*box_cases("corner", 800, np.float32))
    assert res.touch.sum() > 50
    res = ray_box(*box_cases("face", 800, np.float32))
    assert res.touch.sum() > 50 and (res.hit & ~res.touch).sum() > 20
    res = ray_box(*box_cases("random", 800, np.float32))
    assert (res.hit & ~res.touch).sum() > 50


def test_box_exact_entry_exit():
    f = np.float32
    lo, hi = np.array([0, 0, 0], f), np.array([1, 1, 1], f)
    o = np.array([[-1, 0.5, 0.5], [0.5, 0.5, 0.5], [0, 0, -1], [2, 0.5, 0.5]], f)
    d = np.array([[3, 0, 0], [0, 0, 0], [-0.0, 0, 1], [1, 0, 0]], f)
    res = ray_box(o, d, np.float32(np.inf), lo, hi)
    assert list(res.hit) == [True, True, True, False]
    assert list(res.touch) == [False, False, True, False]
    assert res.t_enter[0] == Fraction(1, 3) and res.t_exit[0] == Fraction(2, 3)
    assert res.t_enter[1] == 0 and res.t_exit[1] is None  # d = 0 inside: never leaves
    assert res.t_enter[2] == 1 and res.t_exit[2] == 2
    assert res.t_enter[3] is None and res.slab_enter[3] == -2
    # tmax exactly at the entry is a touch (zero-length contact)
    res = ray_box(o[:1], d[:1], np.float32(1 / 3), lo, hi)
    assert res.hit[0] == (np.float32(1 / 3) >= Fraction(1, 3))


def ref_sphere(o, d, c, r, T):
    o, d, c = ([F(x) for x in v] for v in (o, d, c))
    r = F(r)
    f = [o[k] - c[k] for k in range(3)]
    a = sum(x * x for x in d)
    h = sum(d[k] * f[k] for k in range(3))
    k = sum(x * x for x in f) - r * r
    if a == 0:
        return 0, (False, False)
    D = h * h - a * k
    s = (D > 0) - (D < 0)
    if D < 0:
        return s, (False, False)
    # decide root placement with high-precision bisection-free reasoning: compare squares
    res = []
    for sgn in (-1, 1):

        def gt(cval, sgn=sgn):
            w = a * cval + h
            return (w < 0 or D > w * w) if sgn > 0 else (w < 0 and D < w * w)

        res.append(gt(Fraction(0)) and (np.isinf(T) or not gt(F(T))))
    return s, tuple(res)


def sphere_cases(family, n, dtype, seed=0):
    rng = np.random.default_rng([seed, len(family), np.dtype(dtype).itemsize])
    dt = np.dtype(dtype)
    T = rng.choice([np.inf, 1.0, 3.0, 10.0], size=n).astype(dt)
    c = rng.integers(-3, 4, size=(n, 3)).astype(dt)
    r = rng.integers(1, 4, size=n).astype(dt)
    if family == "random":
        o = (rng.standard_normal((n, 3)) * 5).astype(dt)
        d = (c - o + rng.standard_normal((n, 3)) * 2).astype(dt)
        return o, d, c, r, T
    if family == "tangent":
        # ray through (c + r e_k) with direction orthogonal to e_k: D = 0 exactly
        k = rng.integers(0, 3, n)
        p = c.copy()
        p[np.arange(n), k] += r
        d = rng.integers(-3, 4, size=(n, 3)).astype(dt)
        d[np.arange(n), k] = 0
        d[(d == 0).all(axis=1), (k[(d == 0).all(axis=1)] + 1) % 3] = 1
        o = p - d * rng.integers(-2, 3, size=(n, 1)).astype(dt)
        return o.astype(dt), d, c, r, T
    if family == "far":
        s = (10.0 ** rng.integers(3, 8, size=(n, 1))).astype(dt)
        o = (rng.standard_normal((n, 3)) * s).astype(dt)
        d = (c - o).astype(dt)
        return o, d, c, r, T
    raise ValueError(family)


@pytest.mark.parametrize("dtype", DTYPES)
@pytest.mark.parametrize("family", ["random", "tangent", "far"])
def test_sphere_matches_reference(family, dtype):
    o, d, c, r, T = sphere_cases(family, 1700, dtype, seed=1)
    res = ray_sphere(o, d, c, r, T)
    for i in range(len(o)):
        s, rr = ref_sphere(o[i], d[i], c[i], r[i], float(T[i]))
        assert int(res.disc_sign[i]) == s, i
        assert tuple(bool(x) for x in res.root_in_range[i]) == rr, i
    if family == "tangent":
        assert (res.disc_sign == 0).all()
    assert res.disc_sign.dtype == np.int8 and res.first_root.dtype == np.int8


@pytest.mark.parametrize("bits", [0, 20, 80])
def test_sphere_root_enclosures_contain_roots(bits):
    o, d, c, r, T = sphere_cases("random", 300, np.float64, seed=2)
    res = ray_sphere(o, d, c, r, T)
    lo, hi = res.roots(bits)
    for i in np.flatnonzero(res.disc_sign > 0):
        a, h, k = res.a[i], res.h[i], res.k[i]

        def q(t, a=a, h=h, k=k):
            return a * t * t + 2 * h * t + k

        vertex = -h / a
        for j in range(2):
            assert hi[i, j] - lo[i, j] <= Fraction(1, 2**bits)
            # the quadratic changes sign (or vanishes) across [lo, hi] on the root's side
            assert q(lo[i, j]) * q(hi[i, j]) <= 0
        assert lo[i, 0] <= vertex <= hi[i, 1]
        assert hi[i, 0] <= vertex or lo[i, 0] == hi[i, 0]


def test_sqrt_enclosure_exact_and_bad_input():
    assert sqrt_enclosure(Fraction(9, 4), 10) == (Fraction(3, 2), Fraction(3, 2))
    lo, hi = sqrt_enclosure(2, 50)
    assert lo * lo <= 2 <= hi * hi and hi - lo <= Fraction(1, 2**50)
    with pytest.raises(InvalidArgument, match="negative"):
        sqrt_enclosure(-1, 3)


def test_sphere_nonfinite_and_zero_direction():
    f = np.float32
    o = np.array([[0, 0, -5], [0, 0, -5], [np.nan, 0, 0]], f)
    d = np.array([[0, 0, 1], [0, 0, 0], [0, 0, 1]], f)
    res = ray_sphere(o, d, np.zeros(3, f), np.float32(1))
    assert list(res.disc_sign) == [1, 0, 0]
    assert list(res.first_root) == [0, -1, -1]
    assert list(res.zero_direction) == [False, True, False]
    assert list(res.nonfinite) == [False, False, True]
    # origin inside: only the far root is in range
    res = ray_sphere(np.zeros(3, f), np.array([0, 0, 1], f), np.zeros(3, f), np.float32(1))
    assert list(res.root_in_range[0]) == [False, True]


_SMALL = st.integers(-40, 40)


@settings(max_examples=300, deadline=None)
@given(
    a=_SMALL.filter(bool),
    h=_SMALL,
    k=_SMALL,
    sign=st.sampled_from((-1, 1)),
    c=_SMALL,
    q=st.integers(1, 8),
)
def test_compare_root_against_a_bracketed_root(a, h, k, sign, c, q):
    """sign(r - c) for r = (-h + sign sqrt(h^2 - a k)) / a, against a 2^-200 bracket of r
    (exact when the discriminant is a square); c also at the root itself when r is rational."""
    disc = mpq(h * h - a * k)
    if disc < 0:
        return
    lo_s, hi_s = sqrt_enclosure(disc, 200)
    ends = sorted(((-h + sign * lo_s) / a, (-h + sign * hi_s) / a))
    cands = [mpq(c, q)] + ([ends[0]] if lo_s == hi_s else [])
    for x in cands:
        want = 1 if ends[0] > x else (-1 if ends[1] < x else 0)
        assert want != 0 or lo_s == hi_s  # a 2^-200 bracket decides every irrational case
        assert compare_root(mpq(a), mpq(h), disc, sign, x) == want, (a, h, k, sign, x)


@pytest.mark.parametrize("family", BOX_FAMILIES)
@pytest.mark.parametrize("dtype", DTYPES)
def test_box_readings_match_exact(family, dtype):
    """BoxResult.readings: the filter's correctly rounded readings equal those of the exact
    tier (the Fraction quotients of the exact entry and exit), filtered and forced; a
    kernel's t0 and t1 are stood in for by nearby floats, exact ones and zeros."""
    o, d, T, lo, hi = box_cases(family, 400, dtype, seed=3)
    rng = np.random.default_rng([7, BOX_FAMILIES.index(family)])
    res = ray_box(o, d, T, lo, hi)
    forced = ray_box(o, d, T, lo, hi, force_exact=True)
    enter = np.array([np.nan if x is None else float(x) for x in res.t_enter])
    leave = np.array([np.nan if x is None else float(x) for x in res.t_exit])
    wiggle = rng.choice([0.0, 1.0, -1.0, 3.0], size=(2, enter.size))
    t0 = (enter * (1 + wiggle[0] * np.finfo(dtype).eps)).astype(dtype)
    t1 = (leave * (1 + wiggle[1] * np.finfo(dtype).eps)).astype(dtype)
    t0[rng.random(t0.size) < 0.1] = 0
    rows = res.hit & (rng.random(res.hit.size) < 0.9)
    got = res.readings(t0, t1, rows)
    want = forced.readings(t0, t1, rows)
    assert want[3][rows & forced.hit].all()  # forced: every row by the exact tier
    if family != "wide":  # outside the filter's range are only the "wide" ones
        assert got[3][rows].mean() < 0.05
    for k in range(3):
        np.testing.assert_array_equal(got[k], want[k])
    for i in np.flatnonzero(rows).tolist():
        e, x = res.t_enter[i], res.t_exit[i]
        a, b = float(t0[i]), float(t1[i])
        r0 = exact_quotient(abs(Fraction(a) - Fraction(e)), Fraction(e)) if np.isfinite(a) else None
        if r0 is not None:
            assert got[0][i] == r0, i
        if x is not None and np.isfinite(b):
            assert got[1][i] == exact_quotient(Fraction(b), Fraction(x)), i
            assert got[2][i] == exact_quotient(Fraction(x), Fraction(b)), i
        else:
            assert np.isnan(got[1][i]) and np.isnan(got[2][i])
    assert np.isnan(got[0][~rows]).all()


@pytest.mark.parametrize("family", BOX_FAMILIES)
@pytest.mark.parametrize("dtype", DTYPES)
def test_box_inside_share_matches_exact(family, dtype):
    """BoxResult.inside_share, (t_exit - t_enter) / t_exit rounded once, filtered and forced,
    against the Fraction quotient of the exact entry and exit."""
    o, d, T, lo, hi = box_cases(family, 400, dtype, seed=4)
    res = ray_box(o, d, T, lo, hi)
    rows = np.flatnonzero(res.hit)
    got = res.inside_share(rows)
    forced = ray_box(o, d, T, lo, hi, force_exact=True).inside_share(rows)
    np.testing.assert_array_equal(got, forced)
    for k, i in enumerate(rows.tolist()):
        e, x = res.t_enter[i], res.t_exit[i]
        want = 1.0 if x is None else (0.0 if x == 0 else float(1 - Fraction(e) / Fraction(x)))
        assert got[k] == want, i
