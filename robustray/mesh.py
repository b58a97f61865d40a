"""The built-in ``robustray`` intersector target: pbrt's watertight kernel over a mesh.

Implements the target protocol of DESIGN.md section 6 (``factory(vertices, faces)`` ->
object with ``intersect`` and ``occluded``). Brute force over the faces (:func:`nearest_hits`),
vectorised over rays and chunks of faces, for small calls; a :class:`robustray.bvh.BVH` (built
once, on the first call that needs it) above :data:`BVH_MIN_PAIRS` ray/face pairs per call.
The brute-force path stays as the reference.
"""

from __future__ import annotations

import numpy as np

from ._validate import as_float_array, as_vectors
from .bvh import BVH
from .errors import InvalidArgument, PrecisionMismatch, describe
from .precision import FLOAT32, FLOAT64, Precision
from .shapes.triangle import intersect_triangle

__all__ = ["BVH_MIN_PAIRS", "MeshIntersector", "nearest_hits"]

#: A call with more ray/face pairs (rays x faces) than this goes through the BVH. Measured
#: on this project's 2-core machine (icospheres of 20..1280 faces, 16..4096 rays from inside,
#: medians of 5; docs/findings.md "Memory and BVH"): brute force costs ~0.85 us per pair and
#: BVH traversal has a fixed cost of ~30 ms per call, so they cross near 8e4 pairs whatever
#: the face count; above 1.3e5 pairs the BVH is ahead on every mesh measured.
BVH_MIN_PAIRS = 1 << 17

# Ray-face pairs evaluated per kernel call: large enough to amortise numpy's per-call cost,
# small enough to bound the temporary arrays (~30 arrays of this many elements).
_PAIRS_PER_CHUNK = 1 << 18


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
        if v.ndim != 2 or v.shape[1] != 3:
            raise InvalidArgument(f"vertices={describe(vertices)} must have shape (V, 3)")
        fc = np.asarray(faces)
        if fc.ndim != 2 or fc.shape[1] != 3 or fc.dtype.kind not in "iu":
            raise InvalidArgument(
                f"faces={describe(faces)} must be an (F, 3) integer array of vertex indices"
            )
        if fc.size and (fc.min() < 0 or fc.max() >= v.shape[0]):
            raise InvalidArgument(
                f"faces index vertices {int(fc.min())}..{int(fc.max())} but there are "
                f"{v.shape[0]} vertices"
            )
        self.vertices = v
        self.faces = fc.astype(np.int64)
        self._p0 = v[self.faces[:, 0]]
        self._p1 = v[self.faces[:, 1]]
        self._p2 = v[self.faces[:, 2]]

    def _widen(self, value, name: str) -> np.ndarray:
        if isinstance(value, np.ndarray) and value.dtype == FLOAT32.dtype:
            # float32 -> float64 is exact, so FLOAT64 runs see the very same geometry.
            return value.astype(self.prec.dtype)
        if isinstance(value, np.ndarray) and value.dtype == FLOAT64.dtype:
            if self.prec is FLOAT32:
                raise PrecisionMismatch(
                    f"{name} is float64 but this intersector works in float32; pass "
                    f"{name}.astype(np.float32) or prec=FLOAT64"
                )
            return value
        return as_float_array(value, name, self.prec, allow_scalar=False)

    def _rays(self, origins, directions, tmax):
        o = as_vectors(self._widen(origins, "origins"), "origins", self.prec)
        d = as_vectors(self._widen(directions, "directions"), "directions", self.prec)
        tm = self._widen(tmax, "tmax")
        o, d = np.atleast_2d(o), np.atleast_2d(d)
        if o.shape != d.shape or tm.shape != (o.shape[0],):
            raise InvalidArgument(
                f"origins {o.shape}, directions {d.shape} and tmax {tm.shape} must be "
                "(N, 3), (N, 3) and (N,)"
            )
        return o, d, tm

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
        """Nearest hit per ray: ``{"t", "prim", "b1", "b2"}`` (DESIGN.md section 6).

        Rays start at t = 0; a miss has t = +inf, prim = -1 and NaN barycentrics. t, b1, b2
        are in the working dtype, prim is int64.
        """
        o, d, tm = self._rays(origins, directions, tmax)
        if self.uses_bvh(o.shape[0]):
            return self.bvh().intersect(o, d, tm)
        t, prim, b1, b2 = nearest_hits(o, d, tm, self._p0, self._p1, self._p2, prec=self.prec)
        return {"t": t, "prim": prim, "b1": b1, "b2": b2}

    def occluded(self, origins, directions, tmax) -> np.ndarray:
        """(N,) bool: whether any face is hit in (0, tmax]."""
        o, d, tm = self._rays(origins, directions, tmax)
        if self.uses_bvh(o.shape[0]):
            return self.bvh().occluded(o, d, tm)
        t, _, _, _ = nearest_hits(
            o, d, tm, self._p0, self._p1, self._p2, prec=self.prec, any_hit=True
        )
        return np.isfinite(t)
