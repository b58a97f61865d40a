"""Verify one target: the suite of claims a third-party intersector is judged by.

One home for ``robustray verify TARGET`` and the pytest plugin (:mod:`harness.pytest_plugin`):
:func:`verify` runs the properties of the suite that the target's capabilities allow, plus
``api.no_crash`` / ``api.no_hang`` from the runner's worker isolation, on each property's
default families; it writes the results directory (campaign.json, results.jsonl,
counterexamples/, summary.json) and ``verify.json`` beside it, and returns a
:class:`VerifyResult` with verify's verdict per row.

Suites: "verify" is every registered intersector-level property (plugins imported first, so
their properties count); "all" is every property.

Verdicts (:func:`verdicts`). A claim fails when its violation rate
(:attr:`harness.results.PropertyRow.rate`) exceeds ``tolerate_rate`` (default 0: any
violation fails; Embree's own watertightness test tolerates 2e-5, docs/findings.md).
``spawn.self_hit_rate`` is a metric; it fails only when ``max_self_hit_rate`` is given and a
measured rate exceeds it. Properties that did not run to completion (an error) are errors.
Exit codes (:mod:`harness.exitcodes`): 0 every claim held, 1 usage or internal error (or a
property errored), 2 violations, 3 target unusable.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from harness.campaign import CampaignResult, CampaignSpec, run_campaign
from harness.campaign.registry import import_plugins
from harness.exitcodes import ERR, OK, TARGET_UNUSABLE, VIOLATIONS, exit_code
from harness.properties import REGISTRY
from harness.results import PropertyRow, Summary
from harness.tables import text_table
from robustray.errors import InvalidArgument

__all__ = [
    "DEFAULT_CASES",
    "MAX_BATCH",
    "SUITES",
    "VerifyResult",
    "verdict_table",
    "verdicts",
    "verify",
    "verify_properties",
]

#: Cases per property of ``robustray verify`` (the standard preset's batches, fewer cases).
DEFAULT_CASES = 20_000
#: Largest batch of ``robustray verify``: 20,000 cases in batches of 2,500 keep two workers
#: busy on every task of a property.
MAX_BATCH = 2_500
#: The suites :func:`verify_properties` knows.
SUITES = ("verify", "all")

_SELF_HIT = "spawn.self_hit_rate"
_VERDICT_WORDS = {OK: "pass", ERR: "error", VIOLATIONS: "fail", TARGET_UNUSABLE: "target unusable"}


def verify_properties(suite: str = "verify", plugins: Iterable[str] = ()) -> tuple[str, ...] | None:
    """Property ids of a suite (see module docs), after importing ``plugins``; None for "all"
    (every registered property)."""
    if suite not in SUITES:
        raise InvalidArgument(f"suite={suite!r} must be 'verify' or 'all'")
    import_plugins(tuple(plugins))
    if suite == "all":
        return None
    return tuple(
        sorted(p.id for p in REGISTRY.values() if p.level == "intersector" and not p.runner_level)
    )


def verdicts(
    rows: Iterable[PropertyRow], tolerate_rate: float = 0.0, max_self_hit_rate: float | None = None
) -> list[dict[str, Any]]:
    """Verify's verdict per summary row: the runner's status with the rate thresholds applied.

    A "fail" whose violation rate is at most ``tolerate_rate`` becomes "pass (tolerated)";
    ``spawn.self_hit_rate`` becomes "fail" when ``max_self_hit_rate`` is given and one of its
    ``self_hit_rate_*`` means exceeds it. Each verdict is a dict (its form in verify.json).
    """
    out = []
    for row in rows:
        rate = None if row.rate is None else float(row.rate)
        v: dict[str, Any] = {
            "id": row.id,
            "target": row.target,
            "status": row.status,
            "cases": row.cases,
            "violations": row.violations,
            "undecided": row.undecided,
            "rate": rate,
            "counterexamples": list(row.counterexamples),
            "reason": row.reason,
        }
        if (
            row.status == "fail"
            and rate is not None
            and 0 < tolerate_rate
            and rate <= tolerate_rate
        ):
            v["status"] = "pass (tolerated)"
        if row.id == _SELF_HIT:
            rates = {
                k: m.get("mean") for k, m in row.metrics.items() if k.startswith("self_hit_rate_")
            }
            v["self_hit_rates"] = rates
            if (
                max_self_hit_rate is not None
                and row.status == "pass"
                and any(r is not None and r > max_self_hit_rate for r in rates.values())
            ):
                v["status"] = "fail"
        out.append(v)
    return out


def verdict_table(rows: list[dict[str, Any]]) -> str:
    """The verdict table as text (the first counterexample of each row in the last column)."""
    lines = [("property", "status", "cases", "violations", "rate", "counterexample")]
    for r in rows:
        rate = "" if r["rate"] is None else f"{r['rate']:.3g}"
        if r["id"] == _SELF_HIT and r.get("self_hit_rates"):
            rate = " ".join(
                f"{k.removeprefix('self_hit_rate_')}={v:.3g}"
                for k, v in sorted(r["self_hit_rates"].items())
                if v is not None
            )
        cx = r["counterexamples"][0] if r["counterexamples"] else ""
        status = r["status"] if r["status"] != "skipped" else f"skipped: {r['reason']}"
        lines.append((r["id"], status, str(r["cases"]), str(r["violations"]), rate, cx))
    return text_table(lines, free_last=True)


def _failure_table(rows: list[dict[str, Any]]) -> str:
    out = [("property", "status", "cases", "violations", "undecided", "reason")]
    for r in rows:
        reason = (r.get("reason") or "").strip().splitlines()
        out.append(
            (
                r["id"],
                r["status"],
                str(r["cases"]),
                str(r["violations"]),
                str(r["undecided"]),
                reason[0][:80] if reason else "",
            )
        )
    return text_table(out, {2, 3, 4})


@dataclass
class VerifyResult:
    """One verification run.

    Attributes
    ----------
    target : str
    campaign : CampaignResult
        What the runner produced (its ``summary`` is summary.json's content).
    rows : list[dict]
        Verify's verdict per summary row (:func:`verdicts`).
    exit_code : int
        0 every claim held, 2 violations, 3 target unusable, 1 error (module docs).
    thresholds : dict
        ``tolerate_rate`` and ``max_self_hit_rate`` as given.
    """

    target: str
    campaign: CampaignResult
    rows: list[dict[str, Any]]
    exit_code: int
    thresholds: dict[str, float | None]

    @property
    def root(self) -> Path:
        """The results directory."""
        return self.campaign.root

    @property
    def summary(self) -> dict[str, Any]:
        """summary.json's content."""
        return self.campaign.summary

    @property
    def unusable(self) -> dict[str, str]:
        """Target -> why it could not be used."""
        return self.campaign.unusable

    @property
    def passed(self) -> bool:
        """Whether the run found no violation (exit code OK)."""
        return self.exit_code == OK

    @property
    def failed_rows(self) -> list[dict[str, Any]]:
        """The verdicts "fail" and "error"."""
        return [r for r in self.rows if r["status"] in ("fail", "error")]

    @property
    def counterexamples(self) -> list[Path]:
        """Absolute paths of the counterexample files of the failed rows."""
        return [self.root / c for r in self.failed_rows for c in r["counterexamples"]]

    def row(self, prop_id: str) -> dict[str, Any]:
        """The verdict of ``prop_id``."""
        for r in self.rows:
            if r["id"] == prop_id:
                return r
        raise KeyError(prop_id)

    def _unusable_lines(self, indent: str) -> list[str]:
        return [
            f"{indent}target {t!r} is unusable: {why.strip().splitlines()[0]}"
            for t, why in self.unusable.items()
        ]

    def verdict_text(self) -> str:
        """What ``robustray verify`` prints: the verdict table, unusable targets, the verdict."""
        parts = [verdict_table(self.rows), *self._unusable_lines("")]
        incomplete = "" if self.summary.get("complete", True) else " (incomplete: time budget)"
        parts.append(
            f"verdict: {_VERDICT_WORDS[self.exit_code]}{incomplete}; results in {self.root}"
        )
        return "\n\n".join(parts)

    def report(self) -> str:
        """A readable account: the verdict, the failing rows and the counterexample files."""
        s = Summary.from_json(self.summary)
        rows = self.failed_rows
        if not rows and self.passed:
            head = (
                f"robustray: target {self.target!r}: all {len(s.rows)} "
                f"properties held (seed {s.seed})"
            )
        else:
            head = (
                f"robustray: target {self.target!r}: "
                f"{len(rows)} of {len(s.rows)} properties failed "
                f"(seed {s.seed}, {s.cases_per_property} cases/property, preset {s.preset})"
            )
        lines = [head, *self._unusable_lines("  ")]
        if rows:
            lines.append("")
            lines.extend("  " + line for line in _failure_table(rows).splitlines())
        cx = self.counterexamples
        if cx:
            lines.append("")
            lines.append("counterexamples (replay one with `robustray replay FILE`):")
            lines.extend(f"  {p}" for p in cx)
        if not s.complete:
            lines.append("note: the time budget ran out; some batches did not run")
        lines.append(f"results: {self.root}")
        return "\n".join(lines)


def verify(
    target: str,
    out: str | Path,
    *,
    suite: str = "verify",
    properties: tuple[str, ...] | None = None,
    families: tuple[str, ...] | None = None,
    cases: int | None = DEFAULT_CASES,
    preset: str = "standard",
    max_batch: int | None = MAX_BATCH,
    batch_size: int | None = None,
    time_budget: float | None = None,
    hunt: bool = False,
    seed: int = 0,
    workers: int | None = None,
    batch_timeout: float = 120.0,
    plugins: tuple[str, ...] = (),
    tolerate_rate: float = 0.0,
    max_self_hit_rate: float | None = None,
    shrink_time: float = 10.0,
    log: Callable[[str], None] | None = None,
) -> VerifyResult:
    """Run the suite (or ``properties``) on ``target`` into ``out``; see the module docs.

    ``cases`` None takes the ``preset``'s case count. A batch holds ``batch_size`` cases, else
    ``min(cases, max_batch)``, else (both None) the preset's batch size. ``hunt`` also hunts
    for the worst case with hypothesis.
    """
    ids = properties or verify_properties(suite, plugins)
    if batch_size is None and max_batch is not None and cases is not None:
        batch_size = min(cases, max_batch)
    spec = CampaignSpec(
        targets=(target,),
        properties=ids,
        families=families,
        cases=cases,
        seed=seed,
        workers=workers,
        time_budget=time_budget,
        batch_size=batch_size,
        preset=preset,
        hunt=hunt,
        plugins=tuple(plugins),
        batch_timeout=batch_timeout,
        shrink_time=shrink_time,
    )
    result = run_campaign(spec, out, log=log)
    rows = verdicts(Summary.from_json(result.summary).rows, tolerate_rate, max_self_hit_rate)
    code = exit_code((r["status"] for r in rows), bool(result.unusable))
    thresholds = {"tolerate_rate": tolerate_rate, "max_self_hit_rate": max_self_hit_rate}
    record = {
        "format_version": 1,
        "target": target,
        "suite": suite,
        "seed": seed,
        "cases_per_property": spec.cases_per_property,
        "complete": result.summary.get("complete"),
        "thresholds": thresholds,
        "exit_code": code,
        "unusable": result.unusable,
        "verdicts": rows,
    }
    (result.root / "verify.json").write_text(json.dumps(record, indent=1) + "\n")
    return VerifyResult(target, result, rows, code, thresholds)
