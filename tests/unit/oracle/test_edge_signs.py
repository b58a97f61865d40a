"""edge_signs: the filtered tier against Fraction references, on adversarial coordinates."""

from __future__ import annotations

from fractions import Fraction

import numpy as np
import pytest

from harness.oracle.predicates import edge_signs
from robustray import InvalidArgument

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
