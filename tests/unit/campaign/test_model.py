"""The property model: Metric (exact, order-independent merge), BatchOutcome, the registry."""

from __future__ import annotations

import itertools
from fractions import Fraction

import numpy as np
import pytest

from harness.properties import BatchOutcome, Metric, Property, TargetInfo, Worst, get_property
from harness.properties.base import register
from robustray.errors import InvalidArgument


def _values(seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    x = rng.standard_normal(200) * np.exp2(rng.integers(-60, 60, 200))
    x[:5] = [0.0, np.inf, np.nan, 5e-324, -np.inf]
    return x


def test_metric_sum_is_exact():
    x = np.array([1e300, 1.0, -1e300, 2.0**-1074], dtype=np.float64)
    m = Metric.of(x)
    assert m.sum == Fraction(1) + Fraction(2) ** -1074  # a float sum would give 0 or 1
    assert m.count == 4
    assert (m.min, m.max, m.worst) == (-1e300, 1e300, "0")


def test_metric_sum_is_exact_across_chunks_and_the_whole_exponent_range():
    # More values than one summation chunk (2^20), every exponent from the least subnormal
    # to the largest finite float, both signs: the sum against Fraction.
    rng = np.random.default_rng(4)
    n = (1 << 20) + 3001
    x = np.ldexp(rng.uniform(0.5, 1.0, n), rng.integers(-1073, 1025, n))
    x *= rng.choice([-1.0, 1.0], n)
    x[:3] = [np.finfo(np.float64).max, 5e-324, -np.finfo(np.float64).max]
    x[-3000:] = rng.integers(-(2**52), 2**52, 3000).astype(np.float64) * 2.0**-1074
    by_exponent: dict[int, int] = {}
    for v in x.tolist():
        num, den = v.as_integer_ratio()
        k = den.bit_length() - 1  # den is a power of two
        by_exponent[k] = by_exponent.get(k, 0) + num
    want = sum(Fraction(num, 1 << k) for k, num in by_exponent.items())
    assert Metric.of(x).sum == want


def test_metric_float32_values_convert_exactly():
    x = np.float32([0.1, 0.2])
    m = Metric.of(x)
    assert m.sum == Fraction(float(x[0])) + Fraction(float(x[1]))


def test_metric_merge_is_order_independent():
    parts = [Metric.of(_values(s)).relabel(f"b{s}") for s in range(4)]
    results = set()
    for perm in itertools.permutations(parts):
        left = perm[0].merge(perm[1]).merge(perm[2]).merge(perm[3])
        right = perm[0].merge(perm[1].merge(perm[2].merge(perm[3])))
        assert left == right
        results.add(repr(left.to_json()))
    assert len(results) == 1
    whole = Metric.of(np.concatenate([_values(s) for s in range(4)]))
    merged = parts[0].merge(parts[1]).merge(parts[2]).merge(parts[3])
    assert (merged.count, merged.sum_units, merged.pos, merged.neg, merged.nan) == (
        whole.count,
        whole.sum_units,
        whole.pos,
        whole.neg,
        whole.nan,
    )


@pytest.mark.parametrize("dtype", [np.bool_, np.int8, np.int64, np.uint8])
def test_metric_of_flags_is_the_metric_of_their_float_values(dtype):
    # 0/1 integers and bools are counted, not converted; the metric must be the float
    # path's, field by field, from an empty metric and merged into a non-empty one, with
    # each way of naming the worst case; other integers take the float path.
    rng = np.random.default_rng(11)
    for trial in range(200):
        v = (rng.random(int(rng.integers(1, 40))) < rng.random()).astype(dtype)
        kw = [{}, {"rows": rng.permutation(500)[: v.size]}, {"per_case": False}][trial % 3]
        assert Metric.of(v, **kw) == Metric.of(v.astype(np.float64), **kw)
        start = _values(trial)
        a, b = Metric.of(start), Metric.of(start)
        a.add(v, **kw)
        b.add(v.astype(np.float64), **kw)
        assert a == b
    wide = np.array([0, 1, 2, -1], dtype=np.int64)
    assert Metric.of(wide) == Metric.of(wide.astype(np.float64))
    assert Metric.of(np.zeros(0, dtype=np.int64)) == Metric()


def test_metric_histogram_bins_and_specials():
    m = Metric.of(np.array([1.0, 1.5, 2.0, 0.25, -3.0, 0.0, -0.0, np.nan, np.inf]))
    assert m.pos == {0: 2, 1: 1, -2: 1}
    assert m.neg == {1: 1}
    assert (m.zero, m.nan, m.pos_inf, m.neg_inf) == (2, 1, 1, 0)
    assert m.max == np.inf and m.worst == "8"


def test_metric_json_round_trip_and_ties():
    m = Metric.of(_values(7))
    assert Metric.from_json(m.to_json()) == m
    a, b = Metric.of([3.0]).relabel("z"), Metric.of([3.0]).relabel("a")
    assert a.merge(b).worst == b.merge(a).worst == "a:0"
    assert Metric().to_json()["min"] is None


def test_metric_rejects_non_numbers():
    with pytest.raises(InvalidArgument, match="values="):
        Metric.of(np.array(["a"]))


def test_outcome_from_mask_and_merge():
    v = np.zeros((3, 7), dtype=bool)
    v[1, 2] = v[2, 6] = True
    u = np.zeros_like(v)
    u[0, 0] = True
    o = BatchOutcome.from_mask(v, u, {"m": Metric.of([1.0])})
    assert (o.cases, o.violations, o.undecided, o.failures) == (21, 2, 1, [9, 20])
    sub = BatchOutcome.from_mask([False, True]).remap([4, 11])
    assert sub.failures == [11]
    both = o.merge(sub)
    assert (both.cases, both.violations, both.failures) == (23, 3, [9, 11, 20])
    assert BatchOutcome.from_json(both.to_json()) == both


def test_outcome_worst_violation_by_score():
    v = np.array([False, True, True, True, False, True])
    score = np.array([9.0, 1.0, 5.0, np.nan, 99.0, 5.0])
    o = BatchOutcome.from_mask(v, score=score)
    # Among the violations only (99 at index 4 holds); ties to the smaller index.
    assert o.worst == Worst(2, 5.0)
    assert BatchOutcome.from_json(o.to_json()) == o
    assert o.to_json()["worst"] == {
        "index": 2,
        "score": "0x1.4000000000000p+2",
        "score_decimal": 5.0,
    }
    # No score: the first violation, unscored. Unscored violations rank below scored ones.
    assert BatchOutcome.from_mask(v).worst == Worst(1, None)
    only_nan = BatchOutcome.from_mask(v, score=np.full(6, np.nan))
    assert only_nan.worst == Worst(1, None)
    assert BatchOutcome.from_mask(np.zeros(3, bool), score=np.ones(3)).worst is None
    inf = BatchOutcome.from_mask([True], score=[np.inf])
    assert BatchOutcome.from_json(inf.to_json()).worst == Worst(0, np.inf)
    with pytest.raises(InvalidArgument, match="one score per case"):
        BatchOutcome.from_mask(v, score=[1.0])


def test_outcome_worst_merges_parts_of_a_batch_in_any_order():
    parts = [
        BatchOutcome.from_mask([True, True], score=[3.0, 7.0]).remap([0, 5]),
        BatchOutcome.from_mask([True], score=[7.0]).remap([2]),
        BatchOutcome.from_mask([True]).remap([1]),
        BatchOutcome.from_mask([False, False]).remap([3, 4]),
    ]
    merged = {a.merge(b).merge(c).merge(d).worst for a, b, c, d in itertools.permutations(parts)}
    assert merged == {Worst(2, 7.0)}
    assert Worst(1, None).worse(Worst(9, -np.inf)) == Worst(9, -np.inf)
    # A stored outcome without the key reads as having no worst violation.
    data = BatchOutcome.from_mask([True]).to_json()
    del data["worst"]
    assert BatchOutcome.from_json(data).worst is None


@pytest.mark.parametrize(
    "kw, match",
    [
        ({"cases": -1}, "cases="),
        ({"cases": 1, "violations": 2}, "exceed"),
        ({"cases": True}, "cases="),
    ],
)
def test_outcome_rejects_bad_counts(kw, match):
    with pytest.raises(InvalidArgument, match=match):
        BatchOutcome(**kw)


def test_outcome_rejects_case_both_violated_and_undecided():
    with pytest.raises(InvalidArgument, match="both"):
        BatchOutcome.from_mask([True], [True])


def test_skip_reasons():
    class P(Property):
        id = "model.p"
        claim = "c"
        families = ("f",)
        level = "intersector"
        requires = frozenset({"occluded"})

    class R(P):
        level = "reference"
        requires = frozenset()

    plain = TargetInfo("mt32", "mt32")
    occ = TargetInfo("x", "x", frozenset({"occluded"}))
    builtin = TargetInfo("robustray", "robustray", builtin=True)
    assert "lacks capability occluded" in P().skip_reason(plain)
    assert P().skip_reason(occ) is None
    assert "only to the built-in" in R().skip_reason(plain)
    assert R().skip_reason(builtin) is None


def test_registry():
    assert get_property("api.no_crash").runner_level
    with pytest.raises(InvalidArgument, match="already registered"):
        register(type(get_property("api.no_hang")))
    with pytest.raises(InvalidArgument, match="not registered; known"):
        get_property("no.such")


def test_metric_of_values_not_per_case_names_no_worst_case():
    assert Metric.of([0, 1, 1]).worst == "1"
    m = Metric.of([0, 1, 1], per_case=False)
    assert (m.count, m.max, m.worst) == (3, 1.0, None)
    assert m.remap([7, 8]) == m  # nothing to remap
    with pytest.raises(InvalidArgument, match="per_case=False"):
        Metric.of([0, 0, 1]).remap([7, 8])  # index 2 is no case of a 2-case part


@pytest.mark.parametrize(
    ("prop", "family"),
    [("tri.interior_hit", "tiny"), ("tri.interior_hit", "sliver"), ("tri.nearest", "box_corner")],
)
def test_a_part_of_a_batch_remaps_like_a_worker_death_narrows_it(prop, family):
    """After a worker death the runner checks parts of the batch (``batch.take(indices)``)
    and remaps each outcome to the batch's indices: every metric's worst case must be a
    case of the part. The oracle's filter metric counts questions (a face of a ray), more
    than the part's cases on these families, so it names no case."""
    from harness.families import gen
    from harness.properties import load_catalogue
    from harness.targets import load_target
    from robustray.precision import FLOAT32

    load_catalogue()
    batch = gen(family, {}, 3, 0, 400, FLOAT32)
    indices = list(range(200, 400))
    part = get_property(prop).check(batch.take(indices), load_target("robustray"))
    assert part.metrics["oracle.filter_failed"].count > len(indices)  # questions, not cases
    whole = part.remap(indices)
    for name, m in whole.metrics.items():
        assert m.worst is None or int(m.worst) in indices, (name, m.worst)
