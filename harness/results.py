"""The results model: the one reader of a results directory (docs/design.md section 7).

Every consumer of stored results reads them here: the runner when it resumes
(:mod:`harness.campaign.store`), the campaign's closing table, ``robustray compare``,
``robustray verify`` and the pytest plugin (:mod:`harness.verify`), the known-findings labels
and the report. ``reports`` imports this module and nothing else of the harness, so what the
report needs to know about a property (its claim, level and metric descriptions) and the
documented findings that explain a row reach it from here too.

Types
-----
:class:`Summary` (summary.json) holds one :class:`PropertyRow` per (property, target), with its
first counterexamples and its :class:`WorstViolation`, and a :class:`TargetRecord` per loaded
target (its name, contract, parameters and versions);
:class:`BatchRecord` is one line of results.jsonl; :class:`PropertyInfo` describes a
registered property; :class:`KnownFinding` (from :mod:`harness.known_findings`) is what
:meth:`PropertyRow.known_findings` returns.

Rate
----
A row's violation rate is defined here once, as :attr:`PropertyRow.rate`::

    rate = violations / (cases - undecided)

the share of violating cases among the cases the oracle decided. Undecided cases are counted,
never guessed (docs/design.md section 3), so they are neither violations nor passes (a row
with some is "inconclusive" unless it failed). Convention events (``conventions``: what the
target's declared contract allows and the default contract does not) are not violations
either; :meth:`PropertyRow.breakdown` says how much of a row is which. The rate is None when
nothing was judged: a row with no cases (skipped, or stopped by the time budget) or whose
every case was undecided. It is an exact :class:`fractions.Fraction`; ``float(rate)`` is its
correctly rounded value.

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
import math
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
    "SAME_ANSWERS",
    "Summary",
    "TargetRecord",
    "WorstViolation",
    "describe_properties",
    "distinct_labels",
    "read_campaign",
    "read_json",
    "read_records",
    "read_same_answers",
    "read_summary",
    "sweep_point_answered",
]

#: The format version of summary.json, results.jsonl records, campaign.json and
#: counterexample files that this module reads and the runner writes.
FORMAT_VERSION = 1

#: The file of a results directory that holds the built-in targets' answers to every stored
#: counterexample (:mod:`harness.campaign.sameanswers`).
SAME_ANSWERS = "same_answers.json"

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


@dataclass(frozen=True)
class WorstViolation:
    """A row's worst violation by the property's score (docs/design.md section 7.2).

    ``score`` is the original case's score (the property's ``score_description`` says what it
    measures; larger is worse); ``family``, ``precision``, ``batch`` and ``index`` locate the
    case, and ``counterexample`` is the file holding it, shrunk with its score kept (None when
    the file is missing).
    """

    score: float
    family: str
    precision: str
    batch: int
    index: int
    counterexample: str | None

    def to_json(self) -> dict[str, Any]:
        """The stored form (summary.json's ``worst``): the score exact, its decimal beside."""
        return {
            "counterexample": self.counterexample,
            "score": float.hex(self.score),
            "score_decimal": self.score if math.isfinite(self.score) else repr(self.score),
            "family": self.family,
            "precision": self.precision,
            "batch": self.batch,
            "index": self.index,
        }

    @classmethod
    def from_json(cls, data: Mapping[str, Any] | None) -> WorstViolation | None:
        """The stored worst violation; None when the row has none."""
        if data is None:
            return None
        return cls(
            score=float.fromhex(str(data["score"])),
            family=str(data["family"]),
            precision=str(data["precision"]),
            batch=int(data["batch"]),
            index=int(data["index"]),
            counterexample=data.get("counterexample"),
        )


@dataclass
class PropertyRow:
    """One (property, target) entry of summary.json.

    ``status`` is the runner's: "pass", "fail", "error", "skipped", "inconclusive" (undecided
    cases and no violation) or "measured" (a metric-only property; its ``violations`` count
    the events it measures); the rules are in :mod:`harness.campaign.summary`.
    ``conventions`` counts convention events, never violations. ``same_answers`` maps a
    built-in target to ``{"same": k, "of": n}``: it gave bit for bit the row target's answers
    on k of the n counterexamples compared. ``metrics`` maps a metric name to its stored JSON
    form (:meth:`harness.properties.Metric.to_json`).
    ``counterexamples`` are the first counterexamples of the row's tasks; ``worst`` is its
    worst violation, or None.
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
    worst: WorstViolation | None = None
    conventions: int = 0
    same_answers: dict[str, dict[str, int]] = field(default_factory=dict)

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

    @property
    def passed(self) -> bool:
        """The status is "pass" (an inconclusive or measured row has not passed)."""
        return self.status == "pass"

    def same_as(self) -> list[str]:
        """The built-in targets that gave the same answers on every counterexample of this
        row that was compared (at least one)."""
        return [b for b, c in self.same_answers.items() if c["of"] and c["same"] == c["of"]]

    def breakdown(self) -> str:
        """How much of the row is defect and how much convention, e.g. ``"3 defects, 120
        convention events"`` (the counts stored; no rounding)."""
        parts = [f"{self.violations} defect{'s' if self.violations != 1 else ''}"]
        if self.conventions:
            s = "s" if self.conventions != 1 else ""
            parts.append(f"{self.conventions} convention event{s}")
        if self.undecided:
            parts.append(f"{self.undecided} undecided")
        return ", ".join(parts)

    def known_findings(self) -> list[KnownFinding]:
        """The documented findings that explain violations of this row (an annotation only;
        :mod:`harness.known_findings`): those of its target if built in, and those of every
        built-in target that gave the same answers on all of its counterexamples."""
        return known_for(self.id, self.target, like=self.same_as())

    @classmethod
    def from_json(cls, data: Mapping[str, Any]) -> PropertyRow:
        """A row from its stored form; ``reason``, ``families``, ``counterexamples``,
        ``metrics`` and ``worst`` are empty when absent."""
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
            worst=WorstViolation.from_json(data.get("worst")),
            conventions=int(data.get("conventions") or 0),
            same_answers={
                str(k): {"same": int(v["same"]), "of": int(v["of"])}
                for k, v in (data.get("same_answers") or {}).items()
            },
        )


def _spec_label(spec: str) -> str:
    """A target's label when no record of it was stored: the factory's attribute or the
    library's file name rather than a file path (``dir/t.py:factory?x=1`` -> ``factory?x=1``)."""
    base, sep, query = spec.partition("?")
    if base.startswith("c:"):
        short = Path(base[2:]).name
    else:
        location, colon, attr = base.rpartition(":")
        short = attr if colon and ("/" in location or location.endswith(".py")) else base
    return f"{short}?{query}" if sep else short


def distinct_labels(labels: Mapping[str, str]) -> dict[str, str]:
    """``labels`` (target id -> label) with every label that two ids share followed by the
    id's file name (``factory (target.py)``), so that no two targets read alike."""
    counts: dict[str, int] = {}
    for label in labels.values():
        counts[label] = counts.get(label, 0) + 1
    out = dict(labels)
    for t, label in labels.items():
        if counts[label] > 1:
            base = t.partition("?")[0]
            where = Path(base.removeprefix("c:").rpartition(":")[0] or base).name
            out[t] = f"{label} ({where or t})"
    return out


@dataclass(frozen=True)
class TargetRecord:
    """What summary.json keeps of a loaded target (:meth:`harness.targets.TargetInfo.to_json`).

    ``label`` is what tables show: its name with its parameters, never a file path.
    ``contract`` holds the effective contract's terms (docs/design.md section 6.6).
    """

    id: str
    name: str
    label: str
    kind: str | None = None
    contract: dict[str, str] = field(default_factory=dict)
    version: dict[str, str] = field(default_factory=dict)
    parameters: dict[str, Any] = field(default_factory=dict)

    def contract_text(self) -> str:
        """The terms that differ from the default contract, e.g. ``"t_min=closed"``, or
        ``"default"``."""
        default = {"t_min": "open", "tmax": "native", "nonfinite": "miss"}
        diff = [
            f"{k}={self.contract[k]}"
            for k in default
            if self.contract.get(k, default[k]) != default[k]
        ]
        return ", ".join(diff) or "default"

    @classmethod
    def from_json(cls, target: str, data: Mapping[str, Any]) -> TargetRecord:
        """The record summary.json keeps of ``target``."""
        name = str(data.get("name") or _spec_label(target))
        return cls(
            id=target,
            name=name,
            label=str(data.get("label") or name),
            kind=data.get("kind"),
            contract=dict(data.get("contract") or {}),
            version={str(k): str(v) for k, v in (data.get("version") or {}).items()},
            parameters=dict(data.get("parameters") or {}),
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
    target_info: dict[str, TargetRecord] = field(default_factory=dict)

    def row(self, prop: str, target: str) -> PropertyRow | None:
        """The row of ``prop`` on ``target``, or None."""
        for r in self.rows:
            if r.key == (prop, target):
                return r
        return None

    def labels(self) -> dict[str, str]:
        """Target id -> what tables show: the target's label (name and parameters), made
        unique within the run (:func:`distinct_labels`)."""
        return distinct_labels(
            {
                t: (self.target_info[t].label if t in self.target_info else _spec_label(t))
                for t in self.targets
            }
        )

    def label(self, target: str) -> str:
        """:meth:`labels` of one target id (its spec-derived label if not in the run)."""
        return self.labels().get(target) or _spec_label(target)

    def same_answers_text(self, target: str) -> str | None:
        """E.g. ``"same answers as embree-fast on all 3 counterexamples"`` (built-in targets
        with the same counts together; ``"on 2 of 3"`` when not all), None when no built-in
        target gave the same answers on any of the target's counterexamples."""
        groups: dict[tuple[int, int], list[str]] = {}
        for b, c in sorted(self.same_answers(target).items()):
            if c["same"]:
                groups.setdefault((c["same"], c["of"]), []).append(b)
        if not groups:
            return None
        parts = []
        for (same, of), names in sorted(groups.items(), key=lambda kv: (-kv[0][0], kv[1])):
            noun = "counterexample" if of == 1 else "counterexamples"
            count = f"all {of} {noun}" if same == of else f"{same} of {of} {noun}"
            parts.append(f"{', '.join(names)} on {count}")
        return "same answers as " + "; as ".join(parts)

    def same_answers(self, target: str) -> dict[str, dict[str, int]]:
        """Per built-in target, summed over the target's rows: on how many of its
        counterexamples it gave the same answers, of how many compared."""
        out: dict[str, dict[str, int]] = {}
        for r in self.rows:
            if r.target != target:
                continue
            for b, c in r.same_answers.items():
                total = out.setdefault(b, {"same": 0, "of": 0})
                total["same"] += c["same"]
                total["of"] += c["of"]
        return out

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
                target_info={
                    str(t): TargetRecord.from_json(str(t), d)
                    for t, d in (data.get("target_info") or {}).items()
                },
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


def sweep_point_answered(point: Mapping[str, Any]) -> bool:
    """Whether a point of a sweep curve (sweep.json) gives a reading: it checked some case
    and no error stopped it. Onsets walk only such points; the others are counted beside
    the onset, never read as passes."""
    return bool(point["cases"]) and not point["errors"]


def read_same_answers(root: str | os.PathLike[str]) -> dict[str, Any]:
    """same_answers.json of the results directory ``root`` (the built-in targets' answers to
    every stored counterexample, :mod:`harness.campaign.sameanswers`); {} when absent."""
    path = Path(root) / SAME_ANSWERS
    if not path.exists():
        return {}
    data = read_json(path)
    if not isinstance(data, dict) or not isinstance(data.get("counterexamples", {}), dict):
        raise ResultsError(f"{path} is not a same_answers.json written by robustray")
    return data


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
    case_group : str or None
        The case group whose batches it shares and with which it is checked (docs/design.md
        section 7.1), or None.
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
    case_group: str | None = None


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
