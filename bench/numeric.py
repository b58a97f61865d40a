"""Speed of vectorised Interval add, multiply and DifferenceOfProducts on 10^6 elements,
against plain numpy float32 arithmetic on the same data in the same run (medians of runs).

    python bench/numeric.py [--n 1000000] [--runs 5]
"""

from __future__ import annotations

import numpy as np

from harness.bench import array_arguments, median_seconds
from robustray import interval as iv
from robustray.interval import Interval


def main() -> None:
    args = array_arguments(__doc__)
    rng = np.random.default_rng(0)
    n = args.n
    x = [rng.uniform(-2, 2, n).astype(np.float32) for _ in range(8)]
    ivs = [Interval(x[2 * k], x[2 * k + 1]) for k in range(4)]
    a, b, c, d = ivs
    cases = [
        ("add", lambda: x[0] + x[2], lambda: a + b),
        ("multiply", lambda: x[0] * x[2], lambda: a * b),
        (
            "difference_of_products",
            lambda: x[0] * x[2] - x[4] * x[6],
            lambda: iv.difference_of_products(a, b, c, d),
        ),
        (
            "difference_of_products_conservative",
            lambda: x[0] * x[2] - x[4] * x[6],
            lambda: iv.difference_of_products_conservative(a, b, c, d),
        ),
    ]
    print(f"n = {n}, median of {args.runs} runs, float32")
    print(f"{'operation':38s} {'numpy Mop/s':>12s} {'Interval Mop/s':>15s} {'slowdown':>9s}")
    for name, base, interval in cases:
        tb = median_seconds(base, args.runs)
        ti = median_seconds(interval, args.runs)
        print(f"{name:38s} {n / tb / 1e6:12.1f} {n / ti / 1e6:15.2f} {ti / tb:8.1f}x")


if __name__ == "__main__":
    main()
