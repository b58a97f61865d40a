"""``robustray replay FILE``: re-run one stored counterexample (:mod:`harness.replay`)."""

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
@options.seconds("--timeout", "A longer run counts as a hang.", 120.0)
@click.option(
    "--original",
    is_flag=True,
    help="Replay the case as it was generated, before shrinking (default: the shrunk case).",
)
def replay(file: Path, timeout: float, original: bool) -> None:
    """Re-run the counterexample FILE: exit 2 if it still violates, 0 if it now holds."""
    try:
        cx = load_counterexample(file, original=original)
    except RobustRayError as exc:
        click.echo(f"robustray replay: {exc}", err=True)
        sys.exit(ERR)
    click.echo(cx.describe())
    outcome = run_replay(cx, timeout)
    for line in outcome.out:
        click.echo(line)
    for line in outcome.err:
        click.echo(line, err=True)
    sys.exit(outcome.exit_code)
