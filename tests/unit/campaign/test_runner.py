"""The campaign runner end to end: CLI, summary schema, determinism, resume, isolation."""

from __future__ import annotations

import json
from pathlib import Path

import jsonschema
import pytest
from click.testing import CliRunner

from harness.campaign import CampaignSpec, ResumeMismatch, run_campaign
from harness.cli import main

SCHEMA = json.loads(
    (Path(__file__).parents[3] / "harness" / "schemas" / "summary.schema.json").read_text()
)


def _rows(summary):
    return {(r["id"], r["target"]): r for r in summary["properties"]}


def _cli(*args):
    return CliRunner().invoke(main, list(args), catch_exceptions=False)


def _cli_campaign(toys, out, *options):
    """``robustray campaign`` of toy:ok with the toy plugin into ``out``, given ``options``."""
    return _cli("campaign", "--target", "toy:ok", *options, "--plugin", toys, "--out", str(out))


def test_cli_campaign_end_to_end(toys, tmp_path):
    out = tmp_path / "run"
    res = _cli_campaign(
        toys,
        out,
        "--property",
        "toy.small",
        "--property",
        "toy.poisoned",
        "--property",
        "toy.needs_occ",
        "--property",
        "toy.ref",
        "--property",
        "toy.rate",
        "--cases",
        "300",
        "--batch-size",
        "100",
        "--workers",
        "2",
    )
    assert res.exit_code == 2, res.output
    summary = json.loads((out / "summary.json").read_text())
    jsonschema.validate(summary, SCHEMA)
    rows = _rows(summary)
    assert rows[("toy.small", "toy:ok")]["status"] == "pass"
    assert rows[("toy.small", "toy:ok")]["cases"] == 300  # split over float32 and float64
    assert rows[("toy.needs_occ", "toy:ok")]["status"] == "pass"
    assert rows[("toy.ref", "toy:ok")]["status"] == "skipped"
    assert "built-in" in rows[("toy.ref", "toy:ok")]["reason"]
    rate = rows[("toy.rate", "toy:ok")]
    assert rate["status"] == "measured" and rate["violations"] > 0  # metric-only: events counted
    poisoned = rows[("toy.poisoned", "toy:ok")]
    assert (poisoned["status"], poisoned["violations"]) == ("fail", 2)
    assert rows[("api.no_crash", "toy:ok")]["cases"] == 4 * 300  # every case run on the target
    assert summary["verdict"] == "fail" and summary["complete"]
    (cx_rel,) = poisoned["counterexamples"]
    cx = json.loads((out / cx_rel).read_text())
    # Planted 1234.567 at batch 1 case 7; the simplest value >= 10 in the shrink order is 16.
    assert cx["original_case"]["x"] == [float.hex(float(__import__("numpy").float32(1234.567)))]
    assert cx["case"]["x"] == [float.hex(16.0)] and cx["case_decimal"]["x"] == [16.0]
    assert (cx["batch"], cx["index"], cx["still_violates"]) == (1, 7, True)
    assert cx["target_answer"] == {"value": [float.hex(16.0)]}
    assert cx["replay"] == f"robustray replay {out / cx_rel} --target toy:ok --plugin {toys}"
    assert "verdict: fail" in res.output and "toy.poisoned" in res.output

    rep = _cli(*cx["replay"].split()[1:])
    assert rep.exit_code == 2, rep.output
    assert "still violates toy.poisoned" in rep.output and "0x1.0000000000000p+4" in rep.output

    # Edit the stored case so it holds: replay now exits 0.
    cx["case"]["x"] = [float.hex(1.0)]
    fixed = tmp_path / "fixed.json"
    fixed.write_text(json.dumps(cx))
    rep = _cli("replay", str(fixed), "--target", "toy:ok", "--plugin", toys)
    assert rep.exit_code == 0 and "now holds" in rep.output


def _spec(toys, **kw):
    base = dict(
        targets=("toy:ok",),
        properties=("toy.small", "toy.poisoned", "toy.rate"),
        cases=400,
        batch_size=50,
        plugins=(toys,),
        workers=1,
    )
    base.update(kw)
    return CampaignSpec(**base)


# measure=False: these tests read verdicts and records, not the throughput (its measurement
# is tested in tests/hostile/test_hostile_processes.py and drawn in tests/unit/reports).
def _quiet(msg):
    pass


def test_same_seed_same_summary_whatever_the_workers(toys, tmp_path):
    one = run_campaign(_spec(toys, workers=1), tmp_path / "w1", log=_quiet, measure=False)
    two = run_campaign(_spec(toys, workers=2), tmp_path / "w2", log=_quiet, measure=False)
    assert one.summary == two.summary
    w1, w2 = (tmp_path / d / "summary.json" for d in ("w1", "w2"))
    assert w1.read_bytes() == w2.read_bytes()

    def cases(d):
        recs = [json.loads(line) for line in (d / "results.jsonl").read_text().splitlines()]
        return {r["key"]: (r["seed"], r["outcome"]) for r in recs}

    assert cases(tmp_path / "w1") == cases(tmp_path / "w2")
    other = run_campaign(_spec(toys, seed=1), tmp_path / "s1", log=_quiet, measure=False)
    small = _rows(other.summary)[("toy.small", "toy:ok")]["metrics"]["value"]
    assert small != _rows(one.summary)[("toy.small", "toy:ok")]["metrics"]["value"]


def test_resume_drops_torn_line_and_counts_once(toys, tmp_path):
    ref = run_campaign(_spec(toys), tmp_path / "ref", log=_quiet, measure=False)
    out = tmp_path / "run"
    run_campaign(_spec(toys), out, log=_quiet, measure=False)
    lines = (out / "results.jsonl").read_text().splitlines(keepends=True)
    # As after a kill -9: the last 5 batches lost, the one before torn in mid-write.
    torn = "".join(lines[:-6]) + lines[-6][: len(lines[-6]) // 2]
    (out / "results.jsonl").write_text(torn)
    for p in (out / "counterexamples").glob("*.json"):
        p.unlink()
    again = run_campaign(_spec(toys, workers=2), out, log=_quiet, measure=False)
    assert again.resumed
    assert again.summary == ref.summary
    keys = [json.loads(line)["key"] for line in (out / "results.jsonl").read_text().splitlines()]
    assert len(keys) == len(set(keys)) == len(lines)
    # A finished campaign resumed runs nothing and gives the same summary.
    before = (out / "results.jsonl").read_bytes()
    assert run_campaign(_spec(toys), out, log=_quiet, measure=False).summary == ref.summary
    assert (out / "results.jsonl").read_bytes() == before


def test_resume_with_another_spec_is_an_error(toys, tmp_path):
    run_campaign(_spec(toys, cases=50), tmp_path, log=_quiet, measure=False)
    with pytest.raises(ResumeMismatch, match="cases: stored 50, now 60"):
        run_campaign(_spec(toys, cases=60), tmp_path, log=_quiet, measure=False)
    res = _cli_campaign(toys, tmp_path, "--property", "toy.small", "--cases", "70")
    assert res.exit_code == 1 and "different spec" in res.output
    # Runtime fields may change on resume.
    run_campaign(
        _spec(toys, cases=50, workers=2, time_budget=100.0), tmp_path, log=_quiet, measure=False
    )


def test_resume_without_campaign_json_refuses_to_reuse_the_batches(toys, tmp_path):
    # Before: a fresh campaign.json was written for whatever spec came next, and the
    # batches of the old one were reused as if they were its own.
    run_campaign(_spec(toys, cases=50), tmp_path, log=_quiet, measure=False)
    (tmp_path / "campaign.json").unlink()
    with pytest.raises(ResumeMismatch, match="holds results.jsonl but no campaign.json"):
        run_campaign(_spec(toys, cases=50, seed=7), tmp_path, log=_quiet, measure=False)
    assert not (tmp_path / "campaign.json").exists()


def test_resume_removes_what_a_killed_atomic_write_left(toys, tmp_path):
    run_campaign(_spec(toys, cases=50), tmp_path, log=_quiet, measure=False)
    left = [
        tmp_path / ".summary.json.tmp-4242",
        tmp_path / "counterexamples" / ".x.json.tmp-1",
        tmp_path / "inflight" / ".0123456789abcdef.json.tmp-7",
    ]
    for p in left:
        p.write_text("{half a fi")
    run_campaign(_spec(toys, cases=50), tmp_path, log=_quiet, measure=False)
    assert not any(p.exists() for p in left)


def test_a_damaged_throughput_file_is_measured_again(tmp_path):
    from harness.campaign import throughput

    (tmp_path / "throughput.json").write_text("{")
    assert throughput.load(tmp_path) is None
    (tmp_path / "throughput.json").write_text("[1, 2]")
    assert throughput.load(tmp_path) is None


def test_time_budget_makes_an_incomplete_summary(toys, tmp_path):
    res = run_campaign(
        _spec(toys, cases=100_000, batch_size=10, time_budget=0.5),
        tmp_path,
        log=_quiet,
        measure=False,
    )
    assert not res.summary["complete"]
    jsonschema.validate(res.summary, SCHEMA)


@pytest.mark.parametrize(
    "target, prop, code, status_of",
    [
        ("toy:unusable", "toy.small", 3, "error"),
        ("toy:loadcrash", "toy.small", 3, "error"),
        ("toy:raise", "toy.small", 1, "error"),
        ("toy:ok", "toy.needs_occ", 0, "pass"),
        ("toy:builtin", "toy.needs_occ", 0, "skipped"),
    ],
)
def test_target_states_and_exit_codes(toys, tmp_path, target, prop, code, status_of):
    res = run_campaign(
        _spec(toys, targets=(target,), properties=(prop,), cases=20, batch_size=10),
        tmp_path,
        log=_quiet,
        measure=False,
    )
    assert res.exit_code == code
    row = _rows(res.summary)[(prop, target)]
    assert row["status"] == status_of
    if status_of in ("error", "skipped"):
        assert row["reason"]
    jsonschema.validate(res.summary, SCHEMA)


def test_unknown_property_is_a_usage_error(toys, tmp_path):
    res = _cli("campaign", "--property", "no.such", "--plugin", toys, "--out", str(tmp_path))
    assert res.exit_code == 1 and "no.such" in res.output
    assert not (tmp_path / "campaign.json").exists()


def test_hunting_finds_the_worst_case(toys, tmp_path):
    res = run_campaign(
        _spec(toys, properties=("toy.small",), cases=20, batch_size=20, hunt=True),
        tmp_path,
        log=_quiet,
        measure=False,
    )
    row = _rows(res.summary)[("toy.small", "toy:ok")]
    hunt = row["metrics"]["hunt.score"]
    assert hunt["max"] >= 10 and hunt["worst"].startswith("hunt/")
    assert row["status"] == "fail" and res.exit_code == 2
    worst = json.loads((tmp_path / hunt["worst"].split(":")[0]).read_text())
    assert worst["violates"] and float.fromhex(worst["case"]["x"][0]) >= 10
    assert any("__hunt__" in c for c in row["counterexamples"])


def test_bad_option_exits_1_not_2(tmp_path):
    res = _cli("campaign", "--cases", "0", "--out", str(tmp_path))
    assert res.exit_code == 1 and "--cases" in res.output


def _batch_records(out: Path) -> dict[str, dict]:
    lines = (out / "results.jsonl").read_text().splitlines()
    return {r["key"]: r for r in map(json.loads, lines) if r["kind"] == "batch"}


def test_a_case_group_runs_as_one_job_and_each_property_keeps_its_own_records(
    toys, tmp_path, monkeypatch
):
    # toy.pair_low and toy.pair_high (case group toy.pair), beside toy.small; batches of 50:
    # batch 1 holds 700 at index 2 (the group's check raises), batch 2 holds 2000 at 5.
    log = tmp_path / "together.log"
    monkeypatch.setenv("ROBUSTRAY_TOY_GROUP_LOG", str(log))
    pair = ("toy.pair_low", "toy.pair_high")
    spec = _spec(toys, properties=(*pair, "toy.small"), cases=200)
    run_campaign(spec, tmp_path / "all", log=_quiet, measure=False)
    recs = _batch_records(tmp_path / "all")
    # Batches 0, 2 and 3 ran as one job each; batch 1 ran again as one job per property.
    assert log.read_text().splitlines() == [" ".join(pair)] * 3
    # Each property alone (in a campaign of its own) checks the same batches and finds the
    # same: the group's seeds come from the group, and its job changes no outcome.
    for pid in pair:
        alone_spec = _spec(toys, properties=(pid,), cases=200)
        run_campaign(alone_spec, tmp_path / pid, log=_quiet, measure=False)
        alone = _batch_records(tmp_path / pid)
        assert len(alone) == 4
        for key, r in alone.items():
            assert (recs[key]["seed"], recs[key]["outcome"]) == (r["seed"], r["outcome"])
    for k in range(4):
        low, high = (recs[f"{p}|toy:ok|toy.unit|float32|{k}"] for p in pair)
        assert low["seed"] == high["seed"]
        assert low["outcome"]["errors"] is None and high["outcome"]["errors"] is None
    assert recs["toy.pair_low|toy:ok|toy.unit|float32|1"]["outcome"]["failures"] == [2]
    assert recs["toy.pair_high|toy:ok|toy.unit|float32|1"]["outcome"]["violations"] == 0
    assert recs["toy.pair_high|toy:ok|toy.unit|float32|2"]["outcome"]["failures"] == [5]
    # toy.small is in no group: its seeds are its own.
    assert recs["toy.small|toy:ok|toy.unit|float32|0"]["seed"] != low["seed"]


def test_a_case_group_job_that_dies_is_narrowed_property_by_property(toys, tmp_path):
    # toy:segv dies on any value >= 1000: batch 2's job (both properties) dies, and each
    # property's batch is run and narrowed on its own down to the case that kills it.
    pair = ("toy.pair_low", "toy.pair_high")
    spec = _spec(toys, targets=("toy:segv",), properties=pair, cases=200)
    run_campaign(spec, tmp_path / "out", log=_quiet, measure=False)
    recs = _batch_records(tmp_path / "out")
    for pid in pair:
        crashes = recs[f"{pid}|toy:segv|toy.unit|float32|2"]["crashes"]
        assert [(c["kind"], c["index"]) for c in crashes] == [("crash", 5)]
        assert recs[f"{pid}|toy:segv|toy.unit|float32|3"]["crashes"] == []
