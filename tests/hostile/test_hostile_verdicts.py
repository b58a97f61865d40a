"""Hostile targets against the runner's verdicts: what a death, a hang, a raise or a broken
target is reported as, and that the bookkeeping around them stays exact."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from harness.campaign import CampaignSpec, run_campaign
from harness.cli import main
from harness.exitcodes import ERR, OK, TARGET_UNUSABLE, VIOLATIONS
from harness.properties import BatchOutcome, Metric
from harness.replay import load_counterexample, replay
from harness.verify import verify

HERE = Path(__file__).resolve().parent


def _rows(summary):
    return {(r["id"], r["target"]): r for r in summary["properties"]}


def _toy_campaign(out: Path, plugins, targets, properties, cases: int):
    """A campaign of the toy and hostile plugins in batches of 8 on one worker, quiet and
    with no throughput measurement (these tests read verdicts and records)."""
    spec = CampaignSpec(
        targets=targets,
        properties=properties,
        cases=cases,
        batch_size=8,
        workers=1,
        plugins=plugins,
    )
    return run_campaign(spec, out, log=lambda m: None, measure=False)


def _verify_tmax(target: str, out: Path, cases: int, **kw):
    """tri.tmax alone on ``target``, one worker, no throughput measurement."""
    kw.setdefault("log", lambda m: None)
    return verify(
        target, out, properties=("tri.tmax",), cases=cases, workers=1, measure=False, **kw
    )


@pytest.mark.parametrize(
    "name, prop, other",
    [("crashes", "api.no_crash", "api.no_hang"), ("hangs", "api.no_hang", "api.no_crash")],
)
def test_a_death_on_the_probe_is_the_targets_no_crash_or_no_hang(tmp_path, name, prop, other):
    # Before: exit code 3, "target unusable", and no counterexample.
    target = f"{HERE / 'dies_on_probe.py'}:{name}"
    res = _verify_tmax(target, tmp_path / "run", 10, batch_timeout=2.0)
    assert res.exit_code == VIOLATIONS
    assert res.unusable == {}
    rows = _rows(res.summary)
    (full,) = [t for (_, t) in rows if t != "robustray"][:1]
    fault = rows[(prop, full)]
    assert (fault["status"], fault["cases"], fault["violations"]) == ("fail", 2, 1)
    (cx_rel,) = fault["counterexamples"]
    cx = json.loads((res.root / cx_rel).read_text())
    assert cx["property"] == prop and cx["via_property"] == "tri.interior_hit"
    assert cx["target_answer"]["outcome"] == ("crash" if prop == "api.no_crash" else "hang")
    assert "probe" in cx["target_answer"]["detail"]
    skipped = rows[("tri.tmax", full)]
    assert skipped["status"] == "skipped" and "one-triangle probe" in skipped["reason"]
    assert rows[(other, full)]["status"] == "skipped"
    if prop == "api.no_crash":
        # The stored probe replays as the same crash.
        # The target is a file the counterexample names: replay loads it on --trust-file only.
        outcome = replay(load_counterexample(res.root / cx_rel, trust_file=True), timeout=5.0)
        assert outcome.exit_code == VIOLATIONS
        assert "still crashed" in outcome.out[0]


def test_remap_moves_metric_worst_cases_too():
    part = BatchOutcome(
        cases=3, failures=[1], violations=1, metrics={"m": Metric.of(np.array([0.5, 3.0, 1.0]))}
    )
    assert part.metrics["m"].worst == "1"
    moved = part.remap([152, 404, 405])
    assert moved.failures == [404]
    assert moved.metrics["m"].worst == "404"  # before: still "1", a case of another batch
    assert part.metrics["m"].worst == "1"  # the part's own outcome is left alone


def test_a_split_batch_keeps_its_worst_case_index(hostile_plugins, tmp_path):
    # hostile.poison_first's batch kills toy:segv at case 0; the other seven cases are
    # bisected into parts [1], [2, 3] and [4..7] whose outcomes are merged: the metric's
    # worst case must index the whole batch (before, it was an index into its part).
    _toy_campaign(tmp_path, hostile_plugins, ("toy:segv",), ("hostile.poison_first",), 8)
    (rec,) = [json.loads(line) for line in (tmp_path / "results.jsonl").read_text().splitlines()]
    assert [c["index"] for c in rec["crashes"]] == [0]
    from harness.campaign.registry import get_family, precision_named

    batch = get_family("toy.unit").gen(
        "toy.unit", rec["params"], rec["seed"], 0, 8, precision_named("float32")
    )
    x = batch.x.astype(np.float64)
    x[0] = -np.inf  # the crashing case has no value
    assert rec["outcome"]["metrics"]["value"]["worst"] == f"{rec['key']}:{int(np.argmax(x))}"


def test_a_worker_killed_while_shrinking_is_shrunk_on_resume(
    hostile_plugins, tmp_path, monkeypatch
):
    flag = tmp_path / "kill-once"
    flag.write_text("")
    monkeypatch.setenv("ROBUSTRAY_HOSTILE_FLAG", str(flag))
    out = tmp_path / "run"
    _toy_campaign(out, hostile_plugins, ("hostile:killshrink",), ("toy.poisoned",), 24)
    assert not flag.exists()  # the shrinking worker was killed
    # The first counterexample; the row's worst is stored beside it under its own name.
    (path,) = [
        p for p in (out / "counterexamples").glob("toy.poisoned__*.json") if "__worst" not in p.name
    ]
    first = json.loads(path.read_text())
    assert first["shrunk"] is False and "died" in first["shrink_failed"]
    assert first["still_violates"]
    _toy_campaign(out, hostile_plugins, ("hostile:killshrink",), ("toy.poisoned",), 24)  # resume
    again = json.loads(path.read_text())
    assert again["shrunk"] is True and "shrink_failed" not in again
    assert again["case"]["x"] == [float.hex(16.0)]


def _cx_file(tmp_path, prop, target, x, plugins):
    case = {"family": "toy.unit", "dtype": "float32", "x": [float.hex(x)], "meta": {}}
    data = {
        "format_version": 1,
        "property": prop,
        "claim": "",
        "target": target,
        "family": "toy.unit",
        "params": {},
        "precision": "float32",
        "seed": 0,
        "batch": 0,
        "batch_seed": 0,
        "index": 0,
        "plugins": list(plugins),
        "replay": "",
        "case": case,
        "original_case": case,
        "shrunk": False,
        "shrink": None,
        "still_violates": True,
        "oracle_answer": {},
        "target_answer": {},
    }
    path = tmp_path / f"{prop}.json"
    path.write_text(json.dumps(data))
    return path


def _load(path, target, plugins):
    # A plugin's target is not built-in: replay loads it when the command line names it, and
    # imports the plugins the command line gives.
    return load_counterexample(path, target=target, plugins=plugins)


def test_replay_times_the_target_not_the_check(hostile_plugins, tmp_path):
    # hostile.slowcheck spends 2 s of its own before asking the (instant) target. Before,
    # the whole job counted, and a 1 s timeout reported "the target still hung".
    path = _cx_file(tmp_path, "hostile.slowcheck", "toy:ok", 0.5, hostile_plugins)
    outcome = replay(_load(path, "toy:ok", hostile_plugins), timeout=1.0)
    assert outcome.exit_code == OK, outcome
    assert "now holds" in outcome.out[-1]


def test_replay_still_reports_a_target_that_hangs(hostile_plugins, tmp_path):
    path = _cx_file(tmp_path, "toy.small", "toy:hang", 2000.0, hostile_plugins)
    outcome = replay(_load(path, "toy:hang", hostile_plugins), timeout=1.0)
    assert outcome.exit_code == VIOLATIONS
    assert "still hung" in outcome.out[0]


def test_a_property_that_errors_prints_the_verdict_error(toys, tmp_path):
    res = CliRunner().invoke(
        main,
        [
            "campaign",
            "--target",
            "toy:raise",
            "--property",
            "toy.small",
            "--cases",
            "8",
            "--workers",
            "1",
            "--plugin",
            toys,
            "--out",
            str(tmp_path / "run"),
        ],
    )
    assert res.exit_code == ERR, res.output
    assert "verdict: error" in res.output and "verdict: fail" not in res.output


def test_a_target_unusable_mid_run_says_so_on_every_row(hostile_plugins, tmp_path):
    # Before: the rows whose batches never ran said "the time budget ran out".
    props = ("toy.small", "toy.poisoned")
    res = _toy_campaign(tmp_path, hostile_plugins, ("hostile:breaks",), props, 16)
    assert res.exit_code == TARGET_UNUSABLE
    rows = _rows(res.summary)
    for prop in ("toy.small", "toy.poisoned"):
        row = rows[(prop, "hostile:breaks")]
        assert row["status"] == "error", row
        assert "time budget" not in row["reason"]
    reasons = [rows[(p, "hostile:breaks")]["reason"] for p in ("toy.small", "toy.poisoned")]
    assert any("became unusable during the run" in r for r in reasons), reasons


def test_a_death_no_part_of_the_batch_reproduces_still_fails_no_crash(tmp_path, monkeypatch):
    # Before: the batch was split, both halves ran, and api.no_crash read "pass".
    flag = tmp_path / "crash-once"
    flag.write_text("")
    monkeypatch.setenv("ROBUSTRAY_HOSTILE_FLAG", str(flag))
    res = _verify_tmax(f"{HERE / 'crashes_once.py'}:factory", tmp_path / "run", 20)
    assert not flag.exists()  # the worker did die once
    rows = _rows(res.summary)
    (full,) = [t for (_, t) in rows if t != "robustray"][:1]
    crash = rows[("api.no_crash", full)]
    assert (crash["status"], crash["violations"]) == ("fail", 1)
    assert "no part of them does so alone" in crash["reason"]
    assert rows[("tri.tmax", full)]["status"] == "pass"  # the halves' answers still count
    (rec,) = [
        json.loads(line)
        for line in (res.root / "results.jsonl").read_text().splitlines()
        if json.loads(line).get("unreproduced")
    ]
    assert rec["unreproduced"][0]["kind"] == "crash" and rec["crashes"] == []
    assert res.exit_code == VIOLATIONS
