"""Contracts, conventions, inconclusive rows, same answers and parameters, through verify.

The targets are tests/unit/targets/contract_targets.py; the toy plugin of the campaign tests
supplies a property whose oracle cannot decide some cases. Budgets are tiny.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from click.testing import CliRunner

from harness.cli import main
from harness.compare import compare_runs, format_table, load_run
from harness.exitcodes import INCONCLUSIVE, OK, VIOLATIONS
from harness.results import PropertyRow, read_summary
from harness.verify import verdict_table, verdicts, verify

HERE = Path(__file__).resolve().parent
TARGETS = HERE / "targets" / "contract_targets.py"
TOYS = str(HERE / "campaign" / "toys.py")


def spec(name: str) -> str:
    return f"{TARGETS}:{name}"


def run(tmp_path, target, props, name="out", **kw):
    kw.setdefault("cases", 200)
    kw.setdefault("workers", 2)
    kw.setdefault("shrink_time", 1.0)
    kw.setdefault("measure", False)  # the verdicts are tested here, not the throughput
    return verify(target, tmp_path / name, properties=tuple(props), log=lambda _m: None, **kw)


def test_a_closed_interval_target_that_is_otherwise_correct_passes(tmp_path):
    res = run(tmp_path, spec("closed_exact"), ["tri.behind_origin", "tri.clear_miss"])
    behind = res.row("tri.behind_origin")
    assert res.exit_code == OK, res.verdict_text()
    assert behind["status"] == "pass" and behind["violations"] == 0
    assert behind["conventions"] > 0  # hits at exactly t = 0: shown, never violations
    text = res.verdict_text()
    assert "conventions" in text.splitlines()[0]
    assert "contract t_min=closed" in text
    assert f"tri.behind_origin: 0 defects, {behind['conventions']} convention events" in text
    summary = read_summary(res.root)
    assert summary.target_info[res.target].contract["t_min"] == "closed"
    assert summary.row("tri.behind_origin", res.target).conventions == behind["conventions"]
    assert res.label == "closed-exact" and str(TARGETS.parent) not in text


def test_the_same_target_undeclared_fails_on_exactly_its_convention(tmp_path):
    undeclared = run(tmp_path, spec("closed_exact_undeclared"), ["tri.behind_origin"], "a")
    row = undeclared.row("tri.behind_origin")
    assert undeclared.exit_code == VIOLATIONS and row["conventions"] == 0
    declared = run(
        tmp_path,
        spec("closed_exact_undeclared"),
        ["tri.behind_origin"],
        "b",
        contract={"t_min": "closed"},
    )
    again = declared.row("tri.behind_origin")
    assert declared.exit_code == OK
    # Every violation of the undeclared run was the convention, and nothing else.
    assert (again["violations"], again["conventions"]) == (0, row["violations"])
    cx = json.loads((undeclared.root / row["counterexamples"][0]).read_text())
    assert cx["contract"]["t_min"] == "open"


def test_tmax_none_and_may_raise_make_their_properties_not_applicable(tmp_path):
    res = run(tmp_path, spec("no_tmax"), ["tri.tmax", "tri.interior_hit"], "tmax", cases=100)
    tmax = res.row("tri.tmax")
    assert tmax["status"] == "skipped" and tmax["reason"].startswith("contract: tmax none")
    assert res.row("tri.interior_hit")["status"] == "pass" and res.exit_code == OK

    nan = run(tmp_path, spec("raises_on_nan"), ["ray.nonfinite"], "nan", cases=100)
    assert nan.row("ray.nonfinite")["status"] == "skipped"
    assert "contract: nonfinite may_raise" in nan.row("ray.nonfinite")["reason"]
    # Its raises on non-finite rays are excused elsewhere: interior_hit on non-finite rays.
    mixed = run(
        tmp_path,
        spec("raises_on_nan"),
        ["tri.interior_hit"],
        "mixed",
        cases=100,
        families=("nonfinite",),
    )
    assert mixed.row("tri.interior_hit")["violations"] == 0 and mixed.exit_code == OK
    # Held to the default contract, the raises are api.no_raise violations (a raise is
    # reported there, never as the running property's violation).
    strict = run(
        tmp_path,
        spec("raises_on_nan"),
        ["ray.nonfinite"],
        "strict",
        cases=100,
        contract={"nonfinite": "miss"},
    )
    assert strict.row("api.no_raise")["violations"] > 0 and strict.exit_code == VIOLATIONS
    assert strict.row("ray.nonfinite")["violations"] == 0


def test_a_property_with_undecided_cases_is_inconclusive_not_a_pass(tmp_path):
    res = run(tmp_path, "toy:ok", ["toy.undecided"], plugins=(TOYS,), cases=300, workers=1)
    row = res.row("toy.undecided")
    assert row["status"] == "inconclusive" and row["violations"] == 0 and row["undecided"] > 0
    assert res.exit_code == INCONCLUSIVE and not res.passed
    assert res.summary["verdict"] == "inconclusive"
    assert "verdict: inconclusive" in res.verdict_text()
    assert "inconclusive" in res.report() and "held" not in res.report()
    cli = CliRunner().invoke(
        main,
        ["campaign", "--target", "toy:ok", "--property", "toy.undecided", "--cases", "100"]
        + ["--plugin", TOYS, "--workers", "1", "--out", str(tmp_path / "cli")],
    )
    assert cli.exit_code == INCONCLUSIVE, cli.output
    assert "verdict: inconclusive" in cli.output


def test_a_wrapper_of_embree_gets_same_answers_as_embree(tmp_path):
    pytest.importorskip("embreex")
    res = run(tmp_path, spec("my_embree"), ["tri.behind_origin"], cases=400)
    row = res.row("tri.behind_origin")
    assert row["status"] == "fail" and row["counterexamples"]
    n = len(row["counterexamples"])
    summary = read_summary(res.root)
    stored = summary.row("tri.behind_origin", res.target)
    assert stored.same_answers["embree"] == {"same": n, "of": n}
    assert "embree" in stored.same_as()
    noun = "counterexample" if n == 1 else "counterexamples"
    assert f"on all {n} {noun}" in summary.same_answers_text(res.target)
    assert "same answers as" in res.verdict_text() and "embree" in res.verdict_text()
    # The documented finding of Embree's closed interval labels the wrapper by behaviour.
    assert any("tnear = 0" in k.summary for k in stored.known_findings())
    same = json.loads((res.root / "same_answers.json").read_text())
    for rel in row["counterexamples"]:
        assert same["counterexamples"][rel]["same_as"]["embree"] is True
        assert same["counterexamples"][rel]["same_as"]["mt32"] is False


# About 17 s (four verify runs); parameterised ids are also tested in tests/unit/targets.
@pytest.mark.slow
def test_two_parameterisations_are_two_targets_in_compare(tmp_path):
    a = run(tmp_path, spec("epsilon") + "?t_epsilon=0", ["tri.clear_miss"], "a", cases=100)
    b = run(tmp_path, spec("epsilon") + "?t_epsilon=1e-6", ["tri.clear_miss"], "b", cases=100)
    assert a.target.endswith("?t_epsilon=0") and b.target.endswith("?t_epsilon=1e-06")
    assert a.target != b.target
    cmp = compare_runs(load_run(a.root), load_run(b.root))
    kinds = {(r.target, r.kind) for r in cmp.rows if r.prop == "tri.clear_miss"}
    assert kinds == {(a.target, "removed"), (b.target, "added")}
    text = format_table(cmp)
    assert "epsilon?t_epsilon=0 " in text and "epsilon?t_epsilon=1e-06" in text
    assert str(TARGETS.parent) not in text.split("\n", 1)[1]  # only the header names the dirs


def test_metric_only_rows_read_measured_and_tolerances_are_per_property():
    stored = [
        PropertyRow("tri.watertight_vertex", "t", "fail", cases=100_000, violations=2),
        PropertyRow("tri.watertight_edge", "t", "fail", cases=100_000, violations=2),
        PropertyRow(
            "spawn.self_hit_rate",
            "t",
            "measured",
            cases=10,
            violations=5,
            metrics={"self_hit_rate_reflected": {"mean": 0.5}},
        ),
    ]
    rows = verdicts(stored, tolerate={"tri.watertight_vertex": 2e-5})
    assert [r["status"] for r in rows] == ["pass (tolerated)", "fail", "measured"]
    table = verdict_table(rows)
    (line,) = [x for x in table.splitlines() if x.startswith("spawn.self_hit_rate")]
    assert " measured " in line and " pass " not in line
    rows = verdicts(stored, tolerate_rate=2e-5, tolerate={"tri.watertight_edge": 0.0})
    assert [r["status"] for r in rows][:2] == ["pass (tolerated)", "fail"]


def test_tolerate_and_exclude_options(tmp_path):
    out = tmp_path / "cli"
    res = CliRunner().invoke(
        main,
        ["verify", "mt32", "--property", "tri.watertight_edge", "--property", "tri.clear_miss"]
        + ["--exclude-property", "tri.clear_miss", "--tolerate", "tri.watertight_edge=1"]
        + ["--cases", "200", "--workers", "2", "--shrink-time", "1", "--out", str(out)],
    )
    assert res.exit_code == OK, res.output
    record = json.loads((out / "verify.json").read_text())
    ids = [v["id"] for v in record["verdicts"]]
    assert "tri.clear_miss" not in ids
    (edge,) = [v for v in record["verdicts"] if v["id"] == "tri.watertight_edge"]
    assert edge["status"] == "pass (tolerated)" and edge["tolerated_rate"] == 1.0
    assert record["thresholds"]["tolerate"] == {"tri.watertight_edge": 1.0}
    for bad, message in (
        ("tri.watertight_edge=lots", "must be PROPERTY=RATE"),
        ("tri.nearest=0.1", "names a property this run does not check"),
        ("tri.watertight_edge=2", "must be a violation rate in [0, 1]"),
    ):
        res = CliRunner().invoke(
            main,
            ["verify", "mt32", "--property", "tri.watertight_edge", "--tolerate", bad]
            + ["--out", str(tmp_path / "bad")],
        )
        assert res.exit_code == 1 and message in res.output, res.output
    res = CliRunner().invoke(
        main, ["verify", "mt32", "--contract", "t_min=ajar", "--out", str(tmp_path / "c")]
    )
    assert res.exit_code == 1 and "t_min='ajar' must be one of 'open', 'closed'" in res.output
