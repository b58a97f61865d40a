"""Exact predicates: plane and sphere side, interval containment, error-box membership."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from gmpy2 import mpq

from robustray import InvalidArgument, Precision
from robustray.errors import describe

from . import expansions as xp
from . import filters as fl
from ._inputs import prepare
from ._result import FilterStatsMixin
from ._rows import row_all
from .exact import exact, scaled_ints, sign_of

__all__ = [
    "EdgeSigns",
    "OffsetSide",
    "contains",
    "edge_signs",
    "in_error_box",
    "offset_side",
    "side_of_plane",
    "side_of_sphere",
]

# The edge function e_k of pbrt's watertight test uses the vertices (a, b):
# e0 = x1 y2 - y1 x2, e1 = x2 y0 - y2 x0, e2 = x0 y1 - y0 x1.
_EDGE_PAIRS = ((1, 2), (2, 0), (0, 1))


@dataclass(eq=False)
class EdgeSigns(FilterStatsMixin):
    """Per-row exact answers of :func:`edge_signs`.

    Attributes
    ----------
    signs : (N, 3) int8
        The exact signs of ``e_0, e_1, e_2`` (0 on a ``nonfinite`` row).
    small : (N,) bool
        Some exact ``e_k != 0`` has ``|e_k| < tiny`` or, with ``det = e_0 + e_1 + e_2 != 0``,
        ``|e_k / det| < tiny``: a float zero could then be an underflow.
    filter_decided, undecided, nonfinite : (N,) bool
        As for :class:`~harness.oracle.triangle.TriangleResult`; ``undecided`` is all False.
    """

    signs: np.ndarray
    small: np.ndarray


def edge_signs(xs, ys, tiny: float, *, force_exact: bool | None = None) -> EdgeSigns:
    """Exact signs of the 2-D edge functions ``e_k = x_a y_b - y_a x_b`` of pbrt's watertight
    ray/triangle test (pairs (1, 2), (2, 0), (0, 1)) for float coordinates, and whether one
    is below ``tiny`` in magnitude or relative to their sum.

    ``xs``, ``ys``: three (N,) float32 or float64 arrays each (the sheared vertex
    coordinates); ``tiny``: a positive power of two (the working precision's smallest
    normal); ``force_exact``: as for :func:`~harness.oracle.triangle.ray_triangle`. A row
    with a NaN or infinite coordinate is ``nonfinite``.

    Error bound
    -----------
    The products ``x_a y_b`` are exact pairs (:func:`~harness.oracle.filters.two_prod`),
    each ``e_k`` (four terms) and ``det`` (twelve) their
    :func:`~harness.oracle.expansions.exact_sum` with its bound; signs by
    :meth:`~harness.oracle.filters.DD.sign`, a zero certified by the coordinates' grid
    (:func:`~harness.oracle.filters.zero_threshold`, degree 2). A decided sign means
    ``|e| > |hi| / 2``, and ``|det| < 2 |det.hi|``, so ``|e_k.hi| >= 4 tiny`` and
    ``exponent(e_k.hi) - exponent(det.hi) - 3 >= log2(tiny)`` certify that ``e_k`` is not
    small (exponents of ``frexp``: no rounding). Rows the filter cannot settle (and rows
    outside :func:`~harness.oracle.filters.safe_degree` for degree 2) are computed in
    ``mpq``. Source: pbrt 4e section 6.5.3 (the edge functions and their double-precision
    fallback); filter after Shewchuk (1997) and CGAL's ``Filtered_predicate``.
    """
    force_exact = fl.resolve_force(force_exact)
    if len(xs) != 3 or len(ys) != 3:
        raise InvalidArgument(
            f"xs and ys must hold 3 coordinate arrays each; got {len(xs)} and {len(ys)}"
        )
    is32 = all(np.asarray(a).dtype == np.float32 for a in (*xs, *ys))
    X = np.stack([np.asarray(a, dtype=np.float64) for a in xs], axis=1)
    Y = np.stack([np.asarray(a, dtype=np.float64) for a in ys], axis=1)
    if not (tiny > 0 and np.frexp(tiny)[0] == 0.5):
        raise InvalidArgument(f"tiny={tiny!r} must be a positive power of two")
    n = X.shape[0]
    nonfinite = np.asarray(~(row_all(np.isfinite(X)) & row_all(np.isfinite(Y))), dtype=bool)
    signs = np.zeros((n, 3), dtype=np.int8)
    small = np.zeros(n, dtype=bool)
    by_filter = fl.two_tiers(
        nonfinite,
        lambda: fl.safe_degree(X, Y, degree=2, float32=is32),
        lambda rows: _edge_filter(X[rows], Y[rows], tiny, float32=is32),
        lambda rows: _edge_exact(X[rows], Y[rows], tiny),
        (signs, small),
        force_exact=force_exact,
    )
    return EdgeSigns(
        signs=signs,
        small=small,
        filter_decided=by_filter,
        nonfinite=nonfinite,
        forced_exact=force_exact,
    )


def _edge_filter(X, Y, tiny, *, float32):
    """The filtered tier of :func:`edge_signs`: (decided, signs, small) on finite rows in
    the range of safe_degree(2); small is False on the decided rows. A product of two
    float32 values is exact in float64 (48 significant bits), so for float32 inputs each
    product is one term (its :func:`~harness.oracle.filters.two_prod` low part is 0)."""
    m = X.shape[0]
    zero = fl.zero_threshold(fl.grid_exponent(X, Y), 2, 2)
    _, tiny_exp = np.frexp(tiny)  # tiny = 2^(tiny_exp - 1)
    tiny_exp -= 1
    parts = []
    edges = []
    for a, b in _EDGE_PAIRS:
        if float32:
            terms = [X[:, a] * Y[:, b], -Y[:, a] * X[:, b]]
        else:
            terms = [*fl.two_prod(X[:, a], Y[:, b]), *fl.two_prod(-Y[:, a], X[:, b])]
        parts += terms
        edges.append(xp.exact_sum(*terms))
    det = xp.exact_sum(*parts)
    s_det, d_det = det.sign(zero)
    ok = d_det.copy()
    signs = np.zeros((m, 3), dtype=np.int8)
    with np.errstate(all="ignore"):
        _, x_det = np.frexp(det.hi)
        for k, e in enumerate(edges):
            s, dec = e.sign(zero)
            signs[:, k] = s
            _, x_e = np.frexp(e.hi)
            big = np.abs(e.hi) >= 4.0 * tiny
            relative = (s_det == 0) | (x_e.astype(np.int64) - x_det - 3 >= tiny_exp)
            ok &= dec & ((s == 0) | (big & relative))
    return ok, signs, np.zeros(m, dtype=bool)


def _edge_exact(X, Y, tiny):
    """The exact tier of :func:`edge_signs` (``mpq``): (signs, small) on finite rows."""
    m = X.shape[0]
    signs = np.zeros((m, 3), dtype=np.int8)
    small = np.zeros(m, dtype=bool)
    q_tiny = mpq(tiny)
    for i, (xr, yr) in enumerate(zip(X.tolist(), Y.tolist(), strict=True)):
        qx, qy = [mpq(v) for v in xr], [mpq(v) for v in yr]
        ex = [qx[a] * qy[b] - qy[a] * qx[b] for a, b in _EDGE_PAIRS]
        det = ex[0] + ex[1] + ex[2]
        signs[i] = [(e > 0) - (e < 0) for e in ex]
        small[i] = any(
            e != 0 and (abs(e) < q_tiny or (det != 0 and abs(e / det) < q_tiny)) for e in ex
        )
    return signs, small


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


@dataclass(eq=False)
class OffsetSide(FilterStatsMixin):
    """Per-row exact answers of :func:`offset_side`.

    Attributes
    ----------
    margin_sign : (N,) int8
        Sign of the exact margin ``s (po - p) . n - sum_k |n_k| e_k`` (0 on a ``nonfinite``
        row), ``s = +1`` where ``w . n >= 0`` and -1 otherwise: +1 iff ``po`` lies strictly
        on w's side of the plane with normal n through every point of the box p +- e.
    offset_over_reach : (N,) float64
        ``s (po - p) . n / sum_k |n_k| e_k`` rounded once (a zero reach gives inf for a
        positive offset and 0 otherwise); NaN on a ``nonfinite`` row.
    filter_decided, undecided, nonfinite : (N,) bool
        As for :class:`~harness.oracle.triangle.TriangleResult`; ``undecided`` is all False.
    """

    margin_sign: np.ndarray
    offset_over_reach: np.ndarray
    _inputs: tuple[np.ndarray, ...]

    def exact_at(self, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The exact margins (``mpq``, None on a nonfinite row) of the given rows, and their
        shortfall ``-margin / reach`` rounded once (a zero reach gives -inf for a positive
        offset, inf for a negative one, 0 for none; NaN on a nonfinite row)."""
        margin, _, shortfall = _offset_exact(*(x[rows] for x in self._inputs))
        return margin, shortfall


def offset_side(po, p, p_error, n, w, *, force_exact: bool | None = None) -> OffsetSide:
    """Exact side of an offset ray origin ``po`` against the error box of ``p``.

    ``po``, ``p``, ``p_error``, ``n``, ``w``: (N, 3) float32 or float64 arrays (pbrt's
    OffsetRayOrigin inputs and output); ``force_exact``: as for
    :func:`~harness.oracle.triangle.ray_triangle`. A row with a NaN or infinite value is
    ``nonfinite``.

    Error bound
    -----------
    ``po_k - p_k`` is an exact pair (:func:`~harness.oracle.filters.two_sum`), every product
    with ``n_k`` (and ``|n_k| e_k``, ``w_k n_k``) exact pairs
    (:func:`~harness.oracle.filters.two_prod`); the sign of ``w . n``, the margin and the
    offset and reach are :func:`~harness.oracle.expansions.exact_sum` of those terms with their
    bounds, signs by :meth:`~harness.oracle.filters.DD.sign` (exact zeros by the inputs'
    grid, degree 2), the ratio by :func:`~harness.oracle.filters.round_quotient`. Inputs
    outside :func:`~harness.oracle.filters.safe_degree` (degree 2), and what the filter
    cannot certify, are computed in ``mpq``. Source: pbrt 4e section 6.8.6 (OffsetRayOrigin:
    the offset d = sum |n_k| e_k along n, flipped to w's side).
    """
    force_exact = fl.resolve_force(force_exact)
    arrays = {"po": po, "p": p, "p_error": p_error, "n": n, "w": w}
    dtypes = {np.asarray(a).dtype for a in arrays.values()}
    if len(dtypes) != 1 or dtypes.pop() not in (np.float32, np.float64):
        raise InvalidArgument(
            "po, p, p_error, n and w must be float32 or float64 arrays of one precision; got "
            + ", ".join(f"{k}: {np.asarray(a).dtype}" for k, a in arrays.items())
        )
    is32 = np.asarray(po).dtype == np.float32
    wide = [np.asarray(a, dtype=np.float64) for a in arrays.values()]
    for name, a in zip(arrays, wide, strict=True):
        if a.ndim != 2 or a.shape[1] != 3 or a.shape[0] != wide[0].shape[0]:
            raise InvalidArgument(
                f"{name} has shape {a.shape}; expected (N, 3) with N = {wide[0].shape[0]}"
            )
    m = wide[0].shape[0]
    nonfinite = ~np.all([row_all(np.isfinite(a)) for a in wide], axis=0)
    sign = np.zeros(m, dtype=np.int8)
    ratio = np.full(m, np.nan)

    def safe():
        return fl.safe_degree(*wide, degree=2, float32=is32)

    def filtered(rows):
        return _offset_filter(*(a[rows] for a in wide))

    def exact_tier(rows):
        margin, reach_ratio, _ = _offset_exact(*(a[rows] for a in wide))
        return sign_of(margin), reach_ratio

    tiers = (safe, filtered, exact_tier)
    by_filter = fl.two_tiers(nonfinite, *tiers, (sign, ratio), force_exact=force_exact)
    return OffsetSide(
        margin_sign=sign,
        offset_over_reach=ratio,
        filter_decided=by_filter,
        nonfinite=nonfinite,
        forced_exact=force_exact,
        _inputs=tuple(wide),
    )


def _offset_filter(po, p, pe, nrm, w):
    """The filtered tier of :func:`offset_side`: (decided, margin sign, offset_over_reach)
    on finite rows in the range of safe_degree(2)."""
    zero = fl.zero_threshold(fl.grid_exponent(po, p, pe, nrm, w), 2, 2)
    wn: list[np.ndarray] = []
    moved: list[np.ndarray] = []
    reach: list[np.ndarray] = []
    for k in range(3):
        wn += fl.two_prod(w[:, k], nrm[:, k])
        dh, dl = fl.two_sum(po[:, k], -p[:, k])
        moved += [*fl.two_prod(dh, nrm[:, k]), *fl.two_prod(dl, nrm[:, k])]
        reach += fl.two_prod(np.abs(nrm[:, k]), pe[:, k])
    s_wn, ok = xp.exact_sum(*wn).sign(zero)
    s = np.where(s_wn >= 0, 1.0, -1.0)
    moved = [s * t for t in moved]  # exact: a sign
    s_margin, d_margin = xp.exact_sum(*moved, *(-t for t in reach)).sign(zero)
    ok &= d_margin
    off, rch = xp.exact_sum(*moved), xp.exact_sum(*reach)
    s_off, d_off = off.sign(zero)
    s_rch, d_rch = rch.sign(zero)
    with np.errstate(all="ignore"):
        q, d_q = fl.round_quotient(off, rch, zero)
    no_reach = d_rch & (s_rch == 0)
    ratio = np.where(no_reach, np.where(s_off > 0, np.inf, 0.0), q)
    ok &= d_rch & np.where(no_reach, d_off, d_q)
    return ok, s_margin, ratio


def _offset_exact(po, p, pe, nrm, w):
    """The exact tier of :func:`offset_side` (``mpq``) on rows: (margin (object; None on a
    nonfinite row), offset_over_reach, shortfall), with the readings of
    :class:`OffsetSide`."""
    m = po.shape[0]
    margin = np.full(m, None, dtype=object)
    ratio = np.full(m, np.nan)
    shortfall = np.full(m, np.nan)
    rows = zip(po.tolist(), p.tolist(), pe.tolist(), nrm.tolist(), w.tolist(), strict=True)
    for i, row in enumerate(rows):
        if not np.isfinite(row).all():
            continue
        PO, P, E, N, W = ([mpq(v) for v in a] for a in row)
        wn = sum(W[k] * N[k] for k in range(3))
        s = 1 if wn >= 0 else -1
        moved = s * sum((PO[k] - P[k]) * N[k] for k in range(3))
        reach = sum(abs(N[k]) * E[k] for k in range(3))
        margin[i] = moved - reach
        ratio[i] = float(moved / reach) if reach else (np.inf if moved > 0 else 0.0)
        if reach:
            shortfall[i] = float(-margin[i] / reach)
        else:
            shortfall[i] = -np.inf if moved > 0 else (np.inf if moved < 0 else 0.0)
    return margin, ratio, shortfall
