"""Exit codes of every robustray command, and the click classes that keep usage errors at 1.

The contract (docs/design.md section 7)::

    0  OK               every claim held, or the work completed
    1  ERR              usage or internal error
    2  VIOLATIONS       a property was violated
    3  TARGET_UNUSABLE  the target does not import, build or return the documented shapes
    4  INCONCLUSIVE     no violation, but some cases were undecided: not a pass

click exits with 2 on a usage error, but 2 means "violations found" here: the command classes
:class:`UsageExit1` and :class:`UsageExit1Group` make a usage error exit with 1 wherever the
command is invoked from (the ``robustray`` group does the same for its own errors).
"""

from __future__ import annotations

from collections.abc import Iterable

import click

__all__ = [
    "ERR",
    "INCONCLUSIVE",
    "OK",
    "TARGET_UNUSABLE",
    "VIOLATIONS",
    "UsageExit1",
    "VERDICT_WORDS",
    "UsageExit1Group",
    "exit_code",
]

OK = 0
ERR = 1
VIOLATIONS = 2
TARGET_UNUSABLE = 3
INCONCLUSIVE = 4

#: The verdict a command prints for each exit code of a run.
VERDICT_WORDS = {
    OK: "pass",
    ERR: "error",
    VIOLATIONS: "fail",
    TARGET_UNUSABLE: "target unusable",
    INCONCLUSIVE: "inconclusive",
}


def exit_code(statuses: Iterable[str], unusable: bool) -> int:
    """The exit code of a run from its rows' statuses: 3 when a target was unusable, else 2
    when a row failed, else 1 when a row errored, else 4 when a row is inconclusive (it has
    undecided cases and no violation), else 0."""
    if unusable:
        return TARGET_UNUSABLE
    seen = set(statuses)
    if "fail" in seen:
        return VIOLATIONS
    if "error" in seen:
        return ERR
    if "inconclusive" in seen:
        return INCONCLUSIVE
    return OK


class _UsageErrorsExit1:
    def parse_args(self, ctx: click.Context, args: list[str]) -> list[str]:
        try:
            return super().parse_args(ctx, args)  # type: ignore[misc]
        except click.UsageError as exc:
            # click declares exit_code on the class; an instance overriding it is what
            # click's own subclasses do.
            exc.exit_code = ERR  # type: ignore[misc]
            raise


class UsageExit1(_UsageErrorsExit1, click.Command):
    """A command whose usage errors exit with 1, not click's 2 (which means violations)."""


class UsageExit1Group(_UsageErrorsExit1, click.Group):
    """A group whose usage errors exit with 1, not click's 2 (which means violations)."""
