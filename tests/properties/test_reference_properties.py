"""The reference-level property catalogue (reference_numeric, reference_shapes).

Each property is run on small seeded batches of its default families in both precisions:
unmodified robustray routines must hold where pbrt is conservative, and the faithful
properties must fail where docs/findings.md documents that pbrt is not.
"""

from __future__ import annotations

import json

import pytest

from harness.families import gen
from harness.properties import REGISTRY, TargetInfo, load_catalogue
from harness.properties import reference_numeric as rn
from harness.properties import reference_shapes as rs
from robustray import FLOAT32, FLOAT64

load_catalogue()

PRECS = [FLOAT32, FLOAT64]
HOLDING = ["float.next_up_down", "gamma.bound", "efloat.enclosure", "tri.t_bound",
           "transform.point_error", "offset.correct_side", "spawn.no_self_hit"]


def _run(prop, prec, n=120, seed=3):
    out = []
    for fam in prop.families:
        b = gen(fam, dict(prop.family_params.get(fam, {})), seed, 0, n, prec)
        out.append((b, prop.check(b, None)))
    return out


@pytest.mark.parametrize("prec", PRECS, ids=lambda p: p.name)
@pytest.mark.parametrize("pid", HOLDING)
def test_unmodified_routines_hold(pid, prec):
    prop = REGISTRY[pid]
    assert prop.level == "reference"
    for b, o in _run(prop, prec):
        assert o.cases == b.n_cases
        assert o.violations == 0, (pid, b.family, o.failures)
        assert o.metrics, "every property reports metrics"


@pytest.mark.parametrize("prec", PRECS, ids=lambda p: p.name)
@pytest.mark.parametrize(("faithful", "corrected"), [
    (rs.BoxConservative(), rs.BoxConservative("corrected")),
    (rs.TriPError(), rs.TriPError("corrected")),
    (rn.IntervalEnclosure(), rn.IntervalEnclosure("corrected")),
], ids=["box", "tri_p_error", "interval"])
def test_faithful_fails_where_pbrt_is_not_conservative_and_corrected_holds(
    faithful, corrected, prec
):
    fv = sum(o.violations for _, o in _run(faithful, prec, n=400))
    cv = sum(o.violations for _, o in _run(corrected, prec, n=400))
    assert fv > 0, f"{faithful.id}: the documented pbrt counterexamples must be found"
    assert cv == 0
    assert corrected.id == faithful.id + ".corrected"


def test_interval_faithful_failures_are_the_documented_dop_near_tie():
    o = _run(REGISTRY["interval.enclosure"], FLOAT32, n=2000)[0][1]
    bad = {k for k, m in o.metrics.items() if k.startswith("violated.") and m.sum > 0}
    assert bad == {"violated.difference_of_products_near_tie"}


def test_interval_checks_every_operation():
    o = _run(REGISTRY["interval.enclosure"], FLOAT64, n=50)[0][1]
    ops = {k.removeprefix("violated.") for k in o.metrics if k.startswith("violated.")}
    assert {"add", "sub", "mul", "div", "neg", "abs", "sqr", "sqrt", "fma", "mul_pow2",
            "difference_of_products", "sum_of_products", "sum_squares", "quadratic",
            "float_mul", "float_add", "float_sub", "div_float", "float_div", "chain"} <= ops
    e = _run(REGISTRY["efloat.enclosure"], FLOAT64, n=50)[0][1]
    eops = {k.removeprefix("violated.") for k in e.metrics if k.startswith("violated.")}
    assert {"add", "sub", "mul", "div", "neg", "abs", "sqrt", "quadratic"} <= eops


def test_reference_properties_skip_foreign_targets():
    foreign = TargetInfo(spec="mt32", name="mt32")
    builtin = TargetInfo(spec="robustray", name="robustray", builtin=True)
    for pid in HOLDING + ["box.conservative", "tri.p_error", "interval.enclosure"]:
        prop = REGISTRY[pid]
        assert prop.skip_reason(builtin) is None
        assert "built-in robustray target" in prop.skip_reason(foreign)
        assert prop.precisions == ("float32", "float64")


def test_describe_case_is_json_with_exact_floats():
    prop = REGISTRY["tri.t_bound"]
    b = gen("grazing", {}, 0, 0, 4, FLOAT32).take([0])
    oracle, answer = prop.describe_case(b, None)
    text = json.dumps([oracle, answer])
    assert "0x" in text
    assert float.fromhex(answer["v4.t"]) == float(prop.evaluate(b).answer["v4.t"][0])


def test_gamma_bound_catches_a_too_small_gamma(monkeypatch):
    """The check is not vacuous: with gamma(n) replaced by u the bound is exceeded."""
    prop = REGISTRY["gamma.bound"]
    b = gen("rounding_chains", {"signs": "mixed"}, 0, 0, 500, FLOAT32)
    from robustray.precision import Precision

    monkeypatch.setattr(Precision, "gamma", lambda self, n: self.unit_roundoff * self.type(0.25))
    assert prop.check(b, None).violations > 0


def test_bad_variant_is_a_clear_error():
    with pytest.raises(ValueError, match="variant='corrected' must be one of"):
        rs.TriTBound("corrected")
