"""The shrink phase shares one wall budget across all its counterexamples and workers.

toy.slow_shrink has 12 first counterexamples (6 per precision) whose shrinks take about
1.3 s each to their fixpoint (25 one-case checks of 50 ms): about 8 s on two workers without
a shared budget. With a 2 s budget the shrink loops together take at most the workers' 4 s,
the phase ends within the budget plus the jobs' fixed cost (measured by the same campaign
with a negligible budget), every counterexample is still stored, and those stopped by their
share are marked as shrunk partially, each a failing case its shrink reached.
"""

from __future__ import annotations

import json
import time

import numpy as np
import pytest

from harness.campaign import CampaignSpec, run_campaign

BUDGET = 2.0
WORKERS = 2
JOBS = 12


def _x(tree: dict) -> float:
    return float.fromhex(tree["x"][0])


def _run(toys, root, budget):
    marks: dict[str, float] = {}

    def log(msg: str) -> None:
        if msg.startswith("shrinking"):
            marks["start"] = time.monotonic()

    spec = CampaignSpec(
        targets=("toy:builtin",),  # a reference-level claim runs on a built-in target
        properties=("toy.slow_shrink",),
        cases=400,
        batch_size=20,
        plugins=(toys,),
        workers=WORKERS,
        counterexamples_per_task=JOBS // 2,
        shrink_time=30.0,
        shrink_budget=budget,
    )
    run_campaign(spec, root, log=log, measure=False)
    phase = time.monotonic() - marks["start"]
    cxs = [json.loads(p.read_text()) for p in sorted((root / "counterexamples").glob("*.json"))]
    return cxs, phase


@pytest.fixture(scope="module")
def slow_runs(toys, tmp_path_factory):
    base = tmp_path_factory.mktemp("budget")
    fixed = _run(toys, base / "fixed", 1e-3)  # the jobs' fixed cost alone
    return fixed, _run(toys, base / "shared", BUDGET)


def test_the_phase_ends_near_the_shared_budget(slow_runs):
    (_, fixed_phase), (cxs, phase) = slow_runs
    assert len(cxs) == JOBS  # every first counterexample is stored
    # The shrink loops together stay within the workers' share of the budget ...
    assert sum(cx["shrink"]["elapsed"] for cx in cxs) <= BUDGET * WORKERS + 0.2
    assert max(cx["shrink"]["elapsed"] for cx in cxs) <= BUDGET + 0.1
    # ... and the phase within the budget plus the fixed cost of its jobs (regenerate the
    # batch, judge and describe the original and the shrunk case): unshared, about 8 s more.
    assert phase <= BUDGET + 1.5 * fixed_phase + 1.0


def test_a_shrink_stopped_by_the_budget_keeps_its_best_so_far(slow_runs):
    (fixed, _), (cxs, _) = slow_runs
    for cx in fixed:  # no time to shrink: the original, stored and marked
        assert cx["shrunk_partially"] is True and cx["shrink"]["stopped"] == "time"
        assert cx["case"]["x"] == cx["original_case"]["x"]
    partial = [cx for cx in cxs if cx["shrunk_partially"]]
    assert partial, "a 2 s budget cannot shrink 12 slow counterexamples to their fixpoints"
    for cx in partial:
        assert cx["shrunk"] is True and cx["shrink"]["fixpoint"] is False
        assert cx["shrink"]["stopped"] == "time"
        assert cx["still_violates"] is True and 0.5 < _x(cx["case"]) < 0.9  # a violation
        dtype = np.dtype(cx["case"]["dtype"])
        assert float(np.asarray(_x(cx["case"]), dtype)) == _x(cx["case"])  # of its precision
        if cx["shrink"]["accepted"] == 0:
            assert cx["case"]["x"] == cx["original_case"]["x"]
    for cx in cxs:
        if not cx["shrunk_partially"]:
            assert cx["shrink"]["fixpoint"] is True and cx["shrink"]["stopped"] is None
