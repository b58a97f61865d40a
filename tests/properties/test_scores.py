"""Every property that can fail ranks its violations by a per-case score (docs/design.md
section 5.1), and a case taken out of its batch scores what it scored in the batch: the runner
regenerates the worst violation of a row from its batch's seed, re-judges it alone and shrinks
it keeping that score (section 7.2)."""

from __future__ import annotations

import pytest

from harness.families import gen
from harness.properties import REGISTRY, Property, load_catalogue
from harness.properties.intersector import IntersectorProperty
from harness.properties.reference import ReferenceProperty
from harness.targets import load_target
from robustray.precision import FLOAT32, FLOAT64

load_catalogue()
CLAIMS = sorted(p.id for p in REGISTRY.values() if not p.runner_level and not p.metric_only)
SCORED = [p for p in CLAIMS if REGISTRY[p].score_description is not None]
_GENERIC = (Property, IntersectorProperty, ReferenceProperty)
#: Properties whose default families show violations at this seed and size (pbrt's faithful
#: routines, and Moller-Trumbore's cracks and leaks): each must give its worst a score.
FAILING = {
    "box.conservative",
    "interval.enclosure",
    "mesh.no_leak",
    "sphere.t_bound",
    "tri.interior_hit",
    "tri.nearest",
    "tri.p_error",
    "tri.watertight_edge",
    "tri.watertight_vertex",
}


@pytest.mark.parametrize("prop_id", CLAIMS)
def test_every_claim_states_its_score(prop_id):
    """The score is a decision of each property (None for a claim without a magnitude), not
    an inherited default."""
    owners = [
        c
        for c in type(REGISTRY[prop_id]).__mro__
        if "score_description" in vars(c) and c not in _GENERIC
    ]
    assert owners, f"{prop_id} states no score_description"


@pytest.fixture(scope="module")
def targets():
    return {"robustray": load_target("robustray"), "mt32": load_target("mt32")}


@pytest.mark.parametrize("prop_id", SCORED)
def test_a_case_alone_scores_what_it_scored_in_its_batch(prop_id, targets):
    prop = REGISTRY[prop_id]
    target = targets["robustray" if prop.level == "reference" else "mt32"]
    fam = prop.families[0]
    scored = 0
    for prec in prop.precisions:
        p = FLOAT32 if prec == "float32" else FLOAT64
        batch = gen(fam, dict(prop.family_params.get(fam, {})), 7, 0, 300, p)
        outcome = prop.check(batch, target)
        if outcome.worst is None:
            continue
        w = outcome.worst
        assert w.index in range(batch.n_cases)
        alone = prop.judge(batch.take([w.index]), target)
        assert alone.violations == 1
        assert alone.worst.index == 0 and alone.worst.score == w.score
        scored += w.score is not None
    if prop_id in FAILING:
        assert scored, f"{prop_id} found violations but scored none of them"
