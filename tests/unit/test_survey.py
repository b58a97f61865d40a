"""``robustray survey``: one campaign over several targets, and a report built from its results.

The end-to-end run surveys three cheap built-in targets (and one that does not load) through
the command line with a few cases; the report's numbers are compared with what the results
directory stores, and a stored number edited by hand shows up in a re-rendered page.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest
from click.testing import CliRunner

from harness.cli import main
from harness.results import read_json, read_summary
from harness.survey import SURVEY_ALL, survey_targets
from harness.targets import BUILTIN_TARGETS
from reports.survey import load_survey, render_survey
from robustray.errors import InvalidArgument

TARGETS = ("mt32", "embree-fast", "mt64")
MISSING = "robustray_no_such_module:factory"


@pytest.fixture(scope="module")
def surveyed(tmp_path_factory):
    root = tmp_path_factory.mktemp("survey")
    out, page = root / "res", root / "pages" / "survey.html"
    args = ["survey", "--targets", ",".join(TARGETS[:2]), "--targets", TARGETS[2]]
    args += ["--targets", MISSING, "--cases", "40", "--workers", "2", "--shrink-time", "1"]
    args += ["--no-sweep"]  # the sweeps have tests of their own (below)
    r = CliRunner().invoke(main, [*args, "--out", str(out), "--html", str(page)])
    return r, out, page


def _rows(page: str, table_id: str) -> dict[str, str]:
    """target id -> the HTML of its row in the table ``table_id``."""
    table = re.search(rf'<table id="{table_id}">(.*?)</table>', page, re.S).group(1)
    return dict(re.findall(r'<tr data-target="([^"]+)">(.*?)</tr>', table, re.S))


def test_the_command_runs_one_campaign_over_every_target(surveyed):
    r, out, page = surveyed
    assert r.exit_code == 0, r.output
    spec = read_json(out / "campaign.json")["spec"]
    assert spec["targets"] == [*TARGETS, MISSING] and spec["cases"] == 40
    # The intersector-level suite: the same properties on every target, the same seed.
    summary = read_summary(out)
    props = {t: {r.id for r in summary.rows if r.target == t} for t in TARGETS}
    assert props["mt32"] == props["embree-fast"] == props["mt64"]
    assert {"tri.watertight_edge", "mesh.no_leak", "ray.nonfinite"} <= props["mt32"]
    assert f"survey report: {page}" in r.output
    for t in TARGETS:
        assert re.search(rf"^{re.escape(t)}\s+\d+", r.output, re.M), r.output


def test_the_leaderboard_is_the_stored_summary_and_throughput(surveyed):
    _, out, page = surveyed
    html = page.read_text()
    summary = read_summary(out)
    speeds = read_json(out / "throughput.json")["targets"]
    rows = _rows(html, "leaderboard-table")
    for t in TARGETS:
        mine = [r for r in summary.rows if r.target == t and r.status != "measured"]
        defects = re.search(r'class="num defects">([\d,]+)<', rows[t]).group(1)
        assert int(defects.replace(",", "")) == sum(r.violations for r in mine)
        speed = re.search(r'class="num speed">([^<]+)<', rows[t]).group(1)
        assert speed == f"{speeds[t]['rays_per_second']:.3g}"
    assert "not run: " in rows[MISSING] and "robustray_no_such_module" in rows[MISSING]


def test_each_violated_row_links_its_worst_counterexample(surveyed):
    _, out, page = surveyed
    html = page.read_text()
    summary = read_summary(out)
    failing = [r for r in summary.rows if r.status == "fail" and r.target in TARGETS]
    assert failing, "mt32 violates watertightness on 40 cases of the edge family"
    for row in failing:
        table = re.search(
            rf'<table class="defects" data-target="{row.target}">(.*?)</table>', html, re.S
        )
        cell = re.search(
            rf'<tr data-property="{re.escape(row.id)}">(.*?)</tr>', table.group(1), re.S
        )
        href = re.search(r'class="worst" href="([^"]+)"', cell.group(1)).group(1)
        # Relative to the page, which is written outside the results directory.
        assert (page.parent / href).resolve() == (out / row.worst.counterexample).resolve()
        assert (page.parent / href).is_file()


def test_the_same_answers_matrix_is_the_stored_comparison(surveyed):
    _, out, page = surveyed
    rows = _rows(page.read_text(), "same-matrix")
    builtins = read_json(out / "same_answers.json")["builtins"]
    summary = read_summary(out)
    for t in TARGETS:
        cells = re.findall(r"<td[^>]*>([^<]*)</td>", rows[t])[1:]
        want = []
        for b in builtins:
            c = summary.same_answers(t).get(b)
            want.append("itself" if b == t else f"{c['same']} / {c['of']}" if c else "-")
        assert cells == want


def test_the_page_is_rebuilt_from_the_results_alone(surveyed, tmp_path):
    _, out, _ = surveyed
    data = json.loads((out / "summary.json").read_text())
    row = next(r for r in data["properties"] if r["target"] == "mt64" and r["id"] == "tri.nearest")
    row["conventions"] = 4321  # a number no run produced
    copy = tmp_path / "res"
    copy.mkdir()
    for name in ("summary.json", "campaign.json", "throughput.json", "same_answers.json"):
        (copy / name).write_text((out / name).read_text())
    (copy / "summary.json").write_text(json.dumps(data))
    page = render_survey(copy).read_text()
    assert "+4,321c" in _rows(page, "leaderboard-table")["mt64"]
    assert load_survey(copy).leaders[TARGETS.index("mt64")].conventions >= 4321


def test_a_second_run_resumes_the_same_directory(surveyed):
    r0, out, page = surveyed
    before = (out / "summary.json").read_text()
    args = ["survey", "--targets", ",".join([*TARGETS, MISSING]), "--cases", "40", "--no-sweep"]
    r = CliRunner().invoke(main, [*args, "--workers", "2", "--out", str(out), "--html", str(page)])
    assert r.exit_code == 0, r.output
    assert "resuming" in r.output
    assert (
        json.loads((out / "summary.json").read_text())["properties"]
        == json.loads(before)["properties"]
    )


def test_all_is_every_built_in_but_exact():
    assert survey_targets(["all"]) == SURVEY_ALL == survey_targets([])
    assert set(SURVEY_ALL) == set(BUILTIN_TARGETS) - {"exact"}
    assert {"open3d", "vtk:cell_locator", "trimesh:embree", "embree"} <= set(SURVEY_ALL)


def test_targets_are_canonical_and_deduplicated():
    got = survey_targets(["vtk:obb_tree?tol=1e-6", "mt32", "vtk:obb_tree?tol=0.000001", "mt32"])
    assert got == ("vtk:obb_tree?tol=1e-06", "mt32")


@pytest.mark.parametrize("bad", ["", 3, None])
def test_a_bad_target_name_is_named(bad):
    with pytest.raises(InvalidArgument, match="each target must be 'all' or a target spec"):
        survey_targets([bad])


def test_a_spec_that_names_no_target_is_a_usage_error_before_anything_runs(tmp_path):
    # Before: the survey ran, showed the row as "not run" and exited 0.
    out = tmp_path / "x"
    r = CliRunner().invoke(main, ["survey", "--targets", "no_such_target", "--out", str(out)])
    assert r.exit_code == 1
    assert "target='no_such_target' is not a built-in target" in r.output
    assert not out.exists()


def test_a_bad_case_count_is_a_usage_error(tmp_path):
    r = CliRunner().invoke(main, ["survey", "--cases", "0", "--out", str(tmp_path / "x")])
    assert r.exit_code == 1
    assert "--cases" in r.output


def test_survey_needs_a_results_directory_to_report():
    with pytest.raises(InvalidArgument, match="holds neither summary.json"):
        load_survey(Path(__file__).parent)


# About 30 s of sweeps; the survey command itself runs end to end by default.
@pytest.mark.slow
def test_sweeps_chart_every_target_and_resume(tmp_path):
    out, page = tmp_path / "res", tmp_path / "survey.html"
    args = ["survey", "--targets", "mt32,mt64", "--cases", "10", "--workers", "2"]
    args += ["--sweep", "size", "--sweep-cases", "20", "--out", str(out), "--html", str(page)]
    r = CliRunner().invoke(main, args)
    assert r.exit_code == 0, r.output
    entry = read_json(out / "sweep.json")["sweeps"]["size"]
    assert {c["target"] for c in entry["curves"]} == {"mt32", "mt64"}
    html = page.read_text()
    table = re.search(r'<table class="onsets" data-param="size">(.*?)</table>', html, re.S)
    assert len(re.findall(r"<tr data-target=", table.group(1))) == len(entry["curves"])
    assert html.count('class="chart sweep-chart"') == 1
    # Run again: the stored sweep is kept, not redone.
    r = CliRunner().invoke(main, args)
    assert r.exit_code == 0, r.output
    assert read_json(out / "sweep.json")["sweeps"]["size"]["started_at"] == entry["started_at"]


@pytest.mark.parametrize(
    ("flags", "sweeps"),
    [
        ([], ("all",)),
        (["--no-sweep"], ()),
        (["--sweep", "size", "--sweep", "distance"], ("size", "distance")),
    ],
)
def test_the_survey_runs_every_stability_sweep_unless_told_otherwise(
    tmp_path, monkeypatch, flags, sweeps
):
    import harness.commands.survey as cmd

    seen = {}

    def stop(out, **kw):  # the survey itself is tested above: stop once its options are read
        seen.update(kw)
        raise InvalidArgument("stopped by the test")

    monkeypatch.setattr(cmd, "survey", stop)
    r = CliRunner().invoke(main, ["survey", *flags, "--out", str(tmp_path / "x")])
    assert r.exit_code == 1 and "stopped by the test" in r.output, r.output
    assert tuple(seen["sweeps"]) == sweeps and seen["sweep_cases"] == 200


def test_no_sweep_and_sweep_together_are_a_usage_error(tmp_path):
    r = CliRunner().invoke(
        main, ["survey", "--no-sweep", "--sweep", "size", "--out", str(tmp_path)]
    )
    assert r.exit_code == 1 and "--no-sweep and --sweep" in r.output


def test_an_unknown_sweep_is_a_usage_error(tmp_path):
    r = CliRunner().invoke(main, ["survey", "--sweep", "tilt", "--out", str(tmp_path / "x")])
    assert r.exit_code == 1 and "--sweep" in r.output


def test_sweep_params_all_and_a_bad_name():
    from harness.campaign.sweep import SWEEP_PARAMS
    from harness.survey import sweep_params

    assert sweep_params(["all", "size"]) == tuple(SWEEP_PARAMS)
    with pytest.raises(InvalidArgument, match=r"sweeps='tilt' must be 'all' or one of"):
        sweep_params(["tilt"])
