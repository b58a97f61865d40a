"""Shrinking: the stored counterexamples of a results directory shrunk again, with a leaf's
candidates judged joined into one batch and judged one at a time, side by side.

Usage: python bench/shrink.py RESULTS_DIR [--shrink-time 4] [--every 1] [--out FILE]

Each counterexample's case as it was generated (``original_case``) is shrunk in a worker
process, as a campaign shrinks it (a first one freely, a worst one keeping its score), within
``--shrink-time`` seconds of shrink loop, twice: with the candidates joined (what a
campaign does) and alone (the job's ``joined: false``), the order of the two swapped from
one counterexample to the next. ``--every K`` takes every K-th file (sorted by name).

Per counterexample it prints both runs' checks, wall seconds (the job's round trip),
whether the search reached its fixpoint, and the simplicity of the shrunk case: the summed
significant bits of its float leaves and how many are nonzero (fewer is simpler). The totals
come last, with the ratio of the wall times (alone over joined: above 1, joining is faster)
and the ``uptime`` load averages. The deep preset gives a job about 4 s of shrink loop (its
120 s budget over some 60 jobs on 2 workers); the quick preset well under 1 s.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from harness.bench import load_average
from harness.campaign.pool import Pool
from harness.campaign.shrink import complexity, leaves


def _simplicity(case: dict[str, Any]) -> tuple[int, int]:
    ranks = [complexity(x) for _, x, _ in leaves(case)]
    return sum(r[1] for r in ranks), sum(r[0] > 0 for r in ranks)


def _job(cx: dict[str, Any], contract: Any, shrink_time: float, joined: bool) -> dict[str, Any]:
    """The shrink job of counterexample ``cx`` with the campaign's contract terms."""
    job = {
        "op": "shrink",
        "property": cx["property"],
        "target": cx["target"],
        "family": cx["family"],
        "case": cx["original_case"],
        "contract": contract,
        "shrink_time": shrink_time,
        "joined": joined,
    }
    if cx.get("role") == "worst":
        job["keep_score"] = True
    return job


def _run(pool: Pool, job: dict[str, Any], timeout: float) -> dict[str, Any]:
    start = time.perf_counter()
    pool.submit("shrink", job, timeout)
    events = []
    while not events:
        events = pool.wait(1.0)
    wall = time.perf_counter() - start
    ev = events[0]
    if ev.kind != "ok":
        raise SystemExit(f"shrink of {job['property']} failed: {ev.kind} {ev.reply}")
    result = ev.reply["result"]
    bits, nonzero = _simplicity(result["case"])
    stats = result["shrink"] or {}
    return {
        "wall": wall,
        "checks": stats.get("checks", 0),
        "fixpoint": bool(stats.get("fixpoint")),
        "bits": bits,
        "nonzero": nonzero,
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("results", type=Path)
    ap.add_argument("--shrink-time", type=float, default=4.0)
    ap.add_argument("--every", type=int, default=1)
    ap.add_argument("--out", type=Path, help="write the rows as JSON here too")
    args = ap.parse_args(argv)
    files = sorted((args.results / "counterexamples").glob("*.json"))[:: args.every]
    if not files:
        raise SystemExit(f"no counterexamples under {args.results / 'counterexamples'}")
    campaign = json.loads((args.results / "campaign.json").read_text())
    spec = campaign.get("spec", {})
    plugins, contract = spec.get("plugins", []), spec.get("contract")
    print(f"load before: {load_average()}")
    rows = []
    with tempfile.TemporaryDirectory(prefix="robustray-bench-shrink-") as logs:
        pool = Pool(1, plugins, Path(logs))
        try:
            for k, path in enumerate(files):
                cx = json.loads(path.read_text())
                if "original_case" not in cx or cx.get("role") not in ("first", "worst"):
                    continue
                order = (True, False) if k % 2 == 0 else (False, True)
                got = {}
                for joined in order:
                    job = _job(cx, contract, args.shrink_time, joined)
                    got[joined] = _run(pool, job, 60 + 4 * args.shrink_time)
                rows.append({"file": path.name, "joined": got[True], "alone": got[False]})
                j, a = got[True], got[False]
                print(
                    f"{path.name[:58]:58} checks {a['checks']:>6} {j['checks']:>6}  wall "
                    f"{a['wall']:6.2f} {j['wall']:6.2f}  fixpoint {a['fixpoint']:d} "
                    f"{j['fixpoint']:d}  bits {a['bits']:>4} {j['bits']:>4}  nonzero "
                    f"{a['nonzero']:>3} {j['nonzero']:>3}",
                    flush=True,
                )
        finally:
            pool.close()
    print("(each pair: alone, joined)")
    for key in ("wall", "checks", "fixpoint", "bits", "nonzero"):
        a = sum(r["alone"][key] for r in rows)
        j = sum(r["joined"][key] for r in rows)
        print(f"total {key:8}  alone {a:10.2f}  joined {j:10.2f}")
    alone_wall = sum(r["alone"]["wall"] for r in rows)
    joined_wall = sum(r["joined"]["wall"] for r in rows)
    print(f"wall ratio alone / joined: {alone_wall / joined_wall:.2f} over {len(rows)} cases")
    print(f"load after: {load_average()}")
    if args.out:
        args.out.write_text(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
