"""The results model: the one reader of a results directory (docs/design.md section 7).

Every consumer of stored results reads them here: the runner when it resumes
(:mod:`harness.campaign.store`), the campaign's closing table, ``robustray compare``,
``robustray verify`` and the pytest plugin (:mod:`harness.verify`), the known-findings labels
and the report. ``reports`` imports this module and nothing else of the harness, so what the
report needs to know about a property (its claim, level and metric descriptions) and the
documented findings that explain a row reach it from here too.

Types
-----
:class:`Summary` (summary.json) holds one :class:`PropertyRow` per (property, target);
:class:`BatchRecord` is one line of results.jsonl; :class:`PropertyInfo` describes a
registered property; :class:`KnownFinding` (from :mod:`harness.known_findings`) is what
:meth:`PropertyRow.known_findings` returns.

Rate
----
A row's violation rate is defined here once, as :attr:`PropertyRow.rate`::

    rate = violations / (cases - undecided)

the share of violating cases among the cases the oracle decided. Undecided cases are counted,
never guessed (docs/design.md section 3), so they are neither violations nor passes. The rate
is None when nothing was judged: a row with no cases (skipped, or stopped by the time budget)
or whose every case was undecided. It is an exact :class:`fractions.Fraction`; ``float(rate)``
is its correctly rounded value.

The torn-line rule of results.jsonl
-----------------------------------
The runner appends one JSON line per finished batch or hunt. A line counts once it is complete:
it ends with a newline and parses. The text after the last newline is a torn line left by a
kill in the middle of an append: :func:`read_records` leaves it out (and with ``repair=True``
cuts it off the file, so the next append starts on a fresh line). A complete line that does
not parse as a record means that the file was edited or damaged: that is a
:class:`ResultsError`, never something skipped.
"""

from __future__ import annotations

import builtins
import json
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from fractions import Fraction
from pathlib import Path
from typing import Any

from harness.known_findings import KnownFinding, known_for
from robustray.errors import RobustRayError

__all__ = [
    "FORMAT_VERSION",
    "BatchRecord",
    "KnownFinding",
    "PropertyInfo",
    "PropertyRow",
    "ResultsError",
    "Summary",
    "describe_properties",
    "read_campaign",
    "read_json",
    "read_records",
    "read_summary",
]

#: The format version of summary.json, results.jsonl records, campaign.json and
#: counterexample files that this module reads and the runner writes.
FORMAT_VERSION = 1

_SUMMARY = "summary.json"
_RESULTS = "results.jsonl"
_CAMPAIGN = "campaign.json"


class ResultsError(RobustRayError, ValueError):
    """A results directory, or one of its files, cannot be read."""


def read_json(path: str | os.PathLike[str]) -> Any:
    """The JSON content of one file of a results directory."""
    path = Path(path)
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except ValueError as exc:
        raise ResultsError(f"{path} is not valid JSON ({exc}); it was damaged or edited") from exc


@dataclass
class PropertyRow:
    """One (property, target) entry of summary.json.

    ``status`` is the runner's: "pass", "fail", "error" or "skipped" (the rules are in
    :mod:`harness.campaign.summary`). ``metrics`` maps a metric name to its stored JSON form
    (:meth:`harness.properties.Metric.to_json`).
    """

    id: str
    target: str
    status: str
    cases: int = 0
    violations: int = 0
    undecided: int = 0
    reason: str | None = None
    families: list[str] = field(default_factory=list)
    counterexamples: list[str] = field(default_factory=list)
    metrics: dict[str, dict[str, Any]] = field(default_factory=dict)

    @property
    def key(self) -> tuple[str, str]:
        """(property id, target): a row's identity across runs."""
        return (self.id, self.target)

    @property
    def judged(self) -> int:
        """Cases the oracle decided: ``cases - undecided``."""
        return self.cases - self.undecided

    @property
    def rate(self) -> Fraction | None:
        """violations / (cases - undecided), or None when nothing was judged (module docs)."""
        return Fraction(self.violations, self.judged) if self.judged > 0 else None

    @property
    def failing(self) -> bool:
        """The status is "fail" or "error"."""
        return self.status in ("fail", "error")

    def known_findings(self) -> list[KnownFinding]:
        """The documented findings that explain violations of this row (an annotation only;
        :mod:`harness.known_findings`)."""
        return known_for(self.id, self.target)

    @classmethod
    def from_json(cls, data: Mapping[str, Any]) -> PropertyRow:
        """A row from its stored form; ``reason``, ``families``, ``counterexamples`` and
        ``metrics`` are empty when absent."""
        return cls(
            id=str(data["id"]),
            target=str(data["target"]),
            status=str(data["status"]),
            cases=int(data["cases"]),
            violations=int(data["violations"]),
            undecided=int(data["undecided"]),
            reason=data.get("reason"),
            families=list(data.get("families") or []),
            counterexamples=list(data.get("counterexamples") or []),
            metrics=dict(data.get("metrics") or {}),
        )


@dataclass
class Summary:
    """summary.json: the campaign's verdict and its rows.

    ``data`` is the file's content verbatim (the report embeds it unchanged).
    """

    targets: list[str]
    seed: int
    cases_per_property: int
    preset: str
    complete: bool
    verdict: str
    rows: list[PropertyRow]
    data: dict[str, Any] = field(repr=False, default_factory=dict)

    def row(self, prop: str, target: str) -> PropertyRow | None:
        """The row of ``prop`` on ``target``, or None."""
        for r in self.rows:
            if r.key == (prop, target):
                return r
        return None

    @classmethod
    def from_json(cls, data: Mapping[str, Any], where: str = _SUMMARY) -> Summary:
        """A summary from its stored form; ``where`` names it in errors."""
        version = data.get("format_version")
        if version != FORMAT_VERSION:
            raise ResultsError(
                f"{where} has format_version={version!r}; this robustray reads format "
                f"{FORMAT_VERSION}"
            )
        try:
            return cls(
                targets=list(data["targets"]),
                seed=int(data["seed"]),
                cases_per_property=int(data["cases_per_property"]),
                preset=str(data["preset"]),
                complete=bool(data["complete"]),
                verdict=str(data["verdict"]),
                rows=[PropertyRow.from_json(r) for r in data["properties"]],
                data=dict(data),
            )
        except (KeyError, TypeError, ValueError, AttributeError) as exc:
            raise ResultsError(
                f"{where} is not a robustray summary.json (missing or bad {exc})"
            ) from exc


def read_summary(root: str | os.PathLike[str]) -> Summary:
    """The summary.json of the results directory ``root``."""
    root = Path(root)
    path = root / _SUMMARY
    if not path.exists():
        raise ResultsError(
            f"{str(root)!r} has no summary.json; is it a robustray results directory "
            "(robustray campaign --out DIR)?"
        )
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise ResultsError(f"{str(path)!r} is not a robustray summary.json ({exc})") from exc
    if not isinstance(data, dict):
        raise ResultsError(f"{str(path)!r} is not a robustray summary.json (not an object)")
    return Summary.from_json(data, repr(str(path)))


@dataclass
class BatchRecord:
    """One line of results.jsonl: a finished batch (``kind`` "batch") or hunt ("hunt").

    ``n_cases`` is the number of cases the batch was asked for; ``outcome`` is the stored
    :class:`harness.properties.BatchOutcome` JSON, whose ``cases`` counts the cases that were
    checked (fewer when rays that crashed or hung the target were isolated). ``elapsed`` is the
    worker seconds the batch took (None for a hunt). ``data`` is the line's content verbatim.
    """

    kind: str
    key: str
    property: str
    target: str
    family: str
    precision: str
    n_cases: int
    outcome: dict[str, Any]
    elapsed: float | None
    data: dict[str, Any] = field(repr=False, default_factory=dict)

    # builtins.property: the field ``property`` above shadows the name in the class body.
    @builtins.property
    def cases(self) -> int:
        """Cases the batch checked."""
        return int(self.outcome["cases"])

    @builtins.property
    def violations(self) -> int:
        """Violations the batch found."""
        return int(self.outcome["violations"])

    @classmethod
    def from_json(cls, data: Mapping[str, Any]) -> BatchRecord:
        """The record of one results.jsonl line."""
        elapsed = data.get("elapsed")
        return cls(
            kind=str(data["kind"]),
            key=str(data["key"]),
            property=str(data["property"]),
            target=str(data["target"]),
            family=str(data["family"]),
            precision=str(data["precision"]),
            n_cases=int(data["n_cases"]),
            outcome=dict(data["outcome"]),
            elapsed=None if elapsed is None else float(elapsed),
            data=dict(data),
        )


def read_records(path: str | os.PathLike[str], *, repair: bool = False) -> list[BatchRecord]:
    """Every complete record of a results.jsonl file (or of the results directory ``path``),
    in file order, after the torn-line rule (module docs); [] when the file does not exist.

    With ``repair``, a torn last line is cut off the file (what the runner does before it
    appends again).
    """
    path = Path(path)
    if path.is_dir():
        path = path / _RESULTS
    if not path.exists():
        return []
    data = path.read_bytes()
    end = data.rfind(b"\n") + 1
    if repair and end < len(data):
        with open(path, "r+b") as f:
            f.truncate(end)
            f.flush()
            os.fsync(f.fileno())
    records = []
    for n, line in enumerate(data[:end].split(b"\n")[:-1], 1):
        try:
            records.append(BatchRecord.from_json(json.loads(line)))
        except (ValueError, KeyError, TypeError, AttributeError) as exc:
            raise ResultsError(
                f"{path} line {n} is not a robustray record ({exc}); the file was edited or damaged"
            ) from exc
    return records


def read_campaign(root: str | os.PathLike[str]) -> dict[str, Any]:
    """campaign.json of the results directory ``root``: ``spec`` (the
    :meth:`CampaignSpec.to_json` form) and ``environment``."""
    path = Path(root) / _CAMPAIGN
    if not path.exists():
        raise ResultsError(f"{str(Path(root))!r} has no campaign.json")
    data = read_json(path)
    if not isinstance(data, dict) or not isinstance(data.get("spec"), dict):
        raise ResultsError(f"{path} is not a campaign.json written by robustray")
    return data


@dataclass(frozen=True)
class PropertyInfo:
    """What the property catalogue says about one property.

    Attributes
    ----------
    id, claim : str
    level : str
        "reference" or "intersector" (docs/design.md section 5).
    runner_level : bool
        The runner reports it itself (``api.no_crash``, ``api.no_hang``).
    metric_only : bool
        It measures rather than claims: its counted events never fail a campaign.
    families : tuple[str, ...]
        Default case families.
    requires : tuple[str, ...]
        Target capabilities the check needs.
    precisions : tuple[str, ...]
    tolerances : dict or None
        The documented tolerances of an intersector-level property (their JSON form), None
        when the claim is judged exactly against the oracle.
    metrics : dict[str, str]
        Metric name -> description.
    """

    id: str
    claim: str
    level: str
    runner_level: bool = False
    metric_only: bool = False
    families: tuple[str, ...] = ()
    requires: tuple[str, ...] = ()
    precisions: tuple[str, ...] = ()
    tolerances: dict[str, Any] | None = None
    metrics: dict[str, str] = field(default_factory=dict)


def describe_properties() -> dict[str, PropertyInfo]:
    """Every property registered in this process, described, after loading the built-in
    catalogue.

    Plugins are not imported here: reading a results directory made elsewhere must not run its
    code, so a plugin's property is described only if this process imported the plugin. A
    catalogue module that fails to import does not stop a reader of stored data either: the
    properties registered without it are described.
    """
    from harness.catalogue import properties

    return properties(strict=False)
