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
                     "worst": {"counterexample": "counterexamples/...__worst.json",
                               "score": "<hex>", "score_decimal": 2.1e4, "family": "edge",
                               "precision": "float32", "batch": 3, "index": 17} | null,
                     "metrics": {"name": <Metric.to_json()>}}],
     "verdict": "pass|fail"}

Status rules: "skipped" when the property does not apply, the target lacks a capability, it
crashed or hung on the one-triangle probe, or no batch ran within the time budget (``reason``
says which); "error" when the target is unusable, a check raised (``reason`` holds the first
line) or the target became unusable before the row's batches all ran (``reason`` says so);
else "fail" when a violation was counted
(never for metric-only properties); else "pass". ``verdict`` is "fail" when any entry is
"fail" or "error". ``api.no_crash`` / ``api.no_hang`` are reported per usable target: their
cases are every case run on it, a violation is an isolated ray (or a crashing part of a batch
left unresolved after ``max_crash_rays``; its other cases count as undecided).

``counterexamples`` lists the first counterexample of each task (and those of hunting and of
crashes); ``worst`` is the row's worst violation by the property's score over every batch of
every task (:func:`worst_violation`) and the file that holds it shrunk with its score kept:
a file of its own, or the first counterexample of the same case when that one's shrinking
kept the score (null when no such file is stored); ``worst`` is null when no violation of
the row has a score.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import robustray
from harness.exitcodes import VERDICT_WORDS
from harness.known_findings import known_lines
from harness.properties import BatchOutcome, Worst, get_property
from harness.results import PropertyRow, Summary, WorstViolation
from harness.tables import score_text, text_table

from .spec import CampaignSpec

__all__ = [
    "Entry",
    "build_summary",
    "closing_text",
    "counterexample_lines",
    "kept_score",
    "worst_violation",
]

_RUNNER_KINDS = {"api.no_crash": "crash", "api.no_hang": "hang"}


@dataclass
class Entry:
    """One (property, target) row of the summary, as planned."""

    prop: str
    target: str
    families: list[str] = field(default_factory=list)
    status: str | None = None  # preset for skipped / unusable entries
    reason: str | None = None
    tasks: list[tuple[str, str, int, int]] = field(default_factory=list)  # fam, prec, n, bs
    # Counts of a row whose status the runner presets from what it saw itself (a target that
    # crashed on the probe: its api.no_crash row).
    cases: int = 0
    violations: int = 0
    undecided: int = 0
    #: Why some of the row's batches did not run, when it was not the time budget.
    unfinished: str | None = None


def _merge(outcomes: Iterable[BatchOutcome]) -> BatchOutcome:
    total = BatchOutcome()
    for o in outcomes:
        # Failure indices are per batch; the summary lists counterexample files instead.
        total = total.merge(
            BatchOutcome(o.cases, o.violations, o.undecided, o.metrics, [], o.errors)
        )
    return total


def worst_violation(
    entry: Entry, records: dict[str, dict[str, Any]]
) -> tuple[dict[str, Any], Worst] | None:
    """The worst violation of ``entry``'s row: the batch record holding it and its
    :class:`Worst`, by score over every batch of every task of the row; ties go to the earlier
    task (in plan order), then batch, then case index, so the choice does not depend on the
    order batches finished in. None when no violation of the row has a score."""
    tasks = {(fam, prec): pos for pos, (fam, prec, _, _) in enumerate(entry.tasks)}
    best: tuple[tuple, dict[str, Any], Worst] | None = None
    for rec in records.values():
        if rec["kind"] != "batch" or (rec["property"], rec["target"]) != (entry.prop, entry.target):
            continue
        pos = tasks.get((rec["family"], rec["precision"]))
        w = Worst.from_json(rec["outcome"].get("worst"))
        if pos is None or w is None or w.score is None:
            continue
        rank = (w.score, -pos, -rec["batch"], -w.index)
        if best is None or rank > best[0]:
            best = (rank, rec, w)
    return None if best is None else (best[1], best[2])


def kept_score(body: dict[str, Any]) -> bool:
    """Whether a stored counterexample's shrunk case scores at least as high as its original
    (a first counterexample that is then the worst one too)."""
    old, new = body.get("original_score"), body.get("score")
    if old is None or new is None:
        return False
    return float.fromhex(new) >= float.fromhex(old)


def _worst_entry(
    entry: Entry,
    records: dict[str, dict[str, Any]],
    files: dict[tuple[str, str, str, str, int, int], str],
) -> dict[str, Any] | None:
    found = worst_violation(entry, records)
    if found is None:
        return None
    rec, w = found
    key = (entry.prop, entry.target, rec["family"], rec["precision"], rec["batch"], w.index)
    return WorstViolation(
        score=w.score,
        family=rec["family"],
        precision=rec["precision"],
        batch=rec["batch"],
        index=w.index,
        counterexample=files.get(key),
    ).to_json()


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
    # Per case: the worst counterexample file, else a first one that kept its score.
    worst_files: dict[tuple[str, str, str, str, int, int], str] = {}
    for rel, data in counterexamples:
        role = data.get("role", "first")
        if role != "worst":
            files.setdefault((data["property"], data["target"]), []).append(rel)
        if role == "worst" or (role == "first" and kept_score(data)):
            key = (data["property"], data["target"], data["family"], data["precision"])
            where = (*key, data["batch"], data["index"])
            if role == "worst" or where not in worst_files:
                worst_files[where] = rel

    rows = []
    for e in sorted(entries, key=lambda e: (spec.targets.index(e.target), e.prop)):
        row: dict[str, Any] = {
            "id": e.prop,
            "target": e.target,
            "status": e.status,
            "reason": e.reason,
            "families": list(e.families),
            "cases": e.cases,
            "violations": e.violations,
            "undecided": e.undecided,
            "counterexamples": sorted(files.get((e.prop, e.target), [])),
            "worst": None,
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
        elif e.status is None:
            prop = get_property(e.prop)
            recs = by_pt.get((e.prop, e.target), [])
            total = _merge(BatchOutcome.from_json(r["outcome"]) for r in recs)
            row["cases"] = total.cases
            row["violations"] = total.violations
            row["undecided"] = total.undecided
            row["metrics"] = {k: m.to_json() for k, m in sorted(total.metrics.items())}
            if not prop.metric_only:
                row["worst"] = _worst_entry(e, records, worst_files)
            if total.violations and not prop.metric_only:
                row["status"] = "fail"
            elif total.errors:
                row["status"] = "error"
                row["reason"] = total.errors.strip().splitlines()[0]
            elif e.unfinished is not None:
                row["status"] = "error"
                row["reason"] = e.unfinished
            elif not recs:
                row["status"] = "skipped"
                row["reason"] = "the time budget ran out before any batch of it ran"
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


def counterexample_lines(row: PropertyRow) -> list[str]:
    """The stored counterexamples of a row, one per line: each first one, then the worst
    with its score."""
    lines = [f"first: {c}" for c in row.counterexamples]
    text = _worst_text(row)
    return [*lines, text] if text else lines


def _worst_text(row: PropertyRow) -> str | None:
    """ "worst (score S): FILE", or "... the first, FILE" when a first counterexample is the
    worst too; None without a stored worst."""
    w = row.worst
    if w is None or w.counterexample is None:
        return None
    same = " the first," if w.counterexample in row.counterexamples else ""
    return f"worst (score {score_text(w.score)}):{same} {w.counterexample}"


def closing_text(summary: Summary, root: str | Path, code: int | None = None) -> str:
    """What ``robustray campaign`` prints at the end: a table of the rows with the score of
    each row's worst violation, the first and worst counterexamples of the failing rows, the
    documented findings that explain violated rows (:mod:`harness.known_findings`) and the
    verdict.

    With the run's exit ``code`` the verdict is the word of that code
    (:data:`harness.exitcodes.VERDICT_WORDS`: "error" for a run whose worst row errored,
    which summary.json's two-valued verdict calls "fail"); else summary.json's verdict."""
    rows = [("property", "target", "status", "cases", "violations", "undecided", "worst score")]
    rows += [
        (
            r.id,
            r.target,
            r.status,
            str(r.cases),
            str(r.violations),
            str(r.undecided),
            "" if r.worst is None else score_text(r.worst.score),
        )
        for r in summary.rows
    ]
    parts = [text_table(rows, {3, 4, 5, 6})]
    failing = [(r, counterexample_lines(r)) for r in summary.rows if r.failing]
    listed = [
        f"  {r.id} on {r.target}:\n" + "\n".join(f"    {line}" for line in lines)
        for r, lines in failing
        if lines
    ]
    if listed:
        parts.append(
            "counterexamples (replay one with `robustray replay FILE`; `--original` replays "
            "the case before shrinking):\n" + "\n".join(listed)
        )
    known = known_lines(summary.rows)
    if known:
        parts.append("\n".join(known))
    incomplete = "" if summary.complete else " (incomplete: time budget)"
    word = summary.verdict if code is None else VERDICT_WORDS[code]
    parts.append(f"verdict: {word}{incomplete}; results in {root}")
    return "\n\n".join(parts)
