"""The campaign the ``interruptions`` and ``states`` parts interrupt or damage, its
uninterrupted reference run, and the comparison of a resumed directory with that run."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

from .tally import CLI

#: The campaign every interruption and damaged state is measured on: failing and passing
#: properties of the built-in target, several batches per task, shrinking on.
CAMPAIGN = [
    "campaign",
    "--target",
    "robustray",
    "--property",
    "tri.watertight_edge",
    "--property",
    "tri.tmax",
    "--property",
    "tri.p_error",
    "--cases",
    "6000",
    "--batch-size",
    "500",
    "--workers",
    "2",
    "--seed",
    "3",
    "--shrink-budget",
    "3",
]


def records(out: Path) -> dict[str, tuple]:
    """Each stored batch's key -> what it found (times left out)."""
    recs = {}
    path = out / "results.jsonl"
    for line in path.read_text().splitlines() if path.exists() else []:
        rec = json.loads(line)
        o = rec.get("outcome") or {}
        recs[rec["key"]] = (
            rec.get("kind"),
            o.get("cases"),
            o.get("violations"),
            tuple(o.get("failures") or ()),
            o.get("undecided"),
        )
    return recs


def rows(out: Path) -> list[tuple]:
    """The summary's rows without their times and shrunk floats."""
    path = out / "summary.json"
    if not path.exists():
        return []
    stored = json.loads(path.read_text())["properties"]
    return sorted(
        (
            r["id"],
            r["target"],
            r["status"],
            r["cases"],
            r["violations"],
            r["undecided"],
            len(r["counterexamples"]),
        )
        for r in stored
    )


def same(ref: Path, out: Path, *, once: bool = True) -> list[str]:
    """What tells the resumed directory ``out`` from the reference ``ref``: its records, a
    batch stored twice (unless not ``once``), its summary rows, a missing report, leftover
    temporary files. Empty when they agree."""
    problems = []
    a, b = records(ref), records(out)
    if a != b:
        missing = sorted(set(a) - set(b))[:3]
        extra = sorted(set(b) - set(a))[:3]
        changed = sorted(k for k in set(a) & set(b) if a[k] != b[k])[:3]
        problems.append(f"records differ (missing {missing}, extra {extra}, changed {changed})")
    lines = (out / "results.jsonl").read_text().splitlines()
    if once and len(lines) != len({json.loads(x)["key"] for x in lines}):
        problems.append("a batch is stored twice")
    if rows(ref) != rows(out):
        problems.append("summary rows differ")
    if not (out / "report.html").exists():
        problems.append("no report")
    leftovers = [p.name for p in out.rglob(".*.tmp-*")]
    if leftovers:
        problems.append(f"temporary files left: {leftovers[:3]}")
    return problems


def resume(out: Path) -> subprocess.CompletedProcess:
    """Run (or resume) :data:`CAMPAIGN` into ``out``, from ``out``'s parent folder."""
    return subprocess.run(
        [*CLI, *CAMPAIGN, "--out", str(out)],
        cwd=out.parent,
        capture_output=True,
        text=True,
        timeout=900,
        check=False,
    )


def reference(work: Path) -> tuple[Path, int]:
    """The uninterrupted run under ``work``: its directory and exit code."""
    ref = work / "reference"
    return ref, resume(ref).returncode
