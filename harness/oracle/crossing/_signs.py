"""The polynomials of the crossing certificates and the exact decision of their signs.

Each predicate is written once, as a function of coordinate columns, and evaluated twice:
on :class:`_Bounded` filter values (float64 with a rigorous running error bound,
:mod:`harness.oracle.filters`) and, for the rows the filter cannot decide, on exact integers
(one power-of-two scale per row, :func:`~harness.oracle.exact.scaled_ints`). The symbolic
perturbation behind the ``lexsign`` of a vector is described in :mod:`harness.oracle.crossing`.
"""

from __future__ import annotations

import numpy as np
from gmpy2 import mpq

from .. import filters as fl
from ..exact import scaled_ints, sign_of

__all__ = [
    "R0",
    "all_decided",
    "decide_signs",
    "face_need",
    "fan_terms",
    "mesh_need",
    "mesh_terms",
    "on_line",
    "range_terms",
    "side_terms",
]

#: The unperturbed part R of the symbolic directions r = R + eps e_x + eps^2 e_y + eps^3 e_z
#: (:mod:`harness.oracle.crossing`). Any vector gives exact answers; three unrelated primes
#: make exact zeros of R . x (which send a case to the exact tier) rare for lattice and
#: axis-aligned geometry, where (1, 0, 0) would meet them constantly.
R0 = np.array([1009.0, 1451.0, 1901.0])


# ---- polynomials, written once for the filter and the exact tier ----------------------------


class _Bounded:
    """A filter value ``(v, e)`` of :mod:`harness.oracle.filters` with operators, so that one
    expression serves the filter (these) and the exact tier (Python ints in object arrays)."""

    __slots__ = ("x",)

    def __init__(self, x):
        self.x = x

    def __add__(self, other):
        return _Bounded(fl.add(self.x, other.x))

    def __sub__(self, other):
        return _Bounded(fl.sub(self.x, other.x))

    def __mul__(self, other):
        return _Bounded(fl.mul(self.x, other.x))


def _sub3(a, b):
    return [a[0] - b[0], a[1] - b[1], a[2] - b[2]]


def _cross(a, b):
    return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]


def _dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _perturbed(x, r0):
    """The coefficients of ``r . x`` for the symbolic direction ``r = r0 + eps e_x + eps^2 e_y
    + eps^3 e_z``: its sign is that of the first nonzero one (:func:`decide_signs` lists)."""
    return [_dot(r0, x), x[0], x[1], x[2]]


def _face_terms(c, spokes: bool):
    """Columns d, V, A, B (12) of a face (V, A, B), then R (3, with ``spokes``):
    n = (A - V) x (B - V), the sign of d . n and, with ``spokes``, the signs of r . (d x (A - V))
    and r . (d x (B - V)) for the symbolic direction r around R (:func:`_perturbed`)."""
    d, v, a, b = c[0:3], c[3:6], c[6:9], c[9:12]
    va, vb = _sub3(a, v), _sub3(b, v)
    nrm = _cross(va, vb)
    out = {"n0": nrm[0], "n1": nrm[1], "n2": nrm[2], "det": _dot(d, nrm)}
    if spokes:
        r0 = c[12:15]
        out["sa"] = _perturbed(_cross(d, va), r0)
        out["sb"] = _perturbed(_cross(d, vb), r0)
    return out


def fan_terms(c):
    return _face_terms(c, True)


def side_terms(c):
    return _face_terms(c, False)


def face_need(dec, s):
    nonzero = None
    zero = None
    for k in ("n0", "n1", "n2"):
        nz, z = dec[k] & (s[k] != 0), dec[k] & (s[k] == 0)
        nonzero = nz if nonzero is None else nonzero | nz
        zero = z if zero is None else zero & z
    ok = nonzero & dec["det"]
    for k in ("sa", "sb"):
        if k in dec:
            ok &= dec[k]
    return ok | zero


def range_terms(c):
    """Columns o, d, p0, p1, p2 (15): signs of n . (p0 - o) (t's numerator) and d . n."""
    o, d = c[0:3], c[3:6]
    p = [c[6:9], c[9:12], c[12:15]]
    nrm = _cross(_sub3(p[1], p[0]), _sub3(p[2], p[0]))
    return {"num": _dot(nrm, _sub3(p[0], o)), "det": _dot(d, nrm)}


def mesh_terms(c):
    """Columns o, p0, p1, p2, R (15): the face quantities of the symbolic ray from o in the
    direction r around R (:mod:`harness.oracle.crossing`) and ``c_i . n`` for the
    origin-on-face test."""
    o, r0 = c[0:3], c[12:15]
    p = [c[3:6], c[6:9], c[9:12]]
    A = [_sub3(q, o) for q in p]
    cs = [_cross(A[1], A[2]), _cross(A[2], A[0]), _cross(A[0], A[1])]
    nrm = _cross(_sub3(p[1], p[0]), _sub3(p[2], p[0]))
    out = {"n": _perturbed(nrm, r0), "vol": _dot(A[0], cs[0])}
    for i in range(3):
        out[f"c{i}"] = _perturbed(cs[i], r0)
        out[f"q{i}"] = _dot(cs[i], nrm)
    return out


def mesh_need(dec, s):
    cs = dec["c0"] & dec["c1"] & dec["c2"]
    qs = dec["q0"] & dec["q1"] & dec["q2"]
    vol = dec["vol"] & np.where(s["vol"] != 0, cs, qs)
    return dec["n"] & ((s["n"] == 0) | vol)


def all_decided(dec, s):
    ok = None
    for v in dec.values():
        ok = v if ok is None else ok & v
    return ok


def _lexsign_filter(vec):
    """(decided, sign) of the first nonzero entry of a list of filter values.

    Decided where the entries before the first certainly nonzero one are certainly zero (a
    zero is certain only with a zero error bound, i.e. computed exactly).
    """
    decided = np.zeros(vec[0].x[0].shape, bool)
    sign = np.zeros(decided.shape, np.int8)
    zeros = np.ones(decided.shape, bool)  # every entry so far certainly zero
    for x in vec:
        dec, nz = fl.decided(x.x), x.x[0] != 0
        first = zeros & dec & nz
        decided |= first
        sign = np.where(first, fl.sign(x.x), sign)
        zeros &= dec & ~nz
    return decided | zeros, sign


def _lexsign_exact(vec):
    sign = np.zeros(np.shape(vec[0]), np.int8)
    for x in reversed(vec):
        s = sign_of(x)
        sign = np.where(s != 0, s, sign)
    return sign.astype(np.int8)


def decide_signs(terms, need, rows: np.ndarray, is32: bool, force_exact: bool):
    """Exact signs of the outputs of ``terms`` for each row of ``rows`` (M, K) float64.

    An output that is a 3-list gets its lexicographic sign (first nonzero component). The
    filter decides the rows where ``need(decided, signs)`` holds; the others, and rows outside
    the filter's safe range, are evaluated with exact integers. Returns (signs dict, decided
    by the filter (M,) bool).
    """
    m = rows.shape[0]
    signs: dict[str, np.ndarray] = {}
    by_filter = np.zeros(m, bool)
    if m and not force_exact:
        cand = np.flatnonzero(fl.safe_rows(rows, float32=is32))
        if cand.size:
            r = rows[cand] if cand.size < m else rows
            with np.errstate(all="ignore"):
                cols = [
                    _Bounded(fl.exact(np.ascontiguousarray(r[:, k]))) for k in range(r.shape[1])
                ]
                res = terms(cols)
                dec, sg = {}, {}
                for name, val in res.items():
                    if isinstance(val, list):
                        dec[name], sg[name] = _lexsign_filter(val)
                    else:
                        dec[name], sg[name] = fl.decided(val.x), fl.sign(val.x)
            ok = need(dec, sg)
            got = cand[ok]
            by_filter[got] = True
            for name, v in sg.items():
                signs[name] = np.zeros(m, np.int8)
                signs[name][got] = v[ok]
    rest = np.flatnonzero(~by_filter)
    if rest.size:
        I = scaled_ints(rows[rest])
        res = terms([I[:, k] for k in range(I.shape[1])])
        for name, val in res.items():
            if name not in signs:
                signs[name] = np.zeros(m, np.int8)
            signs[name][rest] = _lexsign_exact(val) if isinstance(val, list) else sign_of(val)
    if not m:
        for name in terms([np.zeros(0, object)] * rows.shape[1]):
            signs[name] = np.zeros(0, np.int8)
    return signs, by_filter


# ---- the predicates ---------------------------------------------------------------------------


def on_line(O, D, W, T, is32: bool, force_exact: bool):
    """For points W and rays (O, D, T), rows (M, 3): whether W lies on the line o + t d, and
    for those, the sign of t and whether t <= tmax (exact rationals).

    The running-bound filter proves "off the line" (a component of (W - o) x d certainly
    nonzero), but never "on the line": an exact zero computed with roundings has a positive
    bound. The rows it leaves are tried with the oracle's own error-free transformations
    (:func:`harness.oracle.filters.two_sum`, Knuth; :func:`~harness.oracle.filters.two_prod`,
    Dekker, exact on these rows): where the rounding errors of a = W - o, of each product
    a_i d_j and of each difference in a x d and in a . d are all exactly 0, the float64
    values are the exact ones, so a x d = 0 and the sign of t = (a . d) / (d . d) are exact
    (in the filter's safe range no product's error term underflows: the inputs are multiples
    of 2^-202 and at most 2^200). The comparison t <= tmax of such rows with a finite tmax,
    and every other row, are decided with exact integers: t is a ratio of degree-2
    polynomials (the row's scale cancels). Returns (on_line, t_sign, t_le_tmax, decided
    without exact arithmetic).
    """
    m = O.shape[0]
    rows = np.concatenate([O, D, W], axis=1)
    on = np.zeros(m, bool)
    t_sign = np.zeros(m, np.int8)
    le = np.zeros(m, bool)
    by_filter = np.zeros(m, bool)
    if m and not force_exact:
        cand = np.flatnonzero(fl.safe_rows(rows, float32=is32))
        if cand.size:
            r = rows[cand]
            with np.errstate(all="ignore"):
                ob, db, wb = (
                    [_Bounded(fl.exact(np.ascontiguousarray(r[:, 3 * g + k]))) for k in range(3)]
                    for g in range(3)
                )
                off = np.zeros(cand.size, bool)
                for x in _cross(_sub3(wb, ob), db):
                    off |= fl.decided(x.x) & (x.x[0] != 0)
            by_filter[cand[off]] = True
            left = cand[~off]
            if left.size:
                ok, is_on, ts = _on_line_error_free(rows[left])
                ok &= ~(is_on & (ts > 0) & np.isfinite(T[left]))
                got = left[ok]
                by_filter[got] = True
                on[got], t_sign[got], le[got] = is_on[ok], ts[ok], is_on[ok] & (ts[ok] > 0)
    rest = np.flatnonzero(~by_filter)
    if rest.size:
        I = scaled_ints(rows[rest])
        o, d, w = ([I[:, 3 * g + k] for k in range(3)] for g in range(3))
        a = _sub3(w, o)
        c = _cross(a, d)
        is_on = (sign_of(c[0]) == 0) & (sign_of(c[1]) == 0) & (sign_of(c[2]) == 0)
        idx = np.flatnonzero(is_on)
        if idx.size:
            num = _dot([x[idx] for x in a], [x[idx] for x in d])
            den = _dot([x[idx] for x in d], [x[idx] for x in d])
            ts = sign_of(num)
            tm = T[rest[idx]]
            ok = ~np.isfinite(tm)
            for k in np.flatnonzero(np.isfinite(tm) & (ts > 0)).tolist():
                ok[k] = mpq(int(num[k]), int(den[k])) <= mpq(float(tm[k]))
            on[rest[idx]] = True
            t_sign[rest[idx]] = ts
            le[rest[idx]] = ok
    return on, t_sign, le, by_filter


def _on_line_error_free(rows: np.ndarray):
    """(exact, on_line, t_sign) from float64 rows o, d, w (M, 9): ``exact`` where every
    rounding error of (w - o) x d and (w - o) . d is zero (see :func:`on_line`)."""
    with np.errstate(all="ignore"):
        o, d, w = (rows[:, 3 * g : 3 * g + 3].T for g in range(3))
        a, err = fl.two_sum(w, -o)
        exact = (err == 0).all(axis=0)

        def product(x, y):
            p, e = fl.two_prod(x, y)
            return p, e == 0

        def total(x, y):
            s, e = fl.two_sum(x, y)
            return s, e == 0

        on = np.ones(exact.shape, bool)
        for i, j in ((1, 2), (2, 0), (0, 1)):
            (p, ep), (q, eq) = product(a[i], d[j]), product(a[j], d[i])
            c, ec = total(p, -q)
            exact &= ep & eq & ec
            on &= c == 0
        terms = [product(a[k], d[k]) for k in range(3)]
        s01, e01 = total(terms[0][0], terms[1][0])
        dot, e012 = total(s01, terms[2][0])
        exact &= terms[0][1] & terms[1][1] & terms[2][1] & e01 & e012
    return exact, on, np.sign(dot).astype(np.int8)
