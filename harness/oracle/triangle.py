"""Exact ray/triangle classification with a float64 filter in front.

For a ray ``o + t d`` and a triangle ``(p0, p1, p2)`` (all inputs exact rationals), with
``A_i = p_i - o`` and ``n = (p1 - p0) x (p2 - p0)``:

- ``e_0 = d . (A_1 x A_2)``, ``e_1 = d . (A_2 x A_0)``, ``e_2 = d . (A_0 x A_1)`` are the edge
  functions (the triple products Woop, Benthin and Wald's sheared 2-D edge functions are
  proportional to: "Watertight Ray/Triangle Intersection", JCGT 2(1), 2013);
- ``e_0 + e_1 + e_2 = d . n = det`` exactly, and ``b_i = e_i / det`` are the barycentric
  coordinates of the point where the ray's line meets the triangle's plane;
- ``t = n . (p0 - o) / det = det(A_0, A_1, A_2) / det``.

Edge ``i`` is the edge opposite vertex ``i`` (where ``b_i = 0``): edge 0 joins p1 and p2,
edge 1 joins p2 and p0, edge 2 joins p0 and p1.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from gmpy2 import mpq

from robustray import Precision

from . import filters as fl
from ._inputs import prepare
from ._result import FilterStatsMixin
from ._rows import row_all
from .exact import scaled_ints, sign_of, to_float64

__all__ = [
    "DEGENERATE",
    "EDGE",
    "INTERIOR",
    "KINDS",
    "MISS",
    "NONFINITE",
    "PARALLEL",
    "VERTEX",
    "exact_core_ints",
    "plane_crossing_dd",
    "plane_parts_dd",
    "plane_point32",
    "plane_readings",
    "plane_t_above",
    "plane_t_sign",
    "ray_triangle",
    "Readings",
    "TriangleResult",
]

#: The names of the ``code`` values of :class:`TriangleResult` (``KINDS[code]``).
KINDS = ("miss", "interior", "edge", "vertex", "parallel", "degenerate", "nonfinite")
#: The ``code`` values by name (importable from this module): compare ``TriangleResult.code``
#: with these, never with bare numbers. The order matters: codes up to VERTEX have a plane
#: point, INTERIOR..VERTEX hit.
MISS, INTERIOR, EDGE, VERTEX, PARALLEL, DEGENERATE, NONFINITE = range(7)


#: The per-row arrays of a :class:`TriangleResult` (what :meth:`TriangleResult.take` selects).
_PER_ROW = (
    "code",
    "which",
    "bary_sign",
    "in_plane",
    "in_range",
    "filter_decided",
    "nonfinite",
    "undecided",
    "_rows",
)


@dataclass(eq=False)
class TriangleResult(FilterStatsMixin):
    """Per-ray exact classification against one triangle (see :func:`ray_triangle`).

    Attributes
    ----------
    code : (N,) int8
        Index into :data:`KINDS`; :attr:`kind` gives the names.
    which : (N,) int8
        Edge index for ``"edge"`` (edge i is opposite vertex i), vertex index for
        ``"vertex"``, -1 otherwise.
    bary_sign : (N, 3) int8
        Exact signs of the barycentric coordinates b0, b1, b2 of the line/plane intersection
        point; 0 in rows without a plane intersection.
    in_plane : (N,) bool
        ``"parallel"`` rows whose ray lies in the triangle's plane.
    in_range : (N,) bool
        Exact ``0 < t <= tmax`` (``0 < t`` when tmax is None or +inf); False without a
        plane intersection.
    hit : (N,) bool
        ``kind`` is interior, edge or vertex and ``in_range``: the ray hits the closed
        triangle.
    filter_decided : (N,) bool
        Rows the float64 filter decided (no exact arithmetic was needed).
    undecided : (N,) bool
        All False: every quantity is rational and is decided exactly.
    nonfinite : (N,) bool
        Rows with a NaN or infinite input (kind ``"nonfinite"``).
    """

    code: np.ndarray
    which: np.ndarray
    bary_sign: np.ndarray
    in_plane: np.ndarray
    in_range: np.ndarray
    precision: Precision
    _rows: np.ndarray = field(repr=False)
    _cache: dict[str, Any] = field(default_factory=dict, repr=False)

    @property
    def kind(self) -> np.ndarray:
        """(N,) array of kind names (``KINDS[code]``)."""
        return np.asarray(KINDS, dtype=object)[self.code].astype(str)

    @property
    def hit(self) -> np.ndarray:
        """Rays whose exact crossing lies on the closed triangle within the ray's range."""
        return (self.code >= INTERIOR) & (self.code <= VERTEX) & self.in_range

    @property
    def has_plane_point(self) -> np.ndarray:
        """Rows where the ray's line meets the triangle's plane in one point."""
        return self.code <= VERTEX

    def take(self, rows: np.ndarray) -> TriangleResult:
        """The answers of ``rows`` only, as a result of their own (row ``i`` of it is row
        ``rows[i]`` here). No question is asked: the copy is not registered with
        :func:`~harness.oracle.collect_results`, so the filter statistics count each answer
        once."""
        rows = np.asarray(rows, dtype=np.int64)
        out = copy.copy(self)  # a shallow copy: no __post_init__, no registration
        for name in _PER_ROW:
            setattr(out, name, getattr(self, name)[rows])
        out._cache = {}
        return out

    def _exact_parts(self):
        if "parts" not in self._cache:
            rows = np.flatnonzero(self.has_plane_point)
            parts = _exact_core(self._rows[rows]) if rows.size else None
            self._cache["parts"] = (rows, parts)
        return self._cache["parts"]

    @property
    def t(self) -> np.ndarray:
        """(N,) object array: exact t (``mpq``) of the line/plane intersection, else None."""
        if "t" not in self._cache:
            out = np.full(self.code.shape, None, dtype=object)
            rows, parts = self._exact_parts()
            if rows.size:
                out[rows] = _ratio(parts["num"], parts["den"])
            self._cache["t"] = out
        return self._cache["t"]

    def t_at(self, rows: np.ndarray) -> np.ndarray:
        """Exact t (``mpq`` or None) of the given rows only: what :attr:`t` holds there,
        without the exact arithmetic of every other row."""
        rows = np.asarray(rows, dtype=np.int64)
        if "t" in self._cache:
            return self._cache["t"][rows]
        out = np.full(rows.size, None, dtype=object)
        plane = np.flatnonzero(self.has_plane_point[rows])
        if plane.size:
            parts = _exact_core(self._rows[rows[plane]])
            out[plane] = _ratio(parts["num"], parts["den"])
        return out

    def t_minus64(self, rows: np.ndarray, c: np.ndarray | None = None) -> np.ndarray:
        """The float64 nearest to the exact ``t - c`` (ties to even) for each of ``rows``.

        ``c`` (one float64 per row, exact; None: 0, giving t itself) is what a claim measures
        t against: a reported t, a tmax, a tolerance. NaN where the row has no plane point or
        c is not finite. Since rounding is monotone and odd, ``RN(t - c) > x`` implies ``t - c
        > x`` for every float64 ``x`` (and ``<`` likewise): comparisons of the reading with a
        float decide the exact comparison except where they are equal, and its sign is the
        sign of ``t - c``. See :func:`plane_readings`.
        """
        return self.readings(rows, c, bary=False)[1]

    def t_sign(self, rows: np.ndarray, c: np.ndarray) -> np.ndarray:
        """The exact sign (int8) of ``t - c`` for each of ``rows`` and float64 ``c`` (one
        per row, exact); 0 where the row has no plane point or c is not finite. The sign
        of :meth:`t_minus64` without its rounding: see :func:`plane_t_sign`."""
        rows = np.asarray(rows, dtype=np.int64)
        c = np.asarray(c, dtype=np.float64)
        return plane_t_sign(self._rows[rows], c, self.precision, self.has_plane_point[rows])

    def readings(self, rows: np.ndarray, c: np.ndarray | None = None, *, bary: bool = True):
        """``(t64, offset, b64)`` for ``rows``: the float64 nearest to the exact t, to ``t - c``
        (:meth:`t_minus64`; ``t64`` itself when c is None) and, with ``bary``, to the exact
        barycentrics ((n, 3), else None), all from one evaluation (:func:`plane_readings`)."""
        rows = np.asarray(rows, dtype=np.int64)
        asked = self.has_plane_point[rows]
        if c is not None:
            c = np.asarray(c, dtype=np.float64)
        return plane_readings(self._rows[rows], c, self.precision, asked, bary=bary)

    def point32(self, rows: np.ndarray) -> np.ndarray:
        """(n, 3) float32: the exact line/plane point ``o + t d`` of each of ``rows`` where all
        its coordinates are float32 numbers, NaN elsewhere (and without a plane point). See
        :func:`plane_point32`."""
        rows = np.asarray(rows, dtype=np.int64)
        return plane_point32(self._rows[rows], self.precision, self.has_plane_point[rows])

    def barycentrics64(self, rows: np.ndarray | None = None) -> np.ndarray:
        """(n, 3) float64 nearest to the exact b0, b1, b2 of ``rows`` (all if None); NaN
        without a plane point: what ``float`` gives of :meth:`barycentrics`, through the
        filter of :func:`plane_readings`."""
        rows = np.arange(self.code.size) if rows is None else np.asarray(rows, dtype=np.int64)
        return self.readings(rows)[2]

    @property
    def t_float64(self) -> np.ndarray:
        """(N,) float64: the float64 nearest to the exact t; NaN where t is None."""
        return to_float64(self.t)

    def barycentrics(self) -> np.ndarray:
        """(N, 3) object array of the exact b0, b1, b2 (``mpq``); None without a plane point."""
        out = np.full((self.code.size, 3), None, dtype=object)
        rows, parts = self._exact_parts()
        if rows.size:
            for i in range(3):
                out[rows, i] = _ratio(parts["e"][:, i], parts["den"])
        return out


@dataclass(eq=False)
class Readings(FilterStatsMixin):
    """The filter statistics of one :func:`plane_readings` question: ``value`` the t read
    per row, ``filter_decided`` the rows the double-double filter decided. ``nonfinite``
    marks the rows asked nothing (no plane point): they are left out of the statistics."""

    value: np.ndarray

    @classmethod
    def record(cls, value: np.ndarray, decided: np.ndarray, asked: np.ndarray, forced: bool):
        """The statistics of one question (registered with an active
        :func:`~harness.oracle.collect_results`): ``decided`` by the filter, ``asked`` the
        rows it was put for; every row is decided exactly."""
        return cls(
            value,
            filter_decided=decided | ~asked,
            nonfinite=~asked,
            forced_exact=forced,
        )


def _wide(rows: np.ndarray) -> list[np.ndarray]:
    """o, d, p0, p1, p2 of (n, 15) input rows as contiguous (n, 3) float64 arrays."""
    return [np.ascontiguousarray(rows[:, 3 * i : 3 * i + 3]) for i in range(5)]


def _filter_rows(rows, asked, prec, degree, *extra) -> np.ndarray:
    """Rows of ``asked`` whose inputs (and the float64 ``extra`` values, exact and finite) keep
    every double-double expression of ``degree`` exact (:func:`~harness.oracle.filters.
    safe_degree`: the inputs on their precision's grid, ``extra`` on float64's; the two grids'
    argument holds for the union, the finer float64 one deciding the lowest magnitude)."""
    with np.errstate(all="ignore"):
        ok = asked & row_all(np.isfinite(rows))
        ok &= fl.safe_degree(rows, degree=degree, float32=prec.name == "float32")
        for x in extra:
            ok &= np.isfinite(x) & fl.safe_degree(x, degree=degree, float32=False)
    return ok


def plane_readings(rows: np.ndarray, c, prec: Precision, asked: np.ndarray, *, bary: bool):
    """Correctly rounded float64 readings of the exact crossing of (n, 15) input rows (o, d,
    p0, p1, p2) with a plane point (``asked``; NaN elsewhere): ``(t64, offset, b64)``, the
    float64 nearest (ties to even) to ``t``, to ``t - c`` (``c`` (n,) float64 or None: then
    ``offset`` is ``t64``; NaN where c is not finite) and, with ``bary``, to each ``b_i``
    ((n, 3); else None). The question is recorded (:func:`~harness.oracle.collect_results`)
    as a :class:`Readings`, a row decided by the filter when all its readings are.

    Error bound
    -----------
    ``num``, ``den`` and ``e_i`` (:func:`plane_parts_dd`) and ``x = num - c den`` are
    double-doubles with the running bound of :class:`~harness.oracle.filters.DD`; each
    quotient ``num / den``, ``x / den``, ``e_i / den`` is rounded by
    :func:`~harness.oracle.filters.round_quotient`, which certifies the rounding by the signs
    of ``y - m den`` at the rounding midpoints ``m`` (never by the size of the bound alone)
    and an exact 0 numerator below the inputs' grid (:func:`~harness.oracle.filters.
    zero_threshold`: degree 3, and 3 to 4 for x). Assumptions: those of the DD arithmetic
    for degree 3, or 4 with c (:func:`~harness.oracle.filters.safe_degree`, checked per row,
    c on float64's grid). Rows it leaves undecided, and every row when the exact tier is
    forced (:func:`~harness.oracle.filters.force_exact`), are computed in exact rationals
    and rounded by gmpy2 (correctly rounded).
    """
    n = rows.shape[0]
    t64 = np.full(n, np.nan)
    off = t64 if c is None else np.full(n, np.nan)
    b64 = np.full((n, 3), np.nan) if bary else None
    with_c = asked if c is None else asked & np.isfinite(c)
    if c is not None and not with_c.any():
        c = None  # nothing to measure against: the offsets stay NaN
    decided = np.zeros(n, bool)
    forced = fl.resolve_force(None)
    if not forced:
        extra = () if c is None else (np.where(with_c, c, 0.0),)
        ok = np.flatnonzero(_filter_rows(rows, asked, prec, 3 if c is None else 4, *extra))
        if ok.size:
            W = _wide(rows[ok])
            with np.errstate(all="ignore"):
                num, den, e = plane_parts_dd(*W, edges=bary)
                g = fl.grid_exponent(*W)
                zero3 = fl.zero_threshold(g, 3, 3)
                q, dec = fl.round_quotient(num, den, zero3)
                got = [(t64, q)]
                if c is not None:
                    ck = np.where(with_c[ok], c[ok], 0.0)
                    zero = fl.zero_threshold(np.minimum(g, fl.grid_exponent(ck)), 3, 4)
                    qc, dc = fl.round_quotient(num - den * ck, den, zero)
                    dec &= dc
                    got.append((off, qc))
                if b64 is not None and e is not None:
                    for i in range(3):
                        qi, di = fl.round_quotient(e[i], den, zero3)
                        dec &= di
                        got.append((b64[:, i], qi))
            sel = ok[dec]
            for dst, v in got:
                dst[sel] = v[dec]
            decided[sel] = True
    rest = np.flatnonzero(asked & ~decided)
    if rest.size:
        parts = _exact_core(rows[rest])
        t = _ratio(parts["num"], parts["den"])
        t64[rest] = to_float64(t)
        if c is not None:
            has = with_c[rest]
            diff = np.full(rest.size, None, dtype=object)
            diff[has] = [x - mpq(float(y)) for x, y in zip(t[has], c[rest][has], strict=True)]
            off[rest] = to_float64(diff)
        if b64 is not None:
            for i in range(3):
                b64[rest, i] = to_float64(_ratio(parts["e"][:, i], parts["den"]))
    if c is not None:
        off[~with_c] = np.nan
    Readings.record(t64, decided, asked, forced)
    return t64, off, b64


def plane_t_sign(rows: np.ndarray, c: np.ndarray, prec: Precision, asked: np.ndarray):
    """The exact sign (int8) of ``t - c`` for (n, 15) input rows (o, d, p0, p1, p2) with a
    plane point (``asked``) and finite float64 ``c`` (n,); 0 elsewhere. The question is
    recorded as a :class:`Readings` (the sign as its value).

    ``t - c = (num - c den) / den``: the sign of ``num - c den`` times that of ``den``, where
    :func:`plane_readings` rounds the quotient correctly, which the sign does not need.

    Error bound
    -----------
    ``num`` and ``den`` (:func:`plane_parts_dd`) and ``num - c den`` are double-doubles with
    the running bound of :class:`~harness.oracle.filters.DD`; the signs are
    :meth:`~harness.oracle.filters.DD.sign`'s, ``num - c den`` certified 0 below the grid of
    the inputs and c (:func:`~harness.oracle.filters.zero_threshold`, degree 3 to 4), den
    required nonzero. Assumptions: the DD arithmetic's for degree 4 (inputs and c,
    :func:`~harness.oracle.filters.safe_degree`, checked per row). Undecided rows, and
    every row when the exact tier is forced, are compared in exact rationals.
    """
    n = rows.shape[0]
    out = np.zeros(n, np.int8)
    with np.errstate(invalid="ignore"):
        ask = asked & np.isfinite(c)
    decided = np.zeros(n, bool)
    forced = fl.resolve_force(None)
    if not forced:
        ok = np.flatnonzero(_filter_rows(rows, ask, prec, 4, np.where(ask, c, 0.0)))
        if ok.size:
            W = _wide(rows[ok])
            ck = c[ok]
            with np.errstate(all="ignore"):
                num, den, _ = plane_parts_dd(*W, edges=False)
                g = fl.grid_exponent(*W)
                zero = fl.zero_threshold(np.minimum(g, fl.grid_exponent(ck)), 3, 4)
                s_x, d_x = (num - den * ck).sign(zero)
                s_d, d_d = den.sign()
            dec = d_x & d_d & (s_d != 0)
            out[ok[dec]] = (s_x * s_d)[dec]
            decided[ok[dec]] = True
    rest = np.flatnonzero(ask & ~decided)
    if rest.size:
        parts = _exact_core(rows[rest])
        t = _ratio(parts["num"], parts["den"])
        diff = [x - mpq(float(y)) for x, y in zip(t, c[rest], strict=True)]
        out[rest] = [(x > 0) - (x < 0) for x in diff]
    Readings.record(out.astype(np.float64), decided, ask, forced)
    return out


#: The factor :func:`~harness.oracle.filters.decided` applies to a running bound for the
#: roundings of the bound's own computation.
_BOUND_ROUNDING = 1.0 + 2.0**-45


def plane_t_above(O, D, P0, P1, P2, *, float32: bool) -> np.ndarray:
    """(N,) float64 at or above the exact ``t = num / den`` of each row's line/plane crossing
    (the module's quantities, from (N, 3) float64 arrays holding the exact inputs); NaN where
    the float64 filter does not bound it (den's sign undecided, an input outside the
    filter's safe range) and everywhere when the exact tier is forced
    (:func:`~harness.oracle.filters.force_exact`): a caller then treats the row as
    unbounded.

    Error bound
    -----------
    ``num`` and ``den`` are evaluated with the running bound of :mod:`harness.oracle.
    filters` (``|v - x| <= e``; ``e`` inflated by ``1 + 2^-45`` for the rounding of the
    bound, as :func:`~harness.oracle.filters.decided` does). With ``s`` the certified sign of
    den, ``s num <= s num^ + e_num`` and ``|den| >= |den^| - e_den > 0``; each of these
    bounds, and their quotient, is rounded to nearest and then stepped one float64 outward
    (``nextafter``), which moves it past the exact value it rounds (round to nearest errs by
    at most half a spacing). The quotient uses the lower bound of ``|den|`` when the
    numerator bound is at least 0, the upper bound otherwise. Assumptions: those of
    :func:`~harness.oracle.filters.safe_rows` (checked per row); a quotient that overflows
    is +inf, still an upper bound.
    """
    n = O.shape[0]
    out = np.full(n, np.nan)
    if fl.exact_forced() or not n:
        return out
    with np.errstate(all="ignore"):
        ok = fl.safe_rows(O, D, P0, P1, P2, float32=float32)
        d = [fl.exact(D[:, k]) for k in range(3)]
        A = [[fl.sub(fl.exact(P[:, k]), fl.exact(O[:, k])) for k in range(3)] for P in (P0, P1, P2)]
        E1 = [fl.sub(fl.exact(P1[:, k]), fl.exact(P0[:, k])) for k in range(3)]
        E2 = [fl.sub(fl.exact(P2[:, k]), fl.exact(P0[:, k])) for k in range(3)]
        den = fl.dot3(d, fl.cross3(E1, E2))
        num = fl.dot3(A[0], fl.cross3(A[1], A[2]))
        s = np.sign(den[0])
        ok &= fl.decided(den) & (s != 0)
        # An error of None is an exact value (harness.oracle.filters.Value): no error.
        e_num = 0.0 if num[1] is None else num[1] * _BOUND_ROUNDING
        e_den = 0.0 if den[1] is None else den[1] * _BOUND_ROUNDING
        num_up = np.nextafter(s * num[0] + e_num, np.inf)
        mag = np.abs(den[0])
        den_lo = np.nextafter(mag - e_den, -np.inf)
        den_hi = np.nextafter(mag + e_den, np.inf)
        ok &= den_lo > 0
        q = np.nextafter(num_up / np.where(num_up >= 0, den_lo, den_hi), np.inf)
    out[ok] = q[ok]
    return out


def plane_point32(rows: np.ndarray, prec: Precision, asked: np.ndarray) -> np.ndarray:
    """(n, 3) float32: the exact point ``P = o + t d`` (t = num / den) of (n, 15) input rows of
    ``asked`` rows where every ``P_k`` is a float32 number; NaN elsewhere.

    ``P_k = y_k / den`` with ``y_k = o_k den + num d_k``. If ``P_k`` is a float32 number it
    is its own float64 rounding ``q_k``, so ``P_k`` is one iff ``q_k`` is a float32 number
    and ``y_k - q_k den = 0``. A face whose vertices share coordinate k lies in the plane
    ``x_k = p0_k``: there ``P_k = p0_k``.

    Error bound
    -----------
    ``y_k`` and ``y_k - q_k den`` are :class:`~harness.oracle.filters.DD` with their running
    bounds (degree 4 in the inputs and q_k, whose range :func:`~harness.oracle.filters.
    safe_degree` checks); ``q_k`` is certified by :func:`~harness.oracle.filters.
    round_quotient`, the last sign by :meth:`~harness.oracle.filters.DD.sign` (0 certified
    below the grid of the inputs and q_k). Undecided rows, and all under
    :func:`~harness.oracle.filters.force_exact`, are decided in exact rationals. Recorded as
    a :class:`Readings`.
    """
    n = rows.shape[0]
    out = np.full((n, 3), np.nan, dtype=np.float32)
    decided = np.zeros(n, bool)
    forced = fl.resolve_force(None)
    if not forced:
        ok = np.flatnonzero(_filter_rows(rows, asked, prec, 4))
        if ok.size:
            W = _wide(rows[ok])
            with np.errstate(all="ignore"):
                num, den, _ = plane_parts_dd(*W, edges=False)
                g = fl.grid_exponent(*W)
                dec = np.ones(ok.size, bool)
                is32 = np.ones(ok.size, bool)
                q = np.empty((ok.size, 3))
                for k in range(3):
                    # a face whose vertices share coordinate k lies in the plane x_k = p0_k,
                    # which holds P_k exactly (cancellation would leave y_k = 0 uncertified)
                    c = W[2][:, k]
                    flat_k = (c == W[3][:, k]) & (c == W[4][:, k])
                    y = den * W[0][:, k] + num * W[1][:, k]
                    qk, dk = fl.round_quotient(y, den, fl.zero_threshold(g, 4, 4))
                    q[:, k] = np.where(flat_k, c, qk)
                    dec &= (dk & fl.safe_degree(qk, degree=4, float32=False)) | flat_k
                    is32 &= q[:, k].astype(np.float32) == q[:, k]
                    zero = fl.zero_threshold(np.minimum(g, fl.grid_exponent(q[:, k])), 4, 4)
                    s_r, d_r = (y - den * q[:, k]).sign(zero)
                    dec &= ~is32 | d_r | flat_k
                    is32 &= (s_r == 0) | flat_k
            hit = dec & is32
            out[ok[hit]] = q[hit].astype(np.float32)
            decided[ok[dec]] = True
    rest = np.flatnonzero(asked & ~decided)
    if rest.size:
        parts = _exact_core(rows[rest])
        t = _ratio(parts["num"], parts["den"])
        for m, i in enumerate(rest.tolist()):
            P = [mpq(float(rows[i, c])) + t[m] * mpq(float(rows[i, 3 + c])) for c in range(3)]
            exact = np.empty(3, dtype=object)
            exact[:] = P
            f = to_float64(exact)
            with np.errstate(over="ignore"):
                f32 = f.astype(np.float32)
            if np.isfinite(f32).all() and all(
                mpq(float(v)) == x for v, x in zip(f32, P, strict=True)
            ):
                out[i] = f32
    Readings.record(out[:, 0], decided, asked, forced)
    return out


def _ratio(num: np.ndarray, den: np.ndarray) -> np.ndarray:
    out = np.empty(num.shape, dtype=object)
    out[:] = [mpq(int(a), int(b)) for a, b in zip(num.tolist(), den.tolist(), strict=True)]
    return out


def ray_triangle(
    origins,
    directions,
    p0,
    p1,
    p2,
    tmax=None,
    *,
    prec: Precision | None = None,
    force_exact: bool | None = None,
) -> TriangleResult:
    """Exact classification of N rays against triangles (closed: edges and vertices belong).

    Parameters
    ----------
    origins, directions : (N, 3) or (3,) float32 or float64
        The rays ``o + t d``.
    p0, p1, p2 : (N, 3) or (3,)
        One triangle per ray, or one shared by all rays.
    tmax : (N,) or scalar, optional
        Upper end of the ray; None means +inf. +inf is allowed; NaN and -inf make the row
        ``"nonfinite"``.
    prec : Precision, optional
        Inferred from the arrays when None; mixing float32 and float64 raises
        :class:`~robustray.PrecisionMismatch`.
    force_exact : bool or None
        Send every finite case through the exact tier (for tests and the benchmark); None
        (default) follows :func:`harness.oracle.filters.force_exact`.

    Returns
    -------
    TriangleResult
        ``kind`` in ``KINDS``: ``"degenerate"`` (zero-area triangle: n = 0 exactly; checked
        first), ``"parallel"`` (d . n = 0: the direction lies in the triangle's plane, which
        includes d = 0; ``in_plane`` says whether the ray lies IN the plane; the oracle does
        not intersect an in-plane ray with the triangle's 2-D region, and an intersector is
        free to report either), otherwise the position of the line/plane intersection point:
        ``"interior"`` (all b_i > 0), ``"edge"`` (one b_i = 0), ``"vertex"`` (two b_i = 0),
        ``"miss"`` (some b_i < 0). The kind is about the whole line; ``in_range`` and ``hit``
        add the ray's extent ``0 < t <= tmax``. ``"nonfinite"``: a NaN or infinite input
        (other than tmax = +inf); such rows have no t and never hit.

    Error bound
    -----------
    The filter evaluates ``n``, ``det``, ``e_i``, ``det(A_0, A_1, A_2)`` and
    ``tmax * det - det(A_0, A_1, A_2)`` in float64 with the running error bound of
    :mod:`harness.oracle.filters` (each rounding adds ``u |v|``, u = 2^-53; products propagate
    ``(|x^| + ex) ey + |y^| ex``); a sign is used only where ``|v| > e (1 + 2^-45)`` or
    ``e = 0``, or where ``|v| + e (1 + 2^-45)`` is below ``2^(g k)`` for a quantity of degree
    k in inputs that are all multiples of ``2^g``: its exact value is then 0
    (:func:`~harness.oracle.filters.certify_zero`). For comparison with a static bound:
    ``e_i`` has at most 7 roundings per expanded term, so ``|e^_i - e_i| <= gamma(7) sum |d_a
    A_jb A_kc|``. Assumptions: round to nearest, no underflow or overflow, guaranteed by
    admitting only cases whose nonzero inputs lie in [2^-150, 2^200] (every finite float32 input
    does); other cases, and every case the filter cannot decide, are decided by exact integer
    arithmetic (one power-of-two scale per case). Source: Shewchuk (1997) stage-A filters and
    CGAL's filtered predicates (``Filtered_predicate``); the quantities are those of pbrt 3e
    section 3.9.2 / pbrt 4e section 6.5.3 (the watertight test of Woop, Benthin and Wald 2013).
    """
    force_exact = fl.resolve_force(force_exact)
    prep = prepare(
        prec,
        {"origins": origins, "directions": directions, "p0": p0, "p1": p1, "p2": p2},
        {"tmax": tmax},
    )
    n = prep.n
    O, D = prep["origins"], prep["directions"]
    P0, P1, P2 = prep["p0"], prep["p1"], prep["p2"]
    T = prep["tmax"] if prep["tmax"] is not None else np.full(n, np.inf)
    # One (15, N) block, used through (N, 15) and (N, 3) views: coordinate columns are then
    # contiguous, which makes the filter's column arithmetic and the per-row reductions
    # several times faster than on (N, 15) row-major data.
    block = np.empty((15, n))
    for i, a in enumerate((O, D, P0, P1, P2)):
        block[3 * i : 3 * i + 3] = a.T
    rows = block.T  # (N, 15)
    O, D, P0, P1, P2 = (block[3 * i : 3 * i + 3].T for i in range(5))
    nonfinite = ~row_all(np.isfinite(rows)) | np.isnan(T) | (T == -np.inf)

    code = np.full(n, NONFINITE, dtype=np.int8)
    which = np.full(n, -1, dtype=np.int8)
    bary = np.zeros((n, 3), dtype=np.int8)
    in_plane = np.zeros(n, dtype=bool)
    in_range = np.zeros(n, dtype=bool)
    by_filter = nonfinite.copy()

    todo = ~nonfinite
    if not force_exact:
        is32 = prep.prec.name == "float32"
        # Chunks of rows keep the filter's ~150 temporaries in the CPU caches; the filter is
        # elementwise, so the chunking changes nothing but the speed.
        for start in range(0, n, _CHUNK):
            part = slice(start, start + _CHUNK)
            Tc = T[part]
            t_finite = np.where(np.isfinite(Tc), Tc, 0.0)
            cand = np.flatnonzero(todo[part] & fl.safe_rows(rows[part], t_finite, float32=is32))
            if not cand.size:
                continue
            if cand.size < Tc.size:
                o, d, p0, p1, p2 = (a[part][cand] for a in (O, D, P0, P1, P2))
                Tc = Tc[cand]
            else:
                o, d, p0, p1, p2 = (a[part] for a in (O, D, P0, P1, P2))
            ok, signs = _filter_signs(o, d, p0, p1, p2, Tc)
            if ok.all():
                got, sub = start + cand, signs
            else:
                got = start + cand[ok]
                sub = {k: v[ok] for k, v in signs.items()}
            _classify(got, sub, T[got], code, which, bary, in_plane, in_range)
            by_filter[got] = True
            todo[got] = False
    rest = np.flatnonzero(todo)
    if rest.size and not force_exact:
        # Second stage: the same signs from double-doubles, whose evaluation is often exact
        # where float64's is not (a ray exactly through an edge or a vertex off the lattice)
        Tr = T[rest]
        t_finite = np.where(np.isfinite(Tr), Tr, 0.0)
        is32 = prep.prec.name == "float32"
        with np.errstate(all="ignore"):
            safe = fl.safe_degree(rows[rest], t_finite, degree=4, float32=is32)
        cand = rest[safe]
        if cand.size:
            ok, signs = _dd_signs(O[cand], D[cand], P0[cand], P1[cand], P2[cand], T[cand])
            got = cand[ok]
            _classify(
                got,
                {k: v[ok] for k, v in signs.items()},
                T[got],
                code,
                which,
                bary,
                in_plane,
                in_range,
            )
            by_filter[got] = True
            todo[got] = False
            rest = np.flatnonzero(todo)
    if rest.size:
        signs = _exact_signs(rows[rest], T[rest])
        _classify(rest, signs, T[rest], code, which, bary, in_plane, in_range)
    return TriangleResult(
        code=code,
        which=which,
        bary_sign=bary,
        in_plane=in_plane,
        in_range=in_range,
        filter_decided=by_filter,
        nonfinite=nonfinite,
        forced_exact=force_exact,
        precision=prep.prec,
        _rows=rows,
    )


#: Rows per chunk of the filtered tier.
_CHUNK = 1 << 14


def _filter_signs(O, D, P0, P1, P2, T):
    """Filter-certified signs; returns (decided rows, dict of sign arrays)."""
    with np.errstate(all="ignore"):
        d = [fl.exact(D[:, k]) for k in range(3)]
        A = [[fl.sub(fl.exact(P[:, k]), fl.exact(O[:, k])) for k in range(3)] for P in (P0, P1, P2)]
        E1 = [fl.sub(fl.exact(P1[:, k]), fl.exact(P0[:, k])) for k in range(3)]
        E2 = [fl.sub(fl.exact(P2[:, k]), fl.exact(P0[:, k])) for k in range(3)]
        nrm = fl.cross3(E1, E2)
        den = fl.dot3(d, nrm)
        c12 = fl.cross3(A[1], A[2])
        e = [fl.dot3(d, c12), fl.dot3(d, fl.cross3(A[2], A[0])), fl.dot3(d, fl.cross3(A[0], A[1]))]
        num = fl.dot3(A[0], c12)
        finite_t = np.isfinite(T)
        t0 = np.where(finite_t, T, 0.0)
        q = fl.sub(fl.mul(fl.exact(t0), den), num)
        # Exact zeros (lattice geometry: a ray through an edge or a vertex, a plane through
        # the origin) are below the filter's bound; they are certified by the inputs' grid:
        # every input is a multiple of 2^g, so a quantity of degree k is a multiple of
        # 2^(g k) and one smaller than that in magnitude is 0.
        g = fl.grid_exponent(O, D, P0, P1, P2, t0)
        z2, z3 = fl.zero_threshold(g, 2, 2), fl.zero_threshold(g, 3, 3)
        nrm = [fl.certify_zero(c, z2) for c in nrm]
        den, num = fl.certify_zero(den, z3), fl.certify_zero(num, z3)
        e = [fl.certify_zero(x, z3) for x in e]
        q = fl.certify_zero(q, fl.zero_threshold(g, 3, 4))

        # Per-component flags combined column by column (numpy's reductions over a length-3
        # axis are slow): nondeg = any(decided & sign != 0), deg = all(decided & sign == 0).
        nondeg = deg = None
        for c in nrm:
            dec, nz = fl.decided(c), c[0] != 0  # sign(v) != 0 iff v != 0
            part_nondeg, part_deg = dec & nz, dec & ~nz
            nondeg = part_nondeg if nondeg is None else nondeg | part_nondeg
            deg = part_deg if deg is None else deg & part_deg
        den_dec, den_s = fl.decided(den), fl.sign(den)
        num_dec, num_s = fl.decided(num), fl.sign(num)
        e_dec = fl.decided(e[0]) & fl.decided(e[1]) & fl.decided(e[2])
        e_s = np.stack([fl.sign(x) for x in e], axis=1)
        q_dec, q_s = fl.decided(q) | ~finite_t, fl.sign(q)
    crossing_ok = e_dec & q_dec
    ok = deg | (nondeg & den_dec & num_dec & ((den_s == 0) | crossing_ok))
    t_le_tmax = ~finite_t | (q_s * den_s >= 0)
    return ok, {"deg": deg, "den": den_s, "e": e_s, "num": num_s, "t_le_tmax": t_le_tmax}


def _dd_signs(O, D, P0, P1, P2, T):
    """The signs of :func:`_filter_signs` from double-doubles (second stage); returns
    (decided rows, dict of sign arrays) in the same form.

    Error bound: every quantity is a :class:`~harness.oracle.filters.DD` with its running
    bound (differences exact, then each product and sum's bound); a sign is used where
    :meth:`~harness.oracle.filters.DD.sign` decides it or certifies 0 below the inputs'
    grid (degree 2 for n, 3 for det, e_i and num, 3 to 4 for ``tmax det - num``). The caller
    checks :func:`~harness.oracle.filters.safe_degree` (degree 4).
    """
    with np.errstate(all="ignore"):
        finite_t = np.isfinite(T)
        t0 = np.where(finite_t, T, 0.0)
        A = _offsets_dd(O, P0, P1, P2)
        E1 = [fl.DD(P1[:, k]) - P0[:, k] for k in range(3)]
        E2 = [fl.DD(P2[:, k]) - P0[:, k] for k in range(3)]
        nrm = _cross_dd(E1, E2)
        den = nrm[0] * D[:, 0] + nrm[1] * D[:, 1] + nrm[2] * D[:, 2]
        c12 = _cross_dd(A[1], A[2])
        num = _dot_dd(A[0], c12)
        d = [D[:, k] for k in range(3)]
        e = [_dot_dd(c, d) for c in (c12, _cross_dd(A[2], A[0]), _cross_dd(A[0], A[1]))]
        q = den * t0 - num
        g = fl.grid_exponent(O, D, P0, P1, P2, t0)
        z2, z3 = fl.zero_threshold(g, 2, 2), fl.zero_threshold(g, 3, 3)
        n_s = [c.sign(z2) for c in nrm]
        nondeg = (n_s[0][1] & (n_s[0][0] != 0)) | (n_s[1][1] & (n_s[1][0] != 0))
        nondeg |= n_s[2][1] & (n_s[2][0] != 0)
        deg = n_s[0][1] & n_s[1][1] & n_s[2][1]
        deg &= (n_s[0][0] == 0) & (n_s[1][0] == 0) & (n_s[2][0] == 0)
        den_s, den_dec = den.sign(z3)
        num_s, num_dec = num.sign(z3)
        e_sd = [x.sign(z3) for x in e]
        e_dec = e_sd[0][1] & e_sd[1][1] & e_sd[2][1]
        e_s = np.stack([x[0] for x in e_sd], axis=1)
        q_s, q_dec = q.sign(fl.zero_threshold(g, 3, 4))
        q_dec = q_dec | ~finite_t
    crossing_ok = e_dec & q_dec
    ok = deg | (nondeg & den_dec & num_dec & ((den_s == 0) | crossing_ok))
    t_le_tmax = ~finite_t | (q_s * den_s >= 0)
    return ok, {"deg": deg, "den": den_s, "e": e_s, "num": num_s, "t_le_tmax": t_le_tmax}


def _exact_core(rows: np.ndarray) -> dict[str, Any]:
    """Exact integer n, det, e_i and numerator of t for finite rows (N, 15) (common scale)."""
    return exact_core_ints(scaled_ints(rows))


def exact_core_ints(I: np.ndarray) -> dict[str, Any]:
    """The exact quantities of the module for rows of integers (object array (N, 15): o, d,
    p0, p1, p2 at one scale per row, as :func:`~harness.oracle.exact.scaled_ints` gives):
    the normal ``n`` (N, 3), ``den``, the edge functions ``e`` (N, 3) and ``num`` of
    ``t = num / den``, all exact integers (object arrays)."""
    o, d = I[:, 0:3], I[:, 3:6]
    P = [I[:, 6:9], I[:, 9:12], I[:, 12:15]]
    A = [p - o for p in P]

    def cross(a, b):
        return np.stack(
            [
                a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1],
                a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2],
                a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0],
            ],
            axis=1,
        )

    def dot(a, b):
        return a[:, 0] * b[:, 0] + a[:, 1] * b[:, 1] + a[:, 2] * b[:, 2]

    nrm = cross(P[1] - P[0], P[2] - P[0])
    c12 = cross(A[1], A[2])
    e = np.stack([dot(d, c12), dot(d, cross(A[2], A[0])), dot(d, cross(A[0], A[1]))], axis=1)
    return {"n": nrm, "den": dot(d, nrm), "e": e, "num": dot(A[0], c12)}


def _exact_signs(rows: np.ndarray, T: np.ndarray):
    parts = _exact_core(rows)
    deg = row_all(sign_of(parts["n"]) == 0)
    den_s = sign_of(parts["den"])
    num_s = sign_of(parts["num"])
    e_s = sign_of(parts["e"])
    t_le_tmax = ~np.isfinite(T)
    check = np.flatnonzero((den_s != 0) & ~deg & np.isfinite(T))
    for i in check.tolist():
        t_le_tmax[i] = mpq(int(parts["num"][i]), int(parts["den"][i])) <= mpq(float(T[i]))
    return {"deg": deg, "den": den_s, "e": e_s, "num": num_s, "t_le_tmax": t_le_tmax}


def _classify(idx, s, T, code, which, bary, in_plane, in_range):
    """Write the classification of rows ``idx`` from their exact signs ``s``.

    Column by column on int8 flags (numpy's reductions over a length-3 axis are slow):
    with ``z_i = [b_i == 0]`` the kind of a crossing without a negative b_i is
    ``INTERIOR + z_0 + z_1 + z_2`` (not all three b_i are 0: their sum has the sign of
    det != 0); the edge is the zero one, ``z_1 + 2 z_2``, the vertex the nonzero one,
    ``(1 - z_1) + 2 (1 - z_2)``.
    """
    deg = s["deg"]
    par = ~deg & (s["den"] == 0)
    cross = ~deg & ~par
    b = (s["e"] * s["den"][:, None]).astype(np.int8)
    b[~cross] = 0
    cols = [np.ascontiguousarray(b[:, i]) for i in range(3)]
    neg = (cols[0] < 0) | (cols[1] < 0) | (cols[2] < 0)
    z0, z1, z2 = ((x == 0).view(np.int8) for x in cols)
    zeros = z0 + z1 + z2
    ok = (cross & ~neg).view(np.int8)
    c = ok * (INTERIOR + zeros) + par.view(np.int8) * PARALLEL + deg.view(np.int8) * DEGENERATE
    c = c.astype(np.int8)
    is_edge = (c == EDGE).view(np.int8)
    is_vertex = (c == VERTEX).view(np.int8)
    w = is_edge * (z1 + 2 * z2 + 1) + is_vertex * ((1 - z1) + 2 * (1 - z2) + 1) - 1
    w = w.astype(np.int8)
    code[idx] = c
    which[idx] = w
    bary[idx] = b
    in_plane[idx] = par & (s["num"] == 0)
    in_range[idx] = cross & (s["num"] * s["den"] > 0) & s["t_le_tmax"]


def _cross_dd(a, b):
    return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]


def _dot_dd(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def plane_crossing_dd(O, D, P0, P1, P2) -> tuple[fl.DD, fl.DD]:
    """``num`` and ``den`` of the exact ``t = num / den`` as double-doubles with running bounds.

    ``num = A_0 . (A_1 x A_2)`` with ``A_i = p_i - o`` and ``den = d . ((p1 - p0) x (p2 -
    p0))`` (the module's quantities; their quotient is :attr:`TriangleResult.t`), from (N, 3)
    float64 arrays holding the exact inputs.

    Error bound
    -----------
    Each ``A_i`` and edge is an exact :func:`~harness.oracle.filters.two_sum`; every product
    and sum after it carries the :class:`~harness.oracle.filters.DD` bound (about ``3 u^2``
    relative per operation, u = 2^-53, on the magnitudes of its operands), so ``|num^ - num|
    <= err`` with err of order ``30 u^2 sum |A_0a A_1b A_2c|``, and likewise for den.
    Assumptions: those of :class:`~harness.oracle.filters.DD` for an expression of degree 3
    (:func:`~harness.oracle.filters.safe_degree`); callers check them and send other rows
    to the exact tier.
    """
    num, den, _ = plane_parts_dd(O, D, P0, P1, P2, edges=False)
    return num, den


def _offsets_dd(O, P0, P1, P2):
    return [[fl.DD(P[:, k]) - O[:, k] for k in range(3)] for P in (P0, P1, P2)]


def _den_dd(D, P0, P1, P2):
    E1 = [fl.DD(P1[:, k]) - P0[:, k] for k in range(3)]
    E2 = [fl.DD(P2[:, k]) - P0[:, k] for k in range(3)]
    nrm = _cross_dd(E1, E2)
    return nrm[0] * D[:, 0] + nrm[1] * D[:, 1] + nrm[2] * D[:, 2]


def plane_parts_dd(O, D, P0, P1, P2, *, edges: bool = True):
    """``num``, ``den`` and (with ``edges``, else None) the edge functions ``e_i = d . (A_j x
    A_k)`` (a list of 3) as double-doubles with running bounds, from (N, 3) float64 arrays
    holding the exact inputs (``e_0 + e_1 + e_2 = den`` exactly; ``t = num / den``, the
    barycentrics are ``e_i / den``).

    Error bound
    -----------
    As :func:`plane_crossing_dd`: exact differences, then the :class:`~harness.oracle.
    filters.DD` bound of each product and sum (degree 3; assumptions checked by
    :func:`~harness.oracle.filters.safe_degree`).
    """
    A = _offsets_dd(O, P0, P1, P2)
    c12 = _cross_dd(A[1], A[2])
    num = _dot_dd(A[0], c12)
    den = _den_dd(D, P0, P1, P2)
    if not edges:
        return num, den, None
    d = [D[:, k] for k in range(3)]

    def along_d(c):
        return c[0] * d[0] + c[1] * d[1] + c[2] * d[2]

    e = [along_d(c12), along_d(_cross_dd(A[2], A[0])), along_d(_cross_dd(A[0], A[1]))]
    return num, den, e
