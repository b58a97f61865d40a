"""Two counterexamples per failing row: the first violation and the worst one by score.

The runner stores the first violation of each task shrunk freely, and the row's worst
violation over every batch shrunk without letting its score drop (docs/design.md section
7.2). Both replay from the shrunk and from the original form, and the report shows the two
forms side by side with the rays the target received.
"""

from __future__ import annotations

import copy
import json
from html.parser import HTMLParser
from pathlib import Path

import jsonschema
import numpy as np
import pytest
from click.testing import CliRunner

from harness.campaign import CampaignSpec, run_campaign
from harness.campaign.summary import closing_text
from harness.cli import main
from harness.exitcodes import VIOLATIONS
from harness.replay import load_counterexample, replay
from harness.results import Summary, read_records
from reports.render import render

ROOT = Path(__file__).parents[3]
SCHEMA = json.loads((ROOT / "harness" / "schemas" / "summary.schema.json").read_text())
PLUGIN = str(Path(__file__).with_name("worst_plugin.py"))


# measure=False: these tests read verdicts and records, not the throughput (its measurement
# is tested in tests/hostile/test_hostile_processes.py and drawn in tests/unit/reports).
def _quiet(msg):
    pass


def _rows(summary):
    return {(r["id"], r["target"]): r for r in summary["properties"]}


def _cx(root: Path, rel: str) -> dict:
    return json.loads((root / rel).read_text())


def _score(text: str | None) -> float | None:
    return None if text is None else float.fromhex(text)


def _toy_spec(toys: str) -> CampaignSpec:
    """Three toy properties with planted scores, three batches each (the resumed run reuses it)."""
    return CampaignSpec(
        targets=("toy:ok",),
        properties=("toy.poisoned", "toy.flat", "toy.allpoison"),
        cases=300,
        batch_size=100,
        plugins=(toys,),
        workers=2,
    )


@pytest.fixture(scope="module")
def toy_run(toys, tmp_path_factory):
    root = tmp_path_factory.mktemp("worst") / "toys"
    return run_campaign(_toy_spec(toys), root, log=_quiet, measure=False)


def test_worst_is_chosen_over_every_batch_and_keeps_its_score(toy_run):
    root, summary = toy_run.root, toy_run.summary
    jsonschema.validate(summary, SCHEMA)
    row = _rows(summary)[("toy.poisoned", "toy:ok")]
    # Planted: 1234.567 at batch 1 case 7 (the first violation), 4321 at batch 2 case 3.
    (first_rel,) = row["counterexamples"]
    first = _cx(root, first_rel)
    assert (first["role"], first["batch"], first["index"]) == ("first", 1, 7)
    assert _score(first["original_score"]) == float(np.float32(1234.567))
    assert _score(first["score"]) == 16.0  # shrunk freely: the simplest value >= 10
    worst = row["worst"]
    assert (worst["batch"], worst["index"], _score(worst["score"])) == (2, 3, 4321.0)
    assert worst["score_decimal"] == 4321.0
    w = _cx(root, worst["counterexample"])
    assert w["role"] == "worst" and w["still_violates"]
    assert (w["batch"], w["index"]) == (2, 3)
    # Shrinking keeps the score: every simpler value below 4321 is refused; 4352 = 17 * 2^8
    # (5 significant bits) is the simplest value above it in the shrink order.
    assert _score(w["original_score"]) == 4321.0 and _score(w["score"]) == 4352.0
    assert w["case"]["x"] == [float.hex(4352.0)] and w["original_case"]["x"] == [float.hex(4321.0)]
    assert w["score_description"] == "the target's value"
    # The worst is not a first counterexample of the row.
    assert worst["counterexample"] not in row["counterexamples"]


def test_a_first_that_kept_its_score_is_also_the_worst(toy_run):
    root = toy_run.root
    flat = _rows(toy_run.summary)[("toy.flat", "toy:ok")]
    (first_rel,) = flat["counterexamples"]
    # Every violation scores 1: the worst is the first, whose shrinking kept the score; no
    # second file.
    assert flat["worst"]["counterexample"] == first_rel
    assert _score(_cx(root, first_rel)["score"]) == 1.0
    assert not list((root / "counterexamples").glob("toy.flat__*__worst.json"))

    allp = _rows(toy_run.summary)[("toy.allpoison", "toy:ok")]
    (first_rel,) = allp["counterexamples"]
    first = _cx(root, first_rel)
    w = _cx(root, allp["worst"]["counterexample"])
    # Eight equal planted values: the worst is the first case, but the free shrink lost its
    # score (2000 -> 16), so the worst is shrunk again keeping it.
    assert (w["batch"], w["index"]) == (first["batch"], first["index"]) == (0, 0)
    assert _score(first["score"]) < 2000.0 <= _score(w["score"])
    assert w["role"] == "worst" and w["original_case"] == first["original_case"]


def test_closing_table_lists_first_and_worst(toy_run):
    text = closing_text(Summary.from_json(toy_run.summary), toy_run.root)
    row = _rows(toy_run.summary)[("toy.poisoned", "toy:ok")]
    assert f"first: {row['counterexamples'][0]}" in text
    assert f"worst (score 4330): {row['worst']['counterexample']}" in text
    flat = _rows(toy_run.summary)[("toy.flat", "toy:ok")]
    assert f"worst (score 1): the first, {flat['counterexamples'][0]}" in text
    assert "worst score" in text.splitlines()[0]


def test_closing_text_says_why_a_row_errored(toy_run):
    data = copy.deepcopy(toy_run.summary)
    row = next(r for r in data["properties"] if r["id"] == "toy.flat")
    row.update(status="error", reason="ValueError: planted: the check raised")
    text = closing_text(Summary.from_json(data), toy_run.root)
    assert "errors (the property did not run to completion):" in text
    section = text.split("errors (the property did not run to completion):\n", 1)[1]
    line = section.split("\n\n", 1)[0]
    assert line.startswith("  toy.flat on ")
    assert line.endswith(": ValueError: planted: the check raised")
    assert "errors (" not in closing_text(Summary.from_json(toy_run.summary), toy_run.root)


def test_both_forms_replay_and_a_resume_shrinks_nothing_again(toy_run, toys):
    root = toy_run.root
    rel = _rows(toy_run.summary)[("toy.poisoned", "toy:ok")]["worst"]["counterexample"]
    runner = CliRunner()
    # A plugin's target and the plugin itself come from the command line, never the file.
    trusted = ["--target", "toy:ok", "--plugin", toys]
    for extra in ([], ["--original"]):
        res = runner.invoke(
            main, ["replay", str(root / rel), *trusted, *extra], catch_exceptions=False
        )
        assert res.exit_code == VIOLATIONS, res.output
        assert "still violates toy.poisoned" in res.output
        assert "worst counterexample" in res.output
    res = runner.invoke(
        main, ["replay", str(root / rel), *trusted, "--original"], catch_exceptions=False
    )
    assert "replaying the original case" in res.output
    stamps = {p.name: p.stat().st_mtime_ns for p in (root / "counterexamples").iterdir()}
    logs = []
    again = run_campaign(
        _toy_spec(toys),
        root,
        log=logs.append,
        measure=False,
    )
    assert again.resumed and not any("shrinking" in m for m in logs)
    assert {p.name: p.stat().st_mtime_ns for p in (root / "counterexamples").iterdir()} == stamps
    assert again.summary == toy_run.summary


# ---- an intersector whose worst violation is far worse than its first ------------------------


@pytest.fixture(scope="module")
def behind(tmp_path_factory):
    root = tmp_path_factory.mktemp("worst") / "behind"
    spec = CampaignSpec(
        targets=("worst:two_sided",),
        properties=("tri.behind_origin",),
        families=("worst.receding",),
        cases=30,
        batch_size=10,
        plugins=(PLUGIN,),
        workers=2,
        shrink_time=30.0,
    )
    run = run_campaign(spec, root, log=_quiet, measure=False)
    render(root)
    return run


def test_behind_origin_worst_is_the_deepest_and_replays_both_ways(behind):
    root = behind.root
    jsonschema.validate(behind.summary, SCHEMA)
    row = _rows(behind.summary)[("tri.behind_origin", "worst:two_sided")]
    assert row["status"] == "fail"
    recorded = [
        float.fromhex(r.outcome["worst"]["score"])
        for r in read_records(root)
        if r.kind == "batch" and r.outcome.get("worst") and r.outcome["worst"]["score"]
    ]
    worst = row["worst"]
    assert _score(worst["score"]) == max(recorded)
    (first_rel,) = row["counterexamples"]
    first = _cx(root, first_rel)
    # The first violation starts on the face (t = 0); the worst lies far behind the origin.
    assert _score(first["original_score"]) < 1.0
    assert _score(worst["score"]) > 1e4
    w = _cx(root, worst["counterexample"])
    assert w["role"] == "worst" and w["still_violates"]
    assert _score(w["original_score"]) == _score(worst["score"])
    assert _score(w["score"]) >= _score(w["original_score"])
    # The rays the target received are the property's derived ones: reversed, heading +z.
    for rays in (w["target_rays"], w.get("original", w)["target_rays"]):
        assert rays and rays[0]["method"] == "intersect"
        assert [float.fromhex(h) for h in rays[0]["directions"]["hex"]] == [0.0, 0.0, 1.0]
    assert [float.fromhex(h) for h in w["original_case"]["arrays"]["directions"]["hex"]] == [
        0.0,
        0.0,
        -1.0,
    ]
    for original in (False, True):
        # A plugin's target is not built-in: replay loads it when the command line names it.
        cx = load_counterexample(
            root / worst["counterexample"],
            original=original,
            target="worst:two_sided",
            plugins=(PLUGIN,),
        )
        outcome = replay(cx, 60)
        assert outcome.exit_code == VIOLATIONS, outcome.out + outcome.err
        text = "\n".join(outcome.out)
        assert "rays the target received:" in text and "score: " in text


class _Forms(HTMLParser):
    """Per counterexample block (div.cx): its role, and per form (div.form) the headers of
    its tables."""

    def __init__(self) -> None:
        super().__init__(convert_charrefs=True)
        self.blocks: list[dict] = []
        self.links: list[str] = []
        self._divs: list[str | None] = []

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if tag == "a" and (a.get("href") or "").startswith("#cx-"):
            self.links.append(a["href"][1:])
        if tag != "div":
            if tag == "table" and self.blocks and self.blocks[-1]["forms"]:
                form = self.blocks[-1]["forms"][-1]
                form["tables"].append(a.get("class") or "")
            return
        cls = (a.get("class") or "").split()
        kind = None
        if "cx" in cls:
            kind = "cx"
            self.blocks.append({"id": a.get("id"), "role": a.get("data-role"), "forms": []})
        elif "form" in cls and self.blocks:
            kind = "form"
            self.blocks[-1]["forms"].append({"form": a.get("data-form"), "tables": []})
        self._divs.append(kind)

    def handle_endtag(self, tag):
        if tag == "div" and self._divs:
            self._divs.pop()


def test_report_shows_original_and_shrunk_side_by_side_with_the_rays(behind):
    page = _Forms()
    page.feed((behind.root / "report.html").read_text(encoding="ascii"))
    row = _rows(behind.summary)[("tri.behind_origin", "worst:two_sided")]

    def anchor(rel):
        return "cx-" + rel.replace("/", "-").replace(".", "-")

    by_id = {b["id"]: b for b in page.blocks}
    first = by_id[anchor(row["counterexamples"][0])]
    worst = by_id[anchor(row["worst"]["counterexample"])]
    assert (first["role"], worst["role"]) == ("first", "worst")
    for block in (first, worst):
        assert [f["form"] for f in block["forms"]] == ["original", "shrunk"]
        for form in block["forms"]:
            assert "mono rays" in form["tables"], form
    # The verdict cell links to both.
    assert anchor(row["counterexamples"][0]) in page.links
    assert anchor(row["worst"]["counterexample"]) in page.links
