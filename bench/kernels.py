"""Rays per second against one triangle: robustray's watertight kernel (with and without its
error bounds, v4 and v3 edge functions), numpy float32 Moller-Trumbore and Embree (embreex,
robust scene), all on the same 10^6 rays in the same run; medians of several runs.

    python bench/kernels.py [--n 1000000] [--runs 5]

Figures are ratios within one run; absolute rays/s depend on the machine and its load.
"""

from __future__ import annotations

import random
import statistics
import time

import numpy as np

from harness.bench import array_arguments
from robustray import intersect_triangle

# Pause before each timed call: Embree's worker threads keep spinning for a moment after a
# call, and on a small machine they slow down whatever runs next.
_SETTLE = 0.25


def _median_seconds(cases: dict, runs: int) -> dict:
    """Median time of each case; the cases are interleaved round by round so that a change
    in the (shared) machine's load affects every case alike, in a fresh (seeded) order each
    round so that no case always runs right after the same neighbour (the first case after
    embreex paid for re-faulting the memory embreex released: a fixed order made "v4 with
    bounds" look 30-60% slower than the same code measured in another position)."""
    for fn in cases.values():
        fn()  # warm-up
    times = {name: [] for name in cases}
    order = list(cases)
    rng = random.Random(0)
    for _ in range(runs):
        rng.shuffle(order)
        for name in order:
            time.sleep(_SETTLE)
            t0 = time.perf_counter()
            cases[name]()
            times[name].append(time.perf_counter() - t0)
    return {name: statistics.median(ts) for name, ts in times.items()}


def moller_trumbore(o, d, tmax, p0, p1, p2):
    """Textbook Moller-Trumbore in numpy float32, no epsilon (the naive baseline)."""
    e1, e2 = p1 - p0, p2 - p0
    pv = np.cross(d, e2)
    det = pv @ e1
    inv = np.float32(1) / det
    tv = o - p0
    u = (tv * pv).sum(axis=1) * inv
    qv = np.cross(tv, e1)
    v = (d * qv).sum(axis=1) * inv
    t = (qv @ e2) * inv
    hit = (det != 0) & (u >= 0) & (v >= 0) & (u + v <= 1) & (t > 0) & (t <= tmax)
    return np.where(hit, t, np.float32(np.inf))


def rays(n: int, rng):
    p0 = np.array([0, 0, 0], np.float32)
    p1 = np.array([1, 0, 0], np.float32)
    p2 = np.array([0, 1, 0], np.float32)
    target = np.c_[rng.uniform(-0.2, 1.2, (n, 2)), np.zeros(n)]
    o = (target + rng.normal(size=(n, 3)) * [0.3, 0.3, 1] + [0, 0, 2]).astype(np.float32)
    d = (target - o).astype(np.float32)
    return o, d, np.full(n, np.inf, np.float32), p0, p1, p2


def main() -> None:
    args = array_arguments(__doc__)
    rng = np.random.default_rng(0)
    o, d, tmax, p0, p1, p2 = rays(args.n, rng)
    with np.errstate(all="ignore"):
        cases = {
            "robustray v4 with bounds": lambda: intersect_triangle(o, d, tmax, p0, p1, p2),
            "robustray v4 without bounds": lambda: intersect_triangle(
                o, d, tmax, p0, p1, p2, bounds=False
            ),
            "robustray v3 with bounds": lambda: intersect_triangle(
                o, d, tmax, p0, p1, p2, edge_form="v3"
            ),
            "robustray v3 without bounds": lambda: intersect_triangle(
                o, d, tmax, p0, p1, p2, edge_form="v3", bounds=False
            ),
            "numpy float32 Moller-Trumbore": lambda: moller_trumbore(o, d, tmax, p0, p1, p2),
        }
        robust_default = None
        try:
            from embreex import mesh_construction, rtcore_scene

            default_scene = rtcore_scene.EmbreeScene()
            robust_default = getattr(default_scene, "robust", "not exposed")
            scene = rtcore_scene.EmbreeScene(robust=True)
            mesh_construction.TriangleMesh(
                scene, np.stack([p0, p1, p2]), np.array([[0, 1, 2]], np.int32)
            )

            def embree():
                # embreex overwrites the distance array it is given: pass a fresh copy.
                return scene.run(o, d, dists=tmax.copy(), output=1)

            cases["embreex (robust=True)"] = embree
        except ImportError as exc:
            print(f"embreex unavailable ({exc}); skipping its row")
        times = _median_seconds(cases, args.runs)
    print(f"{args.n} rays, one triangle, median of {args.runs} runs")
    if robust_default is not None:
        print(f"EmbreeScene() robust default at run time: {robust_default}")
    for name, secs in times.items():
        print(f"  {name:32s} {args.n / secs / 1e6:8.2f} M rays/s  ({secs * 1e3:7.1f} ms)")
    w, wo = times["robustray v4 with bounds"], times["robustray v4 without bounds"]
    print(f"bounds overhead (v4): {100 * (w / wo - 1):+.1f}%")
    w3, wo3 = times["robustray v3 with bounds"], times["robustray v3 without bounds"]
    print(f"bounds overhead (v3): {100 * (w3 / wo3 - 1):+.1f}%")
    if "embreex (robust=True)" in times:
        e = times["embreex (robust=True)"]
        print(f"robustray v4 / embreex rate: {e / w:.2f} (target >= 0.33)")
        print(f"robustray v3 / embreex rate: {e / w3:.2f}")


if __name__ == "__main__":
    main()
