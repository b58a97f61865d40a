"""Exact predicates: plane and sphere side, interval containment, error-box membership."""

from __future__ import annotations

import numpy as np
from gmpy2 import mpq

from robustray import InvalidArgument, Precision
from robustray.errors import describe

from . import filters as fl
from ._inputs import prepare
from .exact import exact, scaled_ints, sign_of

__all__ = ["contains", "in_error_box", "side_of_plane", "side_of_sphere"]


def side_of_plane(
    point, p0, p1, p2, *, prec: Precision | None = None, force_exact: bool | None = None
) -> np.ndarray:
    """Exact sign of ``((p1 - p0) x (p2 - p0)) . (point - p0)`` as (N,) int8.

    +1: ``point`` is on the side the normal ``(p1 - p0) x (p2 - p0)`` points to (p0, p1, p2
    counter-clockwise seen from the point), -1 the other side, 0 on the plane (or the three
    points are collinear). NaN/inf inputs raise :class:`~robustray.InvalidArgument`.

    Error bound
    -----------
    Filter: the determinant is evaluated in float64 with the running bound of
    :mod:`harness.oracle.filters` (at most 8 roundings per expanded term, so the error is
    below ``gamma(8) * sum |terms|``); undecided rows (and rows outside the filter's safe
    range [2^-150, 2^200]) are decided with exact integers. Source: Shewchuk's orient3d
    (Shewchuk 1997, ``predicates.c``).
    """
    force_exact = fl.resolve_force(force_exact)
    prep = prepare(prec, {"point": point, "p0": p0, "p1": p1, "p2": p2})
    rows = np.concatenate([prep["point"], prep["p0"], prep["p1"], prep["p2"]], axis=1)
    _require_finite(rows, "point, p0, p1, p2")
    out = np.zeros(prep.n, dtype=np.int8)
    todo = np.ones(prep.n, dtype=bool)
    if not force_exact:
        cand = np.flatnonzero(fl.safe_rows(rows, float32=prep.prec.name == "float32"))
        if cand.size:
            r = rows[cand]
            a = [
                [fl.sub(fl.exact(r[:, 3 * i + k]), fl.exact(r[:, k])) for k in range(3)]
                for i in range(1, 4)
            ]
            # With A_i = p_i - point, (p1-p0) x (p2-p0) . (point-p0) = -A0 . (A1 x A2).
            v = fl.dot3(a[0], fl.cross3(a[1], a[2]))
            dec = fl.decided(v)
            out[cand[dec]] = -fl.sign(v)[dec]
            todo[cand[dec]] = False
    rest = np.flatnonzero(todo)
    if rest.size:
        I = scaled_ints(rows[rest])
        A = [I[:, 3 * i : 3 * i + 3] - I[:, 0:3] for i in range(1, 4)]
        c = [
            A[1][:, 1] * A[2][:, 2] - A[1][:, 2] * A[2][:, 1],
            A[1][:, 2] * A[2][:, 0] - A[1][:, 0] * A[2][:, 2],
            A[1][:, 0] * A[2][:, 1] - A[1][:, 1] * A[2][:, 0],
        ]
        det = A[0][:, 0] * c[0] + A[0][:, 1] * c[1] + A[0][:, 2] * c[2]
        out[rest] = -sign_of(det)
    return out


def side_of_sphere(point, center, radius, *, prec: Precision | None = None) -> np.ndarray:
    """Exact side of a sphere, (N,) int8: -1 inside, 0 on, +1 outside ``|p - c| = |radius|``.

    Error bound
    -----------
    None: ``|p - c|^2 - r^2`` is evaluated exactly in ``mpq``.
    """
    prep = prepare(prec, {"point": point, "center": center}, {"radius": radius})
    rows = np.concatenate([prep["point"], prep["center"], prep["radius"][:, None]], axis=1)
    _require_finite(rows, "point, center, radius")
    out = np.zeros(prep.n, dtype=np.int8)
    for i, row in enumerate(rows.tolist()):
        q = [mpq(x) for x in row]
        s = sum((q[k] - q[3 + k]) ** 2 for k in range(3)) - q[6] * q[6]
        out[i] = (s > 0) - (s < 0)
    return out


def _exact_array(x, name):
    a = np.asarray(x, dtype=object)
    out = np.empty(a.shape, dtype=object)
    flat = a.ravel()
    res = out.ravel()
    for i, v in enumerate(flat):
        if v is None:
            raise InvalidArgument(f"{name} contains None; give an exact value in every element")
        res[i] = exact(v)
    return out


def _float_bounds(x, name):
    a = np.asarray(x)
    if a.dtype.kind != "f":
        raise InvalidArgument(f"{name}={describe(x)} must be a float array (float32/float64)")
    return a


def contains(interval_low, interval_high, exact_value) -> np.ndarray:
    """Exact ``low <= exact_value <= high`` elementwise, as a bool array.

    ``interval_low``, ``interval_high``: float arrays (broadcast together with the values;
    -inf/+inf are unbounded ends, NaN never contains). ``exact_value``: array of exact
    numbers (``mpq``, ``Fraction``, ints or floats; None is an error).
    """
    lo = _float_bounds(interval_low, "interval_low")
    hi = _float_bounds(interval_high, "interval_high")
    ex = _exact_array(exact_value, "exact_value")
    try:
        lo, hi, ex = np.broadcast_arrays(lo, hi, ex)
    except ValueError:
        raise InvalidArgument(
            f"interval_low {lo.shape}, interval_high {hi.shape} and exact_value {ex.shape} "
            "do not broadcast together"
        ) from None
    shape = ex.shape
    values = ex.ravel()
    ok = _bound_holds(lo.ravel(), values, lower=True)
    ok &= _bound_holds(hi.ravel(), values, lower=False)
    return ok.reshape(shape)


def _bound_holds(bound: np.ndarray, values: np.ndarray, *, lower: bool) -> np.ndarray:
    """Exact ``bound <= value`` (lower) or ``value <= bound`` elementwise: NaN bounds fail,
    infinite ones hold on their own side; finite ones compare as exact rationals."""
    b = bound.astype(np.float64)
    out = np.isneginf(b) if lower else np.isposinf(b)
    fin = np.flatnonzero(np.isfinite(b))
    if fin.size:
        q = np.empty(fin.size, dtype=object)
        q[:] = [mpq(x) for x in b[fin].tolist()]
        out[fin] = (q <= values[fin]) if lower else (values[fin] <= q)
    return out


def in_error_box(point, p_error, exact_point) -> np.ndarray:
    """Exact ``|exact_point - point| <= p_error`` in every component, as (N,) bool.

    ``point``, ``p_error``: (N, 3) or (3,) float arrays (the computed point and its
    componentwise error bound, as pbrt returns them); ``exact_point``: (N, 3) or (3,) array
    of exact values. NaN in ``point`` or ``p_error`` gives False; an infinite ``p_error``
    component holds for any value.
    """
    p = _float_bounds(point, "point")
    e = _float_bounds(p_error, "p_error")
    ex = _exact_array(exact_point, "exact_point")
    for name, arr in (("point", p), ("p_error", e), ("exact_point", ex)):
        if arr.shape[-1:] != (3,) or arr.ndim not in (1, 2):
            raise InvalidArgument(f"{name} has shape {arr.shape}; expected (N, 3) or (3,)")
    p2, e2, x2 = (np.atleast_2d(a) for a in (p, e, ex))
    try:
        p2, e2, x2 = np.broadcast_arrays(p2, e2, x2)
    except ValueError:
        raise InvalidArgument(
            f"point {p.shape}, p_error {e.shape} and exact_point {ex.shape} differ in rows"
        ) from None
    out = np.ones(p2.shape[0], dtype=bool)
    for i in range(p2.shape[0]):
        for k in range(3):
            pv, ev = float(p2[i, k]), float(e2[i, k])
            if np.isnan(pv) or np.isnan(ev) or ev < 0:
                out[i] = False
            elif np.isinf(ev):
                continue
            elif np.isinf(pv):
                out[i] = False
            elif abs(x2[i, k] - mpq(pv)) > mpq(ev):
                out[i] = False
    return out


def _require_finite(rows, names):
    if not np.isfinite(rows).all():
        raise InvalidArgument(
            f"{names} contain a NaN or infinite value; the predicate is defined for finite "
            "points only"
        )
