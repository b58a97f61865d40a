"""``robustray compare``: real results directories from small campaigns, one target planted bad.

The campaigns run the same spec (``target.py:factory``) from directories holding a good and
two bad versions of the file, the way a user compares two versions of their intersector.
"""

from __future__ import annotations

import json
import shutil
from fractions import Fraction
from pathlib import Path

import pytest
from click.testing import CliRunner
from verify_helpers import PLUGIN, PROP, write_target

from harness.campaign import CampaignSpec, run_campaign
from harness.cli import main
from harness.compare import (
    _more_violations,
    compare_runs,
    format_table,
    load_run,
)
from harness.properties import Metric
from harness.results import PropertyRow
from reports.compare import comparison_html

SPEC = "target.py:factory"


def _campaign(base: Path, name: str, drop_below: float, monkeypatch) -> Path:
    where = base / f"src-{name}"
    where.mkdir()
    write_target(where, drop_below)
    monkeypatch.chdir(where)
    spec = CampaignSpec(
        targets=(SPEC,),
        properties=(PROP,),
        plugins=(PLUGIN,),
        cases=300,
        batch_size=100,
        workers=1,
        time_budget=600.0,
    )
    # The compared throughput is the check time of results.jsonl, not throughput.json.
    res = run_campaign(spec, base / name, log=lambda _msg: None, measure=False)
    return res.root


@pytest.fixture(scope="module")
def runs(tmp_path_factory) -> dict[str, Path]:
    """Results dirs: good, bad (drops b1 < 0.25) and worse (drops b1 < 0.5)."""
    base = tmp_path_factory.mktemp("compare")
    with pytest.MonkeyPatch.context() as mp:
        out = {
            name: _campaign(base, name, drop, mp)
            for name, drop in (("good", 0.0), ("bad", 0.25), ("worse", 0.5))
        }
    return out


def _row(cmp, prop=PROP):
    (row,) = [r for r in cmp.rows if r.prop == prop]
    return row


def _invoke(*args):
    return CliRunner().invoke(main, ["compare", *map(str, args)])


def test_the_planted_runs_are_what_the_tests_assume(runs):
    good = load_run(runs["good"]).rows[(PROP, SPEC)]
    bad = load_run(runs["bad"]).rows[(PROP, SPEC)]
    worse = load_run(runs["worse"]).rows[(PROP, SPEC)]
    assert good.status == "pass" and good.violations == 0
    assert bad.status == worse.status == "fail"
    assert good.cases == bad.cases == worse.cases == 300
    assert 0 < bad.violations < worse.violations
    assert bad.counterexamples and worse.counterexamples


def test_new_failure_is_a_regression_exit_2(runs, tmp_path):
    page = tmp_path / "cmp.html"
    res = _invoke(runs["good"], runs["bad"], "--html", page)
    assert res.exit_code == 2, res.output
    cmp = compare_runs(load_run(runs["good"]), load_run(runs["bad"]))
    row = _row(cmp)
    assert row.kind == "regression"
    assert (row.old_status, row.new_status) == ("pass", "fail")
    new_rows = load_run(runs["bad"]).rows[(PROP, SPEC)]
    assert row.new_counterexamples == new_rows.counterexamples
    # The table names the row, the change and the counterexample file (absolute path).
    line = next(ln for ln in res.output.splitlines() if ln.startswith(PROP))
    assert "regression" in line and "0/300" in line
    assert f"{new_rows.violations}/300" in line
    assert str(runs["bad"] / new_rows.counterexamples[0]) in res.output
    assert "1 regression(s)" in res.output
    text = page.read_text(encoding="utf-8")
    assert text.startswith("<!DOCTYPE html>") and 'class="regression"' in text
    assert "<script" not in text and "http" not in text  # self-contained, no requests


def test_fixed_property_exits_0(runs):
    res = _invoke(runs["bad"], runs["good"])
    assert res.exit_code == 0, res.output
    row = _row(compare_runs(load_run(runs["bad"]), load_run(runs["good"])))
    assert row.kind == "fixed"
    assert row.gone_counterexamples and not row.new_counterexamples
    assert "0 regression(s), 1 fixed" in res.output


def test_more_violations_is_a_regression_fewer_is_not(runs):
    worse = compare_runs(load_run(runs["bad"]), load_run(runs["worse"]))
    assert _row(worse).kind == "regression"
    assert _invoke(runs["bad"], runs["worse"]).exit_code == 2
    better = compare_runs(load_run(runs["worse"]), load_run(runs["bad"]))
    assert _row(better).kind == "changed"
    assert _invoke(runs["worse"], runs["bad"]).exit_code == 0


def test_same_run_is_unchanged(runs):
    cmp = compare_runs(load_run(runs["good"]), load_run(runs["good"]))
    assert all(r.kind == "unchanged" for r in cmp.rows)
    assert not any(r.metrics for r in cmp.rows)
    res = _invoke(runs["good"], runs["good"])
    assert res.exit_code == 0 and "0 regression(s), 0 fixed, 0 changed" in res.output


def test_metric_changes_are_exact(runs):
    old, new = load_run(runs["good"]), load_run(runs["bad"])
    row = _row(compare_runs(old, new))
    (mc,) = [m for m in row.metrics if m.name == "t"]
    # Against the stored exact forms, not the rounded decimals.
    for run, mx, mean in ((old, mc.old_max, mc.old_mean), (new, mc.new_max, mc.new_mean)):
        m = Metric.from_json(run.rows[(PROP, SPEC)].metrics["t"])
        assert mx == m.max
        assert mean == m.sum / m.finite_count and isinstance(mean, Fraction)
    assert mc.old_mean != mc.new_mean  # the dropped hits change the mean t
    assert "metric changes" in format_table(compare_runs(old, new))


def test_throughput_is_read_from_results(runs):
    row = _row(compare_runs(load_run(runs["good"]), load_run(runs["bad"])))
    old_tp, new_tp = row.throughput
    recs = [json.loads(line) for line in (runs["good"] / "results.jsonl").read_text().splitlines()]
    recs = [r for r in recs if r["kind"] == "batch" and r["property"] == PROP]
    assert old_tp == pytest.approx(
        sum(r["n_cases"] for r in recs) / sum(r["elapsed"] for r in recs)
    )
    assert new_tp is not None and new_tp > 0


def test_rate_rule_when_case_counts_differ():
    def row(violations, cases):
        return PropertyRow("p", "t", "fail", cases=cases, violations=violations)

    old = row(2, 100)
    assert _more_violations(old, row(3, 100))
    assert not _more_violations(old, row(2, 100))
    # Ten times the cases and more violations, but a lower rate: not more violations.
    assert not _more_violations(old, row(19, 1000))
    assert _more_violations(old, row(21, 1000))


def test_html_escapes_strings_from_files(runs, tmp_path):
    hostile = '<script>alert("x")</script>&'
    dirs = []
    for name in ("a", "b"):
        d = tmp_path / name
        shutil.copytree(runs["good"] if name == "a" else runs["bad"], d)
        summary = json.loads((d / "summary.json").read_text())
        for r in summary["properties"]:
            r["target"] = hostile
        (d / "summary.json").write_text(json.dumps(summary))
        dirs.append(d)
    page = comparison_html(compare_runs(load_run(dirs[0]), load_run(dirs[1])))
    assert hostile not in page and "<script" not in page
    assert "&lt;script&gt;alert(&quot;x&quot;)&lt;/script&gt;&amp;" in page


def test_unreadable_directories_exit_1(runs, tmp_path):
    res = _invoke(runs["good"], tmp_path / "nowhere")
    assert res.exit_code == 1
    assert "has no summary.json" in res.output
    bad = tmp_path / "broken"
    bad.mkdir()
    (bad / "summary.json").write_text("{not json")
    res = _invoke(bad, runs["good"])
    assert res.exit_code == 1 and "is not a robustray summary.json" in res.output
    assert _invoke(runs["good"]).exit_code == 1  # usage: NEW_DIR missing
