"""Worker isolation: a target that segfaults, aborts, exits or hangs on one ray.

The runs leave out the throughput measurement (``measure=False``): the tests read the
verdicts, and the measurement's own isolation is tested in tests/hostile.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from harness.campaign import CampaignSpec, run_campaign


@pytest.mark.parametrize(
    "target, prop, exitcode",
    [
        ("toy:segv", "api.no_crash", -11),
        ("toy:abort", "api.no_crash", -6),
        ("toy:exit", "api.no_crash", 7),
        ("toy:hang", "api.no_hang", None),
    ],
)
def test_fault_becomes_a_narrowed_counterexample(toys, tmp_path, target, prop, exitcode):
    # Poison sits at batch 1 case 7 and batch 2 case 3 of toy.poisoned (see toys.py).
    spec = CampaignSpec(
        targets=("toy:ok", target),
        properties=("toy.poisoned",),
        cases=24,
        batch_size=8,
        workers=2,
        plugins=(toys,),
        batch_timeout=1.0,
    )
    res = run_campaign(spec, tmp_path, log=lambda m: None, measure=False)
    assert res.exit_code == 2
    rows = {(r["id"], r["target"]): r for r in res.summary["properties"]}
    fault = rows[(prop, target)]
    assert (fault["status"], fault["violations"], fault["cases"]) == ("fail", 2, 24)
    other = "api.no_hang" if prop == "api.no_crash" else "api.no_crash"
    assert rows[(other, target)]["violations"] == 0
    # The other 22 cases still count for the property, and the healthy target is unaffected.
    assert rows[("toy.poisoned", target)]["cases"] == 22
    assert rows[("toy.poisoned", target)]["status"] == "pass"
    assert rows[("toy.poisoned", "toy:ok")]["violations"] == 2
    found = sorted(fault["counterexamples"])
    assert [p.rsplit("__", 2)[1:] for p in found] == [["b1", "i7.json"], ["b2", "i3.json"]]
    cx = json.loads((tmp_path / found[0]).read_text())
    assert cx["property"] == prop and cx["via_property"] == "toy.poisoned"
    assert cx["target_answer"]["exitcode"] == exitcode
    assert float.fromhex(cx["case"]["x"][0]) >= 1000
    if target != "toy:exit":  # faulthandler's dump of the Python stack, kept in the record
        assert "evaluate" in cx["worker_log"]
    assert not list((tmp_path / "inflight").iterdir())  # every sent batch finished


def test_deaths_in_two_properties_keep_two_files(toys, tmp_path):
    # toy.poisoned and toy.flat plant the same poison in the same family, precision and
    # batches: the worker dies on batch 1 case 7 and batch 2 case 3 of each property.
    spec = CampaignSpec(
        targets=("toy:segv",),
        properties=("toy.poisoned", "toy.flat"),
        cases=24,
        batch_size=8,
        workers=2,
        plugins=(toys,),
    )
    res = run_campaign(spec, tmp_path, log=lambda m: None)
    rows = {(r["id"], r["target"]): r for r in res.summary["properties"]}
    row = rows[("api.no_crash", "toy:segv")]
    assert row["violations"] == 4
    found = sorted(row["counterexamples"])
    assert len(set(found)) == 4 and len(list((tmp_path / "counterexamples").iterdir())) == 4
    via = [json.loads((tmp_path / f).read_text())["via_property"] for f in found]
    assert via == ["toy.flat", "toy.flat", "toy.poisoned", "toy.poisoned"]
    for f, v in zip(found, via, strict=True):
        assert Path(f).name.startswith(f"api.no_crash__{v}__toy_segv-")


@pytest.mark.parametrize("workers", [1, 2])
def test_crash_in_every_case_is_capped(toys, tmp_path, workers):
    # All 8 cases kill the target; with max_crash_rays=1 the depth-first bisection isolates
    # case 0, then records [1], [2, 3] and [4..7] as unresolved, whatever the worker count.
    spec = CampaignSpec(
        targets=("toy:segv",),
        properties=("toy.allpoison",),
        cases=8,
        batch_size=8,
        workers=workers,
        plugins=(toys,),
        max_crash_rays=1,
    )
    res = run_campaign(spec, tmp_path, log=lambda m: None, measure=False)
    rows = {(r["id"], r["target"]): r for r in res.summary["properties"]}
    row = rows[("api.no_crash", "toy:segv")]
    assert (row["cases"], row["violations"], row["undecided"]) == (8, 4, 4)
    assert [c.rsplit("__", 1)[1] for c in row["counterexamples"]] == ["i0.json"]
    rec = json.loads((tmp_path / "results.jsonl").read_text())
    assert [u["cases"] for u in rec["unresolved"]] == [1, 2, 4]
    checked = rows[("toy.allpoison", "toy:segv")]
    # Nothing was checked: the row must not read "pass" (it did).
    assert checked["cases"] == 0 and checked["status"] == "skipped"
    assert "none of its cases was checked" in checked["reason"]
