"""An arena-backed BVH over a triangle mesh, traversed with pbrt's conservative box test.

Build: pbrt-v3 ``BVHAccel::recursiveBuild`` with ``SplitMethod::SAH`` (PBR 3e section 4.3.2),
level by level (:func:`robustray._bvh_build.build_sah`); the tree is the same as pbrt's.

Layout: pbrt's ``LinearBVHNode`` (PBR 3e section 4.3.4) as a structured dtype, depth-first:
an interior node's first child follows it, ``offset`` is its second child; a leaf's
``offset`` indexes the ordered primitives. The nodes, the ordered primitive indices and the
ordered triangle vertices are allocated from a :class:`~robustray.memory.MemoryArena` and
freed all at once with it (pbrt-v3's ``BVHAccel`` allocates its build nodes from a
``MemoryArena`` for the same reason, PBR 3e section 4.3.1: no recursive destruction).

Traversal: pbrt's ``BVHAccel::Intersect`` / ``IntersectP`` (an explicit stack, the near
child first), run for many rays at once: every active ray expands one interior node per
step, testing both its children, intersecting the leaf children in range and moving to the
nearer interior child (by box entry, where pbrt uses the sign of the direction along the
split axis; see :meth:`BVH._traverse`). The box test is pbrt's precomputed
``Bounds3::IntersectP``, or the closed-box variant on request: the slab tests of
:mod:`robustray.shapes._slab` that :func:`robustray.shapes.box.intersect_box` runs too, on
the two children of each ray's node with 1/d and dirIsNeg computed once per ray; when every
operand is finite both run as :func:`robustray.shapes._slab.finite`, which decides every box
the same way in fewer operations. The triangle test is the watertight kernel's phases on the
flattened (ray, primitive) pairs of the leaves reached in a step
(:func:`robustray._bvh_kernel.pair_hits`, bit-identical to
:func:`robustray.shapes.triangle.intersect_triangle`).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import numpy.typing as npt

from ._bvh_build import build_sah
from ._bvh_kernel import pair_hits, permuted_triangles, ray_operands
from .errors import InvalidArgument, PrecisionMismatch, RobustRayError, describe
from .memory import MemoryArena
from .precision import FLOAT32, FLOAT64, Precision
from .shapes import _slab
from .shapes import _watertight as wt
from .validate import check_mesh, target_rays, widen_to

__all__ = ["BVH", "node_dtype"]

_BOX_VARIANTS = ("precomputed", "corrected")
# Rays in flight at once: bounds the (stack depth x rays) stacks (12 bytes an entry: 32 MiB
# at depth 20) and a step's temporaries. Fewer steps of more rays amortise a step's ~100
# numpy calls and the kernel call's: on bench/bvh.py 2^17 was about 5 % faster than 2^16,
# 2^18 no faster than 2^17, 2^15 no faster than 2^16 (bench/bvh.py --active compares sizes).
_ACTIVE_RAYS = 1 << 17


def node_dtype(prec: Precision) -> np.dtype:
    """pbrt's ``LinearBVHNode`` in ``prec``: bounds, offset, primitive count, axis, padding.

    pbrt declares it ``alignas(32)`` with a pad byte "to ensure 32 byte total size"; here the
    item size is rounded up to a multiple of 32 (32 bytes in float32, 64 in float64).
    """
    f = prec.dtype
    w = f.itemsize
    size = 6 * w + 8
    return np.dtype(
        {
            "names": ["pmin", "pmax", "offset", "n_primitives", "axis"],
            "formats": [(f, 3), (f, 3), np.int32, np.uint16, np.uint8],
            "offsets": [0, 3 * w, 6 * w, 6 * w + 4, 6 * w + 6],
            "itemsize": (size + 31) // 32 * 32,
        }
    )


def _alloc(arena: MemoryArena, count: int, dtype: npt.DTypeLike) -> np.ndarray:
    """``arena.alloc_array`` of ``count >= 1`` elements: always a view (never pbrt's nullptr,
    which only ``Alloc(0)`` on a fresh arena gives)."""
    out = arena.alloc_array(count, dtype)
    assert out is not None
    return out


class BVH:
    """A triangle mesh in a pbrt-v3 SAH BVH whose arrays live in a :class:`MemoryArena`.

    Implements the target protocol (docs/design.md section 6): :meth:`intersect` and
    :meth:`occluded`, ``name`` and ``precision``.

    Parameters
    ----------
    vertices : (V, 3) float32 or float64 array
        The working precision is their dtype unless ``prec`` is given; float32 vertices are
        widened exactly for ``prec=FLOAT64``, float64 ones are refused for FLOAT32.
    faces : (F, 3) integer array of vertex indices.
    prec : Precision, optional
    max_prims_in_node : int, default 4
        pbrt's ``maxPrimsInNode`` (capped at 255 as pbrt does).
    arena : MemoryArena, optional
        Where the nodes, ordered primitive indices and ordered vertices are allocated; a
        fresh ``MemoryArena()`` by default. :meth:`release` resets it.
    edge_form : {"v4", "v3"}
        Passed to :func:`~robustray.shapes.triangle.intersect_triangle`.
    box_variant : {"precomputed", "corrected"}
        ``"precomputed"`` is pbrt's traversal test; ``"corrected"`` the closed-box variant of
        :func:`~robustray.shapes.box.intersect_box`, which does not lose rays lying in a
        node's face plane with a zero direction component (docs/findings.md).

    Attributes
    ----------
    nodes : structured array (:func:`node_dtype`), a view into the arena
    primitives : (F,) int32, the face index of each ordered primitive (arena view)
    depth : int, the number of levels (the traversal stack size)
    stats : dict, counts of box and triangle tests of the last call

    Notes
    -----
    Departures from pbrt, so that the answer depends as little as possible on traversal
    order, and the order itself: of two children in range the one with the smaller box
    entry is visited first (pbrt: by dirIsNeg along the split axis). pbrt tests a node
    against the current best t (strictly) and the triangle against it too. Here the
    triangle test always gets the ray's own ``tmax``, the hits are reduced to the smallest
    computed t with the lowest face index on ties (as
    :func:`robustray.mesh.nearest_hits` does by brute force), and a node is culled only when
    its computed entry exceeds ``T = next_up((t + delta_t) (1 + 2 gamma(3)))`` of the best
    hit so far (``tmax``, one ulp up, before any hit). ``t + delta_t`` bounds the best hit's
    exact t (the kernel's bound), and the factor covers the box entry's three roundings and
    the two in computing T. So no face whose exact t is at most the best hit's exact t is
    culled, and the result equals brute force's unless two faces' computed t order the
    other way round from their exact t (a near-tie) and the culled one would have won; only
    there can the visiting order matter (on bench/bvh.py's 10^6 rays and the unit tests'
    cases the results are bit-identical to those of pbrt's order).
    Hits with t = NaN (NaN rays) are never selected.

    Error bound
    -----------
    Traversal adds no error: it reports exactly the kernel's hits, provided the box test
    keeps every node containing a hit. pbrt's precomputed box test is conservative for
    exact slab crossings (far distance scaled by ``1 + 2 gamma(3)``; PBR 3e section 3.9.2)
    except for 0 * inf slabs (mmp/pbrt-v3#322; docs/findings.md). The triangle hits carry the
    kernel's bound ``|t - t_exact| <= delta_t`` (PBR 3e section 3.9.6).
    """

    def __init__(
        self,
        vertices,
        faces,
        prec: Precision | None = None,
        max_prims_in_node: int = 4,
        arena: MemoryArena | None = None,
        *,
        edge_form: str = "v4",
        box_variant: str = "precomputed",
    ) -> None:
        if prec is None:
            if not isinstance(vertices, np.ndarray) or vertices.dtype not in (
                FLOAT32.dtype,
                FLOAT64.dtype,
            ):
                raise PrecisionMismatch(
                    f"vertices={describe(vertices)} must be a float32 or float64 array "
                    "(the BVH works in their precision), or pass prec="
                )
            prec = FLOAT32 if vertices.dtype == FLOAT32.dtype else FLOAT64
        if prec not in (FLOAT32, FLOAT64):
            raise InvalidArgument(f"prec={describe(prec)} must be FLOAT32 or FLOAT64")
        self.prec = prec
        self.name = "robustray-bvh" if prec is FLOAT32 else "robustray-bvh-float64"
        self.precision = prec.name
        if box_variant not in _BOX_VARIANTS:
            raise InvalidArgument(f"box_variant={box_variant!r} must be one of {_BOX_VARIANTS}")
        if edge_form not in ("v4", "v3"):
            raise InvalidArgument(f"edge_form={edge_form!r} must be 'v4' or 'v3'")
        self.box_variant = box_variant
        self.edge_form = edge_form
        if (
            isinstance(max_prims_in_node, bool)
            or not isinstance(max_prims_in_node, (int, np.integer))
            or max_prims_in_node < 1
        ):
            raise InvalidArgument(
                f"max_prims_in_node={describe(max_prims_in_node)} must be an int >= 1"
            )
        self.max_prims_in_node = min(255, int(max_prims_in_node))
        if arena is not None and not isinstance(arena, MemoryArena):
            raise InvalidArgument(f"arena={describe(arena)} must be a MemoryArena or None")
        self.arena = arena if arena is not None else MemoryArena()
        v = self._widen(vertices, "vertices")
        fc = check_mesh(v, vertices, faces)
        self.n_faces = fc.shape[0]
        self.stats: dict[str, int] = {}
        self._released = False
        # Traversal tables, built on first use (:meth:`_columns`, :meth:`_child_boxes`).
        self._cols: tuple[np.ndarray, int, np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None
        self._cols = None
        self._child_box: np.ndarray | None = None
        self._build_arrays(v[fc.astype(np.int64)])

    def _widen(self, value, name: str) -> np.ndarray:
        return widen_to(value, name, self.prec, "this BVH")

    def _build_arrays(self, tri: np.ndarray) -> None:
        arena = self.arena
        if self.n_faces == 0:
            self._nodes = np.zeros(0, node_dtype(self.prec))
            self._prims = np.zeros(0, np.int32)
            self._tri = np.zeros((0, 3, 3), self.prec.dtype)
            self.depth = 0
            return
        b = build_sah(tri, self.prec, self.max_prims_in_node)
        n = b["n_nodes"]
        pre = b["pre"]
        nodes = _alloc(arena, n, node_dtype(self.prec))
        nodes["pmin"][pre] = b["lo"]
        nodes["pmax"][pre] = b["hi"]
        is_leaf = b["left"] < 0
        offset = np.where(is_leaf, b["leaf_start"], pre[np.maximum(b["right"], 0)])
        nodes["offset"][pre] = offset
        nodes["n_primitives"][pre] = np.where(is_leaf, b["leaf_n"], 0)
        nodes["axis"][pre] = np.where(is_leaf, 0, b["axis"])
        prims = _alloc(arena, self.n_faces, np.int32)
        prims[:] = b["order"]
        ordered = _alloc(arena, self.n_faces * 9, self.prec.dtype).reshape(-1, 3, 3)
        ordered[:] = tri[b["order"]]
        self._nodes, self._prims, self._tri = nodes, prims, ordered
        self.depth = b["depth"]

    def _check_live(self) -> None:
        if self._released:
            raise RobustRayError(
                "this BVH was released (its arena was reset and its memory reused); build a new one"
            )

    @property
    def nodes(self) -> np.ndarray:
        """The linear nodes, a structured view into the arena."""
        self._check_live()
        return self._nodes

    @property
    def primitives(self) -> np.ndarray:
        """Face index of each ordered primitive (leaves index this array)."""
        self._check_live()
        return self._prims

    def release(self) -> None:
        """Free the BVH at once: reset its arena (blocks kept for reuse, nothing destroyed)."""
        if not self._released:
            self._released = True
            self.arena.reset()

    def __enter__(self) -> BVH:
        return self

    def __exit__(self, *exc: object) -> None:
        self.release()

    def intersect(self, origins, directions, tmax) -> dict[str, np.ndarray]:
        """Nearest hit per ray: ``{"t", "prim", "b1", "b2"}`` (docs/design.md section 6).

        A miss has t = +inf, prim = -1 and NaN barycentrics; t, b1, b2 are in the working
        dtype, prim is int64 (the face index). Ties go to the lower face index.
        """
        self._check_live()
        o, d, tm = target_rays(origins, directions, tmax, self.prec, "this BVH")
        self.stats = {"box_tests": 0, "triangle_tests": 0, "steps": 0}
        t, prim, b1, b2 = self._traverse(o, d, tm, any_hit=False)
        return {"t": t, "prim": prim, "b1": b1, "b2": b2}

    def occluded(self, origins, directions, tmax) -> np.ndarray:
        """(N,) bool: whether any face is hit in (0, tmax] (pbrt's ``IntersectP``)."""
        self._check_live()
        o, d, tm = target_rays(origins, directions, tmax, self.prec, "this BVH")
        self.stats = {"box_tests": 0, "triangle_tests": 0, "steps": 0}
        t, _, _, _ = self._traverse(o, d, tm, any_hit=True)
        return np.isfinite(t)

    def _columns(self):
        """Node data unpacked once for traversal: structure of arrays, renumbered.

        Traversal numbers the nodes its own way: the interior nodes first, then the leaves
        (each group in pbrt's order; the root stays 0), so that "is this child a leaf" is a
        comparison with the interior count rather than a gather. Returns the flat corners
        (value (side s, axis a) of node q at (3 s + a) n + q, s = 0 for pmin and 1 for pmax,
        so a ray's near/far corners are a gather at a per-ray offset, pbrt's
        bounds[dirIsNeg[a]][a], rather than a select), the number of interior nodes, their
        children (2, interior), and per leaf (numbered q - interior) its first ordered
        primitive and primitive count, and the face of each ordered primitive.
        """
        if self._cols is None:
            nodes = self._nodes
            n_prims = nodes["n_primitives"].astype(np.int64)
            offset = nodes["offset"].astype(np.int64)
            inner = np.flatnonzero(n_prims == 0)
            leaves = np.flatnonzero(n_prims > 0)
            order = np.concatenate([inner, leaves])
            q = np.empty(nodes.size, np.int64)
            q[order] = np.arange(nodes.size)
            lo, hi = nodes["pmin"][order], nodes["pmax"][order]
            corners = np.concatenate([lo.T, hi.T]).ravel()
            kids = np.stack([q[inner + 1], q[offset[inner]]])
            self._cols = (
                corners,
                inner.size,
                kids,
                offset[leaves],
                n_prims[leaves],
                self._prims.astype(np.int64),
            )
            self._finite_bounds = bool(np.isfinite(corners).all())
            self._single_prim_leaves = bool(np.all(n_prims[leaves] == 1))
            self._tri_perm = permuted_triangles(self._tri)
            with np.errstate(all="ignore"):
                # Step 0 of the kernel depends on the triangle only: decided once per ordered
                # primitive by the kernel's own function (elementwise, so the same flags as
                # intersect_triangle computes per pair).
                t3 = self._tri
                self._degenerate = wt.degenerate(
                    t3[:, 0], t3[:, 1], t3[:, 2], self.prec, self.edge_form
                )
        return self._cols

    def _child_boxes(self) -> np.ndarray:
        """(14, interior) unsigned ints of the working width: rows 0-11 the bits of the
        [side, axis, child] corners of each interior node's children (side 0 pmin, 1 pmax;
        child 0 first), rows 12-13 its two children as signed ints of that width
        (traversal numbering, see :meth:`_columns`), so that one gather by the parent index
        fetches a step's twelve corners and two children (views of the gathered rows)."""
        if self._child_box is None:
            corners, n_inner, kids, _, _, _ = self._columns()
            per_node = corners.reshape(2, 3, -1)
            w = self.prec.dtype.itemsize
            table = np.empty((14, n_inner), np.dtype(f"u{w}"))
            table[:12] = per_node[:, :, kids].reshape(12, n_inner).view(table.dtype)
            table[12:] = kids.astype(np.dtype(f"i{w}")).view(table.dtype)
            self._child_box = table
        return self._child_box

    def _traverse(self, o, d, tmax, *, any_hit: bool):
        """:meth:`_traverse_rays` on the rays in a coherent order (:func:`_coherent_order`)
        when there are more than two active sets of them, the results put back in the
        callers' order.

        Rays that start near each other and point the same way visit the same nodes, so
        neighbours in the active set gather the same node-table and triangle entries (cache
        lines already loaded): about 5 % less time on bench/bvh.py's 10^6 rays, sort
        included. The answers and the box and triangle test counts do not change, since a
        ray's visits depend on its own hits only; the step count can.
        """
        n = o.shape[0]
        if n <= 2 * _ACTIVE_RAYS:
            return self._traverse_rays(o, d, tmax, any_hit=any_hit)
        order = _coherent_order(o, d, self.prec)
        sorted_results = self._traverse_rays(
            o.take(order, axis=0), d.take(order, axis=0), tmax.take(order), any_hit=any_hit
        )
        results = []
        for r in sorted_results:
            back = np.empty_like(r)
            back[order] = r
            results.append(back)
        return tuple(results)

    def _traverse_rays(self, o, d, tmax, *, any_hit: bool):
        """Stack traversal vectorised over rays: one interior node per active ray per step.

        A step tests both children of every active ray's current (interior) node at once,
        intersects the triangles of every leaf child in range in one kernel call (all the
        step's (ray, primitive) pairs), then moves each ray to its nearer interior child in
        range (by box entry; the first child on equal entries), pushing the other one with
        its entry. A ray with no child to visit pops entries until one is still in range.
        A stored entry is the very value the box test compared with the range, and the
        rest of the test does not depend on the range, so deciding a popped node from its
        stored entry is deciding it by re-testing its box (what pbrt does).

        At most :data:`_ACTIVE_RAYS` rays are in flight, each owning a stack slot of a
        preallocated slot-major stack ((depth + 1) x slots; entry s of slot j at
        s * slots + j). When a tenth of the rays of a step have finished, the state is
        compacted (finished rays cost a step's work until then: compacting costs about a
        dozen gathers, a finished ray about a hundred operations per step, and on
        bench/bvh.py about one ray in 24 finishes per step, so a tenth is near the
        cheapest), and when a quarter of the slots are free it is refilled with fresh rays
        (after their root box test), so the steps stay large and their arrays cache-sized
        until the last rays. A ray's visits depend on its own hits only, never on which rays
        share its steps.
        """
        prec = self.prec
        dt = prec.dtype
        n = o.shape[0]
        best_t = np.full(n, np.inf, dt)
        best_prim = np.full(n, -1, np.int64)
        b1 = np.full(n, np.nan, dt)
        b2 = np.full(n, np.nan, dt)
        if n == 0 or self.n_faces == 0:
            return best_t, best_prim, b1, b2
        corners, n_inner, kid_table, _, _, _ = self._columns()
        n_nodes = self._nodes.size
        up = dt.type(np.inf)
        dead = dt.type(-np.inf)
        widen = prec.box_enlargement
        corrected = self.box_variant == "corrected"
        stats = self.stats
        best = (best_t, best_prim, b1, b2)
        with np.errstate(all="ignore"):
            # pbrt: invDir = 1 / d and dirIsNeg = invDir < 0 (so d = -0 counts as negative).
            inv_all = dt.type(1) / d
        # Box operands per ray, axis-major (3, N), with a middle axis of one to broadcast
        # over the children: the origin, 1/d (or d for the corrected test) and, for the
        # general test, the flat offsets of the near and far corners.
        o_all = np.ascontiguousarray(o.T)[:, None, :]
        dir_all = np.ascontiguousarray((d if corrected else inv_all).T)[:, None, :]
        finite = self._finite_bounds and all(np.isfinite(x).all() for x in (o, d, inv_all))
        # Node indices are ints of the working width (they share the step table's rows) and
        # stay so in the traversal state and stack: take then casts the one index per ray of
        # a gather to intp itself, which costs less than widening both children of every ray
        # each step (bench/bvh.py: about 3 % of an intersect call).
        kt = np.dtype(f"i{dt.itemsize}")
        # One of three box tests, each with the ray operands it needs (``ray_cols``).
        fetch: Callable[[np.ndarray], tuple[np.ndarray, Any]]
        box_children: Callable[..., tuple[np.ndarray, np.ndarray]]
        box_root: Callable[..., tuple[np.ndarray, np.ndarray]]
        if finite:
            # No slab distance can be NaN: the shorter form decides every box the same
            # way, from each child's own corners (one gather by parent, no dirIsNeg).
            ray_cols = [o_all, dir_all]
            table = self._child_boxes()

            def fetch(cur):
                # The children of each ray's node and their corners, in one gather.
                g = table.take(cur, axis=1, mode="wrap")
                return g[12:].view(kt), g[:12].view(dt).reshape(2, 3, 2, -1)

            def box_children(kids, g, ao, adir):
                return _slab.finite(ao, adir, g[0], g[1], widen, corrected=corrected)

            root = corners.reshape(2, 3, n_nodes)[:, :, :1, None]

            def box_root(ao, adir):
                return _slab.finite(ao, adir, root[0], root[1], widen, corrected=corrected)
        else:
            # The general forms, pbrt's decisions for any operands (zero direction
            # components, infinite corners, NaN); corners (side s, axis a) of node q are
            # at (3 s + a) n + q of the flat corner array.
            a3 = np.arange(3)[:, None, None]

            def fetch(cur):
                return kid_table.take(cur, axis=1, mode="wrap"), None

            if corrected:
                ray_cols = [o_all, dir_all]
                zero, inf = dt.type(0), dt.type(np.inf)

                def box_children(kids, _, ao, ad):
                    lo = corners.take(a3 * n_nodes + kids, mode="wrap")
                    hi = corners.take((a3 + 3) * n_nodes + kids, mode="wrap")
                    slabs, t0, _ = _slab.corrected(ao, ad, lo, hi, widen, zero, inf)
                    return slabs, t0

                def box_root(ao, ad):
                    lo, hi = corners[a3 * n_nodes], corners[(a3 + 3) * n_nodes]
                    slabs, t0, _ = _slab.corrected(ao, ad, lo, hi, widen, zero, inf)
                    return slabs, t0
            else:
                # pbrt's bounds[dirIsNeg[a]][a] as flat offsets, per ray.
                neg = (inv_all < 0).T[:, None, :]
                ray_cols = [o_all, dir_all, (3 * neg + a3) * n_nodes, (3 * ~neg + a3) * n_nodes]

                def box_children(kids, _, ao, ainv, near_off, far_off):
                    near = corners.take(near_off + kids, mode="wrap")
                    far = corners.take(far_off + kids, mode="wrap")
                    slabs, t_min, _ = _slab.precomputed(ao, ainv, near, far, widen)
                    return slabs, t_min

                def box_root(ao, ainv, near_off, far_off):
                    near, far = corners[near_off], corners[far_off]
                    slabs, t_min, _ = _slab.precomputed(ao, ainv, near, far, widen)
                    return slabs, t_min

        # Box test range: one ulp above tmax before any hit (see the class Notes).
        cull_all = np.nextafter(tmax, up)
        rk = ray_operands(o, d, tmax, prec)

        def in_range(entry, cull):
            # The range half of the box test, against the cull distance (class Notes).
            if corrected:
                return entry <= cull * widen
            return entry < cull

        def leaf_pass(mask, kids, a, ray, cull) -> bool:
            # Intersect the leaf children selected by ``mask`` (2, A) in one kernel call.
            pos = np.flatnonzero(mask)
            leaves = kids.ravel()[pos] - n_inner
            return self._leaves(pos % a, leaves, rk, ray, cull, best, any_hit=any_hit)

        def fresh(start, stop):
            # Rays start .. stop - 1 after the root box test: their ids and state columns.
            sl = slice(start, stop)
            cols = [x[:, :, sl] for x in ray_cols]
            ok, entry = box_root(*cols)
            stats["box_tests"] += stop - start
            hit = np.flatnonzero(ok[0] & in_range(entry[0], cull_all[sl]))
            return start + hit, [c.take(hit, axis=2) for c in cols]

        cap = min(n, _ACTIVE_RAYS)
        if n_inner == 0:
            # The root is a leaf: one batch of triangles per batch of rays, no traversal.
            for start in range(0, n, cap):
                ray, _ = fresh(start, min(n, start + cap))
                stats["steps"] += 1
                self._leaves(
                    np.arange(ray.size),
                    np.zeros(ray.size, np.int64),
                    rk,
                    ray,
                    cull_all[ray],
                    best,
                    any_hit=any_hit,
                )
            return best
        depth = max(self.depth, 1) + 1
        node_t = kt if finite else np.intp
        stack_node = np.zeros(depth * cap, node_t)
        stack_entry = np.zeros(depth * cap, dt)
        used = np.zeros(cap, bool)
        # State of the active rays: global id, stack slot, node, stack top (the index of
        # the slot's next free entry, sp * cap + slot), cull distance, box operands.
        ray, slot, top = (np.zeros(0, np.int64) for _ in range(3))
        cur = np.zeros(0, node_t)
        cull = np.zeros(0, dt)
        cols = [x[:, :, :0] for x in ray_cols]
        alive = np.zeros(0, bool)
        a = 0
        next_ray = 0
        while True:
            n_live = int(np.count_nonzero(alive))
            refill = next_ray < n and n_live < 0.75 * cap
            if refill or n_live < 0.9 * a:
                k = np.flatnonzero(alive)
                used[slot[~alive]] = False
                ray, slot, cur, top, cull = ray[k], slot[k], cur[k], top[k], cull[k]
                cols = [c.take(k, axis=2) for c in cols]
                if refill:
                    stop = min(n, next_ray + cap - n_live)
                    new, new_cols = fresh(next_ray, stop)
                    next_ray = stop
                    m = new.size
                    free = np.flatnonzero(~used)[:m]
                    used[free] = True
                    ray, slot = np.concatenate([ray, new]), np.concatenate([slot, free])
                    cur = np.concatenate([cur, np.zeros(m, node_t)])
                    top = np.concatenate([top, free])
                    cull = np.concatenate([cull, cull_all[new]])
                    cols = [
                        np.concatenate([x, c], axis=2) for x, c in zip(cols, new_cols, strict=True)
                    ]
                a = n_live = ray.size
                if a == 0:
                    if next_ray < n:
                        alive = np.zeros(0, bool)
                        continue
                    break
            elif n_live < a:
                # Finished rays stay in place, inert; their node (possibly a leaf) is
                # reset to the root so every index of the next step is a node's.
                np.copyto(cull, dead, where=~alive)
                np.copyto(cur, 0, where=~alive)
            stats["steps"] += 1
            # Live rays' tests (the inert ones kept in place are computed but not counted).
            stats["box_tests"] += 2 * n_live
            kids, boxes = fetch(cur)
            ok, entry = box_children(kids, boxes, *cols)
            hit = ok & in_range(entry, cull)
            is_leaf = kids >= n_inner
            leaf_hit = hit & is_leaf
            inner = hit & ~is_leaf
            if leaf_hit.any():
                improved = leaf_pass(leaf_hit, kids, a, ray, cull)
                if improved:
                    # A hit narrowed some ranges: the interior children face the new cull.
                    inner &= in_range(entry, cull)
                    if any_hit:
                        done = cull == dead
                        top[done] = slot[done]
            i0, i1 = inner
            e0, e1 = entry
            second = i1 & (~i0 | (e1 < e0))
            # Push the farther child when both are in range (about a fifth of the rays on
            # bench/bvh.py's sphere: gathered, not written for every ray), visit the nearer.
            pb = np.flatnonzero(i0 & i1)
            if pb.size:
                tp = top.take(pb)
                sb = second.take(pb)
                stack_node[tp] = np.where(sb, kids[0].take(pb), kids[1].take(pb))
                stack_entry[tp] = np.where(sb, e0.take(pb), e1.take(pb))
                top[pb] = tp + cap
            cur = np.where(second, kids[1], kids[0])
            alive = i0 | i1
            pop = np.flatnonzero(~alive & (top >= cap))
            while pop.size:
                t = top[pop] - cap
                top[pop] = t
                keep = in_range(stack_entry[t], cull[pop])
                got = pop[keep]
                cur[got] = stack_node[t[keep]]
                alive[got] = True
                pop = pop[~keep]
                pop = pop[top[pop] >= cap]
        return best

    def _leaves(self, pos, leaves, rk, ray, cull, best, *, any_hit):
        """Intersect the primitives of leaf ``leaves[j]`` with active ray ``pos[j]``, all in one
        kernel call; keep per ray the smallest t, then the lowest face index; narrow ``cull``
        (indexed like ``pos``) of the improved rays. Returns whether any ray improved."""
        best_t, best_prim, b1, b2 = best
        _, _, _, leaf_start, leaf_count, prims = self._columns()
        prec = self.prec
        if self._single_prim_leaves:
            pair_pos, pair_k = pos, leaf_start[leaves]
        else:
            c = leaf_count[leaves]
            pair_pos = np.repeat(pos, c)
            first = np.cumsum(c) - c
            pair_k = np.repeat(leaf_start[leaves] - first, c) + np.arange(pair_pos.size)
        pair_ray = ray[pair_pos]
        self.stats["triangle_tests"] += pair_pos.size
        hit, pt, delta_t, h_b1, h_b2 = pair_hits(
            rk, self._tri_perm, self._degenerate, pair_ray, pair_k, prec, self.edge_form
        )
        if hit.size == 0:
            return False
        # Per ray: smallest t, then lowest face index (j indexes the kernel's hits). Scatter
        # minima instead of a sort: a ray's pairs in one call have distinct faces (distinct
        # leaves hold distinct primitives), so exactly one hit per ray survives both.
        pp, face = pair_pos[hit], prims[pair_k[hit]]
        n_active = cull.shape[0]
        t_min = np.full(n_active, np.inf, prec.dtype)
        np.minimum.at(t_min, pp, pt)
        j = np.flatnonzero(pt == t_min[pp])
        face_min = np.full(n_active, np.iinfo(np.int64).max, np.int64)
        np.minimum.at(face_min, pp[j], face[j])
        j = j[face[j] == face_min[pp[j]]]
        pp, pt, face = pp[j], pt[j], face[j]
        pr = ray[pp]
        better = (pt < best_t[pr]) | ((pt == best_t[pr]) & (face < best_prim[pr]))
        if not better.any():
            return False
        pp, pr, pt, face, j = (x[better] for x in (pp, pr, pt, face, j))
        best_t[pr] = pt
        best_prim[pr] = face
        b1[pr] = h_b1[j]
        b2[pr] = h_b2[j]
        if any_hit:
            # Occluded: the ray is finished; make it inert.
            cull[pp] = prec.type(-np.inf)
        else:
            # Upper bound of the best hit's exact t, widened for the box test's rounding
            # (see the class Notes).
            with np.errstate(all="ignore"):
                cull[pp] = np.nextafter((pt + delta_t[j]) * prec.box_enlargement, np.inf)
        return True


def _spread5(x: np.ndarray) -> np.ndarray:
    """The 5 low bits of each uint32 moved to bits 0, 3, 6, 9, 12 (a Morton code's one axis)."""
    x = x & np.uint32(31)
    x = (x | (x << np.uint32(8))) & np.uint32(0x0300F00F)
    x = (x | (x << np.uint32(4))) & np.uint32(0x030C30C3)
    x = (x | (x << np.uint32(2))) & np.uint32(0x09249249)
    return x


def _morton15(a, lo: np.ndarray, hi: np.ndarray, prec: Precision) -> np.ndarray:
    """15-bit Morton code of the points whose coordinates along axis k are ``a[k]`` (three
    (N,) arrays) on a 32^3 grid over [lo, hi]; NaN goes to cell 0 and values outside
    (infinities included) to the nearest cell."""
    dt = prec.type
    code = np.zeros(a[0].shape[0], np.uint32)
    with np.errstate(all="ignore"):
        for axis in range(3):
            span = hi[axis] - lo[axis]
            scale = dt(32) / span if span > 0 else dt(0)
            q = np.nan_to_num((a[axis] - lo[axis]) * scale, nan=0.0)
            np.clip(q, dt(0), dt(31), out=q)
            code |= _spread5(q.astype(np.uint32)) << np.uint32(axis)
    return code


def _coherent_order(o: np.ndarray, d: np.ndarray, prec: Precision) -> np.ndarray:
    """A permutation of the rays that puts rays with nearby origins and directions next to
    each other: by a 30-bit key, the Morton code of the origin on a 32^3 grid over the
    finite origins' bounds, then that of the direction scaled to max |component| = 1 on a
    32^3 grid over [-1, 1]^3. Only the order of the work depends on it, never a result.

    Computed per coordinate column: a reduction or broadcast over the short axis of the
    (N, 3) rows loops once per row, several times slower (this was a tenth of an
    intersect call on bench/bvh.py)."""
    oc, dc = o.T, d.T
    finite = np.isfinite(oc[0]) & np.isfinite(oc[1]) & np.isfinite(oc[2])
    if finite.all():
        lo = np.array([c.min() for c in oc], prec.dtype)
        hi = np.array([c.max() for c in oc], prec.dtype)
    elif finite.any():
        lo = np.array([c[finite].min() for c in oc], prec.dtype)
        hi = np.array([c[finite].max() for c in oc], prec.dtype)
    else:
        lo = hi = np.zeros(3, prec.dtype)
    with np.errstate(all="ignore"):
        ad = [np.abs(c) for c in dc]
        longest = np.maximum(np.maximum(ad[0], ad[1]), ad[2])
        unit = [c / longest for c in dc]
    one = np.ones(3, prec.dtype)
    key = _morton15(oc, lo, hi, prec) << np.uint32(15)
    key |= _morton15(unit, -one, one, prec)
    return np.argsort(key)
