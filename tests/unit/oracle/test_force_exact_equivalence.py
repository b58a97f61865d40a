"""The filters change nothing: every property gives the same outcome with the exact tier forced.

Each property's batches (every default family, both of its precisions) are checked twice on
the built-in target, once as campaigns run them (filters in front of the exact tier) and once
inside :func:`harness.oracle.force_exact` (every oracle question answered by the exact tier).
The outcomes must be identical: verdict counts, the index of every violating case (the
outcome's list of failures is not cut at ``MAX_FAILURES`` here), the worst violation and its
score, and every metric (its count, exact sum, extremes, worst case and histogram) but the
filters' own failure counts (``oracle.filter_failed*``), which differ by design.

Beside the families' own cases, adversarial versions of each batch are checked: its float
inputs rounded to a lattice of quarters (exact ties, exact zeros, degenerate and point
cases), scaled up by a large power of two (huge exponents, past the filters' safe ranges)
and scaled down by one (subnormals). Both maps are monotone, so intervals stay ordered and
bounds stay non-negative. The default run uses small batches (seconds per property); the
``slow`` test repeats it on larger ones.
"""

from __future__ import annotations

import numpy as np
import pytest
from oracle_cases import adversarial_variant

import harness.properties.outcome as property_outcome
from harness.families import gen
from harness.oracle import force_exact
from harness.properties import load_catalogue
from harness.targets import load_target
from robustray.precision import FLOAT32, FLOAT64

_PRECISIONS = {"float32": FLOAT32, "float64": FLOAT64}
_REGISTRY = load_catalogue()
_TARGET = load_target("robustray")
_IDS = sorted(
    pid
    for pid, p in _REGISTRY.items()
    if not p.runner_level and p.families and p.skip_reason(_TARGET) is None
)


def _outcome(prop, batch):
    try:
        out = prop.check(batch, _TARGET).to_json()
    except Exception as exc:  # both tiers must then raise alike
        return {"raised": f"{type(exc).__name__}: {exc}"}
    out["metrics"] = {
        k: v for k, v in out["metrics"].items() if not k.startswith("oracle.filter_failed")
    }
    return out


def _compare(pid: str, n: int, seed: int) -> None:
    prop = _REGISTRY[pid]
    for pname in prop.precisions:
        prec = _PRECISIONS[pname]
        for fam in prop.families:
            base = gen(fam, dict(prop.family_params.get(fam, {})), seed, 0, n, prec)
            for kind in ("plain", "lattice", "huge", "tiny"):
                batch = adversarial_variant(base, kind)
                filtered = _outcome(prop, batch)
                with force_exact():
                    exact = _outcome(prop, batch)
                assert filtered == exact, (pid, pname, fam, kind)


@pytest.fixture
def every_failure(monkeypatch):
    """Outcomes list every violating case, not only the first ``MAX_FAILURES``."""
    monkeypatch.setattr(property_outcome, "MAX_FAILURES", 1 << 30)


@pytest.mark.parametrize("pid", _IDS)
def test_filters_change_no_outcome(pid, every_failure):
    _compare(pid, 12, 11)


@pytest.mark.slow
@pytest.mark.parametrize("pid", _IDS)
def test_filters_change_no_outcome_large(pid, every_failure):
    _compare(pid, 300, 12)


def test_every_failure_is_listed(every_failure):
    """The fixture the comparisons rely on: more than ``MAX_FAILURES`` indices survive."""
    n = 40  # above the cut of a campaign's outcomes (16)
    out = property_outcome.BatchOutcome.from_mask(np.ones(n, dtype=bool))
    assert out.failures == list(range(n))


#: Properties whose oracle questions have a filter of their own (box readings, edge signs,
#: offset side, the t bound's tiers): compared on medium batches by default, with a check
#: that their filter answers most questions (else the comparison would test the exact tier
#: against itself).
_FILTERED = (
    "box.conservative",
    "box.conservative.corrected",
    "offset.correct_side",
    "spawn.no_self_hit",
    "tri.edge_sign",
    "tri.t_bound",
)


@pytest.mark.parametrize("pid", _FILTERED)
def test_filtered_properties_change_no_outcome(pid, every_failure):
    _compare(pid, 120, 13)
    prop = _REGISTRY[pid]
    for pname in prop.precisions:
        for fam in prop.families:
            batch = gen(fam, dict(prop.family_params.get(fam, {})), 13, 0, 120, _PRECISIONS[pname])
            metrics = prop.check(batch, _TARGET).to_json()["metrics"]
            assert "oracle.filter_failed" in metrics, (pid, pname, fam)
            for name, rate in metrics.items():
                if name.startswith("oracle.filter_failed") and rate["count"]:
                    assert rate["mean"] < 0.25, (pid, pname, fam, name, rate["mean"])
