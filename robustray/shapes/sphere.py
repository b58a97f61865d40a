"""Ray/sphere intersection with pbrt's conservative t intervals and hit-point bounds.

Two faithful kernels (pbrt-v3 ``src/shapes/sphere.cpp``, pbrt-v4 ``src/pbrt/shapes.h``; PBR 3e
section 3.2 and 3.9, 4e section 6.2 and 6.8):

- ``"v3"``: pbrt-v3 ``Sphere::Intersect``. The world ray goes to object space with the
  error-returning transform, which *advances* the origin to the far side of its error box but
  leaves tMax unchanged (its decrement is commented out in ``src/core/transform.h``); the
  coefficients are EFloats and
  the roots come from ``Quadratic(EFloat)``, whose discriminant is a double computed from the
  values only (pbrt-v3#44).
- ``"v4"``: pbrt-v4 ``Sphere::BasicIntersect``. The ray goes to object space as interval
  point and vector (``Point3fi``/``Vector3fi``), the origin is *not* advanced, and the
  discriminant is the reformulation ``4a (r + |v|)(r - |v|)`` in interval arithmetic with
  ``v = o - (b / 2a) d``.

Both then refine the hit by reprojection onto the sphere, handle partial spheres (zMin, zMax,
phiMax) with pbrt's retry on the far root, bound the object-space point by ``gamma(5) |p|``
and carry it to world space with the error-propagating point transform.

Every step is a small module-level function so that ``tests/quality`` can plant a bug in one.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..efloat import EFloat
from ..efloat import quadratic as efloat_quadratic
from ..errors import InvalidArgument, PrecisionMismatch, describe
from ..interval import Interval, sqr
from ..interval import sqrt as interval_sqrt
from ..precision import FLOAT32, Precision, resolve_precision
from ..transform import Transform
from ..validate import as_float_array, broadcast_rows, ray_arguments

__all__ = ["SphereHits", "intersect_sphere"]

_VARIANTS = ("v4", "v3")


@dataclass(frozen=True)
class SphereHits:
    """Per-ray result of :func:`intersect_sphere` (arrays of length N, working dtype).

    Attributes
    ----------
    hit : (N,) bool
        Whether pbrt reports an intersection.
    t : (N,)
        pbrt's returned ``tHit``: the EFloat's value (v3) or the interval's midpoint (v4);
        ``+inf`` where there is no hit. Measured from the point at ``t_offset`` on the
        caller's ray (see below).
    t_low, t_high : (N,)
        The root's interval ``[t_low, t_high]`` on the same scale as ``t``; NaN on a miss.
    t_offset : (N,)
        Where ``t = 0`` lies on the caller's ray, in the caller's parameter. v3 measures t
        from the object-space origin *advanced* by the transform (pbrt-v3
        ``Transform(Ray, &oErr, &dErr)``), so the caller's parameter of the hit is about
        ``t_offset + t``; ``t_offset = dt = (|d| . oErr) / |d|^2 >= 0`` is pbrt's advance. v4
        does not advance: ``t_offset = 0``. NaN on a miss.
    root : (N,) int8
        0 when the nearer root t0 was used, 1 for t1 (after t0 was at or behind the origin, or
        clipped away on a partial sphere), -1 on a miss.
    p, p_error : (N, 3)
        World-space hit point and its componentwise error bound (v4: the midpoint and the
        half-widths of the ``Point3fi``, what pbrt's ``Interaction::p()`` and
        ``pi.Error()`` return). NaN on a miss.
    p_object, p_error_object : (N, 3)
        The refined object-space hit and ``gamma(5) |p_object|``. NaN on a miss.
    normal : (N, 3)
        Outward unit normal in world space: ``p_object / |p_object|`` carried by the inverse
        transpose and renormalised (pbrt computes ``Normalize(Cross(dpdu, dpdv))``, which is
        parallel to ``p_object``; its ``ParialSphere.Normal`` test checks exactly this).
    phi : (N,)
        Azimuth of ``p_object`` in [0, 2 pi). NaN on a miss.
    """

    hit: np.ndarray
    t: np.ndarray
    t_low: np.ndarray
    t_high: np.ndarray
    t_offset: np.ndarray
    root: np.ndarray
    p: np.ndarray
    p_error: np.ndarray
    p_object: np.ndarray
    p_error_object: np.ndarray
    normal: np.ndarray
    phi: np.ndarray

    def __len__(self) -> int:
        return self.hit.shape[0]


# --------------------------------------------------------------------------------------------
# The steps, one function each (the quality tests monkeypatch these).
# --------------------------------------------------------------------------------------------


def _object_ray_v3(o, d, world_to_object: Transform):
    """pbrt-v3 ``(*WorldToObject)(r, &oErr, &dErr)``: the origin error of the transformed
    point (before the advance), the direction error, and the advance ``dt`` itself (the
    line ``tMax -= dt`` is commented out in pbrt-v3, so tMax is not reduced)."""
    o2, o_err = world_to_object.apply_point_with_error(o)
    d2, d_err = world_to_object.apply_vector_with_error(d)
    o2, dt = world_to_object._advance(o2, d2, o_err)
    return o2, d2, o_err, d_err, dt


def _object_ray_v4(o, d, world_to_object: Transform):
    """pbrt-v4 ``objectFromRender(Point3fi(r.o))`` and ``(Vector3fi(r.d))``: the exact
    formulas of ``Transform(Point3fi)`` (the inputs are exact), then ``FromValueAndError``."""
    prec = world_to_object.prec
    o2, o_err = world_to_object.apply_point_with_error(o)
    d2, d_err = world_to_object.apply_vector_with_error(d)
    oi = [Interval.from_value_and_error(o2[:, k], o_err[:, k], prec) for k in range(3)]
    di = [Interval.from_value_and_error(d2[:, k], d_err[:, k], prec) for k in range(3)]
    return oi, di


def _coefficients_v3(o2, d2, o_err, d_err, radius, prec: Precision):
    """pbrt-v3 EFloat coefficients: ``a = dx dx + dy dy + dz dz``,
    ``b = 2 (dx ox + dy oy + dz oz)``, ``c = ox ox + oy oy + oz oz - EFloat(r) EFloat(r)``
    (the 2 and r are promoted to exact EFloats, so each multiply widens by an ulp)."""
    ox, oy, oz = (EFloat(o2[:, k], o_err[:, k], prec) for k in range(3))
    dx, dy, dz = (EFloat(d2[:, k], d_err[:, k], prec) for k in range(3))
    a = dx * dx + dy * dy + dz * dz
    b = EFloat(prec.type(2), prec=prec) * (dx * ox + dy * oy + dz * oz)
    er = EFloat(radius, prec=prec)
    c = ox * ox + oy * oy + oz * oz - er * er
    return a, b, c


def _coefficients_v4(oi, di, radius, prec: Precision):
    """pbrt-v4 Interval coefficients: ``a = Sqr(dx) + Sqr(dy) + Sqr(dz)``,
    ``b = 2 (dx ox + dy oy + dz oz)`` (Float times Interval: the nudging scalar path),
    ``c = Sqr(ox) + Sqr(oy) + Sqr(oz) - Sqr(Interval(r))``."""
    a = sqr(di[0]) + sqr(di[1]) + sqr(di[2])
    b = prec.type(2) * (di[0] * oi[0] + di[1] * oi[1] + di[2] * oi[2])
    c = sqr(oi[0]) + sqr(oi[1]) + sqr(oi[2]) - sqr(Interval(radius, prec=prec))
    return a, b, c


def _discriminant_v4(oi, di, a: Interval, b: Interval, radius, prec: Precision) -> Interval:
    """pbrt-v4's cancellation-free discriminant ``4a (r + |v|)(r - |v|)``.

    ``v = o - (b / (2a)) d`` is the vector from the centre to the point of the line closest
    to it, and ``b^2 - 4ac = 4a (r^2 - |v|^2)`` for the exact coefficients; evaluated as
    ``((4 a) (R + |v|)) (R - |v|)`` with ``R = Interval(r)`` and
    ``|v| = Sqrt(Sqr(vx) + Sqr(vy) + Sqr(vz))`` (PBR 4e section 6.8.3's "more accurate
    discriminant").
    """
    f = b / (prec.type(2) * a)
    v = [oi[k] - f * di[k] for k in range(3)]
    length = interval_sqrt(sqr(v[0]) + sqr(v[1]) + sqr(v[2]))
    r = Interval(radius, prec=prec)
    return prec.type(4) * a * (r + length) * (r - length)


def _roots_v4(a: Interval, b: Interval, c: Interval, discrim: Interval, prec: Precision):
    """pbrt-v4: ``ok = !(discrim.low < 0)``; ``q = -0.5 (b -+ Sqrt(discrim))`` by the sign
    of Float(b) (the midpoint); ``t0 = q / a``, ``t1 = c / q``, swapped on ``t0.low > t1.low``.
    """
    ok = ~(discrim.low < 0)
    root = interval_sqrt(discrim)
    half = prec.type(-0.5)
    qm, qp = half * (b - root), half * (b + root)
    neg = b.midpoint() < 0
    q = Interval._raw(np.where(neg, qm.low, qp.low), np.where(neg, qm.high, qp.high), prec)
    t0 = q / a
    t1 = c / q
    swap = t0.low > t1.low
    n0 = (np.where(swap, t1.low, t0.low), np.where(swap, t1.high, t0.high))
    n1 = (np.where(swap, t0.low, t1.low), np.where(swap, t0.high, t1.high))
    mid0 = Interval._raw(n0[0], n0[1], prec).midpoint()
    mid1 = Interval._raw(n1[0], n1[1], prec).midpoint()
    return ok, (mid0, *n0), (mid1, *n1)


def _roots_v3(a: EFloat, b: EFloat, c: EFloat):
    """pbrt-v3 ``Quadratic(EFloat)`` (:func:`robustray.efloat.quadratic`)."""
    ok, t0, t1 = efloat_quadratic(a, b, c)
    return ok, (t0.v, t0.low, t0.high), (t1.v, t1.low, t1.high)


def _select_root(t0, t1, tmax):
    """pbrt's conservative choice: no hit if ``t0.high > tMax`` or ``t1.low <= 0``; take t0,
    or t1 when ``t0.low <= 0`` (then no hit if ``t1.high > tMax``). Returns (alive, use1)."""
    alive = ~((t0[2] > tmax) | (t1[1] <= 0))
    use1 = t0[1] <= 0
    alive &= ~(use1 & (t1[2] > tmax))
    return alive, use1


def _hit_point(o, d, t, radius, prec: Precision):
    """``pHit = o + d t`` (pbrt ``Ray::operator()``), refined by reprojection
    ``pHit *= r / Distance(pHit, 0)``, with pbrt's ``x = 1e-5f r`` when x = y = 0 (the
    literal is a float even in double builds, so it is float32(1e-5) in both precisions)."""
    p = o + d * t[:, None]
    dist = np.sqrt(p[:, 0] * p[:, 0] + p[:, 1] * p[:, 1] + p[:, 2] * p[:, 2])
    p = p * (radius / dist)[:, None]
    pole = (p[:, 0] == 0) & (p[:, 1] == 0)
    fix = prec.type(FLOAT32.type(1e-5)) * radius
    p[:, 0] = np.where(pole, fix, p[:, 0])
    return p, pole


def _phi(p, prec: Precision):
    """``phi = atan2(y, x)``, plus ``2 Pi`` if negative (numpy's atan2 in the working dtype,
    which may differ from the C library's in the last bit)."""
    phi = np.arctan2(p[:, 1], p[:, 0])
    two_pi = prec.type(2) * prec.type(np.pi)
    return np.where(phi < 0, phi + two_pi, phi)


def _clipped(p, phi, radius, z_min, z_max, phi_max):
    """pbrt's partial-sphere test: ``(zMin > -r && z < zMin) || (zMax < r && z > zMax) ||
    phi > phiMax``."""
    z = p[:, 2]
    return ((z_min > -radius) & (z < z_min)) | ((z_max < radius) & (z > z_max)) | (phi > phi_max)


def _p_error(p, prec: Precision):
    """pbrt's reprojection bound ``gamma(5) |pHit|`` (PBR 3e section 3.9.4, eq. 3.14)."""
    return prec.gamma(5) * np.abs(p)


def _to_world_v3(p, p_err, object_to_world: Transform):
    """pbrt-v3 ``(*ObjectToWorld)(SurfaceInteraction)``: the point transform with incoming
    error (``Transform(p, pErrIn, &pErrOut)``)."""
    return object_to_world.apply_point_with_error(p, p_err)


def _to_world_v4(p, p_err, object_to_world: Transform):
    """pbrt-v4 ``renderFromObject(Point3fi(pHit, pError))``: the interval is built with
    ``FromValueAndError``, transformed from its midpoints and half-widths by
    ``Transform(Point3fi)`` and rebuilt with ``FromValueAndError``; returns its midpoint and
    half-widths (``p()`` and ``Error()``)."""
    prec = object_to_world.prec
    pi = Interval.from_value_and_error(p, p_err, prec)
    mid, half = pi.midpoint(), pi.width() / prec.type(2)
    exact_rows = (half == 0).all(axis=1)
    pw, ew = object_to_world.apply_point_with_error(mid, half)
    if exact_rows.any():
        # Every row through the transform, then the exact ones kept: a row-wise transform
        # (one matrix per row) takes all of its rows.
        pw0, ew0 = object_to_world.apply_point_with_error(mid)
        pw[exact_rows], ew[exact_rows] = pw0[exact_rows], ew0[exact_rows]
    out = Interval.from_value_and_error(pw, ew, prec)
    return out.midpoint(), out.width() / prec.type(2)


def _world_normal(p_obj, object_to_world: Transform, prec: Precision):
    """Outward normal ``p / |p|`` carried to world space by the inverse transpose
    (pbrt ``Transform::operator()(Normal3)``) and renormalised."""

    def normalize(v):
        length = np.sqrt(v[:, 0] * v[:, 0] + v[:, 1] * v[:, 1] + v[:, 2] * v[:, 2])
        return v * (prec.type(1) / length)[:, None]

    return normalize(object_to_world.apply_normal(normalize(p_obj)))


# --------------------------------------------------------------------------------------------
# The kernel.
# --------------------------------------------------------------------------------------------


def _shape_param(value, name: str, prec: Precision, default):
    if value is None:
        return default
    a = as_float_array(value, name, prec)
    if a.ndim > 1:
        raise InvalidArgument(f"{name}={describe(value)} must be a scalar or have shape (N,)")
    if not np.isfinite(a).all():
        raise InvalidArgument(f"{name}={describe(value)} must be finite")
    return a


def intersect_sphere(
    origins,
    directions,
    tmax,
    radius,
    *,
    z_min=None,
    z_max=None,
    phi_max=360,
    object_from_world: Transform | None = None,
    variant: str = "v4",
    prec: Precision | None = None,
) -> SphereHits:
    """Ray/sphere intersection exactly as pbrt-v3 or pbrt-v4 computes it, vectorised.

    The sphere is centred at the object-space origin, ``|x| = radius``, optionally clipped to
    ``z_min <= z <= z_max`` and ``phi <= phi_max`` (pbrt's partial sphere).

    Parameters
    ----------
    origins, directions : (N, 3) or (3,) array
        World-space rays ``o + t d`` (a (3,) array is shared by every ray).
    tmax : (N,) array or scalar
        pbrt's ``ray.tMax`` (v3) / ``tMax`` argument (v4), compared with the root intervals.
    radius : (N,) array or scalar
        Sphere radius (> 0, finite).
    z_min, z_max : (N,) array or scalar, optional
        Clipping heights in object space (default -radius and radius). As in pbrt's
        constructor they are ordered and clamped to [-radius, radius].
    phi_max : (N,) array or number
        Largest azimuth in degrees, clamped to [0, 360] and converted with pbrt's
        ``Radians`` in the working dtype.
    object_from_world : Transform, optional
        pbrt's ``WorldToObject`` (v4: ``objectFromRender``); its inverse places the hit in
        world space. None means the identity *matrix*, processed like any transform (pbrt
        always transforms; even the identity contributes its gamma(3) error terms and, in v3,
        the origin advance). A row-wise transform (:attr:`Transform.rows` = N) gives each
        ray its own matrix, with the arithmetic of one call per ray.
    variant : {"v4", "v3"}
        pbrt-v4 ``Sphere::BasicIntersect`` + ``InteractionFromIntersection`` (Interval) or
        pbrt-v3 ``Sphere::Intersect`` (EFloat). pbrt-v3's EFloat is always float32; robustray
        also runs it in float64 with the same semantics, where its "double" discriminant step
        is the working precision itself (see :func:`robustray.efloat.quadratic`).
    prec : Precision, optional
        Working precision; inferred from the arrays when omitted.

    Returns
    -------
    SphereHits

    Notes
    -----
    Steps: 1. the ray to object space (v3 advances the origin by dt and keeps tMax: a hit is
    accepted when ``t <= tMax`` although its caller parameter is about ``dt + t``, pbrt's quirk
    11.8); 2. coefficients a, b, c as EFloats (v3) or Intervals (v4); 3. roots (v3:
    ``Quadratic(EFloat)``, discriminant in double from the values; v4: the discriminant
    ``4a(r + |v|)(r - |v|)``); no hit if the discriminant is (possibly) negative;
    4. conservative root choice against 0 and tMax; 5. ``pHit = o + t d`` from the object
    ray (v4: midpoints), reprojected onto the sphere, ``x = 1e-5 r`` when x = y = 0;
    6. phi; 7. partial spheres: if the hit is clipped and it was t0, retry once with t1
    (v3's "already t1" test compares EFloat values, v4's both interval endpoints);
    8. ``pError = gamma(5) |pHit|``, then the point and its error to world space.
    NaN inputs are not rejected by any step (as in pbrt): a NaN ray may be reported as a hit
    with NaN fields.

    Error bound
    -----------
    - t: v4's ``[t_low, t_high]`` is an interval evaluation of the roots of
      ``|o' + t d'|^2 = r^2`` over the boxes that enclose the exact object-space origin and
      direction (``gamma(3)`` transform bounds), so it encloses the exact root
      along the caller's ray. v3's interval is relative to the advanced origin
      (``t_offset``) and ignores the coefficients' error in the discriminant (pbrt-v3#44):
      it is *not* an enclosure near tangency (docs/findings.md, "Ray/sphere").
    - Hit: a hit needs ``t_low > 0`` and ``t_high <= tmax`` (v3: on its own scale).
    - Point: the refined ``pHit`` lies within ``gamma(5) |pHit|`` (componentwise) of the
      sphere: ``x (r / sqrt(x^2 + y^2 + z^2))`` has at most 5 roundings relative to a point
      exactly on it (PBR 3e section 3.9.4, 4e section 6.8.5). pbrt's ``x = 1e-5 r`` at the
      poles moves the point by a relative ``5e-11`` off the sphere, inside the bound in
      float32 but not in float64. World space: ``p_error`` is pbrt-v3's point-with-error bound
      ``(1 + gamma(3)) |M| e + gamma(3) (|m_i0 x| + ... + |m_i3|)`` (v4: the same on the
      Point3fi midpoints and half-widths), valid for affine transforms.
    Assumptions: round to nearest, finite inputs, no overflow or underflow. Source: PBR 3e
    section 3.2.2 and 3.9.4-3.9.5; PBR 4e section 6.2.2 and 6.8.3-6.8.5; pbrt-v3
    ``shapes/sphere.cpp``; pbrt-v4 ``shapes.h`` ``Sphere::BasicIntersect``.

    References
    ----------
    M. Pharr, W. Jakob, G. Humphreys, *Physically Based Rendering*, 3rd ed. (2016) and 4th
    ed. (2023). mmp/pbrt-v3 issues #44 and #265.
    """
    if variant not in _VARIANTS:
        raise InvalidArgument(f"variant={variant!r} must be one of {_VARIANTS}")
    if object_from_world is not None and not isinstance(object_from_world, Transform):
        raise InvalidArgument(
            f"object_from_world={describe(object_from_world)} must be a robustray Transform or None"
        )
    prec = resolve_precision(prec, origins=origins, directions=directions, tmax=tmax, radius=radius)
    o, d, tm = ray_arguments(origins, directions, tmax, prec)
    r = as_float_array(radius, "radius", prec)
    if r.ndim > 1 or not (np.isfinite(r) & (r > 0)).all():
        raise InvalidArgument(
            f"radius={describe(radius)} must be a finite positive scalar or (N,) array"
        )
    zlo = _shape_param(z_min, "z_min", prec, -r)
    zhi = _shape_param(z_max, "z_max", prec, r)
    if isinstance(phi_max, bool) or not isinstance(phi_max, int | float | np.ndarray | np.generic):
        raise InvalidArgument(f"phi_max={describe(phi_max)} must be a number of degrees")
    phi_deg = _shape_param(phi_max, "phi_max", prec, None)
    if object_from_world is None:
        eye = np.eye(4, dtype=prec.dtype)
        object_from_world = Transform(eye, eye, prec=prec)
    elif object_from_world.prec is not prec:
        raise PrecisionMismatch(
            f"object_from_world is a {object_from_world.prec.name} Transform but the rays are "
            f"{prec.name}; build the transform in the rays' precision"
        )
    n, rows = broadcast_rows(
        origins=o,
        directions=d,
        **{"tmax!1d": tm, "radius!1d": r, "zlo!1d": zlo, "zhi!1d": zhi, "phi!1d": phi_deg},
    )
    if object_from_world.rows not in (None, n):
        raise InvalidArgument(
            f"object_from_world has {object_from_world.rows} matrices for {n} rays; a "
            "row-wise transform needs one matrix per ray"
        )
    with np.errstate(all="ignore"):
        # pbrt's Sphere constructor: order and clamp zMin/zMax, clamp and convert phiMax.
        rr = rows["radius"]
        a_lo, a_hi = rows["zlo"], rows["zhi"]
        z_lo = np.clip(np.minimum(a_lo, a_hi), -rr, rr)
        z_hi = np.clip(np.maximum(a_lo, a_hi), -rr, rr)
        deg = np.clip(rows["phi"], prec.type(0), prec.type(360))
        phi_rad = (prec.type(np.pi) / prec.type(180)) * deg
        return _intersect(
            np.ascontiguousarray(rows["origins"]),
            np.ascontiguousarray(rows["directions"]),
            np.ascontiguousarray(rows["tmax"]),
            np.ascontiguousarray(rr),
            z_lo,
            z_hi,
            phi_rad,
            object_from_world,
            variant,
            prec,
        )


def _intersect(o, d, tmax, radius, z_lo, z_hi, phi_max, world_to_object, variant, prec):
    n = o.shape[0]
    dt = prec.dtype
    object_to_world = world_to_object.inverse()
    # Steps 1-3: object-space ray, coefficients, roots (value, low, high) of t0 and t1.
    if variant == "v3":
        o2, d2, o_err, d_err, t_offset = _object_ray_v3(o, d, world_to_object)
        a, b, c = _coefficients_v3(o2, d2, o_err, d_err, radius, prec)
        ok, t0, t1 = _roots_v3(a, b, c)
        o_mid, d_mid = o2, d2
    else:
        oi, di = _object_ray_v4(o, d, world_to_object)
        a, b, c = _coefficients_v4(oi, di, radius, prec)
        discrim = _discriminant_v4(oi, di, a, b, radius, prec)
        ok, t0, t1 = _roots_v4(a, b, c, discrim, prec)
        t_offset = np.zeros(n, dtype=dt)
        o_mid = np.stack([iv.midpoint() for iv in oi], axis=1)
        d_mid = np.stack([iv.midpoint() for iv in di], axis=1)
    t0 = tuple(np.broadcast_to(x, (n,)) for x in t0)
    t1 = tuple(np.broadcast_to(x, (n,)) for x in t1)
    ok = np.broadcast_to(ok, (n,))
    # Step 4: the conservative choice of root.
    alive, use1 = _select_root(t0, t1, tmax)
    alive &= ok
    t_val = np.where(use1, t1[0], t0[0])
    t_lo = np.where(use1, t1[1], t0[1])
    t_hi = np.where(use1, t1[2], t0[2])
    root = np.where(use1, 1, 0).astype(np.int8)
    # Steps 5-7: hit point, phi, clipping.
    p, _ = _hit_point(o_mid, d_mid, t_val, radius, prec)
    phi = _phi(p, prec)
    clip = alive & _clipped(p, phi, radius, z_lo, z_hi, phi_max)
    if clip.any():
        # pbrt's retry on the far root: no hit if the clipped root already is t1 (v3: EFloat
        # == compares values; v4: Interval == compares both endpoints) or t1.high > tMax.
        if variant == "v3":
            already_t1 = t_val == t1[0]
        else:
            already_t1 = (t_lo == t1[1]) & (t_hi == t1[2])
        retry = clip & ~already_t1 & ~(t1[2] > tmax)
        alive &= ~clip | retry
        idx = np.flatnonzero(retry)
        if idx.size:
            p_r, _ = _hit_point(o_mid[idx], d_mid[idx], t1[0][idx], radius[idx], prec)
            phi_r = _phi(p_r, prec)
            clip_r = _clipped(p_r, phi_r, radius[idx], z_lo[idx], z_hi[idx], phi_max[idx])
            p[idx], phi[idx] = p_r, phi_r
            t_val[idx], t_lo[idx], t_hi[idx] = t1[0][idx], t1[1][idx], t1[2][idx]
            root[idx] = 1
            alive[idx] &= ~clip_r
    # Step 8: the error bound and world space.
    p_err = _p_error(p, prec)
    to_world = _to_world_v3 if variant == "v3" else _to_world_v4
    p_w, e_w = to_world(p, p_err, object_to_world)
    normal = _world_normal(p, object_to_world, prec)
    miss = ~alive
    nan = dt.type(np.nan)
    m3 = miss[:, None]
    return SphereHits(
        hit=alive,
        t=np.where(miss, dt.type(np.inf), t_val),
        t_low=np.where(miss, nan, t_lo),
        t_high=np.where(miss, nan, t_hi),
        t_offset=np.where(miss, nan, t_offset),
        root=np.where(miss, -1, root).astype(np.int8),
        p=np.where(m3, nan, p_w),
        p_error=np.where(m3, nan, e_w),
        p_object=np.where(m3, nan, p),
        p_error_object=np.where(m3, nan, p_err),
        normal=np.where(m3, nan, normal),
        phi=np.where(miss, nan, phi),
    )
