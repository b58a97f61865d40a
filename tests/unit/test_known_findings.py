"""The known-findings table points at sections that exist, and only annotates."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from harness.known_findings import KNOWN, known_for
from harness.properties import load_catalogue

ROOT = Path(__file__).resolve().parents[2]
DOC = (ROOT / "docs" / "findings.md").read_text(encoding="utf-8")


def _sections() -> dict[str, str]:
    """Heading text -> body, for every markdown heading of findings.md."""
    parts = re.split(r"^(#{2,4}) (.+)$", DOC, flags=re.M)
    return {parts[i + 1].strip(): parts[i + 2] for i in range(1, len(parts) - 2, 3)}


@pytest.mark.parametrize("k", KNOWN, ids=lambda k: k.summary[:40])
def test_every_finding_names_a_real_section(k):
    sections = _sections()
    assert k.section in sections, k.section
    if k.item:
        assert k.item in sections[k.section], k.item


@pytest.mark.parametrize("k", KNOWN, ids=lambda k: k.summary[:40])
def test_every_finding_names_registered_properties_and_builtin_targets(k):
    from harness.targets import BUILTIN_TARGETS

    catalogue = load_catalogue()
    assert set(k.properties) <= set(catalogue), set(k.properties) - set(catalogue)
    assert set(k.targets) <= set(BUILTIN_TARGETS), k.targets


def test_lookup():
    got = known_for("interval.enclosure", "robustray")
    assert len(got) >= 2 and all("interval.enclosure" in k.properties for k in got)
    assert known_for("interval.enclosure", "embree") == []
    assert known_for("interval.enclosure.corrected", "robustray") == []
    # Listed by name: its point box takes pbrt's deltaT, which long directions exceed.
    (delta_t,) = known_for("tri.p_error.corrected", "robustray")
    assert delta_t.section == "Triangle: deltaT is not an upper bound for long directions"
    assert "docs/findings.md" in got[0].where()


def test_closing_lines_name_only_violated_known_rows():
    from harness.known_findings import known_lines
    from harness.results import PropertyRow

    rows = [
        PropertyRow("tri.p_error", "robustray", "fail"),
        PropertyRow("tri.p_error", "mt32", "fail"),
        PropertyRow("sphere.t_bound", "robustray", "pass"),
    ]
    lines = known_lines(rows)
    assert len(lines) == 2 and "tri.p_error on robustray" in lines[1]
    assert known_lines(rows[1:]) == []


def test_report_labels_known_rows_without_changing_them(tmp_path):
    """A summary with one known and one unknown violated row: the report labels the known
    one, leaves the other unlabelled, and both stay 'violated' with their counts."""
    import json

    from reports.data import load_report_data

    rows = [
        {
            "id": "tri.p_error",
            "target": "robustray",
            "status": "fail",
            "reason": None,
            "families": ["random"],
            "cases": 10,
            "violations": 3,
            "undecided": 0,
            "counterexamples": [],
            "metrics": {},
        },
        {
            "id": "tri.edge_sign",
            "target": "robustray",
            "status": "fail",
            "reason": None,
            "families": ["random"],
            "cases": 10,
            "violations": 1,
            "undecided": 0,
            "counterexamples": [],
            "metrics": {},
        },
    ]
    summary = {
        "format_version": 1,
        "tool": {},
        "targets": ["robustray"],
        "seed": 0,
        "cases_per_property": 10,
        "preset": "quick",
        "complete": True,
        "properties": rows,
        "verdict": "fail",
    }
    (tmp_path / "summary.json").write_text(json.dumps(summary))
    data = load_report_data(tmp_path)
    known = {r.prop: r for r in data.rows}
    assert known["tri.p_error"].known and known["tri.p_error"].display == "violated"
    assert not known["tri.edge_sign"].known and known["tri.edge_sign"].violations == 1
