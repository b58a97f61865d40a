"""Errors of the campaign runner; :class:`TargetUnusable` is shared with :mod:`harness.targets`.

``TargetUnusable`` (exit code 3) is defined once, in :mod:`harness.targets.errors`, and
re-exported here so ``except TargetUnusable`` catches it whichever module raised it.
"""

from __future__ import annotations

from harness.targets.errors import TargetUnusable
from robustray.errors import InvalidArgument, RobustRayError

__all__ = ["CampaignError", "ResumeMismatch", "TargetUnusable"]


class CampaignError(RobustRayError):
    """The campaign itself cannot go on (corrupt results directory, internal failure)."""


class ResumeMismatch(InvalidArgument):
    """A results directory was made by a campaign with a different spec."""
