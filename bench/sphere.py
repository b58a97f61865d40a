"""Speed of intersect_sphere (v3 EFloat, v4 Interval) against a plain float32 quadratic.

Usage::

    python bench/sphere.py                 # 10^6 rays, median of 5 runs each
    python bench/sphere.py --n 200000 --runs 7
    python bench/sphere.py --rates         # also the grazing-loss rates (exact oracle)

The baseline is the textbook test without bounds, in float32 numpy in the same process:
``b = d.o``, ``c = o.o - r^2``, ``disc = b^2 - a c``, ``t = (-b -+ sqrt(disc)) / a``. Figures
are rays per second (median of the runs) and the ratio baseline / kernel (how many times
slower the bounded kernel is). ``--rates`` measures, with the exact oracle, the fraction of
true hits that each variant reports as a miss on grazing rays (impact parameter r (1 - delta),
delta log-uniform in [1e-12, 1e-1]) and on pbrt's random spheres (origins up to 1e8).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from harness.bench import median_seconds
from robustray import FLOAT32, FLOAT64, intersect_sphere


def baseline(o, d, r):
    """Plain float32 ray/sphere (no bounds): nearest root in (0, inf)."""
    with np.errstate(all="ignore"):
        a = np.einsum("ij,ij->i", d, d)
        b = np.einsum("ij,ij->i", d, o)
        c = np.einsum("ij,ij->i", o, o) - r * r
        disc = b * b - a * c
        s = np.sqrt(disc)
        t0 = (-b - s) / a
        t1 = (-b + s) / a
        t = np.where(t0 > 0, t0, t1)
        return (disc >= 0) & (t > 0), t


def rays(n, rng, dtype):
    o = rng.normal(size=(n, 3)) * 5
    target = rng.uniform(-1, 1, size=(n, 3))
    return o.astype(dtype), (target - o).astype(dtype)


def speed(n, runs):
    rng = np.random.default_rng(0)
    print(f"rays/s, median of {runs} runs on {n} rays (ratio = baseline speed / kernel speed)")
    o32, d32 = rays(n, rng, np.float32)
    r32 = np.float32(1)
    base = median_seconds(lambda: baseline(o32, d32, r32), runs)
    print(f"  baseline float32 quadratic, no bounds : {n / base:12.3e}")
    for prec in (FLOAT32, FLOAT64):
        o, d = o32.astype(prec.dtype), d32.astype(prec.dtype)
        tmax = np.full(n, np.inf, prec.dtype)
        for variant in ("v4", "v3"):
            el = median_seconds(
                lambda o=o, d=d, tmax=tmax, prec=prec, variant=variant: intersect_sphere(
                    o, d, tmax, prec.type(1), variant=variant
                ),
                runs,
            )
            print(
                f"  intersect_sphere {variant} {prec.name:7s}         : {n / el:12.3e}"
                f"   ratio {el / base:6.1f}x slower"
            )


def rates():
    from tests.properties.test_sphere_vs_oracle import family_rays, grazing_rays, loss_report

    print("true hits reported as misses (exact oracle)")
    for prec in (FLOAT32, FLOAT64):
        rng = np.random.default_rng(5)
        o, d, tmax, r, delta = grazing_rays(rng, prec, 4000)
        for variant in ("v4", "v3"):
            true, lost, unexplained = loss_report(o, d, tmax, r, prec, variant)
            print(
                f"  grazing, {prec.name} {variant}: {lost} of {true} lost "
                f"({100 * lost / true:.2f}%), unexplained {len(unexplained)}"
            )
        for lo, hi in ((1e-12, 1e-9), (1e-9, 1e-6), (1e-6, 1e-3), (1e-3, 1e-1)):
            m = (delta >= lo) & (delta < hi)
            parts = []
            for variant in ("v4", "v3"):
                true, lost, _ = loss_report(o[m], d[m], tmax[m], r, prec, variant)
                parts.append(f"{variant} {lost}/{true}")
            print(f"    delta in [{lo:.0e}, {hi:.0e}): " + ", ".join(parts))
        o, d, tmax, radius, _, _ = family_rays("sphere_random", {}, prec, 4000, seed=1)
        for variant in ("v4", "v3"):
            true, lost, _ = loss_report(o, d, tmax, radius, prec, variant)
            print(
                f"  sphere_random (pbrt's distribution), {prec.name} {variant}: {lost} of "
                f"{true} lost ({100 * lost / true:.2f}%)"
            )


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=1_000_000)
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--rates", action="store_true")
    ap.add_argument("--no-speed", action="store_true")
    args = ap.parse_args()
    if not args.no_speed:
        speed(args.n, args.runs)
    if args.rates:
        rates()


if __name__ == "__main__":
    main()
