"""Watertight ray/triangle intersection with pbrt's conservative t and hit-point bounds.

The Woop-Benthin-Wald algorithm ("Watertight ray/triangle intersection", JCGT 2(1), 2013) as
pbrt-v3 ``Triangle::Intersect`` and pbrt-v4 ``IntersectTriangle`` compute it (pbrt-v3
``src/shapes/triangle.cpp``, pbrt-v4 ``src/pbrt/shapes.cpp``; PBR 3e sections 3.6.2 and 3.9.6,
4e sections 6.5.3 and 6.8.4). :func:`intersect_triangle` validates and broadcasts its
arguments and runs the steps of :mod:`robustray.shapes._watertight` on one triangle per ray;
the BVH runs the same steps on the (ray, triangle) pairs it reaches.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import InvalidArgument, describe
from ..precision import Precision, resolve_precision
from ..validate import as_vectors, broadcast_rows, ray_arguments
from . import _watertight as wt

__all__ = ["TriangleHits", "hit_point_from_t", "intersect_triangle"]

_EDGE_FORMS = ("v4", "v3")


@dataclass(frozen=True)
class TriangleHits:
    """Per-ray result of :func:`intersect_triangle` (arrays of length N, working dtype).

    Attributes
    ----------
    hit : (N,) bool
        Whether pbrt reports an intersection.
    t : (N,)
        Ray parameter of the hit; ``+inf`` where ``hit`` is False.
    delta_t : (N,)
        pbrt's conservative bound on the error of ``t`` (``deltaT``); NaN where there is no hit
        or where the kernel ran without bounds.
    b0, b1, b2 : (N,)
        Barycentric coordinates (``e_i / det``) of the hit; NaN where there is no hit.
    p : (N, 3)
        Hit point ``b0 p0 + b1 p1 + b2 p2``; NaN where there is no hit.
    p_error : (N, 3)
        ``gamma(7) (|b0 p0| + |b1 p1| + |b2 p2|)``; NaN where there is no hit or where the
        kernel ran without bounds.
    """

    hit: np.ndarray
    t: np.ndarray
    delta_t: np.ndarray
    b0: np.ndarray
    b1: np.ndarray
    b2: np.ndarray
    p: np.ndarray
    p_error: np.ndarray

    def __len__(self) -> int:
        return self.hit.shape[0]


# --------------------------------------------------------------------------------------------
# The kernel.
# --------------------------------------------------------------------------------------------


def intersect_triangle(
    origins,
    directions,
    tmax,
    p0,
    p1,
    p2,
    *,
    edge_form: str = "v4",
    bounds: bool = True,
    t_bound: str = "pbrt",
    prec: Precision | None = None,
    degenerate: np.ndarray | None = None,
) -> TriangleHits:
    """Watertight ray/triangle intersection, exactly as pbrt computes it.

    Parameters
    ----------
    origins, directions : (N, 3) or (3,) array
        Rays ``o + t d``; a (3,) array is shared by every ray.
    tmax : (N,) array or scalar
        Upper end of the ray's parametric range (pbrt's ``ray.tMax`` / ``tMax`` argument).
    p0, p1, p2 : (N, 3) or (3,) array
        Triangle vertices, one triangle per ray or one for all.
    edge_form : {"v4", "v3"}
        ``"v4"`` computes the edge functions with ``DifferenceOfProducts`` and the degenerate
        test with v4's ``Cross``; ``"v3"`` uses plain products and v3's double ``Cross``.
        Every other step is identical in the two versions.
    bounds : bool
        True (default) runs pbrt's kernel. False runs the same steps without the deltaT and
        pError computations (for the benchmark): the conservative ``t > deltaT`` test is
        dropped, so a hit needs only the tScaled sign and range tests, and ``delta_t`` and
        ``p_error`` are NaN.
    t_bound : {"pbrt", "corrected"}
        ``"pbrt"`` (default) computes deltaT exactly as pbrt does. ``"corrected"`` uses the
        unscaled z extent in delta_x and delta_y (units of length, like x and y), because
        pbrt's bound is exceeded for directions longer than 1 (a finding; see
        :func:`robustray.shapes._watertight.delta_t`). Every other step is unchanged.
    prec : Precision, optional
        Working precision; inferred from the array arguments when omitted.
    degenerate : (N,) bool array, optional
        Step 0's answer for each row (``degenerate`` of :mod:`robustray.shapes._watertight`
        with the same ``edge_form``), from a caller that meets each triangle in many rows: a
        mesh intersector decides it once per face instead of once per ray/face pair. None
        (default) decides it here. It depends on the triangle alone, so flags computed on
        the distinct triangles and repeated over their rows give the same hits.

    Returns
    -------
    TriangleHits
        ``t = +inf`` and every other field NaN where there is no hit.

    Notes
    -----
    Steps (as pbrt-v4's ``IntersectTriangle``; each is a function of
    :mod:`robustray.shapes._watertight`): 0. reject degenerate triangles (see
    ``degenerate``: v4 up front; v3 after the hit, same criterion for uv-less meshes);
    1. translate the vertices by -o; 2. permute so the largest |d| component is z (ties to
    the higher index); 3. shear x and y by Sx = -dx/dz, Sy = -dy/dz; 4. edge functions;
    5. float32 only: if any edge function is exactly 0, recompute all three in double;
    6. reject mixed signs and det = e0 + e1 + e2 == 0; 7. scale z by Sz = 1/dz,
    tScaled = e0 z0 + e1 z1 + e2 z2, reject tScaled of the wrong sign or beyond tmax * det;
    8. b_i = e_i / det, t = tScaled / det (as products with inv_det); 9. reject t <= deltaT;
    10. hit point and its error.

    pbrt quirk kept: no step rejects NaN. A ray with a NaN component or a zero direction
    (Sx = -0/0) makes every comparison false and is reported as a hit with ``t = NaN``, as
    pbrt would report it; callers that keep the nearest hit with ``t < best`` never select
    it (:class:`robustray.mesh.MeshIntersector` treats it as a miss).

    Error bound
    -----------
    |t - t_exact| <= delta_t with
    ``delta_t = 3 (gamma(3) max_e max_zt + delta_e max_zt + delta_z max_e) |1/det|``,
    ``delta_z = gamma(3) max_zt``, ``delta_x = gamma(5) (max_xt + max_zt)``,
    ``delta_y = gamma(5) (max_yt + max_zt)``,
    ``delta_e = 2 (gamma(2) max_xt max_yt + delta_y max_xt + delta_x max_yt)``; a hit
    additionally needs ``t > delta_t``, so a reported hit has exact t > 0. The hit point
    satisfies ``|p - p_exact| <= gamma(7) (|b0 p0| + |b1 p1| + |b2 p2|)`` componentwise.
    Assumptions: round to nearest, finite inputs, no overflow or underflow. The derivations of
    the gamma(5) and gamma(2) terms are questioned upstream (mmp/pbrt-v3#310, #312); v4 keeps
    v3's delta_e although its edge functions are more accurate. Source: PBR 3e section 3.9.6
    (t), 3.9.4 (hit point); pbrt-v4 ``IntersectTriangle`` and
    ``Triangle::InteractionFromIntersection``.

    References
    ----------
    S. Woop, C. Benthin, I. Wald, "Watertight ray/triangle intersection", JCGT 2(1), 2013.
    """
    if edge_form not in _EDGE_FORMS:
        raise InvalidArgument(f"edge_form={edge_form!r} must be one of {_EDGE_FORMS}")
    if t_bound not in ("pbrt", "corrected"):
        raise InvalidArgument(f"t_bound={t_bound!r} must be 'pbrt' (pbrt's deltaT) or 'corrected'")
    if not isinstance(bounds, bool | np.bool_):
        raise InvalidArgument(f"bounds={describe(bounds)} must be True or False")
    prec = resolve_precision(
        prec, origins=origins, directions=directions, tmax=tmax, p0=p0, p1=p1, p2=p2
    )
    o, d, tm = ray_arguments(origins, directions, tmax, prec)
    v0 = as_vectors(p0, "p0", prec)
    v1 = as_vectors(p1, "p1", prec)
    v2 = as_vectors(p2, "p2", prec)
    n = o.shape[0] if o.ndim == 2 else 0
    if n and tm.shape == (n,) and all(a.shape == (n, 3) for a in (d, v0, v1, v2)):
        # One row per ray everywhere (what the mesh intersectors pass): nothing to broadcast,
        # and broadcast_to of an array to its own shape would return the same values.
        rows = {"origins": o, "directions": d, "tmax": tm, "p0": v0, "p1": v1, "p2": v2}
        tris = (v0, v1, v2)
    else:
        n, rows = broadcast_rows(origins=o, directions=d, **{"tmax!1d": tm}, p0=v0, p1=v1, p2=v2)
        b0, b1, b2 = np.broadcast_arrays(np.atleast_2d(v0), np.atleast_2d(v1), np.atleast_2d(v2))
        tris = (b0, b1, b2)
    with np.errstate(all="ignore"):
        # The degenerate test depends on the triangle only: evaluate it once per distinct
        # triangle (once in all when one triangle is shared by every ray).
        if degenerate is None:
            degenerate = wt.degenerate(*tris, prec, edge_form)
        else:
            degenerate = _check_degenerate(degenerate, n)
        if degenerate.shape != (n,):
            degenerate = np.broadcast_to(degenerate, (n,))
        out = _miss_everywhere(n, prec.dtype)
        names = ("origins", "directions", "tmax", "p0", "p1", "p2")
        for start in range(0, n, _CHUNK):
            part = slice(start, start + _CHUNK)
            o_, d_, tm_, p0_, p1_, p2_ = (rows[k][part] for k in names)
            _intersect(
                o_,
                d_,
                tm_,
                p0_,
                p1_,
                p2_,
                degenerate[part],
                prec,
                edge_form,
                bounds,
                out,
                start,
                t_bound,
            )
        return out


# Rays are processed in chunks of this many: the ~40 temporaries of a chunk then stay in the
# CPU caches and are recycled by the allocator instead of being fresh pages for every
# operation (measured in bench/kernels.py). Every step is elementwise, so the results do not
# depend on the chunking.
_CHUNK = 1 << 15


def _check_degenerate(value: object, n: int) -> np.ndarray:
    flags = np.asarray(value)
    if flags.dtype != np.bool_ or flags.shape != (n,):
        raise InvalidArgument(
            f"degenerate={describe(value)} must be a bool array of shape ({n},), one flag per "
            "row, or None to decide degenerate triangles in the kernel"
        )
    return flags


def _miss_everywhere(n: int, dt: np.dtype) -> TriangleHits:
    nan = dt.type(np.nan)
    return TriangleHits(
        hit=np.zeros(n, dtype=bool),
        t=np.full(n, dt.type(np.inf), dtype=dt),
        delta_t=np.full(n, nan, dtype=dt),
        b0=np.full(n, nan, dtype=dt),
        b1=np.full(n, nan, dtype=dt),
        b2=np.full(n, nan, dtype=dt),
        p=np.full((n, 3), nan, dtype=dt),
        p_error=np.full((n, 3), nan, dtype=dt),
    )


# Below this fraction of surviving rays the steps after the sign test run on the survivors
# only (gathered once); the results are the same elementwise operations either way.
_COMPACT_BELOW = 0.75


def _intersect(
    o, d, tmax, p0, p1, p2, degenerate, prec, edge_form, bounds, out, start, t_bound="pbrt"
):
    """pbrt's steps for rays ``start ... start + len(o)``; hits are written into ``out``."""
    n = o.shape[0]
    # Step 0: degenerate triangles never hit.
    alive = np.logical_not(degenerate)
    # Steps 1-3: permute so that z is the dominant direction axis, translate by -o, shear.
    # Row i of X, Y, Z holds vertex i, so that one operation serves the three vertices.
    perm = wt.permutation(d)
    ox, oy, oz = perm(o)
    sx, sy, sz = wt.shear(*perm(d), prec)
    X, Y, Z = (np.empty((3, n), prec.dtype) for _ in range(3))
    for i, p in enumerate((p0, p1, p2)):
        X[i], Y[i], Z[i] = perm(p)
    wt.to_ray_space(X, Y, Z, ox, oy, oz, sx, sy)
    # Steps 4-6: edge functions, the float32 double fallback, mixed signs and det == 0.
    e0, e1, e2 = wt.edge_functions(X, Y, prec, edge_form)
    inside, det = wt.edge_and_determinant_test(e0, e1, e2)
    alive &= inside
    # The remaining steps are elementwise: run them on the surviving rays only.
    rows: np.ndarray | None = None
    survivors = np.flatnonzero(alive)
    if survivors.size < _COMPACT_BELOW * n:
        rows = survivors

        def pick(a):
            return a if np.ndim(a) == 0 else a[rows]

        e0, e1, e2, det, sz, tmax = map(pick, (e0, e1, e2, det, sz, tmax))
        # np.take on axis 1 is several times faster than fancy indexing Z[:, rows].
        Z = np.take(Z, rows, axis=1, mode="wrap")
        if bounds:
            X = np.take(X, rows, axis=1, mode="wrap")
            Y = np.take(Y, rows, axis=1, mode="wrap")
        p0, p1, p2 = (a if a.strides[0] == 0 else a[rows] for a in (p0, p1, p2))
        alive = np.ones(rows.size, dtype=bool)
    # Steps 7-8: scaled z, tScaled and its range tests against tmax * det; t, barycentrics.
    max_z_length = wt.max_abs_rows(Z) if bounds and t_bound == "corrected" else None
    in_range, t, inv_det = wt.hit_distance(e0, e1, e2, det, Z, sz, tmax, prec)
    alive &= in_range
    b0 = e0 * inv_det
    b1 = e1 * inv_det
    b2 = e2 * inv_det
    # Step 9: the conservative t > deltaT test.
    delta_t = None
    if bounds:
        if max_z_length is None:
            delta_t = wt.delta_t(X, Y, Z, e0, e1, e2, inv_det, prec)
        else:
            delta_t = wt.delta_t(X, Y, Z, e0, e1, e2, inv_det, prec, max_z_length=max_z_length)
        alive &= ~(t <= delta_t)
    # Only hits are reported: keep them, then step 10, the hit point and its error.
    hits = np.flatnonzero(alive)
    all_hit = rows is None and hits.size == n
    if not all_hit:
        t, b0, b1, b2 = t[hits], b0[hits], b1[hits], b2[hits]
        delta_t = None if delta_t is None else delta_t[hits]
        p0, p1, p2 = (a if a.strides[0] == 0 else a[hits] for a in (p0, p1, p2))
    p, p_error = wt.hit_point(b0, b1, b2, p0, p1, p2, prec, bounds)
    # Write the hits; ``out`` already says "miss" (+inf, NaN, False) everywhere else.
    if all_hit:
        where = slice(start, start + n)
    else:
        where = start + (hits if rows is None else rows[hits])
    out.hit[where] = True
    out.t[where] = t
    out.b0[where] = b0
    out.b1[where] = b1
    out.b2[where] = b2
    if bounds:
        out.delta_t[where] = delta_t
    # Column by column: numpy's scatter of 3-float rows is several times slower.
    for c in range(3):
        out.p[:, c][where] = p[:, c]
        if bounds:
            out.p_error[:, c][where] = p_error[:, c]


def hit_point_from_t(origins, directions, hits: TriangleHits, *, prec: Precision | None = None):
    """Corrected hit point: ``o + t d`` with an error box that contains the exact ray hit.

    pbrt's ``p = sum b_i p_i`` with ``p_error = gamma(7) sum |b_i p_i|`` lies within
    ``p_error`` of the triangle's *plane* (all pbrt's ray offsetting needs), but not of the
    exact ray/triangle intersection point: the computed barycentrics carry the absolute error
    of the edge functions, which moves p *along* the plane by up to ~60 times ``p_error`` in
    our tests (docs/findings.md, "intersect_triangle p_error"). This variant derives the box
    from pbrt's t bound instead.

    Parameters
    ----------
    origins, directions : (N, 3) or (3,) array, the rays given to :func:`intersect_triangle`.
    hits : TriangleHits, its result.

    Returns
    -------
    p, p_error : (N, 3) arrays, NaN where there is no hit.

    Error bound
    -----------
    ``p = o + t d`` (one product and one sum per component) and
    ``p_error = gamma(3) (|o| + |t d|) + (1 + gamma(3)) |d| delta_t``: the exact hit is
    ``o + t_exact d`` with ``|t - t_exact| <= delta_t`` (pbrt's bound, PBR 3e section 3.9.6),
    so it lies within ``|d| delta_t`` of ``o + t d``, whose evaluation error is at most
    ``gamma(2) (|o| + |t d|)``; the gamma(3) and (1 + gamma(3)) factors absorb the rounding of
    the bound's own evaluation. Assumes the same as :func:`intersect_triangle` and a hit
    computed with ``bounds=True``.
    """
    prec = resolve_precision(prec, origins=origins, directions=directions, t=hits.t)
    o = as_vectors(origins, "origins", prec)
    d = as_vectors(directions, "directions", prec)
    n = hits.t.shape[0]
    o = np.broadcast_to(o, (n, 3))
    d = np.broadcast_to(d, (n, 3))
    with np.errstate(all="ignore"):
        t = hits.t[:, None]
        td = t * d
        p = o + td
        g3 = prec.gamma(3)
        err = g3 * (np.abs(o) + np.abs(td)) + (prec.type(1) + g3) * (
            np.abs(d) * hits.delta_t[:, None]
        )
        miss = ~hits.hit[:, None]
        nan = prec.type(np.nan)
        return np.where(miss, nan, p), np.where(miss, nan, err)
