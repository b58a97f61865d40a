"""Generation speed of every case family (cases per second), median of several runs.

Usage: python bench/families.py [--cases 1000000] [--repeats 3] [--prec float32]

Reported beside each rate is its ratio to the "random" family measured in the same run
(the baseline), so figures from different machines or loads can be compared.
"""

from __future__ import annotations

import argparse
import statistics
import time

from harness.families import FAMILIES, gen
from robustray.precision import FLOAT32, FLOAT64


def rate(name: str, n: int, prec, repeats: int) -> float:
    times = []
    for k in range(repeats):
        t0 = time.perf_counter()
        gen(name, {}, 0, k, n, prec)
        times.append(time.perf_counter() - t0)
    return n / statistics.median(times)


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
    print(f"{'family':20s} {'cases/s':>12s} {'vs random':>10s}  ({prec.name}, n={args.cases})")
    for name in names:
        r = base if name == "random" else rate(name, args.cases, prec, args.repeats)
        print(f"{name:20s} {r:12,.0f} {r / base:10.2f}")


if __name__ == "__main__":
    main()
