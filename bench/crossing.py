"""The exact crossing predicate: its speed, and what it says about families and findings.

Usage: python bench/crossing.py [WHAT] [--n N] [--repeats R] [--family F] [--clock cpu]
       [--property P] [--targets T ...]

WHAT is one of

- ``speed`` (default): cases/s of :func:`harness.oracle.crossing` on N cases (default 10^5)
  of a family (default ``vertex``), float32 and float64, the median of R runs, beside the
  fraction of cases the float filters decided alone and the same cases with
  ``force_exact=True``;
- ``families``: for N cases (default 5,000) of each must-hit family (edge, vertex, far over
  edge and vertex, inside_mesh on the icosphere and on pbrt's uv sphere), both precisions,
  how often the construction's ``must_hit`` flag agrees with the predicate, and the
  predicate's reasons where they disagree;
- ``findings``: the predicate on every stored tri.watertight_* and mesh.no_leak
  counterexample under docs/findings/verify, shrunk (``case``) and original
  (``original_case``);
- ``property``: what the predicate costs a property's check: cases/s of ``check`` of a
  property (default ``tri.watertight_vertex``) on N cases (default 20,000) of each of its
  default families, per target (default robustray, mt32 and embree), the median of R runs,
  beside the fraction of cases the target missed (the predicate runs on the guaranteed rays
  a target misses, so its cost grows with that fraction).

Every speed figure is printed with the load averages before and after it (the machine may be
shared).
"""

from __future__ import annotations

import argparse
import glob
import json
import statistics
from collections import Counter
from pathlib import Path

import numpy as np

from harness.bench import CLOCKS, add_clock_argument, load_average
from harness.families import CaseBatch, gen
from harness.oracle import crossing
from harness.oracle.crossing import KINDS, NO_WINDING, REASONS
from harness.properties import get_property, load_catalogue
from harness.properties.scenes import SceneRunner
from harness.targets import load_target
from robustray import FLOAT32, FLOAT64

ROOT = Path(__file__).resolve().parent.parent
MUST_HIT_FAMILIES = [
    ("edge", {}, False),
    ("vertex", {}, False),
    ("far", {"base": "edge"}, False),
    ("far", {"base": "vertex"}, False),
    ("inside_mesh", {}, False),
    ("inside_mesh", {"mesh": "uv"}, False),
    ("inside_mesh", {"mesh": "uv"}, True),
]


def _run(batch: CaseBatch, **kw):
    f = batch.flat()
    return f, crossing(f["vertices"], batch.faces, f["origins"], f["directions"], f["tmax"], **kw)


def speed(args) -> None:
    clock = CLOCKS[args.clock]
    print(
        f"crossing() on {args.n:,} {args.family} cases ({args.clock} clock, median of "
        f"{args.repeats} runs)"
    )
    print(
        f"{'prec':<8} {'cases/s':>10} {'exact only':>11} {'filter-only rows':>17}  "
        f"{'exact evaluations':<40} load before / after"
    )
    for prec in (FLOAT32, FLOAT64):
        batch = gen(args.family, {}, 0, 0, args.n, prec)
        before = load_average()
        times = []
        for _ in range(args.repeats):
            t0 = clock()
            _, res = _run(batch)
            times.append(clock() - t0)
        small = batch.take(np.arange(min(args.n, args.n_exact)))
        t0 = clock()
        _run(small, force_exact=True)
        exact_rate = small.n_cases / (clock() - t0)
        st = res.stats()
        decided = st["filter_decided"] / max(1, st["cases"] - st["nonfinite"])
        ev = ", ".join(f"{k} {e}/{n}" for k, (n, e) in res.evaluations.items() if n)
        rate = args.n / statistics.median(times)
        print(
            f"{prec.name:<8} {rate:>10,.0f} {exact_rate:>11,.0f} {decided:>16.1%}  "
            f"{ev:<40} {before} / {load_average()}"
        )


def families(args) -> None:
    print(
        f"{'family':<26} {'prec':<8} {'cases':>6} {'flag':>6} {'pred':>6} {'agree':>8}  "
        "predicate on disagreements (flag -> predicate: reason)"
    )
    for name, params, parity in MUST_HIT_FAMILIES:
        for prec in (FLOAT32, FLOAT64):
            batch = gen(name, params, 0, 0, args.n, prec)
            f, res = _run(batch, parity=parity)
            flag = f["must_hit"]
            bad = np.flatnonzero(flag != res.must_hit)
            why = Counter(
                f"{flag[i]:d}->{res.must_hit[i]:d}: {REASONS[res.reason[i]]}"
                f"/{REASONS[res.mesh_reason[i]]}"
                for i in bad
            )
            label = name + (f" {params}" if params else "") + (" parity" if parity else "")
            print(
                f"{label:<26} {prec.name:<8} {flag.size:>6} {flag.mean():>6.3f} "
                f"{res.must_hit.mean():>6.3f} {1 - bad.size / flag.size:>8.2%}  "
                f"{dict(why.most_common(4))} first {bad[:3].tolist()}"
            )


def _winding(w) -> str:
    return "-" if w == NO_WINDING else str(int(w))


def findings(args) -> None:
    pattern = str(ROOT / "docs" / "findings" / "verify") + "/*/"
    files = sorted(glob.glob(pattern + "tri.watertight_*.json"))
    files += sorted(glob.glob(pattern + "mesh.no_leak*.json"))
    print(
        f"{'counterexample':<58} {'form':<9} {'flag':>5} {'must':>5} {'kind':<9} "
        f"{'reason':<16} {'wind':>4}  {'mesh':<16} {'mesh wind':>9}"
    )
    for path in files:
        record = json.loads(Path(path).read_text())
        for form, key in (("shrunk", "case"), ("original", "original_case")):
            batch = CaseBatch.from_json(record[key])
            f, r = _run(batch)
            print(
                f"{Path(path).parent.name + '/' + record['property']:<58} {form:<9} "
                f"{f['must_hit'][0]!s:>5} {r.must_hit[0]!s:>5} {KINDS[r.kind[0]]:<9} "
                f"{REASONS[r.reason[0]]:<16} {_winding(r.winding[0]):>4}  "
                f"{REASONS[r.mesh_reason[0]]:<16} {_winding(r.mesh_winding[0]):>9}"
            )


def prop_speed(args) -> None:
    clock = CLOCKS[args.clock]
    load_catalogue()
    prop = get_property(args.property)
    print(
        f"{prop.id}.check on {args.n:,} cases per family ({args.clock} clock, median of "
        f"{args.repeats} runs)"
    )
    print(f"{'target':<12} {'family':<22} {'cases/s':>10} {'missed':>8}  load before / after")
    for spec in args.targets:
        target = load_target(spec)
        for fam in prop.families:
            params = dict(prop.family_params.get(fam, {}))
            batch = gen(fam, params, 0, 0, args.n, FLOAT32)
            ans = SceneRunner(batch, target).intersect(batch.origins, batch.directions, batch.tmax)
            missed = float(np.mean(~ans.hit & batch.must_hit.reshape(-1)))
            before = load_average()
            times = []
            for _ in range(args.repeats):
                t0 = clock()
                prop.check(batch, target)
                times.append(clock() - t0)
            label = fam + (f" {params}" if params else "")
            print(
                f"{spec:<12} {label:<22} {args.n / statistics.median(times):>10,.0f} "
                f"{missed:>8.2%}  {before} / {load_average()}"
            )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "what", nargs="?", choices=["speed", "families", "findings", "property"], default="speed"
    )
    ap.add_argument(
        "--n", type=int, default=None, help="cases per run (speed 10^5, families 5,000)"
    )
    ap.add_argument("--n-exact", type=int, default=10_000, help="cases of the force_exact run")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--family", default="vertex")
    ap.add_argument("--property", default="tri.watertight_vertex", help="property (property)")
    ap.add_argument(
        "--targets",
        nargs="+",
        default=["robustray", "mt32", "embree"],
        help="targets (property)",
    )
    add_clock_argument(ap)
    args = ap.parse_args()
    if args.n is None:
        args.n = {"speed": 100_000, "property": 20_000}.get(args.what, 5_000)
    run = {"speed": speed, "families": families, "findings": findings, "property": prop_speed}
    run[args.what](args)


if __name__ == "__main__":
    main()
