"""products_in_range, the range assumption of Kahan's DifferenceOfProducts, against mpq.

Each endpoint product must be 0 or lie in [tiny / u, max] of the working precision. The
cases sit at both ends: products exactly at them, one ulp of an operand either side,
products that overflow float64 (certified outside without the exact tier) and products of
float32 operands, which float64 holds exactly.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
from gmpy2 import mpq

from harness.oracle.filters import force_exact
from harness.properties.enclosure import products_in_range
from robustray.precision import FLOAT32, FLOAT64


def _operands(prec, n, rng):
    dt = prec.dtype.type
    info = np.finfo(dt)
    tiny_u = float(info.tiny) / float(prec.unit_roundoff)
    big = float(info.max)
    x = np.ldexp(rng.uniform(1.0, 2.0, n), rng.integers(-20, 20, n)).astype(dt)
    # y puts x y at the lower or upper end, then nudged by an ulp or left exact.
    end = np.where(rng.random(n) < 0.5, tiny_u, big)
    y = (end / x.astype(np.float64)).astype(dt)
    step = rng.integers(-2, 3, n)
    y = np.where(step > 0, np.nextafter(y, dt(np.inf)), y)
    y = np.where(step < 0, np.nextafter(y, dt(-np.inf)), y)
    y = np.where(step == 2, y * dt(4), y)  # overflows past max (inf in float64 for float64)
    y[::7] = 0
    return x.astype(dt), y.astype(dt)


def _reference(prec, x, y):
    info = np.finfo(prec.dtype)
    tiny = mpq(float(info.tiny)) / mpq(float(prec.unit_roundoff))
    big = mpq(float(info.max))
    out = []
    for a, b in zip(x.tolist(), y.tolist(), strict=True):
        if not (np.isfinite(a) and np.isfinite(b)):
            out.append(False)
            continue
        p = mpq(a) * mpq(b)
        out.append(p == 0 or tiny <= abs(p) <= big)
    return np.array(out)


@pytest.mark.parametrize("prec", [FLOAT32, FLOAT64], ids=lambda p: p.name)
def test_products_in_range_matches_mpq_at_both_ends(prec):
    rng = np.random.default_rng(3)
    with np.errstate(all="ignore"):
        x, y = _operands(prec, 3000, rng)
    pair = (SimpleNamespace(low=x, high=x), SimpleNamespace(low=y, high=y))
    want = _reference(prec, x, y)
    assert want.any() and (~want).any()
    with np.errstate(all="ignore"):
        ok, sent = products_in_range(prec, pair)
        with force_exact():
            forced, forced_sent = products_in_range(prec, pair)
    np.testing.assert_array_equal(ok, want)
    np.testing.assert_array_equal(forced, want)
    assert forced_sent[np.isfinite(y)].all()
    # Only products within a factor 2 of an end of float64 operands go exact; float32
    # products never do, nor do float64 products that overflow.
    if prec is FLOAT32:
        assert not sent.any()
    else:
        with np.errstate(over="ignore"):
            assert not sent[np.isinf(x.astype(np.float64) * y)].any()
        assert sent.sum() < sent.size
