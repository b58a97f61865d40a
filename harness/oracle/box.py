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

from . import filters as fl
from ._inputs import prepare
from ._result import FilterStatsMixin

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
    filter_decided: np.ndarray
    undecided: np.ndarray
    nonfinite: np.ndarray
    forced_exact: bool
    precision: Precision
    _inputs: tuple[Any, ...] = field(repr=False)
    _cache: dict[str, Any] = field(default_factory=dict, repr=False)

    def _exact(self):
        if "values" not in self._cache:
            O, D, T, lo, hi = self._inputs
            n = self.hit.size
            vals = {
                k: np.full(n, None, dtype=object)
                for k in ("t_enter", "t_exit", "slab_enter", "slab_exit")
            }
            for i in np.flatnonzero(~self.nonfinite & ~self.empty_box).tolist():
                L, R, _inside = _slabs_exact(O[i], D[i], lo[i], hi[i])
                vals["slab_enter"][i] = L
                vals["slab_exit"][i] = R
                if self.hit[i]:
                    vals["t_enter"][i] = max(mpq(0), L) if L is not None else mpq(0)
                    cands = [
                        x
                        for x in (R, None if np.isinf(T[i]) else mpq(float(T[i])))
                        if x is not None
                    ]
                    vals["t_exit"][i] = min(cands) if cands else None
            self._cache["values"] = vals
        return self._cache["values"]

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
    The filter evaluates each slab distance ``t = (p - o) / d`` in float64 with
    ``|t^ - t| <= u |t^| + u |p - o|^ / |d|`` (two roundings, u = 2^-53, running bound of
    :mod:`harness.oracle.filters`) and decides every comparison needed (each ``L`` candidate
    against each ``R`` candidate, against tmax and 0) from the sign of a filtered difference;
    an undecided comparison (in particular every exact touch, where the difference is 0)
    sends the case to exact ``mpq`` arithmetic. Assumptions: round to nearest; no underflow
    or overflow, guaranteed by the filter's safe input range [2^-150, 2^200] (quotients then
    stay within [2^-402, 2^351]). Source: the slab method of pbrt 3e section 3.9.1 /
    pbrt 4e section 6.8.7 evaluated exactly; filter after Shewchuk (1997, "Adaptive
    Precision Floating-Point Arithmetic and Fast Robust Geometric Predicates") and CGAL's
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
    nonfinite = ~np.isfinite(allv).all(axis=1) | np.isnan(T) | (T == -np.inf)
    with np.errstate(invalid="ignore"):
        empty = (lo > hi).any(axis=1) & ~nonfinite
    hit = np.zeros(n, dtype=bool)
    touch = np.zeros(n, dtype=bool)
    by_filter = nonfinite | empty
    todo = ~by_filter
    if not force_exact:
        t_fin = np.where(np.isfinite(T), T, 0.0)
        cand = np.flatnonzero(todo & fl.safe_rows(allv, t_fin, float32=prep.prec.name == "float32"))
        if cand.size:
            ok, h, tc = _filter(O[cand], D[cand], T[cand], lo[cand], hi[cand])
            got = cand[ok]
            hit[got] = h[ok]
            touch[got] = tc[ok]
            by_filter[got] = True
            todo[got] = False
    for i in np.flatnonzero(todo).tolist():
        hit[i], touch[i] = _decide_exact(O[i], D[i], T[i], lo[i], hi[i])
    return BoxResult(
        hit=hit,
        touch=touch,
        empty_box=empty,
        filter_decided=by_filter,
        undecided=np.zeros(n, dtype=bool),
        nonfinite=nonfinite,
        forced_exact=force_exact,
        precision=prep.prec,
        _inputs=(O, D, T, lo, hi),
    )


def _filter(O, D, T, lo, hi):
    """Filter decisions: (decided, hit, touch) for safe rows."""
    m = O.shape[0]
    ok = np.ones(m, dtype=bool)
    par = D == 0
    closed_par = ((lo <= O) & (O <= hi)) | ~par
    open_par = ((lo < O) & (O < hi)) | ~par
    closed = closed_par.all(axis=1)
    opened = open_par.all(axis=1)
    finite_t = np.isfinite(T)
    safe_d = np.where(par, 1.0, D)
    near, far = [], []
    with np.errstate(all="ignore"):
        for k in range(3):
            a = fl.div_exact(fl.sub(fl.exact(lo[:, k]), fl.exact(O[:, k])), safe_d[:, k])
            b = fl.div_exact(fl.sub(fl.exact(hi[:, k]), fl.exact(O[:, k])), safe_d[:, k])
            neg = D[:, k] < 0
            near.append((np.where(neg, b[0], a[0]), np.where(neg, b[1], a[1])))
            far.append((np.where(neg, a[0], b[0]), np.where(neg, a[1], b[1])))
        # For each needed comparison x <= y (or x < y): sign of the filtered y - x.
        # "known_lt" = certainly x < y, "known_gt" = certainly x > y.
        le_all = np.ones(m, dtype=bool)  # L <= R and L <= T and 0 <= R  (closed)
        lt_all = np.ones(m, dtype=bool)  # strict versions (open)
        decided = np.ones(m, dtype=bool)

        def compare(x, y, active):
            diff = fl.sub(y, x)
            dec = fl.decided(diff)
            s = fl.sign(diff)
            return (
                active & dec & (s < 0),
                active & dec & (s > 0),
                active & ~dec,
                active & dec & (s == 0),
            )

        pairs: list[tuple[fl.Value, fl.Value, np.ndarray]] = []
        zero = (np.zeros(m), None)
        t_val = (np.where(finite_t, T, 0.0), None)
        for i in range(3):
            for j in range(3):
                pairs.append((near[i], far[j], ~par[:, i] & ~par[:, j]))
            pairs.append((near[i], t_val, ~par[:, i] & finite_t))
            pairs.append((zero, far[i], ~par[:, i]))
        for x, y, active in pairs:
            gt, lt, und, eq = compare(x, y, active)
            le_all &= ~gt
            lt_all &= ~gt & ~eq
            decided &= ~und
    seg = T >= 0
    hit = seg & closed & le_all
    inner = seg & opened & lt_all
    # An undecided comparison matters only if no decided one already rules out the hit.
    ok = decided | ~(seg & closed & le_all)
    return ok, hit, hit & ~inner
