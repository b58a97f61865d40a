"""summary.json: built from the stored records only, so it never depends on timing or workers.

Format (validated by ``harness/schemas/summary.schema.json``; docs/design.md section 7 plus the
documented extensions ``preset``, ``complete``, ``target_info``, and per property
``families``, ``reason``, ``conventions`` and ``same_answers``)::

    {"format_version": 1, "tool": {"name": "robustray", "version": "0.1.0"},
     "targets": [...], "seed": 0, "cases_per_property": 2000, "preset": "quick",
     "complete": true,
     "target_info": {"<target id>": <TargetInfo.to_json(): name, label, contract, version,
                                     parameters, capabilities, ...>},
     "properties": [{"id": "tri.watertight_edge", "target": "robustray",
                     "status": "pass|fail|error|skipped|inconclusive|measured",
                     "reason": null, "families": ["edge"], "cases": 2000, "violations": 0,
                     "undecided": 0, "conventions": 0,
                     "counterexamples": ["counterexamples/....json"],
                     "worst": {"counterexample": "counterexamples/...__worst.json",
                               "score": "<hex>", "score_decimal": 2.1e4, "family": "edge",
                               "precision": "float32", "batch": 3, "index": 17} | null,
                     "same_answers": {"<built-in>": {"same": 1, "of": 1}},
                     "metrics": {"name": <Metric.to_json()>}}],
     "verdict": "pass|fail|inconclusive"}

Status rules: "skipped" when the property does not apply (by its level, a missing
capability or the target's contract), the target crashed or hung on the one-triangle probe,
no batch ran within the time budget, or its batches ran but every case crashed or hung the
target (``reason`` says which); "error" when the target is
unusable, a check raised (``reason`` holds the first line) or the target became unusable
before the row's batches all ran (``reason`` says so); else "fail" when a violation was
counted (never for metric-only properties); else "measured" for a metric-only property (its
``violations`` are the events it counts); else "inconclusive" when some cases were undecided;
else "pass". Convention events (``conventions``) never change a status. ``verdict`` is "fail"
when any entry is "fail" or "error", else "inconclusive" when any entry is, else "pass".
``api.no_crash`` / ``api.no_hang`` / ``api.fp_environment`` are reported per usable target:
their cases are every case run on it; a violation is an isolated ray (or a crashing part of a
batch left unresolved after ``max_crash_rays``; its other cases count as undecided; or a batch
that killed a worker although none of its parts does so alone, ``unreproduced``), or for
``api.fp_environment`` a case answered by a call that changed the floating-point environment.
``api.no_raise`` / ``api.builds`` likewise: a violation is a case some property's check found
unanswered because the target raised on it (narrowed to the ray) or refused its scene; that
property does not count the case, and a row whose every case was unanswered is "skipped".

``counterexamples`` lists the first counterexample of each task (and those of hunting and of
crashes); ``worst`` is the row's worst violation by the property's score over every batch of
every task (:func:`worst_violation`) and the file that holds it shrunk with its score kept:
a file of its own, or the first counterexample of the same case when that one's shrinking
kept the score (null when no such file is stored); ``worst`` is null when no violation of
the row has a score.

``same_answers`` (from ``same_answers.json``, :mod:`harness.campaign.sameanswers`) says, per
built-in target, on how many of the row's counterexamples it gives bit for bit the answers
the row's target gave.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import robustray
from harness.exitcodes import VERDICT_WORDS
from harness.known_findings import known_lines
from harness.properties import UNANSWERED_KINDS, BatchOutcome, Worst, get_property
from harness.results import PropertyRow, Summary, WorstViolation
from harness.tables import score_text, text_table

from .narrowing import DEATH_PROPERTY
from .spec import CampaignSpec

__all__ = [
    "Entry",
    "breakdown_lines",
    "build_summary",
    "closing_text",
    "counterexample_lines",
    "kept_score",
    "target_lines",
    "worst_violation",
]

#: api.no_crash / api.no_hang -> the kind of worker death it counts ("crash", "hang").
_RUNNER_KINDS = {prop: kind for kind, prop in DEATH_PROPERTY.items()}
#: api.no_raise / api.builds -> the unanswered kind it counts ("raise", "build").
_UNANSWERED_ROWS = {prop: kind for kind, prop in UNANSWERED_KINDS.items()}
_FP = "api.fp_environment"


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
        total = total.merge(dataclasses.replace(o, failures=[], worst=None))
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


def _status(
    prop: Any, total: BatchOutcome, ran: bool, unfinished: str | None
) -> tuple[str, str | None]:
    """A scheduled row's status and reason from its merged outcome (module docs)."""
    if total.violations and not prop.metric_only:
        return "fail", None
    if total.errors:
        return "error", total.errors.strip().splitlines()[0]
    if unfinished is not None:
        return "error", unfinished
    if not ran:
        return "skipped", "the time budget ran out before any batch of it ran"
    if total.cases == 0 and total.unanswered:
        kinds = " and ".join(UNANSWERED_KINDS[k] for k in sorted(total.unanswered))
        return "skipped", f"the target answered none of its cases (see {kinds})"
    if total.cases == 0:
        # Its batches ran, but every case went to the target's crash or hang rows: nothing
        # was checked, and a row that checked nothing must not read "pass".
        return "skipped", (
            "none of its cases was checked: the target crashed or hung on them "
            "(see api.no_crash and api.no_hang)"
        )
    if prop.metric_only:
        return "measured", None
    if total.undecided:
        return "inconclusive", f"{total.undecided} case(s) could not be decided"
    return "pass", None


def _fp_row(row: dict[str, Any], recs: list[dict[str, Any]]) -> None:
    """Fill the api.fp_environment row of a target from its batch records."""
    row["cases"] = sum(r["n_cases"] for r in recs)
    hit = sorted((r for r in recs if r.get("fp_environment")), key=lambda r: r["key"])
    row["violations"] = sum(r["fp_environment"]["cases"] for r in hit)
    row["status"] = "fail" if row["violations"] else "pass"
    if hit:
        row["reason"] = hit[0]["fp_environment"]["first"]


def build_summary(
    spec: CampaignSpec,
    entries: list[Entry],
    records: dict[str, dict[str, Any]],
    counterexamples: list[tuple[str, dict[str, Any]]],
    complete: bool,
    infos: Mapping[str, Any] | None = None,
    same_answers: Mapping[str, Any] | None = None,
) -> dict[str, Any]:
    """summary.json's content, from the planned ``entries``, the stored ``records`` and the
    stored ``counterexamples`` ((relative path, content) pairs); ``complete`` is False when
    the time budget stopped the run (status rules in the module docs). ``infos`` maps a
    target id to its :class:`TargetInfo` (or that record's JSON); ``same_answers`` is the
    content of same_answers.json."""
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
    compared = (same_answers or {}).get("counterexamples", {})

    rows = []
    for e in sorted(entries, key=lambda e: (spec.targets.index(e.target), e.prop)):
        row: dict[str, Any] = {
            "id": e.prop,
            "target": e.target,
            "status": e.status,
            "reason": e.reason,
            "families": list(e.families),
            # A row the runner preset from what it saw itself (a crash on the probe) has counts.
            "cases": e.cases,
            "violations": e.violations,
            "undecided": e.undecided,
            "conventions": 0,
            "counterexamples": sorted(files.get((e.prop, e.target), [])),
            "worst": None,
            "same_answers": _same_answers(files.get((e.prop, e.target), []), compared),
            "metrics": {},
        }
        if e.status is None and e.prop == _FP:
            _fp_row(row, by_target.get(e.target, []))
        elif e.status is None and e.prop in _RUNNER_KINDS:
            kind = _RUNNER_KINDS[e.prop]
            recs = by_target.get(e.target, [])
            row["cases"] = sum(r["n_cases"] for r in recs)
            row["violations"] = sum(
                sum(c["kind"] == kind for c in r["crashes"])
                + sum(u["kind"] == kind for u in r["unresolved"])
                + sum(u["kind"] == kind for u in r.get("unreproduced", ()))
                for r in recs
            )
            lost = sum(u["kind"] == kind for r in recs for u in r.get("unreproduced", ()))
            if lost:
                row["reason"] = (
                    f"{lost} batch(es) killed a worker although no part of them does so alone "
                    "(a death that depends on the process's state); workers/ holds the logs"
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
            row["conventions"] = total.conventions
            row["metrics"] = {k: m.to_json() for k, m in sorted(total.metrics.items())}
            if not prop.metric_only:
                row["worst"] = _worst_entry(e, records, worst_files)
            row["status"], reason = _status(prop, total, bool(recs), e.unfinished)
            row["reason"] = reason if reason is not None else row["reason"]
        rows.append(row)

    statuses = {r["status"] for r in rows}
    if statuses & {"fail", "error"}:
        verdict = "fail"
    elif "inconclusive" in statuses:
        verdict = "inconclusive"
    else:
        verdict = "pass"
    target_info = {}
    for t, info in (infos or {}).items():
        target_info[t] = info if isinstance(info, Mapping) else info.to_json()
    return {
        "format_version": 1,
        "tool": {"name": "robustray", "version": robustray.__version__},
        "targets": list(spec.targets),
        "seed": spec.seed,
        "cases_per_property": spec.cases_per_property,
        "preset": spec.preset,
        "complete": complete,
        "target_info": {t: target_info[t] for t in spec.targets if t in target_info},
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


def _same_answers(row_files: list[str], compared: Mapping[str, Any]) -> dict[str, Any]:
    """Per built-in target: on how many of ``row_files`` (counterexamples) it gave the same
    answers, of how many were compared (same_answers.json)."""
    out: dict[str, dict[str, int]] = {}
    for rel in sorted(row_files):
        for builtin, same in (compared.get(rel) or {}).get("same_as", {}).items():
            if same is None:
                continue  # that target could not run the case
            count = out.setdefault(builtin, {"same": 0, "of": 0})
            count["of"] += 1
            count["same"] += bool(same)
    return {k: out[k] for k in sorted(out)}


def closing_text(
    summary: Summary, root: str | Path, code: int | None = None, write_error: str | None = None
) -> str:
    """What ``robustray campaign`` prints at the end: a table of the rows (targets by their
    label, never a file path), the targets' contracts, how much of each failing row is
    defect and how much convention, which built-in targets answer the counterexamples the
    same way, the first and worst counterexamples of the failing rows, the documented
    findings that explain violated rows (:mod:`harness.known_findings`) and the verdict.

    With the run's exit ``code`` the verdict is the word of that code
    (:data:`harness.exitcodes.VERDICT_WORDS`: "error" for a run whose worst row errored,
    which summary.json's two-valued verdict calls "fail"); else summary.json's verdict.
    ``write_error`` is why an incomplete run stopped when it was not the time budget."""
    labels = summary.labels()
    head = (
        "property",
        "target",
        "status",
        "cases",
        "violations",
        "conventions",
        "undecided",
        "worst score",
    )
    rows = [head]
    rows += [
        (
            r.id,
            labels.get(r.target, r.target),
            r.status,
            str(r.cases),
            str(r.violations),
            str(r.conventions),
            str(r.undecided),
            "" if r.worst is None else score_text(r.worst.score),
        )
        for r in summary.rows
    ]
    parts = [text_table(rows, {3, 4, 5, 6, 7})]
    parts.append("\n".join(target_lines(summary)))
    split = breakdown_lines(summary.rows, labels)
    if split:
        parts.append("\n".join(split))
    failing = [(r, counterexample_lines(r)) for r in summary.rows if r.failing]
    listed = [
        f"  {r.id} on {labels.get(r.target, r.target)}:\n"
        + "\n".join(f"    {line}" for line in lines)
        for r, lines in failing
        if lines
    ]
    if listed:
        parts.append(
            "counterexamples (replay one with `robustray replay FILE`; `--original` replays "
            "the case before shrinking):\n" + "\n".join(listed)
        )
    errored = [
        f"  {r.id} on {labels.get(r.target, r.target)}: {(r.reason or 'no reason stored')[:300]}"
        for r in summary.rows
        if r.status == "error"
    ]
    if errored:
        # An error row has no verdict; without its reason the table says nothing of why.
        parts.append("errors (the property did not run to completion):\n" + "\n".join(errored))
    known = known_lines(summary.rows)
    if known:
        parts.append("\n".join(known))
    why = "time budget" if write_error is None else "the results could not be written"
    incomplete = "" if summary.complete else f" (incomplete: {why})"
    word = summary.verdict if code is None else VERDICT_WORDS[code]
    parts.append(f"verdict: {word}{incomplete}; results in {root}")
    return "\n\n".join(parts)


def target_lines(summary: Summary) -> list[str]:
    """One line per target: its label, declared contract and which built-in targets answer
    its counterexamples the same way."""
    out = ["targets:"]
    for t, label in summary.labels().items():
        rec = summary.target_info.get(t)
        line = f"  {label}: contract {rec.contract_text() if rec else 'unknown (not loaded)'}"
        same = summary.same_answers_text(t)
        if same:
            line += f"; {same}"
        out.append(line)
    return out


def breakdown_lines(rows: Iterable[PropertyRow], labels: Mapping[str, str]) -> list[str]:
    """Per failing row, and per row with convention events, how much is defect and how much
    convention (empty when there is none)."""
    out = [
        f"  {r.id} on {labels.get(r.target, r.target)}: {r.breakdown()}"
        for r in rows
        if r.failing or r.conventions
    ]
    if out:
        out.insert(
            0,
            "defects and conventions (a convention event is a case the target's "
            "declared contract allows; it is not a violation):",
        )
    return out
