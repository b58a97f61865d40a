"""``edge_margins`` (harness.properties.tolerances) against the same margins in Fractions.

edge_margins computes in integers at one power-of-two scale per row and scales its float
readings back; the reference here works row by row in ``fractions.Fraction`` at the
inputs' own scale. They must agree on every flag, every reading and every exact t, on
lattice rows, mixed scales from subnormal to near the float32 maximum (where the scaled
integers pass 2^1023 and the readings round the rational itself), degenerate faces, rays
parallel to the face's plane, and zero and infinite tolerances.
"""

from __future__ import annotations

import math
from fractions import Fraction

import numpy as np
import pytest
from oracle_cases import cross, dot, sub

from harness.properties.tolerances import edge_margins


def _reference(o, d, p, tol):
    """(outside, inside, parallel_far, degenerate, distance, t, b) of one row."""
    o, d = (tuple(Fraction(float(c)) for c in v) for v in (o, d))
    p = [tuple(Fraction(float(c)) for c in v) for v in p]
    tq = Fraction(float(tol)) if math.isfinite(tol) else None
    nrm = cross(sub(p[1], p[0]), sub(p[2], p[0]))
    if nrm == (0, 0, 0):
        return False, False, False, True, math.nan, None, [math.nan] * 3
    den = dot(d, nrm)
    A = [sub(pi, o) for pi in p]
    num = dot(A[0], cross(A[1], A[2]))
    if den == 0:
        n2 = dot(nrm, nrm)
        par = num != 0 and (tq is None or num * num > tq * tq * n2)
        return (
            False,
            False,
            par,
            False,
            abs(float(num)) / math.sqrt(float(n2)),
            None,
            [math.nan] * 3,
        )
    sgn = 1 if den > 0 else -1
    out, inside, signed, es = False, True, [], []
    for j, k in ((1, 2), (2, 0), (0, 1)):
        e = sgn * dot(d, cross(A[j], A[k]))
        es.append(e)
        L = cross(d, sub(p[k], p[j]))
        L2 = dot(L, L)
        if L2 == 0:
            inside = False
            continue
        beyond = tq is None or e * e > tq * tq * L2
        out |= e < 0 and beyond
        inside &= e > 0 and beyond
        signed.append(-float(e) / math.sqrt(float(L2)))
    dist = max(signed) if signed else math.nan
    return out, inside, False, False, dist, num / den, [float(e / (sgn * den)) for e in es]


def _rows(seed: int, scale: float, n: int = 150):
    rng = np.random.default_rng(seed)

    def pick():
        lattice = rng.integers(-4, 5, (n, 3)) * 0.5
        normal = rng.standard_normal((n, 3))
        scaled = rng.standard_normal((n, 3)) * scale
        tiny = np.full((n, 3), 1e-44) * rng.integers(-3, 4, (n, 3))  # float32 subnormals
        kind = rng.integers(0, 4, (n, 3))
        return np.select([kind == 0, kind == 1, kind == 2], [lattice, normal, scaled], tiny)

    with np.errstate(over="ignore"):
        o, d, p0, p1, p2 = (pick().astype(np.float32) for _ in range(5))
    p2[::7] = p1[::7]  # degenerate faces
    with np.errstate(over="ignore", invalid="ignore"):
        d[::5] = (p1 - p0)[::5]  # rays parallel to an edge (and some to the plane)
    tol = np.abs(rng.standard_normal(n)) * scale * 1e-6
    tol[::11], tol[::13] = np.inf, 0.0
    with np.errstate(invalid="ignore"):
        fine = np.all(np.isfinite(np.concatenate([o, d, p0, p1, p2], axis=1)), axis=1)
    return tuple(x[fine] for x in (o, d, p0, p1, p2, tol))


@pytest.mark.parametrize("scale", [1.0, 1e-30, 3e38, 1e8], ids=["unit", "tiny", "huge", "far"])
@pytest.mark.parametrize("seed", [0, 1])
def test_edge_margins_equal_the_fraction_reference(seed, scale):
    o, d, p0, p1, p2, tol = _rows(seed, scale)
    got = edge_margins(o, d, p0, p1, p2, tol)
    for r in range(o.shape[0]):
        out, inside, par, deg, dist, t, b = _reference(o[r], d[r], (p0[r], p1[r], p2[r]), tol[r])
        assert (got.outside[r], got.inside[r], got.parallel_far[r], got.degenerate[r]) == (
            out,
            inside,
            par,
            deg,
        ), r
        assert got.distance[r] == dist or (math.isnan(dist) and np.isnan(got.distance[r])), r
        assert (got.t[r] is None and t is None) or Fraction(got.t[r]) == t, r
        assert np.array_equal(got.b[r], np.array(b), equal_nan=True), r


def test_edge_margins_of_no_rows():
    empty = np.zeros((0, 3), np.float32)
    got = edge_margins(empty, empty, empty, empty, empty, np.zeros(0))
    assert got.outside.shape == got.distance.shape == (0,) and got.b.shape == (0, 3)
