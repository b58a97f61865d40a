"""tri.p_error's two tiers against exact rationals, row by row.

The double-double filter (``p_error_filter``) and the integer exact tier
(``p_error_exact``) must give, on every row the filter decides and on every row at all,
the verdict ``|o_k + t_exact d_k - p_k| > p_error_k`` for some k and the reading
``max_k float(|...| / p_error_k)`` that ``gmpy2.mpq`` gives. Inputs: the triangle families
in both precisions, pbrt's point box and the corrected one, each also rounded to a lattice
of quarters (exact ties and exact points), scaled up past the filter's safe range and down
into the subnormals, and with bounds replaced by zeros and negatives.
"""

from __future__ import annotations

import numpy as np
import pytest
from oracle_cases import adversarial_variant

import robustray.shapes.triangle as rtri
from harness.families import gen
from harness.properties.reference import FaceStack, exact_or_none
from harness.properties.reference_triangle import (
    TRI_FAMILIES,
    p_error_exact,
    p_error_filter,
)
from robustray.precision import FLOAT32, FLOAT64


def _mpq_reference(o, d, p, pe, t_ex):
    """The verdict and reading per row, with mpq throughout (None t: violated, NaN)."""
    eo, ed, ep, ee = (exact_or_none(x) for x in (o, d, p, pe))
    bad = np.zeros(o.shape[0], dtype=bool)
    worst = np.full(o.shape[0], np.nan)
    for i in range(o.shape[0]):
        if t_ex[i] is None or ep[i, 0] is None or ee[i, 0] is None:
            bad[i] = True
            continue
        r = []
        for k in range(3):
            dev = abs(eo[i, k] + t_ex[i] * ed[i, k] - ep[i, k])
            bad[i] |= dev > ee[i, k]
            r.append(float(dev / ee[i, k]) if ee[i, k] != 0 else (0.0 if dev == 0 else np.inf))
        worst[i] = max(r)
    return bad, worst


def _cases(prec, fam, kind, bounds):
    batch = gen(fam, {}, 5, 0, 60, prec)
    batch = adversarial_variant(batch, kind)
    stack = FaceStack.of(batch)  # every face's rows at once
    o, d, p0, p1, p2 = stack.o, stack.d, stack.p0, stack.p1, stack.p2
    hits, orc = stack.hits("v4", prec), stack.oracle(prec)
    rows = np.flatnonzero(hits.hit)
    if bounds == "corrected":
        p, pe = rtri.hit_point_from_t(o, d, hits, prec=prec)
    else:
        p, pe = hits.p, hits.p_error
    pe = np.array(pe)
    if bounds == "zero_and_negative":
        pe[::3, 0] = 0
        pe[1::3, 1] = -pe[1::3, 1]
    if bounds == "nudged_and_zero":
        # Points one ulp off (off the plane x_k = c of a triangle whose vertices share
        # coordinate k) with zero bounds on every other row: violated, reading inf.
        p = np.array(p)
        p[::2] = np.nextafter(p[::2], np.inf)
        pe[::4] = 0
    parts = [x[rows] for x in (o, d, p0, p1, p2, p, pe)]
    yield parts, orc.has_plane_point[rows], orc.t_at(rows)


@pytest.mark.parametrize("prec", [FLOAT32, FLOAT64], ids=lambda p: p.name)
@pytest.mark.parametrize("kind", ["plain", "lattice", "huge", "tiny"])
@pytest.mark.parametrize("bounds", ["pbrt", "corrected", "zero_and_negative", "nudged_and_zero"])
def test_both_tiers_match_mpq(prec, kind, bounds):
    decided_rows = 0
    for fam in TRI_FAMILIES:
        for parts, plane, t_ex in _cases(prec, fam, kind, bounds):
            o, d, _, _, _, p, pe = parts
            want_bad, want_worst = _mpq_reference(o, d, p, pe, t_ex)
            bad, worst, missing = p_error_exact(*parts, plane)
            assert bad.dtype == bool and worst.dtype == np.float64
            np.testing.assert_array_equal(bad, want_bad)
            np.testing.assert_array_equal(worst, want_worst)  # NaN where missing
            assert np.array_equal(missing, np.isnan(want_worst))
            dec, fbad, fworst = p_error_filter(*parts, plane)
            np.testing.assert_array_equal(fbad[dec], want_bad[dec])
            np.testing.assert_array_equal(fworst[dec], want_worst[dec])
            decided_rows += int(dec.sum())
    if kind in ("plain", "lattice") and bounds != "zero_and_negative":
        assert decided_rows > 0  # the filter is exercised, not only the exact tier
