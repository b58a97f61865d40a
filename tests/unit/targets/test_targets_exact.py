"""The exact target against an independent Fraction derivation, and its closed semantics."""

from __future__ import annotations

from fractions import Fraction

import numpy as np
from targets_helpers import one_triangle, rays

from harness.targets import load_target


def _plane_t(o, d, p0, p1, p2):
    """t by the plane equation (a different formula from the target's Moller-Trumbore)."""
    F = [[Fraction(float(c)) for c in row] for row in (o, d, p0, p1, p2)]
    o, d, p0, p1, p2 = F
    e1 = [p1[i] - p0[i] for i in range(3)]
    e2 = [p2[i] - p0[i] for i in range(3)]
    n = [
        e1[1] * e2[2] - e1[2] * e2[1],
        e1[2] * e2[0] - e1[0] * e2[2],
        e1[0] * e2[1] - e1[1] * e2[0],
    ]
    return sum((p0[i] - o[i]) * n[i] for i in range(3)) / sum(d[i] * n[i] for i in range(3))


def test_exact_t_matches_the_plane_equation_and_rounds_correctly():
    rng = np.random.default_rng(9)
    v = rng.normal(size=(3, 3)).astype(np.float32)
    f = np.array([[0, 1, 2]], np.int32)
    centroid = v.astype(np.float64).mean(0)
    n = 200
    o = rng.normal(size=(n, 3)) * 3
    d = centroid + rng.normal(size=(n, 3)) * 0.2 - o
    r = rays(o, d, np.full(n, np.inf))
    scene = load_target("exact").build(v, f)
    exact = scene.raw.intersect_exact(*r)
    rounded = scene.intersect(*r)
    hits = 0
    for i, h in enumerate(exact):
        if h is None:
            assert rounded["prim"][i] == -1
            continue
        hits += 1
        t = _plane_t(r[0][i], r[1][i], *v)
        assert Fraction(int(h[0].numerator), int(h[0].denominator)) == t
        assert rounded["t"][i] == float(t)  # Fraction -> float is correctly rounded
    assert hits > n // 5


def test_closed_triangle_edges_and_vertices_belong_to_it():
    scene = load_target("exact").build(*one_triangle())
    below_zero = float(np.nextafter(np.float32(0), np.float32(-1)))
    o = [[0, 0, 1], [0.5, 0, 1], [0.5, 0.5, 1], [0.5, below_zero, 1], [0.5, 0.5000001, 1]]
    res = scene.intersect(*rays(o, [[0, 0, -1]] * 5, [10] * 5))
    assert res["prim"].tolist() == [0, 0, 0, -1, -1]


def test_ties_go_to_the_lowest_index_and_degenerate_cases_miss():
    v, f = one_triangle()
    v = np.vstack([v, [[0, 0, 0], [1, 1, 0], [2, 2, 0]]]).astype(np.float32)
    f2 = np.array([[3, 4, 5], [0, 1, 2], [0, 1, 2]], np.int32)  # face 0 is degenerate
    scene = load_target("exact").build(v, f2)
    o = [[0.25, 0.25, 1], [-1, 0.25, 0]]  # the second lies in the plane: parallel, a miss
    res = scene.intersect(*rays(o, [[0, 0, -1], [1, 0, 0]], [10, 10]))
    assert res["prim"].tolist() == [1, -1]
    assert scene.occluded(*rays(o, [[0, 0, -1], [1, 0, 0]], [10, 10])).tolist() == [True, False]


def test_hit_needs_t_strictly_positive():
    scene = load_target("exact").build(*one_triangle())
    res = scene.intersect(*rays([[0.25, 0.25, 0]], [[0, 0, -1]], [10]))
    assert res["prim"].tolist() == [-1]
