"""``robustray compare OLD_DIR NEW_DIR``: what changed between two results directories.

The comparison and its regression rule are :mod:`harness.compare`; the page of ``--html`` is
:mod:`reports.compare`.
"""

from __future__ import annotations

import sys
from pathlib import Path

import click

from harness.compare import compare_runs, format_table, load_run
from harness.exitcodes import ERR, UsageExit1
from harness.results import ResultsError
from reports.compare import comparison_html

from . import options

__all__ = ["compare"]


@click.command("compare", cls=UsageExit1)
@click.argument("old_dir", type=click.Path(file_okay=False, path_type=Path))
@click.argument("new_dir", type=click.Path(file_okay=False, path_type=Path))
@options.file_path(
    "--html",
    "html_file",
    help="Also write the comparison as a self-contained HTML page.",
)
def compare(old_dir: Path, new_dir: Path, html_file: Path | None) -> None:
    """Compare two results directories; exit 2 on a regression, 0 otherwise, 1 on error.

    A regression is a property that newly fails (or errors) or fails with more violations
    (more at the same case count, a higher rate otherwise).
    """
    try:
        cmp = compare_runs(load_run(old_dir), load_run(new_dir))
    except ResultsError as exc:
        click.echo(f"robustray compare: {exc}", err=True)
        sys.exit(ERR)
    click.echo(format_table(cmp))
    if html_file is not None:
        try:
            html_file.write_text(comparison_html(cmp), encoding="utf-8")
        except OSError as exc:
            click.echo(
                f"robustray compare: cannot write --html {str(html_file)!r}: {exc}", err=True
            )
            sys.exit(ERR)
        click.echo(f"html: {html_file}")
    sys.exit(cmp.exit_code)
