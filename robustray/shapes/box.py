"""Conservative ray/box slab tests: pbrt's two ``Bounds3::IntersectP`` variants and a corrected one.

pbrt-v3 ``src/core/geometry.h``, pbrt-v4 ``src/pbrt/util/vecmath.h``; PBR 3e section 3.9.2
(conservative ray-bounds intersection), 4e section 6.8.2. :func:`intersect_box` validates and
broadcasts its arguments and runs the slab tests of :mod:`robustray.shapes._slab`, which BVH
traversal runs too. The enlargement factor comes from :func:`_enlargement`, resolved at call
time, so ``tests/quality`` can monkeypatch it to plant a bug.
"""

from __future__ import annotations

import numpy as np

from ..errors import InvalidArgument
from ..precision import Precision, resolve_precision
from ..validate import as_vectors, broadcast_rows, ray_arguments
from . import _slab

__all__ = ["intersect_box"]

_VARIANTS = ("generic", "precomputed", "corrected")


def _enlargement(prec: Precision) -> np.floating:
    """pbrt's far-distance factor 1 + 2 gamma(3) (= 1 + 3 ulp(1) in either precision)."""
    return prec.box_enlargement


def intersect_box(origins, directions, tmax, pmin, pmax, variant: str = "generic", prec=None):
    """Ray/axis-aligned-box slab test as pbrt's ``Bounds3::IntersectP`` computes it.

    Parameters
    ----------
    origins, directions : (N, 3) or (3,) array
        Rays ``o + t d``, t in [0, tmax].
    tmax : (N,) array or scalar
        Upper end of each ray's range.
    pmin, pmax : (N, 3) or (3,) array
        Box corners, one box per ray or one for all.
    variant : {"generic", "precomputed", "corrected"}
        ``"generic"``: ``IntersectP(ray, &t0, &t1)``, a loop over the three
        slabs that ignores a NaN slab distance. ``"precomputed"``: ``IntersectP(ray, invDir,
        dirIsNeg)`` (used by BVH traversal) with ``invDir = 1/d`` and
        ``dirIsNeg = invDir < 0`` computed here as pbrt's callers do. ``"corrected"``: the
        generic test made consistent for rays parallel to a slab (see Notes).
    prec : Precision, optional
        Working precision; inferred from the arrays when omitted.

    Returns
    -------
    hit : (N,) bool
    t0, t1 : (N,) arrays in the working dtype
        ``"generic"`` and ``"corrected"``: pbrt's ``hitt0``/``hitt1``, the (conservatively
        widened) parametric overlap of the ray range with the box. ``"precomputed"`` returns
        no interval in pbrt; here t0, t1 are its final ``tMin``/``tMax`` (the box's entry and
        widened exit, *not* clipped to [0, tmax]: the hit test is ``tMin < tmax and
        tMax > 0``). For ``"corrected"``, t1 may exceed tmax by the widening factor.
        NaN where ``hit`` is False.

    Notes
    -----
    A zero direction component gives ``1/d = +-inf``; if the origin lies exactly on that
    slab's plane, ``(b - o) * inf`` is ``0 * inf = NaN``. pbrt's answers then depend on the
    variant, the axis and the sign of the zero (upstream question mmp/pbrt-v3#322; reproduced
    case by case by ``tests/unit/test_box.py``):

    ============================  =====  =========  ===========
    ray lies on the plane of      d_i    generic    precomputed
    ============================  =====  =========  ===========
    x = pmin.x or x = pmax.x      +0     hit        miss
    x = pmin.x or x = pmax.x      -0     miss       miss
    y (or z) = pmin or pmax       +0     hit        hit
    y (or z) = pmin or pmax       -0     miss       hit
    ============================  =====  =========  ===========

    The ``"corrected"`` variant treats the box as closed: a ray with ``d_i == 0`` (either
    sign) lies inside slab i for all t when ``pmin_i <= o_i <= pmax_i`` and misses
    otherwise, and for ``d_i != 0`` the slab distances are ``(b - o) / d`` (one division,
    so a subnormal ``d_i`` whose reciprocal overflows cannot make ``0 * inf`` either).
    It also compares the entry against ``tmax * (1 + 2 gamma(3))``: pbrt compares the
    rounded entry distance against the unwidened tmax, so a box entered exactly at
    ``t = tmax`` can be missed when the entry distance rounds up.

    Error bound
    -----------
    Each slab distance ``(b - o) * (1/d)`` carries three roundings, so it is within a factor
    ``1 +- gamma(3)`` of the exact ``(b - o)/d``; scaling the far distance by
    ``1 + 2 gamma(3)`` keeps ``tFar' >= tNear'`` whenever the exact tFar >= tNear, so an
    exact hit is not lost between slabs. Assumptions: round to nearest, finite inputs, no
    overflow or underflow, and (for the pbrt variants) no 0 * inf. The corrected variant's
    distances carry two roundings (gamma(2) <= gamma(3)), and its tmax comparison is widened by
    the same factor. Source: PBR 3e section 3.9.2, pbrt-v3/v4 ``Bounds3::IntersectP``.
    """
    if variant not in _VARIANTS:
        raise InvalidArgument(f"variant={variant!r} must be one of {_VARIANTS}")
    prec = resolve_precision(
        prec, origins=origins, directions=directions, tmax=tmax, pmin=pmin, pmax=pmax
    )
    o, d, tm = ray_arguments(origins, directions, tmax, prec)
    lo = as_vectors(pmin, "pmin", prec)
    hi = as_vectors(pmax, "pmax", prec)
    _, rows = broadcast_rows(origins=o, directions=d, **{"tmax!1d": tm}, pmin=lo, pmax=hi)
    o, d, lo, hi = (rows[k].T for k in ("origins", "directions", "pmin", "pmax"))
    tm = rows["tmax"]
    factor = _enlargement(prec)
    with np.errstate(all="ignore"):
        if variant == "precomputed":
            # pbrt's callers: invDir = 1 / d, dirIsNeg = invDir < 0 (d = -0 is negative).
            inv = prec.type(1) / d
            neg = inv < 0
            slabs, t0, t1 = _slab.precomputed(
                o, inv, np.where(neg, hi, lo), np.where(neg, lo, hi), factor
            )
            hit = slabs & (t0 < tm)
        else:
            # pbrt's generic test starts from [0, tMax]; the corrected one widens tMax too.
            form = _slab.generic if variant == "generic" else _slab.corrected
            t_end = tm if variant == "generic" else tm * factor
            hit, t0, t1 = form(o, d, lo, hi, factor, np.zeros(tm.shape, prec.dtype), t_end)
        nan = prec.type(np.nan)
        return hit, np.where(hit, t0, nan), np.where(hit, t1, nan)
