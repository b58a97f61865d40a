"""``robustray campaign``: run (or resume) a property campaign into a results directory."""

from __future__ import annotations

import sys

import click

from harness.campaign import CampaignSpec, run_campaign
from harness.campaign.summary import closing_text
from harness.exitcodes import ERR, UsageExit1
from harness.results import Summary
from harness.targets.contract import parse_contract_options
from reports.render import write_report
from robustray.errors import RobustRayError

from . import options

__all__ = ["campaign"]


@click.command("campaign", cls=UsageExit1)
@click.option(
    "--preset",
    type=click.Choice(["quick", "standard", "deep"]),
    default="quick",
    show_default=True,
    help="Case counts, batch size and time budget.",
)
@options.names("--target", "targets", "T", "Target spec (repeatable); default: robustray.")
@options.names(
    "--property", "properties", "P", "Property id (repeatable); default: every registered property."
)
@options.names(
    "--family",
    "families",
    "F",
    "Case family for every property (repeatable); default: each property's.",
)
@options.EXCLUDE
@options.CONTRACT
@options.count("--cases", None, "Cases per property.")
@options.seconds("--time-budget", "Stop scheduling batches after this long (this run).")
@options.SEED
@options.WORKERS
@options.count("--batch-size", None, "Cases per batch.")
@options.BATCH_TIMEOUT
@options.seconds(
    "--shrink-time",
    "Time to shrink each counterexample at most (less when the shrink budget runs short).",
    10.0,
)
@options.seconds(
    "--shrink-budget",
    "Wall time of the whole shrink phase, shared by all counterexamples and workers "
    "[the preset's: quick 5, standard 60, deep 120].",
)
@options.out_dir(
    help=f"Results directory; re-use one to resume [{options.DEFAULT_OUT}/<UTC time>].",
)
@click.option("--hunt", is_flag=True, help="Also hunt for the worst case with hypothesis.")
@options.plugins()
@click.option(
    "--executor",
    type=click.Choice(["local", "dask"]),
    default="local",
    show_default=True,
    help="Where batches run: the local process pool, or Dask distributed "
    "(a LocalCluster of --workers processes unless --scheduler is given).",
)
@click.option(
    "--scheduler",
    metavar="tcp://HOST:PORT",
    help="Address of a running Dask scheduler (with --executor dask).",
)
def campaign(
    out, executor, scheduler, targets, properties, families, plugins, exclude, contract, **spec
) -> None:
    """Run a property campaign; exit 0 held, 2 violations, 3 target unusable, 1 error,
    4 inconclusive (undecided cases, no violation). --contract applies to every target."""
    if scheduler is not None and executor != "dask":
        click.echo("robustray campaign: --scheduler needs --executor dask", err=True)
        sys.exit(ERR)
    out = out or options.default_out()
    try:
        spec = CampaignSpec(
            targets=tuple(targets) or ("robustray",),
            properties=tuple(properties) or None,
            families=tuple(families) or None,
            plugins=tuple(plugins),
            exclude=tuple(exclude),
            contract=parse_contract_options(contract) or None,
            **spec,
        )
        runner_executor = None
        if executor == "dask":
            from harness.campaign.dask_executor import dask_executor

            runner_executor = dask_executor(scheduler)
        result = run_campaign(spec, out, executor=runner_executor, measure=False)
    except RobustRayError as exc:
        click.echo(f"robustray campaign: {exc}", err=True)
        sys.exit(ERR)
    # The verdict first: the throughput measurement runs the targets again and must not be
    # able to hold it back.
    summary = Summary.from_json(result.summary)
    options.echo(closing_text(summary, result.root, result.exit_code, result.write_error))
    if result.write_error is not None:
        options.echo(f"robustray campaign: {result.write_error}", err=True)
        options.echo("report: not written (the run could not store its results)", err=True)
        sys.exit(result.exit_code)
    code = result.exit_code
    try:
        result.measure_throughput()
    except RobustRayError as exc:
        # A directory that cannot take throughput.json: said, and an error (below violations).
        options.echo(f"robustray campaign: {exc}", err=True)
        code = max(code, ERR)
    try:
        report = write_report(result.root)
    except RobustRayError as exc:
        # The verdict stands without the report: exit with the run's own code.
        options.echo(f"robustray campaign: {exc}", err=True)
    else:
        options.echo(f"report: {report} (self-contained; open it from disk)")
    sys.exit(code)
