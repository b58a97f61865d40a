"""Exact decisions the generators need to set ``must_hit`` honestly.

Each predicate is a fast vectorised float64 filter with a rigorous error bound; the rows it
cannot decide are settled exactly, all at once, with Python integers in numpy object arrays
(:func:`exact_ints`: every finite float is an integer times a power of two, and the
predicates are homogeneous, so one power of two per row scales out). The scalar
``*_exact`` functions decide one case with exact rationals (``gmpy2.mpq``); they are the
reference the vectorised exact tier is tested against. Nothing is ever guessed: a
construction's guarantee is either proved here, proved by integer arithmetic in the
generator, or not claimed.
"""

from __future__ import annotations

import numpy as np
from gmpy2 import mpq

from ._rows import cross_rows, dot_rows

__all__ = [
    "CROSSES",
    "MISSES",
    "TANGENT",
    "exact_ints",
    "exact_sum_mask",
    "sphere_crossing",
    "sphere_crossing_exact",
    "sphere_crossing_ints",
    "triangle_crossing",
    "triangle_crossing_exact",
    "triangle_crossing_ints",
    "triangle_line_miss",
    "triangle_line_miss_exact",
]

_U64 = 2.0**-53
# Filter slack, in units of u = 2^-53. The differences a = p - o carry one rounding each,
# a triple product adds gamma(5) relative to its permanent (Higham, lemma 3.1), and the
# permanent itself is rounded: gamma(9) < 10u covers it; 64u leaves a wide margin.
_SLACK = 64 * _U64
# Below this, products may have lost bits to underflow: let the exact tier decide.
_TINY = 1e-280


def _cross_abs(a, b):
    """The permanent of a x b, |a1 b2| + |a2 b1|, ..., for rows of absolute values."""
    return (
        a[1] * b[2] + a[2] * b[1],
        a[2] * b[0] + a[0] * b[2],
        a[0] * b[1] + a[1] * b[0],
    )


def _rows(x: np.ndarray) -> np.ndarray:
    """(N, 3) float32 or float64 as three contiguous float64 coordinate rows (3, N), one copy."""
    return np.array(np.asarray(x).T, dtype=np.float64, order="C")


def _q(x) -> mpq:
    return mpq(float(x))


def _qvec(v) -> list[mpq]:
    return [_q(x) for x in v]


def triangle_crossing_exact(p0, p1, p2, o, d, tmax) -> bool:
    """Exactly: does the ray o + t d, 0 < t <= tmax, cross the triangle's open interior?

    With a = p0 - o, b = p1 - o, c = p2 - o the edge volumes e0 = d.(b x c), e1 = d.(c x a),
    e2 = d.(a x b) are u V / t, v V / t, w V / t for the barycentrics (u, v, w) of the
    crossing and V = a.(b x c); so the crossing is interior iff the e_i share a strict sign,
    it lies at t > 0 iff V has that sign too, and t = V / (e0 + e1 + e2).
    """
    vals = [*p0, *p1, *p2, *o, *d]
    if not all(np.isfinite(vals)):
        return False
    qo = _qvec(o)
    a = [x - y for x, y in zip(_qvec(p0), qo, strict=True)]
    b = [x - y for x, y in zip(_qvec(p1), qo, strict=True)]
    c = [x - y for x, y in zip(_qvec(p2), qo, strict=True)]
    qd = _qvec(d)
    e = (
        dot_rows(qd, cross_rows(b, c)),
        dot_rows(qd, cross_rows(c, a)),
        dot_rows(qd, cross_rows(a, b)),
    )
    if not (all(x > 0 for x in e) or all(x < 0 for x in e)):
        return False
    vol = dot_rows(a, cross_rows(b, c))
    if (vol > 0) != (e[0] > 0) or vol == 0:
        return False
    if np.isnan(tmax) or tmax <= 0:
        return False
    if np.isinf(tmax):
        return True
    return vol / (e[0] + e[1] + e[2]) <= _q(tmax)


def exact_ints(cols: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Finite float64 (N, K) as exact Python ints: ``cols[i, k] == X[i, k] * 2**emin[i]``.

    Returns X, emin (N,) and width (N,): every |X[i, k]| < 2**width[i]. X is int64 when
    every shifted value fits in 62 bits, else an object array of Python ints.

    ``frexp`` splits x into m * 2^e with |m| in [0.5, 1) exactly; m * 2^53 is an integer
    (a double has 53 significand bits, subnormals fewer), so M = m * 2^53 and E = e - 53 give
    x = M * 2^E with no rounding; M's trailing zero bits are moved into E (the lowest set bit
    M & -M is a power of two, exact in float64). Shifting every M of a row to the row's
    smallest exponent makes the row a vector of integers with one common scale 2^emin. A
    shifted value that fits in 62 bits is shifted in int64; the rest are shifted as Python
    ints (object arrays hold arbitrary-precision ints, so the shifts never overflow).
    """
    m, e = np.frexp(cols)
    mant = (m * 2.0**53).astype(np.int64)
    nz = mant != 0
    tz = np.where(nz, np.frexp((mant & -mant).astype(np.float64))[1] - 1, 0)
    mant >>= tz
    ex = e.astype(np.int64) - 53 + tz
    big = np.iinfo(np.int64).max
    emin = np.where(nz, ex, big).min(axis=1, initial=big)
    emin = np.where(np.any(nz, axis=1), emin, 0)
    shift = np.where(nz, ex - emin[:, None], 0)
    bits = np.where(nz, shift + np.frexp(np.abs(mant).astype(np.float64))[1], 0)
    fits = bits <= 62
    width = bits.max(axis=1, initial=0)
    if fits.all():
        return mant << shift, emin, width
    out = (mant << np.where(fits, shift, 0)).astype(object)
    wide = ~fits
    out[wide] = mant[wide].astype(object) << shift[wide].astype(object)
    return out, emin, width


def _by_width(x: np.ndarray, width: np.ndarray, limit: int, terms, keep_int64: bool = False):
    """``terms(rows)`` on every row, in int64 for rows narrower than ``limit`` bits.

    ``limit`` is the caller's proof that no intermediate of ``terms`` overflows int64 when
    every input is below 2^limit in magnitude; wider rows use Python ints (object arrays).
    Returns the terms as object arrays (exact either way), or, with ``keep_int64`` when every
    row is narrow, as the int64 arrays themselves (for callers that only compare them).
    """
    narrow = width <= limit
    if narrow.all():
        out = terms(x.astype(np.int64, copy=False))
        return list(out) if keep_int64 else [t.astype(object) for t in out]
    if not narrow.any():
        return list(terms(x.astype(object)))
    out = [np.empty(x.shape[0], dtype=object) for _ in terms(x[:0])]
    for rows, cols in ((narrow, x[narrow].astype(np.int64)), (~narrow, x[~narrow].astype(object))):
        for o, t in zip(out, terms(cols), strict=True):
            o[rows] = t
    return out


def _triangle_terms(x):
    """(e0, e1, e2, V) of :func:`triangle_crossing_exact` from integer rows (N, 15)."""
    col = [x[:, k] for k in range(15)]
    oq = col[9:12]
    a = [col[k] - oq[k] for k in range(3)]
    b = [col[3 + k] - oq[k] for k in range(3)]
    c = [col[6 + k] - oq[k] for k in range(3)]
    dq = col[12:15]
    bc = cross_rows(b, c)
    return (
        dot_rows(dq, bc),
        dot_rows(dq, cross_rows(c, a)),
        dot_rows(dq, cross_rows(a, b)),
        dot_rows(a, bc),
    )


def triangle_crossing_ints(p0, p1, p2, o, d, tmax) -> np.ndarray:
    """:func:`triangle_crossing_exact` for many rows at once, in exact integers.

    Rows must be finite with tmax > 0 (NaN-free; +inf allowed). The 15 coordinates of a row
    share one scale s = 2^emin (:func:`exact_ints`); e_i and V are homogeneous of degree 3,
    so their signs are those of the integer values and t = V / (e0 + e1 + e2) is the integer
    ratio itself. t <= tmax = T * 2^k is |V| * 2^-k <= T * |sum e|, shifted to integers.
    """
    x, _, width = exact_ints(np.concatenate([p0, p1, p2, o, d], axis=1))
    # |coordinate| < 2^19: differences < 2^20, cross products < 2^41, e_i < 3 * 2^60 and
    # V < 3 * 2^61 < 2^63, so int64 is exact (the sum of the e_i is taken in Python ints)
    e0, e1, e2, vol = _by_width(x, width, 19, _triangle_terms, keep_int64=True)
    pos = (e0 > 0) & (e1 > 0) & (e2 > 0) & (vol > 0)
    neg = (e0 < 0) & (e1 < 0) & (e2 < 0) & (vol < 0)
    out = (pos | neg).astype(bool)
    # t <= tmax matters only for crossings with a finite tmax; there the sum of the e_i and
    # the shifts are taken in Python ints (the int64 terms' sum could overflow)
    ft = np.flatnonzero(out & np.isfinite(tmax))
    if ft.size:
        tq, tk, _ = exact_ints(tmax[ft][:, None])
        esum = np.abs(e0[ft].astype(object) + e1[ft].astype(object) + e2[ft].astype(object))
        up = np.maximum(tk, 0).astype(object)
        down = np.maximum(-tk, 0).astype(object)
        lhs = np.abs(vol[ft].astype(object)) << down
        out[ft] = (lhs <= ((tq[:, 0].astype(object) * esum) << up)).astype(bool)
    return out


def triangle_crossing(p0, p1, p2, o, d, tmax) -> np.ndarray:
    """Vectorised :func:`triangle_crossing_exact`: (N, 3) arrays and (N,) tmax -> (N,) bool.

    Inputs may be float32 or float64; the filter works in float64 (float32 converts
    exactly), and rows whose signs it cannot prove go to the exact tier.
    """
    # coordinate rows (3, N): each product below is one contiguous elementwise operation,
    # and the finiteness checks reduce over the short leading axis (elementwise ANDs)
    rows5 = [_rows(x) for x in (p0, p1, p2, o, d)]
    tmax = np.asarray(tmax, dtype=np.float64)
    n = tmax.shape[0]
    finite = ~np.isnan(tmax) & (tmax > 0)
    for x in rows5:
        finite &= np.isfinite(x).all(axis=0)
    p0r, p1r, p2r, orow, drow = rows5
    finite &= (drow != 0).any(axis=0)  # a zero direction crosses nothing
    with np.errstate(all="ignore"):
        a, b, c = (p - orow for p in (p0r, p1r, p2r))
        bc = cross_rows(b, c)
        e = (dot_rows(drow, bc), dot_rows(drow, cross_rows(c, a)), dot_rows(drow, cross_rows(a, b)))
        aa, ab, ac, ad = np.abs(a), np.abs(b), np.abs(c), np.abs(drow)
        bc_abs = _cross_abs(ab, ac)
        perm = (
            dot_rows(ad, bc_abs),
            dot_rows(ad, _cross_abs(ac, aa)),
            dot_rows(ad, _cross_abs(aa, ab)),
        )
        eb = [_SLACK * x for x in perm]
        vol = dot_rows(a, bc)
        vb = _SLACK * dot_rows(aa, bc_abs)
        pos = [x > y for x, y in zip(e, eb, strict=True)]
        neg = [x < -y for x, y in zip(e, eb, strict=True)]
        all_pos, all_neg = pos[0] & pos[1] & pos[2], neg[0] & neg[1] & neg[2]
        vol_pos, vol_neg = vol > vb, vol < -vb
        sure_in = (all_pos & vol_pos) | (all_neg & vol_neg)
        # a strict sign change between two edge volumes, or V against them, is a proven miss
        sure_out = (pos[0] | pos[1] | pos[2]) & (neg[0] | neg[1] | neg[2])
        sure_out |= (all_pos & vol_neg) | (all_neg & vol_pos)
        tiny = ((perm[0] < _TINY) & (perm[1] < _TINY) & (perm[2] < _TINY)) | (
            np.abs(vol) + vb < _TINY
        )
        # t <= tmax: |V| <= tmax * |sum e|, decided with the summed bounds
        esum = np.abs(e[0] + e[1] + e[2])
        ebs = eb[0] + eb[1] + eb[2] + _SLACK * esum
        av = np.abs(vol)
        finite_t = np.isfinite(tmax)
        t_ok = ~finite_t | ((av + vb) * (1 + _SLACK) < tmax * (esum - ebs) * (1 - _SLACK))
        t_bad = finite_t & ((av - vb) * (1 - _SLACK) > tmax * (esum + ebs) * (1 + _SLACK))
    out = np.zeros(n, dtype=bool)
    decided = finite & ~tiny & (sure_out | (sure_in & (t_ok | t_bad)))
    out[decided] = sure_in[decided] & t_ok[decided]
    rest = np.flatnonzero(finite & ~decided)
    if rest.size:
        rows = [x[:, rest].T for x in rows5]
        out[rest] = triangle_crossing_ints(*rows, tmax[rest])
    return out


def triangle_line_miss_exact(p0, p1, p2, o, d) -> bool:
    """Exactly: does the line o + t d (every t) miss the closed triangle?

    With the edge volumes e_i of :func:`triangle_crossing_exact`, the line meets the closed
    triangle iff no two of them have strictly opposite signs (and not every e_i is 0, which
    is a line in the plane of the triangle or a degenerate triangle: neither is a miss).
    So it misses iff some e_i > 0 and some e_j < 0.
    """
    vals = [*p0, *p1, *p2, *o, *d]
    if not all(np.isfinite(vals)):
        return False
    qo = _qvec(o)
    a, b, c = ([x - y for x, y in zip(_qvec(p), qo, strict=True)] for p in (p0, p1, p2))
    qd = _qvec(d)
    e = (
        dot_rows(qd, cross_rows(b, c)),
        dot_rows(qd, cross_rows(c, a)),
        dot_rows(qd, cross_rows(a, b)),
    )
    return any(x > 0 for x in e) and any(x < 0 for x in e)


def triangle_line_miss(p0, p1, p2, o, d) -> np.ndarray:
    """Vectorised :func:`triangle_line_miss_exact`: (N, 3) arrays -> (N,) bool.

    The float64 filter of :func:`triangle_crossing` proves a miss where two edge volumes
    have certified opposite signs, and proves a touch where all three share a certified
    sign; the other rows are decided with exact integers (:func:`exact_ints`).
    """
    rows5 = [_rows(x) for x in (p0, p1, p2, o, d)]
    n = rows5[0].shape[1]
    finite = np.ones(n, dtype=bool)
    for x in rows5:
        finite &= np.isfinite(x).all(axis=0)
    p0r, p1r, p2r, orow, drow = rows5
    with np.errstate(all="ignore"):
        a, b, c = (p - orow for p in (p0r, p1r, p2r))
        e = (
            dot_rows(drow, cross_rows(b, c)),
            dot_rows(drow, cross_rows(c, a)),
            dot_rows(drow, cross_rows(a, b)),
        )
        aa, ab, ac, ad = np.abs(a), np.abs(b), np.abs(c), np.abs(drow)
        perm = (
            dot_rows(ad, _cross_abs(ab, ac)),
            dot_rows(ad, _cross_abs(ac, aa)),
            dot_rows(ad, _cross_abs(aa, ab)),
        )
        eb = [_SLACK * x for x in perm]
        pos = [x > y for x, y in zip(e, eb, strict=True)]
        neg = [x < -y for x, y in zip(e, eb, strict=True)]
        sure_miss = (pos[0] | pos[1] | pos[2]) & (neg[0] | neg[1] | neg[2])
        sure_touch = (pos[0] & pos[1] & pos[2]) | (neg[0] & neg[1] & neg[2])
        tiny = (perm[0] < _TINY) & (perm[1] < _TINY) & (perm[2] < _TINY)
    out = np.zeros(n, dtype=bool)
    decided = finite & ~tiny & (sure_miss | sure_touch)
    out[decided] = sure_miss[decided]
    rest = np.flatnonzero(finite & ~decided)
    if rest.size:
        x, _, width = exact_ints(np.concatenate([r[:, rest].T for r in rows5], axis=1))
        e0, e1, e2, _ = _by_width(x, width, 19, _triangle_terms, keep_int64=True)
        out[rest] = (((e0 > 0) | (e1 > 0) | (e2 > 0)) & ((e0 < 0) | (e1 < 0) | (e2 < 0))).astype(
            bool
        )
    return out


#: The answers of the sphere predicates: the line crosses the sphere with its far root at
#: t > 0, is tangent to it (discriminant exactly 0), or neither. The values are the sign of
#: the discriminant where that sign decides.
CROSSES, TANGENT, MISSES = 1, 0, -1


def sphere_crossing_exact(c, r, o, d) -> int:
    """Exactly, for the ray o + t d (t > 0, no tmax) and the sphere |x - c| = r.

    Returns CROSSES if the line crosses the sphere (discriminant > 0) with its far root at
    t > 0, TANGENT if it is tangent (discriminant exactly 0), MISSES otherwise. With oc = o - c the
    reduced discriminant is (d.oc)^2 - |d|^2 (|oc|^2 - r^2); the far root is positive iff
    d.oc < 0 or the origin is inside (|oc|^2 < r^2).
    """
    if not all(np.isfinite([*c, r, *o, *d])):
        return MISSES
    qd = _qvec(d)
    oc = [x - y for x, y in zip(_qvec(o), _qvec(c), strict=True)]
    bq = dot_rows(qd, oc)
    cq = dot_rows(oc, oc) - _q(r) ** 2
    disc = bq * bq - dot_rows(qd, qd) * cq
    if disc < 0:
        return MISSES
    if disc == 0:
        return TANGENT
    return CROSSES if (bq < 0 or cq < 0) else MISSES


def _sphere_terms(x):
    """(b, c, discriminant) of :func:`sphere_crossing_exact` from integer rows (N, 10)."""
    cq_, rq, oq, dq = [x[:, k] for k in range(3)], x[:, 3], x[:, 4:7], x[:, 7:10]
    oc = [oq[:, k] - cq_[k] for k in range(3)]
    dl = [dq[:, k] for k in range(3)]
    bq = dot_rows(dl, oc)
    cq = dot_rows(oc, oc) - rq * rq
    return bq, cq, bq * bq - dot_rows(dl, dl) * cq


def sphere_crossing_ints(c, r, o, d) -> np.ndarray:
    """:func:`sphere_crossing_exact` for many rows at once, in exact integers.

    The 10 inputs of a row share one scale (:func:`exact_ints`); b and c of the reduced
    quadratic are homogeneous of degree 2 and the discriminant of degree 4, so every sign
    is that of the integer value. Non-finite rows are MISSES, as in the scalar function.
    """
    n = o.shape[0]
    out = np.full(n, MISSES, dtype=np.int8)
    cols = np.concatenate([c, r[:, None], o, d], axis=1)
    ok = np.flatnonzero(np.all(np.isfinite(cols), axis=1))
    if not ok.size:
        return out
    x, _, width = exact_ints(cols[ok])
    # |input| < 2^14: |oc| < 2^15, b < 3 * 2^29, c < 13 * 2^28 and the discriminant below
    # 75 * 2^56 < 2^63, so int64 is exact
    bq, cq, disc = _by_width(x, width, 14, _sphere_terms, keep_int64=True)
    res = np.where(((bq < 0) | (cq < 0)).astype(bool), CROSSES, MISSES)
    res = np.where((disc == 0).astype(bool), TANGENT, res)
    res = np.where((disc < 0).astype(bool), MISSES, res)
    out[ok] = res
    return out


def sphere_crossing(c, r, o, d) -> np.ndarray:
    """Vectorised :func:`sphere_crossing_exact`: (N,) int8 of CROSSES, TANGENT or MISSES."""
    c, o, d = (np.asarray(x, dtype=np.float64) for x in (c, o, d))
    r = np.asarray(r, dtype=np.float64)
    n = o.shape[0]
    with np.errstate(all="ignore"):
        oc = o - c
        bq = np.sum(d * oc, -1)
        bb = np.sum(np.abs(d) * np.abs(oc), -1)
        ocl = np.sum(oc * oc, -1)
        cq = ocl - r * r
        cb = ocl + r * r
        dd = np.sum(d * d, -1)
        disc = bq * bq - dd * cq
        db = _SLACK * (bb * bb + dd * cb)
        finite = np.isfinite(disc) & np.isfinite(db) & (db > _TINY)
        pos_root = (bq < -_SLACK * bb) | (cq < -_SLACK * cb)
        no_pos_root = (bq > _SLACK * bb) & (cq > _SLACK * cb)
        cross = (disc > db) & pos_root
        miss = (disc < -db) | ((disc > db) & no_pos_root)
    out = np.full(n, MISSES, dtype=np.int8)
    out[finite & cross] = CROSSES
    rest = np.flatnonzero(~(finite & (cross | miss)))
    if rest.size:
        cb_, rb_ = np.broadcast_to(c, o.shape), np.broadcast_to(r, o.shape[:1])
        out[rest] = sphere_crossing_ints(cb_[rest], rb_[rest], o[rest], d[rest])
    return out


def exact_sum_mask(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``s = a + b`` in the arrays' dtype and whether each sum is exact.

    Knuth's TwoSum: the rounding error of a + b is exactly (a - (s - bv)) + (b - bv) with
    bv = s - a, in any binary format with round to nearest and no overflow (Knuth, TAOCP
    vol. 2, 4.2.2, theorem B). The sum is exact iff that error is zero.
    """
    with np.errstate(all="ignore"):
        s = a + b
        bv = s - a
        av = s - bv
        err = (a - av) + (b - bv)
    return s, (err == 0) & np.isfinite(s)
