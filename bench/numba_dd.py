"""What a compiled kernel (numba) would gain over the oracle's numpy double-double filters.

    python bench/numba_dd.py [--n 2000 100000] [--runs 5] [--json FILE]

Needs numba (``pip install numba``), which robustray does not depend on: this script is the
measurement behind that choice (docs/benchmarks.md, "A compiled filter kernel").

The oracle's float filters evaluate each expression with :class:`harness.oracle.filters.DD`
over whole arrays, one numpy call per floating-point operation of the error-free transforms.
At the harness's batch sizes (a few thousand rows) each call costs more in overhead than in
arithmetic. This script evaluates one expression of the kind the filters ask, the sign of a
3x3 determinant of doubles (degree 3, the shape of an orientation or edge test), both
ways: with ``DD`` in numpy, and with the same operations in the same order per row in a
numba kernel (round to nearest, no fast-math contraction). Before timing, it checks that both
give the same ``hi``, ``lo``, ``err``, sign and decided flag bit for bit, so the two measure
one computation. It reports the CPU time of each (median of ``--runs``, ``time.process_time``)
and their ratio, and numba's compile time, which every fresh worker process pays once unless
the compiled kernel is cached on disk.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

import numpy as np

from harness.oracle import filters
from harness.oracle.filters import DD, U

_TINY = 2.0**-1000  # DD.sign's absolute floor


def inputs(n: int, seed: int = 0) -> np.ndarray:
    """(9, n) float64: rows a, b, c of n 3x3 matrices of doubles (so that products and sums
    round and every error term of ``DD`` is exercised), a quarter of them nearly singular (c
    the rounded mean of a and b), so that some rows stay undecided."""
    rng = np.random.default_rng(seed)
    m = rng.uniform(-1e3, 1e3, (n, 3, 3))
    near = rng.random(n) < 0.25
    m[near, 2] = (m[near, 0] + m[near, 1]) * 0.5
    return m.reshape(n, 9).T.copy()


def det_numpy(x: np.ndarray) -> tuple[DD, np.ndarray, np.ndarray]:
    """The determinant as the filters evaluate it: DD over whole arrays, then its sign."""
    a0, a1, a2, b0, b1, b2, c0, c1, c2 = x
    m1 = DD.of(b1) * c2 - DD.of(b2) * c1
    m2 = DD.of(b0) * c2 - DD.of(b2) * c0
    m3 = DD.of(b0) * c1 - DD.of(b1) * c0
    d = DD.of(a0) * m1 - DD.of(a1) * m2 + DD.of(a2) * m3
    s, dec = d.sign()
    return d, s, dec


def numba_kernel(numba):
    """The same determinant per row, compiled: returns ``det(x) -> (hi, lo, err, sign, dec)``.

    Each DD is a tuple (hi, lo, err, has_lo, has_err); the flags stand for ``DD``'s None
    parts, and each branch follows the matching branch of :class:`DD`, so the operations
    and their order are the same. Absent error terms are 0.0: adding 0.0 to a non-negative
    float is exact, so the sums equal ``DD``'s sums of the present terms.
    """
    jit = numba.njit(cache=False, fastmath=False)

    # The oracle's own error-free transforms, compiled for scalars: the same operations.
    two_sum = jit(filters.two_sum)
    two_prod = jit(filters.two_prod)

    @jit
    def add(xh, xl, xe, x_lo, x_err, yh, yl, ye, y_lo, y_err):
        s, t = two_sum(xh, yh)
        if not x_lo and not y_lo:
            return s, t, xe + ye, True, x_err or y_err
        v = t
        rounding = 0.0
        if x_lo:
            v, r = two_sum(v, xl)
            rounding = rounding + abs(r)
        if y_lo:
            v, r = two_sum(v, yl)
            rounding = rounding + abs(r)
        hi, lo = two_sum(s, v)
        return hi, lo, (xe + ye) + rounding, True, x_err or y_err or x_lo or y_lo

    @jit
    def mul(xh, xl, xe, x_lo, x_err, yh, yl, ye, y_lo, y_err):
        p, q = two_prod(xh, yh)
        prop = 0.0
        if y_err:
            mag = abs(xh)
            if x_lo:
                mag = mag + abs(xl)
            if x_err:
                mag = mag + xe
            prop = mag * ye
        if x_err:
            mag = abs(yh)
            if y_lo:
                mag = mag + abs(yl)
            prop = prop + mag * xe
        if not x_lo and not y_lo:
            return p, q, prop, True, x_err or y_err
        v = q
        rounding = 0.0
        if y_lo:
            part = xh * yl
            v = v + part
            rounding = rounding + (abs(part) + abs(v)) * U
        if x_lo:
            part = xl * yh
            v = v + part
            rounding = rounding + (abs(part) + abs(v)) * U
        if x_lo and y_lo:
            rounding = rounding + abs(xl) * abs(yl)
        hi, lo = two_sum(p, v)
        return hi, lo, prop + rounding, True, True

    @jit
    def exact(a):
        return a, 0.0, 0.0, False, False

    @jit
    def sub(x, y):
        return add(*x, -y[0], -y[1], y[2], y[3], y[4])

    @jit
    def det(x):
        n = x.shape[1]
        hi = np.empty(n)
        lo = np.empty(n)
        err = np.empty(n)
        sign = np.empty(n, np.int8)
        dec = np.empty(n, np.bool_)
        for i in range(n):
            a0, a1, a2 = x[0, i], x[1, i], x[2, i]
            b0, b1, b2 = x[3, i], x[4, i], x[5, i]
            c0, c1, c2 = x[6, i], x[7, i], x[8, i]
            m1 = sub(mul(*exact(b1), *exact(c2)), mul(*exact(b2), *exact(c1)))
            m2 = sub(mul(*exact(b0), *exact(c2)), mul(*exact(b2), *exact(c0)))
            m3 = sub(mul(*exact(b0), *exact(c1)), mul(*exact(b1), *exact(c0)))
            d = add(
                *sub(mul(*exact(a0), *m1), mul(*exact(a1), *m2)),
                *mul(*exact(a2), *m3),
            )
            hi[i], lo[i], err[i] = d[0], d[1], d[2]
            sign[i] = 1 if d[0] > 0 else (-1 if d[0] < 0 else 0)
            slack = d[2] + abs(d[1])
            dec[i] = abs(d[0]) > 2.0 * slack + _TINY
        return hi, lo, err, sign, dec

    return det


def _same(a: np.ndarray, b: np.ndarray) -> bool:
    return a.dtype == b.dtype and np.array_equal(a.view(np.uint8), b.view(np.uint8))


def _median_cpu(fn, runs: int, reps: int) -> float:
    times = []
    for _ in range(runs):
        t0 = time.process_time()
        for _ in range(reps):
            fn()
        times.append((time.process_time() - t0) / reps)
    return statistics.median(times)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--n", type=int, nargs="+", default=[2000, 100000], help="rows per call")
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--json", type=Path, help="write the figures here too")
    args = ap.parse_args(argv)
    try:
        import numba
    except ImportError:
        print("numba is not installed (pip install numba): nothing to measure", file=sys.stderr)
        return 1
    det = numba_kernel(numba)
    t0 = time.perf_counter()
    det(inputs(8))
    compile_s = time.perf_counter() - t0
    rows = []
    for n in args.n:
        x = inputs(n)
        d, s, dec = det_numpy(x)
        got = det(x)
        for name, want, have in zip(
            ("hi", "lo", "err", "sign", "decided"), (d.hi, d.lo, d.err, s, dec), got, strict=True
        ):
            if not _same(np.asarray(want), np.asarray(have)):
                print(f"n={n}: {name} differs between numpy and numba", file=sys.stderr)
                return 2
        reps = max(1, 1_000_000 // n)  # about a second of numpy per run
        cpu_np = _median_cpu(lambda x=x: det_numpy(x), args.runs, reps)
        cpu_nb = _median_cpu(lambda x=x: det(x), args.runs, reps)
        rows.append(
            {
                "n": n,
                "undecided": int((~dec).sum()),
                "numpy_s": cpu_np,
                "numba_s": cpu_nb,
                "numpy_rows_per_s": n / cpu_np,
                "numba_rows_per_s": n / cpu_nb,
                "ratio": cpu_np / cpu_nb,
            }
        )
    print(f"numba {numba.__version__}, numpy {np.__version__}; compile {compile_s:.2f} s")
    print(f"{'rows':>8} {'undecided':>9} {'numpy rows/s':>14} {'numba rows/s':>14} {'ratio':>7}")
    for r in rows:
        print(
            f"{r['n']:>8} {r['undecided']:>9} {r['numpy_rows_per_s']:>14,.0f} "
            f"{r['numba_rows_per_s']:>14,.0f} {r['ratio']:>7.1f}"
        )
    if args.json:
        out = {"numba": numba.__version__, "numpy": np.__version__, "compile_s": compile_s}
        args.json.write_text(json.dumps({**out, "rows": rows}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
