"""The tolerances of the intersector-level properties, measured against the case.

docs/design.md section 5 defines them (documented on :class:`Tolerances`): the *lateral* one
in float32 ulps of the case's coordinate magnitude (:func:`magnitude`), measured in the plane
perpendicular to the ray by the exact :func:`edge_margins`; the one on *t* against the
problem's :func:`conditioning`.

Exactness: every verdict compares exact rationals (``gmpy2.mpq``): the oracle's exact t and
edge functions against the float inputs as given, and against each tolerance converted
exactly from its float64 value. Tolerances themselves are *defined* as the float64 evaluation
of their formulas, so that comparison is exact too. Metrics (ulps, ratios) are float64
readings of exact quantities and never decide anything.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from gmpy2 import mpq

from harness.oracle import filters as fl
from harness.oracle.exact import scaled_ints_and_scale
from harness.oracle.triangle import Readings, plane_parts_dd
from robustray.precision import Precision

__all__ = [
    "Margins",
    "Tolerances",
    "conditioning",
    "edge_margins",
    "interior_margins",
    "magnitude",
    "ulp32",
]


# ---- tolerances ----------------------------------------------------------------------------


def ulp32(x: np.ndarray) -> np.ndarray:
    """float64 array: the float32 spacing at |x| (x rounded to float32 first)."""
    with np.errstate(all="ignore"):
        a = np.abs(np.asarray(x, np.float64)).astype(np.float32)
    return np.spacing(a).astype(np.float64)


def magnitude(O: np.ndarray, p0: np.ndarray, p1: np.ndarray, p2: np.ndarray) -> np.ndarray:
    """The case's coordinate magnitude: max |component| of the origin and the face's vertices."""
    with np.errstate(all="ignore"):
        stack = np.stack([np.abs(a.astype(np.float64)) for a in (O, p0, p1, p2)], axis=1)
    return stack.reshape(stack.shape[0], -1).max(axis=1)


def conditioning(O, D, p0, p1, p2, t, b) -> np.ndarray:
    """How far the exact t moves when every input moves by one float32 ulp (first order).

    With n = (p1 - p0) x (p2 - p0), t = n . (p0 - o) / (n . d) and the hit point
    P = b0 p0 + b1 p1 + b2 p2, perturbing o by delta_o, d by delta_d and vertex p_i by
    delta_i moves t by (n . (sum_i b_i delta_i - delta_o - t delta_d)) / (n . d) to first
    order (the plane moves by the barycentric mix of its vertices' moves). Taking every
    component's perturbation to be one ulp of that component, in the worst sign:

        cond = sum_k |n_k| (ulp(o_k) + |t| ulp(d_k) + sum_i |b_i| ulp(p_ik)) / |n . d|.

    Evaluated in float64 from the float32 inputs, ``t`` and ``b`` (N, 3) the float64
    roundings of the exact values: a definition of the scale, not a bound. Grazing rays
    (n . d -> 0) and far scenes (large ulps) have a large conditioning; that is what makes
    every float32 method's t error large there without being a defect (docs/design.md section 5).
    """
    with np.errstate(all="ignore"):
        a0, a1, a2 = (p.astype(np.float64) for p in (p0, p1, p2))
        n = np.cross(a1 - a0, a2 - a0)
        d64 = D.astype(np.float64)
        den = np.abs(np.sum(n * d64, axis=1))
        shift = ulp32(O) + np.abs(t)[:, None] * ulp32(D)
        for i, p in enumerate((p0, p1, p2)):
            shift = shift + np.abs(b[:, i])[:, None] * ulp32(p)
        return np.sum(np.abs(n) * shift, axis=1) / den


@dataclass(frozen=True)
class Tolerances:
    """The tolerances the intersector properties share (docs/design.md section 5).

    Attributes
    ----------
    lateral_ulps : float
        How far (in the plane perpendicular to the ray) a reported hit may lie outside its
        triangle, and how far inside a crossing must lie to count as a must-hit interior
        crossing, in float32 ulps of the case's coordinate magnitude M = max |component| of
        the origin and the face's vertices. Default 8: every float32 method loses the exact
        position of the origin and the vertices to about half an ulp of M when it forms
        p - o, and pbrt's and Moller-Trumbore's edge tests add a few more roundings of that
        size; a method that is off by more (an epsilon of 1e-6 in barycentric units on a
        large triangle, a float16 step) fails.
    t_cond : float
        Multiples of :func:`conditioning` a reported t may be off (default 32).
    t_ulps : float
        Plus this many float32 ulps of the exact t (default 4): the rounding of the result
        itself, which the first-order conditioning does not include.
    """

    lateral_ulps: float = 8.0
    t_cond: float = 32.0
    t_ulps: float = 4.0

    def lateral(self, M: np.ndarray) -> np.ndarray:
        """float64 absolute lateral tolerance per row."""
        return self.lateral_ulps * ulp32(M)

    def t_tolerance(self, cond: np.ndarray, t64: np.ndarray) -> np.ndarray:
        """float64 absolute tolerance on t per row (NaN conditioning reads as +inf)."""
        with np.errstate(all="ignore"):
            tol = self.t_cond * cond + self.t_ulps * ulp32(t64)
        return np.where(np.isnan(tol), np.inf, tol)

    def to_json(self) -> dict[str, float]:
        """The tolerances as a counterexample records them."""
        return {"lateral_ulps": self.lateral_ulps, "t_cond": self.t_cond, "t_ulps": self.t_ulps}


# ---- exact edge margins --------------------------------------------------------------------


def _scaled_float(x: int, k: int) -> float:
    """The float64 nearest to ``x 2^k`` (ties to even), as ``float`` of the exact rational
    gives it: ``float(x)`` rounds correctly and scaling by ``2^k`` is exact while the result
    stays normal; elsewhere the rational is rounded itself."""
    b = abs(x).bit_length()
    if b == 0:
        return 0.0
    if b <= 1023 and b + k <= 1023 and b - 1 + k >= -1021:
        return math.ldexp(float(x), k)
    return float(mpq(x) * mpq(2) ** k)


def _sub(a, b):
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])


def _cross(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def _dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


@dataclass
class Margins:
    """Exact position of each row's ray line relative to one face (see :func:`edge_margins`).

    ``outside`` / ``inside``: the line passes more than ``tol`` outside / inside the face's
    projection along the ray (decided exactly); ``parallel_far``: the ray is parallel to the
    face's plane at a distance above ``tol``; ``distance``: float64 reading of the largest
    signed outside distance (negative inside), ``nan`` where not defined.
    """

    outside: np.ndarray
    inside: np.ndarray
    parallel_far: np.ndarray
    degenerate: np.ndarray
    distance: np.ndarray
    t: np.ndarray = field(default_factory=lambda: np.empty(0, object))
    b: np.ndarray = field(default_factory=lambda: np.empty((0, 3)))


def edge_margins(O, D, p0, p1, p2, tol: np.ndarray) -> Margins:
    """Exact signed distances from each ray's line to the edges of its face, against ``tol``.

    In the plane perpendicular to the ray, the distance from the ray's line to the line of
    edge i (joining p_j, p_k) is ``e_i / |d x (p_k - p_j)|`` with the edge function
    ``e_i = d . ((p_j - o) x (p_k - o))`` (pbrt 4e section 6.5.3; harness.oracle.triangle).
    Signed by d . n so that inside is positive, the line passes more than ``tol`` outside if
    some edge's signed distance is below ``-tol`` (a lower bound on the true distance to the
    region, so this never flags a point that is within ``tol``), and more than ``tol`` inside
    if every edge's is above ``tol``. Compared as ``e_i^2 > tol^2 |d x E_i|^2`` in exact
    integers (callers pass the few rows they need).
    """
    n = O.shape[0]
    out = np.zeros(n, bool)
    ins = np.zeros(n, bool)
    par = np.zeros(n, bool)
    deg = np.zeros(n, bool)
    dist = np.full(n, np.nan)
    ts = np.full(n, None, dtype=object)
    bs = np.full((n, 3), np.nan)
    if not n:
        return Margins(out, ins, par, deg, dist, ts, bs)
    # Each row's coordinates and tolerance as integers at one scale 2^S (the comparisons are
    # homogeneous of one degree on both sides, t and the barycentrics ratios of equal
    # degrees, so the scale cancels but in the float readings, which scale back exactly);
    # every quantity of every row is computed first, in object arrays of Python ints, and
    # the rows then branch on them.
    finite_tol = np.isfinite(tol)
    cols = [np.asarray(x, dtype=np.float64) for x in (O, D, p0, p1, p2)]
    J, S = scaled_ints_and_scale(
        np.concatenate([*cols, np.where(finite_tol, tol, 0.0)[:, None]], axis=1)
    )
    o, d, *p = ((J[:, 3 * i], J[:, 3 * i + 1], J[:, 3 * i + 2]) for i in range(5))
    nrm = _cross(_sub(p[1], p[0]), _sub(p[2], p[0]))
    n2 = _dot(nrm, nrm)
    den = _dot(d, nrm)
    A = [_sub(pi, o) for pi in p]
    num = _dot(A[0], _cross(A[1], A[2]))
    edges = ((1, 2), (2, 0), (0, 1))
    e_raw = [_dot(d, _cross(A[j], A[k])) for j, k in edges]
    L2s = []
    for j, k in edges:
        L = _cross(d, _sub(p[k], p[j]))
        L2s.append(_dot(L, L))
    for r, s_r in enumerate(S.tolist()):
        tq = J[r, 15] if finite_tol[r] else None
        if nrm[0][r] == 0 and nrm[1][r] == 0 and nrm[2][r] == 0:
            deg[r] = True
            continue
        den_r, num_r = den[r], num[r]
        if den_r == 0:
            n2_r = n2[r]
            par[r] = num_r != 0 and (tq is None or num_r * num_r > tq * tq * n2_r)
            dist[r] = abs(_scaled_float(num_r, 3 * s_r)) / math.sqrt(_scaled_float(n2_r, 4 * s_r))
            continue
        ts[r] = mpq(num_r, den_r)
        sgn = 1 if den_r > 0 else -1
        signed = []
        es = []
        is_out = False
        all_in = True
        for i in range(3):
            e = sgn * e_raw[i][r]
            es.append(e)
            L2 = L2s[i][r]
            if L2 == 0:
                all_in = False  # the edge projects to a point: no margin to speak of
                continue
            beyond = tq is None or e * e > tq * tq * L2
            is_out |= e < 0 and beyond
            all_in &= e > 0 and beyond
            signed.append(-_scaled_float(e, 3 * s_r) / math.sqrt(_scaled_float(L2, 4 * s_r)))
        bs[r] = [float(mpq(e, sgn * den_r)) for e in es]
        out[r] = is_out
        ins[r] = all_in
        dist[r] = max(signed) if signed else np.nan
    return Margins(out, ins, par, deg, dist, ts, bs)


def interior_margins(O, D, p0, p1, p2, tol: np.ndarray, prec: Precision):
    """:func:`edge_margins`' ``inside`` and ``distance`` for rows whose ray line crosses the
    interior of its face, through a double-double filter (the exact function decides the
    rest): ``(inside, distance)``, identical to ``edge_margins(...)``'s.

    With ``s = sign(det)``, edge i's exact edge function ``e_i`` (:func:`~harness.oracle.
    triangle.plane_parts_dd`) and ``L_i = d x (p_k - p_j)``: the line is more than ``tol``
    inside iff every ``s e_i > 0``, ``|L_i|^2 > 0`` and ``e_i^2 - tol^2 |L_i|^2 > 0`` (no
    tol condition where tol is not finite); ``distance`` is the largest ``-fl(s e_i) /
    sqrt(fl(|L_i|^2))`` over the edges with ``|L_i| > 0``, from the correctly rounded
    readings.

    Error bound
    -----------
    Every quantity is a :class:`~harness.oracle.filters.DD` with its running bound
    (differences of inputs exact, then the bound of each product and sum); a sign is used
    where :meth:`~harness.oracle.filters.DD.sign` decides it (or certifies 0 below the grid
    of the inputs and tol, :func:`~harness.oracle.filters.zero_threshold`), a reading where
    :func:`~harness.oracle.filters.round_quotient` certifies its rounding. Assumptions: the
    DD arithmetic's for degree 6 in the inputs and tol (:func:`~harness.oracle.filters.
    safe_degree`, checked per row). Rows with any quantity undecided, a non-positive edge
    function, or under :func:`~harness.oracle.filters.force_exact` go to
    :func:`edge_margins`. The question is recorded as a :class:`~harness.oracle.triangle.
    Readings` (oracle.filter_failed).
    """
    n = O.shape[0]
    inside = np.zeros(n, bool)
    dist = np.full(n, np.nan)
    decided = np.zeros(n, bool)
    W = [np.asarray(a, np.float64) for a in (O, D, p0, p1, p2)]
    tol = np.asarray(tol, np.float64)
    forced = fl.resolve_force(None)
    if not forced and n:
        finite_tol = np.isfinite(tol)
        tq = np.where(finite_tol, tol, 0.0)
        with np.errstate(all="ignore"):
            ok = np.isfinite(np.concatenate(W, axis=1)).all(axis=1)
            ok &= fl.safe_degree(*W, degree=6, float32=prec.name == "float32")
            ok &= fl.safe_degree(tq, degree=6, float32=False)
        idx = np.flatnonzero(ok)
        if idx.size:
            w = [a[idx] for a in W]
            with np.errstate(all="ignore"):
                dec, ins, dd = _interior_margins_dd(w, tq[idx], finite_tol[idx])
            inside[idx[dec]] = ins[dec]
            dist[idx[dec]] = dd[dec]
            decided[idx[dec]] = True
    rest = np.flatnonzero(~decided)
    if rest.size:
        mg = edge_margins(*(a[rest] for a in W), tol[rest])
        inside[rest], dist[rest] = mg.inside, mg.distance
    Readings.record(dist, decided, np.ones(n, bool), forced)
    return inside, dist


def _interior_margins_dd(w, tq, finite_tol):
    """The filtered tier of :func:`interior_margins` on rows ``w`` (o, d, p0, p1, p2 float64
    (m, 3) arrays): (decided, inside, distance)."""
    o, d, P = w[0], w[1], w[2:]
    m = o.shape[0]
    _, den, e = plane_parts_dd(*w)
    s_den, ok = den.sign()
    ok &= s_den != 0
    g = fl.grid_exponent(*w, tq)
    zero4, zero6 = fl.zero_threshold(g, 4, 4), fl.zero_threshold(g, 6, 6)
    one = fl.DD(np.ones(m))
    tq2 = fl.DD(*fl.two_prod(tq, tq))
    inside = np.ones(m, bool)
    signed = np.full((m, 3), -np.inf)
    for i, (j, k) in enumerate(((1, 2), (2, 0), (0, 1))):
        ei = e[i].times_sign(s_den)
        s_e, dec = ei.sign()
        ok &= dec & (s_e > 0)
        E = [fl.DD(P[k][:, c]) - P[j][:, c] for c in range(3)]
        L = [E[2] * d[:, 1] - E[1] * d[:, 2], E[0] * d[:, 2] - E[2] * d[:, 0]]
        L.append(E[1] * d[:, 0] - E[0] * d[:, 1])
        L2 = L[0] * L[0] + L[1] * L[1] + L[2] * L[2]
        s_l, dec = L2.sign(zero4)
        ok &= dec
        s_b, dec = (ei * ei - L2 * tq2).sign(zero6)
        beyond = ~finite_tol | (s_b > 0)
        ok &= dec | ~finite_tol
        r_e, dec = fl.round_quotient(ei, one)
        ok &= dec
        r_l, dec = fl.round_quotient(L2, one, zero4)
        ok &= dec | (s_l == 0)
        edge = s_l != 0
        inside &= edge & beyond
        signed[:, i] = np.where(edge, -r_e / np.sqrt(np.where(edge, r_l, 1.0)), -np.inf)
    dist = signed.max(axis=1)
    dist[dist == -np.inf] = np.nan
    return ok, inside, dist
