"""Verify one target: the suite of claims a third-party intersector is judged by.

One home for ``robustray verify TARGET`` and the pytest plugin (:mod:`harness.pytest_plugin`):
:func:`verify` runs the properties of the suite that the target's capabilities allow, plus
the rows the runner reports itself (``api.no_crash`` / ``api.no_hang`` from its worker
isolation, ``api.no_raise`` / ``api.builds`` from the cases the checks found unanswered,
``api.fp_environment``), on each property's default families; it writes the results
directory (campaign.json, results.jsonl, counterexamples/, summary.json) and ``verify.json``
beside it, and returns a :class:`VerifyResult` with verify's verdict per row.

Suites: "verify" is every registered intersector-level property (plugins imported first, so
their properties count); "all" is every property.

Verdicts (:func:`verdicts`). A claim fails when its violation rate
(:attr:`harness.results.PropertyRow.rate`) exceeds its tolerated rate: ``tolerate[P]`` for
property P, else ``tolerate_rate`` (default 0: any violation fails; Embree's own
watertightness test tolerates 2e-5, docs/findings.md). Convention events (what the target's
declared contract allows, docs/design.md section 6.6) are never violations. A claim with
undecided cases and no violation is "inconclusive", never a pass. ``spawn.self_hit_rate`` is a
metric ("measured"); it fails only when ``max_self_hit_rate`` is given and a measured rate
exceeds it. Properties that did not run to completion (an error) are errors; ``exclude``
leaves properties out. Exit codes (:mod:`harness.exitcodes`): 0 every claim held, 1 usage or
internal error (or a property errored), 2 violations, 3 target unusable, 4 inconclusive.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from harness.campaign import CampaignResult, CampaignSpec, run_campaign
from harness.campaign.errors import ResultsNotWritable
from harness.campaign.jsonio import atomic_write_json
from harness.campaign.registry import import_plugins
from harness.exitcodes import ERR, OK, VERDICT_WORDS, exit_code
from harness.known_findings import known_lines
from harness.properties import REGISTRY, RUNNER_PROPERTIES
from harness.results import PropertyRow, Summary
from harness.tables import score_text, text_table
from robustray.errors import InvalidArgument, describe

__all__ = [
    "DEFAULT_CASES",
    "MAX_BATCH",
    "SUITES",
    "VerifyResult",
    "check_tolerances",
    "parse_tolerate",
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
_RUNNER_IDS = tuple(p.id for p in RUNNER_PROPERTIES)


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


def check_tolerances(
    tolerate: Mapping[str, float] | None, properties: Iterable[str] | None
) -> dict[str, float]:
    """``tolerate`` (property id -> rate), checked: every id is one of ``properties`` (any
    registered id when None) and every rate a number in [0, 1]."""
    out: dict[str, float] = {}
    known = set(REGISTRY) if properties is None else set(properties)
    for prop, rate in (tolerate or {}).items():
        if prop not in known:
            raise InvalidArgument(
                f"tolerate={{{prop!r}: {rate!r}}} names a property this run does not check; "
                f"it checks {', '.join(sorted(known)) or 'none'}"
            )
        if isinstance(rate, bool) or not isinstance(rate, int | float) or not 0 <= rate <= 1:
            raise InvalidArgument(
                f"tolerate[{prop!r}]={describe(rate)} must be a violation rate in [0, 1]"
            )
        out[prop] = float(rate)
    return out


def parse_tolerate(items: Iterable[str]) -> dict[str, float]:
    """``("tri.watertight_vertex=2e-5", ...)`` (``--tolerate P=RATE`` values) as a dict; a
    property given twice keeps its last rate."""
    out: dict[str, float] = {}
    for item in items:
        prop, eq, text = item.partition("=")
        try:
            rate = float(text)
        except ValueError:
            rate = None
        if not eq or not prop or rate is None:
            raise InvalidArgument(
                f"tolerate={item!r} must be PROPERTY=RATE, e.g. tri.watertight_vertex=2e-5"
            )
        out[prop] = rate
    return out


def verdicts(
    rows: Iterable[PropertyRow],
    tolerate_rate: float = 0.0,
    max_self_hit_rate: float | None = None,
    tolerate: Mapping[str, float] | None = None,
) -> list[dict[str, Any]]:
    """Verify's verdict per summary row: the runner's status with the rate thresholds applied.

    A "fail" whose violation rate is at most its tolerated rate (``tolerate[id]``, else
    ``tolerate_rate``) becomes "pass (tolerated)"; ``spawn.self_hit_rate`` becomes "fail" when
    ``max_self_hit_rate`` is given and one of its ``self_hit_rate_*`` means exceeds it. Each
    verdict is a dict (its form in verify.json); ``breakdown`` says how much of the row is
    defect and how much convention (:meth:`PropertyRow.breakdown`).
    """
    out = []
    for row in rows:
        rate = None if row.rate is None else float(row.rate)
        allowed = (tolerate or {}).get(row.id, tolerate_rate)
        v: dict[str, Any] = {
            "id": row.id,
            "target": row.target,
            "status": row.status,
            "cases": row.cases,
            "violations": row.violations,
            "undecided": row.undecided,
            "conventions": row.conventions,
            "rate": rate,
            "tolerated_rate": allowed,
            "counterexamples": list(row.counterexamples),
            "worst": None if row.worst is None else row.worst.to_json(),
            "reason": row.reason,
            "breakdown": row.breakdown(),
        }
        if row.status == "fail" and rate is not None and 0 < allowed and rate <= allowed:
            v["status"] = "pass (tolerated)"
        if row.id == _SELF_HIT:
            rates = {
                k: m.get("mean") for k, m in row.metrics.items() if k.startswith("self_hit_rate_")
            }
            v["self_hit_rates"] = rates
            if (
                max_self_hit_rate is not None
                and row.status in ("pass", "measured")
                and any(r is not None and r > max_self_hit_rate for r in rates.values())
            ):
                v["status"] = "fail"
        out.append(v)
    return out


def verdict_table(rows: list[dict[str, Any]]) -> str:
    """The verdict table as text: in the last column, the first counterexample of each row
    and, on the line below it, its worst one with the score.

    A metric-only row reads "measured", never "pass" beside the events it counted."""
    head = ("property", "status", "cases", "violations", "conventions", "rate", "counterexample")
    lines = [head]
    for r in rows:
        rate = "" if r["rate"] is None else f"{r['rate']:.3g}"
        if r["id"] == _SELF_HIT and r.get("self_hit_rates"):
            rate = " ".join(
                f"{k.removeprefix('self_hit_rate_')}={v:.3g}"
                for k, v in sorted(r["self_hit_rates"].items())
                if v is not None
            )
        cx = f"first: {r['counterexamples'][0]}" if r["counterexamples"] else ""
        status = r["status"]
        if status in ("skipped", "error", "inconclusive") and r.get("reason"):
            status = f"{status}: {r['reason'].strip().splitlines()[0]}"
        lines.append(
            (
                r["id"],
                status,
                str(r["cases"]),
                str(r["violations"]),
                str(r.get("conventions", 0)),
                rate,
                cx,
            )
        )
        worst = r.get("worst")
        if worst is not None and worst["counterexample"] is not None:
            score = score_text(float.fromhex(worst["score"]))
            same = " the first," if worst["counterexample"] in r["counterexamples"] else ""
            text = f"worst (score {score}):{same} {worst['counterexample']}"
            lines.append(("", "", "", "", "", "", text))
    return text_table(lines, {2, 3, 4}, free_last=True)


def _failure_table(rows: list[dict[str, Any]]) -> str:
    out = [("property", "status", "cases", "violations", "conventions", "undecided", "reason")]
    for r in rows:
        reason = (r.get("reason") or "").strip().splitlines()
        out.append(
            (
                r["id"],
                r["status"],
                str(r["cases"]),
                str(r["violations"]),
                str(r.get("conventions", 0)),
                str(r["undecided"]),
                reason[0][:80] if reason else "",
            )
        )
    return text_table(out, {2, 3, 4, 5})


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
        ``tolerate_rate``, ``tolerate`` (per property) and ``max_self_hit_rate`` as given.
    """

    target: str
    campaign: CampaignResult
    rows: list[dict[str, Any]]
    exit_code: int
    thresholds: dict[str, Any]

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
        """Absolute paths of the first counterexample files of the failed rows."""
        return [self.root / c for r in self.failed_rows for c in r["counterexamples"]]

    @property
    def worst_counterexamples(self) -> list[Path]:
        """Absolute paths of the worst counterexample files of the failed rows (their worst
        violation by score, shrunk keeping it)."""
        return [
            self.root / r["worst"]["counterexample"]
            for r in self.failed_rows
            if r["worst"] is not None and r["worst"]["counterexample"] is not None
        ]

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

    @property
    def label(self) -> str:
        """What the target is shown as: its name with its parameters, never a file path."""
        return Summary.from_json(self.summary).label(self.target)

    def contract_lines(self) -> list[str]:
        """The target's declared contract, how much of each failing row (and of each row
        with convention events) is defect and how much convention, and the built-in targets
        that answer its counterexamples the same way."""
        s = Summary.from_json(self.summary)
        rec = s.target_info.get(self.target)
        lines = [f"target {self.label}: contract {rec.contract_text() if rec else 'unknown'}"]
        same = s.same_answers_text(self.target)
        if same:
            lines.append(f"  {same}")
        for r in self.rows:
            if r["status"] in ("fail", "error") or r.get("conventions"):
                lines.append(f"  {r['id']}: {r['breakdown']}")
        known = known_lines(s.rows)
        return [*lines, *known]

    def verdict_text(self) -> str:
        """What ``robustray verify`` prints: the verdict table, the contract and the split of
        defects and conventions, unusable targets, the verdict."""
        parts = [verdict_table(self.rows), "\n".join(self.contract_lines())]
        parts += self._unusable_lines("")
        if self.campaign.write_error is not None:
            parts.append(self.campaign.write_error)
        why = "time budget" if self.campaign.write_error is None else "results not written"
        incomplete = "" if self.summary.get("complete", True) else f" (incomplete: {why})"
        parts.append(
            f"verdict: {VERDICT_WORDS[self.exit_code]}{incomplete}; results in {self.root}"
        )
        return "\n\n".join(parts)

    def report(self) -> str:
        """A readable account: the verdict, the failing rows and the counterexample files."""
        s = Summary.from_json(self.summary)
        rows = self.failed_rows
        undecided = [r for r in self.rows if r["status"] == "inconclusive"]
        if not rows and self.passed:
            head = (
                f"robustray: target {self.label!r}: all {len(s.rows)} "
                f"properties held (seed {s.seed})"
            )
        elif not rows and undecided:
            head = (
                f"robustray: target {self.label!r}: no violation, but {len(undecided)} of "
                f"{len(s.rows)} properties are inconclusive (undecided cases; seed {s.seed})"
            )
            rows = undecided
        else:
            head = (
                f"robustray: target {self.label!r}: "
                f"{len(rows)} of {len(s.rows)} properties failed "
                f"(seed {s.seed}, {s.cases_per_property} cases/property, preset {s.preset})"
            )
        lines = [head, *self._unusable_lines("  ")]
        if rows:
            lines.append("")
            lines.extend("  " + line for line in _failure_table(rows).splitlines())
        lines += ["", *self.contract_lines()]
        cx = self.counterexamples
        if cx:
            lines.append("")
            lines.append(
                "counterexamples (replay one with `robustray replay FILE`; `--original` "
                "replays the case before shrinking):"
            )
            lines.extend(f"  first: {p}" for p in cx)
            lines.extend(f"  worst: {p}" for p in self.worst_counterexamples)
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
    shrink_budget: float | None = None,
    log: Callable[[str], None] | None = None,
    measure: bool = True,
    tolerate: Mapping[str, float] | None = None,
    exclude: Iterable[str] = (),
    contract: Mapping[str, str] | None = None,
) -> VerifyResult:
    """Run the suite (or ``properties``) on ``target`` into ``out``; see the module docs.

    ``cases`` None takes the ``preset``'s case count. A batch holds ``batch_size`` cases, else
    ``min(cases, max_batch)``, else (both None) the preset's batch size. ``hunt`` also hunts
    for the worst case with hypothesis. ``tolerate`` maps a property id to the violation rate
    it may have and still pass (over ``tolerate_rate``, the default for all); ``exclude``
    leaves properties out; ``contract`` holds terms that override what the target declares
    (docs/design.md section 6.6), e.g. ``{"t_min": "closed"}``.
    ``measure=False`` leaves the throughput measurement to the caller
    (``result.campaign.measure_throughput()``), as :func:`run_campaign` does.
    """
    ids = properties or verify_properties(suite, plugins)
    exclude = tuple(exclude)
    if ids is not None and exclude:
        ids = tuple(p for p in ids if p not in exclude)
    tolerated = check_tolerances(tolerate, None if ids is None else (*ids, *_RUNNER_IDS))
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
        shrink_budget=shrink_budget,
        exclude=exclude,
        contract=dict(contract) if contract else None,
    )
    result = run_campaign(spec, out, log=log, measure=measure)
    rows = verdicts(
        Summary.from_json(result.summary).rows, tolerate_rate, max_self_hit_rate, tolerated
    )
    code = exit_code((r["status"] for r in rows), bool(result.unusable))
    if result.write_error is not None:
        code = max(code, ERR)  # an error, below violations and unusable targets
    thresholds = {
        "tolerate_rate": tolerate_rate,
        "tolerate": tolerated,
        "max_self_hit_rate": max_self_hit_rate,
    }
    target = spec.targets[0]  # the id: the canonical spec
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
    try:
        atomic_write_json(result.root / "verify.json", record)
    except ResultsNotWritable as exc:
        result.write_error = result.write_error or str(exc)
        code = max(code, ERR)
    return VerifyResult(target, result, rows, code, thresholds)
