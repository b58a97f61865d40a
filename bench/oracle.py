"""Oracle speed: decided ray/triangle cases per second, filter vs exact tier, side by side.

Usage: python bench/oracle.py [--n 200000] [--repeats 5] [--dtype float32]

For each family (random, grazing, edge) the same cases run through ``ray_triangle`` with the
filter and with ``force_exact=True``; the figure is the median over ``--repeats`` runs of
decided cases per second, the ratio of the two and the filter-failure rate. A second table
times the exact number types on one exact computation (the triple product behind a t value)
to justify the choice of gmpy2.mpq. Single process; run on an idle core for stable figures.
"""

from __future__ import annotations

import argparse
import statistics
import time
from fractions import Fraction

import numpy as np

from harness.bench import CLOCKS, add_clock_argument
from harness.oracle import ray_triangle


def cases(family: str, n: int, dtype, seed: int = 0):
    rng = np.random.default_rng([seed, len(family)])
    if family == "random":
        p = rng.standard_normal((3, n, 3))
        o = rng.standard_normal((n, 3)) * 3
        d = p.mean(axis=0) - o + rng.standard_normal((n, 3)) * 0.5
    elif family == "grazing":
        p = rng.standard_normal((3, n, 3))
        b = rng.dirichlet([1, 1, 1], size=n)
        target = b[:, 0:1] * p[0] + b[:, 1:2] * p[1] + b[:, 2:3] * p[2]
        nrm = np.cross(p[1] - p[0], p[2] - p[0])
        nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
        t = (p[1] - p[0]) / np.linalg.norm(p[1] - p[0], axis=1, keepdims=True)
        ang = 10.0 ** rng.uniform(-12, -2, size=(n, 1))
        d = t * np.cos(ang) + nrm * np.sin(ang)
        o = target - d * 2
    elif family == "edge":
        p = rng.integers(-64, 64, size=(3, n, 3)) * 2
        target = (p[1] + p[2]) // 2
        o = target + rng.integers(-50, 50, size=(n, 3))
        d = target - o
        d[(d == 0).all(axis=1), 2] = 1
    else:
        raise ValueError(family)
    return [a.astype(dtype) for a in (o, d, p[0], p[1], p[2])] + [np.full(n, np.inf, dtype)]


def rate(args, force_exact: bool, repeats: int, clock=time.perf_counter) -> tuple[float, dict]:
    times = []
    stats = None
    for _ in range(repeats):
        t0 = clock()
        res = ray_triangle(*args[:5], args[5], force_exact=force_exact)
        times.append(clock() - t0)
        stats = res.stats()
    return args[0].shape[0] / statistics.median(times), stats


def number_types(n: int = 3000) -> list[tuple[str, float]]:
    import gmpy2
    import mpmath

    rng = np.random.default_rng(1)
    vals = rng.standard_normal((n, 9)).astype(np.float32).astype(float).tolist()

    def run(conv):
        t0 = time.perf_counter()
        for v in vals:
            a = [conv(x) for x in v]
            (
                a[0] * (a[4] * a[8] - a[5] * a[7])
                - a[1] * (a[3] * a[8] - a[5] * a[6])
                + a[2] * (a[3] * a[7] - a[4] * a[6])
            )
        return n / (time.perf_counter() - t0)

    out = [
        ("float (inexact)", run(float)),
        ("gmpy2.mpq", run(gmpy2.mpq)),
        ("fractions.Fraction", run(Fraction)),
    ]
    with mpmath.workprec(200):  # local precision: never a global mp.prec
        out.append(("mpmath.mpf prec 200 (inexact)", run(mpmath.mpf)))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=200_000)
    ap.add_argument("--n-exact", type=int, default=20_000)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--dtype", choices=["float32", "float64"], default="float32")
    add_clock_argument(ap)
    a = ap.parse_args()
    dtype = np.dtype(a.dtype)
    clock = CLOCKS[a.clock]
    print(f"ray_triangle decided cases/s ({a.dtype}, {a.clock} clock, median of {a.repeats} runs)")
    print(f"{'family':<9} {'filter':>12} {'exact only':>12} {'ratio':>8} {'filter fail':>12}")
    for fam in ("random", "grazing", "edge"):
        args = cases(fam, a.n, dtype)
        fr, st = rate(args, False, a.repeats, clock)
        small = [x[: a.n_exact] for x in args]
        er, _ = rate(small, True, max(1, a.repeats // 2), clock)
        print(
            f"{fam:<9} {fr:>12,.0f} {er:>12,.0f} {fr / er:>7.1f}x "
            f"{st['filter_failure_rate']:>11.2%}"
        )
    print("\nexact number types: 3x3 determinant of float32 inputs, per second")
    for name, r in number_types():
        print(f"  {name:<30} {r:>12,.0f}")


if __name__ == "__main__":
    main()
