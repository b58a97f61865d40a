"""Ray-origin offsetting and spawned rays, as pbrt computes them.

pbrt-v3 ``src/core/geometry.h`` and ``interaction.h``, pbrt-v4 ``src/pbrt/ray.h`` and
``interaction.h``; PBR 3e section 3.9.5, 4e section 6.8.6. All functions are
vectorised over N points ((N, 3) arrays; a (3,) array is shared by every row) and return
``(origins, directions, tmax)`` arrays in the working dtype.
"""

from __future__ import annotations

import numpy as np

from .floats import next_float_down, next_float_up
from .precision import Precision, resolve_precision
from .validate import as_vectors, broadcast_rows

__all__ = ["offset_ray_origin", "spawn_ray", "spawn_ray_to", "spawn_ray_to_interaction"]


def _dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    # pbrt Dot: x*x' + y*y' + z*z', left to right.
    return a[:, 0] * b[:, 0] + a[:, 1] * b[:, 1] + a[:, 2] * b[:, 2]


def _offset(p, p_error, n, w, prec: Precision) -> np.ndarray:
    """pbrt ``OffsetRayOrigin`` on validated, broadcast (N, 3) arrays."""
    d = _dot(np.abs(n), p_error)
    offset = d[:, None] * n
    offset = np.where((_dot(w, n) < 0)[:, None], -offset, offset)
    po = p + offset
    # Round away from p so that the rounding of p + offset cannot pull po back into the box.
    po = np.where(offset > 0, next_float_up(po), po)
    return np.where(offset < 0, next_float_down(po), po)


def _prepare(prec, **vectors):
    prec = resolve_precision(prec, **vectors)
    arrays = {k: as_vectors(v, k, prec) for k, v in vectors.items()}
    single = all(a.ndim == 1 for a in arrays.values())
    _, rows = broadcast_rows(**arrays)
    return prec, rows, single


def _out(a: np.ndarray, single: bool) -> np.ndarray:
    return a[0] if single else a


def offset_ray_origin(p, p_error, n, w, *, prec: Precision | None = None) -> np.ndarray:
    """pbrt ``OffsetRayOrigin(p, pError, n, w)``: p pushed off the surface toward w.

    ``d = Dot(|n|, pError)``; ``offset = d n``, negated if ``Dot(w, n) < 0``;
    ``po = p + offset``, then each component is stepped one float away from p
    (``NextFloatUp`` where the offset is positive, ``NextFloatDown`` where negative). When
    ``w . n == 0`` the offset keeps the +n side (pbrt's test is strict).

    Parameters
    ----------
    p, p_error : (N, 3) or (3,) array
        The computed point and its componentwise error bound (the exact point lies in
        ``p +- p_error``).
    n : (N, 3) or (3,) array
        Surface normal (any length; pbrt passes the normalised geometric normal).
    w : (N, 3) or (3,) array
        The direction the spawned ray will take.

    Returns
    -------
    (N, 3) or (3,) array: the offset origin.

    Error bound
    -----------
    ``d`` is the distance along n from p to the plane through the farthest corner of the
    error box, so if the exact point lies in ``p +- p_error`` and the surface is locally the
    plane through it with normal n, the returned origin lies strictly on the side of that
    plane that w points to. The rounding of ``d`` and ``d n`` is not accounted for; the final
    one-float step is pbrt's guard for the rounding of the addition. Assumes finite inputs, no
    overflow or underflow. Source: PBR 3e section 3.9.5; pbrt-v3 ``geometry.h``, pbrt-v4
    ``ray.h`` (v4 passes the half-widths of ``Point3fi`` as pError).
    """
    prec, r, single = _prepare(prec, p=p, p_error=p_error, n=n, w=w)
    with np.errstate(all="ignore"):
        return _out(_offset(r["p"], r["p_error"], r["n"], r["w"], prec), single)


def spawn_ray(p, p_error, n, d, *, prec: Precision | None = None):
    """pbrt ``Interaction::SpawnRay(d)``: origin ``OffsetRayOrigin(p, pError, n, d)``,
    direction d, tmax = +inf.

    Returns
    -------
    origins, directions : (N, 3) or (3,); tmax : (N,) or 0-d, all in the working dtype.

    Error bound
    -----------
    As :func:`offset_ray_origin`: the origin is strictly on d's side of the surface's plane,
    so a ray leaving a planar surface cannot re-hit it. Source: PBR 3e section 3.9.5.
    """
    prec, r, single = _prepare(prec, p=p, p_error=p_error, n=n, d=d)
    with np.errstate(all="ignore"):
        o = _offset(r["p"], r["p_error"], r["n"], r["d"], prec)
    tmax = np.full(o.shape[0], prec.infinity, dtype=prec.dtype)
    return _out(o, single), _out(np.array(r["d"]), single), _out(tmax, single)


def spawn_ray_to(p, p_error, n, p_to, *, prec: Precision | None = None):
    """pbrt-v3 ``Interaction::SpawnRayTo(p2)``: a shadow ray toward ``p_to``.

    ``d = p_to - p``, measured from the *un-offset* p (pbrt's choice since commit e5ea0fd;
    the switch to ``p_to - origin`` proposed in mmp/pbrt-v3#137 was reverted), origin
    ``OffsetRayOrigin(p, pError, n, d)``, ``tmax = 1 - ShadowEpsilon`` (1 - 0.0001 in the
    working dtype). At t = 1 the ray reaches ``p_to + (origin - p)``, not p_to.

    Returns
    -------
    origins, directions, tmax

    Error bound
    -----------
    As :func:`offset_ray_origin` for the start. The far end is not offset; ``tmax < 1``
    keeps the ray short of p_to's surface by ShadowEpsilon of its length, which is a heuristic,
    not a bound. Source: PBR 3e section 3.9.5, pbrt-v3 ``interaction.h``.
    """
    prec, r, single = _prepare(prec, p=p, p_error=p_error, n=n, p_to=p_to)
    with np.errstate(all="ignore"):
        d = r["p_to"] - r["p"]
        o = _offset(r["p"], r["p_error"], r["n"], d, prec)
        tmax = np.full(o.shape[0], prec.type(1) - prec.shadow_epsilon, dtype=prec.dtype)
    return _out(o, single), _out(d, single), _out(tmax, single)


def spawn_ray_to_interaction(p, p_error, n, p2, p2_error, n2, *, prec: Precision | None = None):
    """pbrt-v3 ``Interaction::SpawnRayTo(Interaction it)``: both ends offset.

    ``origin = OffsetRayOrigin(p, pError, n, p2 - p)``;
    ``target = OffsetRayOrigin(p2, p2Error, n2, origin - p2)``; ``d = target - origin``;
    ``tmax = 1 - ShadowEpsilon``.

    Returns
    -------
    origins, directions, tmax

    Error bound
    -----------
    Each end is strictly on the other end's side of its own surface's plane (as
    :func:`offset_ray_origin`), so the segment from origin to target cannot touch either
    planar surface. Source: PBR 3e section 3.9.5, pbrt-v3 ``interaction.h``; v4's
    two-interaction ``SpawnRayTo`` is the same with interval midpoints.
    """
    prec, r, single = _prepare(prec, p=p, p_error=p_error, n=n, p2=p2, p2_error=p2_error, n2=n2)
    with np.errstate(all="ignore"):
        o = _offset(r["p"], r["p_error"], r["n"], r["p2"] - r["p"], prec)
        target = _offset(r["p2"], r["p2_error"], r["n2"], o - r["p2"], prec)
        d = target - o
        tmax = np.full(o.shape[0], prec.type(1) - prec.shadow_epsilon, dtype=prec.dtype)
    return _out(o, single), _out(d, single), _out(tmax, single)
