"""Generation speed of every case family (cases per second), median of several runs.

Usage: python bench/families.py [--cases 1000000] [--repeats 3] [--prec float32] [--only ...]

Reported beside each rate is its ratio to the "random" family measured in the same run
(the baseline), so figures from different machines or loads can be compared.

A case is one ray for scene families and one operand case for operand families; some
operand cases hold many elements (an ``arena_sequences`` case is a sequence of 48
allocation requests, a ``blocked_arrays`` case one array of u x v elements, a
``rounding_chains`` case a chain of ``length`` roundings), so the elements per second are
printed too, with their unit.
"""

from __future__ import annotations

import argparse
import statistics
import time

from harness.families import FAMILIES, gen
from robustray.precision import FLOAT32, FLOAT64


def _elements(name: str, batch) -> tuple[int, str]:
    """How many elements a batch holds, and their unit (a case is one ray for scenes)."""
    a = getattr(batch, "arrays", None)
    if name == "arena_sequences":
        return a["bytes"].size, "requests"
    if name == "blocked_arrays":
        return int((a["u_res"] * a["v_res"]).sum()), "array elements"
    if name == "rounding_chains":
        return int(a["length"].sum()), "roundings"
    if name == "interval_operands":
        return a["value"].size, "intervals"
    return batch.n_cases, "rays" if a is None else "cases"


def rate(name: str, n: int, prec, repeats: int) -> tuple[float, float, str]:
    """(cases/s, elements/s, unit): n over the median time of ``repeats`` batches."""
    times, elements = [], 0
    for k in range(repeats):
        t0 = time.perf_counter()
        batch = gen(name, {}, 0, k, n, prec)
        times.append(time.perf_counter() - t0)
        count, unit = _elements(name, batch)
        elements += count
    med = statistics.median(times)
    return batch.n_cases / med, elements / repeats / med, unit


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--cases", type=int, default=1_000_000)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--prec", choices=["float32", "float64"], default="float32")
    ap.add_argument("--only", nargs="*", default=None)
    args = ap.parse_args()
    prec = FLOAT32 if args.prec == "float32" else FLOAT64
    names = args.only or sorted(FAMILIES)
    base = rate("random", args.cases, prec, args.repeats)
    print(
        f"{'family':20s} {'cases/s':>12s} {'vs random':>10s} {'elements/s':>14s}  "
        f"({prec.name}, n={args.cases})"
    )
    for name in names:
        r, e, unit = base if name == "random" else rate(name, args.cases, prec, args.repeats)
        print(f"{name:20s} {r:12,.0f} {r / base[0]:10.2f} {e:14,.0f}  {unit}", flush=True)


if __name__ == "__main__":
    main()
