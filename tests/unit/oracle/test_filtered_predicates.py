"""edge_signs and offset_side: the filtered tier against Fraction references and the forced
exact tier, on adversarial inputs (exact zeros and ties, subnormals, huge exponents)."""

from __future__ import annotations

from fractions import Fraction

import numpy as np
import pytest

import robustray.offset as roff
from harness.oracle.predicates import edge_signs, offset_side
from robustray import InvalidArgument
from robustray.precision import FLOAT32, FLOAT64

_KINDS = ("normal", "integers", "collinear", "subnormal", "huge", "underflow")


def _coords(kind, n, dtype, rng):
    """Three (x, y) vertex coordinates per row, of one adversarial shape."""
    if kind == "normal":
        c = rng.standard_normal((n, 6))
    elif kind == "integers":  # exact zeros and ties of the edge functions
        c = rng.integers(-3, 4, (n, 6)).astype(np.float64)
    elif kind == "collinear":  # a vertex on the line through the origin and another
        c = rng.standard_normal((n, 6))
        c[:, 3:6] = c[:, 0:3] * rng.choice([0.5, 2.0, -1.0], (n, 1))
    elif kind == "subnormal":
        c = rng.standard_normal((n, 6)) * np.finfo(dtype).tiny * 2.0**-3
    elif kind == "huge":
        c = rng.uniform(-1, 1, (n, 6)) * 2.0**-4 * float(np.finfo(dtype).max)
    elif kind == "underflow":  # products near the smallest normal
        c = rng.standard_normal((n, 6)) * np.sqrt(np.finfo(dtype).tiny)
    else:
        raise ValueError(kind)
    c = c.astype(dtype)
    return [c[:, k] for k in range(3)], [c[:, 3 + k] for k in range(3)]


def _reference(xs, ys, i, tiny):
    x = [Fraction(float(a[i])) for a in xs]
    y = [Fraction(float(a[i])) for a in ys]
    e = [x[a] * y[b] - y[a] * x[b] for a, b in ((1, 2), (2, 0), (0, 1))]
    det = sum(e)
    small = any(v != 0 and (abs(v) < tiny or (det != 0 and abs(v / det) < tiny)) for v in e)
    return [(v > 0) - (v < 0) for v in e], small


@pytest.mark.parametrize("kind", _KINDS)
@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_edge_signs_match_reference(kind, dtype):
    rng = np.random.default_rng([_KINDS.index(kind), np.dtype(dtype).itemsize])
    xs, ys = _coords(kind, 300, dtype, rng)
    tiny = float(np.finfo(dtype).tiny)
    got = edge_signs(xs, ys, tiny)
    forced = edge_signs(xs, ys, tiny, force_exact=True)
    assert not forced.filter_decided.any()
    np.testing.assert_array_equal(got.signs, forced.signs)
    np.testing.assert_array_equal(got.small, forced.small)
    assert got.signs.dtype == np.int8
    for i in range(300):
        if got.nonfinite[i]:
            continue
        signs, small = _reference(xs, ys, i, Fraction(tiny))
        assert got.signs[i].tolist() == signs, i
        assert bool(got.small[i]) == small, i
    if kind in ("normal", "integers", "collinear"):
        assert got.filter_decided.mean() > 0.95
    if kind == "integers":
        assert (got.signs == 0).any()  # exact zeros, decided by the grid


def test_edge_signs_nonfinite_and_bad_input():
    xs = [np.array([1.0, np.inf]), np.array([2.0, 1.0]), np.array([0.0, 0.0])]
    ys = [np.array([1.0, 1.0]), np.array([0.0, 1.0]), np.array([3.0, 0.0])]
    got = edge_signs(xs, ys, 2.0**-1022)
    assert got.nonfinite.tolist() == [False, True]
    assert got.signs[1].tolist() == [0, 0, 0]
    with pytest.raises(InvalidArgument, match="tiny"):
        edge_signs(xs, ys, 3.0)
    with pytest.raises(InvalidArgument, match="3 coordinate arrays"):
        edge_signs(xs[:2], ys, 2.0**-1022)


_OFFSET_KINDS = ("normal", "lattice", "zero_error", "subnormal", "huge", "misplaced")


def _offset_cases(kind, n, dtype, rng):
    """pbrt's OffsetRayOrigin inputs and its output, or a perturbed output (``misplaced``:
    origins moved back onto and beyond the box's plane, to exercise 0 and negative
    margins)."""
    dt = np.dtype(dtype)
    p = rng.standard_normal((n, 3))
    pe = np.abs(rng.standard_normal((n, 3))) * 2.0**-20
    nrm = rng.standard_normal((n, 3))
    w = rng.standard_normal((n, 3))
    if kind == "lattice":  # exact ties: w . n = 0, zero margins
        p, nrm, w = (np.round(x * 2) / 2 for x in (p, nrm, w))
        pe = np.round(pe * 2**21) / 2**21
    elif kind == "zero_error":
        pe[rng.random(n) < 0.5] = 0
    elif kind == "subnormal":
        s = float(np.finfo(dt).tiny) * 2.0**-2
        p, pe = p * s, np.abs(rng.standard_normal((n, 3))) * s
    elif kind == "huge":
        s = float(np.finfo(dt).max) * 2.0**-8
        p, pe = p * s, pe * s
    p, pe, nrm, w = (x.astype(dt) for x in (p, pe, nrm, w))
    with np.errstate(all="ignore"):
        po = roff.offset_ray_origin(p, pe, nrm, w, prec=FLOAT32 if dt == np.float32 else FLOAT64)
    if kind == "misplaced":
        po = np.where(rng.random((n, 1)) < 0.5, p, (2 * p - po).astype(dt))
    return po, p, pe, nrm, w


def _offset_reference(po, p, pe, nrm, w, i):
    PO, P, E, N, W = ([Fraction(float(v)) for v in a[i]] for a in (po, p, pe, nrm, w))
    s = 1 if sum(W[k] * N[k] for k in range(3)) >= 0 else -1
    moved = s * sum((PO[k] - P[k]) * N[k] for k in range(3))
    reach = sum(abs(N[k]) * E[k] for k in range(3))
    margin = moved - reach
    ratio = float(moved / reach) if reach else (np.inf if moved > 0 else 0.0)
    return (margin > 0) - (margin < 0), ratio


@pytest.mark.parametrize("kind", _OFFSET_KINDS)
@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_offset_side_matches_reference(kind, dtype):
    rng = np.random.default_rng([_OFFSET_KINDS.index(kind), np.dtype(dtype).itemsize, 5])
    args = _offset_cases(kind, 300, dtype, rng)
    got = offset_side(*args)
    forced = offset_side(*args, force_exact=True)
    assert not forced.filter_decided.any()
    np.testing.assert_array_equal(got.margin_sign, forced.margin_sign)
    np.testing.assert_array_equal(got.offset_over_reach, forced.offset_over_reach)
    assert got.margin_sign.dtype == np.int8 and got.offset_over_reach.dtype == np.float64
    for i in range(300):
        if got.nonfinite[i]:
            assert np.isnan(got.offset_over_reach[i])
            continue
        sign, ratio = _offset_reference(*args, i)
        assert got.margin_sign[i] == sign, i
        assert got.offset_over_reach[i] == ratio, i
    if kind in ("normal", "lattice", "zero_error", "misplaced"):
        assert got.filter_decided.mean() > 0.95
    if kind == "misplaced":
        assert (got.margin_sign <= 0).any()
    rows = np.flatnonzero(got.margin_sign <= 0)[:5]
    margin, shortfall = got.exact_at(rows)
    for m, s, i in zip(margin, shortfall, rows.tolist(), strict=True):
        assert (m > 0) - (m < 0) == got.margin_sign[i]
        assert s >= 0  # a margin <= 0 falls short of the reach by a non-negative share


def test_offset_side_bad_input():
    a = np.zeros((2, 3))
    with pytest.raises(InvalidArgument, match="one precision"):
        offset_side(a, a, a, a, a.astype(np.float32))
    with pytest.raises(InvalidArgument, match="shape"):
        offset_side(a, a, a, a, np.zeros((3, 3)))
