"""Exact nearest hit of rays in a triangle mesh: brute force over faces, or a BVH that culls
only what a rigorous box test proves unreachable.

Both modes give the same answer (faces, exact t, ties, kinds): the BVH mode tests a face with
the exact :func:`~harness.oracle.triangle.ray_triangle` unless the ray provably misses the
closed box of a node containing it, and a face the ray hits at exact ``0 < t <= tmax`` lies
in every box containing it, so it is never culled. The BVH is robustray's, the library under
test: its layout is checked (:func:`bvh_layout_holds`) before the culling trusts it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from robustray import InvalidArgument, Precision, resolve_precision
from robustray.bvh import BVH
from robustray.errors import describe

from . import filters as fl
from ._inputs import as_float_array, prepare
from ._rows import row_all, row_any, row_max, row_min
from .triangle import ray_triangle

__all__ = [
    "BVH_MIN_FACES",
    "NearestHit",
    "bvh_layout_holds",
    "cull_boxes",
    "nearest_hit",
    "segment_box",
]

#: ``accel="auto"`` uses the BVH from this many faces on. Measured on this project's 2-core
#: machine (icosahedron faces, 16 and 256 rays from inside, medians of 5): at 4 faces both
#: modes cost about the same, from 8 faces on the BVH is 2-5x faster, at 1280 faces 20x
#: (docs/findings.md, "Memory and BVH"). Tiny scenes (one or two triangles) stay brute force.
BVH_MIN_FACES = 8

# Relative widening of a float64 slab distance (lo - o) / d: its two roundings move it by at
# most gamma(2) = 2u / (1 - 2u) relative (u = 2^-53); 2^-50 = 8u leaves room for the rounding
# of the widening itself (see cull_boxes).
_REL = 2.0**-50
# Absolute widening: covers the absolute error (<= 2^-1075 per rounding) of a distance whose
# value underflows into the subnormal range, where the relative bound does not hold.
_ABS = 2.0**-1000


@dataclass(eq=False)
class NearestHit:
    """Exact nearest hits (see :func:`nearest_hit`).

    Attributes
    ----------
    face : (N,) int64
        The lowest-index face at the exact nearest t; -1 on a miss.
    t : (N,) object
        Exact nearest t (``mpq``); None on a miss.
    tie : (N,) bool
        More than one face has a hit at exactly that t.
    tie_faces : (N,) object
        Tuple of every face index at the nearest t (sorted; empty on a miss).
    kind : (N,) object
        Kind of the hit on ``face`` ("interior", "edge", "vertex"); None on a miss.
    cases, filter_decided : int
        Ray/face pairs tested with the exact ray/triangle test and how many of them the
        triangle filter decided (N * F by brute force; the surviving pairs with the BVH).
    accel : str
        ``"brute"`` or ``"bvh"``: how the faces were searched.
    """

    face: np.ndarray
    t: np.ndarray
    tie: np.ndarray
    tie_faces: np.ndarray
    kind: np.ndarray
    cases: int
    filter_decided: int
    precision: Precision
    accel: str = "brute"

    @property
    def hit(self) -> np.ndarray:
        """Rays that hit a face."""
        return self.face >= 0


def cull_boxes(origins, directions, tmax, pmin, pmax) -> np.ndarray:
    """(N,) bool: True where the segment ``o + t d, 0 <= t <= tmax`` provably misses the
    closed box ``[pmin, pmax]`` (one box per ray). False means "maybe hit", never a guess.

    Parameters
    ----------
    origins, directions, pmin, pmax : (N, 3) float64 arrays holding float32 or float64 values
        (exact rationals); tmax : (N,) float64, +inf allowed.

    Returns
    -------
    (N,) bool. A row with a NaN or infinite input, or a slab distance that overflows, is
    never culled.

    Error bound
    -----------
    On an axis with ``d_i = 0`` the ray is outside the closed slab iff ``o_i < pmin_i`` or
    ``o_i > pmax_i``: exact float comparisons. Otherwise each distance ``(p - o) / d`` is
    computed in float64 with two roundings, so ``|t^ - t| <= gamma(2) |t|`` (u = 2^-53, no
    underflow) or ``<= 2^-1074`` absolute (underflow). Entries are lowered and exits raised by
    ``w = 2^-50 |t^| + 2^-1000`` (then one more rounding of at most ``u (|t^| + w)``), which
    exceeds both errors, so the widened interval contains the exact one and the box is culled
    only when the exact slab intervals are disjoint, or entirely after ``tmax`` or before 0.
    Assumptions: round to nearest; no overflow (rows that overflow are kept). Source: the slab
    method of pbrt 3e section 3.9.1 with a rigorous enlargement instead of pbrt's
    ``1 + 2 gamma(3)`` on the far distance only (pbrt-v3 ``Bounds3::IntersectP``).
    """
    o, d, lo, hi = origins, directions, pmin, pmax
    with np.errstate(all="ignore"):
        par = d == 0
        outside_par = row_any(par & ((o < lo) | (o > hi)))
        safe = np.where(par, 1.0, d)
        a = (lo - o) / safe
        b = (hi - o) / safe
        near = np.minimum(a, b)
        far = np.maximum(a, b)
        near = np.where(par, -np.inf, near - (np.abs(near) * _REL + _ABS))
        far = np.where(par, np.inf, far + (np.abs(far) * _REL + _ABS))
        finite = np.isfinite(o) & np.isfinite(d) & np.isfinite(lo) & np.isfinite(hi)
        finite &= (np.isfinite(near) | par) & (np.isfinite(far) | par)
        ok = row_all(finite) & ~np.isnan(tmax)
        enter, leave = row_max(near), row_min(far)
        disjoint = (enter > leave) | (enter > tmax) | (leave < 0) | (tmax < 0)
    return ok & (outside_par | disjoint)


def segment_box(origins, directions, tend) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A closed box around each segment ``o + t d, 0 <= t <= tend``: ``(lo, hi, ok)``, (N, 3)
    float64 bounds and (N,) bool, ``ok`` False where no finite box was formed (a NaN or
    infinite input, a negative ``tend``, an endpoint that overflows): there the bounds are
    meaningless.

    A face box disjoint from a row's segment box is missed by its segment: the box of the
    segment holds each of its points, and a face's hit point lies in the face's box. The
    test of the two boxes is six comparisons, against the slab test's divisions
    (:func:`cull_boxes`), and decides most (face, row) pairs when the segment is short.

    Parameters
    ----------
    origins, directions : (N, 3) float64 holding float32 or float64 values (exact);
    tend : (N,) float64.

    Error bound
    -----------
    The segment's exact box is ``[min(o, o + tend d), max(o, o + tend d)]`` per component
    (a segment is monotone in each coordinate). The endpoint ``e^ = fl(o + fl(tend d))``
    carries two roundings: ``|e^ - e| <= u |tend d| + u |o + x^| <= 2.01 u (|o| + |x^|)``
    with ``x^ = fl(tend d)``, u = 2^-53, plus at most 2^-1074 per rounding where a value
    underflows. Widening by ``w = 2^-50 (|o| + |x^|) + 2^-1000`` (8u relative), then one
    rounding of at most ``1.01 u (|o| + |x^|)``, keeps the exact box inside the computed one.
    Assumptions: round to nearest, no overflow (rows with a non-finite endpoint are not
    ``ok``).
    """
    o, d = origins, directions
    with np.errstate(all="ignore"):
        x = tend[:, None] * d
        e = o + x
        w = (np.abs(o) + np.abs(x)) * _REL + _ABS
        lo = np.minimum(o, e) - w
        hi = np.maximum(o, e) + w
        finite = np.isfinite(o) & np.isfinite(d) & np.isfinite(e) & np.isfinite(lo)
        ok = row_all(finite & np.isfinite(hi)) & (tend >= 0)
    return lo, hi, ok


def _check_mesh(vertices, faces, prec):
    verts = as_float_array(vertices, "vertices", prec, allow_scalar=False)
    if verts.ndim != 2 or verts.shape[1] != 3:
        raise InvalidArgument(f"vertices={describe(vertices)} must have shape (V, 3)")
    f = np.asarray(faces)
    if f.dtype.kind not in "iu" or f.ndim != 2 or f.shape[1] != 3:
        raise InvalidArgument(f"faces={describe(faces)} must be an integer array of shape (F, 3)")
    if f.size and (f.min() < 0 or f.max() >= verts.shape[0]):
        raise InvalidArgument(
            f"faces index vertices 0..{verts.shape[0] - 1}, but contain values in "
            f"[{f.min()}, {f.max()}]"
        )
    return verts, f.astype(np.int64)


def nearest_hit(
    vertices,
    faces,
    origins,
    directions,
    tmax,
    *,
    prec: Precision | None = None,
    force_exact: bool | None = None,
    accel: str = "auto",
) -> NearestHit:
    """Exact nearest hit of each ray in the mesh ``(vertices, faces)``.

    Parameters
    ----------
    vertices : (V, 3) float32 or float64
    faces : (F, 3) integer array of vertex indices
    origins, directions : (N, 3) or (3,)
    tmax : (N,) or scalar; rays start at t = 0, a hit needs exact ``0 < t <= tmax`` on the
        closed triangle (kinds interior, edge, vertex of
        :func:`~harness.oracle.triangle.ray_triangle`; degenerate faces and in-plane rays are
        never hits).
    prec, force_exact : as for :func:`~harness.oracle.triangle.ray_triangle`.
    accel : {"auto", "brute", "bvh"}
        ``"brute"`` tests every face; ``"bvh"`` builds a :class:`robustray.bvh.BVH` over the
        faces (exact boxes: min and max of the vertex coordinates) and tests only the faces
        of leaves whose boxes :func:`cull_boxes` cannot exclude; ``"auto"`` uses the BVH from
        :data:`BVH_MIN_FACES` faces on. The answer is the same in every mode. The BVH comes
        from the library under test, so its layout is checked first
        (:func:`bvh_layout_holds`); where the check fails the faces are tested by brute
        force, and the result's ``accel`` says so.

    Returns
    -------
    NearestHit
        Ties (several faces at the same exact t, e.g. a ray through a shared edge or vertex)
        are reported in ``tie`` and ``tie_faces``. Rays with a NaN or infinite origin or
        direction component, or a NaN or -inf tmax, miss (every face is "nonfinite" for them).

    Error bound
    -----------
    None: classification is exact (see :func:`~harness.oracle.triangle.ray_triangle` for the
    filter's bound) and the nearest t is chosen by exact ``mpq`` comparison. The BVH's culling
    is conservative (:func:`cull_boxes`), so it removes only faces that cannot be hit.
    """
    if accel not in ("auto", "brute", "bvh"):
        raise InvalidArgument(f"accel={accel!r} must be 'auto', 'brute' or 'bvh'")
    force_exact = fl.resolve_force(force_exact)
    prec = resolve_precision(prec, vertices=vertices, origins=origins, directions=directions)
    verts, f = _check_mesh(vertices, faces, prec)
    if accel == "auto":
        accel = "bvh" if f.shape[0] >= BVH_MIN_FACES else "brute"
    if accel == "bvh":
        culled = _nearest_bvh(verts, f, origins, directions, tmax, prec, force_exact)
        if culled is not None:
            return culled
        accel = "brute"
    per_face = []
    cases = decided = 0
    n = None
    for j in range(f.shape[0]):
        p0, p1, p2 = (verts[f[j, k]] for k in range(3))
        res = ray_triangle(
            origins, directions, p0, p1, p2, tmax, prec=prec, force_exact=force_exact
        )
        n = res.code.size
        cases += n
        decided += int(np.count_nonzero(res.filter_decided))
        per_face.append(res)
    if n is None:
        o = as_float_array(origins, "origins", prec, allow_scalar=False)
        n = o.shape[0] if o.ndim == 2 else 1
    best = _Nearest(n)
    for j, res in enumerate(per_face):
        rows = np.flatnonzero(res.hit)
        if not rows.size:
            continue
        t = res.t
        kind = res.kind
        for i in rows.tolist():
            best.offer(i, j, t[i], kind[i])
    return best.result(cases, decided, prec, "brute")


class _Nearest:
    """The nearest hit found so far per ray, its face (the lowest index at that t) and ties.

    Hits must be offered in ascending face order for each ray, as both search modes do:
    a hit at the same exact t then joins the ties, and the first face stays the answer.
    """

    def __init__(self, n: int) -> None:
        self.face = np.full(n, -1, dtype=np.int64)
        self.t = np.full(n, None, dtype=object)
        self.ties = np.empty(n, dtype=object)
        self.ties[:] = [() for _ in range(n)]
        self.kind = np.full(n, None, dtype=object)

    def offer(self, i: int, j: int, t: object, kind: str) -> None:
        """A hit of ray ``i`` on face ``j`` at exact ``t``, of the given kind."""
        if self.t[i] is None or t < self.t[i]:
            self.t[i], self.face[i], self.ties[i], self.kind[i] = t, j, (j,), kind
        elif t == self.t[i]:
            self.ties[i] = (*self.ties[i], j)

    def result(self, cases: int, decided: int, prec: Precision, accel: str) -> NearestHit:
        return NearestHit(
            face=self.face,
            t=self.t,
            tie=np.array([len(x) > 1 for x in self.ties], dtype=bool),
            tie_faces=self.ties,
            kind=self.kind,
            cases=cases,
            filter_decided=decided,
            precision=prec,
            accel=accel,
        )


def _bvh_candidates(bvh: BVH, O, D, T) -> tuple[np.ndarray, np.ndarray]:
    """(ray, face) pairs of the leaves whose boxes :func:`cull_boxes` keeps, sorted."""
    nodes = bvh.nodes
    pmin = nodes["pmin"].astype(np.float64)
    pmax = nodes["pmax"].astype(np.float64)
    count = nodes["n_primitives"].astype(np.int64)
    offset = nodes["offset"].astype(np.int64)
    prims = bvh.primitives.astype(np.int64)
    ray = np.arange(O.shape[0])
    node = np.zeros(O.shape[0], np.int64)
    out_r, out_f = [], []
    # Breadth first over (ray, node) pairs: every pair of a level is tested at once.
    while ray.size:
        keep = ~cull_boxes(O[ray], D[ray], T[ray], pmin[node], pmax[node])
        ray, node = ray[keep], node[keep]
        c = count[node]
        leaf = c > 0
        if leaf.any():
            lr, ln, lc = ray[leaf], node[leaf], c[leaf]
            first = np.cumsum(lc) - lc
            k = np.repeat(offset[ln] - first, lc) + np.arange(int(lc.sum()))
            out_r.append(np.repeat(lr, lc))
            out_f.append(prims[k])
        inner = ~leaf
        # pbrt's LinearBVHNode: the first child follows its parent, offset is the second.
        ray = np.concatenate([ray[inner], ray[inner]])
        node = np.concatenate([node[inner] + 1, offset[node[inner]]])
    if not out_r:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    r, fc = np.concatenate(out_r), np.concatenate(out_f)
    srt = np.lexsort((fc, r))
    return r[srt], fc[srt]


def bvh_layout_holds(nodes: np.ndarray, primitives: np.ndarray, verts, faces) -> bool:
    """Whether a linear BVH's layout lets :func:`cull_boxes` cull only unreachable faces.

    ``nodes`` and ``primitives`` are a :class:`robustray.bvh.BVH`'s (pbrt's LinearBVHNode
    layout: an interior node, ``n_primitives == 0``, has its first child next to it and its
    second at ``offset``; a leaf's ``offset`` and ``n_primitives`` name its range of
    ``primitives``). It holds when every node but the root is the child of exactly one
    interior node, at a larger index (so the parent links lead every node to the root and
    the nodes form one tree), each child's box lies in its parent's, the leaves' ranges
    cover every position of ``primitives`` once, ``primitives`` is a permutation of the
    faces, and every vertex of a leaf's faces lies in the leaf's box (comparisons exact in
    float64; a NaN fails them). Then every box on a face's path from the root contains the
    face, so a ray that hits the face at an exact ``0 < t <= tmax`` meets each of those
    boxes, and the culling keeps it.
    """
    n_nodes, n_faces = nodes.size, faces.shape[0]
    prims = np.asarray(primitives).astype(np.int64)
    if prims.shape != (n_faces,) or not np.array_equal(np.sort(prims), np.arange(n_faces)):
        return False
    if n_nodes == 0:
        return n_faces == 0
    pmin = nodes["pmin"].astype(np.float64)
    pmax = nodes["pmax"].astype(np.float64)
    count = nodes["n_primitives"].astype(np.int64)
    offset = nodes["offset"].astype(np.int64)
    inner = np.flatnonzero(count == 0)
    kids = np.concatenate([inner + 1, offset[inner]])
    parents = np.concatenate([inner, inner])
    if not np.array_equal(np.sort(kids), np.arange(1, n_nodes)) or (kids <= parents).any():
        return False
    inside = (pmin[kids] >= pmin[parents]) & (pmax[kids] <= pmax[parents])
    if not inside.all():
        return False
    leaves = np.flatnonzero(count > 0)
    lc, lo = count[leaves], offset[leaves]
    if (lo < 0).any() or (lo + lc > n_faces).any():
        return False
    k = np.repeat(lo - (np.cumsum(lc) - lc), lc) + np.arange(int(lc.sum()))
    if not np.array_equal(np.sort(k), np.arange(n_faces)):
        return False
    node = np.repeat(leaves, lc)
    p = np.asarray(verts, dtype=np.float64)[np.asarray(faces)[prims[k]]]  # (K, 3 vertices, 3)
    return bool(((p >= pmin[node][:, None, :]) & (p <= pmax[node][:, None, :])).all())


def _nearest_bvh(verts, f, origins, directions, tmax, prec, force_exact) -> NearestHit | None:
    """The BVH mode's answer, or None where the BVH's layout fails :func:`bvh_layout_holds`."""
    prep = prepare(prec, {"origins": origins, "directions": directions}, {"tmax": tmax})
    n = prep.n
    O, D = prep["origins"], prep["directions"]
    T = prep["tmax"] if prep["tmax"] is not None else np.full(n, np.inf)
    best = _Nearest(n)
    cases = decided = 0
    # Non-finite rays never hit (ray_triangle classifies them "nonfinite" for every face).
    valid = np.flatnonzero(
        row_all(np.isfinite(O)) & row_all(np.isfinite(D)) & ~np.isnan(T) & (T != -np.inf)
    )
    if f.shape[0] and valid.size:
        # The BVH only supplies boxes and leaf order; its own float arithmetic is not used.
        # Its layout comes from the library under test, so it is checked before the culling
        # relies on it (bvh_layout_holds); one that fails is not used.
        bvh = BVH(verts, f, prec=prec)
        try:
            if not bvh_layout_holds(bvh.nodes, bvh.primitives, verts, f):
                return None
            r, fc = _bvh_candidates(bvh, O[valid], D[valid], T[valid])
        finally:
            bvh.release()
        rows = valid[r]
        if rows.size:
            dt = prec.dtype
            res = ray_triangle(
                O[rows].astype(dt),
                D[rows].astype(dt),
                verts[f[fc, 0]],
                verts[f[fc, 1]],
                verts[f[fc, 2]],
                T[rows].astype(dt),
                prec=prec,
                force_exact=force_exact,
            )
            cases = rows.size
            decided = int(np.count_nonzero(res.filter_decided))
            hit = np.flatnonzero(res.hit)
            if hit.size:
                t = res.t
                kind = res.kind
                # Pairs are sorted by (ray, face): the same order as the brute-force loop.
                for k in hit.tolist():
                    best.offer(int(rows[k]), int(fc[k]), t[k], kind[k])
    return best.result(cases, decided, prec, "bvh")
