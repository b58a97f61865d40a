"""The generic float-leaf shrinker."""

from __future__ import annotations

import json
import math
import time

import numpy as np

from harness.campaign.shrink import candidates, complexity, shrink_json


def _tree(*xs, meta=0.123):
    return {"x": [float.hex(x) for x in xs], "plain": 3.75, "n": 3, "meta": {"m": meta}}


def _x(tree):
    return [float.fromhex(h) for h in tree["x"]]


def test_planted_failure_shrinks_to_a_small_case():
    # Fails when x0 * x1 > 100: the minimal failing values are powers of two.
    def fails(t):
        a, b = _x(t)
        return a * b > 100

    start = _tree(1234.56789, 0.9876543)
    out, stats = shrink_json(start, fails)
    a, b = _x(out)
    assert fails(out)
    assert complexity(a) < complexity(1234.56789) and complexity(b) < complexity(0.9876543)
    assert {a, b} <= {1.0, 2.0, 4.0, 8.0, 16.0, 32.0, 64.0, 128.0}
    assert a * b == 128.0  # the simplest product above 100
    assert out["plain"] == 0.0  # irrelevant leaves go to zero
    assert out["meta"] == {"m": 0.123}  # readable parameters are left alone
    assert out["n"] == 3  # integers are not float leaves
    assert stats.accepted >= 3 and not stats.exhausted
    assert start["x"] == [float.hex(1234.56789), float.hex(0.9876543)]  # input untouched


def test_float32_candidates_stay_float32():
    rng = np.random.default_rng(1)
    for x in rng.standard_normal(50).astype(np.float32) * np.float32(1e3):
        for c in candidates(float(x)):
            assert float(np.float32(c)) == c


def test_every_accepted_step_is_strictly_simpler():
    seen = []

    def fails(t):
        x = _x(t)[0]
        seen.append(x)
        return x > 0.3

    out, _ = shrink_json(_tree(0.7777), fails)
    assert _x(out) == [1.0]  # 1 (exponent 0) is simpler than 0.5
    assert all(complexity(x) < complexity(0.7777) for x in seen)


def test_time_budget_stops_shrinking():
    out, stats = shrink_json(_tree(*([1.2345] * 50)), lambda t: True, time_limit=0.0)
    assert stats.exhausted and stats.checks == 0
    assert out == _tree(*([1.2345] * 50))


def test_non_finite_and_special_values():
    assert complexity(0.0) < complexity(5e-324) < complexity(math.inf)
    out, _ = shrink_json({"v": "nan"}, lambda t: True)
    assert out == {"v": float.hex(0.0)}


def test_a_shrink_stopped_by_time_returns_its_best_so_far():
    # Each check takes 20 ms and every trial with x0 * x1 > 100 fails: the time limit stops
    # the search long before its fixpoint, after some accepted steps.
    def fails(t):
        time.sleep(0.02)
        a, b = _x(t)
        return a * b > 100

    start = _tree(1234.56789, 0.9876543)
    out, stats = shrink_json(start, fails, time_limit=0.5)
    assert stats.stopped == "time" and stats.exhausted
    assert stats.to_json()["fixpoint"] is False and stats.to_json()["stopped"] == "time"
    assert stats.accepted >= 1 and fails(out)  # simpler than the input, and still failing
    assert out != start
    full, done = shrink_json(start, lambda t: _x(t)[0] * _x(t)[1] > 100)
    assert done.stopped is None and full != out  # the fixpoint is simpler still


def test_the_check_budget_stops_a_shrink_too():
    out, stats = shrink_json(_tree(*([1.2345] * 5)), lambda t: True, max_checks=3)
    assert stats.stopped == "checks" and stats.checks == 3
    assert _x(out)[:3] == [0.0, 0.0, 0.0] and _x(out)[3:] == [1.2345, 1.2345]


def test_no_trial_is_checked_twice():
    # The last pass re-tries every leaf after the last accepted change against the same case:
    # the memo answers those; every check is of a tree never checked before.
    checked = []

    def fails(t):
        checked.append(json.dumps(t, sort_keys=True))
        a, b = _x(t)
        return a > 0.5 and b == 0.93  # b cannot shrink: every pass-2 trial of b is a repeat

    out, stats = shrink_json({"x": [float.hex(0.91), float.hex(0.93)]}, fails)
    assert _x(out) == [1.0, 0.93] and stats.passes == 2 and stats.stopped is None
    assert len(checked) == len(set(checked)) == stats.checks
    assert stats.memo_hits > 10


def _product_fails(t):
    a, b = _x(t)
    return a * b > 100


def test_judging_candidates_together_takes_the_same_steps_in_fewer_calls():
    start = _tree(1234.56789, 0.9876543)
    alone, alone_stats = shrink_json(start, _product_fails)
    calls = []

    def judge_many(trees):
        calls.append(len(trees))
        return [_product_fails(t) for t in trees]

    together, stats = shrink_json(start, _product_fails, judge_many=judge_many)
    assert together == alone and stats.accepted == alone_stats.accepted
    assert max(calls) > 1 and len(calls) < alone_stats.checks / 4


def test_a_step_judge_many_alone_claims_is_not_taken():
    # judge_many says every candidate fails: each is confirmed alone before it is accepted,
    # so the steps are still those of the one-by-one search.
    start = _tree(1234.56789, 0.9876543)
    alone, _ = shrink_json(start, _product_fails)
    lying, stats = shrink_json(start, _product_fails, judge_many=lambda ts: [True] * len(ts))
    assert lying == alone and _product_fails(lying) and stats.stopped is None
    refusing, _ = shrink_json(start, _product_fails, judge_many=lambda ts: [False] * len(ts))
    # A step needs judge_many's word (or, for a trial judged on its own, still_fails').
    assert _x(refusing) == [1234.56789, 0.9876543]


def test_every_step_is_still_fails_own_verdict_whatever_the_budget():
    # judge_many says every candidate fails; wherever the check budget stops the search, the
    # case it returns fails under still_fails, since no step rests on judge_many's word.
    start = {"x": [float.hex(2.5), float.hex(3.5), float.hex(-7.25)]}

    def fails(t):
        a, b, c = _x(t)
        return b != 0.0 and a * b > 1 and c < -1

    for budget in range(1, 400, 7):
        out, _ = shrink_json(
            start, fails, judge_many=lambda ts: [True] * len(ts), max_checks=budget
        )
        assert fails(out), budget
