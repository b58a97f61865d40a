"""``robustray verify TARGET``: run every intersector-level property a target allows.

The suite, the verdicts and their exit codes are :mod:`harness.verify`; ``--html`` writes the
report (:mod:`reports.render`).
"""

from __future__ import annotations

import sys

import click

from harness.exitcodes import ERR, UsageExit1
from harness.targets.contract import parse_contract_options
from harness.verify import DEFAULT_CASES, MAX_BATCH, SUITES, parse_tolerate, verify
from reports.render import write_report
from robustray.errors import RobustRayError

from . import options

__all__ = ["verify_cmd"]


@click.command("verify", cls=UsageExit1)
@click.argument("target", required=False)
@options.file_path(
    "--c-lib",
    "c_lib",
    help="A C shared library with rr_build / rr_intersect / rr_release.",
)
@click.option(
    "--suite",
    type=click.Choice(SUITES),
    default="verify",
    show_default=True,
    help="verify: intersector-level properties; all: every one.",
)
@options.count("--cases", DEFAULT_CASES, "Cases per property.")
@options.seconds("--time-budget", "Stop scheduling batches after this long.")
@options.SEED
@options.WORKERS
@options.count("--batch-size", None, f"Cases per batch [{MAX_BATCH}].")
@options.BATCH_TIMEOUT
@options.out_dir(
    help=f"Results directory [{options.DEFAULT_OUT}/<UTC time>].",
)
@options.file_path(
    "--html",
    "html_out",
    help="Also write an HTML report here.",
)
@options.names("--property", "properties", "P", "Only these property ids (repeatable).")
@options.names(
    "--family", "families", "F", "Run every property on these families instead of its defaults."
)
@options.plugins("Module or .py file registering properties, families, targets or options.")
@options.seconds("--shrink-time", "Time to shrink each counterexample at most.", 10.0)
@options.seconds(
    "--shrink-budget",
    "Wall time of the whole shrink phase, shared by all counterexamples and workers "
    "[the preset's].",
)
@options.EXCLUDE
@click.option(
    "--tolerate",
    "tolerate",
    multiple=True,
    metavar="P=RATE",
    help="Violation rate property P may have and still pass (repeatable).",
)
@click.option(
    "--tolerate-rate",
    type=click.FloatRange(min=0, max=1),
    default=0.0,
    show_default=True,
    help="Violation rate any property without its own --tolerate may have and still pass.",
)
@options.CONTRACT
@click.option(
    "--max-self-hit-rate",
    type=click.FloatRange(min=0, max=1),
    help="Turn spawn.self_hit_rate into a claim: fail above this rate.",
)
def verify_cmd(
    target, c_lib, out, html_out, properties, families, plugins, tolerate, contract, **kw
) -> None:
    """Verify TARGET (or --c-lib PATH); exit 0 held, 2 violations, 3 unusable, 1 error,
    4 inconclusive (undecided cases, no violation)."""
    if (target is None) == (c_lib is None):
        click.echo("robustray verify: give exactly one of TARGET or --c-lib PATH", err=True)
        sys.exit(ERR)
    try:
        res = verify(
            f"c:{c_lib}" if c_lib is not None else target,
            out or options.default_out(),
            properties=tuple(properties) or None,
            families=tuple(families) or None,
            plugins=tuple(plugins),
            measure=False,
            tolerate=parse_tolerate(tolerate),
            contract=parse_contract_options(contract),
            **kw,
        )
    except RobustRayError as exc:
        click.echo(f"robustray verify: {exc}", err=True)
        sys.exit(ERR)
    # The verdict first: the throughput measurement runs the target again and must not be
    # able to hold it back.
    options.echo(res.verdict_text())
    code = res.exit_code
    try:
        res.campaign.measure_throughput()
    except RobustRayError as exc:
        # A directory that cannot take throughput.json: said, and an error (below violations).
        options.echo(f"robustray verify: {exc}", err=True)
        code = max(code, ERR)
    if html_out is not None:
        try:
            write_report(res.root, copy_to=html_out)
        except RobustRayError as exc:
            # The verdict stands without the report: exit with the run's own code.
            options.echo(f"robustray verify: {exc}", err=True)
        else:
            options.echo(f"report: {html_out} (self-contained; open it from disk)")
    sys.exit(code)
