"""A results directory turned into plain dataclasses: the data of the report, before any HTML.

Everything here is *read* from what the runner stored (campaign.json, summary.json,
results.jsonl, counterexamples/, throughput.json, sweep.json); no verdict is recomputed. The
only arithmetic is display arithmetic (rates, shares of a histogram) and it follows the
display-honesty rules of docs/design.md section 8 (after coverage.py's
``Numbers.pc_covered_str``, whose rounding never produces 0 or 100):

- counts are printed as exact integers; a nonzero count is never printed as 0;
- a rate is printed with :func:`fmt_rate`, which never rounds a nonzero rate to "0" nor a
  rate below 1 to "100%";
- a ratio of error to bound is rounded *up* (:func:`fmt_up`), so a worst case above 1 never
  reads as 1;
- "held" is printed only when the stored status is pass and every case held (no violation,
  no undecided case, at least one case); a row with undecided cases and no violation reads
  "inconclusive", a metric-only row "measured";
- targets are shown by their label (name and parameters, never a file path), with their
  declared contract, versions, and the built-in targets that answer their counterexamples
  the same way.

Which metrics are bound-tightness metrics
-----------------------------------------
A metric is shown as "actual error over claimed bound" when its name or its description
(``Property.metrics``) says so: the name ends with ``ratio`` / ``over_bound`` /
``over_tolerance`` or contains ``/bound``, or the description contains ``over`` and
``bound`` (:func:`is_tightness_metric`). Its log2 histogram then reads directly: bins
``k < 0`` hold values below 1 (within the bound), bin ``k >= 0`` values of at least 1.
Other metrics are listed as measured quantities.
"""

from __future__ import annotations

import json
import math
import re
from dataclasses import dataclass, field
from decimal import ROUND_CEILING, Decimal
from fractions import Fraction
from pathlib import Path
from typing import Any

from harness.results import (
    KnownFinding,
    PropertyInfo,
    PropertyRow,
    Summary,
    WorstViolation,
    describe_properties,
    read_json,
    read_records,
    read_same_answers,
    read_summary,
    sweep_point_answered,
)
from robustray.errors import InvalidArgument

__all__ = [
    "FORMAT_VERSION",
    "CaseForm",
    "Counterexample",
    "MetricView",
    "ReportData",
    "SpeedPoint",
    "SweepView",
    "TargetView",
    "VerdictRow",
    "fmt_rate",
    "fmt_up",
    "is_tightness_metric",
    "load_report_data",
]

#: Version of the report's JSON twin (report.json) and of its embedded data island.
FORMAT_VERSION = 1

# Any dotted part of the name may carry the marker ("ratio.v4", "object_ratio.v3").
_TIGHT_NAME = re.compile(r"(ratio|over_bound|over_tolerance)(\.|$)|/bound")


def is_tightness_metric(name: str, description: str | None) -> bool:
    """Whether a metric is an actual-error / claimed-bound ratio (see module docs)."""
    if _TIGHT_NAME.search(name):
        return True
    d = (description or "").lower()
    return "bound" in d and "over" in d


def fmt_up(x: float | None, digits: int = 3) -> str:
    """``x`` with ``digits`` significant digits, rounded toward +infinity (never hides > 1)."""
    if x is None:
        return "n/a"
    if math.isnan(x):
        return "NaN"
    if math.isinf(x):
        return "inf" if x > 0 else "-inf"
    if x == 0:
        return "0"
    d = Decimal(x)  # exact
    one = Decimal(1)
    for n in range(digits, 18):
        q = one.scaleb(d.adjusted() - n + 1)
        r = d.quantize(q, rounding=ROUND_CEILING)
        # Near the bound, add digits until the shown value is on x's side of 1 and no more
        # than twice as far from it: 0.99999 must not read "1", 1.0000001 not "1.01".
        if (
            (d < one and r < one)
            or (d > one and r - one <= 2 * (d - one))
            or d == one
            or abs(d - one) > Decimal("0.5")
        ):
            break
    if abs(r) >= Decimal("1e6") or abs(r) < Decimal("1e-3"):
        return f"{r:.{n - 1}e}"
    return format(r.normalize(), "f")


def fmt_rate(violations: int, cases: int) -> str:
    """A violation rate as a percentage that never reads 0% (or 100%) unless it is."""
    if cases <= 0:
        return "n/a"
    if violations == 0:
        return "0%"
    if violations == cases:
        return "100%"
    pct = Fraction(100 * violations, cases)
    # Fixed notation with as few decimals as keep the shown value off 0 and 100; at least
    # two significant digits below 10%.
    for decimals in range(1, 16):
        text = f"{float(pct):.{decimals}f}"
        shown = Fraction(Decimal(text))
        if (
            shown != 0
            and shown != 100
            and (pct >= 10 or shown >= Fraction(1, 10 ** (decimals - 1)))
        ):
            return f"{text}%"
    return f"{float(pct):.3g}%"  # below 1e-13 %: scientific notation never reads as 0


@dataclass
class VerdictRow:
    """One (property, target) entry of summary.json, with its display text."""

    prop: str
    target: str
    status: str
    cases: int
    violations: int
    undecided: int
    reason: str | None
    families: list[str]
    counterexamples: list[str]
    claim: str | None
    level: str
    # The row's worst violation by the property's score (harness.results.WorstViolation).
    worst: WorstViolation | None = None
    # Documented findings that explain violations of this row (harness.known_findings): an
    # annotation only; status, counts and counterexamples are shown unchanged.
    known: list[KnownFinding] = field(default_factory=list)
    conventions: int = 0
    label: str = ""  # the target as shown (name and parameters)

    @property
    def display(self) -> str:
        """What the verdict cell says (see module docs: "held" only when every case held)."""
        if self.status == "fail":
            return "violated"
        if self.status == "error":
            return "error"
        if self.status == "skipped":
            return "skipped"
        if self.status == "inconclusive":
            return "inconclusive"
        if self.status == "measured" or self.violations:
            return "measured"  # a metric-only property: its events are counted, not claimed
        if self.cases == 0:
            return "no cases"
        if self.undecided:
            return "held where decided"
        return "held"

    @property
    def rate(self) -> str:
        """The row's violation rate (:attr:`harness.results.PropertyRow.rate`: over the
        cases the oracle decided), as :func:`fmt_rate` shows it."""
        return fmt_rate(self.violations, self.cases - self.undecided)


@dataclass
class MetricView:
    """One metric of one (property, target) row: distribution and worst case."""

    prop: str
    target: str
    name: str
    description: str | None
    tightness: bool
    count: int
    finite: int
    mean: float | None
    min: float | None
    max: float | None
    max_hex: str | None
    worst: str | None
    bins: list[tuple[int, int]]  # (k, count) for 2^k <= x < 2^(k+1), positive values
    neg: int
    zero: int
    nan: int
    pos_inf: int
    neg_inf: int

    @property
    def at_or_above_one(self) -> int:
        """Values >= 1 (bins k >= 0 and +inf): for a tightness metric, bound exceedances
        or exact equality; the worst case tells which."""
        return sum(c for k, c in self.bins if k >= 0) + self.pos_inf

    @property
    def exceeds(self) -> bool:
        """Whether the metric's maximum is past its bound (ratio scores: above 1)."""
        return self.max is not None and self.max > 1


@dataclass
class CaseForm:
    """One form of a counterexample's case (as generated, or shrunk) and what was answered."""

    name: str  # "original" or "shrunk"
    oracle_answer: Any
    target_answer: Any
    inputs: list[tuple[str, str, list[tuple[str, str]]]]  # (name, shape, [(hex, decimal)])
    case_json: str
    geometry: dict[str, Any] | None  # vertices, faces, origin, direction (float64 lists)
    # The calls the target received for this case: (method, [(origin, direction, tmax)]),
    # each component a (hex, decimal) pair, after every harness-side transform of the rays.
    rays: list[
        tuple[str, list[tuple[list[tuple[str, str]], list[tuple[str, str]], tuple[str, str]]]]
    ]
    score: float | None = None


@dataclass
class Counterexample:
    """One stored counterexample file, as the report shows it.

    ``role`` is "first" (the first violation of a task, shrunk to a simple case), "worst" (a
    row's worst violation by the property's score, shrunk keeping it), "hunt" or "crash".
    ``forms`` holds the case as generated and, when it was shrunk, the shrunk case, side by
    side; the fields from ``oracle_answer`` to ``geometry`` describe the stored (shrunk)
    case. ``also_worst`` marks a first counterexample that is its row's worst too (its
    shrinking kept the worst violation's score).
    """

    path: str
    prop: str
    claim: str | None
    target: str
    family: str
    precision: str
    params: dict[str, Any]
    shrunk: bool
    still_violates: bool | None
    replay: str
    oracle_answer: Any
    target_answer: Any
    inputs: list[tuple[str, str, list[tuple[str, str]]]]  # (name, shape, [(hex, decimal)])
    case_json: str
    geometry: dict[str, Any] | None  # vertices, faces, origin, direction (float64 lists)
    role: str = "first"
    score_description: str | None = None
    also_worst: bool = False
    forms: list[CaseForm] = field(default_factory=list)
    # The shrink stopped at its share of the shrink budget: simpler, not necessarily simplest.
    shrunk_partially: bool = False

    @property
    def replay_original(self) -> str:
        """The command that replays the case as generated."""
        return f"{self.replay} --original"

    @property
    def score(self) -> float | None:
        """The stored case's score (the shrunk one's when it was shrunk)."""
        return self.forms[-1].score if self.forms else None

    # Built-in target -> whether it gave the same answers on this case (None: it could not
    # run it), from same_answers.json.
    same_as: dict[str, bool | None] = field(default_factory=dict)
    label: str = ""  # the target as shown


@dataclass
class SpeedPoint:
    """A target's measured speed and its violation rate (intersector-level claims)."""

    target: str
    rays_per_second: float | None
    measured_at: str | None
    rays: int | None
    error: str | None
    cases: int
    violations: int
    by_family: dict[str, tuple[int, int]]  # family -> (violations, cases)
    pareto: bool = False
    label: str = ""  # the target as shown (name and parameters); the id when empty

    @property
    def rate(self) -> float | None:
        """Violations per case, or None without cases."""
        return self.violations / self.cases if self.cases else None


@dataclass
class SweepView:
    """One stored sweep (one parameter): its curves and onsets."""

    param: str
    label: str
    family: str
    start: float
    stop: float
    cases_per_point: int
    wall_seconds: float
    started_at: str
    curves: list[dict[str, Any]]


@dataclass
class TargetView:
    """A target as the report shows it: label, declared contract, versions, parameters and
    the built-in targets that answer its counterexamples the same way."""

    id: str
    label: str
    contract: str
    version: dict[str, str]
    parameters: dict[str, Any]
    same_answers: str | None


@dataclass
class ReportData:
    """Everything the report shows."""

    root: str
    summary: dict[str, Any] | None
    campaign: dict[str, Any] | None
    rows: list[VerdictRow]
    properties: list[str]
    targets: list[str]
    counterexamples: list[Counterexample]
    metrics: list[MetricView]
    speed: list[SpeedPoint]
    throughput: dict[str, Any] | None
    sweeps: list[SweepView]
    environments: dict[str, Any] = field(default_factory=dict)  # where recorded -> record
    warnings: list[str] = field(default_factory=list)
    target_views: list[TargetView] = field(default_factory=list)
    labels: dict[str, str] = field(default_factory=dict)  # target id -> label

    def label(self, target: str) -> str:
        """What a target is shown as (its id when the run recorded no label)."""
        return self.labels.get(target, target)

    def row(self, prop: str, target: str) -> VerdictRow | None:
        """The verdict row of ``prop`` on ``target``, or None."""
        for r in self.rows:
            if r.prop == prop and r.target == target:
                return r
        return None


def _level(info: PropertyInfo | None) -> str:
    if info is None:
        return "unknown"
    if info.runner_level:
        return "runner"
    if info.metric_only:
        return "metric"
    return info.level


def _inputs(case: dict[str, Any]) -> list[tuple[str, str, list[tuple[str, str]]]]:
    arrays = case.get("arrays") if isinstance(case, dict) else None
    if not isinstance(arrays, dict):
        return []
    out = []
    for name, a in arrays.items():
        if not isinstance(a, dict):
            continue
        shape = "x".join(str(s) for s in a.get("shape", []))
        if "hex" in a:
            vals = list(zip(a["hex"], a.get("decimal", a["hex"]), strict=False))
        else:
            vals = [(str(v), str(v)) for v in a.get("values", [])]
        out.append((str(name), shape, [(str(h), str(d)) for h, d in vals]))
    return out


def _geometry(case: dict[str, Any]) -> dict[str, Any] | None:
    """Vertices, faces and the ray of a one-ray scene case (for the picture), else None."""
    try:
        arr = case["arrays"]
        v = [float.fromhex(h) for h in arr["vertices"]["hex"]]
        o = [float.fromhex(h) for h in arr["origins"]["hex"]]
        d = [float.fromhex(h) for h in arr["directions"]["hex"]]
        faces = arr["faces"]["values"]
        if arr["vertices"]["shape"][0] != 1 or len(o) != 3 or len(d) != 3:
            return None
    except (KeyError, TypeError, ValueError, IndexError):
        return None
    verts = [v[i : i + 3] for i in range(0, len(v), 3)]
    tris = [faces[i : i + 3] for i in range(0, len(faces), 3)]
    if not all(math.isfinite(x) for x in [*v, *o, *d]) or not any(d):
        return None
    return {"vertices": verts, "faces": tris, "origin": o, "direction": d}


def _pair(h: Any) -> tuple[str, str]:
    """A stored hex float with its decimal (the text itself when it is not a hex float)."""
    try:
        return (str(h), repr(float.fromhex(h)))
    except (TypeError, ValueError):
        return (str(h), str(h))


def _rays(calls: Any) -> list:
    """The calls a target received (harness.campaign.worker), as (method, rays) pairs."""
    out = []
    for c in calls if isinstance(calls, list) else []:
        try:
            o, d, t = (c[k]["hex"] for k in ("origins", "directions", "tmax"))
            rays = [
                (
                    [_pair(x) for x in o[3 * i : 3 * i + 3]],
                    [_pair(x) for x in d[3 * i : 3 * i + 3]],
                    _pair(t[i]),
                )
                for i in range(len(t))
            ]
        except (KeyError, TypeError, IndexError):
            continue
        out.append((str(c.get("method")), rays))
    return out


def _score(text: Any) -> float | None:
    try:
        return float.fromhex(text)
    except (TypeError, ValueError):
        return None


def _forms(cx: dict[str, Any]) -> list[CaseForm]:
    """The case as generated and, when it was shrunk, the shrunk case (module docs)."""
    shrunk = CaseForm(
        name="shrunk",
        oracle_answer=cx.get("oracle_answer"),
        target_answer=cx.get("target_answer"),
        inputs=_inputs(cx.get("case", {})),
        case_json=json.dumps(cx.get("case", {}), indent=1, sort_keys=True),
        geometry=_geometry(cx.get("case", {})),
        rays=_rays(cx.get("target_rays")),
        score=_score(cx.get("score")),
    )
    original = cx.get("original")
    if not cx.get("shrunk"):
        shrunk.name = "original"
        return [shrunk]
    if not isinstance(original, dict):
        return [shrunk]  # a file that stored no answers for the case as generated
    case = cx.get("original_case", {})
    first = CaseForm(
        name="original",
        oracle_answer=original.get("oracle_answer"),
        target_answer=original.get("target_answer"),
        inputs=_inputs(case),
        case_json=json.dumps(case, indent=1, sort_keys=True),
        geometry=_geometry(case),
        rays=_rays(original.get("target_rays")),
        score=_score(cx.get("original_score")),
    )
    return [first, shrunk]


def _counterexample(root: Path, rel: str) -> Counterexample | None:
    p = root / rel
    if not p.exists():
        return None
    cx = read_json(p)
    case = cx.get("case", {})
    return Counterexample(
        path=rel,
        prop=str(cx.get("property")),
        claim=cx.get("claim"),
        target=str(cx.get("target")),
        family=str(cx.get("family")),
        precision=str(cx.get("precision")),
        params=cx.get("params") or {},
        shrunk=bool(cx.get("shrunk")),
        shrunk_partially=bool(cx.get("shrunk_partially")),
        still_violates=cx.get("still_violates"),
        replay=str(cx.get("replay", f"robustray replay {p}")),
        oracle_answer=cx.get("oracle_answer"),
        target_answer=cx.get("target_answer"),
        inputs=_inputs(case),
        case_json=json.dumps(case, indent=1, sort_keys=True),
        geometry=_geometry(case),
        role=str(cx.get("role", "first")),
        score_description=cx.get("score_description"),
        forms=_forms(cx),
    )


def _metric_views(rows: list[PropertyRow], infos: dict[str, PropertyInfo]) -> list[MetricView]:
    out = []
    for r in rows:
        info = infos.get(r.id)
        descs = info.metrics if info is not None else {}
        for name, m in sorted(r.metrics.items()):
            h = m["histogram"]
            mx = None if m.get("max_hex") is None else float.fromhex(m["max_hex"])
            mn = None if m.get("min_hex") is None else float.fromhex(m["min_hex"])
            out.append(
                MetricView(
                    prop=r.id,
                    target=r.target,
                    name=name,
                    description=descs.get(name),
                    tightness=is_tightness_metric(name, descs.get(name)),
                    count=int(m["count"]),
                    finite=int(m["count"]) - int(h["nan"]) - int(h["pos_inf"]) - int(h["neg_inf"]),
                    mean=m.get("mean"),
                    min=mn,
                    max=mx,
                    max_hex=m.get("max_hex"),
                    worst=m.get("worst"),
                    bins=sorted((int(k), int(c)) for k, c in h["log2_bins_pos"].items()),
                    neg=sum(int(c) for c in h["log2_bins_neg"].values()),
                    zero=int(h["zero"]),
                    nan=int(h["nan"]),
                    pos_inf=int(h["pos_inf"]),
                    neg_inf=int(h["neg_inf"]),
                )
            )
    return out


def _pareto(points: list[SpeedPoint]) -> None:
    """Mark the points no other point beats on both speed (higher) and rate (lower)."""
    ok = [p for p in points if p.rays_per_second is not None and p.rate is not None]
    for p in ok:
        p.pareto = not any(
            q is not p
            and q.rays_per_second >= p.rays_per_second
            and q.rate <= p.rate
            and (q.rays_per_second > p.rays_per_second or q.rate < p.rate)
            for q in ok
        )


def _speed(
    root: Path,
    summary: Summary | None,
    throughput: dict[str, Any] | None,
    infos: dict[str, PropertyInfo],
) -> list[SpeedPoint]:
    targets = list(summary.targets) if summary else []
    for t in (throughput or {}).get("targets", {}):
        if t not in targets:
            targets.append(t)
    counted: dict[str, dict[str, list[int]]] = {t: {} for t in targets}
    metric_only = _metric_only_ids(summary)
    for rec in read_records(root):
        if rec.kind != "batch" or rec.target not in counted:
            continue
        if _level(infos.get(rec.property)) not in ("intersector", "unknown"):
            continue
        if rec.property in metric_only:
            continue
        fam = counted[rec.target].setdefault(rec.family, [0, 0])
        fam[0] += rec.violations
        fam[1] += rec.cases
    points = []
    for t in targets:
        tp = (throughput or {}).get("targets", {}).get(t, {})
        fams = {f: (v, n) for f, (v, n) in sorted(counted[t].items())}
        points.append(
            SpeedPoint(
                target=t,
                rays_per_second=tp.get("rays_per_second") if tp.get("ok") else None,
                measured_at=tp.get("measured_at"),
                rays=tp.get("rays"),
                error=None if not tp else tp.get("error"),
                cases=sum(n for _, n in fams.values()),
                violations=sum(v for v, _ in fams.values()),
                by_family=fams,
            )
        )
    _pareto(points)
    return points


def _metric_only_ids(summary: Summary | None) -> set[str]:
    """Metric-only properties: rows stored as "measured" (or, in summaries written before that
    status, as pass while events were counted)."""
    if not summary:
        return set()
    return {
        r.id
        for r in summary.rows
        if r.status == "measured" or (r.status == "pass" and r.violations)
    }


def _optional(path: Path) -> Any:
    return read_json(path) if path.exists() else None


def load_report_data(results_dir: str | Path) -> ReportData:
    """Read ``results_dir`` (a campaign or sweep results directory) into :class:`ReportData`."""
    root = Path(results_dir)
    if not root.is_dir():
        raise InvalidArgument(f"results_dir={str(root)!r} is not a directory")
    summary = read_summary(root) if (root / "summary.json").exists() else None
    campaign = _optional(root / "campaign.json")
    throughput = _optional(root / "throughput.json")
    sweep = _optional(root / "sweep.json")
    if summary is None and sweep is None:
        raise InvalidArgument(
            f"results_dir={str(root)!r} holds neither summary.json nor sweep.json; run "
            "`robustray campaign --out DIR` or `robustray sweep --out DIR` first"
        )
    infos = describe_properties()
    warnings = []
    rows: list[VerdictRow] = []
    cxs: list[Counterexample] = []
    labels = summary.labels() if summary is not None else {}
    same = read_same_answers(root).get("counterexamples", {})
    if summary is not None:
        if not summary.complete:
            warnings.append(
                "The campaign is incomplete: its time budget ran out before every "
                "batch ran. Counts cover the batches that ran."
            )
        claims: dict[str, str] = {}
        for r in summary.rows:
            worst = None if r.worst is None else r.worst.counterexample
            for rel in dict.fromkeys([*r.counterexamples, *([worst] if worst else [])]):
                cx = _counterexample(root, rel)
                if cx is None:
                    warnings.append(f"{rel} is listed in summary.json but missing")
                    continue
                cx.also_worst = rel == worst and cx.role != "worst"
                cx.same_as = dict((same.get(rel) or {}).get("same_as") or {})
                cx.label = labels.get(cx.target, cx.target)
                cxs.append(cx)
                if cx.claim:
                    claims[cx.prop] = cx.claim
        for r in summary.rows:
            info = infos.get(r.id)
            rows.append(
                VerdictRow(
                    prop=r.id,
                    target=r.target,
                    status=r.status,
                    cases=r.cases,
                    violations=r.violations,
                    undecided=r.undecided,
                    reason=r.reason,
                    families=list(r.families),
                    counterexamples=list(r.counterexamples),
                    claim=(info.claim if info is not None else None) or claims.get(r.id),
                    level=_level(info),
                    known=r.known_findings() if r.violations else [],
                    worst=r.worst,
                    conventions=r.conventions,
                    label=labels.get(r.target, r.target),
                )
            )
    props = list(dict.fromkeys(r.prop for r in rows))
    targets = list(summary.targets) if summary else list(sweep["sweeps"].values())[0]["targets"]
    sweeps = []
    for entry in (sweep or {}).get("sweeps", {}).values():
        sweeps.append(
            SweepView(
                param=entry["param"],
                label=entry["label"],
                family=entry["family"],
                start=entry["from"],
                stop=entry["to"],
                cases_per_point=entry["cases_per_point"],
                wall_seconds=entry["wall_seconds"],
                started_at=entry["started_at"],
                # Points that errored or checked no case give no reading: counted from the
                # points themselves, so that a sweep stored before its onset counted them
                # shows them too.
                curves=[
                    {
                        **c,
                        "unanswered": sum(1 for p in c["points"] if not sweep_point_answered(p)),
                    }
                    for c in entry["curves"]
                ],
            )
        )
    views = []
    if summary is not None:
        for t in summary.targets:
            rec = summary.target_info.get(t)
            views.append(
                TargetView(
                    id=t,
                    label=labels.get(t, t),
                    contract=rec.contract_text() if rec else "unknown (the target did not load)",
                    version=dict(rec.version) if rec else {},
                    parameters=dict(rec.parameters) if rec else {},
                    same_answers=summary.same_answers_text(t),
                )
            )
    speed = _speed(root, summary, throughput, infos)
    for p in speed:
        p.label = labels.get(p.target, p.target)
    if throughput is None:
        warnings.append(
            "No throughput was measured for this directory, so the accuracy "
            "against speed chart has no speed axis; run `robustray report "
            "--measure-throughput DIR` (or `robustray sweep --out DIR`) to "
            "measure and store it."
        )
    return ReportData(
        root=str(root),
        summary=summary.data if summary else None,
        campaign=campaign,
        rows=rows,
        properties=props,
        targets=targets,
        counterexamples=cxs,
        metrics=_metric_views(summary.rows if summary else [], infos),
        speed=speed,
        throughput=throughput,
        sweeps=sweeps,
        environments={
            k: v
            for k, v in (
                ("campaign", (campaign or {}).get("environment")),
                ("throughput measurement", (throughput or {}).get("environment")),
                ("sweeps", (sweep or {}).get("environment")),
            )
            if v
        },
        warnings=warnings,
        target_views=views,
        labels=labels,
    )
