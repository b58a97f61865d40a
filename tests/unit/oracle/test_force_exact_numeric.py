"""The numeric reference properties' filters change nothing, on larger and harder batches.

``float.next_up_down``, ``gamma.bound``, ``efloat.enclosure`` and ``interval.enclosure``
(faithful and corrected) decide most cases with :class:`harness.oracle.xd.XD`; each
batch is checked twice, through the filters and inside :func:`harness.oracle.force_exact`,
and the outcomes (verdict counts, every violation's index, the worst case and its score,
every metric but the filters' own failure counts) must be identical. The batches (80 cases,
1000 in the ``slow`` run): every default family and pbrt's own magnitude mix, both
precisions, each also rounded to a lattice of quarters (ties, exact zeros, point
intervals), scaled past the float range (infinite picks) and into the subnormals
(:func:`oracle_cases.adversarial_variant`). The filters must also be doing the work: most
cases of a plain batch never reach the exact tier.
"""

from __future__ import annotations

import pytest
from oracle_cases import adversarial_variant

import harness.properties.outcome as property_outcome
from harness.families import gen
from harness.oracle import force_exact
from harness.properties import load_catalogue
from harness.targets import load_target
from robustray.precision import FLOAT32, FLOAT64

_REGISTRY = load_catalogue()
_TARGET = load_target("robustray")
_IDS = (
    "float.next_up_down",
    "gamma.bound",
    "efloat.enclosure",
    "interval.enclosure",
    "interval.enclosure.corrected",
)


def _outcome(prop, batch):
    out = prop.check(batch, _TARGET).to_json()
    failed = out["metrics"].get("oracle.filter_failed")
    out["metrics"] = {
        k: v for k, v in out["metrics"].items() if not k.startswith("oracle.filter_failed")
    }
    return out, failed


def _param_sets(prop, fam):
    base = dict(prop.family_params.get(fam, {}))
    yield base
    if fam == "interval_operands":
        yield {**base, "mix": "pbrt"}


@pytest.fixture
def every_failure(monkeypatch):
    monkeypatch.setattr(property_outcome, "MAX_FAILURES", 1 << 30)


def _compare(pid, prec, n, seed):
    prop = _REGISTRY[pid]
    for fam in prop.families:
        for params in _param_sets(prop, fam):
            base = gen(fam, params, seed, 0, n, prec)
            for kind in ("plain", "lattice", "huge", "tiny"):
                batch = adversarial_variant(base, kind)
                filtered, failed = _outcome(prop, batch)
                with force_exact():
                    exact, forced = _outcome(prop, batch)
                assert filtered == exact, (pid, prec.name, params, kind)
                if kind != "huge":  # (infinite picks leave operations with nothing to ask)
                    assert forced is not None and forced["sum"] == forced["count"], "all exact"
                if kind == "plain":
                    assert failed is not None and failed["sum"] <= 0.5 * failed["count"], (
                        pid,
                        prec.name,
                        params,
                        failed,
                    )


@pytest.mark.parametrize("prec", [FLOAT32, FLOAT64], ids=["float32", "float64"])
@pytest.mark.parametrize("pid", _IDS)
def test_numeric_filters_change_no_outcome(pid, prec, every_failure):
    _compare(pid, prec, 80, 21)


@pytest.mark.slow
@pytest.mark.parametrize("prec", [FLOAT32, FLOAT64], ids=["float32", "float64"])
@pytest.mark.parametrize("pid", _IDS)
def test_numeric_filters_change_no_outcome_large(pid, prec, every_failure):
    _compare(pid, prec, 1000, 22)
