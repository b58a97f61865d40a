"""Survey the built-in targets: one campaign of the intersector-level suite over all of them.

One home for ``robustray survey`` (docs/design.md section 7.4). :func:`survey` runs the
properties of verify's suite (:func:`harness.verify.verify_properties`) on every target it is
given, with one seed and each property's default families, as ONE campaign: every target
meets the same cases, the results directory resumes like any campaign's, the built-in targets
answer every counterexample again (``same_answers.json``: which engine a library's answers
match) and each target's throughput is measured on the standard batch
(:mod:`harness.campaign.throughput`). The report (:mod:`reports.survey`) is built from that
directory alone.

``all`` is every built-in target (:data:`harness.targets.BUILTIN_TARGETS`) but ``exact``:
that target answers with the oracle's own exact arithmetic, so the survey would only compare
the oracle with itself, at milliseconds per ray. A built-in whose library is not installed
stays in the run: the runner records it as unusable with the reason (the extra to install),
and the report lists it apart, so a survey of this machine says what it could not measure.

With ``sweeps`` the survey also runs the stability sweeps (:mod:`harness.campaign.sweep`:
grazing angle, distance from the origin, triangle size) on every target that loaded, into
the same directory's ``sweep.json``, so the report charts all targets on one chart per
parameter with each onset marked. A sweep already stored there is kept, as a campaign keeps
its finished batches: re-running the survey resumes with the sweeps it lacks.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from harness.campaign import CampaignResult, CampaignSpec, run_campaign
from harness.campaign.spec import cpu_count
from harness.campaign.sweep import SWEEP_PARAMS, run_sweep
from harness.results import Summary, read_json
from harness.tables import text_table
from harness.targets import BUILTIN_TARGETS, canonical_spec, parse_spec
from harness.verify import DEFAULT_CASES, MAX_BATCH, verify_properties
from robustray.errors import InvalidArgument, describe

__all__ = [
    "DEFAULT_SHRINK_TIME",
    "DEFAULT_SWEEP_CASES",
    "SURVEY_ALL",
    "SurveyResult",
    "leaderboard_table",
    "survey",
    "survey_targets",
    "sweep_params",
]

#: The targets ``--targets all`` stands for (module docs: every built-in but ``exact``).
SURVEY_ALL: tuple[str, ...] = tuple(t for t in BUILTIN_TARGETS if t != "exact")
#: Seconds to shrink each counterexample. A survey stores a first and a worst counterexample
#: for every failing task of a dozen targets; verify's 10 s each would outlast the cases.
DEFAULT_SHRINK_TIME = 2.0
#: Cases per point of a survey's stability sweep (``robustray sweep``'s own default is 2000:
#: a survey sweeps every target). At 200 the three sweeps of the eighteen built-ins took
#: 127 s on two idle cores (docs/benchmarks.md) and still bracket each onset.
DEFAULT_SWEEP_CASES = 200


def sweep_params(names: Iterable[str]) -> tuple[str, ...]:
    """The sweep parameters ``names`` stands for (``all``: every one), checked."""
    out: list[str] = []
    for name in names:
        if name == "all":
            out.extend(SWEEP_PARAMS)
        elif name in SWEEP_PARAMS:
            out.append(name)
        else:
            raise InvalidArgument(
                f"sweeps={name!r} must be 'all' or one of {', '.join(SWEEP_PARAMS)}"
            )
    return tuple(dict.fromkeys(out))


def survey_targets(names: Iterable[str]) -> tuple[str, ...]:
    """The target ids a survey runs: ``names`` with ``all`` expanded to :data:`SURVEY_ALL`
    and each name canonical (:func:`harness.targets.canonical_spec`), duplicates dropped;
    ``all`` when ``names`` is empty."""
    names = list(names) or ["all"]
    out: list[str] = []
    for name in names:
        if not isinstance(name, str) or not name:
            raise InvalidArgument(
                f"targets={describe(name)}: each target must be 'all' or a target spec"
            )
        if name == "all":
            out.extend(SURVEY_ALL)
            continue
        # A spec that names no target at all is a usage error, found before anything runs;
        # a well-formed one whose library is missing is the survey's "not run" row.
        parse_spec(name)
        out.append(canonical_spec(name))
    return tuple(dict.fromkeys(out))


@dataclass
class SurveyResult:
    """One survey run: the campaign it ran (results directory, summary, unusable targets)."""

    campaign: CampaignResult

    @property
    def root(self) -> Path:
        """The survey's results directory."""
        return self.campaign.root

    @property
    def summary(self) -> Summary:
        """The survey's summary.json, read through the results model."""
        return Summary.from_json(self.campaign.summary)

    @property
    def unusable(self) -> dict[str, str]:
        """Target -> why it could not be used (a library not installed, ...)."""
        return self.campaign.unusable


def survey(
    out: str | Path,
    *,
    targets: Iterable[str] = ("all",),
    cases: int = DEFAULT_CASES,
    seed: int = 0,
    workers: int | None = None,
    batch_timeout: float = 120.0,
    shrink_time: float = DEFAULT_SHRINK_TIME,
    shrink_budget: float | None = None,
    time_budget: float | None = None,
    measure: bool = True,
    sweeps: Iterable[str] = (),
    sweep_cases: int = DEFAULT_SWEEP_CASES,
    log: Callable[[str], None] | None = None,
) -> SurveyResult:
    """Run (or resume) the survey of ``targets`` into ``out``; see the module docs.

    ``cases`` per property and target, in batches of at most verify's
    :data:`~harness.verify.MAX_BATCH`; each counterexample is shrunk for at most
    ``shrink_time`` seconds within ``shrink_budget`` for the whole phase (None: the standard
    preset's). ``measure=False`` leaves the throughput measurement
    to the caller (``result.campaign.measure_throughput()``). ``sweeps`` names the sweep
    parameters to run (``all``: every one), ``sweep_cases`` cases per point (module docs).
    """
    if isinstance(cases, bool) or not isinstance(cases, int) or cases < 1:
        raise InvalidArgument(f"cases={describe(cases)} must be a whole number >= 1")
    params = sweep_params(sweeps)
    spec = CampaignSpec(
        targets=survey_targets(targets),
        properties=verify_properties("verify"),
        cases=cases,
        seed=seed,
        workers=workers,
        time_budget=time_budget,
        batch_size=min(cases, MAX_BATCH),
        preset="standard",
        batch_timeout=batch_timeout,
        shrink_time=shrink_time,
        shrink_budget=shrink_budget,
    )
    result = run_campaign(spec, out, log=log, measure=measure)
    if params:
        stored = result.root / "sweep.json"
        done = set(read_json(stored).get("sweeps", {})) if stored.exists() else set()
        loaded = [t for t in spec.targets if t in result.measurable]
        for param in params:
            if param not in done and loaded:
                run_sweep(
                    param,
                    result.root,
                    targets=loaded,
                    cases=sweep_cases,
                    seed=seed,
                    workers=workers or cpu_count(),
                    batch_timeout=batch_timeout,
                    log=log,
                )
    return SurveyResult(result)


def leaderboard_table(summary: Summary, throughput: dict[str, Any] | None = None) -> str:
    """The survey's leaderboard as text, one line per target: the properties with defects
    (violations), convention events, rays per second and the built-in engines whose answers
    match on all of its compared counterexamples."""
    labels = summary.labels()
    speeds = (throughput or {}).get("targets", {})
    lines = [("target", "defects", "conventions", "rays/s", "same as", "violated properties")]
    for t in summary.targets:
        rows = [r for r in summary.rows if r.target == t]
        counted = [r for r in rows if r.status != "measured"]
        failed = sorted(r.id for r in rows if r.status in ("fail", "error"))
        tp = speeds.get(t, {})
        rate = f"{tp['rays_per_second']:.3g}" if tp.get("ok") else "-"
        same = summary.same_answers(t)
        engines = [b for b, c in sorted(same.items()) if c["of"] and c["same"] == c["of"]]
        if rows and all(r.status in ("error", "skipped") and not r.cases for r in rows):
            # Nothing ran: the target did not load (its rows all carry the reason).
            what = "not run: " + (rows[0].reason or "").strip().partition("\n")[0][:100]
        else:
            what = ", ".join(failed) or "none"
        lines.append(
            (
                labels.get(t, t),
                str(sum(r.violations for r in counted)),
                str(sum(r.conventions for r in rows)),
                rate,
                ", ".join(engines) or "-",
                what,
            )
        )
    return text_table(lines, {1, 2, 3}, free_last=True)
