"""The double-double filter layer of harness.oracle.filters against exact rationals.

Every bound the layer states is checked exactly (gmpy2.mpq): the error-free transforms are
exact, a DD's ``|hi + lo - x| <= err`` holds for random expressions of every shape the
properties build, a decided sign is the exact sign, and ``round_quotient`` is the correctly
rounded float64 of the exact quotient. Inputs include exact ties, cancellations to zero,
midpoints of float64 spacings and magnitudes at the edges of ``safe_degree``.
"""

from __future__ import annotations

import os
from fractions import Fraction

import numpy as np
import pytest
from gmpy2 import mpq
from hypothesis import given, settings
from hypothesis import strategies as st

from harness.oracle import expansions as xp
from harness.oracle import filters as fl
from harness.oracle import xd

finite64 = st.floats(allow_nan=False, allow_infinity=False, width=64)


def _q(x) -> mpq:
    return mpq(float(x))


def _value(d: fl.DD, i: int) -> mpq:
    v = _q(d.hi[i])
    if d.lo is not None:
        v += _q(d.lo[i])
    return v


def _err(d: fl.DD, i: int) -> mpq:
    """The bound with the slack its own roundings may need: DD's bounds are sums of rounded
    non-negative terms, at most a factor (1 - u)^-k below the exact bound (absorbed by
    DD.sign's factor 2), so the check allows a relative 2^-40."""
    return mpq(0) if d.err is None else _q(d.err[i]) * (1 + mpq(1, 2**40))


def _sign(x: mpq) -> int:
    return (x > 0) - (x < 0)


@settings(max_examples=300, deadline=None)
@given(st.lists(finite64, min_size=2, max_size=2))
def test_two_sum_is_exact(ab):
    a, b = (np.array([x]) for x in ab)
    with np.errstate(all="ignore"):
        s, e = fl.two_sum(a, b)
    if np.isfinite(s[0]):
        assert _q(s[0]) + _q(e[0]) == _q(a[0]) + _q(b[0])
        assert s[0] == a[0] + b[0]


@settings(max_examples=300, deadline=None)
@given(
    st.floats(min_value=2.0**-400, max_value=2.0**400),
    st.floats(min_value=2.0**-400, max_value=2.0**400),
    st.booleans(),
)
def test_two_prod_is_exact(a, b, neg):
    x, y = np.array([-a if neg else a]), np.array([b])
    p, e = fl.two_prod(x, y)
    assert _q(p[0]) + _q(e[0]) == _q(x[0]) * _q(y[0])


def _inputs(rng, n, kind):
    """Float64 arrays of one of several adversarial shapes."""
    if kind == "normal":
        return rng.standard_normal(n) * 2.0 ** rng.integers(-30, 30, n)
    if kind == "integers":  # exact ties and exact zeros after cancellation
        return rng.integers(-8, 9, n).astype(np.float64)
    if kind == "float32":
        return rng.standard_normal(n).astype(np.float32).astype(np.float64)
    if kind == "wide":  # the edges of safe_degree(degree=4)
        e = rng.choice([-187, -150, -40, 0, 40, 200, 244], n)
        return np.ldexp(rng.uniform(0.5, 1.0, n), e) * rng.choice([-1, 1], n)
    raise ValueError(kind)


def _exact_inputs(arrs):
    return [[_q(v) for v in a] for a in arrs]


def _expressions(x, y, z, w):
    """The expression shapes the properties use (each with its exact counterpart)."""
    return {
        "sum": (lambda a, b, c, d: a + b, lambda a, b, c, d: a + b),
        "dop": (lambda a, b, c, d: a * b - c * d, lambda a, b, c, d: a * b - c * d),
        "cube": (lambda a, b, c, d: (a - b) * (c - d) * (a + d), None),
        "chain": (lambda a, b, c, d: ((a * b + c) * a - b) * (d - c), None),
        "cancel": (lambda a, b, c, d: (a * b + c) - (a * b + c), None),
        "square": (lambda a, b, c, d: (a * a - b * c) * (a * a - b * c) - d, None),
    }


@pytest.mark.parametrize("kind", ["normal", "integers", "float32", "wide"])
def test_dd_bounds_and_signs(kind):
    rng = np.random.default_rng(["normal", "integers", "float32", "wide"].index(kind))
    n = 400
    arrs = [_inputs(rng, n, kind) for _ in range(4)]
    ex = _exact_inputs(arrs)
    safe = fl.safe_degree(np.stack(arrs, axis=1), degree=4, float32=False)
    decided_any = 0
    for name, (f, _) in _expressions(*arrs).items():
        d = f(*(fl.DD(a) for a in arrs))
        s, dec = d.sign()
        for i in np.flatnonzero(safe):
            x = f(*(ex[k][i] for k in range(4)))
            assert abs(_value(d, i) - x) <= _err(d, i), (name, i)
            if dec[i]:
                assert s[i] == _sign(x), (name, i)
        decided_any += int(dec[safe].sum())
        if name == "cancel":
            # an exact zero with rounded low parts: never decided, always sent on
            assert not (dec & safe & (d.err is not None)).any() or kind == "integers"
    assert decided_any > 0


def test_dd_exact_values_decide_ties():
    # Plain sums and products of two floats are exact (err None): a tie with a float bound
    # is decided, which is what interval point operands need.
    a = np.array([0.1, 3.0, -2.0, 5e-300])
    b = np.array([0.2, -3.0, 2.0, 1e-300])
    assert (fl.DD(a) + b).err is None and (fl.DD(a) * b).err is None
    diff = (fl.DD(a) * b) - (fl.DD(b) * a)  # exactly zero, but through rounded low parts
    s, dec = diff.sign()
    assert not dec.any()
    tie = fl.DD(a) + b - (a + b)  # exact sum minus its rounding: the rounding error's sign
    s, dec = tie.sign()
    for i in range(4):
        if dec[i]:
            assert s[i] == _sign(_q(a[i]) + _q(b[i]) - _q(a[i] + b[i]))


def test_safe_degree_bounds():
    x = np.array([[1.0], [2.0**-189], [2.0**-188], [2.0**245], [2.0**246], [0.0], [np.inf]])
    ok = fl.safe_degree(x, degree=4, float32=False)
    assert ok.tolist() == [True, False, True, True, False, True, False]
    # float32 inputs of degree <= 6 are all admitted (their grid is 2^-149)
    f32 = np.array([[float(np.float32(2.0**-149))], [float(np.finfo(np.float32).max)]])
    assert fl.safe_degree(f32, degree=6, float32=True).all()
    assert not fl.safe_degree(f32[:1], degree=8, float32=True).any()


def _exact_round(x: mpq) -> float:
    return float(Fraction(int(x.numerator), int(x.denominator)))


@pytest.mark.parametrize("kind", ["normal", "integers", "float32", "wide"])
def test_round_quotient_is_correctly_rounded(kind):
    rng = np.random.default_rng(10 + ["normal", "integers", "float32", "wide"].index(kind))
    n = 500
    arrs = [_inputs(rng, n, kind) for _ in range(4)]
    ex = _exact_inputs(arrs)
    safe = fl.safe_degree(np.stack(arrs, axis=1), degree=4, float32=False)
    a, b, c, d = (fl.DD(v) for v in arrs)
    num = a * b - c
    den = c * d + a
    q, dec = fl.round_quotient(num, den)
    checked = 0
    for i in np.flatnonzero(safe & dec):
        en = ex[0][i] * ex[1][i] - ex[2][i]
        ed = ex[2][i] * ex[3][i] + ex[0][i]
        want = 0.0 if en == 0 else _exact_round(en / ed)
        assert q[i] == want and str(q[i]) == str(want), i
        checked += 1
    assert checked > 0.5 * n if kind != "integers" else checked > 0.2 * n


def test_round_quotient_ties_and_midpoints():
    # Quotients exactly at a midpoint between two float64 (ties to even) and one spacing
    # away from it, with exact numerators: the filter decides them or sends them on.
    one = np.ones(6)
    mids = np.array(
        [1 + 2.0**-53, 1 + 3 * 2.0**-53, 1 - 2.0**-54, 3.0, 2.0**-52, -(1 + 2.0**-53)]
    )  # numerators as exact sums hi + lo
    num = fl.DD(one) + (mids - 1.0)
    q, dec = fl.round_quotient(num, fl.DD(one))
    for i in range(6):
        x = mpq(1) + _q(mids[i] - 1.0)
        if dec[i]:
            assert q[i] == _exact_round(x)
    assert dec.all()  # exact sums: every tie is decided by parity


def test_round_quotient_refuses_zero_and_tiny_denominators():
    num = fl.DD(np.array([1.0, 1.0, 0.0]))
    den = fl.DD(np.array([0.0, 2.0**-1000, 3.0]))
    q, dec = fl.round_quotient(num, den)
    assert dec.tolist() == [False, False, True] and q[2] == 0.0


def test_force_exact_switch(monkeypatch):
    monkeypatch.delenv(fl.ENV_FORCE_EXACT, raising=False)
    assert not fl.exact_forced()
    with fl.force_exact():
        assert fl.exact_forced() and fl.resolve_force(None) and not fl.resolve_force(False)
        with fl.force_exact(False):
            assert not fl.exact_forced()
    assert not fl.resolve_force(None)
    monkeypatch.setenv(fl.ENV_FORCE_EXACT, "1")
    assert fl.exact_forced()
    monkeypatch.setenv(fl.ENV_FORCE_EXACT, "0")
    assert not fl.exact_forced()
    assert os.environ[fl.ENV_FORCE_EXACT] == "0"


# ---------------------------------------------------------------------------------------------
# XD: double-doubles with their own exponent, over the whole float64 range.


def _xd_value(x: xd.XD, i: int) -> mpq:
    e = int(x.exp[i])
    scale = mpq(2) ** e if e >= 0 else mpq(1, 2 ** (-e))
    return _value(x.m, i) * scale


def _xd_err(x: xd.XD, i: int) -> mpq:
    e = int(x.exp[i])
    scale = mpq(2) ** e if e >= 0 else mpq(1, 2 ** (-e))
    return _err(x.m, i) * scale


def _full_range(rng, n, kind):
    """Float64 arrays over the whole range: huge, tiny, subnormal, zero, near overflow, or
    a mix; integers and halves for exact ties and cancellations."""
    if kind == "mixed":
        e = rng.integers(-1074, 1020, n)
        v = np.ldexp(rng.uniform(0.5, 1.0, n), e) * rng.choice([-1, 1], n)
        v[rng.random(n) < 0.1] = 0.0
        return v
    if kind == "subnormal":
        return rng.integers(-(2**20), 2**20, n) * 5e-324
    if kind == "extreme":
        return rng.choice([5e-324, -5e-324, 2.0**-1022, 1.7976931348623157e308, -1e308, 0.0], n)
    if kind == "halves":
        return rng.integers(-8, 9, n) / 2.0
    raise ValueError(kind)


_XD_KINDS = ["mixed", "subnormal", "extreme", "halves"]


def _xd_operands(kind, seed, n):
    """Four arrays of ``n`` operands of ``kind`` (:func:`_full_range`, drawn from the seed
    ``seed`` plus the kind's index) and their exact values."""
    rng = np.random.default_rng(seed + _XD_KINDS.index(kind))
    arrs = [_full_range(rng, n, kind) for _ in range(4)]
    return arrs, _exact_inputs(arrs)


def _xd_expressions():
    return {
        "sum": lambda a, b, c, d: a + b,
        "dop": lambda a, b, c, d: a * b - c * d,
        "fma": lambda a, b, c, d: a * b + c,
        "cube": lambda a, b, c, d: (a - b) * (c - d) * (a + d),
        "chain": lambda a, b, c, d: ((a * b + c) * a - b) * (d - c),
        "cancel": lambda a, b, c, d: (a * b + c) - (a * b + c),
        "square": lambda a, b, c, d: (a * a - b * c) * (a * a - b * c) - d,
    }


@pytest.mark.parametrize("kind", _XD_KINDS)
def test_xd_bounds_and_signs_over_the_whole_range(kind):
    n = 300
    arrs, ex = _xd_operands(kind, 30, n)
    decided = 0
    for name, f in _xd_expressions().items():
        with np.errstate(all="ignore"):
            x = f(*(xd.XD.of(a) for a in arrs))
        s, dec = x.sign()
        for i in range(n):
            want = f(*(ex[k][i] for k in range(4)))
            if np.isfinite(x.m.hi[i]) and (x.m.err is None or np.isfinite(x.m.err[i])):
                assert abs(_xd_value(x, i) - want) <= _xd_err(x, i), (name, i)
            if dec[i]:
                assert s[i] == _sign(want), (name, i, kind)
        decided += int(dec.sum())
        nz = x.m.hi != 0
        assert (np.abs(x.m.hi[nz]) >= 0.5).all() and (np.abs(x.m.hi[nz]) < 1).all()
    assert decided > 0


def test_xd_exact_values_and_zeros():
    a = np.array([5e-324, 1e308, -3.0, 0.0, 2.0**-1022])
    b = np.array([1e308, 1e308, 3.0, 7.0, -(2.0**-1022)])
    prod = xd.XD.of(a) * b
    assert prod.m.err is None  # a product of two floats is exact at any magnitude
    for i in range(5):
        assert _xd_value(prod, i) == _q(a[i]) * _q(b[i])
    # exactly zero through exact steps (operands within 2^900 of each other, past the
    # float64 range in between): decided 0
    zero = xd.XD.of(a[1:]) + b[1:] - b[1:] - a[1:]
    s, dec = zero.sign()
    assert dec.all() and (s == 0).all()
    # the smallest subnormal against the largest float: the far operand becomes a bound
    far = xd.XD.of(np.array([1e308])) - np.array([5e-324])
    s, dec = far.sign()
    assert dec.all() and s[0] == 1 and far.m.err is not None


def test_xd_where_and_abs():
    a, b = xd.XD.of(np.array([-2.0, 3.0])), xd.XD.of(np.array([5.0, -7.0]) * 1e-300)
    w = xd.XD.where(np.array([True, False]), a, b)
    assert _xd_value(w, 0) == -2 and _xd_value(w, 1) == _q(-7e-300)
    s, _ = w.sign()
    m = w.abs_by(s)
    assert _xd_value(m, 0) == 2 and _xd_value(m, 1) == _q(7e-300)


@pytest.mark.parametrize("kind", _XD_KINDS)
def test_xd_quotient_is_correctly_rounded(kind):
    n = 300
    arrs, ex = _xd_operands(kind, 40, n)
    a, b, c, d = (xd.XD.of(v) for v in arrs)
    with np.errstate(all="ignore"):
        q, dec = xd.xd_quotient(a * b - c, c * d + a)
    checked = 0
    for i in np.flatnonzero(dec):
        en = ex[0][i] * ex[1][i] - ex[2][i]
        ed = ex[2][i] * ex[3][i] + ex[0][i]
        assert ed != 0 or en == 0  # 0 / 0 reads as 0
        want = 0.0 if en == 0 else _exact_round(en / ed)
        assert q[i] == want and str(q[i]) == str(want), (kind, i)
        checked += 1
    assert checked > 0.3 * n


def test_xd_quotient_in_the_subnormals():
    # Quotients landing in the subnormals (ties included: odd multiples of 2^-1075) and
    # below half the least subnormal: correctly rounded, with the quotient's sign on zero.
    rng = np.random.default_rng(50)
    n = 400
    k = rng.integers(-(2**20), 2**20, n).astype(np.float64)  # multiples of 2^-1075 as k/2
    e_num = rng.integers(-120, -80, n)
    num = np.ldexp(k, e_num)
    den = np.ldexp(rng.choice([1.0, 3.0, -5.0, 7.0], n), e_num + rng.integers(1030, 1070, n))
    num[:40] = np.ldexp(rng.choice([-1.0, 1.0], 40), -1000)
    den[:40] = 2.0**80  # 2^-1080: a signed zero
    q, dec = xd.xd_quotient(xd.XD.of(num), xd.XD.of(den))
    subnormal = 0
    for i in np.flatnonzero(dec):
        want = _exact_round(_q(num[i]) / _q(den[i]))
        assert q[i] == want and str(q[i]) == str(want), (i, num[i], den[i])
        subnormal += 0 < abs(want) < 2.0**-1022
    assert dec.mean() > 0.9 and subnormal > 100


@pytest.mark.parametrize("kind", ["normal", "integers", "float32", "wide"])
@pytest.mark.parametrize("n_terms", [2, 3, 4, 8])
def test_exact_sum_bound_and_cancellation(kind, n_terms):
    """exact_sum's DD lies within its bound of the exact sum, also where the terms cancel
    to far below their magnitudes (products of a float near a / d with d, minus a), and its
    sign is decided there."""
    rng = np.random.default_rng([n_terms, ["normal", "integers", "float32", "wide"].index(kind)])
    n = 300
    terms = [_inputs(rng, n, kind) for _ in range(n_terms)]
    if n_terms == 4:  # t d - a with t = fl(a / d): the leading products cancel
        a, d = terms[0], np.where(terms[1] == 0, 1.0, terms[1])
        p, q = fl.two_prod(a / d, d)
        terms = [p, q, -a, np.zeros(n)]
    with np.errstate(all="ignore"):
        x = xp.exact_sum(*terms)
    s, dec = x.sign()
    for i in range(n):
        exact = sum((_q(t[i]) for t in terms), mpq(0))
        assert abs(_value(x, i) - exact) <= _err(x, i), i
        if dec[i]:
            assert s[i] == _sign(exact), i
    if n_terms == 2:
        assert x.err is None  # one two_sum: exact
    if n_terms == 4 and kind == "normal":
        assert dec.mean() > 0.9  # DD arithmetic would leave these undecided


@pytest.mark.parametrize("kind", ["normal", "integers", "wide"])
@pytest.mark.parametrize("keep", [1, 2, 3])
def test_compress_bound(kind, keep):
    """compress keeps ``keep`` terms within its bound of the exact sum, and with three
    passes the bound is of order u^3 of the terms' magnitudes (what tri.t_bound's float64
    filter needs after t cancels 52 bits)."""
    rng = np.random.default_rng([keep, ["normal", "integers", "wide"].index(kind)])
    n = 200
    xs = [_inputs(rng, n, kind) for _ in range(4)]
    ys = [_inputs(rng, n, kind) for _ in range(4)]
    terms = xp.expansion_product(xs[:2], ys[:2]) + xp.expansion_product(xs[2:], ys[2:])
    top, err = xp.compress(terms, keep)
    assert len(top) == keep and err.dtype == np.float64
    mag = sum(np.abs(t) for t in terms)
    for i in range(n):
        exact = sum((_q(t[i]) for t in terms), mpq(0))
        assert abs(sum((_q(t[i]) for t in top), mpq(0)) - exact) <= _q(err[i]), i
        if keep == 3 and mag[i] > 0:
            assert err[i] <= 2.0**-140 * mag[i], i


def test_two_tiers_sends_the_filter_only_safe_rows_and_the_exact_tier_the_rest():
    answered = np.array([True, False, False, False, False])
    safe_rows = np.array([True, True, True, False, True])
    sent = {}

    def filtered(rows):
        sent["filter"] = rows.tolist()
        decided = rows % 2 == 1  # the filter settles rows 1 and 3 of those it is sent
        return decided, rows * 10, rows > 2

    def exact_tier(rows):
        sent["exact"] = rows.tolist()
        return -rows, rows < 0

    value = np.zeros(5, dtype=np.int64)
    flag = np.zeros(5, dtype=bool)
    by_filter = fl.two_tiers(
        answered, lambda: safe_rows, filtered, exact_tier, (value, flag), force_exact=False
    )
    assert sent == {"filter": [1, 2, 4], "exact": [2, 3, 4]}
    assert by_filter.tolist() == [True, True, False, False, False]
    assert value.tolist() == [0, 10, -2, -3, -4]
    assert flag.tolist() == [False, False, False, False, False]


def test_two_tiers_forced_asks_neither_the_safe_range_nor_the_filter():
    def never(*_):
        raise AssertionError("the filter side was consulted with the exact tier forced")

    value = np.zeros(3, dtype=np.int64)
    by_filter = fl.two_tiers(
        np.array([False, True, False]),
        never,
        never,
        lambda rows: (rows + 1,),
        (value,),
        force_exact=True,
    )
    assert by_filter.tolist() == [False, True, False]
    assert value.tolist() == [1, 0, 3]
