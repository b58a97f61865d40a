"""BVH build time and closest-hit rays/s: robustray's arena-backed BVH against embreex.

Run: /work/venv/bin/python bench/bvh.py [--subdiv 6] [--rays 1000000] [--repeats 3]

The mesh is an icosphere (20 * 4^subdiv triangles: 81920 at the default), the rays start on
a sphere of radius 3 and aim at random points inside the unit ball, so most of them hit.
Both intersectors get the same float32 rays. Figures are medians of ``--repeats`` runs;
the ratio robustray / embreex is the number to read (speed is never asserted in tests).
"""

from __future__ import annotations

import argparse
import cProfile
import pstats
import statistics
import sys
import time

import numpy as np


def icosphere(subdiv: int) -> tuple[np.ndarray, np.ndarray]:
    """A unit icosphere: float32 vertices (V, 3), int32 faces (20 * 4^subdiv, 3)."""
    g = (1 + 5**0.5) / 2
    v = np.array(
        [
            [-1, g, 0],
            [1, g, 0],
            [-1, -g, 0],
            [1, -g, 0],
            [0, -1, g],
            [0, 1, g],
            [0, -1, -g],
            [0, 1, -g],
            [g, 0, -1],
            [g, 0, 1],
            [-g, 0, -1],
            [-g, 0, 1],
        ],
        dtype=np.float64,
    )
    f = np.array(
        [
            [0, 11, 5],
            [0, 5, 1],
            [0, 1, 7],
            [0, 7, 10],
            [0, 10, 11],
            [1, 5, 9],
            [5, 11, 4],
            [11, 10, 2],
            [10, 7, 6],
            [7, 1, 8],
            [3, 9, 4],
            [3, 4, 2],
            [3, 2, 6],
            [3, 6, 8],
            [3, 8, 9],
            [4, 9, 5],
            [2, 4, 11],
            [6, 2, 10],
            [8, 6, 7],
            [9, 8, 1],
        ],
        dtype=np.int64,
    )
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    for _ in range(subdiv):
        # One midpoint per undirected edge, shared by the two faces that use the edge.
        edges = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
        key = np.sort(edges, axis=1)
        uniq, inv = np.unique(key, axis=0, return_inverse=True)
        mid = v[uniq[:, 0]] + v[uniq[:, 1]]
        mid /= np.linalg.norm(mid, axis=1, keepdims=True)
        m = inv.reshape(3, -1) + v.shape[0]
        a, b, c = f[:, 0], f[:, 1], f[:, 2]
        m01, m12, m20 = m[0], m[1], m[2]
        f = np.concatenate(
            [
                np.stack([a, m01, m20], 1),
                np.stack([b, m12, m01], 1),
                np.stack([c, m20, m12], 1),
                np.stack([m01, m12, m20], 1),
            ]
        )
        v = np.concatenate([v, mid])
    return v.astype(np.float32), f.astype(np.int32)


def rays(n: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """float32 rays from radius 3 towards random points in the unit ball."""
    rng = np.random.default_rng(seed)
    o = rng.standard_normal((n, 3))
    o *= 3 / np.linalg.norm(o, axis=1, keepdims=True)
    target = rng.standard_normal((n, 3))
    target *= (rng.random((n, 1)) ** (1 / 3)) / np.linalg.norm(target, axis=1, keepdims=True)
    d = target - o
    return o.astype(np.float32), d.astype(np.float32), np.full(n, np.inf, np.float32)


def _time(fn, repeats: int) -> tuple[float, object]:
    times, out = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--subdiv", type=int, default=6)
    ap.add_argument("--rays", type=int, default=1_000_000)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--profile", action="store_true", help="cProfile one robustray run")
    args = ap.parse_args(argv)

    from robustray.bvh import BVH
    from robustray.memory import MemoryArena

    v, f = icosphere(args.subdiv)
    o, d, tm = rays(args.rays)
    print(f"mesh: {f.shape[0]} triangles, {v.shape[0]} vertices; rays: {args.rays}")

    arena = MemoryArena()

    def build():
        arena.reset()
        return BVH(v, f, arena=arena)

    t_build, bvh = _time(build, args.repeats)
    print(
        f"robustray build: {t_build:.3f} s ({bvh.nodes.size} nodes, depth {bvh.depth}, "
        f"arena {arena.total_allocated() / 2**20:.1f} MiB)"
    )
    t_rr, hits = _time(lambda: bvh.intersect(o, d, tm), args.repeats)
    st = bvh.stats
    print(
        f"robustray intersect: {t_rr:.3f} s = {args.rays / t_rr:,.0f} rays/s; per ray "
        f"{st['box_tests'] / args.rays:.1f} box tests, "
        f"{st['triangle_tests'] / args.rays:.1f} triangle tests, {st['steps']} steps"
    )

    try:
        from embreex import rtcore_scene as rtcs
        from embreex.mesh_construction import TriangleMesh
    except ImportError:
        print("embreex is not installed (pip install embreex): no baseline")
        return 0

    prim_rr = hits["prim"]
    for robust in (True, False):
        # The robust flag is passed explicitly: embreex's default differs between its .pyx
        # (False) and its stub (True) (reference/field-notes.md, embreex specifics).

        def build_embree(robust=robust):
            scene = rtcs.EmbreeScene(robust=robust)
            TriangleMesh(scene, v[f])
            return scene

        t_eb_build, scene = _time(build_embree, args.repeats)

        def run_embree(scene=scene):
            # embreex overwrites the dists array it is given with the hit distances.
            dists = tm.copy()
            return scene.run(o, d, dists=dists, query="INTERSECT", output=True)

        # The first run commits the scene (Embree builds lazily): keep it out of the timing.
        t_commit, _ = _time(run_embree, 1)
        t_eb, res = _time(run_embree, args.repeats)
        prim = np.asarray(res["primID"]).astype(np.int64)
        prim[prim < 0] = -1
        print(
            f"embreex robust={robust}: scene+mesh {t_eb_build:.3f} s, first run (commits "
            f"the BVH) {t_commit:.3f} s, intersect {t_eb:.3f} s = {args.rays / t_eb:,.0f} "
            f"rays/s; robustray/embreex rays/s ratio {t_eb / t_rr:.3f} (target >= 0.1); "
            f"same nearest face {np.mean(prim == prim_rr):.6f}, hit rate "
            f"{np.mean(prim >= 0):.4f} vs robustray {np.mean(prim_rr >= 0):.4f}"
        )

    if args.profile:
        prof = cProfile.Profile()
        prof.enable()
        bvh.intersect(o, d, tm)
        prof.disable()
        pstats.Stats(prof, stream=sys.stdout).sort_stats("tottime").print_stats(15)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
