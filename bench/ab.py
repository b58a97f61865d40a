"""Check rate of properties on this tree against another revision, in alternating rounds.

Usage: python bench/ab.py REV --property P [--property P ...] [--cases 1000] [--rounds 16]
                         [--target SPEC]

A shared machine's speed can move by a factor of two within minutes, so two benchmark runs
made one after the other compare the machine's moments as much as the code. This script
exports revision ``REV`` (``git archive``) to a temporary directory and times the same check
in both trees in alternating rounds, each a fresh process (``PYTHONPATH`` naming the tree,
so it imports that tree's ``robustray`` and ``harness``), the order swapped every round. A
round generates one batch of ``--cases`` cases of each default family of each property, in
each of its precisions (seed 0, not timed), and times ``check_group`` of the properties of
one case group together, ``check`` of the others, in CPU seconds (``time.process_time``).
With ``--target``, intersector-level properties check that target (its time included: the
target is part of what changed when the change is in robustray's own intersector).

It prints each round's cases/s in both trees, their medians, and the median of the rounds'
ratios (this tree over ``REV``: above 1 is faster) with their spread (the smallest, the
largest, and how many lie within 0.05 of the median), and the ``uptime`` load averages. The
defaults make short rounds and many of them, so that the two trees of a round run within a
few seconds of each other and the median stands on many pairs: on the project's 2-core
machine, 6 rounds of 3,000 cases gave ratios spread from 0.90 to 1.40, and 16 rounds of
1,000 cases from 0.87 to 1.22 with three in four of them within 0.05 of their median.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tarfile
import tempfile
from pathlib import Path

from harness.allocator import MMAP_THRESHOLD, TRIM_THRESHOLD
from harness.bench import load_average

ROOT = Path(__file__).resolve().parents[1]
#: How near the median a round's ratio must be to count as agreeing with it: the spread
#: printed beside the median says how far the machine's drift moved the rounds.
_NEAR = 0.05

# Run in a fresh process of each tree: prints "cases cpu_seconds".
_ROUND = """
import sys, time
from harness.families import gen
from harness.properties import load_catalogue
from robustray.precision import FLOAT32, FLOAT64
registry = load_catalogue()
props = [registry[p] for p in sys.argv[3:]]
n = int(sys.argv[1])
target = None
if sys.argv[2] != "-":
    from harness.targets import load_target
    target = load_target(sys.argv[2])
precs = {"float32": FLOAT32, "float64": FLOAT64}
groups = {}
for p in props:
    groups.setdefault(getattr(p, "case_group", None) or p.id, []).append(p)
cases = seconds = 0
for members in groups.values():
    head = members[0]
    for pname in head.precisions:
        for fam in head.families:
            batch = gen(fam, dict(head.family_params.get(fam, {})), 0, 0, n, precs[pname])
            t0 = time.process_time()
            if len(members) > 1:
                type(head).check_group(members, batch, target)
            else:
                head.check(batch, target)
            seconds += time.process_time() - t0
            cases += batch.n_cases
print(cases, seconds)
"""


def _export(rev: str, into: Path) -> None:
    archive = into / "tree.tar"
    subprocess.run(
        ["git", "-C", str(ROOT), "archive", "--format=tar", "-o", str(archive), rev], check=True
    )
    with tarfile.open(archive) as tar:
        tar.extractall(into / "tree", filter="data")
    archive.unlink()


def _round(tree: Path, cases: int, props: list[str], target: str | None) -> float:
    # Both trees' processes run with the malloc settings of a campaign worker
    # (harness.allocator), set through glibc's environment variables so that a revision from
    # before that module gets them too.
    env = dict(
        os.environ,
        PYTHONPATH=str(tree),
        MALLOC_MMAP_THRESHOLD_=str(MMAP_THRESHOLD),
        MALLOC_TRIM_THRESHOLD_=str(TRIM_THRESHOLD),
    )
    out = subprocess.run(
        [sys.executable, "-c", _ROUND, str(cases), target or "-", *props],
        env=env,
        cwd=tree,
        check=True,
        capture_output=True,
        text=True,
    ).stdout.split()
    return int(out[0]) / float(out[1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("rev", help="the revision to compare this tree with (e.g. HEAD~3)")
    ap.add_argument("--property", action="append", required=True, dest="properties")
    ap.add_argument("--cases", type=int, default=1000, help="cases per family batch")
    ap.add_argument("--rounds", type=int, default=16)
    ap.add_argument("--target", help="target spec for intersector-level properties (robustray)")
    args = ap.parse_args()
    print(f"load before: {load_average()}", flush=True)
    rates: dict[str, list[float]] = {"this tree": [], args.rev: []}
    with tempfile.TemporaryDirectory() as tmp:
        _export(args.rev, Path(tmp))
        trees = {"this tree": ROOT, args.rev: Path(tmp) / "tree"}
        names = list(trees)
        for k in range(args.rounds):
            for name in names if k % 2 == 0 else names[::-1]:
                rates[name].append(_round(trees[name], args.cases, args.properties, args.target))
            print(
                f"round {k + 1}: "
                + ", ".join(f"{name} {rates[name][-1]:,.0f}" for name in names)
                + " cases/s",
                flush=True,
            )
    ratios = [a / b for a, b in zip(rates["this tree"], rates[args.rev], strict=True)]
    for name in names:
        print(f"{name}: median {statistics.median(rates[name]):,.0f} cases/s")
    median = statistics.median(ratios)
    near = sum(abs(r - median) <= _NEAR for r in ratios)
    print(
        f"ratio this tree / {args.rev}: median {median:.3f} over {len(ratios)} (rounds "
        f"{min(ratios):.3f} to {max(ratios):.3f}, {near} within {_NEAR} of the median)"
    )
    print(f"load after: {load_average()}")


if __name__ == "__main__":
    main()
