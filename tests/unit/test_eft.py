"""Error-free transforms and the exact fma, bit-exact against Fraction references."""

from __future__ import annotations

import numpy as np
import pytest

from robustray import FLOAT32, FLOAT64, InvalidArgument, PrecisionMismatch, _eft, eft
from tests.exact import exact, round_to

DTYPES = [(np.float32, np.uint32), (np.float64, np.uint64)]


def _ref_fma(x, y, z, dt):
    q = exact(x) * exact(y) + exact(z)
    neg_zero = (
        q == 0
        and (x == 0 or y == 0)
        and bool(np.signbit(x) ^ np.signbit(y))
        and (z == 0 and bool(np.signbit(z)))
    )
    return round_to(q, dt, negative_zero=neg_zero)


def _check_fma(a, b, c, dt, ut):
    r = eft.fma(a, b, c)
    assert r.dtype == dt
    ref = np.array([_ref_fma(x, y, z, dt) for x, y, z in zip(a, b, c, strict=True)], dtype=dt)
    bad = np.nonzero(r.view(ut) != ref.view(ut))[0]
    assert bad.size == 0, [(a[i], b[i], c[i], r[i], ref[i]) for i in bad[:3]]


def _finite_bits(rng, dt, ut, n):
    x = rng.integers(0, np.iinfo(ut).max, 3 * n, dtype=ut, endpoint=True).view(dt)
    return x[np.isfinite(x)][:n]


@pytest.mark.parametrize(("dt", "ut"), DTYPES)
def test_fma_random_bit_patterns(dt, ut):
    rng = np.random.default_rng(1)
    n = 3000
    a, b, c = (_finite_bits(rng, dt, ut, n) for _ in range(3))
    m = min(len(a), len(b), len(c))
    _check_fma(a[:m], b[:m], c[:m], dt, ut)


@pytest.mark.parametrize(("dt", "ut"), DTYPES)
def test_fma_cancellation_and_subnormals(dt, ut):
    rng = np.random.default_rng(2)
    n = 3000
    sign = rng.choice([-1.0, 1.0], (3, n))
    lo, hi = (-60, 60) if dt is np.float32 else (-500, 500)
    a, b, c = (sign[k] * rng.uniform(1, 2, n) * 2.0 ** rng.integers(lo, hi, n) for k in range(3))
    a, b, c = a.astype(dt), b.astype(dt), c.astype(dt)
    with np.errstate(all="ignore"):
        k = n // 3
        c[:k] = -(a[:k] * b[:k])  # exact cancellation of the rounded product: result = error
        c[k : 2 * k] = np.nextafter(-(a[k : 2 * k] * b[k : 2 * k]), dt(0))
    tiny = np.finfo(dt).tiny
    r = eft.fma(a, b, c)
    assert np.any((np.abs(r) < tiny) & (r != 0)), "no subnormal result exercised"
    _check_fma(a, b, c, dt, ut)


@pytest.mark.parametrize(("dt", "ut"), DTYPES)
def test_fma_signed_zero_and_specials(dt, ut):
    inf, nan = dt(np.inf), dt(np.nan)
    z = dt(0.0)
    assert np.signbit(eft.fma(dt(-0.0), dt(1), dt(-0.0)))
    assert not np.signbit(eft.fma(dt(-0.0), dt(1), z))
    assert not np.signbit(eft.fma(dt(2), dt(3), dt(-6)))
    assert np.isnan(eft.fma(z, inf, dt(1)))
    assert eft.fma(dt(2), dt(3), inf) == inf
    assert np.isnan(eft.fma(dt(2), inf, -inf))
    big = np.finfo(dt).max
    # a*b overflows but the exact a*b + c is finite: a true fma gives a finite result.
    assert eft.fma(big, dt(2), -big) == big
    assert eft.fma(big, dt(2), -inf) == -inf
    assert eft.fma(big, big, z) == inf
    assert np.isnan(eft.fma(nan, dt(1), dt(1)))


def test_fma_float32_double_rounding_case():
    # a*b = 24929/2^14 * 673/2^10 = (2^24 + 1)/2^24 = 1 + 2^-24 exactly, c = 2^-80.
    # float64(a*b + c) rounds to 1 + 2^-24, a float32 tie that goes to even (1.0); the
    # correctly rounded fma is 1 + 2^-23 (the exact value lies above the tie).
    a, b, c = np.float32(24929 / 2**14), np.float32(673 / 2**10), np.float32(2.0**-80)
    with np.errstate(all="ignore"):
        naive = np.float32(np.float64(a) * np.float64(b) + np.float64(c))
    assert naive == np.float32(1)
    assert eft.fma(a, b, c) == np.float32(1 + 2.0**-23)
    assert eft.fma(a, b, np.float32(0)) == np.float32(1)  # the exact tie itself: ties to even


@pytest.mark.parametrize(("dt", "ut"), DTYPES)
def test_two_prod_two_sum_error_free(dt, ut):
    rng = np.random.default_rng(4)
    x = (rng.uniform(-1, 1, 500) * 2.0 ** rng.integers(-30, 30, 500)).astype(dt)
    y = (rng.uniform(-1, 1, 500) * 2.0 ** rng.integers(-30, 30, 500)).astype(dt)
    p, e = eft.two_prod(x, y)
    s, f = eft.two_sum(x, y)
    for arr in (p, e, s, f):
        assert arr.dtype == dt
    for i in range(500):
        assert exact(p[i]) + exact(e[i]) == exact(x[i]) * exact(y[i])
        assert exact(s[i]) + exact(f[i]) == exact(x[i]) + exact(y[i])


def test_difference_of_products_golden():
    f = np.float32
    assert eft.difference_of_products(f(3), f(4), f(2), f(5)) == f(2)
    # a*b - c*d with a*b = c*d rounded equal: (1 + 2^-23)^2 - (1 + 2^-22) = 2^-46 exactly.
    a = f(1 + 2.0**-23)
    assert eft.difference_of_products(a, a, f(1 + 2.0**-22), f(1)) == f(2.0**-46)
    naive = a * a - f(1 + 2.0**-22) * f(1)
    assert naive == 0  # plain arithmetic loses it all
    r = eft.difference_of_products(
        np.float64(0.1), np.float64(0.3), np.float64(0.2), np.float64(0.15)
    )
    assert r.dtype == np.float64
    ref = round_to(exact(0.1) * exact(0.3) - exact(0.2) * exact(0.15), np.float64)
    assert abs(exact(r) - exact(ref)) <= exact(np.spacing(abs(ref)))


@pytest.mark.parametrize("prec", [FLOAT32, FLOAT64], ids=str)
def test_dop_sop_error_bound(prec):
    """|DoP - exact| <= 2u|exact| (Jeannerod et al.), on near-cancelling random inputs."""
    dt = prec.type
    rng = np.random.default_rng(5)
    n = 2000
    a, b = rng.uniform(-2, 2, n).astype(dt), rng.uniform(-2, 2, n).astype(dt)
    c = np.nextafter(a, dt(np.inf))
    d = b.copy()
    r = eft.difference_of_products(a, b, c, d)
    s = eft.sum_of_products(a, b, -c, d)
    assert r.dtype == dt and s.dtype == dt
    u2 = 2 * exact(prec.unit_roundoff)
    for i in range(n):
        ex = exact(a[i]) * exact(b[i]) - exact(c[i]) * exact(d[i])
        assert abs(exact(r[i]) - ex) <= u2 * abs(ex)
        assert abs(exact(s[i]) - ex) <= u2 * abs(ex)


@pytest.mark.parametrize("prec", [FLOAT32, FLOAT64], ids=str)
def test_inner_product_accuracy(prec):
    dt = prec.type
    rng = np.random.default_rng(6)
    n, m = 300, 4
    xs = [rng.uniform(-1, 1, n).astype(dt) for _ in range(2 * m)]
    xs[2] = -xs[0]  # cancellation between the first two pairs
    xs[3] = np.nextafter(xs[1], dt(2))
    r = eft.inner_product(*xs)
    assert r.dtype == dt
    u, g = exact(prec.unit_roundoff), exact(prec.gamma(m))
    for i in range(n):
        terms = [exact(xs[2 * k][i]) * exact(xs[2 * k + 1][i]) for k in range(m)]
        ex = sum(terms)
        assert abs(exact(r[i]) - ex) <= u * abs(ex) + g * g * sum(abs(t) for t in terms)


@pytest.mark.parametrize("prec", [FLOAT32, FLOAT64], ids=str)
def test_compensated_sum(prec):
    dt = prec.type
    rng = np.random.default_rng(7)
    x = (rng.uniform(-1, 1, (200, 5)) * 2.0 ** rng.integers(-20, 20, (200, 5))).astype(dt)
    r = eft.compensated_sum(x, axis=0)
    assert r.dtype == dt and r.shape == (5,)
    u = exact(prec.unit_roundoff)
    for j in range(5):
        col = [exact(v) for v in x[:, j]]
        bound = (2 * u + 200 * u * u * 4) * sum(abs(v) for v in col)
        assert abs(exact(r[j]) - sum(col)) <= bound


def test_scalar_inputs_give_scalars_and_python_floats_convert():
    r = eft.fma(np.float32(2), 3.0, 1)
    assert isinstance(r, np.float32) and r == 7
    p, e = eft.two_prod(np.float64(3), np.float64(5))
    assert isinstance(p, np.float64) and e == 0


def test_bad_input():
    with pytest.raises(PrecisionMismatch, match="b has dtype float32"):
        eft.fma(np.zeros(2), np.zeros(2, np.float32), np.zeros(2))
    with pytest.raises(PrecisionMismatch, match="a="):
        eft.fma(np.arange(2), np.zeros(2), np.zeros(2))
    with pytest.raises(InvalidArgument, match="do not broadcast"):
        eft.fma(np.zeros(2), np.zeros(3), np.zeros(2))
    with pytest.raises(InvalidArgument, match="c=.*list"):
        eft.fma(np.zeros(2), np.zeros(2), [1.0, 2.0])
    with pytest.raises(InvalidArgument, match="Python scalars alone"):
        eft.fma(1.0, 2.0, 3.0)
    with pytest.raises(InvalidArgument, match="even number"):
        eft.inner_product(np.float32(1), np.float32(2), np.float32(3))
    with pytest.raises(InvalidArgument, match="axis"):
        eft.compensated_sum(np.zeros(3), axis=2)


def test_fma64_outside_the_safe_range():
    # Products and addends past fma64's direct range (huge, tiny, subnormal, far apart or
    # cancelling): the scaled computation and its exact fallback, bit for bit.
    rng = np.random.default_rng(9)
    n = 4000

    def operand():
        e = np.select(
            [rng.random(n) < 0.3, rng.random(n) < 0.4, rng.random(n) < 0.5],
            [rng.integers(-1074, -990, n), rng.integers(950, 1024, n), rng.integers(-600, -400, n)],
            rng.integers(-1074, 1024, n),
        )
        v = np.ldexp(rng.uniform(0.5, 1.0, n), e) * rng.choice([-1.0, 1.0], n)
        return np.where(np.isfinite(v), v, 1.0)

    a, b, c = operand(), operand(), operand()
    with np.errstate(all="ignore"):
        p = a * b
        third = n // 3
        c[:third] = np.where(np.isfinite(p[:third]), -p[:third], c[:third])  # cancellations
        c[third : 2 * third] = np.nextafter(c[third : 2 * third], np.inf)
    _check_fma(a, b, c, np.float64, np.uint64)


def test_fma64_results_below_the_least_normal_binade_round_once():
    # Exact results below 2^-1021 (subnormal, or in the least normal binade, where the
    # quantum is 2^-1074 too): cancellations, products of tiny operands, exact ties at half a
    # quantum and results that round to a zero of either sign. Every one reaches the integer
    # tier, and each agrees with the Fraction reference bit for bit.
    rng = np.random.default_rng(11)
    n = 3000

    def operand(lo, hi):
        return np.ldexp(rng.uniform(0.5, 1.0, n), rng.integers(lo, hi, n)) * rng.choice(
            [-1.0, 1.0], n
        )

    a, b, c = operand(-600, -400), operand(-700, -500), operand(-1074, -1000)
    k = n // 4
    with np.errstate(all="ignore"):
        c[:k] = np.nextafter(-(a[:k] * b[:k]), rng.choice([-np.inf, np.inf], k))
    # a b = odd 2^-1075 (halfway between two multiples of 2^-1074) plus an integer c
    # multiple of 2^-1074: a tie to even for every row.
    odd = rng.integers(1, 2**20, k).astype(np.float64) * 2 + 1
    a[k : 2 * k], b[k : 2 * k] = np.ldexp(odd, -560), np.ldexp(1.0, -515)
    c[k : 2 * k] = np.ldexp(rng.integers(-(2**20), 2**20, k).astype(np.float64), -1074)
    # a b = +-2^-1075 exactly and c = 0: a tie between zero and the least subnormal, which
    # rounds to the zero of the product's sign.
    a[2 * k : 3 * k] = np.ldexp(rng.choice([-1.0, 1.0], k), -537)
    b[2 * k : 3 * k], c[2 * k : 3 * k] = np.ldexp(1.0, -538), 0.0
    with np.errstate(all="ignore"):
        _, done = _eft._fma64_scaled(a, b, c)
    assert (~done).sum() > n // 2
    _check_fma(a, b, c, np.float64, np.uint64)
    r = eft.fma(a, b, c)
    assert (r == 0).any() and np.signbit(r[r == 0]).any() and (~np.signbit(r[r == 0])).any()
