"""The plan of a campaign: its rows, their tasks, and the seeded batches of each task.

A row is a (property, target) pair (:class:`~.summary.Entry`); a task is one (family,
precision) of a row. The property's case count (:meth:`~.spec.CampaignSpec.cases_for`) is
split evenly over its tasks, rounded up to whole scenes of the family, and each task is cut
into batches of :meth:`~.spec.CampaignSpec.batch_size_for` cases with seeds
:func:`~.spec.batch_seed` (docs/design.md section 7). Beside the property rows, every target
has the runner's own rows (:data:`RUNNER_ROWS`), filled from what the batches saw.

The batches are generated as the run goes (:func:`batch_jobs`), never listed, so the plan
of a campaign of 10^12 cases is as small as one of 10^3.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from typing import Any

from harness.properties import REGISTRY, UNANSWERED_KINDS, Property, TargetInfo, get_property

from .narrowing import DEATH_PROPERTY
from .registry import case_granularity
from .spec import CampaignSpec, batch_key, batch_seed
from .summary import Entry

__all__ = [
    "RUNNER_ROWS",
    "batch_counts",
    "batch_jobs",
    "job_key",
    "plan",
    "resolve_properties",
    "seed_stream",
]

#: The rows the runner reports itself for every target, from what the batches saw.
RUNNER_ROWS = ("api.no_crash", "api.no_hang", *UNANSWERED_KINDS.values(), "api.fp_environment")


def resolve_properties(spec: CampaignSpec) -> list[Property]:
    """The properties ``spec`` runs (its list, else every registered one, less those it
    excludes), without the runner-level ones; an unknown id is an error, not silently
    nothing excluded."""
    for p in spec.exclude:
        get_property(p)
    ids = [p for p in spec.properties or sorted(REGISTRY) if p not in spec.exclude]
    props = [get_property(p) for p in ids]
    return [p for p in props if not p.runner_level]


def plan(
    spec: CampaignSpec,
    props: list[Property],
    infos: dict[str, TargetInfo],
    unusable: dict[str, str],
    probe_faults: dict[str, dict[str, Any]],
) -> list[Entry]:
    """The rows of the campaign and the tasks of each row that runs.

    ``infos`` holds the targets that loaded, ``unusable`` why the others could not (their
    rows are errors), and ``probe_faults`` the targets that crashed or hung on the
    one-triangle probe (their property rows are skipped; the probe's runner row fails).
    """
    entries = []
    for t in spec.targets:
        fault = probe_faults.get(t)
        not_run = None
        if fault is not None:
            verb = "crashed" if fault["kind"] == "crash" else "hung"
            not_run = (
                f"not run: target {t!r} {verb} on the one-triangle probe scene "
                f"({DEATH_PROPERTY[fault['kind']]})"
            )
        for prop in props:
            e = Entry(prop.id, t)
            entries.append(e)
            if t in unusable:
                e.status, e.reason = "error", unusable[t].strip().splitlines()[0]
                continue
            if not_run is not None:
                e.status, e.reason = "skipped", not_run
                continue
            e.reason = prop.skip_reason(infos[t])
            if e.reason is not None:
                e.status = "skipped"
                continue
            e.families = list(spec.families or prop.families)
            if not e.families:
                e.status, e.reason = "skipped", f"{prop.id} names no case family"
                continue
            combos = [(f, p) for f in e.families for p in prop.precisions]
            per_task = math.ceil(spec.cases_for(prop.cost) / len(combos))
            for fam, prec in combos:
                g = case_granularity(fam, dict(prop.family_params.get(fam, {})))
                n = -(-per_task // g) * g  # whole scenes only
                bs = -(-spec.batch_size_for(n) // g) * g
                e.tasks.append((fam, prec, n, bs))
        for runner_prop in RUNNER_ROWS:
            if runner_prop in spec.exclude:
                continue
            e = Entry(runner_prop, t)
            if t in unusable:
                e.status, e.reason = "error", unusable[t].strip().splitlines()[0]
            elif fault is not None and runner_prop == DEATH_PROPERTY[fault["kind"]]:
                # The probe's two rays: one violation isolated to the scene, the other
                # ray undecided (as an unresolved part of a batch).
                e.status, e.cases, e.violations, e.undecided = "fail", 2, 1, 1
            elif fault is not None:
                e.status, e.reason = "skipped", not_run
            entries.append(e)
    return entries


def batch_counts(entries: list[Entry]) -> dict[tuple[str, str, str, str], int]:
    """Batches per task (property, target, family, precision) of the plan."""
    return {
        (e.prop, e.target, fam, prec): math.ceil(n / bs)
        for e in entries
        for fam, prec, n, bs in e.tasks
    }


def seed_stream(prop: str) -> str:
    """What a property's batch seeds are drawn from (:func:`~.spec.batch_seed`): its case
    group (:attr:`~harness.properties.Property.case_group`), so that the properties of one
    group get the same batches, else its id."""
    return REGISTRY[prop].case_group or prop


def batch_jobs(spec: CampaignSpec, entries: list[Entry]) -> Iterator[list[dict[str, Any]]]:
    """Every batch job of the plan, round-robin over the tasks (batch 0 of every task first,
    then batch 1...) so that a time budget leaves every property some cases, generated one at
    a time: the plan holds the tasks, never a list of their batches.

    Jobs come in units that may run as one job (:meth:`~harness.properties.Property.
    check_group`): the same batch of the tasks of one case group on one target whose
    family, parameters, precision, case count and batch size agree; every other task's
    unit is its job alone. A unit takes the place of its first task in the round."""
    units: dict[tuple[Any, ...], list[tuple[Entry, str]]] = {}
    for e in entries:
        group = REGISTRY[e.prop].case_group
        for fam, prec, n, bs in e.tasks:
            params = dict(REGISTRY[e.prop].family_params.get(fam, {}))
            key = ("task", e.prop) if group is None else ("group", group, repr(params))
            units.setdefault((*key, e.target, fam, prec, n, bs), []).append((e, fam))
    tasks = [(members, *key[-4:], math.ceil(key[-2] / key[-1])) for key, members in units.items()]
    k = 0
    while tasks:
        for members, fam, prec, n, bs, _ in tasks:
            yield [
                {
                    "op": "batch",
                    "property": e.prop,
                    "target": e.target,
                    "family": fam,
                    "params": dict(REGISTRY[e.prop].family_params.get(fam, {})),
                    "precision": prec,
                    "batch": k,
                    "seed": batch_seed(spec.seed, seed_stream(e.prop), fam, prec, k),
                    "n_cases": min(bs, n - k * bs),
                }
                for e, fam in members
            ]
        k += 1
        tasks = [t for t in tasks if t[5] > k]


def job_key(job: dict[str, Any]) -> str:
    """The results.jsonl key of a batch job (:func:`~.spec.batch_key`)."""
    return batch_key(job["property"], job["target"], job["family"], job["precision"], job["batch"])
