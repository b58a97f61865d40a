"""A results directory may come from elsewhere: ``report``, ``compare`` and resume read it as
data and never import a plugin or load a target named inside it (docs/design.md section 9)."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from harness.campaign import CampaignSpec, run_campaign

HERE = Path(__file__).resolve().parent
SPEC = dict(targets=("robustray",), properties=("tri.tmax",), cases=20, workers=1)


@pytest.fixture(scope="module")
def clean_run(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("sec") / "run"
    # No throughput.json: the report's --measure-throughput below has every target to decide on.
    run_campaign(CampaignSpec(**SPEC), out, log=lambda m: None, measure=False)
    return out


@pytest.fixture
def planted(clean_run, tmp_path, monkeypatch):
    """A copy of the run whose campaign.json (and summary) names a marker target and plugin;
    returns (directory, path the markers write when imported)."""
    mark = tmp_path / "imported"
    monkeypatch.setenv("ROBUSTRAY_SEC_MARK", str(mark))
    target = shutil.copy(HERE / "sec_marker_target.py", tmp_path / "sec_marker_target.py")
    plugin = shutil.copy(HERE / "sec_marker_plugin.py", tmp_path / "sec_marker_plugin.py")
    run = shutil.copytree(clean_run, tmp_path / "run")
    meta = json.loads((run / "campaign.json").read_text())
    meta["spec"]["targets"].append(f"{target}:factory")
    meta["spec"]["plugins"] = [str(plugin)]
    (run / "campaign.json").write_text(json.dumps(meta))
    summary = json.loads((run / "summary.json").read_text())
    summary["targets"].append(f"{target}:factory")
    (run / "summary.json").write_text(json.dumps(summary))
    return run, mark, f"{target}:factory", str(plugin)


def _cli(*args: object) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "harness.cli", *map(str, args)],
        capture_output=True,
        text=True,
        timeout=300,
    )


def test_report_measures_only_the_built_in_targets_a_directory_names(planted, tmp_path):
    # Before: --measure-throughput imported campaign.json's plugins and loaded its targets.
    run, mark, target, _ = planted
    res = _cli("report", run, "--measure-throughput", "-o", tmp_path / "r.html")
    assert res.returncode == 0, res.stderr
    assert not mark.exists()
    assert f"not measuring {target!r}: campaign.json names it" in res.stderr
    assert "--target" in res.stderr
    measured = json.loads((run / "throughput.json").read_text())["targets"]
    assert set(measured) == {"robustray"}


def test_report_and_compare_import_nothing(planted, clean_run, tmp_path):
    run, mark, _, _ = planted
    assert _cli("report", run, "-o", tmp_path / "r.html").returncode == 0
    res = _cli("compare", clean_run, run)
    assert res.returncode in (0, 2), res.stderr
    assert not mark.exists()


def test_resume_imports_only_what_the_command_line_names(planted):
    run, mark, target, plugin = planted
    res = _cli(
        "campaign", "--out", run, "--target", "robustray", "--property", "tri.tmax",
        "--cases", "20", "--workers", "1",
    )  # fmt: skip
    assert res.returncode == 1, res.stderr
    assert "holds a campaign with a different spec" in res.stderr
    assert not mark.exists()
