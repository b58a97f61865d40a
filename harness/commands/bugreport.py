"""``robustray bug-report FILE``: a standalone reproducer and a report for one stored
counterexample of an ecosystem built-in target (:mod:`harness.bugreport`)."""

from __future__ import annotations

import sys
from pathlib import Path

import click

from harness.bugreport import write_report
from harness.exitcodes import ERR, UsageExit1
from robustray.errors import RobustRayError

from . import options

__all__ = ["bug_report"]


@click.command("bug-report", cls=UsageExit1)
@click.argument("file", type=click.Path(exists=True, dir_okay=False, path_type=Path))
@options.out_dir(
    default=Path("."),
    show_default=True,
    help="Directory for the script (.py) and the report (.md).",
)
@click.option(
    "--original",
    is_flag=True,
    help="Write the case as it was generated, before shrinking (default: the shrunk case).",
)
def bug_report(file: Path, out: Path, original: bool) -> None:
    """Write a reproducer script using only the library's API, and a markdown report, for
    the counterexample FILE of an ecosystem built-in target."""
    try:
        script, text = write_report(file, out, original=original)
    except RobustRayError as exc:
        click.echo(f"robustray bug-report: {exc}", err=True)
        sys.exit(ERR)
    click.echo(f"script: {script}")
    click.echo(f"report: {text}")
