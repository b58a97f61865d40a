"""Exact ray/box slab test: entry, exit, hit and touch for the closed box and segment [0, tmax].

For axis i with ``d_i != 0`` the slab is crossed for ``t`` between ``(pmin_i - o_i) / d_i`` and
``(pmax_i - o_i) / d_i`` (swapped when ``d_i < 0``); with ``d_i = 0`` (either zero) the whole
line is inside the closed slab when ``pmin_i <= o_i <= pmax_i`` and outside it otherwise,
decided by exact float comparisons (no ``0 * inf`` NaN, unlike pbrt's IntersectP for an origin
on a slab plane: mmp/pbrt-v3 issue #322). ``L`` is the largest entry and ``R`` the smallest
exit over the non-parallel axes.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from gmpy2 import mpq

from robustray import Precision

from . import expansions as xp
from . import filters as fl
from ._inputs import prepare
from ._result import FilterStatsMixin
from ._rows import row_all, row_any
from .exact import float_quotient

__all__ = ["BoxResult", "ray_box"]


@dataclass(eq=False)
class BoxResult(FilterStatsMixin):
    """Per-ray exact answers of :func:`ray_box`.

    Attributes
    ----------
    hit : (N,) bool
        The segment ``{o + t d : 0 <= t <= tmax}`` meets the closed box.
    touch : (N,) bool
        A hit that misses the open box (interior): the ray only touches a face, an edge or a
        corner, grazes along a face, or the box is flat, or the segment has zero length and
        starts on the boundary.
    empty_box : (N,) bool
        ``pmin_i > pmax_i`` on some axis: the box is empty and is never hit.
    filter_decided, undecided, nonfinite : (N,) bool
        As for :class:`~harness.oracle.triangle.TriangleResult`; ``undecided`` is all False.
    """

    hit: np.ndarray
    touch: np.ndarray
    empty_box: np.ndarray
    precision: Precision
    _inputs: tuple[Any, ...] = field(repr=False)
    _cache: dict[str, Any] = field(default_factory=dict, repr=False)

    def _exact(self, rows: np.ndarray | None = None) -> dict[str, np.ndarray]:
        """The exact entry and exit values, computed for ``rows`` (every row when None) and
        cached: rows computed once are not computed again."""
        n = self.hit.size
        if "values" not in self._cache:
            self._cache["values"] = {
                k: np.full(n, None, dtype=object)
                for k in ("t_enter", "t_exit", "slab_enter", "slab_exit")
            }
            self._cache["done"] = self.nonfinite | self.empty_box
        vals, done = self._cache["values"], self._cache["done"]
        want = np.zeros(n, dtype=bool)
        if rows is None:
            want[:] = True
        else:
            want[rows] = True
        O, D, T, lo, hi = self._inputs
        for i in np.flatnonzero(want & ~done).tolist():
            L, R, _inside = _slabs_exact(O[i], D[i], lo[i], hi[i])
            vals["slab_enter"][i] = L
            vals["slab_exit"][i] = R
            if self.hit[i]:
                vals["t_enter"][i] = max(mpq(0), L) if L is not None else mpq(0)
                cands = [
                    x for x in (R, None if np.isinf(T[i]) else mpq(float(T[i]))) if x is not None
                ]
                vals["t_exit"][i] = min(cands) if cands else None
            done[i] = True
        return vals

    def inside_share(self, rows: np.ndarray) -> np.ndarray:
        """``(t_exit - t_enter) / t_exit`` of the hit ``rows`` (int indices), (len(rows),)
        float64 rounded once: the share of the segment up to the exit that lies in the closed
        box (1 where the exit is +inf, 0 where it is 0).

        Error bound
        -----------
        The filter (:func:`_share_filter`) writes the share as a quotient of exact sums of
        exact products (degree 2) and rounds it with
        :func:`~harness.oracle.filters.round_quotient`; the rest, and every row when the exact
        tier is forced, is computed in ``mpq``.
        """
        rows = np.asarray(rows, dtype=np.int64)
        share = np.full(rows.size, np.nan)
        rest = np.arange(rows.size)
        if rows.size and not self.forced_exact:
            O, D, T, lo, hi = (x[rows] for x in self._inputs)
            dec, s = _share_filter(O, D, T, lo, hi, float32=self.precision.name == "float32")
            share[dec] = s[dec]
            rest = rest[~dec]
        if rest.size:
            vals = self._exact(rows[rest])
            for k, i in zip(rest.tolist(), rows[rest].tolist(), strict=True):
                enter, leave = vals["t_enter"][i], vals["t_exit"][i]
                share[k] = (
                    1.0 if leave is None else (0.0 if leave == 0 else float(1 - enter / leave))
                )
        return share

    def readings(
        self, t0: np.ndarray, t1: np.ndarray, rows: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """A kernel's entry and exit ``t0``, ``t1`` ((N,) floats) against the exact ones, on
        the hit ``rows`` (an (N,) bool mask): ``(|t0 - t_enter| / t_enter, t1 / t_exit,
        t_exit / t1, exact_tier)``, (N,) each, every quotient of exact values rounded once to
        float64 (0 for a zero numerator, inf for a nonzero one over 0 or past the float64
        range; NaN outside ``rows``, where t0 or t1 is not finite, and where ``t_exit`` is
        None), and where the exact tier computed them.

        Error bound
        -----------
        The filter (:func:`_readings_filter`) picks the axes of ``t_enter`` and ``t_exit``
        (or tmax) by certified comparisons of slab distances and writes each quotient as
        one of polynomials of degree <= 2 in the inputs, rounded by
        :func:`~harness.oracle.filters.round_quotient`; what it cannot certify, and every
        row when the exact tier is forced, is computed in ``mpq``.
        """
        n = self.hit.size
        out = [np.full(n, np.nan) for _ in range(3)]
        exact_tier = np.zeros(n, dtype=bool)
        rest = np.flatnonzero(rows & self.hit)
        t0w, t1w = (np.asarray(x, dtype=np.float64).reshape(n) for x in (t0, t1))
        if rest.size and not self.forced_exact:
            O, D, T, lo, hi = (x[rest] for x in self._inputs)
            dec, r0, r1, r2 = _readings_filter(
                O, D, T, lo, hi, t0w[rest], t1w[rest], float32=self.precision.name == "float32"
            )
            for o_, r in zip(out, (r0, r1, r2), strict=True):
                o_[rest[dec]] = r[dec]
            rest = rest[~dec]
        exact_tier[rest] = True
        if rest.size:
            vals = self._exact(rest)
            for i in rest.tolist():
                enter, leave = vals["t_enter"][i], vals["t_exit"][i]
                a, b = t0w[i], t1w[i]
                if np.isfinite(a):
                    out[0][i] = float_quotient(abs(mpq(a) - enter), enter)
                if np.isfinite(b) and leave is not None:
                    out[1][i] = float_quotient(mpq(b), leave)
                    out[2][i] = float_quotient(leave, mpq(b))
        return out[0], out[1], out[2], exact_tier

    @property
    def t_enter(self) -> np.ndarray:
        """(N,) object: exact first t of the segment inside the closed box; None on a miss."""
        return self._exact()["t_enter"]

    @property
    def t_exit(self) -> np.ndarray:
        """(N,) object: exact last t inside the box; None on a miss, and None on a hit whose
        exit is +inf (tmax = +inf and d = 0, so the ray never leaves)."""
        return self._exact()["t_exit"]

    @property
    def slab_enter(self) -> np.ndarray:
        """(N,) object: exact ``L`` (largest slab entry over axes with d_i != 0), before
        clipping to [0, tmax]; None when every d_i is 0 (-inf) or the box is empty."""
        return self._exact()["slab_enter"]

    @property
    def slab_exit(self) -> np.ndarray:
        """(N,) object: exact ``R`` (smallest slab exit); None when every d_i is 0 (+inf)."""
        return self._exact()["slab_exit"]


def _slabs_exact(o, d, lo, hi):
    """Exact L, R (None for -inf/+inf) and (closed, open) insideness of the parallel slabs."""
    L = R = None
    closed = opened = True
    for k in range(3):
        if d[k] == 0:
            closed &= bool(lo[k] <= o[k] <= hi[k])
            opened &= bool(lo[k] < o[k] < hi[k])
            continue
        dk = mpq(float(d[k]))
        a = (mpq(float(lo[k])) - mpq(float(o[k]))) / dk
        b = (mpq(float(hi[k])) - mpq(float(o[k]))) / dk
        if a > b:
            a, b = b, a
        L = a if L is None else max(L, a)
        R = b if R is None else min(R, b)
    return L, R, (closed, opened)


def _decide_exact(o, d, T, lo, hi):
    L, R, (closed, opened) = _slabs_exact(o, d, lo, hi)
    if T < 0:
        return False, False
    Te = None if np.isinf(T) else mpq(float(T))

    def le(x, y, strict):  # x, y may be None meaning -inf (for x) / +inf (for y)
        if x is None or y is None:
            return True
        return x < y if strict else x <= y

    hit = closed and le(L, R, False) and le(L, Te, False) and le(mpq(0), R, False)
    inner = opened and le(L, R, True) and le(L, Te, True) and le(mpq(0), R, True)
    return hit, hit and not inner


def ray_box(
    origins,
    directions,
    tmax,
    pmin,
    pmax,
    *,
    prec: Precision | None = None,
    force_exact: bool | None = None,
) -> BoxResult:
    """Exact ray/box test for the segment ``0 <= t <= tmax`` and the closed box [pmin, pmax].

    Parameters
    ----------
    origins, directions : (N, 3) or (3,) float32 or float64
    tmax : (N,) or scalar; +inf allowed. ``tmax < 0`` gives an empty segment (a miss).
    pmin, pmax : (N, 3) or (3,): one box per ray or one for all.
    prec, force_exact : as for :func:`~harness.oracle.triangle.ray_triangle`.

    Returns
    -------
    BoxResult
        ``hit``, ``touch`` decided per ray; the exact ``t_enter``, ``t_exit``, ``slab_enter``,
        ``slab_exit`` (``mpq`` object arrays) are computed on first access. A NaN or infinite
        component of origins, directions, pmin or pmax, or a NaN or -inf tmax, makes the row
        ``nonfinite`` (never a hit).

    Error bound
    -----------
    The filter compares slab distances without dividing: ``a_i / d_i <= b_j / d_j`` is the
    sign of ``b_j d_i - a_i d_j`` times that of ``d_i d_j``, and ``a_i / d_i <= tmax`` that
    of ``tmax d_i - a_i`` times that of ``d_i``, where the numerators ``a_i = p_i - o_i`` are
    exact double-doubles (:func:`~harness.oracle.filters.two_sum`); each sign is decided by
    :meth:`~harness.oracle.filters.DD.sign` (error of order ``u^2`` relative, u = 2^-53),
    and an exact touch, where the difference is exactly 0, by the inputs' grid
    (:func:`~harness.oracle.filters.zero_threshold`: a nonzero value of these degree-2
    polynomials is at least a power of two set by the inputs' lowest bits). ``0 <= b_j /
    d_j`` is the exact sign of the float ``b_j`` times that of ``d_j``. An undecided
    comparison sends the case to exact ``mpq`` arithmetic. Assumptions: round to nearest;
    inputs in the range of :func:`~harness.oracle.filters.safe_degree` for degree 2 (no
    underflow or overflow). Source: the slab method of pbrt 3e section 3.9.1 / pbrt 4e
    section 6.8.7 evaluated exactly; filter after Shewchuk (1997, "Adaptive Precision
    Floating-Point Arithmetic and Fast Robust Geometric Predicates") and CGAL's
    ``Filtered_predicate``.
    """
    force_exact = fl.resolve_force(force_exact)
    prep = prepare(
        prec,
        {"origins": origins, "directions": directions, "pmin": pmin, "pmax": pmax},
        {"tmax": tmax},
    )
    n = prep.n
    O, D, lo, hi = prep["origins"], prep["directions"], prep["pmin"], prep["pmax"]
    T = prep["tmax"]
    allv = np.concatenate([O, D, lo, hi], axis=1)
    nonfinite = ~row_all(np.isfinite(allv)) | np.isnan(T) | (T == -np.inf)
    with np.errstate(invalid="ignore"):
        empty = row_any(lo > hi) & ~nonfinite
    hit = np.zeros(n, dtype=bool)
    touch = np.zeros(n, dtype=bool)
    t_fin = np.where(np.isfinite(T), T, 0.0)
    is32 = prep.prec.name == "float32"

    def filtered(rows):
        g = fl.grid_exponent(allv[rows], t_fin[rows])
        zero2, zero12 = fl.zero_threshold(g, 2, 2), fl.zero_threshold(g, 1, 2)
        return _filter(O[rows], D[rows], T[rows], lo[rows], hi[rows], zero2, zero12)

    def exact_tier(rows):
        pairs = [_decide_exact(O[i], D[i], T[i], lo[i], hi[i]) for i in rows.tolist()]
        return np.array([h for h, _ in pairs], bool), np.array([tc for _, tc in pairs], bool)

    def safe():
        return fl.safe_degree(allv, t_fin, degree=2, float32=is32)

    tiers = (safe, filtered, exact_tier)
    by_filter = fl.two_tiers(nonfinite | empty, *tiers, (hit, touch), force_exact=force_exact)
    return BoxResult(
        hit=hit,
        touch=touch,
        empty_box=empty,
        filter_decided=by_filter,
        nonfinite=nonfinite,
        forced_exact=force_exact,
        precision=prep.prec,
        _inputs=(O, D, T, lo, hi),
    )


def _slab_parts(O, D, lo, hi):
    """Per axis, the numerators of the near and far slab distances ``(p - o) / d``: exact
    double-doubles (:func:`~harness.oracle.filters.two_sum`), (m, 3) leading and low parts,
    as ``((near_hi, near_lo), (far_hi, far_lo))``. The near plane is ``pmin`` for ``d >= 0``,
    ``pmax`` for ``d < 0``."""
    neg = D < 0
    near = fl.two_sum(np.where(neg, hi, lo), -O)
    far = fl.two_sum(np.where(neg, lo, hi), -O)
    return near, far


def _column(parts, k):
    """Axis ``k`` ((m,) int per row, or an int) of (m, 3) double-double parts, as a DD."""
    hi, lo = parts
    if isinstance(k, int):
        return fl.DD(hi[:, k], lo[:, k])
    sel = k[:, None]
    return fl.DD(
        np.take_along_axis(hi, sel, axis=1)[:, 0], np.take_along_axis(lo, sel, axis=1)[:, 0]
    )


def _quotient_order(x, dx, y, dy, zero):
    """Certified sign of ``y / dy - x / dx`` for exact double-double numerators and nonzero
    float64 divisors: the sign of ``y dx - x dy`` times those of ``dx`` and ``dy``. The
    four products of parts are exact (:func:`~harness.oracle.filters.two_prod`: degree 2 in
    the inputs) and summed by :func:`~harness.oracle.expansions.exact_sum`, so equal quotients
    (a ray through an edge or a corner) give a value the grid threshold ``zero`` certifies
    as 0 (:meth:`~harness.oracle.filters.DD.sign`). Returns (sign, decided)."""
    s, dec = _exact_sum_of_products((y, dx), (x, -dy)).sign(zero)
    return s * np.sign(dx).astype(np.int8) * np.sign(dy).astype(np.int8), dec


def _exact_sum_of_products(*pairs):
    """``sum x_i f_i`` for exact DDs ``x_i`` (low parts present) and float64 ``f_i``, as
    :func:`~harness.oracle.expansions.exact_sum` of the exact products of the parts."""
    terms = []
    for x, f in pairs:
        terms += [*fl.two_prod(x.hi, f), *fl.two_prod(x.lo, f)]
    return xp.exact_sum(*terms)


def _filter(O, D, T, lo, hi, zero2, zero12):
    """Filter decisions: (decided, hit, touch) for rows in the range of
    :func:`~harness.oracle.filters.safe_degree` (degree 2).

    Every comparison of a slab entry ``a_i / d_i`` with an exit ``b_j / d_j`` is the sign of
    ``b_j d_i - a_i d_j`` (times the signs of ``d_i d_j``), with tmax the sign of
    ``T d_i - a_i``, with 0 the exact sign of ``b_j`` (a float difference has the sign of
    the exact one); ``zero2`` and ``zero12`` are the zero thresholds of those degrees."""
    m = O.shape[0]
    par = D == 0
    closed = row_all(((lo <= O) & (O <= hi)) | ~par)
    opened = row_all(((lo < O) & (O < hi)) | ~par)
    finite_t = np.isfinite(T)
    t_val = np.where(finite_t, T, 0.0)
    sd = np.sign(D).astype(np.int8)
    near, far = _slab_parts(O, D, lo, hi)
    le_all = np.ones(m, dtype=bool)  # L <= R, L <= T and 0 <= R (closed)
    lt_all = np.ones(m, dtype=bool)  # the strict versions (open)
    decided = np.ones(m, dtype=bool)

    def record(s, dec, active):  # s: sign of (y - x) for the comparison x <= y
        known = active & dec
        le_all[known & (s < 0)] = False
        lt_all[known & (s <= 0)] = False
        decided[active & ~dec] = False

    with np.errstate(all="ignore"):
        for i in range(3):
            a_i = _column(near, i)
            for j in range(3):
                s, dec = _quotient_order(a_i, D[:, i], _column(far, j), D[:, j], zero2)
                record(s, dec, ~par[:, i] & ~par[:, j])
            s, dec = xp.exact_sum(*fl.two_prod(t_val, D[:, i]), -a_i.hi, -a_i.lo).sign(zero12)
            record(s * sd[:, i], dec, ~par[:, i] & finite_t)
            record(np.sign(far[0][:, i]).astype(np.int8) * sd[:, i], True, ~par[:, i])
    seg = T >= 0
    hit = seg & closed & le_all
    inner = seg & opened & lt_all
    # An undecided comparison matters only if no decided one already rules out the hit.
    ok = decided | ~(seg & closed & le_all)
    return ok, hit, hit & ~inner


#: Quotients of two float64 with a result in [2^-1022, 2^1000] are correctly rounded and
#: normal (IEEE 754 division); outside, the exact tier reads them.
_NORMAL_QUOTIENT = (2.0**-1022, 2.0**1000)


def _float_quotient(x, y):
    """(fl(x / y), decided) for floats x, y: float_quotient's rules for 0, and the IEEE
    quotient (correctly rounded) where it is normal and far from overflow."""
    with np.errstate(all="ignore"):
        q = x / y
    mag = np.abs(q)
    normal = (mag >= _NORMAL_QUOTIENT[0]) & (mag <= _NORMAL_QUOTIENT[1])
    zero_num = x == 0
    q = np.where(zero_num, 0.0, np.where(y == 0, np.inf, q))
    return q, zero_num | (y == 0) | normal


def _dd_quotient(num, den, zero):
    """(num / den rounded once, decided) for double-doubles: float_quotient's rules for a
    certified zero numerator or denominator, :func:`~harness.oracle.filters.round_quotient`
    otherwise."""
    sn, dn = num.sign(zero)
    sd, dd = den.sign(zero)
    q, dq = fl.round_quotient(num, den, zero)
    zero_num = dn & (sn == 0)
    zero_den = dd & (sd == 0) & dn & (sn != 0)
    q = np.where(zero_num, 0.0, np.where(zero_den, np.inf, q))
    return q, zero_num | zero_den | (dq & dn & dd)


def _entry_exit(O, D, lo, hi, t_val, finite_t, zero2, zero12):
    """The exact entry and exit of m hit rows as quotients of the inputs: (known, a, b,
    d_in, d_out, enter_pos, exit_t, exit_r). ``t_enter = a / d_in`` where ``enter_pos``
    (0 elsewhere) and ``t_exit = tmax`` where ``exit_t``, ``b / d_out`` where ``exit_r``
    (+inf elsewhere), ``a`` and ``b`` exact DDs; certified where ``known``.

    The float64 quotients propose the axes of the largest slab entry and the smallest exit;
    :func:`_quotient_order` certifies them (ties are harmless: equal quotients give equal
    values), and the sign of ``(b - tmax d_out) / d_out`` chooses between tmax and the
    slab."""
    k = O.shape[0]
    known = np.ones(k, dtype=bool)
    par = D == 0
    moving = ~row_all(par)
    near, far = _slab_parts(O, D, lo, hi)
    safe_d = np.where(par, 1.0, D)
    kin = np.argmax(np.where(par, -np.inf, near[0] / safe_d), axis=1)
    kout = np.argmin(np.where(par, np.inf, far[0] / safe_d), axis=1)
    a, b = _column(near, kin), _column(far, kout)
    d_in = np.take_along_axis(safe_d, kin[:, None], axis=1)[:, 0]
    d_out = np.take_along_axis(safe_d, kout[:, None], axis=1)[:, 0]
    for j in range(3):
        active_in = moving & ~par[:, j] & (kin != j)
        active_out = moving & ~par[:, j] & (kout != j)
        s, dec = _quotient_order(_column(near, j), safe_d[:, j], a, d_in, zero2)
        known &= ~active_in | (dec & (s >= 0))  # a_k / d_k is the largest entry
        s, dec = _quotient_order(b, d_out, _column(far, j), safe_d[:, j], zero2)
        known &= ~active_out | (dec & (s >= 0))  # b_j / d_j is the smallest exit
    enter_pos = moving & (np.sign(a.hi) * np.sign(d_in) > 0)
    s, dec = xp.exact_sum(b.hi, b.lo, *fl.two_prod(-t_val, d_out)).sign(zero12)
    known &= ~(moving & finite_t) | dec
    exit_t = finite_t & (~moving | (s * np.sign(d_out) >= 0))
    exit_r = moving & ~exit_t
    return known, a, b, d_in, d_out, enter_pos, exit_t, exit_r


def _share_filter(O, D, T, lo, hi, *, float32):
    """The filtered tier of :meth:`BoxResult.inside_share` on m hit rows: (decided,
    share), (m,) each. With :func:`_entry_exit`'s quotients the share is 1 without an exit
    or with a zero entry, 0 for a zero exit, and otherwise ``(T d_in - a) / (T d_in)`` or
    ``(b d_in - a d_out) / (b d_in)``: exact sums of exact products (degree 2), rounded once
    by :func:`~harness.oracle.filters.round_quotient`."""
    m = O.shape[0]
    share = np.full(m, np.nan)
    decided = np.zeros(m, dtype=bool)
    finite_t = np.isfinite(T)
    t_val = np.where(finite_t, T, 0.0)
    idx = np.flatnonzero(fl.safe_degree(O, D, lo, hi, t_val, degree=2, float32=float32))
    if not idx.size:
        return decided, share
    O, D, lo, hi, t_val, finite_t = (x[idx] for x in (O, D, lo, hi, t_val, finite_t))
    g = fl.grid_exponent(O, D, lo, hi, t_val)
    zero2, zero12 = fl.zero_threshold(g, 2, 2), fl.zero_threshold(g, 1, 2)
    with np.errstate(all="ignore"):
        known, a, b, d_in, d_out, enter_pos, exit_t, exit_r = _entry_exit(
            O, D, lo, hi, t_val, finite_t, zero2, zero12
        )
        exit_zero = (exit_t & (t_val == 0)) | (exit_r & (b.hi == 0))
        td = fl.two_prod(t_val, d_in)
        q_t, d_t = _dd_quotient(xp.exact_sum(*td, -a.hi, -a.lo), fl.DD(*td), zero12)
        bd = xp.exact_sum(*fl.two_prod(b.hi, d_in), *fl.two_prod(b.lo, d_in))
        q_r, d_r = _dd_quotient(_exact_sum_of_products((b, d_in), (a, -d_out)), bd, zero2)
    q = np.where(exit_t, q_t, q_r)
    dq = np.where(exit_t, d_t, d_r)
    simple = ~(exit_t | exit_r) | exit_zero | ~enter_pos
    q = np.where(exit_zero, 0.0, np.where(simple, 1.0, q))
    decided[idx] = known & (simple | dq)
    share[idx] = q
    return decided, share


def _readings_filter(O, D, T, lo, hi, t0, t1, *, float32):
    """The filtered tier of :meth:`BoxResult.readings` on m hit rows: (decided, enter
    relative error, t1 / t_exit, t_exit / t1), (m,) each.

    ``t_enter = max(0, a_k / d_k)`` for the axis k of the largest slab entry and ``t_exit``
    the smaller of tmax and ``b_j / d_j`` for the axis j of the smallest exit; the float64
    quotients propose k and j and :func:`_quotient_order` certifies them (ties are harmless:
    equal quotients give equal readings). Then ``|t0 - t_enter| / t_enter = |t0 d_k - a_k| /
    |a_k|``, ``t1 / t_exit = t1 d_j / b_j`` (or ``t1 / T``) and its inverse, each a quotient
    of exact double-doubles (or floats) of degree <= 2, rounded once. Undecided: an order or
    a rounding not certified, or inputs outside :func:`~harness.oracle.filters.safe_degree`
    (degree 2)."""
    m = O.shape[0]
    r = [np.full(m, np.nan) for _ in range(3)]
    decided = np.zeros(m, dtype=bool)
    finite_t = np.isfinite(T)
    t_val = np.where(finite_t, T, 0.0)
    f0, f1 = np.isfinite(t0), np.isfinite(t1)
    t0v, t1v = np.where(f0, t0, 0.0), np.where(f1, t1, 0.0)
    ok = fl.safe_degree(O, D, lo, hi, t_val, t0v, t1v, degree=2, float32=float32)
    idx = np.flatnonzero(ok)
    if not idx.size:
        return decided, *r
    O, D, lo, hi, t_val, finite_t, t0v, t1v, f0, f1 = (
        x[idx] for x in (O, D, lo, hi, t_val, finite_t, t0v, t1v, f0, f1)
    )
    g = fl.grid_exponent(O, D, lo, hi, t_val, t0v, t1v)
    zero2, zero12 = fl.zero_threshold(g, 2, 2), fl.zero_threshold(g, 1, 2)
    with np.errstate(all="ignore"):
        known, a, b, d_in, d_out, enter_pos, exit_t, exit_r = _entry_exit(
            O, D, lo, hi, t_val, finite_t, zero2, zero12
        )
        has_exit = exit_t | exit_r
        # |t0 - t_enter| / t_enter
        # t0 d - a cancels in its leading parts: summed exactly (exact_sum), not as DDs
        num0 = xp.exact_sum(*fl.two_prod(t0v, d_in), -a.hi, -a.lo)
        s0, dnum0 = num0.sign(zero12)
        q0, d0 = _dd_quotient(
            num0.times_sign(s0), a.times_sign(np.sign(a.hi).astype(np.int8)), zero12
        )
        d0 &= dnum0
        q0 = np.where(enter_pos, q0, np.where(t0v == 0, 0.0, np.inf))
        known &= ~(f0 & enter_pos) | d0
        # t1 / t_exit and t_exit / t1: by tmax, floats; by the slab, t1 d_j / b_j
        t1d = fl.DD(t1v) * d_out
        q1r, d1r = _dd_quotient(t1d, b, zero2)
        q2r, d2r = _dd_quotient(b, t1d, zero2)
        q1t, d1t = _float_quotient(t1v, t_val)
        q2t, d2t = _float_quotient(t_val, t1v)
        q1 = np.where(exit_t, q1t, q1r)
        q2 = np.where(exit_t, q2t, q2r)
        need = f1 & has_exit
        known &= ~(need & exit_t) | (d1t & d2t)
        known &= ~(need & exit_r) | (d1r & d2r)
    decided[idx] = known
    r[0][idx] = np.where(f0, q0, np.nan)
    r[1][idx] = np.where(need, q1, np.nan)
    r[2][idx] = np.where(need, q2, np.nan)
    return decided, *r
