"""The ``robustray`` command line: one verb per module under :mod:`harness.commands`.

Exit codes (docs/design.md section 7) are :mod:`harness.exitcodes`.
"""

from __future__ import annotations

import importlib
import sys

import click

import robustray
from harness.allocator import keep_freed_memory
from harness.exitcodes import ERR, OK

__all__ = ["COMMANDS", "main"]

#: verb -> "module:attribute". Verbs load lazily so ``robustray --help`` stays fast and a
#: missing optional dependency of one verb does not break the others.
COMMANDS: dict[str, str] = {
    "bench": "harness.commands.bench:bench",
    "bug-report": "harness.commands.bugreport:bug_report",
    "campaign": "harness.commands.campaign:campaign",
    "compare": "harness.commands.compare:compare",
    "list": "harness.commands.list:list_cmd",
    "replay": "harness.commands.replay:replay",
    "verify": "harness.commands.verify:verify_cmd",
    "report": "harness.commands.report:report",
    "sweep": "harness.commands.sweep:sweep",
    "survey": "harness.commands.survey:survey_cmd",
}


class _LazyGroup(click.Group):
    def main(self, *args, **kwargs):  # type: ignore[override]
        # click exits with 2 on a usage error, but 2 means "violations found" here
        # (docs/design.md section 7): every usage error of every verb exits with 1 instead.
        kwargs["standalone_mode"] = False
        try:
            code = super().main(*args, **kwargs)
        except click.UsageError as exc:
            exc.show()
            sys.exit(ERR)
        except click.ClickException as exc:
            exc.show()
            sys.exit(exc.exit_code)
        except click.Abort:
            click.echo("Aborted!", err=True)
            sys.exit(ERR)
        sys.exit(code if isinstance(code, int) else OK)

    def list_commands(self, ctx: click.Context) -> list[str]:
        return sorted(set(super().list_commands(ctx)) | set(COMMANDS))

    def get_command(self, ctx: click.Context, name: str) -> click.Command | None:
        if name in COMMANDS:
            module, _, attr = COMMANDS[name].partition(":")
            return getattr(importlib.import_module(module), attr)
        return super().get_command(ctx, name)


@click.group(cls=_LazyGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(robustray.__version__, prog_name="robustray")
def main() -> None:
    """robustray: check ray intersectors and their error bounds against an exact oracle.

    \b
    Exit codes: 0 all claims held, 1 usage or internal error,
                2 violations found, 3 target unusable,
                4 inconclusive (no violation, but some cases undecided).
    """
    keep_freed_memory()  # harness.allocator: numpy's temporaries reuse pages, not fault them


if __name__ == "__main__":  # pragma: no cover
    main()
