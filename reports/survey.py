"""The survey report: one self-contained HTML page over a ``robustray survey`` results directory.

Built from what the run stored only (summary.json, throughput.json, same_answers.json,
counterexamples/), read through :func:`reports.data.load_report_data`, with the display rules
of docs/design.md section 8 (:func:`~reports.data.fmt_rate` never rounds a nonzero rate to 0).
It shows

- the leaderboard: per target its violations (defects) and convention events per property,
  apart; its throughput on the standard batch; the built-in engines that answer all of its
  compared counterexamples bit for bit the same way;
- accuracy against speed over all targets with the Pareto front
  (:func:`reports.charts.speed_chart`, the campaign report's chart);
- per target its violated properties, each with its worst counterexample (the violation of
  largest score, shrunk keeping it) and its first one, linked relative to the page;
- the "same answers as" matrix: targets against the built-in engines of same_answers.json;
- the stability sweeps stored in the directory (``robustray survey`` runs them): violation rate
  against each swept parameter, all targets on one chart per parameter, onsets marked
  (:func:`reports.charts.sweep_chart`, the campaign report's chart), and the onsets as a table.

The page is written like the campaign report (:mod:`reports.render`): jinja2 with
autoescaping on, ASCII with ``xmlcharrefreplace``, no network reference.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

from markupsafe import Markup

from harness.results import Summary, read_same_answers

from . import charts
from .data import ReportData, SpeedPoint, VerdictRow, load_report_data
from .render import page_template

__all__ = ["Defect", "LeaderRow", "SurveyData", "build_survey_html", "load_survey", "render_survey"]


@dataclass
class Defect:
    """One violated (property, target) row and the files that show it."""

    prop: str
    claim: str | None
    violations: int
    conventions: int
    rate: str
    status: str
    worst: str | None  # counterexample path, relative to the results directory
    worst_score: float | None
    first: str | None


@dataclass
class LeaderRow:
    """One target of the leaderboard."""

    target: str
    label: str
    contract: str
    version: dict[str, str]
    cells: dict[str, VerdictRow]  # property -> its row
    defects: int
    conventions: int
    cases: int
    speed: SpeedPoint | None
    same_as: list[str]  # built-in engines matching on all compared counterexamples
    same_text: str | None
    not_run: str | None  # why nothing ran (the target did not load), else None
    violated: list[Defect] = field(default_factory=list)


@dataclass
class SurveyData:
    """Everything the survey page shows."""

    report: ReportData
    properties: list[str]
    leaders: list[LeaderRow]
    builtins: list[str]  # the engines of the "same answers as" matrix
    matrix: dict[str, dict[str, tuple[int, int]]]  # target -> built-in -> (same, of)


def _leader(d: ReportData, t: str) -> LeaderRow:
    rows = {r.prop: r for r in d.rows if r.target == t}
    view = next((v for v in d.target_views if v.id == t), None)
    counted = [r for r in rows.values() if r.display != "measured"]
    not_run = None
    if rows and all(r.status in ("error", "skipped") and not r.cases for r in rows.values()):
        first = next(iter(rows.values()))
        not_run = (first.reason or "").strip().partition("\n")[0]
    violated = []
    for r in rows.values():
        if r.status not in ("fail", "error") or not r.cases:
            continue
        worst = r.worst.counterexample if r.worst is not None else None
        violated.append(
            Defect(
                prop=r.prop,
                claim=r.claim,
                violations=r.violations,
                conventions=r.conventions,
                rate=r.rate,
                status=r.display,
                worst=worst,
                worst_score=None if r.worst is None else r.worst.score,
                first=r.counterexamples[0] if r.counterexamples else None,
            )
        )
    speed = next((p for p in d.speed if p.target == t), None)
    return LeaderRow(
        target=t,
        label=d.label(t),
        contract=view.contract if view else "unknown",
        version=dict(view.version) if view else {},
        cells=rows,
        defects=sum(r.violations for r in counted),
        conventions=sum(r.conventions for r in rows.values()),
        cases=sum(r.cases - r.undecided for r in counted),
        speed=speed,
        same_as=[],
        same_text=view.same_answers if view else None,
        not_run=not_run,
        violated=sorted(violated, key=lambda v: v.prop),
    )


def load_survey(results_dir: str | os.PathLike[str]) -> SurveyData:
    """Read a survey's results directory into :class:`SurveyData`."""
    d = load_report_data(results_dir)
    builtins = list(read_same_answers(results_dir).get("builtins") or [])
    # Summed per target over its rows as summary.json stores them (what the campaign's
    # closing table says); an engine that could not run a case is not counted.
    summary = Summary.from_json(d.summary) if d.summary else None
    matrix = {
        t: {
            b: (c["same"], c["of"])
            for b, c in (summary.same_answers(t) if summary else {}).items()
            if c["of"]
        }
        for t in d.targets
    }
    leaders = [_leader(d, t) for t in d.targets]
    for lead in leaders:
        lead.same_as = [b for b, (s, n) in sorted(matrix[lead.target].items()) if n and s == n]
    props = [p for p in d.properties if any(p in lead.cells for lead in leaders)]
    return SurveyData(report=d, properties=props, leaders=leaders, builtins=builtins, matrix=matrix)


def build_survey_html(data: SurveyData, link_base: str = "") -> str:
    """The survey page (ASCII). ``link_base`` is the results directory as seen from where
    the page is written (counterexample links are ``link_base/counterexamples/...``)."""
    speed_svg = charts.speed_chart(data.report.speed)

    def link(rel: str | None) -> str | None:
        if rel is None:
            return None
        return f"{link_base.rstrip('/')}/{rel}" if link_base else rel

    html = page_template("survey.html").render(
        s=data,
        d=data.report,
        link=link,
        speed_svg=Markup(speed_svg) if speed_svg else None,
        sweep_svgs=[Markup(charts.sweep_chart(sw, i)) for i, sw in enumerate(data.report.sweeps)],
    )
    return html.encode("ascii", "xmlcharrefreplace").decode("ascii")


def render_survey(
    results_dir: str | os.PathLike[str], out_file: str | os.PathLike[str] | None = None
) -> Path:
    """Write the survey page of ``results_dir`` to ``out_file`` (default
    ``<dir>/survey.html``), replacing it atomically; return its path."""
    root = Path(results_dir)
    out = Path(out_file) if out_file is not None else root / "survey.html"
    out.parent.mkdir(parents=True, exist_ok=True)
    base = os.path.relpath(root.resolve(), out.parent.resolve())
    page = build_survey_html(load_survey(root), "" if base == "." else Path(base).as_posix())
    tmp = out.with_name(f".{out.name}.tmp-{os.getpid()}")
    tmp.write_text(page, encoding="ascii")
    os.replace(tmp, out)
    return out
