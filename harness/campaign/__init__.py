"""Campaigns: the runner, the results store, worker isolation and shrinking
(docs/design.md sections 6 and 7).

Public API::

    CampaignSpec, PRESETS, run_campaign, CampaignResult      the runner
    Batch, FamilySource, Generator                           the shapes it consumes
    register_family, register_target                         plugin registrations
    ResultsStore                                             the results directory
    shrink_json                                              the generic shrinker
    TargetUnusable, ResumeMismatch, CampaignError            errors

See :mod:`.runner` for the flow, :mod:`.spec` for presets and seeds, :mod:`.planning` for the
rows, tasks and batches of a run, :mod:`.narrowing` for worker deaths, :mod:`.counterexamples`
and :mod:`.shrinkjobs` for the stored cases, :mod:`.store` for the directory layout and
resume rules, :mod:`.summary` for summary.json.
"""

from __future__ import annotations

from .counterexamples import counterexample_name
from .errors import CampaignError, ResumeMismatch, TargetUnusable
from .protocols import Batch, FamilySource, Generator
from .registry import get_family, load_target, register_family, register_target
from .runner import CampaignResult, run_campaign
from .shrink import shrink_json
from .spec import PRESETS, CampaignSpec, batch_key, batch_seed
from .store import ResultsStore

__all__ = [
    "PRESETS",
    "Batch",
    "CampaignError",
    "CampaignResult",
    "CampaignSpec",
    "FamilySource",
    "Generator",
    "ResultsStore",
    "ResumeMismatch",
    "TargetUnusable",
    "batch_key",
    "batch_seed",
    "counterexample_name",
    "get_family",
    "load_target",
    "register_family",
    "register_target",
    "run_campaign",
    "shrink_json",
]
