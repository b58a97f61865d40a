"""summary.json: built from the stored records only, so it never depends on timing or workers.

Format (validated by ``harness/schemas/summary.schema.json``; docs/design.md section 7 plus the
documented extensions ``preset``, ``complete``, and per property ``families`` and ``reason``)::

    {"format_version": 1, "tool": {"name": "robustray", "version": "0.1.0"},
     "targets": [...], "seed": 0, "cases_per_property": 2000, "preset": "quick",
     "complete": true,
     "properties": [{"id": "tri.watertight_edge", "target": "robustray",
                     "status": "pass|fail|error|skipped", "reason": null,
                     "families": ["edge"], "cases": 2000, "violations": 0, "undecided": 0,
                     "counterexamples": ["counterexamples/....json"],
                     "metrics": {"name": <Metric.to_json()>}}],
     "verdict": "pass|fail"}

Status rules: "skipped" when the property does not apply, the target lacks a capability or no
batch ran within the time budget (``reason`` says which); "error" when the target is unusable
or a check raised (``reason`` holds the first line); else "fail" when a violation was counted
(never for metric-only properties); else "pass". ``verdict`` is "fail" when any entry is
"fail" or "error". ``api.no_crash`` / ``api.no_hang`` are reported per usable target: their
cases are every case run on it, a violation is an isolated ray (or a crashing part of a batch
left unresolved after ``max_crash_rays``; its other cases count as undecided).
``api.no_raise`` / ``api.builds`` likewise: a violation is a case some property's check found
unanswered because the target raised on it (narrowed to the ray) or refused its scene; that
property does not count the case, and a row whose every case was unanswered is "skipped".
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import robustray
from harness.known_findings import known_lines
from harness.properties import UNANSWERED_KINDS, BatchOutcome, get_property
from harness.results import Summary
from harness.tables import text_table

from .spec import CampaignSpec

__all__ = ["Entry", "build_summary", "closing_text"]

_RUNNER_KINDS = {"api.no_crash": "crash", "api.no_hang": "hang"}
#: api.no_raise / api.builds -> the unanswered kind it counts ("raise", "build").
_UNANSWERED_ROWS = {prop: kind for kind, prop in UNANSWERED_KINDS.items()}


@dataclass
class Entry:
    """One (property, target) row of the summary, as planned."""

    prop: str
    target: str
    families: list[str] = field(default_factory=list)
    status: str | None = None  # preset for skipped / unusable entries
    reason: str | None = None
    tasks: list[tuple[str, str, int, int]] = field(default_factory=list)  # fam, prec, n, bs


def _merge(outcomes: Iterable[BatchOutcome]) -> BatchOutcome:
    total = BatchOutcome()
    for o in outcomes:
        # Failure indices are per batch; the summary lists counterexample files instead.
        total = total.merge(
            BatchOutcome(o.cases, o.violations, o.undecided, o.metrics, [], o.errors, o.unanswered)
        )
    return total


def build_summary(
    spec: CampaignSpec,
    entries: list[Entry],
    records: dict[str, dict[str, Any]],
    counterexamples: list[tuple[str, dict[str, Any]]],
    complete: bool,
) -> dict[str, Any]:
    """summary.json's content, from the planned ``entries``, the stored ``records`` and the
    stored ``counterexamples`` ((relative path, content) pairs); ``complete`` is False when
    the time budget stopped the run (status rules in the module docs)."""
    by_pt: dict[tuple[str, str], list[dict[str, Any]]] = {}
    by_target: dict[str, list[dict[str, Any]]] = {}
    for rec in records.values():
        by_pt.setdefault((rec["property"], rec["target"]), []).append(rec)
        if rec["kind"] == "batch":
            by_target.setdefault(rec["target"], []).append(rec)
    files: dict[tuple[str, str], list[str]] = {}
    for rel, data in counterexamples:
        files.setdefault((data["property"], data["target"]), []).append(rel)

    rows = []
    for e in sorted(entries, key=lambda e: (spec.targets.index(e.target), e.prop)):
        row: dict[str, Any] = {
            "id": e.prop,
            "target": e.target,
            "status": e.status,
            "reason": e.reason,
            "families": list(e.families),
            "cases": 0,
            "violations": 0,
            "undecided": 0,
            "counterexamples": sorted(files.get((e.prop, e.target), [])),
            "metrics": {},
        }
        if e.status is None and e.prop in _RUNNER_KINDS:
            kind = _RUNNER_KINDS[e.prop]
            recs = by_target.get(e.target, [])
            row["cases"] = sum(r["n_cases"] for r in recs)
            row["violations"] = sum(
                sum(c["kind"] == kind for c in r["crashes"])
                + sum(u["kind"] == kind for u in r["unresolved"])
                for r in recs
            )
            row["undecided"] = sum(
                u["cases"] - 1 for r in recs for u in r["unresolved"] if u["kind"] == kind
            )
            row["status"] = "fail" if row["violations"] else "pass"
        elif e.status is None and e.prop in _UNANSWERED_ROWS:
            kind = _UNANSWERED_ROWS[e.prop]
            recs = by_target.get(e.target, [])
            row["cases"] = sum(r["n_cases"] for r in recs)
            row["violations"] = sum(
                (r["outcome"].get("unanswered") or {}).get(kind, {}).get("count", 0) for r in recs
            )
            row["status"] = "fail" if row["violations"] else "pass"
        elif e.status is None:
            prop = get_property(e.prop)
            recs = by_pt.get((e.prop, e.target), [])
            total = _merge(BatchOutcome.from_json(r["outcome"]) for r in recs)
            row["cases"] = total.cases
            row["violations"] = total.violations
            row["undecided"] = total.undecided
            row["metrics"] = {k: m.to_json() for k, m in sorted(total.metrics.items())}
            if total.violations and not prop.metric_only:
                row["status"] = "fail"
            elif total.errors:
                row["status"] = "error"
                row["reason"] = total.errors.strip().splitlines()[0]
            elif not recs:
                row["status"] = "skipped"
                row["reason"] = "the time budget ran out before any batch of it ran"
            elif total.cases == 0 and total.unanswered:
                kinds = " and ".join(UNANSWERED_KINDS[k] for k in sorted(total.unanswered))
                row["status"] = "skipped"
                row["reason"] = f"the target answered none of its cases (see {kinds})"
            else:
                row["status"] = "pass"
        rows.append(row)

    verdict = "fail" if any(r["status"] in ("fail", "error") for r in rows) else "pass"
    return {
        "format_version": 1,
        "tool": {"name": "robustray", "version": robustray.__version__},
        "targets": list(spec.targets),
        "seed": spec.seed,
        "cases_per_property": spec.cases_per_property,
        "preset": spec.preset,
        "complete": complete,
        "properties": rows,
        "verdict": verdict,
    }


def closing_text(summary: Summary, root: str | Path, write_error: str | None = None) -> str:
    """What ``robustray campaign`` prints at the end: a table of the rows, the documented
    findings that explain violated rows (:mod:`harness.known_findings`) and the verdict;
    ``write_error`` is why an incomplete run stopped when it was not the time budget."""
    rows = [("property", "target", "status", "cases", "violations", "undecided")]
    rows += [
        (r.id, r.target, r.status, str(r.cases), str(r.violations), str(r.undecided))
        for r in summary.rows
    ]
    parts = [text_table(rows, {3, 4, 5})]
    known = known_lines(summary.rows)
    if known:
        parts.append("\n".join(known))
    why = "time budget" if write_error is None else "the results could not be written"
    incomplete = "" if summary.complete else f" (incomplete: {why})"
    parts.append(f"verdict: {summary.verdict}{incomplete}; results in {root}")
    return "\n\n".join(parts)
