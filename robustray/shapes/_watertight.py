"""The phases of the watertight ray/triangle test, shared by every caller of the kernel.

pbrt-v4 computes the Woop-Benthin-Wald test ("Watertight ray/triangle intersection", JCGT
2(1), 2013) in one free function, ``IntersectTriangle(ray, tMax, p0, p1, p2)``
(``shapes.cpp``; PBR 4e section 6.5.3, error bounds 6.8.4; pbrt-v3 ``Triangle::Intersect``,
PBR 3e sections 3.6.2 and 3.9.6). Here its steps are functions of their own, vectorised over
rays, so that :func:`robustray.shapes.triangle.intersect_triangle` (one triangle per ray)
and the BVH's pair kernel (:func:`robustray._bvh_kernel.pair_hits`: the per-ray steps once per ray,
then many triangles per ray) run the very same operations in the same order, and so give the
same bits:

1. :func:`degenerate`: the triangle test that comes first in pbrt-v4;
2. ray preparation, once per ray: :func:`max_dimension` and :class:`Permutation` (pbrt's
   ``kz``, ``kx``, ``ky``), :func:`shear` (``Sx``, ``Sy``, ``Sz``);
3. :func:`to_ray_space`: the vertices translated by -o and sheared (the permutation is the
   caller's, who knows how its vertices are laid out);
4. :func:`edge_functions`: the v4 or v3 form (:func:`edge_functions_v4`,
   :func:`edge_functions_v3`), then pbrt's float32 double fallback
   (:func:`edge_fallback_double`);
5. :func:`edge_and_determinant_test`, :func:`hit_distance` (tScaled, its range test, t);
6. :func:`delta_t`, the conservative bound on the error of t; :func:`hit_point` and its
   ``p_error``.

Callers reach the phases as attributes of this module when they run (``_watertight.delta_t``,
never a name imported once), and the phases call one another the same way, so that
``tests/quality`` can replace one phase (a planted bug) and every kernel sees it. Every
operation is elementwise, in the working dtype, except pbrt's own explicit double steps (the
v3 cross product and the float32 edge fallback), which are written out and cast back.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .. import _eft
from ..precision import FLOAT32, FLOAT64, Precision

__all__ = [
    "NEXT_AXIS",
    "Permutation",
    "degenerate",
    "delta_t",
    "edge_and_determinant_test",
    "edge_fallback_double",
    "edge_functions",
    "edge_functions_v3",
    "edge_functions_v4",
    "hit_distance",
    "hit_point",
    "max3",
    "max_abs3",
    "max_abs_rows",
    "max_dimension",
    "permutation",
    "shear",
    "to_ray_space",
]


#: ``NEXT_AXIS[k]`` is ``k + 1`` modulo 3: pbrt's ``kx = kz + 1``, ``ky = kx + 1`` (wrapped).
NEXT_AXIS = np.array([1, 2, 0], dtype=np.intp)


# --------------------------------------------------------------------------------------------
# 1. The degenerate-triangle test.


def _cross_v3(ax, ay, az, bx, by, bz, prec: Precision):
    """pbrt-v3 ``Cross``: the components are evaluated in double and rounded back to Float.

    For float32 inputs the products are exact in float64, so a component is zero in float64
    exactly when it is zero exactly; the cast back may still underflow to zero.
    """
    f64 = FLOAT64.dtype
    ax, ay, az, bx, by, bz = (v.astype(f64) for v in (ax, ay, az, bx, by, bz))
    cx = ay * bz - az * by
    cy = az * bx - ax * bz
    cz = ax * by - ay * bx
    return cx.astype(prec.dtype), cy.astype(prec.dtype), cz.astype(prec.dtype)


def _cross_v4(ax, ay, az, bx, by, bz, prec: Precision):
    """pbrt-v4 ``Cross``: each component is a ``DifferenceOfProducts`` in Float.

    The three are evaluated in one call on the stacked operands (``DifferenceOfProducts`` is
    elementwise, so each component gets the value of its own call; one call instead of three
    is what matters for the one-ray calls of a harness batch).
    """
    n = np.shape(ax)[0]
    r = _eft.difference_of_products(
        np.concatenate((ay, az, ax)),
        np.concatenate((bz, bx, by)),
        np.concatenate((az, ax, ay)),
        np.concatenate((by, bz, bx)),
        prec,
    )
    return r[:n], r[n : 2 * n], r[2 * n :]


def degenerate(p0, p1, p2, prec: Precision, edge_form: str) -> np.ndarray:
    """True where pbrt rejects the triangle as degenerate (zero squared cross product).

    pbrt-v4's first step: ``LengthSquared(Cross(p2 - p0, p1 - p0)) == 0`` (since commit
    6e1f4857). v3 ``Triangle::Intersect`` rejects after the hit test (its step 11): with the
    default uv parameterisation (0,0), (1,0), (1,1) that a mesh without uvs gets,
    ``dpdu = dp12 - dp02`` and ``dpdv = -dp12`` (``dp02 = p0 - p2``, ``dp12 = p1 - p2``), and
    the hit fails when ``|Cross(dpdu, dpdv)|^2 == 0`` *and* ``|Cross(p2 - p0, p1 - p0)|^2 == 0``,
    both crosses in v3's double form. The rejection does not depend on the ray, so doing it
    first gives the same hit set. ``LengthSquared`` is ``x*x + y*y + z*z`` in Float, so a
    tiny but valid triangle whose squared cross product underflows is rejected too (pbrt).
    ``p0``, ``p1``, ``p2`` are (M, 3) rows, one triangle each.
    """
    a = p2 - p0
    b = p1 - p0
    if edge_form == "v4":
        cx, cy, cz = _cross_v4(a[:, 0], a[:, 1], a[:, 2], b[:, 0], b[:, 1], b[:, 2], prec)
        return cx * cx + cy * cy + cz * cz == 0
    cx, cy, cz = _cross_v3(a[:, 0], a[:, 1], a[:, 2], b[:, 0], b[:, 1], b[:, 2], prec)
    ng_zero = cx * cx + cy * cy + cz * cz == 0
    dp02 = p0 - p2
    dp12 = p1 - p2
    dpdu = dp12 - dp02
    dpdv = -dp12
    ux, uy, uz = _cross_v3(
        dpdu[:, 0], dpdu[:, 1], dpdu[:, 2], dpdv[:, 0], dpdv[:, 1], dpdv[:, 2], prec
    )
    return ng_zero & (ux * ux + uy * uy + uz * uz == 0)


# --------------------------------------------------------------------------------------------
# 2. Ray preparation: the permutation and the shear, once per ray.


def max_dimension(abs_d: np.ndarray) -> np.ndarray:
    """pbrt ``MaxDimension`` / ``MaxComponentIndex`` of the (N, 3) rows |d|: strict
    comparisons, so ties go to the higher index (all equal gives 2, x = y > z gives 1).

    ``(x > y) ? ((x > z) ? 0 : 2) : ((y > z) ? 1 : 2)`` as ``2 - 2 [x>y & x>z] - [x<=y & y>z]``
    on one-byte flags (a NaN component makes its comparisons false, as in pbrt).
    """
    x, y, z = abs_d[:, 0], abs_d[:, 1], abs_d[:, 2]
    x_gt_y = x > y
    is0 = (x_gt_y & (x > z)).view(np.uint8)
    is1 = ((y > z) & ~x_gt_y).view(np.uint8)
    k = np.subtract(2, is0 << 1, dtype=np.uint8)
    k -= is1
    return k.astype(np.intp)


class Permutation:
    """pbrt's per-ray axis permutation (kx, ky, kz), applied to (N, 3) arrays.

    ``kz`` (N,) is the dominant axis of |d| (:func:`max_dimension`) and ``kx = kz + 1``,
    ``ky = kx + 1`` (mod 3), which keeps the winding. The most common kz is applied to every
    row as plain column reads, then the rows with another kz (usually few: directions
    cluster) are overwritten from ``np.take`` at flat indices ``3 r + k`` of the row-major
    array (or from the 3 entries of a vector shared by every ray, a stride-0 broadcast). The
    indices are in range by construction, so ``take`` runs without its bounds check
    (``mode="wrap"``/``"clip"`` are several times faster than the default ``"raise"``).
    """

    def __init__(self, kz: np.ndarray):
        self.kz = kz
        self.n = n = kz.shape[0]
        counts = [int(np.count_nonzero(kz == k)) for k in range(3)] if n else [0, 0, n]
        major = int(np.argmax(counts))
        self.axes = ((major + 1) % 3, (major + 2) % 3, major)
        self.minor = None
        if counts[major] != n:
            self.minor = np.flatnonzero(kz != major)
            kzm = kz[self.minor]
            kxm = NEXT_AXIS[kzm]
            self.minor_axes = (kxm, NEXT_AXIS[kxm], kzm)
            base = 3 * self.minor
            self.minor_flat = tuple(base + k for k in self.minor_axes)

    def __call__(self, a: np.ndarray) -> tuple[Any, Any, Any]:
        """Columns (kx, ky, kz) of ``a`` as three (N,) arrays (or, when every ray has the
        same permutation, views, or scalars for a shared vector)."""
        shared = self.n > 0 and a.strides[0] == 0
        kx, ky, kz = self.axes
        if self.minor is None:
            if shared:
                return a[0, kx], a[0, ky], a[0, kz]
            return a[:, kx], a[:, ky], a[:, kz]
        if shared:
            row = a[0]
            cols = np.full(self.n, row[kx]), np.full(self.n, row[ky]), np.full(self.n, row[kz])
            for col, k in zip(cols, self.minor_axes, strict=True):
                col[self.minor] = np.take(row, k, mode="clip")
            return cols
        cols = a[:, kx].copy(), a[:, ky].copy(), a[:, kz].copy()
        flat = np.ascontiguousarray(a).reshape(-1)
        for col, i in zip(cols, self.minor_flat, strict=True):
            col[self.minor] = np.take(flat, i, mode="wrap")
        return cols


def permutation(d: np.ndarray) -> Permutation:
    """The :class:`Permutation` of the (N, 3) directions ``d``: pbrt's
    ``kz = MaxComponentIndex(Abs(ray.d))``. One direction shared by every ray (a stride-0
    broadcast) gives one permutation, found from that direction alone."""
    n = d.shape[0]
    if n > 0 and d.strides[0] == 0:
        return Permutation(np.broadcast_to(max_dimension(np.abs(d[:1])), (n,)))
    return Permutation(max_dimension(np.abs(d)))


def shear(dx, dy, dz, prec: Precision, out=(None, None, None)):
    """pbrt's shear coefficients of the permuted direction: ``Sx = -d.x / d.z``,
    ``Sy = -d.y / d.z``, ``Sz = 1 / d.z`` (one rounding each: the negation is exact).
    ``out`` optionally names the three arrays to write them into."""
    sx = np.divide(-dx, dz, out=out[0])
    sy = np.divide(-dy, dz, out=out[1])
    sz = np.divide(prec.type(1), dz, out=out[2])
    return sx, sy, sz


# --------------------------------------------------------------------------------------------
# 3-5. Ray space, edge functions, the edge and determinant tests, the hit distance.


def to_ray_space(X, Y, Z, ox, oy, oz, sx, sy) -> None:
    """pbrt's "transform triangle vertices to ray coordinate space", in place.

    ``X``, ``Y``, ``Z`` are (3, N): row i holds vertex i's permuted (kx, ky, kz) coordinates
    for each ray; ``ox``, ``oy``, ``oz`` the permuted origin and ``sx``, ``sy`` the shear, (N,)
    or scalars. Translates by -o, then shears x and y (``x += Sx z``, ``y += Sy z``); z is
    scaled by Sz only after the edge tests (:func:`hit_distance`), as in pbrt.
    """
    X -= ox
    Y -= oy
    Z -= oz
    X += sx * Z
    Y += sy * Z


def edge_functions_v3(x0, y0, x1, y1, x2, y2, prec: Precision):
    """pbrt-v3 edge functions, plain products and one subtraction each."""
    e0 = x1 * y2 - y1 * x2
    e1 = x2 * y0 - y2 * x0
    e2 = x0 * y1 - y0 * x1
    return e0, e1, e2


def edge_functions_v4(x0, y0, x1, y1, x2, y2, prec: Precision):
    """pbrt-v4 edge functions, each a ``DifferenceOfProducts`` (Kahan, with an exact fma).

    In float32 the stacked operands are widened to float64 once
    (:func:`robustray._eft.difference_of_products32`, bit-identical to the fma form).
    """
    # e0 = DoP(x1, y2, y1, x2), e1 = DoP(x2, y0, y2, x0), e2 = DoP(x0, y1, y0, x1), evaluated
    # in one elementwise call on the stacked operands (the same values as three calls).
    n = np.shape(x0)[0]
    a = np.concatenate((x1, x2, x0))
    b = np.concatenate((y2, y0, y1))
    c = np.concatenate((y1, y2, y0))
    d = np.concatenate((x2, x0, x1))
    if prec is FLOAT32:
        # Widened without an errstate of its own: the callers run inside theirs (signalling
        # NaNs warn when widened).
        a, b, c, d = (v.astype(np.float64) for v in (a, b, c, d))
        e = _eft.difference_of_products32(a, b, c, d)
    else:
        e = _eft.difference_of_products(a, b, c, d, prec)
    return e[:n], e[n : 2 * n], e[2 * n :]


def edge_fallback_double(e0, e1, e2, x0, y0, x1, y1, x2, y2, prec: Precision):
    """pbrt's double-precision recompute when any edge function is exactly zero.

    Only when Float is float (``sizeof(Float) == sizeof(float)``): all three edge functions
    are recomputed from the float coordinates with double products and a double subtraction
    and rounded back to float. pbrt writes the operands swapped (``e0 = y2*x1 - x2*y1``),
    which is the same value. This explicit float64 step is pbrt's own (docs/design.md
    section 2); the products are exact in float64, so a recomputed edge function is zero
    only when it is exactly zero (or underflows when rounded back to float32). Identical in
    v3 and v4; v4's double path does not use DifferenceOfProducts.
    """
    if prec is not FLOAT32:
        return e0, e1, e2
    fire = (e0 == 0) | (e1 == 0) | (e2 == 0)
    if not fire.any():
        return e0, e1, e2
    idx = np.flatnonzero(fire)
    f64 = FLOAT64.dtype
    X0, Y0, X1, Y1, X2, Y2 = (v[idx].astype(f64) for v in (x0, y0, x1, y1, x2, y2))
    e0, e1, e2 = e0.copy(), e1.copy(), e2.copy()
    e0[idx] = (Y2 * X1 - X2 * Y1).astype(prec.dtype)
    e1[idx] = (Y0 * X2 - X0 * Y2).astype(prec.dtype)
    e2[idx] = (Y1 * X0 - X1 * Y0).astype(prec.dtype)
    return e0, e1, e2


def edge_functions(X, Y, prec: Precision, edge_form: str):
    """pbrt's "compute edge function coefficients" in the ``edge_form`` ("v4" or "v3"),
    then its "fall back to double-precision test at triangle edges", on the (3, N) sheared
    coordinates of :func:`to_ray_space`. Returns ``(e0, e1, e2)``."""
    edges = edge_functions_v4 if edge_form == "v4" else edge_functions_v3
    e0, e1, e2 = edges(X[0], Y[0], X[1], Y[1], X[2], Y[2], prec)
    return edge_fallback_double(e0, e1, e2, X[0], Y[0], X[1], Y[1], X[2], Y[2], prec)


def edge_and_determinant_test(e0, e1, e2):
    """pbrt's "perform triangle edge and determinant tests": ``(inside, det)`` with
    ``inside`` False where the edge functions have mixed signs or ``det = e0 + e1 + e2`` is
    zero (a NaN edge function passes, as in pbrt: no comparison with NaN is true)."""
    neg = (e0 < 0) | (e1 < 0) | (e2 < 0)
    pos = (e0 > 0) | (e1 > 0) | (e2 > 0)
    inside = ~(neg & pos)
    det = e0 + e1 + e2
    inside &= det != 0
    return inside, det


def hit_distance(e0, e1, e2, det, Z, sz, tmax, prec: Precision):
    """pbrt's "compute scaled hit distance to triangle and test against ray t range", then
    the t of "compute barycentric coordinates and t value".

    Scales ``Z`` (3, N) by ``Sz`` in place, forms ``tScaled = e0 z0 + e1 z1 + e2 z2`` and
    rejects a tScaled of the wrong sign or beyond ``tmax * det``. Returns
    ``(in_range, t, inv_det)`` with ``inv_det = 1 / det`` and ``t = tScaled * inv_det``
    (the barycentrics are ``e_i * inv_det``).
    """
    Z *= sz
    t_scaled = e0 * Z[0]
    t_scaled += e1 * Z[1]
    t_scaled += e2 * Z[2]
    tmax_det = tmax * det
    in_range = ~((det < 0) & ((t_scaled >= 0) | (t_scaled < tmax_det)))
    in_range &= ~((det > 0) & ((t_scaled <= 0) | (t_scaled > tmax_det)))
    inv_det = prec.type(1) / det
    t = np.multiply(t_scaled, inv_det, out=t_scaled)
    return in_range, t, inv_det


# --------------------------------------------------------------------------------------------
# 6. The error bounds: deltaT and the hit point's.


def delta_t(xs, ys, zs, e0, e1, e2, inv_det, prec: Precision, max_z_length=None) -> np.ndarray:
    """pbrt's conservative bound deltaT on the error of t ("ensure that computed triangle t
    is conservatively greater than zero"), every term named.

    ``xs``, ``ys``, ``zs`` are (3, N) stacks (arrays or sequences of three (N,) arrays) of
    the transformed vertex coordinates: x and y after the shear, z after scaling by Sz. The
    formulas and their evaluation order are pbrt's (identical in v3 and v4; PBR 3e section
    3.9.6, 4e section 6.8.4):

    - max_zt = max|z_i|, delta_z = gamma(3) max_zt
    - max_xt = max|x_i|, max_yt = max|y_i|
    - delta_x = gamma(5) (max_xt + max_zt), delta_y = gamma(5) (max_yt + max_zt)
    - delta_e = 2 (gamma(2) max_xt max_yt + delta_y max_xt + delta_x max_yt)
    - max_e = max|e_i|
    - delta_t = 3 (gamma(3) max_e max_zt + delta_e max_zt + delta_z max_e) |inv_det|

    Why (PBR 3e section 3.9.6): a transformed z_i has three roundings (the translation,
    ``Sz = 1/d_z`` and the product), so its error is at most gamma(3) |z_i| (delta_z); x_i
    and y_i have five (two translations, ``Sx``, the product and the sum), at most gamma(5)
    of ``|x_i| + |z|`` (delta_x, delta_y); an edge function's two products and difference of
    such coordinates give delta_e, and tScaled's products and sums of three such terms give
    the factor 3 and the remaining terms; ``|inv_det|`` turns the bound on tScaled into one
    on t. The gamma(5) and gamma(2) derivations are questioned upstream (mmp/pbrt-v3#310,
    #312).

    ``max_z_length`` (the corrected bound, ``t_bound="corrected"``): the z extent *before*
    scaling by Sz, used in delta_x and delta_y in place of max_zt. The shear's rounding error
    is of order gamma(n) (|x| + |Sx z|) with |Sx| = |d_x / d_z| <= 1 after the permutation,
    so it is bounded by gamma(5) (max_xt + max|z|) in units of length; pbrt's max_zt is in
    units of t (length / |d_z|), which is too small when |d_z| > 1 (docs/findings.md,
    "Triangle: deltaT is not an upper bound for long directions") and too large when
    |d_z| < 1.
    """
    g2, g3, g5 = prec.gamma(2), prec.gamma(3), prec.gamma(5)
    two, three = prec.type(2), prec.type(3)
    # Same operations in the same order as the formulas above; out= only reuses buffers.
    max_zt = max_abs_rows(zs)
    max_xt = max_abs_rows(xs)
    max_yt = max_abs_rows(ys)
    max_e = max_abs3(e0, e1, e2)
    delta_z = g3 * max_zt
    shear_z = max_zt if max_z_length is None else max_z_length
    tmp = max_xt + shear_z
    delta_x = np.multiply(g5, tmp, out=tmp)
    tmp = max_yt + shear_z
    delta_y = np.multiply(g5, tmp, out=tmp)
    acc = g2 * max_xt
    acc *= max_yt
    _add_product(acc, delta_y, max_xt)
    _add_product(acc, delta_x, max_yt)
    delta_e = np.multiply(two, acc, out=acc)
    acc = g3 * max_e
    acc *= max_zt
    _add_product(acc, delta_e, max_zt)
    _add_product(acc, delta_z, max_e)
    np.multiply(three, acc, out=acc)
    acc *= np.abs(inv_det)
    return acc


def _add_product(acc, x, y) -> None:
    """``acc += x * y``, two roundings as written, with ``x``'s buffer reused for the product."""
    np.multiply(x, y, out=x)
    acc += x


def hit_point(b0, b1, b2, p0, p1, p2, prec: Precision, bounds: bool):
    """pHit = b0 p0 + b1 p1 + b2 p2 (left to right) and pError = gamma(7) sum |b_i p_i|
    (pbrt-v4 ``Triangle::InteractionFromIntersection``; PBR 3e section 3.9.4).

    Why gamma(7): each barycentric ``b_i = e_i / det`` carries the edge function's and the
    division's rounding, the product ``b_i p_i`` one more and the two sums two more, all
    relative to ``|b_i p_i|`` (pbrt's derivation; it bounds the distance to the triangle's
    plane, not to the exact hit: see :func:`robustray.shapes.triangle.hit_point_from_t`).

    ``b_i`` are (M,) and ``p_i`` (M, 3); a vertex shared by every row (a stride-0 broadcast)
    is used as one (3,) vector. The products are formed as (3, M) arrays (component-major,
    which avoids numpy's slow length-3 inner loops); the (M, 3) results are their
    transposes. With ``bounds`` False the error is not computed (None).
    """
    t0 = _times_vertex(b0, p0)
    t1 = _times_vertex(b1, p1)
    t2 = _times_vertex(b2, p2)
    p = t0 + t1
    p += t2
    if not bounds:
        return p.T, None
    acc = np.abs(t0, out=t0)
    acc += np.abs(t1, out=t1)
    acc += np.abs(t2, out=t2)
    acc *= prec.gamma(7)
    return p.T, acc.T


def _times_vertex(b: np.ndarray, v: np.ndarray) -> np.ndarray:
    """(3, M) products ``b[m] * v[m, c]``; ``v`` is (M, 3), possibly one broadcast vector."""
    if v.shape[0] and v.strides[0] == 0:
        return v[0][:, None] * b
    return v.T * b


def max_abs_rows(a):
    """``max(|a[0]|, max(|a[1]|, |a[2]|))``; one abs for a (3, N) array."""
    if not isinstance(a, np.ndarray):
        return max_abs3(a[0], a[1], a[2])
    m = np.abs(a)
    np.maximum(m[1], m[2], out=m[1])
    return np.maximum(m[0], m[1], out=m[0])


def max3(a, b, c):
    """pbrt ``MaxComponentValue``: ``std::max(x, std::max(y, z))``, the same as
    ``np.maximum`` on non-NaN inputs."""
    m = np.maximum(b, c)
    return np.maximum(a, m, out=m)


def max_abs3(a, b, c):
    """pbrt ``MaxComponentValue`` of (|a|, |b|, |c|) (|.| is never -0, so the order of equal
    zeros is moot)."""
    return max3(np.abs(a), np.abs(b), np.abs(c))
