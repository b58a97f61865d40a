"""``robustray sweep``: violation rate against a family parameter, with the onset located.

See :mod:`harness.campaign.sweep` for what is run and stored (``DIR/sweep.json``). The
targets' throughput on the standard batch is measured after the sweep and stored in
``DIR/throughput.json`` (unless ``--no-throughput``), so the report can chart accuracy
against speed for them.
"""

from __future__ import annotations

import sys
from pathlib import Path

import click

from harness.campaign.spec import cpu_count
from harness.exitcodes import ERR, UsageExit1
from robustray.errors import RobustRayError

from . import options

__all__ = ["sweep"]


@click.command("sweep", cls=UsageExit1)
@click.option(
    "--param",
    required=True,
    type=click.Choice(["grazing_angle", "distance", "size"]),
    help="Parameter to sweep (grazing: 1e-1..1e-12 rad; distance 1..1e8; size 1..1e-6).",
)
@click.option("--from", "start", type=float, help="First value (the benign end by default).")
@click.option("--to", "stop", type=float, help="Last value.")
@options.count("--steps", 8, "Log-spaced grid values.")
@click.option(
    "--bisect",
    "bisect_steps",
    type=click.IntRange(min=0),
    default=4,
    show_default=True,
    help="Bisection steps locating each onset.",
)
@options.names("--target", "targets", "T", "Target spec (repeatable); default: robustray.")
@options.names(
    "--property",
    "properties",
    "P",
    "Property id (repeatable); default: intersector properties of the family.",
)
@options.count("--cases", 2000, "Cases per point.")
@options.SEED
@options.WORKERS
@options.plugins()
@options.out_dir(
    help=f"Results directory (a campaign's, to report both) [{options.DEFAULT_OUT}/sweep-<UTC>].",
)
@click.option("--no-throughput", is_flag=True, help="Do not measure the targets' throughput.")
def sweep(
    param,
    start,
    stop,
    steps,
    bisect_steps,
    targets,
    properties,
    cases,
    seed,
    workers,
    plugins,
    out,
    no_throughput,
) -> None:
    """Sweep a family parameter; store curves and onsets in OUT/sweep.json. Exit 0, 1 error."""
    from harness.campaign.sweep import run_sweep
    from harness.campaign.throughput import record

    out = out or options.default_out("sweep-")
    targets = tuple(targets) or ("robustray",)
    try:
        entry = run_sweep(
            param,
            out,
            targets=targets,
            properties=list(properties) or None,
            start=start,
            stop=stop,
            steps=steps,
            cases=cases,
            bisect_steps=bisect_steps,
            seed=seed,
            workers=workers or cpu_count(),
            plugins=tuple(plugins),
        )
        if not no_throughput:
            record(out, targets, plugins=tuple(plugins))
    except RobustRayError as exc:
        click.echo(f"robustray sweep: {exc}", err=True)
        sys.exit(ERR)
    for c in entry["curves"]:
        o = c["onset"]
        where = {
            "bracket": f"onset between {o['last_pass']} and {o['first_fail']}",
            "at_start": f"fails already at {o['first_fail']}",
            "none": "no violation in the range",
        }[o["kind"]]
        click.echo(f"{c['target']}  {c['property']}  {c['precision']}: {where}")
    click.echo(
        f"sweep of {param} took {entry['wall_seconds']:.1f} s; stored in "
        f"{Path(out) / 'sweep.json'}; `robustray report {out}` draws it"
    )
