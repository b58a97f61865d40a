"""Counterexample files of a campaign: their names, their content, and which cases they hold.

A counterexample is one case of a batch, stored as ``counterexamples/<name>.json``
(docs/design.md section 7.2). Its name (:func:`counterexample_name`) is stable, so a resumed
campaign never stores one twice; its content is the case (regenerated from the batch's seed,
:func:`regenerate_case`), the answers, and how it was shrunk. The bodies built here are the
parts that differ by kind of row:

- a property's violation, shrunk in a worker (:func:`shrunk_body`), or stored unshrunk when
  describing it failed too (:func:`describe_failed_body`);
- a runner row's case (:func:`runner_body`): a worker death (:func:`fault_body`), a raise or
  a refused scene, or a change of the floating-point environment (:func:`fp_body`);
- a hunted violation (:func:`hunt_body`).

:func:`counterexample_data` adds what every file holds (the campaign, the contract it was
judged by, the replay command). Which cases are stored: :func:`unanswered_cases` (the first
raise or refused scene of the first batches of each task) and :func:`fp_cases` (per target,
the first case that changed the floating-point environment).
"""

from __future__ import annotations

import hashlib
import re
import shlex
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from harness.properties import UNANSWERED_KINDS, get_property
from harness.results import ResultsError, read_json
from harness.targets import BUILTIN_TARGETS

from .jsonio import decimal_view
from .registry import job_batch
from .store import FORMAT_VERSION
from .summary import Entry

__all__ = [
    "PROBE_PROPERTY",
    "case_key",
    "counterexample_data",
    "counterexample_name",
    "cx_job",
    "describe_failed_body",
    "fault_body",
    "fp_body",
    "fp_cases",
    "hunt_body",
    "needs_shrinking",
    "probe_case",
    "regenerate_case",
    "replay_command",
    "runner_body",
    "runner_name",
    "shrunk_body",
    "shrunk_partially",
    "slug",
    "unanswered_cases",
]

#: The property a stored probe fault replays under once the target survives the probe.
PROBE_PROPERTY = "tri.interior_hit"


def slug(text: str) -> str:
    """A file-name-safe form of ``text`` (a target spec may hold ``/`` or ``:``), with a
    hash of the whole so that two texts cut to the same 40 characters stay apart."""
    short = re.sub(r"[^A-Za-z0-9._-]+", "_", text).strip("_")[:40]
    return f"{short}-{hashlib.sha256(text.encode()).hexdigest()[:6]}"


def replay_command(path: Path, target: str, plugins: tuple[str, ...]) -> str:
    """The command that replays a stored counterexample: ``robustray replay`` loads no target
    a file names but a built-in one, and no plugin, so the campaign's own are on its line."""
    words = ["robustray", "replay", str(path)]
    if target not in BUILTIN_TARGETS:
        words += ["--target", target]
    for plugin in plugins:
        words += ["--plugin", plugin]
    return shlex.join(words)


def counterexample_name(
    prop: str,
    target: str,
    family: str,
    precision: str,
    k: int | str,
    index: int,
    role: str = "first",
    via: str | None = None,
) -> str:
    """The file name of a counterexample (stable, so resuming never stores one twice); the
    worst violation of a row (``role="worst"``) is named apart from a first one, and a case
    of a runner row (``prop``: a crash, a hang, a raise, a refused scene, a changed
    floating-point environment) by the property whose check ran it (``via``): two
    properties' batches of one family, precision and batch number share family, batch and
    index but not the case, so without it one death's file would overwrite the other's."""
    tail = "__worst" if role == "worst" else ""
    head = prop if via is None else f"{prop}__{via}"
    return f"{head}__{slug(target)}__{family}__{precision}__b{k}__i{index}{tail}.json"


def counterexample_data(
    path: Path,
    job: dict[str, Any],
    index: int | None,
    body: dict[str, Any],
    *,
    seed: int,
    plugins: tuple[str, ...],
    contract: dict[str, str] | None,
) -> dict[str, Any]:
    """The content of the counterexample file ``path``: ``body`` (one of this module's
    bodies) with the job's task and batch, the campaign's ``seed`` and ``plugins``, the
    effective ``contract`` the case was judged by (replay judges it the same way), the
    replay command and the case's decimal view."""
    return {
        "format_version": FORMAT_VERSION,
        "property": body["property"],
        "role": "first",
        "claim": get_property(body["property"]).claim,
        "target": job["target"],
        "family": job["family"],
        "params": job.get("params", {}),
        "precision": job["precision"],
        "seed": seed,
        "batch": job.get("batch"),
        "batch_seed": job.get("seed"),
        "index": index,
        "plugins": list(plugins),
        "contract": contract,
        "replay": replay_command(path, job["target"], plugins),
        **body,
        "case_decimal": decimal_view(body["case"]),
    }


def regenerate_case(job: dict[str, Any], index: int) -> dict[str, Any]:
    """Case ``index`` of the batch of ``job``, regenerated in this process from its seed
    (families are harness code), as JSON."""
    return job_batch(job).take([index]).to_json()


def probe_case() -> dict[str, Any]:
    """The loader's one-triangle probe scene as a family "random" case, as JSON.

    The scene is read from :mod:`harness.targets.info`, never redefined here, so the stored
    case is exactly what the target was given: one triangle and two rays (one through its
    middle, one beside it); ``robustray replay`` runs it under :data:`PROBE_PROPERTY`.
    """
    from harness.families import CaseBatch
    from harness.targets import info
    from robustray.precision import FLOAT32

    rays = (info.PROBE_ORIGINS, info.PROBE_DIRECTIONS, info.PROBE_TMAX)
    scene = CaseBatch.one_scene(
        "random", FLOAT32, info.PROBE_VERTICES, info.PROBE_FACES, rays, np.array([True, False])
    )
    return scene.to_json()


def runner_name(prop: str, job: dict[str, Any], index: int) -> str:
    """The name of the counterexample of runner row ``prop`` (a crash, a hang, a raise, a
    refused scene, a changed floating-point environment) for case ``index`` of the batch
    ``job``, named by the property whose check ran it (:func:`counterexample_name`)."""
    return counterexample_name(
        prop,
        job["target"],
        job["family"],
        job["precision"],
        job["batch"],
        index,
        via=job["property"],
    )


def cx_job(record: dict[str, Any], index: int) -> dict[str, Any]:
    """The shrink job of case ``index`` of the batch ``record``."""
    keys = ("property", "target", "family", "params", "precision", "batch", "seed", "n_cases")
    return {**{k: record[k] for k in keys}, "index": index}


def case_key(job: dict[str, Any]) -> tuple:
    """What identifies a case of a campaign: its task, batch and index."""
    keys = ("property", "target", "family", "precision", "batch", "index")
    return tuple(job[k] for k in keys)


def needs_shrinking(path: Path) -> bool:
    """The counterexample ``path`` is not stored yet, or was stored unshrunk because its
    shrinking failed (a worker killed or crashed mid-way): a resumed campaign tries again."""
    if not path.exists():
        return True
    try:
        return bool(read_json(path).get("shrink_failed"))
    except (ResultsError, AttributeError):
        return True  # unreadable: write it again


def runner_body(
    prop_id: str, via: str, case: dict[str, Any], answer: dict[str, Any]
) -> dict[str, Any]:
    """The counterexample of a runner row (a death, a raise, a refused scene) on ``case``,
    unshrunk, while property ``via`` ran it; ``answer`` is what the target did instead of
    answering."""
    return {
        "property": prop_id,
        "via_property": via,
        "case": case,
        "original_case": case,
        "shrunk": False,
        "shrink": None,
        "still_violates": True,
        "oracle_answer": {"expected": "an answer"},
        "target_answer": answer,
    }


def fault_body(
    prop_id: str, via: str, case: dict[str, Any], fault: dict[str, Any], detail: str
) -> dict[str, Any]:
    """The counterexample of a worker death on ``case`` while running property ``via``:
    ``fault`` holds its ``kind`` ("crash" or "hang"), ``exitcode`` and ``log``."""
    answer = {"outcome": fault["kind"], "detail": detail, "exitcode": fault["exitcode"]}
    return {
        **runner_body(prop_id, via, case, answer),
        "role": "crash",
        "worker_log": fault["log"],
    }


def fp_body(via: str, case: dict[str, Any], changed: Any) -> dict[str, Any]:
    """The api.fp_environment counterexample of ``case``, run by property ``via``, whose
    answering call changed the floating-point environment as ``changed`` says; unshrunk."""
    return {
        **runner_body("api.fp_environment", via, case, {"changed": changed}),
        "oracle_answer": {"expected": "the floating-point environment unchanged"},
    }


def shrunk_partially(stats: dict[str, Any] | None) -> bool:
    """Whether a shrink stopped at its time or check limit before a fixpoint: the stored case
    is the simplest failing one it reached, still a violation, but maybe not the simplest."""
    return stats is not None and not stats["fixpoint"]


def shrunk_body(job: dict[str, Any], res: dict[str, Any]) -> dict[str, Any]:
    """A counterexample file's content from a shrink job's answer."""
    body = {
        "property": job["property"],
        "role": job.get("role", "first"),
        "score_description": get_property(job["property"]).score_description,
        "original_score": res["original_score"],
        "score": res["score"],
        "case": res["case"],
        "original_case": res["original_case"],
        "shrunk": res["shrink"] is not None,
        "shrunk_partially": shrunk_partially(res["shrink"]),
        "shrink": res["shrink"],
        "still_violates": res["violates"],
        "signature": res["signature"],
        "oracle_answer": res["oracle_answer"],
        "target_answer": res["target_answer"],
        "target_rays": res["target_rays"],
    }
    if "original" in res:
        body["original"] = res["original"]
    return body


def describe_failed_body(
    job: dict[str, Any], case: dict[str, Any], detail: str, failed: str
) -> dict[str, Any]:
    """The violation of shrink job ``job`` stored unshrunk: neither shrinking nor describing
    its ``case`` ran to an answer (``detail``; ``failed`` says why shrinking failed), so a
    resumed campaign shrinks it again."""
    return {
        "property": job["property"],
        "role": job.get("role", "first"),
        "case": case,
        "original_case": case,
        "shrunk": False,
        "shrink": None,
        "still_violates": True,
        "oracle_answer": {"error": f"describe_case failed: {detail}"},
        "target_answer": {"error": f"describe_case failed: {detail}"},
        "shrink_failed": failed,
    }


def hunt_body(job: dict[str, Any], worst: dict[str, Any]) -> dict[str, Any]:
    """The counterexample of a hunt job's worst case ``worst`` when it violates."""
    return {
        "property": job["property"],
        "role": "hunt",
        "case": worst["case"],
        "original_case": worst["original_case"],
        "shrunk": worst["shrink"] is not None,
        "shrunk_partially": shrunk_partially(worst["shrink"]),
        "shrink": worst["shrink"],
        "still_violates": True,
        "signature": worst["signature"],
        "oracle_answer": worst["oracle_answer"],
        "target_answer": worst["target_answer"],
        "family": job["family"],
    }


def unanswered_cases(
    entries: list[Entry], records: dict[str, dict[str, Any]], per_task: int
) -> Iterator[tuple[dict[str, Any], str, str]]:
    """(batch record, kind, runner property) of the first unanswered case (``kind`` "raise"
    or a refused scene, :data:`~harness.properties.UNANSWERED_KINDS`) of the first
    ``per_task`` batches of each task that had one; in batch order, so which cases are
    stored does not depend on the number of workers."""
    # One pass over the records: the batches of each task with unanswered cases.
    by_task: dict[tuple[str, str, str, str], list[dict[str, Any]]] = {}
    for r in records.values():
        if r["kind"] == "batch" and r["outcome"].get("unanswered"):
            task = (r["property"], r["target"], r["family"], r["precision"])
            by_task.setdefault(task, []).append(r)
    for e in entries:
        if e.status is not None:
            continue
        for fam, prec, _, _ in e.tasks:
            recs = sorted(by_task.get((e.prop, e.target, fam, prec), []), key=lambda r: r["batch"])
            for kind, prop_id in UNANSWERED_KINDS.items():
                found = [r for r in recs if kind in r["outcome"]["unanswered"]]
                for r in found[:per_task]:
                    yield r, kind, prop_id


def fp_cases(records: dict[str, dict[str, Any]]) -> dict[str, dict[str, Any]]:
    """Per target, the first batch record (in batch-key order, so it does not depend on
    which worker finished first) with a case whose answering call changed the
    floating-point environment."""
    first: dict[str, dict[str, Any]] = {}
    for key in sorted(records):
        rec = records[key]
        if rec["kind"] == "batch" and rec.get("fp_environment"):
            first.setdefault(rec["target"], rec)
    return first
