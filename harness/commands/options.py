"""Options that several verbs share, declared once; the default results directory; and
:func:`echo`, the output of verbs that run campaigns."""

from __future__ import annotations

import datetime
import math
import os
import sys
from pathlib import Path

import click

from harness.campaign.spec import MAX_WORKERS_PER_CPU

__all__ = [
    "BATCH_TIMEOUT",
    "CONTRACT",
    "DEFAULT_OUT",
    "EXCLUDE",
    "SEED",
    "WORKERS",
    "count",
    "default_out",
    "echo",
    "file_path",
    "names",
    "out_dir",
    "plugins",
    "seconds",
]


def echo(text: str, err: bool = False) -> None:
    """``click.echo`` that survives a closed output (``robustray verify ... | head -c 100``):
    the verb goes on to measure, write its report and exit with its run's own code, and
    later writes to the stream go to the null device instead of raising again."""
    try:
        click.echo(text, err=err)
    except BrokenPipeError:
        stream = sys.stderr if err else sys.stdout
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, stream.fileno())
        os.close(devnull)


#: Where results directories go when ``--out`` is not given.
DEFAULT_OUT = Path("robustray-results")

#: ``--seed N``: the campaign seed (default 0).
SEED = click.option("--seed", type=click.IntRange(min=0), default=0, show_default=True)
#: ``--workers K``: worker processes (default: the cpu count).
WORKERS = click.option(
    "--workers", type=click.IntRange(min=1), help="Worker processes [cpu count]."
)


class _Seconds(click.FloatRange):
    """A positive, finite float: click's FloatRange lets ``inf`` and ``nan`` through, and a
    time limit of either has no meaning (leaving the option out is "no limit")."""

    def __init__(self) -> None:
        super().__init__(min=0, min_open=True)

    def convert(self, value, param, ctx):
        out = super().convert(value, param, ctx)
        if not math.isfinite(out):
            self.fail(f"{value!r} is not a finite number of seconds", param, ctx)
        return out


#: ``--batch-timeout SECONDS``: past it a batch is an api.no_hang failure.
BATCH_TIMEOUT = click.option(
    "--batch-timeout",
    type=_Seconds(),
    default=120.0,
    show_default=True,
    metavar="SECONDS",
    help="A batch taking longer is an api.no_hang failure.",
)


def count(flag: str, default: int | None, help: str):
    """A positive whole number (shown with its default when it has one)."""
    return click.option(
        flag,
        type=click.IntRange(min=1),
        default=default,
        show_default=default is not None,
        help=help,
    )


#: ``--workers K``: worker processes (default: the cpu count; capped, see
#: :func:`harness.campaign.spec.max_workers`).
WORKERS = count(
    "--workers", None, f"Worker processes [cpu count; at most {MAX_WORKERS_PER_CPU} per CPU]."
)


def default_out(prefix: str = "") -> Path:
    """``robustray-results/<prefix><UTC time>``."""
    stamp = datetime.datetime.now(datetime.UTC).strftime("%Y%m%dT%H%M%SZ")
    return DEFAULT_OUT / f"{prefix}{stamp}"


def out_dir(help: str, **kwargs):
    """``--out DIR``: where a verb writes its results directory (a path that is not a file);
    ``kwargs`` go to ``click.option`` (a default)."""
    return click.option(
        "--out", type=click.Path(file_okay=False, path_type=Path), help=help, **kwargs
    )


def file_path(*decls: str, help: str):
    """An option naming a file (``--html FILE``, ``--c-lib FILE``...): a path that is not a
    directory; ``decls`` are the flags and the parameter name, as ``click.option`` takes them."""
    return click.option(*decls, type=click.Path(dir_okay=False, path_type=Path), help=help)


def names(flag: str, dest: str, metavar: str, help: str):
    """A repeatable option collecting names (``--property P --property Q``)."""
    return click.option(flag, dest, multiple=True, metavar=metavar, help=help)


def plugins(help: str = "Module or .py file registering extra properties, families, targets."):
    """``--plugin MODULE_OR_FILE`` (repeatable), collected as ``plugins``."""
    return names("--plugin", "plugins", "MODULE_OR_FILE", help)


#: ``--contract KEY=VALUE`` (repeatable): contract terms over what the target declares.
CONTRACT = click.option(
    "--contract",
    "contract",
    multiple=True,
    metavar="KEY=VALUE",
    help="A contract term the target keeps, over what it declares (repeatable): "
    "t_min=open|closed, tmax=native|clipped|none, nonfinite=miss|unspecified|may_raise, "
    "precision=float32|float64 (docs/design.md section 6.6).",
)
#: ``--exclude-property P`` (repeatable): properties left out of the run.
EXCLUDE = click.option(
    "--exclude-property",
    "exclude",
    multiple=True,
    metavar="P",
    help="Leave this property out (repeatable).",
)


def seconds(flag: str, help: str, default: float | None = None):
    """A positive, finite number of seconds (shown with its default when it has one)."""
    return click.option(
        flag,
        type=_Seconds(),
        default=default,
        show_default=default is not None,
        metavar="SECONDS",
        help=help,
    )
