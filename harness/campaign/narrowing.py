"""Narrowing a worker death to the rays that cause it (docs/design.md section 7).

When a worker dies or overruns ``batch_timeout`` on a batch, the batch is bisected over
``batch.take(...)`` in fresh workers: each dying part is cut in two, down to single rays, at
most ``max_crash_rays`` of them per batch; the rest of a part that still dies is recorded as
unresolved. The parts that survive still count for the property. A :class:`BatchGroup` is a
batch while this runs: the outcome merged from its parts, the isolated rays, the parts left.

One part runs at a time per batch, depth first in index order (:meth:`BatchGroup.next_part`),
so the same rays are isolated, and the same parts left unresolved, whatever the number of
workers. A death that no part reproduces alone (:meth:`BatchGroup.unreproduced`) is still
the target's ``api.no_crash`` / ``api.no_hang`` violation, never silently a pass.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from harness.properties import MAX_FAILURES, BatchOutcome

from .store import FORMAT_VERSION

__all__ = ["DEATH_PROPERTY", "BatchGroup", "death_detail", "death_kind"]

#: The runner-level property of each kind of worker death.
DEATH_PROPERTY = {"crash": "api.no_crash", "hang": "api.no_hang"}


def death_kind(event: str) -> str:
    """The kind of the worker death a pool event of kind ``event`` reports: "hang" when the
    worker overran its time ("timeout"), else "crash"."""
    return "hang" if event == "timeout" else "crash"


def death_detail(fault: dict[str, Any], timeout: float) -> str:
    """What a worker death (``kind`` "crash" or "hang") was, in words; ``timeout`` is the
    time a hung worker had."""
    if fault["kind"] == "crash":
        return f"the worker died (exit code {fault['exitcode']})"
    return f"the worker did not answer within {timeout:g} s"


@dataclass
class BatchGroup:
    """A batch being run, possibly split into parts after a worker death."""

    key: str
    job: dict[str, Any]
    pending: int = 0
    outcome: BatchOutcome = field(default_factory=BatchOutcome)
    crashes: list[dict[str, Any]] = field(default_factory=list)
    unresolved: list[dict[str, Any]] = field(default_factory=list)
    parts: list[list[int]] = field(default_factory=list)  # still to run after a death
    #: The first death of each kind ("crash", "hang"): kept so that a death no part of the
    #: batch reproduces is still recorded (:meth:`unreproduced`).
    deaths: dict[str, dict[str, Any]] = field(default_factory=dict)
    elapsed: float = 0.0
    fp_environment: dict[str, Any] | None = None  # cases whose calls changed it (merged)

    def add_fp(self, part: dict[str, Any] | None) -> None:
        """Merge one part's api.fp_environment report (the worker's) into the batch's."""
        if not part:
            return
        if self.fp_environment is None:
            self.fp_environment = dict(part)
            return
        fp = self.fp_environment
        fp["rows"] = sorted(set(fp["rows"]) | set(part["rows"]))[:MAX_FAILURES]
        fp["cases"] += part["cases"]
        fp["first"] = fp["first"] or part["first"]

    def died(
        self, kind: str, indices: list[int], exitcode: int | None, log: str, max_crash_rays: int
    ) -> None:
        """A worker died (``kind``) on the part ``indices`` of the batch: isolate the ray
        when it is one, else cut the part in two to run again, unless ``max_crash_rays``
        rays are isolated already (then the part is unresolved)."""
        self.deaths.setdefault(kind, {"kind": kind, "cases": len(indices), "exitcode": exitcode})
        if len(self.crashes) >= max_crash_rays:
            self.unresolved.append({"kind": kind, "cases": len(indices)})
        elif len(indices) == 1:
            self.crashes.append(
                {"kind": kind, "index": indices[0], "exitcode": exitcode, "log": log}
            )
        else:
            half = len(indices) // 2
            self.parts += [indices[half:], indices[:half]]  # a stack: the first half runs first

    def next_part(self) -> list[int] | None:
        """The part to run next once nothing of the batch is in flight, else None."""
        if self.pending == 0 and self.parts:
            self.pending = 1
            return self.parts.pop()
        return None

    def unreproduced(self) -> list[dict[str, Any]]:
        """The deaths of the batch that no part reproduced alone (a crash that depends on
        the process's state: what earlier calls built or leaked)."""
        explained = {c["kind"] for c in self.crashes} | {u["kind"] for u in self.unresolved}
        return [d for k, d in sorted(self.deaths.items()) if k not in explained]

    def record(self) -> dict[str, Any]:
        """The batch's results.jsonl record, once every part has answered."""
        job = self.job
        outcome = self.outcome
        outcome.metrics = {k: m.relabel(self.key) for k, m in outcome.metrics.items()}
        record = {
            "format_version": FORMAT_VERSION,
            "kind": "batch",
            "key": self.key,
            **{k: job[k] for k in ("property", "target", "family", "params", "precision")},
            "batch": job["batch"],
            "seed": job["seed"],
            "n_cases": job["n_cases"],
            "outcome": outcome.to_json(),
            "crashes": [{k: v for k, v in c.items() if k != "log"} for c in self.crashes],
            "unresolved": self.unresolved,
            "elapsed": round(self.elapsed, 6),
        }
        unreproduced = self.unreproduced()
        if unreproduced:
            record["unreproduced"] = unreproduced
        if self.fp_environment:
            record["fp_environment"] = self.fp_environment
        return record
