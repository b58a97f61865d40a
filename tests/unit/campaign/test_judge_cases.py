"""The shrinker judges a leaf's candidates joined into one batch (``Property.judge_cases`` on
``harness.families.concat``): every case must get there the verdict, score and failure
signature it gets alone (``Property.judge_signed``), or the shrinker would take a step the
one-case check refuses."""

from __future__ import annotations

import math

import numpy as np
import pytest

from harness.families import CaseBatch, OperandBatch, concat, gen
from harness.properties import REGISTRY, load_catalogue
from harness.properties.outcome import Judged
from harness.targets import load_target
from robustray.precision import FLOAT32, FLOAT64

load_catalogue()

_PRECS = {"float32": FLOAT32, "float64": FLOAT64}


def _tasks():
    robustray = load_target("robustray")
    mt32 = load_target("mt32")
    out = []
    for pid, prop in sorted(REGISTRY.items()):
        if prop.runner_level or prop.metric_only:
            continue
        for target in (robustray, mt32):
            if prop.skip_reason(target) is not None:
                continue
            fam = prop.families[0]
            for prec in prop.precisions:
                out.append(pytest.param(pid, target, fam, prec, id=f"{pid}-{target.spec}-{prec}"))
    return out


def _alone(prop, case, target) -> Judged:
    outcome, sig = prop.judge_signed(case, target)
    worst = outcome.worst
    return Judged(outcome.violations > 0, None if worst is None else worst.score, sig)


def _same(a: Judged, b: Judged) -> bool:
    scores = a.score == b.score or (
        a.score is not None and b.score is not None and math.isnan(a.score) and math.isnan(b.score)
    )
    return a.violated == b.violated and a.signature == b.signature and scores


@pytest.mark.parametrize(("pid", "target", "family", "prec"), _tasks())
def test_a_case_joined_with_others_is_judged_as_it_is_alone(pid, target, family, prec):
    prop = REGISTRY[pid]
    batch = gen(family, prop.family_params.get(family), 0, 0, 48, _PRECS[prec])
    judged = prop.judge_cases(batch, target)
    assert len(judged) == batch.n_cases
    violating = [i for i, j in enumerate(judged) if j.violated]
    picked = violating[:5] + [i for i in range(batch.n_cases) if i not in violating][:4]
    # Joined in an order of their own, as a shrinker's candidates would be.
    cases = [batch.take([i]) for i in reversed(picked)]
    joined = concat(cases)
    assert joined is not None and joined.n_cases == len(cases)
    for case, got in zip(cases, prop.judge_cases(joined, target), strict=True):
        assert _same(got, _alone(prop, case, target))


def test_concat_stacks_the_cases_in_order():
    batch = gen("edge", {}, 0, 0, 10, FLOAT32)
    parts = [batch.take([i]) for i in (7, 2, 2, 5)]
    joined = concat(parts)
    assert isinstance(joined, CaseBatch) and joined.n_cases == 4
    for k, part in enumerate(parts):
        one = joined.take([k])
        for name in ("vertices", "origins", "directions", "tmax", "must_hit"):
            assert np.array_equal(getattr(one, name), getattr(part, name))
            assert getattr(one, name).dtype == getattr(part, name).dtype
        assert one.meta.keys() == part.meta.keys()
    ops = gen("interval_operands", {}, 0, 0, 6, FLOAT64)
    joined_ops = concat([ops.take([3]), ops.take([0])])
    assert isinstance(joined_ops, OperandBatch)
    for name, a in ops.arrays.items():
        assert np.array_equal(joined_ops.arrays[name], a[[3, 0]], equal_nan=a.dtype.kind == "f")


def test_concat_refuses_batches_that_are_not_one_family_and_layout():
    tri = gen("random", {}, 0, 0, 4, FLOAT32)
    assert concat([]) is None
    assert concat([tri.take([0]), gen("random", {}, 0, 0, 4, FLOAT64).take([0])]) is None
    assert concat([tri.take([0]), gen("grazing", {}, 0, 0, 4, FLOAT32).take([0])]) is None
    ops = gen("interval_operands", {}, 0, 0, 4, FLOAT32)
    assert concat([tri.take([0]), ops.take([0])]) is None
    assert concat([object()]) is None
