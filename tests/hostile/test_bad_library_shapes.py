"""The library's arguments broadcast only as documented: a (3,) vector or a scalar is shared by
every row, and every batched argument has the same N. Anything else (a (1, 3) ray with two
tmax, numpy's outer broadcasting of (2, 1) against (3,)) is InvalidArgument naming the
arguments, never more answers than rays."""

from __future__ import annotations

import numpy as np
import pytest

import robustray as rr
from robustray.errors import InvalidArgument

F = np.float32


def a(*rows):
    return np.array(rows, F)


ONE_RAY = dict(origins=a([0.25, 0.25, 1]), directions=a([0, 0, -1]))
TRI = dict(p0=a(0, 0, 0), p1=a(1, 0, 0), p2=a(0, 1, 0))
TWO_TMAX = a(10, 0.5)

CALLS = [
    (
        "intersect_triangle: one ray, two tmax",
        lambda: rr.intersect_triangle(**ONE_RAY, tmax=TWO_TMAX, **TRI),
        "row counts differ \\(origins has 1, directions has 1, tmax has 2\\)",
    ),
    (
        "intersect_triangle: one ray, two triangles",
        lambda: rr.intersect_triangle(
            **ONE_RAY, tmax=F(10), **{**TRI, "p0": a([0, 0, 0], [0, 0, 1])}
        ),
        "row counts differ .*p0 has 2",
    ),
    (
        "intersect_box: one ray, two tmax",
        lambda: rr.intersect_box(**ONE_RAY, tmax=TWO_TMAX, pmin=a(0, 0, 0), pmax=a(1, 1, 1)),
        "row counts differ .*tmax has 2",
    ),
    (
        "intersect_sphere: one ray, two radii",
        lambda: rr.intersect_sphere(**ONE_RAY, tmax=F(10), radius=a(1, 2)),
        "row counts differ .*radius has 2",
    ),
    (
        "offset_ray_origin: one point, two normals",
        lambda: rr.offset_ray_origin(
            a([0, 0, 0]), a([0, 0, 0]), a([0, 0, 1], [0, 1, 0]), a(0, 0, 1)
        ),
        "row counts differ .*n has 2",
    ),
    (
        "two_sum: (2, 1) against (3,)",
        lambda: rr.two_sum(np.ones((2, 1), F), np.ones(3, F)),
        "do not broadcast \\(a \\(2, 1\\), b \\(3,\\)\\)",
    ),
    (
        "fma: (1,) against (2,)",
        lambda: rr.fma(np.ones(1, F), np.ones(2, F), F(1)),
        "do not broadcast \\(a \\(1,\\), b \\(2,\\), c \\(\\)\\)",
    ),
    (
        "Interval: one low, two highs",
        lambda: rr.Interval(np.zeros(1, F), np.ones(2, F)),
        "do not broadcast \\(low \\(1,\\), high \\(2,\\)\\)",
    ),
    (
        "EFloat: two values, one error",
        lambda: rr.EFloat(np.ones(2, F), np.zeros(1, F)),
        "do not broadcast \\(v \\(2,\\), err \\(1,\\)\\)",
    ),
]


@pytest.mark.parametrize("what, call, message", CALLS, ids=[c[0] for c in CALLS])
def test_undocumented_broadcasting_is_invalid(what, call, message):
    # Before: every one of these answered, for as many cases as the longest argument.
    with pytest.raises(InvalidArgument, match=message):
        call()


def test_documented_sharing_still_broadcasts():
    h = rr.intersect_triangle(
        origins=a([0.25, 0.25, 1], [2, 2, 1]), directions=a(0, 0, -1), tmax=F(10), **TRI
    )
    assert h.t.shape == (2,) and h.t.dtype == F
    assert np.isfinite(h.t[0]) and np.isinf(h.t[1])
    s, e = rr.two_sum(np.ones(3, F), F(1))
    assert s.shape == e.shape == (3,) and s.dtype == F
