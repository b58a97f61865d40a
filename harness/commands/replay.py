"""``robustray replay FILE``: re-run one stored counterexample (:mod:`harness.replay`).

A counterexample file is data: replay loads no target it names other than a built-in one
unless ``--target`` or ``--trust-file`` says so, and never imports the plugins it names
(``--plugin`` on the command line does); without them it prints what the file would load and
how to allow it (exit 1).
"""

from __future__ import annotations

import sys
from pathlib import Path

import click

from harness.exitcodes import ERR, UsageExit1
from harness.replay import load_counterexample
from harness.replay import replay as run_replay
from robustray.errors import RobustRayError

from . import options

__all__ = ["replay"]


@click.command("replay", cls=UsageExit1)
@click.argument("file", type=click.Path(exists=True, dir_okay=False, path_type=Path))
@click.option(
    "--target",
    metavar="T",
    help="Replay the case on target T (any spec) instead of the one the file names.",
)
@click.option(
    "--trust-file",
    is_flag=True,
    help="Load the target the file names even when it is not a built-in one (this runs its "
    "code). Plugins are never loaded from the file: name them with --plugin.",
)
@options.plugins("Module or .py file the case's property, family or target needs (repeatable).")
@options.seconds("--timeout", "A longer run counts as a hang.", 120.0)
@click.option(
    "--original",
    is_flag=True,
    help="Replay the case as it was generated, before shrinking (default: the shrunk case).",
)
def replay(
    file: Path,
    target: str | None,
    trust_file: bool,
    plugins: tuple[str, ...],
    timeout: float,
    original: bool,
) -> None:
    """Re-run the counterexample FILE: exit 2 if it still violates, 0 if it now holds."""
    try:
        cx = load_counterexample(
            file, target=target, trust_file=trust_file, plugins=plugins, original=original
        )
    except RobustRayError as exc:
        click.echo(f"robustray replay: {exc}", err=True)
        sys.exit(ERR)
    for line in cx.notes:
        click.echo(f"robustray replay: {line}", err=True)
    click.echo(cx.describe())
    outcome = run_replay(cx, timeout)
    for line in outcome.out:
        click.echo(line)
    for line in outcome.err:
        click.echo(line, err=True)
    sys.exit(outcome.exit_code)
