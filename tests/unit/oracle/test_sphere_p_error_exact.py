"""sphere.p_error's vectorised integer tier against a per-row mpq evaluation.

``p_error_exact`` must give, row by row, the verdict and the two readings that ``gmpy2.mpq``
arithmetic gives (object box meets the sphere; world box holds the images of the box's
nearest point and farthest corner; ``object_ratio`` and ``world_ratio`` as documented).
Inputs: the sphere families in both precisions and both variants, also rounded to a lattice
of quarters (exact ties, zero deviations, boxes touching 0), scaled up by a large power of
two and down into the subnormals, and with bound components set to 0.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from gmpy2 import mpq
from oracle_cases import adversarial_variant

from harness.families import gen
from harness.properties.reference import exact_or_none
from harness.properties.reference_sphere import SPHERE_FAMILIES, p_error_exact, sphere_hits
from robustray import InvalidArgument
from robustray.precision import FLOAT32, FLOAT64


def _mpq_reference(hits, centre, rad, hit):
    n = hit.shape[0]
    po, eo = exact_or_none(hits["p_object"]), exact_or_none(hits["p_error_object"])
    pw, ew = exact_or_none(hits["p"]), exact_or_none(hits["p_error"])
    qc, qr = exact_or_none(centre), exact_or_none(rad)
    bad = np.zeros(n, dtype=bool)
    obj = np.full(n, np.nan)
    world = np.full(n, np.nan)
    for i in np.flatnonzero(hit):
        if any(v is None for v in [*po[i], *eo[i], *pw[i], *ew[i]]):
            bad[i] = True
            continue
        p, e = list(po[i]), list(eo[i])
        lo2 = hi2 = mpq(0)
        near, far = [], []
        for k in range(3):
            lo, hi = p[k] - e[k], p[k] + e[k]
            lo2 += mpq(0) if lo <= 0 <= hi else min(lo * lo, hi * hi)
            hi2 += max(lo * lo, hi * hi)
            near.append(mpq(0) if lo <= 0 <= hi else (lo if lo > 0 else hi))
            far.append(hi if abs(hi) >= abs(lo) else lo)
        ok = lo2 <= qr[i] * qr[i] <= hi2
        worst = 0.0
        for w in (near, far):
            for k in range(3):
                dev = abs(w[k] + qc[i][k] - pw[i][k])
                ok &= not dev > ew[i][k]
                r = float(dev / ew[i][k]) if ew[i][k] else (0.0 if dev == 0 else math.inf)
                worst = max(worst, r)
        bad[i] = not ok
        world[i] = worst
        dist = float(abs(sum(x * x for x in p) - qr[i] * qr[i])) / (2 * float(qr[i]))
        reach = math.sqrt(sum(float(x) ** 2 for x in e))
        obj[i] = dist / reach if reach else (0.0 if dist == 0 else math.inf)
    return bad, obj, world


@pytest.mark.parametrize("prec", [FLOAT32, FLOAT64], ids=lambda p: p.name)
@pytest.mark.parametrize("kind", ["plain", "lattice", "huge", "tiny"])
@pytest.mark.parametrize("zero_bounds", [False, True])
def test_integer_tier_matches_mpq(prec, kind, zero_bounds):
    hits_seen = 0
    for fam in SPHERE_FAMILIES:
        batch = adversarial_variant(gen(fam, {}, 7, 0, 40, prec), kind)
        for variant in ("v4", "v3"):
            try:
                with np.errstate(all="ignore"):
                    hits, centre, rad = sphere_hits(batch, variant)
            except InvalidArgument:  # a radius rounded to 0: the property raises alike
                continue
            hits = dict(hits)
            if zero_bounds:
                for f in ("p_error", "p_error_object"):
                    a = np.array(hits[f])
                    a[::2, 1] = 0
                    hits[f] = a
            h = np.asarray(hits["hit"], dtype=bool)
            hits_seen += int(h.sum())
            want_bad, want_obj, want_world = _mpq_reference(hits, centre, rad, h)
            bad, obj, world, missing, _ = p_error_exact(hits, centre, rad, h)
            assert obj.dtype == world.dtype == np.float64
            np.testing.assert_array_equal(bad, want_bad)
            np.testing.assert_array_equal(obj, want_obj)
            np.testing.assert_array_equal(world, want_world)
            assert np.array_equal(missing, h & np.isnan(want_world))
    if kind == "plain":
        assert hits_seen > 0
