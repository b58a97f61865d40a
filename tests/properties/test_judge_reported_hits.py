"""judge_reported_hits, the skeleton tri.tmax, tri.behind_origin and tri.t_accuracy share.

The helper is checked against the oracle directly: the hits it judges are the reported hits
the selection keeps, each with the float64 readings of the exact t of its reported face
(harness.oracle.ray_triangle), of t - c, of its barycentrics and the t tolerance of
harness.properties.tolerances computed from them; :meth:`JudgedHits.beyond` is the exact
comparison.
"""

from __future__ import annotations

import numpy as np
import pytest
from gmpy2 import mpq

from harness import families
from harness.oracle import force_exact, ray_triangle, to_float64
from harness.properties.intersector import judge_reported_hits, t_tolerance_rows
from harness.properties.scenes import Flat, SceneRunner
from harness.properties.tolerances import Tolerances
from harness.targets import load_target
from robustray.precision import FLOAT32


@pytest.fixture(scope="module")
def answered():
    batch = families.gen("grazing", {}, 7, 0, 200, FLOAT32)
    flat = Flat.of(batch)
    ans = SceneRunner(batch, load_target("mt32")).intersect(
        batch.origins, batch.directions, batch.tmax
    )
    assert 0 < ans.hit.sum() < flat.N  # the batch holds both hits and misses
    return flat, ans


@pytest.mark.parametrize("forced", [False, True])
def test_judges_exactly_the_selected_reported_hits(answered, forced):
    flat, ans = answered
    tol = Tolerances()

    def two_in_three(res, rows):
        assert res.code.size == rows.size
        return rows % 3 != 0

    with force_exact(forced):
        hits = judge_reported_hits(tol, flat, ans, select=two_in_three, against=ans.t)

    rows = np.flatnonzero(ans.hit)
    rows = rows[rows % 3 != 0]
    np.testing.assert_array_equal(hits.rows, rows)
    face = ans.prim[rows]
    p0, p1, p2 = flat.face_rows(face, rows)
    oracle = ray_triangle(flat.O[rows], flat.D[rows], p0, p1, p2, None, prec=FLOAT32)
    assert [hits.t_exact(k) for k in range(rows.size)] == list(oracle.t)
    t64 = to_float64(oracle.t)
    b64 = to_float64(oracle.barycentrics())
    np.testing.assert_array_equal(hits.t64, t64)
    diff = np.array([t - mpq(float(c)) for t, c in zip(oracle.t, ans.t[rows], strict=True)])
    np.testing.assert_array_equal(hits.offset, to_float64(diff))
    want_tol, want_cond = t_tolerance_rows(tol, flat, rows, face, t64, b64)
    np.testing.assert_array_equal(hits.tolerance, want_tol)
    np.testing.assert_array_equal(hits.conditioning, want_cond)
    assert hits.tolerance.dtype == np.float64 and hits.offset.dtype == np.float64
    for sign in (-1, 0, 1):
        want = [
            (abs(d) if sign == 0 else sign * d) > mpq(float(x))
            for d, x in zip(diff, want_tol, strict=True)
        ]
        np.testing.assert_array_equal(hits.beyond(sign), want)


def test_beyond_is_exact_where_the_reading_equals_the_tolerance(answered):
    """A tolerance equal to the float64 reading of |t - c| leaves the comparison to the exact
    t: a violation only where |t - c| exceeds its own rounding."""
    flat, ans = answered
    hits = judge_reported_hits(
        Tolerances(), flat, ans, select=lambda res, rows: res.has_plane_point, against=ans.t
    )
    hits.tolerance = np.abs(hits.offset)
    exact = [hits.t_exact(k) - mpq(float(ans.t[r])) for k, r in enumerate(hits.rows)]
    want = [abs(d) > mpq(float(x)) for d, x in zip(exact, hits.tolerance, strict=True)]
    np.testing.assert_array_equal(hits.beyond(0), want)
    assert any(want) and not all(want)  # both sides of the rounding occur


def test_nothing_selected_gives_none(answered):
    flat, ans = answered

    def none(res, rows):
        return np.zeros(rows.size, bool)

    assert judge_reported_hits(Tolerances(), flat, ans, select=none) is None
