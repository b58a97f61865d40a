"""The sphere and transform filters: their bounds hold exactly, and they change no outcome.

Like tests/unit/oracle/test_filters.py, every proven bound is checked against exact
rationals on random, cancelling and adversarial values: :func:`expansion_sum`,
:func:`~harness.oracle.sphere._dd_sqrt`, :func:`~harness.oracle.sphere._dd_div`, the root
estimates of :func:`root_position` and :func:`root_estimate_exact_disc`. Then the three
properties the filters serve (``sphere.t_bound``, ``sphere.p_error``,
``transform.point_error``) run larger batches than the catalogue-wide equivalence test, with
the filters and with the exact tier forced, on every default family, both precisions, and
adversarial versions: lattice-rounded (ties, exact zeros; the sphere's radius kept positive,
which the catalogue-wide lattice variant cannot), scaled up past the filters' ranges and
down into the subnormals.
"""

from __future__ import annotations

import numpy as np
import pytest
from gmpy2 import mpq
from oracle_cases import adversarial_variant

import harness.properties.outcome as property_outcome
from harness.families import gen
from harness.oracle import compare_root, force_exact, root_position
from harness.oracle import expansions as xp
from harness.oracle import filters as fl
from harness.oracle.sphere import (
    _dd_div,
    _dd_sqrt,
    exact_sphere_row,
    root_estimate_exact_disc,
)
from harness.properties import load_catalogue
from harness.properties.reference_sphere import sphere_hits
from harness.targets import load_target
from robustray.precision import FLOAT32, FLOAT64

_PRECISIONS = {"float32": FLOAT32, "float64": FLOAT64}


def q(x) -> mpq:
    return mpq(float(x))


def _value(x: fl.DD, i: int) -> mpq:
    return q(x.hi[i]) + (0 if x.lo is None else q(x.lo[i]))


def test_expansion_sum_bound_holds_exactly():
    rng = np.random.default_rng(0)
    n, k = 300, 8
    base = rng.normal(size=(n, k)) * 2.0 ** rng.integers(-60, 60, size=(n, k))
    # Cancelling sums: the terms and their exact negatives, perturbed by tiny amounts.
    terms = [base[:, j] for j in range(k)] + [-base[:, j] for j in range(k - 1)]
    terms.append(rng.normal(size=n) * 2.0**-200)
    terms.append(np.where(np.arange(n) % 3 == 0, 0.0, 2.0**-1074))
    s = xp.expansion_sum(terms)
    for i in range(n):
        exact = sum(q(t[i]) for t in terms)
        assert abs(_value(s, i) - exact) <= q(s.err[i]), i
        # S is the float nearest to S + L
        assert float(_value(s, i)) == s.hi[i]
        if s.err[i] == 0:
            assert _value(s, i) == exact
    sign, decided = xp.exact_sign(s)
    for i in np.flatnonzero(decided):
        exact = sum(q(t[i]) for t in terms)
        assert sign[i] == (exact > 0) - (exact < 0)
    # An exact zero is decided.
    z = xp.expansion_sum([np.ones(2), -np.ones(2)])
    assert xp.exact_sign(z)[1].all() and (xp.exact_sign(z)[0] == 0).all()


def test_dd_sqrt_and_div_bounds_hold_exactly():
    rng = np.random.default_rng(1)
    n = 400
    hi = np.abs(rng.normal(size=n)) * 2.0 ** rng.integers(-300, 300, size=n)
    lo = hi * rng.uniform(-1, 1, size=n) * 2.0**-54
    err = np.where(np.arange(n) % 2 == 0, 0.0, hi * 2.0**-100)
    x = fl.DD(hi, lo, err)
    s_hi, s_lo, bound = _dd_sqrt(x)
    s = fl.DD(s_hi, s_lo)
    for i in range(n):
        for xv in (_value(x, i) - q(err[i]), _value(x, i) + q(err[i])):
            lo_s, hi_s = _value(s, i) - q(bound[i]), _value(s, i) + q(bound[i])
            assert lo_s <= 0 or lo_s * lo_s <= xv <= hi_s * hi_s, i
    num = fl.DD(rng.normal(size=n) * 2.0 ** rng.integers(-100, 100, size=n), None, None)
    den = fl.DD(hi, lo, err)
    t, t_lo, bound, ok = _dd_div(num, den)
    assert ok.mean() > 0.9
    for i in np.flatnonzero(ok):
        est = q(t[i]) + q(t_lo[i])
        for dv in (_value(den, i) - q(err[i]), _value(den, i) + q(err[i])):
            assert abs(est - _value(num, i) / dv) <= q(bound[i]), i


def _sphere_rows(fam, prec, kind, variant, n=250, seed=3):
    base = gen(fam, {}, seed, 0, n, prec)
    b = _positive_lattice(base) if kind == "lattice" else adversarial_variant(base, kind)
    m = b.n_cases
    o, d = b.origins.reshape(m, 3), b.directions.reshape(m, 3)
    hits, c, r = sphere_hits(b, variant)
    rows = np.flatnonzero(hits["hit"])
    sign = np.where(hits["root"][rows] == 0, -1, 1)
    ends = [hits[f][rows] for f in ("t_offset", "t_low", "t_high")]
    return o[rows], d[rows], c[rows], r[rows], sign, ends


def _check_estimate(o, d, c, r, sign, t, t_lo, t_err):
    """|t + t_lo - root| <= t_err, exactly (by comparisons of squares)."""
    for i in np.flatnonzero(np.isfinite(t_err)):
        a, h, disc = exact_sphere_row(o[i], d[i], c[i], r[i])
        assert disc >= 0
        est = q(t[i]) + q(t_lo[i])
        s = int(sign[i])
        assert compare_root(a, h, disc, s, est - q(t_err[i])) >= 0, i
        assert compare_root(a, h, disc, s, est + q(t_err[i])) <= 0, i


@pytest.mark.parametrize("pname", sorted(_PRECISIONS))
@pytest.mark.parametrize("fam", ["sphere_random", "sphere_far", "sphere_tangent"])
def test_root_position_is_exact_and_its_estimates_hold(pname, fam):
    prec = _PRECISIONS[pname]
    for kind in ("plain", "lattice", "huge", "tiny"):
        for variant in ("v4", "v3"):
            o, d, c, r, sign, (off, lo, hi) = _sphere_rows(fam, prec, kind, variant)
            if not sign.size:
                continue
            got = root_position(o, d, c, r, sign, (off, lo), (off, hi), prec=prec)
            ref = root_position(o, d, c, r, sign, (off, lo), (off, hi), prec=prec, force_exact=True)
            for f in ("disc_sign", "below", "above", "nonfinite", "zero_direction"):
                assert np.array_equal(getattr(got, f), getattr(ref, f)), (f, kind, variant)
            assert ref.stats()["filter_failure_rate"] is None
            if kind == "plain":
                assert got.stats()["filter_failure_rate"] < 0.05
            live = ~got.nonfinite & (got.disc_sign >= 0)
            args = (o[live], d[live], c[live], r[live], sign[live])
            _check_estimate(*args, got.t[live], got.t_lo[live], got.t_err[live])
            est = root_estimate_exact_disc(*(x.astype(np.float64) for x in args[:4]), args[4])
            _check_estimate(*args, *est)


def _positive_lattice(batch):
    """Every float input rounded to quarters, the radius to at least a quarter."""
    dt = batch.prec.dtype
    out = {}
    for k, a in batch.float_leaves().items():
        v = (np.round(a * dt.type(4)) / dt.type(4)).astype(dt)
        out[k] = np.maximum(v, dt.type(0.25)) if k == "extras.radius" else v
    return batch.with_leaves(out)


_REGISTRY = load_catalogue()
_TARGET = load_target("robustray")


def _outcome(prop, batch):
    out = prop.check(batch, _TARGET).to_json()
    out["metrics"] = {
        k: v for k, v in out["metrics"].items() if not k.startswith("oracle.filter_failed")
    }
    return out


@pytest.mark.parametrize("pid", ["sphere.t_bound", "sphere.p_error", "transform.point_error"])
def test_filtered_properties_change_no_outcome(pid, monkeypatch):
    monkeypatch.setattr(property_outcome, "MAX_FAILURES", 1 << 30)
    prop = _REGISTRY[pid]
    for pname in prop.precisions:
        for fam in prop.families:
            base = gen(fam, dict(prop.family_params.get(fam, {})), 21, 0, 400, _PRECISIONS[pname])
            variants = {k: adversarial_variant(base, k) for k in ("plain", "huge", "tiny")}
            variants["lattice"] = _positive_lattice(base)
            if fam == "transforms":
                variants["raw_lattice"] = adversarial_variant(base, "lattice")
            for kind, batch in variants.items():
                filtered = _outcome(prop, batch)
                with force_exact():
                    exact = _outcome(prop, batch)
                assert filtered == exact, (pid, pname, fam, kind)
                if kind == "plain":
                    failed = prop.check(batch, _TARGET).metrics["oracle.filter_failed"]
                    assert failed.sum <= 0.1 * failed.count, (pid, pname, fam)


def test_rounded_ratio_rounds_correctly_ties_included():
    rng = np.random.default_rng(4)
    n = 600
    den = np.round(rng.uniform(1, 64, n)) * 2.0 ** rng.integers(-40, 40, n)  # few bits
    cand = rng.uniform(0.5, 2, n) * 2.0 ** rng.integers(-30, 30, n)
    half = (np.nextafter(cand, np.inf) - cand) * 0.5
    p1, p2 = fl.two_prod(den, cand)
    p3, p4 = fl.two_prod(den, half)
    # Every third an exact tie, the others off the midpoint by a tiny or a large amount.
    kind = np.arange(n) % 3
    shift = np.where(kind == 0, 0.0, np.where(kind == 1, 1e-6, 0.3)) * p3
    num = xp.expansion_sum([p1, p2, p3, p4, shift])
    got, decided = xp.rounded_ratio(num, den)
    assert decided.mean() > 0.95
    for i in np.flatnonzero(decided):
        exact = (_value(num, i)) / q(den[i])
        assert got[i] == float(exact), i  # gmpy2 rounds to nearest, ties to even
    # Undecidable inputs are not decided: a zero divisor, an inexact numerator.
    blurred = fl.DD(num.hi, num.lo, np.abs(num.hi))
    assert not xp.rounded_ratio(blurred, den)[1].any()
    assert not xp.round_ratio(num, np.zeros(n))[1].any()
