"""The built-in ``robustray`` intersector target: pbrt's watertight kernel over a mesh.

Implements the target protocol of docs/design.md section 6 (``factory(vertices, faces)`` ->
object with ``intersect`` and ``occluded``). Brute force over the faces (:func:`nearest_hits`),
vectorised over rays and chunks of faces, for small calls; a :class:`robustray.bvh.BVH` (built
once, on the first call that needs it) above :data:`BVH_MIN_PAIRS` ray/face pairs per call.
The brute-force path stays as the reference.

:class:`MeshBatchIntersector` answers S scenes of one topology at once (the batched target
protocol, docs/architecture.md "Targets"): the S * R * F ray/face pairs of a batch of small
scenes go through one kernel call (:func:`nearest_hits_scenes`) instead of S calls of a few
pairs each, with the answers of S separate :class:`MeshIntersector` calls, bit for bit.
"""

from __future__ import annotations

import numpy as np

from .bvh import BVH
from .errors import InvalidArgument, describe
from .precision import FLOAT32, FLOAT64, Precision
from .shapes import _watertight as wt
from .shapes.triangle import intersect_triangle
from .validate import check_mesh, target_rays, widen_to

__all__ = [
    "BVH_MIN_PAIRS",
    "MeshBatchIntersector",
    "MeshIntersector",
    "nearest_hits",
    "nearest_hits_scenes",
]

#: A call with more ray/face pairs (rays x faces) than this goes through the BVH. Measured
#: on this project's 2-core machine (icospheres of 20..1280 faces, 16..4096 rays from inside,
#: medians of 5; docs/findings.md "Memory and BVH"): brute force costs ~0.85 us per pair and
#: BVH traversal has a fixed cost of ~30 ms per call, so they cross near 8e4 pairs whatever
#: the face count; above 1.3e5 pairs the BVH is ahead on every mesh measured.
BVH_MIN_PAIRS = 1 << 17

# Ray-face pairs evaluated per kernel call: large enough to amortise numpy's per-call cost,
# small enough to bound the temporary arrays (~30 arrays of this many elements).
_PAIRS_PER_CHUNK = 1 << 18
# Who refuses float64 input in float32 (error messages).
_WHO = "this intersector"


def _degenerate_faces(p0, p1, p2, prec: Precision) -> np.ndarray:
    """(F,) bool: the kernel's step 0 (degenerate triangle) for each face, decided once per
    face rather than once per ray/face pair (it does not depend on the ray)."""
    with np.errstate(all="ignore"):
        return wt.degenerate(p0, p1, p2, prec, "v4")


def nearest_hits(origins, directions, tmax, p0, p1, p2, *, prec: Precision, any_hit=False):
    """Nearest hit of each ray over F triangles, by brute force.

    Parameters
    ----------
    origins, directions : (N, 3); tmax : (N,)
    p0, p1, p2 : (F, 3) triangle vertices, all in ``prec``'s dtype.
    any_hit : bool
        Stop caring about which face once a ray is hit (for ``occluded``).

    Returns
    -------
    t : (N,) prec dtype, +inf where no face is hit
    prim : (N,) int64, -1 where no face is hit
    b1, b2 : (N,) prec dtype, NaN where no face is hit

    Ties (two faces at the same computed t) go to the lower face index. A hit with t = NaN
    (pbrt's kernel reports one for NaN rays, see :func:`intersect_triangle`) is never
    selected, because ``NaN < best`` is false: NaN rays miss.

    Error bound
    -----------
    That of :func:`intersect_triangle` for the reported face (pbrt's ``deltaT``); the
    selection itself is exact (comparisons of computed t). Source: PBR 3e section 3.9.6,
    pbrt-v4 ``IntersectTriangle``.
    """
    n = origins.shape[0]
    f = p0.shape[0]
    dt = prec.dtype
    best_t = np.full(n, np.inf, dtype=dt)
    prim = np.full(n, -1, dtype=np.int64)
    b1 = np.full(n, np.nan, dtype=dt)
    b2 = np.full(n, np.nan, dtype=dt)
    if n == 0 or f == 0:
        return best_t, prim, b1, b2
    faces_per_chunk = max(1, _PAIRS_PER_CHUNK // n)
    rows = np.arange(n)
    degenerate = _degenerate_faces(p0, p1, p2, prec)
    for start in range(0, f, faces_per_chunk):
        stop = min(f, start + faces_per_chunk)
        c = stop - start
        # Pairs ordered face-major: pair k is face start + k // n and ray k % n.
        h = intersect_triangle(
            np.tile(origins, (c, 1)),
            np.tile(directions, (c, 1)),
            np.tile(tmax, c),
            np.repeat(p0[start:stop], n, axis=0),
            np.repeat(p1[start:stop], n, axis=0),
            np.repeat(p2[start:stop], n, axis=0),
            prec=prec,
            degenerate=np.repeat(degenerate[start:stop], n),
        )
        t = h.t.reshape(c, n)
        # argmin returns the first minimum, i.e. the lowest face index on equal t; NaN t
        # are excluded by treating them as +inf.
        t_clean = np.where(np.isnan(t), dt.type(np.inf), t)
        k = np.argmin(t_clean, axis=0)
        tk = t_clean[k, rows]
        better = tk < best_t  # strict: an earlier (lower-index) chunk keeps a tie
        if better.any():
            best_t = np.where(better, tk, best_t)
            prim = np.where(better, start + k, prim)
            b1 = np.where(better, h.b1.reshape(c, n)[k, rows], b1)
            b2 = np.where(better, h.b2.reshape(c, n)[k, rows], b2)
        if any_hit and np.isfinite(best_t).all():
            break
    return best_t, prim, b1, b2


def nearest_hits_scenes(origins, directions, tmax, p0, p1, p2, *, prec: Precision):
    """:func:`nearest_hits` for S scenes at once, each with its own F triangles.

    Parameters
    ----------
    origins, directions : (S, R, 3); tmax : (S, R)
        R rays per scene.
    p0, p1, p2 : (S, F, 3) triangle vertices of each scene, all in ``prec``'s dtype.

    Returns
    -------
    t : (S, R) prec dtype, +inf where no face is hit
    prim : (S, R) int64, -1 where no face is hit
    b1, b2 : (S, R) prec dtype, NaN where no face is hit

    Identical, element for element and bit for bit, to ``nearest_hits(origins[s],
    directions[s], tmax[s], p0[s], p1[s], p2[s])`` for every scene s: the kernel is
    elementwise over ray/triangle pairs (:func:`intersect_triangle`, Notes), so evaluating
    the pairs of several scenes in one call changes no pair's answer, and the reduction is
    the same (the smallest non-NaN t, ties to the lower face index: ``argmin`` over all F
    faces returns the first minimum, which is what :func:`nearest_hits`'s chunked argmin with
    a strict ``<`` between chunks selects). Scenes are taken in chunks of about
    :data:`_PAIRS_PER_CHUNK` pairs (at least one scene per chunk) to bound memory.

    Error bound
    -----------
    That of :func:`intersect_triangle` for the reported face (pbrt's ``deltaT``,
    ``3 (gamma(3) max_e max_zt + delta_e max_zt + delta_z max_e) |1/det|``); the selection
    itself is exact (comparisons of computed t). Assumptions: round to nearest, finite
    inputs, no overflow or underflow. Source: PBR 3e section 3.9.6, pbrt-v4
    ``IntersectTriangle``.
    """
    S, R = tmax.shape
    F = p0.shape[1]
    dt = prec.dtype
    best_t = np.full((S, R), np.inf, dtype=dt)
    prim = np.full((S, R), -1, dtype=np.int64)
    b1 = np.full((S, R), np.nan, dtype=dt)
    b2 = np.full((S, R), np.nan, dtype=dt)
    if S == 0 or R == 0 or F == 0:
        return best_t, prim, b1, b2
    scenes_per_chunk = max(1, _PAIRS_PER_CHUNK // (R * F))
    degenerate = _degenerate_faces(p0.reshape(-1, 3), p1.reshape(-1, 3), p2.reshape(-1, 3), prec)
    for start in range(0, S, scenes_per_chunk):
        stop = min(S, start + scenes_per_chunk)
        c = stop - start
        n = c * F * R
        # Pairs ordered (scene, face, ray): pair k is scene start + k // (F R), face
        # (k // R) % F, ray k % R; broadcast_to + reshape makes the contiguous copies.
        shape = (c, F, R, 3)
        h = intersect_triangle(
            np.broadcast_to(origins[start:stop, None], shape).reshape(n, 3),
            np.broadcast_to(directions[start:stop, None], shape).reshape(n, 3),
            np.broadcast_to(tmax[start:stop, None], (c, F, R)).reshape(n),
            np.broadcast_to(p0[start:stop, :, None], shape).reshape(n, 3),
            np.broadcast_to(p1[start:stop, :, None], shape).reshape(n, 3),
            np.broadcast_to(p2[start:stop, :, None], shape).reshape(n, 3),
            prec=prec,
            degenerate=np.repeat(degenerate[start * F : stop * F], R),
        )
        t = h.t.reshape(c, F, R)
        # As in nearest_hits: NaN t never wins, the first minimum is the lowest face index.
        t_clean = np.where(np.isnan(t), dt.type(np.inf), t)
        k = np.argmin(t_clean, axis=1)[:, None]  # (c, 1, R)
        tk = np.take_along_axis(t_clean, k, axis=1)[:, 0]
        hit = tk < dt.type(np.inf)
        k = k[:, 0]
        best_t[start:stop] = tk
        prim[start:stop] = np.where(hit, k, -1)
        for out, b in ((b1, h.b1), (b2, h.b2)):
            bk = np.take_along_axis(b.reshape(c, F, R), k[:, None], axis=1)[:, 0]
            out[start:stop] = np.where(hit, bk, dt.type(np.nan))
    return best_t, prim, b1, b2


class MeshIntersector:
    """A triangle mesh intersected with pbrt's watertight kernel (v4 edge functions).

    Parameters
    ----------
    vertices : (V, 3) float array
        float32 (as the target protocol passes them), or float64 when ``prec=FLOAT64``.
        float32 vertices are widened exactly when ``prec=FLOAT64``; float64 vertices with
        ``prec=FLOAT32`` are refused (that would round them).
    faces : (F, 3) integer array of vertex indices.
    prec : Precision
        Working precision of the kernel (default FLOAT32, what pbrt renders with).
    accel : {"auto", "brute", "bvh"}
        ``"auto"``: the BVH for calls above :data:`BVH_MIN_PAIRS` ray/face pairs, brute
        force below. The BVH traverses with the closed-box ("corrected") slab test, because
        pbrt's precomputed one loses rays lying in a node's face plane (docs/findings.md);
        it reduces hits like brute force (smallest computed t, then the lower face index),
        so both give the same t, prim, b1, b2 except for a near-tie the BVH's culling
        settles by exact-t bounds (see :class:`robustray.bvh.BVH`, Notes).

    Attributes
    ----------
    name : str
        ``"robustray"`` (``"robustray-float64"`` in float64).
    precision : str
        ``"float32"`` or ``"float64"``.
    """

    def __init__(self, vertices, faces, prec: Precision = FLOAT32, accel: str = "auto"):
        if prec not in (FLOAT32, FLOAT64):
            raise InvalidArgument(f"prec={describe(prec)} must be FLOAT32 or FLOAT64")
        if accel not in ("auto", "brute", "bvh"):
            raise InvalidArgument(f"accel={accel!r} must be 'auto', 'brute' or 'bvh'")
        self.accel = accel
        self._bvh: BVH | None = None
        self.prec = prec
        self.name = "robustray" if prec is FLOAT32 else "robustray-float64"
        self.precision = prec.name
        v = self._widen(vertices, "vertices")
        fc = check_mesh(v, vertices, faces)
        self.vertices = v
        self.faces = fc.astype(np.int64)
        self._p0 = v[self.faces[:, 0]]
        self._p1 = v[self.faces[:, 1]]
        self._p2 = v[self.faces[:, 2]]

    def _widen(self, value, name: str) -> np.ndarray:
        return widen_to(value, name, self.prec, _WHO)

    def uses_bvh(self, n_rays: int) -> bool:
        """Whether a call with ``n_rays`` rays goes through the BVH."""
        if self.accel != "auto":
            return self.accel == "bvh"
        return n_rays * self.faces.shape[0] > BVH_MIN_PAIRS

    def bvh(self) -> BVH:
        """The BVH over the faces (built on first use, then kept)."""
        if self._bvh is None:
            self._bvh = BVH(self.vertices, self.faces, self.prec, box_variant="corrected")
        return self._bvh

    def intersect(self, origins, directions, tmax) -> dict[str, np.ndarray]:
        """Nearest hit per ray: ``{"t", "prim", "b1", "b2"}`` (docs/design.md section 6).

        Rays start at t = 0; a miss has t = +inf, prim = -1 and NaN barycentrics. t, b1, b2
        are in the working dtype, prim is int64.
        """
        o, d, tm = target_rays(origins, directions, tmax, self.prec, _WHO)
        if self.uses_bvh(o.shape[0]):
            return self.bvh().intersect(o, d, tm)
        t, prim, b1, b2 = nearest_hits(o, d, tm, self._p0, self._p1, self._p2, prec=self.prec)
        return {"t": t, "prim": prim, "b1": b1, "b2": b2}

    def occluded(self, origins, directions, tmax) -> np.ndarray:
        """(N,) bool: whether any face is hit in (0, tmax]."""
        o, d, tm = target_rays(origins, directions, tmax, self.prec, _WHO)
        if self.uses_bvh(o.shape[0]):
            return self.bvh().occluded(o, d, tm)
        t, _, _, _ = nearest_hits(
            o, d, tm, self._p0, self._p1, self._p2, prec=self.prec, any_hit=True
        )
        return np.isfinite(t)


class MeshBatchIntersector:
    """S triangle meshes of one topology, intersected at once (the batched target protocol).

    What ``[MeshIntersector(vertices[s], faces, prec, accel) for s in range(S)]`` answers,
    scene by scene, bit for bit, in one kernel call per chunk of scenes instead of one call
    per scene: a harness batch of one-ray scenes otherwise spends nearly all its time in the
    fixed cost of S small kernel calls (docs/architecture.md "Targets").

    Parameters
    ----------
    vertices : (S, V, 3) float array
        float32, or float64 when ``prec=FLOAT64`` (float32 is widened exactly then; float64
        with ``prec=FLOAT32`` is refused, as by :class:`MeshIntersector`).
    faces : (F, 3) integer array of vertex indices, shared by the S scenes.
    prec : Precision
        Working precision (default FLOAT32).
    accel : {"auto", "brute", "bvh"}
        As for :class:`MeshIntersector`, decided per scene with the same rule: a call of R
        rays per scene uses the BVH when ``MeshIntersector.uses_bvh(R)`` would, and then
        goes scene by scene through per-scene :class:`MeshIntersector` objects (built on
        first use), so that BVH answers too are those of the per-scene calls.
    """

    def __init__(self, vertices, faces, prec: Precision = FLOAT32, accel: str = "auto"):
        if prec not in (FLOAT32, FLOAT64):
            raise InvalidArgument(f"prec={describe(prec)} must be FLOAT32 or FLOAT64")
        if accel not in ("auto", "brute", "bvh"):
            raise InvalidArgument(f"accel={accel!r} must be 'auto', 'brute' or 'bvh'")
        v = widen_to(vertices, "vertices", prec, _WHO)
        if v.ndim != 3 or v.shape[2] != 3:
            raise InvalidArgument(f"vertices={describe(vertices)} must have shape (S, V, 3)")
        if v.shape[0] == 0:
            raise InvalidArgument(
                f"vertices={describe(vertices)} holds no scene; expected (S, V, 3), S >= 1"
            )
        # The per-scene class checks the faces and owns the BVH rule; scene 0 stands for all
        # (they share V, F and, per call, R).
        probe = MeshIntersector(v[0], faces, prec, accel)
        self.prec = prec
        self.accel = accel
        self.name = probe.name
        self.precision = probe.precision
        self.vertices = v
        self.faces = probe.faces
        self._scenes: list[MeshIntersector | None] = [probe] + [None] * (v.shape[0] - 1)
        tri = v[:, self.faces]  # (S, F, 3 vertices, 3 coordinates)
        self._p0 = np.ascontiguousarray(tri[:, :, 0])
        self._p1 = np.ascontiguousarray(tri[:, :, 1])
        self._p2 = np.ascontiguousarray(tri[:, :, 2])

    @property
    def n_scenes(self) -> int:
        """S, the number of scenes."""
        return self.vertices.shape[0]

    def scene(self, s: int) -> MeshIntersector:
        """The per-scene intersector of scene ``s`` (built on first use, then kept)."""
        sc = self._scenes[s]
        if sc is None:
            sc = self._scenes[s] = MeshIntersector(
                self.vertices[s], self.faces, self.prec, self.accel
            )
        return sc

    def _rays(self, origins, directions, tmax):
        S = self.n_scenes
        o = widen_to(origins, "origins", self.prec, _WHO)
        d = widen_to(directions, "directions", self.prec, _WHO)
        tm = widen_to(tmax, "tmax", self.prec, _WHO)
        if (
            o.ndim != 3
            or o.shape[0] != S
            or o.shape[2] != 3
            or d.shape != o.shape
            or tm.shape != o.shape[:2]
        ):
            raise InvalidArgument(
                f"origins {o.shape}, directions {d.shape} and tmax {tm.shape} must be "
                f"(S, R, 3), (S, R, 3) and (S, R) with S = {S} scenes"
            )
        return o, d, tm

    def intersect(self, origins, directions, tmax) -> dict[str, np.ndarray]:
        """Nearest hit per ray of each scene: ``{"t", "prim", "b1", "b2"}``, each (S, R).

        ``origins``, ``directions`` (S, R, 3) and ``tmax`` (S, R): R rays for each scene.
        Element [s, r] is what ``MeshIntersector(vertices[s], ...).intersect`` answers for
        ray r of scene s (a miss: t = +inf, prim = -1, NaN barycentrics).
        """
        o, d, tm = self._rays(origins, directions, tmax)
        if self.n_scenes and self.scene(0).uses_bvh(o.shape[1]):
            parts = [self.scene(s).intersect(o[s], d[s], tm[s]) for s in range(self.n_scenes)]
            return {k: np.stack([p[k] for p in parts]) for k in ("t", "prim", "b1", "b2")}
        t, prim, b1, b2 = nearest_hits_scenes(
            o, d, tm, self._p0, self._p1, self._p2, prec=self.prec
        )
        return {"t": t, "prim": prim, "b1": b1, "b2": b2}

    def occluded(self, origins, directions, tmax) -> np.ndarray:
        """(S, R) bool: whether any face of scene s is hit in (0, tmax] by ray [s, r]."""
        o, d, tm = self._rays(origins, directions, tmax)
        if self.n_scenes and self.scene(0).uses_bvh(o.shape[1]):
            return np.stack(
                [self.scene(s).occluded(o[s], d[s], tm[s]) for s in range(self.n_scenes)]
            )
        # MeshIntersector.occluded is "the nearest hit has a finite t" (its any_hit early
        # exit changes no ray's verdict), so the nearest hit answers it here too.
        t, _, _, _ = nearest_hits_scenes(o, d, tm, self._p0, self._p1, self._p2, prec=self.prec)
        return np.isfinite(t)
