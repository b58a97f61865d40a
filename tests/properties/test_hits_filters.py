"""The filters behind the judged-hit properties change nothing, on targets that fail them too.

tests/unit/oracle/test_force_exact_equivalence.py checks every property on the built-in
target, which rarely violates them. Here tri.interior_hit, tri.nearest, tri.t_accuracy,
tri.tmax and tri.behind_origin also run on the naive float32 Moller-Trumbore target (misses,
false hits, t errors, hits behind the origin), with its tolerances and with (near) zero
tolerances, on larger batches of every default family and the adversarial variants of
each (lattice ties and exact zeros, huge exponents, subnormals), once through the filters
and once with the exact tier forced: the outcomes (verdicts, every violation index, worst
case, scores and every exact metric), the described counterexamples and their signatures
must be identical, and the checks record ``oracle.filter_failed``.
"""

from __future__ import annotations

import copy
import sys
from pathlib import Path

import numpy as np
import pytest

import harness.properties.outcome as property_outcome
from harness.families import gen
from harness.oracle import force_exact
from harness.properties import load_catalogue
from harness.properties.tolerances import Tolerances
from harness.targets import load_target
from robustray.precision import FLOAT32

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "unit" / "oracle"))
from oracle_cases import adversarial_variant

_IDS = ("tri.interior_hit", "tri.nearest", "tri.t_accuracy", "tri.tmax", "tri.behind_origin")
_REGISTRY = load_catalogue()
#: The claims the naive target fails on these batches under (near) zero tolerances (it reports
#: no hit at t <= 0 here, and a nearer face only on larger batches).
_VIOLATED_WHEN_TIGHT = ("tri.interior_hit", "tri.t_accuracy", "tri.tmax")


def _run(prop, batch, target):
    out = prop.check(batch, target).to_json()
    failed = out["metrics"].pop("oracle.filter_failed", None)
    described = [
        (prop.describe_case(batch.take([i]), target), prop.judge_signed(batch.take([i]), target))
        for i in (out["failures"] or [])[:2]
    ]
    return out, described, failed


@pytest.fixture
def every_failure(monkeypatch):
    monkeypatch.setattr(property_outcome, "MAX_FAILURES", 1 << 30)


@pytest.mark.parametrize(
    ("target_name", "tight"), [("robustray", False), ("mt32", False), ("mt32", True)]
)
@pytest.mark.parametrize("pid", _IDS)
def test_filtered_and_forced_exact_agree(pid, target_name, tight, every_failure):
    prop = copy.copy(_REGISTRY[pid])
    if tight:
        # tolerances far below an ulp: (nearly) every reported t off the exact one, every
        # hit beyond tmax or at t <= 0 and every miss of an interior crossing is a violation
        prop.tolerances = Tolerances(lateral_ulps=2.0**-20, t_cond=0.0, t_ulps=2.0**-20)
    target = load_target(target_name)
    violations = recorded = 0
    for fam in prop.families:
        base = gen(fam, dict(prop.family_params.get(fam, {})), 21, 0, 20, FLOAT32)
        for kind in ("plain", "lattice", "huge", "tiny"):
            batch = adversarial_variant(base, kind)
            filtered, described, failed = _run(prop, batch, target)
            with force_exact():
                exact, exact_described, _ = _run(prop, batch, target)
            assert filtered == exact, (fam, kind)
            assert described == exact_described, (fam, kind)
            recorded += failed is not None
            violations += filtered["violations"]
    assert recorded, "the checks record oracle.filter_failed"
    if tight and pid in _VIOLATED_WHEN_TIGHT:
        assert violations, "the naive target violates the tight claim: verdicts are compared"


@pytest.mark.parametrize(
    ("target_name", "tight"), [("robustray", False), ("mt32", False), ("mt32", True)]
)
def test_nearest_judged_up_to_the_reported_t_agrees_with_every_face(
    target_name, tight, every_failure, monkeypatch
):
    """tri.nearest judges a row whose reported face is hit on the faces hit up to a float64
    bound of that face's exact t (plane_t_above); without the bound (every face hit, as under
    force_exact) the outcomes must be identical, and the bound must be in use."""
    import harness.properties.intersector_hits as hits_module

    prop = copy.copy(_REGISTRY["tri.nearest"])
    if tight:
        prop.tolerances = Tolerances(lateral_ulps=2.0**-20, t_cond=0.0, t_ulps=2.0**-20)
    target = load_target(target_name)
    bounded = 0
    real = hits_module.plane_t_above

    def counted(*args, **kwargs):
        nonlocal bounded
        out = real(*args, **kwargs)
        bounded += int(np.isfinite(out).sum())
        return out

    for fam in prop.families:
        base = gen(fam, dict(prop.family_params.get(fam, {})), 5, 0, 60, FLOAT32)
        for kind in ("plain", "lattice", "huge", "tiny"):
            batch = adversarial_variant(base, kind)
            monkeypatch.setattr(hits_module, "plane_t_above", counted)
            pruned, described, _ = _run(prop, batch, target)
            monkeypatch.setattr(
                hits_module, "plane_t_above", lambda O, *a, **k: np.full(O.shape[0], np.nan)
            )
            full, full_described, _ = _run(prop, batch, target)
            assert pruned == full, (fam, kind)
            assert described == full_described, (fam, kind)
    assert bounded, "the bound prunes some rows"
