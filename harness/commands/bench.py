"""``robustray bench``: speed figures of campaigns, targets and the bench/ scripts.

Subcommands::

    robustray bench campaign [--target T] [--property P ...] [--cases N] [--workers K]
                             [--runs R] [--out DIR]
    robustray bench throughput TARGET ... [--repeats R]
    robustray bench kernels|oracle|numeric|sphere|bvh|families|mesh-campaign [ARGS...]

``bench campaign`` is :func:`harness.bench.bench_campaign` (what its two rates mean is said
there); ``bench throughput`` is :func:`harness.campaign.throughput.measure`; the other verbs
run the scripts of a source checkout's bench/ directory.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import click

from harness.bench import DEFAULT_CASES, DEFAULT_RUNS, BenchError, bench_campaign, load_average
from harness.exitcodes import ERR, TARGET_UNUSABLE, UsageExit1, UsageExit1Group
from robustray.errors import RobustRayError

from . import options

__all__ = ["SCRIPTS", "bench", "bench_dir", "campaign_cmd", "throughput_cmd"]

#: Subcommand -> script under bench/ in a source checkout.
SCRIPTS: dict[str, str] = {
    "kernels": "kernels.py",
    "oracle": "oracle.py",
    "numeric": "numeric.py",
    "sphere": "sphere.py",
    "bvh": "bvh.py",
    "families": "families.py",
    "mesh-campaign": "mesh_campaign.py",
}


def bench_dir() -> Path | None:
    """The bench/ directory of the source checkout robustray runs from, or None."""
    import harness

    d = Path(harness.__file__).resolve().parent.parent / "bench"
    return d if d.is_dir() else None


@click.group("bench", cls=UsageExit1Group)
def bench() -> None:
    """Speed figures: campaign rates per property, target throughput, the bench/ scripts."""


@bench.command("campaign", cls=UsageExit1)
@click.option("--target", default="robustray", show_default=True, metavar="T", help="Target spec.")
@options.names(
    "--property",
    "properties",
    "P",
    "Property id (repeatable); default: every property applicable to T.",
)
@options.count("--cases", DEFAULT_CASES, "Cases per property.")
@options.WORKERS
@options.count("--runs", DEFAULT_RUNS, "Runs per property; figures are medians.")
@options.plugins()
@options.out_dir(
    help="Keep the results directories and bench.json here [a temporary directory, "
    "removed afterwards].",
)
def campaign_cmd(target, properties, plugins, **kw) -> None:
    """Cases per second of each property through the campaign runner (medians of runs)."""
    try:
        result = bench_campaign(
            target,
            tuple(properties),
            plugins=tuple(plugins),
            echo=click.echo,
            progress=lambda m: click.echo(m, err=True),
            **kw,
        )
    except RobustRayError as exc:
        click.echo(f"robustray bench campaign: {exc}", err=True)
        sys.exit(TARGET_UNUSABLE if isinstance(exc, BenchError) else ERR)
    click.echo(result.text())


@bench.command("throughput", cls=UsageExit1)
@click.argument("targets", nargs=-1, required=True, metavar="TARGET...")
@options.count("--repeats", 5, "Timed runs per target; the figure is their median.")
@options.plugins("Module or .py file registering extra targets.")
def throughput_cmd(targets, repeats, plugins) -> None:
    """Rays per second of each target on the standard batch (median of --repeats runs)."""
    from harness.campaign.throughput import measure

    failed = False
    click.echo(f"load average {load_average()} on {os.cpu_count()} cores")
    for t in targets:  # one after another: measured in parallel they would share the cores
        r = measure(t, plugins=tuple(plugins), repeats=repeats)
        if r["ok"]:
            click.echo(
                f"{t}: {r['rays_per_second']:,.0f} rays/s (median of {r['runs']} runs "
                f"on {r['rays']} rays; build {r['build_seconds'] * 1e3:.1f} ms; "
                f"hit fraction {r['hit_fraction']:.3f})"
            )
        else:
            failed = True
            click.echo(f"{t}: measurement failed: {r['error']}", err=True)
    click.echo(f"load average {load_average()}")
    if failed:
        sys.exit(TARGET_UNUSABLE)


def _script_command(name: str, script: str) -> click.Command:
    @click.command(
        name,
        context_settings={
            "ignore_unknown_options": True,
            "allow_extra_args": True,
            "help_option_names": [],
        },
    )
    @click.argument("args", nargs=-1, type=click.UNPROCESSED)
    def cmd(args: tuple[str, ...]) -> None:
        d = bench_dir()
        path = None if d is None else d / script
        if path is None or not path.is_file():
            click.echo(
                f"robustray bench {name}: bench/{script} is not available: robustray runs "
                f"from {Path(__file__).resolve().parent.parent.parent}, which is not a "
                "source checkout with a bench/ directory (an installed wheel ships none); "
                "run it from a clone of the repository",
                err=True,
            )
            sys.exit(ERR)
        proc = subprocess.run([sys.executable, str(path), *args], cwd=path.parent.parent)
        sys.exit(proc.returncode)

    cmd.help = (
        f"Run bench/{script} from the source checkout (arguments, including --help, "
        "go to the script)."
    )
    return cmd


for _name, _script in SCRIPTS.items():
    bench.add_command(_script_command(_name, _script))
