"""``robustray report DIR [-o FILE]``: one self-contained HTML report (and its JSON twin).

The report reads what the runner stored and recomputes no verdict. Throughput (the speed axis
of the accuracy chart) is a measurement, not a verdict: a results directory holds it only if
``robustray sweep`` (or ``--measure-throughput`` here) measured it; it is stored with its time
of measurement in ``DIR/throughput.json`` and never invented.

A results directory may come from elsewhere: it is data. The report imports no plugin and
loads no target named inside it; ``--measure-throughput`` measures the campaign's built-in
targets, and another of its targets only when ``--target`` names it again.
"""

from __future__ import annotations

import shlex
import sys
import time
from pathlib import Path

import click

from harness.campaign.spec import CampaignSpec
from harness.exitcodes import ERR, UsageExit1
from harness.results import ResultsError, read_campaign
from harness.targets import BUILTIN_TARGETS
from reports.render import render
from robustray.errors import RobustRayError

from . import options

__all__ = ["report"]


def _campaign_targets(results_dir: Path) -> tuple[str, ...]:
    """The targets campaign.json names (read as data: nothing is loaded)."""
    try:
        return CampaignSpec.from_json(read_campaign(results_dir)["spec"]).targets
    except TypeError as exc:  # unknown or missing spec fields
        raise ResultsError(f"{results_dir / 'campaign.json'} is not robustray's: {exc}") from exc


@click.command("report", cls=UsageExit1)
@click.argument("results_dir", type=click.Path(file_okay=False, exists=True, path_type=Path))
@options.file_path(
    "-o",
    "--output",
    "out_file",
    help="HTML file to write [DIR/report.html]; the JSON twin goes beside it.",
)
@click.option(
    "--measure-throughput",
    is_flag=True,
    help="First measure (and store) the throughput of the campaign's targets that have none "
    "stored yet: its built-in targets and those named again with --target.",
)
@options.names(
    "--target",
    "targets",
    "T",
    "With --measure-throughput: also measure this target of the campaign (repeatable); "
    "targets named only in campaign.json are never loaded.",
)
@options.plugins("With --measure-throughput: module or .py file registering a target.")
def report(
    results_dir: Path,
    out_file: Path | None,
    measure_throughput: bool,
    targets: tuple[str, ...],
    plugins: tuple[str, ...],
) -> None:
    """Write the HTML error-bound report of a results directory; exit 0, or 1 on error."""
    try:
        if measure_throughput:
            from harness.campaign.throughput import record

            stored = _campaign_targets(results_dir)
            allowed = [t for t in stored if t in BUILTIN_TARGETS or t in targets]
            for t in stored:
                if t not in allowed:
                    click.echo(
                        f"robustray report: not measuring {t!r}: campaign.json names it, and a "
                        "results directory is data (loading the target runs its code); pass "
                        f"--target {shlex.quote(str(t))} to measure it",
                        err=True,
                    )
            if allowed:
                click.echo(f"measuring throughput of {', '.join(allowed)}", err=True)
                record(results_dir, allowed, plugins=plugins)
        start = time.perf_counter()
        out = render(results_dir, out_file)
    except (OSError, ValueError, KeyError, RobustRayError) as exc:
        click.echo(f"robustray report: {exc}", err=True)
        sys.exit(ERR)
    size = out.stat().st_size
    click.echo(
        f"wrote {out} ({size / 1e6:.2f} MB, {time.perf_counter() - start:.1f} s) and "
        f"{out.with_suffix('.json')}"
    )
