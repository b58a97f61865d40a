"""Errors of the campaign runner; :class:`TargetUnusable` is shared with :mod:`harness.targets`.

``TargetUnusable`` (exit code 3) is defined once, in :mod:`harness.targets.errors`, and
re-exported here so ``except TargetUnusable`` catches it whichever module raised it.
"""

from __future__ import annotations

from harness.targets.errors import TargetUnusable
from robustray.errors import InvalidArgument, RobustRayError

__all__ = ["CampaignError", "ResultsNotWritable", "ResumeMismatch", "TargetUnusable"]


class CampaignError(RobustRayError):
    """The campaign itself cannot go on (corrupt results directory, internal failure)."""


class ResumeMismatch(InvalidArgument):
    """A results directory was made by a campaign with a different spec."""


class ResultsNotWritable(CampaignError):
    """A file of the results directory cannot be written (a full disk, a read-only
    directory); the message names the file and what to do."""

    @classmethod
    def of(cls, path: object, exc: OSError, what: str = "write") -> ResultsNotWritable:
        """The error for the OSError ``exc`` raised on ``what``-ing ``path``, naming the file,
        the reason and the fix."""
        why = exc.strerror or str(exc)
        return cls(
            f"cannot {what} {path}: {why}; free space or make the directory writable, then "
            "run the same command again: the campaign resumes from what is stored"
        )
