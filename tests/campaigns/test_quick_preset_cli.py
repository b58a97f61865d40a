"""The README's main job, end to end through the CLI: `robustray campaign --preset quick`.

Runs the real catalogue on the built-in robustray target (not toys), then checks what a user
gets: the exit code, a summary.json in the documented format, a counterexample file for every
violated property that replays, and the self-contained report. The statuses pinned here are
findings (docs/findings.md): pbrt's faithful routines that the exact oracle shows are not
conservative fail; the bounds that hold pass.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import jsonschema
import pytest

ROOT = Path(__file__).resolve().parents[2]

# Faithful pbrt routines the oracle refutes on the quick budget (docs/findings.md).
MUST_FAIL = {"box.conservative", "interval.enclosure", "tri.p_error", "sphere.t_bound"}
# Bounds and invariants that hold on every case of the quick budget.
MUST_HOLD = {
    "float.next_up_down",
    "gamma.bound",
    "efloat.enclosure",
    "tri.t_bound",
    "tri.edge_sign",
    "transform.point_error",
    "offset.correct_side",
    "spawn.no_self_hit",
    "sphere.p_error",
    "arena.no_overlap",
    "arena.aligned",
    "blocked.indexing",
    "tri.clear_miss",
    "tri.behind_origin",
    "tri.degenerate",
    "tri.watertight_vertex",
    "mesh.no_leak",
    "api.no_crash",
    "api.no_hang",
    "api.no_raise",
    "api.builds",
    "api.deterministic",
    "api.occluded_consistent",
    # robustray's corrected routines, registered beside the faithful ones that fail
    "box.conservative.corrected",
    "tri.p_error.corrected",
    "interval.enclosure.corrected",
}


# The quick preset's own 50 s time budget and 120 s batch timeout are sized for a machine of
# its own; on a loaded one they would stop the campaign early (fewer cases, properties never
# scheduled) or turn a slow batch into an api.no_hang failure. Both are runtime settings that
# leave the cases, seeds and verdicts of the preset unchanged, so they are widened here: the
# statuses pinned below are those of the full quick campaign, however long it takes.
SLOW_MACHINE = ["--time-budget", "3000", "--batch-timeout", "1200"]
CLI = [sys.executable, "-m", "harness.cli"]


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    out = tmp_path_factory.mktemp("quick") / "results"
    proc = subprocess.run(
        [*CLI, "campaign", "--preset", "quick", *SLOW_MACHINE, "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=3600,
        cwd=ROOT,
    )
    return out, proc


def test_exit_code_and_table(quick):
    out, proc = quick
    assert proc.returncode == 2, proc.stderr[-2000:]  # violations found: pbrt's findings
    assert "verdict: fail" in proc.stdout


def test_summary_format_and_statuses(quick):
    out, _ = quick
    summary = json.loads((out / "summary.json").read_text())
    schema = json.loads((ROOT / "harness/schemas/summary.schema.json").read_text())
    jsonschema.validate(summary, schema)
    status = {p["id"]: p for p in summary["properties"] if p["target"] == "robustray"}
    for pid in MUST_FAIL:
        assert status[pid]["status"] == "fail" and status[pid]["violations"] > 0, pid
        assert status[pid]["counterexamples"], pid
    for pid in MUST_HOLD:
        assert status[pid]["status"] == "pass" and status[pid]["violations"] == 0, pid
        assert status[pid]["cases"] > 0, pid
    assert summary["verdict"] == "fail"
    assert summary["complete"], "the widened time budget ran out: the statuses are partial"


def test_a_counterexample_replays(quick):
    out, _ = quick
    files = sorted((out / "counterexamples").glob("tri.p_error__*.json"))
    assert files
    proc = subprocess.run(
        # --timeout: the replayed run's hang limit, widened as the campaign's (SLOW_MACHINE).
        [*CLI, "replay", str(files[0]), "--timeout", "1200"],
        capture_output=True,
        text=True,
        timeout=1200,
        cwd=ROOT,
    )
    assert proc.returncode == 2 and "still violates tri.p_error" in proc.stdout


def test_report_is_written_and_self_contained(quick):
    out, _ = quick
    html = (out / "report.html").read_text(encoding="utf-8")
    assert (out / "report.json").exists()
    assert "<svg" in html and "box.conservative" in html
    assert "http://" not in html.replace("http://www.w3.org", "")
    assert "https://" not in html
    # The page carries its data (the island equals report.json) and shows each stored
    # counterexample as generated and shrunk: its size grows with the counterexamples only,
    # never with the cases run.
    n_cx = len(list((out / "counterexamples").glob("*.json")))
    assert (out / "report.html").stat().st_size < 1_000_000 + 80_000 * n_cx


def test_every_violation_of_the_quick_preset_is_a_documented_finding(quick):
    """A tripwire: the quick preset on robustray violates only claims that docs/findings.md
    explains (harness.known_findings). A new failing row fails here until it is analysed and
    written up; the closing table names the documented ones."""
    from harness.known_findings import known_for

    out, proc = quick
    summary = json.loads((out / "summary.json").read_text())
    failing = [(p["id"], p["target"]) for p in summary["properties"] if p["status"] == "fail"]
    assert failing
    assert [f for f in failing if not known_for(*f)] == []
    assert "documented findings (docs/findings.md)" in proc.stdout
    html = (out / "report.html").read_text(encoding="utf-8")
    assert 'id="known-count"' in html
