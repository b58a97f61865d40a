"""The reference-level property catalogue (reference_numeric, reference_arena, reference_blocked,
reference_box, reference_triangle, reference_offset, reference_sphere).

Each property is run on small seeded batches of its default families in both precisions:
unmodified robustray routines must hold where pbrt is conservative, and the faithful
properties must fail where docs/findings.md documents that pbrt is not.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from harness.families import gen
from harness.properties import (
    REGISTRY,
    TargetInfo,
    load_catalogue,
    reference_arena,
    reference_blocked,
)
from harness.properties.reference_box import BoxConservative
from harness.properties.reference_numeric import IntervalEnclosure
from harness.properties.reference_triangle import TriPError, TriTBound
from harness.properties.replayed import element_dtype
from robustray import FLOAT32, FLOAT64

load_catalogue()

PRECS = [FLOAT32, FLOAT64]
MEMORY = [
    "arena.no_overlap",
    "arena.aligned",
    "arena.reuse",
    "arena.accounting",
    "blocked.indexing",
    "blocked.roundtrip",
]
HOLDING = [
    "float.next_up_down",
    "gamma.bound",
    "efloat.enclosure",
    "tri.t_bound",
    "transform.point_error",
    "offset.correct_side",
    "spawn.no_self_hit",
    "tri.edge_sign",
    "sphere.p_error",
    *MEMORY,
]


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
@pytest.mark.parametrize(
    ("faithful", "corrected"),
    [
        (BoxConservative(), BoxConservative("corrected")),
        (TriPError(), TriPError("corrected")),
        (IntervalEnclosure(), IntervalEnclosure("corrected")),
    ],
    ids=["box", "tri_p_error", "interval"],
)
def test_faithful_fails_where_pbrt_is_not_conservative_and_corrected_holds(
    faithful, corrected, prec
):
    fv = sum(o.violations for _, o in _run(faithful, prec, n=400))
    cv = sum(o.violations for _, o in _run(corrected, prec, n=400))
    assert fv > 0, f"{faithful.id}: the documented pbrt counterexamples must be found"
    assert cv == 0
    assert corrected.id == faithful.id + ".corrected"


def test_interval_faithful_failures_are_the_documented_ones():
    # The DifferenceOfProducts near tie (pbrt-v4) is always found on this budget; numpy's
    # float32 sin/cos/arccos are not accurate enough for pbrt's one-ulp nudge, and which of
    # them shows depends on the libm build (docs/findings.md, "Interval transcendentals").
    o = _run(REGISTRY["interval.enclosure"], FLOAT32, n=2000)[0][1]
    bad = {k for k, m in o.metrics.items() if k.startswith("violated.") and m.sum > 0}
    assert "violated.difference_of_products_near_tie" in bad
    libm = {"violated.acos", "violated.sin", "violated.cos"}
    assert bad <= {"violated.difference_of_products_near_tie"} | libm


def test_interval_checks_every_operation():
    o = _run(REGISTRY["interval.enclosure"], FLOAT64, n=50)[0][1]
    ops = {k.removeprefix("violated.") for k in o.metrics if k.startswith("violated.")}
    assert {
        "add",
        "sub",
        "mul",
        "div",
        "neg",
        "abs",
        "sqr",
        "sqrt",
        "fma",
        "mul_pow2",
        "difference_of_products",
        "sum_of_products",
        "sum_squares",
        "quadratic",
        "float_mul",
        "float_add",
        "float_sub",
        "div_float",
        "float_div",
        "chain",
    } <= ops
    e = _run(REGISTRY["efloat.enclosure"], FLOAT64, n=50)[0][1]
    eops = {k.removeprefix("violated.") for k in e.metrics if k.startswith("violated.")}
    assert {"add", "sub", "mul", "div", "neg", "abs", "sqrt", "quadratic"} <= eops


def test_reference_properties_skip_foreign_targets():
    foreign = TargetInfo(spec="mt32", name="mt32")
    builtin = TargetInfo(spec="robustray", name="robustray", builtin=True)
    for pid in HOLDING + [
        "box.conservative",
        "tri.p_error",
        "interval.enclosure",
        "sphere.t_bound",
    ]:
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
        TriTBound("corrected")


# ---------------------------------------------------------------------------------------------
# box.conservative on off-lattice grazing rays (harness.families.extra.box_graze)


@pytest.mark.parametrize("prec", PRECS, ids=lambda p: p.name)
def test_box_graze_needs_the_enlargement_factor(prec, monkeypatch):
    """Unmodified, every variant keeps every exact hit of box_graze (no NaN slab cases there);
    with the far-distance factor set to 1 some touching rays are lost."""
    import robustray.shapes.box as rbox

    b = gen("box_graze", {}, 1, 0, 600, prec)
    assert b.directions.dtype == prec.dtype and (b.directions != 0).all()
    faithful, corrected = BoxConservative(), BoxConservative("corrected")
    ev = faithful.evaluate(b)
    assert ev.oracle["hit"].sum() > 100, "the family must produce exact hits"
    assert ev.violated.sum() == 0
    assert corrected.check(b, None).violations == 0
    for kern in ("generic", "precomputed"):
        assert ev.answer[f"{kern}.t0"].dtype == prec.dtype
    monkeypatch.setattr(rbox, "_enlargement", lambda p: p.type(1))
    assert faithful.check(b, None).violations > 0
    assert corrected.check(b, None).violations > 0


# ---------------------------------------------------------------------------------------------
# tri.edge_sign


@pytest.mark.parametrize("prec", PRECS, ids=lambda p: p.name)
def test_edge_sign_sees_inexact_zeros(prec):
    """The edge family makes v3 float edge functions round to zero with a nonzero exact value
    (what pbrt's float32 fallback is for); float64 v3 (no fallback in pbrt) is only measured."""
    o = REGISTRY["tri.edge_sign"].check(gen("edge", {}, 0, 0, 400, prec), None)
    assert o.violations == 0
    assert o.metrics["inexact_zero.v3"].sum > 0
    assert o.metrics["inexact_zero.v4"].sum == 0  # DifferenceOfProducts keeps the sign
    assert ("violated.v3" in o.metrics) == (prec is FLOAT32)
    if prec is FLOAT64:
        # pbrt-v3 in double: a rounded-to-zero edge function makes b_i = 0 on a hit whose
        # exact e_i is not 0 (docs/findings.md, reference properties).
        assert o.metrics["unclaimed.v3_float64_wrong_sign_hit"].sum > 0


def test_edge_sign_catches_a_missing_fallback(monkeypatch):
    import robustray.shapes._watertight as wt

    b = gen("edge", {}, 0, 0, 400, FLOAT32)
    monkeypatch.setattr(wt, "edge_fallback_double", lambda e0, e1, e2, *a: (e0, e1, e2))
    o = REGISTRY["tri.edge_sign"].check(b, None)
    assert o.violations > 0
    assert o.metrics["violated.v3"].sum > 0


# ---------------------------------------------------------------------------------------------
# sphere.t_bound: v4 holds, v3 (pbrt-v3#44) is the documented failure


@pytest.mark.parametrize("prec", PRECS, ids=lambda p: p.name)
def test_sphere_t_bound_fails_only_through_v3(prec):
    prop = REGISTRY["sphere.t_bound"]
    v4 = v3 = 0
    for b, o in _run(prop, prec, n=90):
        v4 += o.metrics["violated.v4"].sum
        v3 += o.metrics["violated.v3"].sum
        assert o.violations >= o.metrics["violated.v3"].sum
        assert o.metrics["position.v4"].count > 0
        assert 0 <= o.metrics["position.v4"].min and o.metrics["position.v4"].max <= 1
        ev = prop.evaluate(b.take([0]))
        for variant in ("v4", "v3"):
            assert ev.answer[f"{variant}.t_low"].dtype == prec.dtype
    assert v4 == 0
    assert v3 > 0, "pbrt-v3's non-enclosing t intervals (docs/findings.md) must be found"


def test_sphere_t_bound_catches_a_narrowed_v4_interval(monkeypatch):
    """Not vacuous: v4 roots collapsed to their midpoints no longer enclose the exact root."""
    import robustray.shapes.sphere as rsph

    orig = rsph._roots_v4

    def collapsed(*args):
        ok, t0, t1 = orig(*args)
        return ok, (t0[0], t0[0], t0[0]), (t1[0], t1[0], t1[0])

    monkeypatch.setattr(rsph, "_roots_v4", collapsed)
    b = gen("sphere_random", {}, 0, 0, 200, FLOAT32)
    assert REGISTRY["sphere.t_bound"].check(b, None).metrics["violated.v4"].sum > 0


def test_sphere_p_error_catches_a_small_bound(monkeypatch):
    import robustray.shapes.sphere as rsph

    monkeypatch.setattr(rsph, "_p_error", lambda p, prec: prec.gamma(1) * abs(p) * prec.type(0))
    b = gen("sphere_random", {}, 0, 0, 200, FLOAT64)
    assert REGISTRY["sphere.p_error"].check(b, None).violations > 0


# ---------------------------------------------------------------------------------------------
# arena.* and blocked.*


@pytest.mark.parametrize("pid", MEMORY)
def test_memory_cases_cover_the_documented_ranges(pid):
    prop = REGISTRY[pid]
    b = gen(prop.families[0], {}, 0, 0, 300, FLOAT32)
    a = b.arrays
    if prop.families[0] == "arena_sequences":
        assert a["bytes"].max() == 2048 or a["bytes"].max() >= 2000
        assert a["reset"].any() and set(a["allocator"].tolist()) == {0, 1}
        assert set(a["kind"].ravel().tolist()) == {0, 1, 2}
    else:
        block = 2 ** a["log_block_size"]
        assert (a["u_res"] % block != 0).any() and (a["u_res"] % block == 0).any()
        assert set(a["log_block_size"].tolist()) == set(range(6))
        assert set(a["element"].tolist()) == {0, 1, 2, 3}


def test_replay_uses_the_working_dtype():
    for prec in PRECS:
        b = gen("arena_sequences", {}, 0, 0, 20, prec)
        rep = reference_arena.replay_sequence(b.arrays, 0, prec)
        typed = [v for v in rep["views"] if v.dtype.kind != "u"]
        for v in typed:
            assert v.dtype == prec.dtype or v.dtype["t"] == prec.dtype
        blocked = gen("blocked_arrays", {}, 0, 0, 5, prec)
        ba, data, _ = reference_blocked.build_blocked(blocked.arrays, 0, prec)
        assert ba.dtype == data.dtype


def test_splitmix64_gives_the_reference_stream():
    # SplitMix64 started at state 0: the published reference implementation's first outputs.
    got = reference_blocked.splitmix64(0, 3).tolist()
    assert got == [0xE220A8397B1DCDAF, 0x6E789E6AA1B965F4, 0x06C45D188009454F]
    assert reference_blocked.splitmix64(7, 40)[:5].tolist() == (
        reference_blocked.splitmix64(7, 5).tolist()
    )


@pytest.mark.parametrize("prec", PRECS, ids=lambda p: p.name)
@pytest.mark.parametrize("kind", range(4))
def test_blocked_values_are_finite_spread_and_of_the_element_dtype(prec, kind):
    dt = element_dtype(kind, prec)
    scale = prec.dtype.type(3.5)
    data = reference_blocked._values(dt, 4096, 12345, scale)
    assert data.dtype == dt and data.shape == (4096,)
    assert np.array_equal(data, reference_blocked._values(dt, 4096, 12345, scale))
    assert not np.array_equal(data, reference_blocked._values(dt, 4096, 12346, scale))
    fields = [data[n] for n in dt.names] if dt.names else [data]
    for f in fields:
        if f.dtype.kind == "f":
            assert f.dtype == prec.dtype
            assert np.isfinite(f).all() and (f >= -scale).all() and (f < scale).all()
            assert f.min() < -scale / 2 and f.max() > scale / 2
        else:  # integers spread over the whole type, negative ones included where signed
            info = np.iinfo(f.dtype)
            assert f.min() < info.min / 2 + info.max / 4 and f.max() > info.max / 2
            assert np.unique(f).size > min(1000, info.max // 2)


def _reset_keeping_current_available(self):
    self.current_block_pos = 0
    cur = [self.current_block] if self.current_block is not None else []
    self.available_blocks[:0] = self.used_blocks + cur
    self.used_blocks = []


@pytest.mark.parametrize(
    ("pid", "module_attr", "broken"),
    [
        ("arena.aligned", ("MemoryArena", "round_up"), lambda self, n: n),
        ("arena.no_overlap", ("MemoryArena", "reset"), _reset_keeping_current_available),
        ("arena.accounting", ("MemoryArena", "total_allocated"), lambda self: 0),
        (
            "blocked.indexing",
            ("BlockedArray", "_offsets"),
            lambda self, u, v: (
                (self.block_size**2)
                * (self.u_blocks * (v >> self.log_block_size) + (u >> self.log_block_size))
                + self.block_size * (u & (self.block_size - 1))
                + (v & (self.block_size - 1))
            ),
        ),
    ],
    ids=["aligned", "no_overlap", "accounting", "indexing"],
)
def test_memory_properties_catch_planted_bugs(monkeypatch, pid, module_attr, broken):
    """Not vacuous: an arena that does not round, one whose reset also lists the current
    block as available (first-fit later hands it out again from position 0), one with wrong
    books, and a BlockedArray with u and v swapped inside a block are caught."""
    import robustray.memory as rm

    monkeypatch.setattr(getattr(rm, module_attr[0]), module_attr[1], broken)
    prop = REGISTRY[pid]
    b = gen(prop.families[0], {"allocator": "arena"} if "arena" in pid else {}, 0, 0, 60, FLOAT32)
    assert prop.check(b, None).violations > 0


def test_reuse_excludes_oversized_blocks_as_documented():
    """Requests above block_size (blocks 2^10..2^11, requests up to 2^11) are excluded, not
    judged: the first-fit reuse gap is a documented pbrt finding, outside the claim."""
    b = gen(
        "arena_sequences",
        {"block_log_min": 10, "block_log_max": 11, "allocator": "arena"},
        0,
        0,
        120,
        FLOAT32,
    )
    o = REGISTRY["arena.reuse"].check(b, None)
    assert o.violations == 0
    assert o.metrics["excluded.oversized"].sum > 0
    assert o.metrics["epochs_replayed"].sum > 0


# ---------------------------------------------------------------------------------------------
# Hunting scores


@pytest.mark.parametrize("pid", ["tri.t_bound", "interval.enclosure", "sphere.t_bound"])
def test_hunt_scores_are_defined_on_strategy_cases(pid):
    from hypothesis import HealthCheck, given, settings

    prop = REGISTRY[pid]
    seen = []

    @settings(
        max_examples=15, database=None, deadline=None, suppress_health_check=list(HealthCheck)
    )
    @given(prop.hunt_strategy(FLOAT32))
    def check(case):
        assert case.n_cases == 1
        assert case.family == (prop.hunt_family or prop.families[0])
        seen.append(prop.score(case, None))

    check()
    assert all(isinstance(s, float) and s == s for s in seen)


def test_interval_score_sign_matches_the_verdict():
    prop = REGISTRY["interval.enclosure"]
    b = gen("interval_operands", {"arity": 4}, 0, 0, 300, FLOAT32)
    ev = prop.evaluate(b, scores=True)
    score = ev.oracle["enclosure_score"]
    # A positive score (exact value past a bound) is a violation of a value operation.
    assert not (score > 0)[~ev.violated].any()
    assert (score[~ev.violated] <= 0).all()


@pytest.mark.parametrize("prec", [FLOAT32, FLOAT64])
def test_interval_scores_of_the_violations_are_the_full_scores_there(prec):
    # A batch scores only its violations: those rows must read what scoring every row
    # gives, the others NaN, and the filtered scores must be the exact tier's.
    from harness.oracle import force_exact

    prop = REGISTRY["interval.enclosure"]
    b = gen("interval_operands", {"arity": 4}, 3, 0, 300, prec)
    ev = prop.evaluate(b, scores=True)
    bad = np.flatnonzero(ev.violated)
    assert bad.size  # pbrt-v4's DifferenceOfProducts misses in both precisions
    assert np.array_equal(ev.score[bad], ev.oracle["enclosure_score"][bad])
    assert np.isnan(np.delete(ev.score, bad)).all()
    with force_exact():
        exact = prop.evaluate(b, scores=True)
    assert np.array_equal(exact.score, ev.score, equal_nan=True)
    assert np.array_equal(exact.oracle["enclosure_score"], ev.oracle["enclosure_score"])


def test_a_nan_bound_scores_as_the_worst_violation():
    """The deep campaign's efloat.enclosure case (docs/findings.md, "Quirks reproduced, not
    defects"): the divisor EFloat(2^-148, err 2^-149) holds [0, 2^-147] after pbrt's
    NextFloatDown, so [0, 0] / it is NaN. A NaN bound encloses nothing: the case scores +inf,
    not the 0 of its other operations."""
    from harness.families import OperandBatch

    f32 = np.float32
    tiny = np.finfo(f32).smallest_subnormal  # 2^-149
    row = np.array([[0, 2 * tiny, 861 * tiny]], f32)
    arrays = {
        "value": row,
        "error": np.array([[0, tiny, 0]], f32),
        "low": np.zeros((1, 3), f32),
        "high": np.array([[0, 1, 1]], f32),
        "pick": np.array([[0, 4 * tiny, 861 * tiny]], f32),
        "magnitude_class": np.array([[4, 3, 3]]),
        "error_kind": np.array([[0, 3, 0]]),
        "pick_kind": np.array([[2, 1, 0]]),
    }
    b = OperandBatch(
        "interval_operands",
        {"arity": 3, "mix": "mixed"},
        0,
        0,
        FLOAT32,
        arrays,
        frozenset({"magnitude_class", "error_kind", "pick_kind"}),
    )
    ev = REGISTRY["efloat.enclosure"].evaluate(b)
    assert ev.violated.tolist() == [True]
    assert ev.signature["operation"][0] == "div"
    assert ev.score.tolist() == [np.inf]


@pytest.mark.parametrize("pid", ["tri.t_bound", "interval.enclosure", "sphere.t_bound"])
def test_hunt_records_a_worst_case(pid):
    """The runner's hunting loop (the worker's _hunt) runs on the property and returns its
    worst case with a score; for sphere.t_bound that is a v3 violation (pbrt-v3#44)."""
    from harness.campaign.worker import _hunt

    res = _hunt(REGISTRY[pid], None, FLOAT32, 20, 1)
    worst = res["worst"]
    assert worst is not None and worst["case"]["family"] == REGISTRY[pid].hunt_family
    assert res["outcome"]["cases"] >= 1
    assert res["outcome"]["metrics"]["hunt.score"]["count"] >= 1
    if pid == "sphere.t_bound":
        assert worst["violates"] and worst["score"] > 0


@pytest.mark.parametrize(
    "pid,arity",
    [
        # The Interval pair takes about 10 s a precision (it checks about 1,000 cases/s): slow.
        pytest.param("interval.enclosure", 4, marks=pytest.mark.slow),
        ("efloat.enclosure", 3),
        pytest.param("interval.enclosure.corrected", 4, marks=pytest.mark.slow),
    ],
)
@pytest.mark.parametrize("prec", [FLOAT32, FLOAT64], ids=["f32", "f64"])
def test_violates_agrees_with_check_case_by_case(pid, arity, prec):
    """The shrinker's shortcut (violates: no metrics) must answer exactly as check() does,
    or a shrunk counterexample would not violate, or a violation would not shrink. The
    metrics are skipped inside violates() only: check() after it still measures."""
    prop = REGISTRY[pid]
    b = gen("interval_operands", {"arity": arity}, 3, 0, 120, prec)
    verdicts = [prop.violates(b.take([i]), None) for i in range(b.n_cases)]
    assert verdicts == [prop.check(b.take([i]), None).violations > 0 for i in range(b.n_cases)]
    if pid == "interval.enclosure" and prec is FLOAT32:
        assert any(verdicts)  # the mixed-sign DoP tie (docs/findings.md) shows up
    assert prop.check(b, None).metrics
