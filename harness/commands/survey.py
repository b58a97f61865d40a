"""``robustray survey``: the intersector-level suite on every built-in target, one report."""

from __future__ import annotations

import sys

import click

from harness.exitcodes import ERR, OK, UsageExit1
from harness.results import read_json
from harness.survey import (
    DEFAULT_SHRINK_TIME,
    DEFAULT_SWEEP_CASES,
    leaderboard_table,
    survey,
)
from harness.verify import DEFAULT_CASES
from reports.survey import render_survey
from robustray.errors import RobustRayError

from . import options

__all__ = ["survey_cmd"]


@click.command("survey", cls=UsageExit1)
@click.option(
    "--targets",
    "targets",
    multiple=True,
    metavar="all|T",
    help="Targets to survey (repeatable, or comma-separated); 'all' is every built-in "
    "target but exact [all].",
)
@options.count("--cases", DEFAULT_CASES, "Cases per property and target.")
@options.out_dir(
    help=f"Results directory; re-use one to resume [{options.DEFAULT_OUT}/survey-<UTC time>].",
)
@options.file_path(
    "--html",
    "html",
    help="Where to write the survey report [OUT/survey.html].",
)
@options.SEED
@options.WORKERS
@options.BATCH_TIMEOUT
@options.seconds(
    "--shrink-time", "Time to shrink each counterexample at most.", DEFAULT_SHRINK_TIME
)
@options.seconds(
    "--shrink-budget",
    "Wall time of the whole shrink phase, shared by all counterexamples and workers "
    "[the standard preset's].",
)
@options.seconds("--time-budget", "Stop scheduling batches after this long (this run).")
@click.option(
    "--sweep",
    "sweeps",
    multiple=True,
    type=click.Choice(["all", "grazing_angle", "distance", "size"]),
    help="The stability sweep to run on every target that loaded (repeatable) [all].",
)
@click.option("--no-sweep", is_flag=True, help="Run no stability sweep.")
@options.count("--sweep-cases", DEFAULT_SWEEP_CASES, "Cases per point of each sweep.")
def survey_cmd(
    targets,
    cases,
    out,
    html,
    seed,
    workers,
    batch_timeout,
    shrink_time,
    shrink_budget,
    time_budget,
    sweeps,
    no_sweep,
    sweep_cases,
):
    """Survey the built-in targets with the same cases and stability sweeps; write the
    leaderboard report.

    Exit 0 when the survey ran and its report is written (violations are its findings, not
    an error), 1 on a usage or internal error.
    """
    if no_sweep and sweeps:
        raise click.UsageError("--no-sweep and --sweep exclude each other: give one of them")
    sweeps = () if no_sweep else (sweeps or ("all",))
    out = out or options.default_out("survey-")
    names = [n.strip() for item in targets for n in item.split(",") if n.strip()]
    try:
        result = survey(
            out,
            targets=names or ("all",),
            cases=cases,
            seed=seed,
            workers=workers,
            batch_timeout=batch_timeout,
            shrink_time=shrink_time,
            shrink_budget=shrink_budget,
            time_budget=time_budget,
            measure=True,
            sweeps=sweeps,
            sweep_cases=sweep_cases,
        )
        throughput_file = result.root / "throughput.json"
        throughput = read_json(throughput_file) if throughput_file.exists() else None
        options.echo(leaderboard_table(result.summary, throughput))
        page = render_survey(result.root, html)
    except RobustRayError as exc:
        click.echo(f"robustray survey: {exc}", err=True)
        sys.exit(ERR)
    options.echo(f"survey report: {page} (self-contained; open it from disk)")
    options.echo(f"results: {result.root}")
    sys.exit(OK)
