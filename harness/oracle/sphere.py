"""Exact ray/sphere answers: discriminant sign, certified root enclosures, roots in (0, tmax].

With ``f = o - c``, ``a = d . d``, ``h = d . f`` (half of pbrt's b) and ``k = f . f - r^2``,
the roots of ``|o + t d - c|^2 = r^2`` are ``t = (-h -+ sqrt(D)) / a`` with the quarter
discriminant ``D = h^2 - a k``. ``a``, ``h``, ``k`` and ``D`` are exact rationals, so the sign
of ``D`` (tangency is ``D = 0``) is decided exactly. Every comparison involving a root is
decided exactly by comparing squares of rationals (below), so nothing is ever undecided and
mpmath is not needed: the enclosures come from exact integer square roots.
"""

from __future__ import annotations

from dataclasses import dataclass

import gmpy2
import numpy as np
from gmpy2 import mpq

from robustray import InvalidArgument, Precision
from robustray.errors import describe

from . import filters as fl
from ._inputs import prepare
from ._result import FilterStatsMixin
from .exact import scaled_ints_and_scale

__all__ = [
    "RootPosition",
    "SphereResult",
    "compare_root",
    "exact_sphere_row",
    "ray_sphere",
    "root_estimate_exact_disc",
    "root_position",
    "sqrt_enclosure",
]


def sqrt_enclosure(x: mpq, bits: int) -> tuple[mpq, mpq]:
    """Rationals ``lo <= sqrt(x) <= hi`` with ``hi - lo <= 2^-bits`` (``lo = hi`` if exact).

    ``x >= 0`` is exact (``mpq``). Uses ``isqrt`` of integers: ``s = isqrt(N)`` satisfies
    ``s^2 <= N < (s + 1)^2``, and ``sqrt(p / q) = sqrt(p q 4^m) / (q 2^m)``.
    """
    x = mpq(x)
    if x < 0:
        raise InvalidArgument(f"x={x} is negative; sqrt_enclosure needs x >= 0")
    p, q = int(x.numerator), int(x.denominator)
    if gmpy2.is_square(p) and gmpy2.is_square(q):
        r = mpq(int(gmpy2.isqrt(p)), int(gmpy2.isqrt(q)))
        return r, r
    m = max(bits, 0)
    # sqrt(p / q) = sqrt(p * q) / q: scale so that one integer step is <= 2^-bits
    big = p * q << (2 * m)
    s = int(gmpy2.isqrt(big))
    den = q << m
    lo = mpq(s, den)
    hi = lo if s * s == big else mpq(s + 1, den)
    return lo, hi


@dataclass(eq=False)
class SphereResult(FilterStatsMixin):
    """Per-ray exact answers of :func:`ray_sphere`.

    Attributes
    ----------
    disc_sign : (N,) int8
        Exact sign of the discriminant: -1 no real root (miss), 0 tangent, +1 two roots.
        0 also where ``d = 0`` (no quadratic: see ``zero_direction``).
    root_in_range : (N, 2) bool
        Exact: root 0 (the smaller, ``(-h - sqrt(D)) / a``) and root 1 lie in (0, tmax].
    first_root : (N,) int8
        0 or 1: the smallest root in (0, tmax]; -1 when neither is.
    a, h, k, disc : (N,) object
        The exact ``d.d``, ``d.(o-c)``, ``|o-c|^2 - r^2`` and ``h^2 - a k`` (``mpq``).
    zero_direction, nonfinite : (N,) bool
    filter_decided, undecided : (N,) bool
        This routine has no float filter (every case is exact); ``undecided`` is all False.
    """

    disc_sign: np.ndarray
    root_in_range: np.ndarray
    first_root: np.ndarray
    a: np.ndarray
    h: np.ndarray
    k: np.ndarray
    disc: np.ndarray
    zero_direction: np.ndarray
    precision: Precision

    def roots(self, bits: int = 64) -> tuple[np.ndarray, np.ndarray]:
        """Certified enclosures of both roots, each of width at most ``2^-bits``.

        Returns ``(lo, hi)``, two (N, 2) object arrays of ``mpq`` with
        ``lo[i, j] <= root_j <= hi[i, j]`` (equal when the root is rational), None where
        ``disc_sign < 0`` or the row has no quadratic.
        """
        if isinstance(bits, bool) or not isinstance(bits, (int, np.integer)) or bits < 0:
            raise InvalidArgument(f"bits={describe(bits)} must be a non-negative int")
        n = self.disc_sign.size
        lo = np.full((n, 2), None, dtype=object)
        hi = np.full((n, 2), None, dtype=object)
        for i in np.flatnonzero(self.disc_sign >= 0).tolist():
            if self.zero_direction[i] or self.nonfinite[i]:
                continue
            a, h = self.a[i], self.h[i]
            # root width = sqrt width / a: ask for enough bits that / a stays below 2^-bits
            extra = max(0, -int(gmpy2.floor(gmpy2.log2(gmpy2.mpfr(a)))) + 2)
            s_lo, s_hi = sqrt_enclosure(self.disc[i], int(bits) + extra)
            lo[i, 0], hi[i, 0] = (-h - s_hi) / a, (-h - s_lo) / a
            lo[i, 1], hi[i, 1] = (-h + s_lo) / a, (-h + s_hi) / a
        return lo, hi


def _sign_plus_sqrt(u, v, D) -> int:
    """Exact sign of u + v sqrt(D) for rationals u, v and D >= 0."""
    su = (u > 0) - (u < 0)
    sv = ((v > 0) - (v < 0)) if D != 0 else 0
    if sv == 0 or su == sv:
        return su if su != 0 else sv
    if su == 0:
        return sv
    lhs, rhs = u * u, v * v * D
    return su if lhs > rhs else (sv if lhs < rhs else 0)


def compare_root(a: mpq, h: mpq, disc: mpq, sign: int, c: mpq) -> int:
    """Exact sign (-1, 0 or +1) of r - c for the root ``r = (-h + sign sqrt(disc)) / a`` of
    ``a x^2 + 2 h x + k`` (``a != 0``, ``disc = h^2 - a k >= 0``, ``sign`` +1 or -1).

    ``r - c = (sign sqrt(disc) - w) / a`` with ``w = a c + h``, so the sign is sign(a) times
    that of ``sign sqrt(disc) - w``, decided by comparing ``disc`` with ``w^2`` where the two
    terms differ in sign: no square root is taken. (A root ``(-b + s sqrt(D)) / 2a`` of
    ``a x^2 + b x + c`` is ``compare_root(2 a, b, D, s, x)``.)
    """
    w = a * c + h
    return (1 if a > 0 else -1) * _sign_plus_sqrt(-w, sign, disc)


def ray_sphere(
    origins,
    directions,
    center,
    radius,
    tmax=None,
    *,
    prec: Precision | None = None,
) -> SphereResult:
    """Exact ray/sphere classification.

    Parameters
    ----------
    origins, directions, center : (N, 3) or (3,) float32 or float64
    radius : (N,) or scalar (the sphere is ``|p - c| = |radius|``)
    tmax : (N,) or scalar, optional (None: +inf)

    Returns
    -------
    SphereResult
        ``disc_sign``, ``root_in_range`` and ``first_root`` decided exactly; ``roots(bits)``
        gives certified rational enclosures of any width. ``d = 0`` has no quadratic
        (``zero_direction``; nothing in range). NaN/inf inputs (other than tmax = +inf) give
        ``nonfinite`` rows.

    Error bound
    -----------
    None needed: every decision is exact. ``t_j > 0`` and ``t_j <= tmax`` reduce to
    ``+-sqrt(D) > w`` for rational ``w`` (``w = h`` and ``w = a tmax + h``), which is decided
    by the signs of ``w`` and ``D - w^2``; enclosures are ``isqrt`` brackets,
    ``lo <= sqrt(D) <= hi`` with ``hi - lo <= 2^-bits`` before the division by ``a``.
    Source: the quadratic of pbrt 3e section 3.2.2 / pbrt 4e section 6.2.2 (pbrt-v3
    ``Sphere::Intersect``, pbrt-v4 ``Sphere::BasicIntersect``), decided exactly: every
    quantity but the square root is rational, and roots compare through squares of rationals
    (:func:`compare_root`), never approximated.
    """
    prep = prepare(
        prec,
        {"origins": origins, "directions": directions, "center": center},
        {"radius": radius, "tmax": tmax},
    )
    n = prep.n
    O, D, C = prep["origins"], prep["directions"], prep["center"]
    r = prep["radius"]
    T = prep["tmax"] if prep["tmax"] is not None else np.full(n, np.inf)
    allv = np.concatenate([O, D, C, r[:, None]], axis=1)
    nonfinite = ~np.isfinite(allv).all(axis=1) | np.isnan(T) | (T == -np.inf)
    zero_dir = (D == 0).all(axis=1) & ~nonfinite
    disc_sign = np.zeros(n, dtype=np.int8)
    in_range = np.zeros((n, 2), dtype=bool)
    first = np.full(n, -1, dtype=np.int8)
    objs = {k: np.full(n, None, dtype=object) for k in ("a", "h", "k", "disc")}
    for i in np.flatnonzero(~nonfinite).tolist():
        o = [mpq(float(x)) for x in O[i]]
        d = [mpq(float(x)) for x in D[i]]
        c = [mpq(float(x)) for x in C[i]]
        f = [o[j] - c[j] for j in range(3)]
        a = d[0] * d[0] + d[1] * d[1] + d[2] * d[2]
        h = d[0] * f[0] + d[1] * f[1] + d[2] * f[2]
        rr = mpq(float(r[i]))
        k = f[0] * f[0] + f[1] * f[1] + f[2] * f[2] - rr * rr
        objs["a"][i], objs["h"][i], objs["k"][i] = a, h, k
        if a == 0:
            continue
        disc = h * h - a * k
        objs["disc"][i] = disc
        disc_sign[i] = (disc > 0) - (disc < 0)
        if disc < 0:
            continue
        te = None if np.isinf(T[i]) else mpq(float(T[i]))
        for j, sgn in ((0, -1), (1, 1)):
            pos = compare_root(a, h, disc, sgn, mpq(0)) > 0
            below = te is None or compare_root(a, h, disc, sgn, te) <= 0
            in_range[i, j] = pos and below
        first[i] = 0 if in_range[i, 0] else (1 if in_range[i, 1] else -1)
    return SphereResult(
        disc_sign=disc_sign,
        root_in_range=in_range,
        first_root=first,
        zero_direction=zero_dir,
        nonfinite=nonfinite,
        filter_decided=nonfinite.copy(),
        forced_exact=False,
        precision=prep.prec,
        **objs,
    )


# ---------------------------------------------------------------------------------------------
# Where a chosen root lies relative to an interval: the filtered question of sphere.t_bound.

#: Range of the nonzero float64 inputs the double-double filter admits (every float32 input is
#: admitted): they are then multiples of G = 2^-152 below 2^100 (float32 ones of 2^-149 below
#: 2^128), so every nonzero part of a quantity of degree <= 4 lies in [2^-608, 2^520].
_DD_LOW, _DD_HIGH = 2.0**-100, 2.0**100
#: The filtered root's leading part must lie in [2^-300, 2^300] (or be 0): its products with
#: the parts of ``a`` (in [2^-304, 2^260]) then stay normal and their error terms exact.
_T_LOW, _T_HIGH = 2.0**-300, 2.0**300
_TINY = 2.0**-1000
_SLACK = 1.0 + 2.0**-40


@dataclass(eq=False)
class RootPosition(FilterStatsMixin):
    """Per-row answers of :func:`root_position`.

    Attributes
    ----------
    disc_sign : (N,) int8
        Exact sign of the quarter discriminant ``D = h^2 - a k`` (0 where there is no
        quadratic: see ``zero_direction``).
    below, above : (N,) bool
        Exact: the chosen root is < ``lo``, > ``hi`` (False where ``D < 0``).
    t, t_lo, t_err : (N,) float64
        The double-double estimate ``t + t_lo`` of the chosen root and a proven bound
        ``t_err`` on its distance from it (NaN, NaN, inf where the filter gave none: ``D``
        not certainly >= 0, inputs outside its range).
    zero_direction, nonfinite : (N,) bool
    filter_decided, undecided : (N,) bool
        Rows the filter decided (``disc_sign``, ``below``, ``above``); ``undecided`` is all
        False (the exact tier decides the rest).
    """

    disc_sign: np.ndarray
    below: np.ndarray
    above: np.ndarray
    t: np.ndarray
    t_lo: np.ndarray
    t_err: np.ndarray
    zero_direction: np.ndarray
    precision: Precision


def _dd_sqrt(x: fl.DD) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """sqrt of a certainly positive double-double: ``(S, S_lo, bound)`` with ``|S + S_lo -
    sqrt(X)| <= bound`` for the exact ``X`` (``|x.hi + x.lo - X| <= x.err``).

    One Newton step from ``s0 = fl(sqrt(x.hi))``: ``rho = X - s0^2`` and ``sqrt(X) - s0 =
    rho / (s0 + sqrt(X))``. With ``R`` the double-double ``x - s0 s0`` (``|R - rho| <=
    R.err``), ``delta = fl(R.hi / (2 s0))`` and ``S = s0 + delta`` (exact by two_sum):
    ``|S - sqrt(X)| <= |delta - R.hi / (2 s0)| + |R.hi - rho| / (2 s0) + |rho| |1 / (2 s0) -
    1 / (s0 + sqrt(X))|``, that is ``u |delta| + (|R.lo| + R.err) / (2 s0) + rho^2 / (2 s0
    (s0 + sqrt(X))^2)``, and the last is at most ``(rho_max / s0)^2 / (2 s0)`` with
    ``rho_max = |R.hi| + |R.lo| + R.err`` (squared after the division: no underflow).
    """
    s0 = np.sqrt(x.hi)
    r = x - fl.DD(s0) * fl.DD(s0)
    delta = r.hi / (2.0 * s0)
    r_lo = np.zeros_like(s0) if r.lo is None else np.abs(r.lo)
    r_err = np.zeros_like(s0) if r.err is None else r.err
    rho = (np.abs(r.hi) + r_lo + r_err) / s0
    bound = fl.U * np.abs(delta) + (r_lo + r_err) / (2.0 * s0) + rho * rho / (2.0 * s0)
    hi, lo = fl.two_sum(s0, delta)
    return hi, lo, bound * _SLACK + _TINY


def _dd_div(n: fl.DD, a: fl.DD) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``(t, t_lo, bound, ok)``: ``t + t_lo`` within ``bound`` of ``N / A`` (the exact values
    of two double-doubles; ``A > 0``) where ``ok``.

    ``q0 = fl(n.hi / a.hi)`` and ``N / A = q0 + Rz / A`` with ``Rz = N - A q0``. The
    double-double ``R = n - a q0`` has ``|R - Rz| <= R.err``; ``q1 = fl(R.hi / a.hi)`` and
    ``t + t_lo = two_sum(q0, q1)`` (exact). Then ``|Rz / A - q1| <= R.err / A_min +
    (|R.hi| + |R.lo|) (|a.lo| + a.err) / (A_min a.hi) + |R.lo| / a.hi + u |q1|`` with ``A_min
    = a.hi - |a.lo| - a.err`` a lower bound on ``A`` (from ``|1/A - 1/a.hi| = |a.hi - A| /
    (A a.hi)``). ``ok`` needs ``A_min > 0`` and ``q0`` 0 or in ``[2^-300, 2^300]`` (the
    products with ``a`` then stay normal); 2^-1000 absorbs the underflow of ``q1``.
    """
    with np.errstate(all="ignore"):
        q0 = n.hi / a.hi
        a_lo = np.zeros_like(q0) if a.lo is None else np.abs(a.lo)
        a_err = np.zeros_like(q0) if a.err is None else a.err
        a_min = (a.hi - a_lo - a_err) * (1.0 - 2.0**-50)
        mag = np.abs(q0)
        ok = (a_min > 0) & ((q0 == 0) | ((mag >= _T_LOW) & (mag <= _T_HIGH)))
        q0 = np.where(ok, q0, 0.0)
        r = n - a * fl.DD(q0)
        q1 = r.hi / a.hi
        r_lo = np.zeros_like(q0) if r.lo is None else np.abs(r.lo)
        r_err = np.zeros_like(q0) if r.err is None else r.err
        bound = (
            r_err / a_min
            + (np.abs(r.hi) + r_lo) * (a_lo + a_err) / (a_min * a.hi)
            + r_lo / a.hi
            + fl.U * np.abs(q1)
        )
        t, t_lo = fl.two_sum(q0, q1)
    return t, t_lo, bound * _SLACK + _TINY, ok


def _dd_roots(O, D, C, r, sign, ok):
    """The double-double filter of :func:`root_position` on the rows ``ok`` (float64
    inputs, admitted ranges): ``(disc_sign, disc_decided, t, t_lo, t_err)``.

    ``f = o - c`` (exact, two_sum), ``a = d.d``, ``h = d.f`` and ``D = h^2 - a (f.f - r^2)
    = a r^2 - |d x f|^2`` as :class:`~harness.oracle.filters.DD` values with their running
    bounds; the sign of ``D`` by :meth:`~harness.oracle.filters.DD.sign` with the exact-zero
    certificate of :func:`~harness.oracle.filters.zero_threshold` (``D`` is homogeneous of
    degree 4); the root ``(-h + sign sqrt(D)) / a`` by :func:`_dd_sqrt` and :func:`_dd_div`
    (``sqrt(D)`` is 0 where ``D`` is certainly 0), each bound carried into the next.
    """
    o, d, c, rr = O[ok], D[ok], C[ok], r[ok]
    f = [fl.DD(*fl.two_sum(o[:, j], -c[:, j])) for j in range(3)]
    dd = [fl.DD(d[:, j]) for j in range(3)]
    a = dd[0] * dd[0] + dd[1] * dd[1] + dd[2] * dd[2]
    h = dd[0] * f[0] + dd[1] * f[1] + dd[2] * f[2]
    # D = h^2 - a k = a r^2 - |d x f|^2 (Lagrange's identity): no cancellation between
    # h^2 and a |f|^2 when the origin is far from the sphere, only the true one at tangency.
    g = [dd[1] * f[2] - dd[2] * f[1], dd[2] * f[0] - dd[0] * f[2], dd[0] * f[1] - dd[1] * f[0]]
    rd = fl.DD(rr)
    disc = a * (rd * rd) - (g[0] * g[0] + g[1] * g[1] + g[2] * g[2])
    ds, dec = disc.sign()
    if not dec.all():  # the exact-zero certificate, on the rows the bound left
        j = np.flatnonzero(~dec)
        zero_below = fl.zero_threshold(fl.grid_exponent(o[j], d[j], c[j], rr[j]), 4, 4)
        ds[j], dec[j] = disc.take(j).sign(zero_below)
    m = ok.sum()
    t = np.full(m, np.nan)
    t_lo = np.full(m, np.nan)
    t_err = np.full(m, np.inf)
    pos = dec & (ds >= 0)
    if pos.any():
        i = np.flatnonzero(pos)
        dp = disc.take(i)
        s_hi, s_lo, e_s = _dd_sqrt(fl.DD(np.where(ds[i] > 0, dp.hi, 1.0), dp.lo, dp.err))
        zero = ds[i] == 0
        root = fl.DD(np.where(zero, 0.0, s_hi), np.where(zero, 0.0, s_lo), np.where(zero, 0.0, e_s))
        num = root.times_sign(sign[ok][i]) - h.take(i)
        tt, tl, te, good = _dd_div(num, a.take(i))
        t[i] = np.where(good, tt, np.nan)
        t_lo[i] = np.where(good, tl, np.nan)
        t_err[i] = np.where(good, te, np.inf)
    return ds, dec, t, t_lo, t_err


def _int_dd(x: np.ndarray) -> fl.DD:
    """Object array of ints (each below 2^1000 in magnitude) as double-doubles: ``hi`` the
    float nearest to ``x`` (Python rounds an int correctly), ``lo`` the float nearest to
    ``x - hi`` (exact below 2^53 ulps), ``err = u |lo|`` its rounding."""
    hi = x.astype(np.float64)
    lo = (x - _as_ints(hi)).astype(np.float64)
    return fl.DD(hi, lo, fl.U * np.abs(lo))


def _as_ints(v: np.ndarray) -> np.ndarray:
    return np.array([int(t) for t in v.tolist()], dtype=object)


def root_estimate_exact_disc(origins, directions, center, radius, sign):
    """``(t, t_lo, bound)``: a double-double estimate of the root ``(-h + sign sqrt(D)) / a``
    from the exact coefficients (float64 (N,) each; NaN, NaN, inf where not available).

    Every input of a row is an integer at one scale (``2^S``,
    :func:`~harness.oracle.exact.scaled_ints_and_scale`), so ``A = a 2^-2S``, ``H = h
    2^-2S`` and ``Dq = D 2^-4S`` are exact integers and the root is ``(-H + sign
    sqrt(Dq)) / A``. They are rounded to double-doubles (:func:`_int_dd`, a relative 2^-106
    each whatever the cancellation inside ``D``), then :func:`_dd_sqrt` and :func:`_dd_div`
    carry their bounds. Rows with ``D < 0``, ``A = 0`` or integers past 2^450 (2^900 for
    ``Dq``) get none.
    """
    n = origins.shape[0]
    t = np.full(n, np.nan)
    t_lo = np.full(n, np.nan)
    bound = np.full(n, np.inf)
    if not n:
        return t, t_lo, bound
    ints, _ = scaled_ints_and_scale(
        np.concatenate([origins, directions, center, radius.reshape(n, 1)], axis=1)
    )
    o, d, c, r = ints[:, 0:3], ints[:, 3:6], ints[:, 6:9], ints[:, 9]
    f = o - c
    a = (d * d).sum(axis=1)
    h = (d * f).sum(axis=1)
    k = (f * f).sum(axis=1) - r * r
    disc = h * h - a * k
    bits = np.frompyfunc(lambda v: abs(v).bit_length(), 1, 1)
    ok = (
        (disc >= 0).astype(bool)
        & (a > 0).astype(bool)
        & (bits(a).astype(np.int64) <= 450)
        & (bits(h).astype(np.int64) <= 450)
        & (bits(disc).astype(np.int64) <= 900)
    )
    if not ok.any():
        return t, t_lo, bound
    i = np.flatnonzero(ok)
    dq = _int_dd(disc[i])
    pos = dq.hi > 0
    s_hi, s_lo, e_s = _dd_sqrt(fl.DD(np.where(pos, dq.hi, 1.0), dq.lo, dq.err))
    root = fl.DD(np.where(pos, s_hi, 0.0), np.where(pos, s_lo, 0.0), np.where(pos, e_s, 0.0))
    num = root.times_sign(np.asarray(sign)[i]) - _int_dd(h[i])
    tt, tl, te, good = _dd_div(num, _int_dd(a[i]))
    t[i] = np.where(good, tt, np.nan)
    t_lo[i] = np.where(good, tl, np.nan)
    bound[i] = np.where(good, te, np.inf)
    return t, t_lo, bound


def exact_sphere_row(o, d, c, r):
    """The exact ``a``, ``h`` and ``D`` of one row (``mpq``; ``D`` None where ``a = 0``)."""
    oq = [mpq(float(x)) for x in o]
    dq = [mpq(float(x)) for x in d]
    cq = [mpq(float(x)) for x in c]
    f = [oq[j] - cq[j] for j in range(3)]
    a = dq[0] * dq[0] + dq[1] * dq[1] + dq[2] * dq[2]
    h = dq[0] * f[0] + dq[1] * f[1] + dq[2] * f[2]
    rq = mpq(float(r))
    k = f[0] * f[0] + f[1] * f[1] + f[2] * f[2] - rq * rq
    return a, h, (None if a == 0 else h * h - a * k)


def root_position(
    origins,
    directions,
    center,
    radius,
    sign,
    lo,
    hi,
    *,
    prec: Precision | None = None,
    force_exact: bool | None = None,
) -> RootPosition:
    """Where the root ``(-h + sign sqrt(D)) / a`` of ``|o + t d - c|^2 = r^2`` lies relative
    to ``[lo, hi]``, each endpoint the exact sum of two floats.

    Parameters
    ----------
    origins, directions, center : (N, 3) float32 or float64
    radius : (N,)
    sign : (N,) int, -1 (the smaller root) or +1
    lo, hi : pairs ``(x, y)`` of (N,) arrays of the working precision: the endpoint is
        ``x + y`` exactly (pbrt-v3's ``t_offset + t_low``; pbrt-v4's ``0 + t_low``)
    prec, force_exact : as for :func:`~harness.oracle.triangle.ray_triangle`.

    Returns
    -------
    RootPosition
        ``disc_sign``, ``below`` and ``above`` exact on every finite row with ``d != 0``,
        and the filter's root estimate with its proven bound (for readings).

    Error bound
    -----------
    None on the answers (exact). The filter (docs/design.md section 3) evaluates the
    coefficients and ``D`` in double-double with running bounds, ``sqrt(D)`` by one Newton
    step and the quotient by one correction step, each with the bound derived in
    :func:`_dd_sqrt` and :func:`_dd_div`; it decides a comparison with an endpoint where the
    estimate and the endpoint differ by more than the bound (:meth:`DD.sign`). The
    assumptions of :class:`~harness.oracle.filters.DD` (no overflow, no underflow of a
    leading part or of a product's error) hold on the admitted inputs (module constants
    ``_DD_LOW``, ``_DD_HIGH``, ``_T_LOW``, ``_T_HIGH``). The exact tier decides the other
    rows with rationals (:func:`compare_root`).
    """
    prep = prepare(
        prec, {"origins": origins, "directions": directions, "center": center}, {"radius": radius}
    )
    n = prep.n
    O, D, C, r = prep["origins"], prep["directions"], prep["center"], prep["radius"]
    sg = np.broadcast_to(np.asarray(sign), (n,)).astype(np.int8)
    if not np.isin(sg, (-1, 1)).all():
        raise InvalidArgument(f"sign={describe(sign)} must hold -1 or +1 per row")
    ends = [np.broadcast_to(np.asarray(x, np.float64), (n,)) for pair in (lo, hi) for x in pair]
    allv = np.concatenate([O, D, C, r[:, None], np.stack(ends, axis=1)], axis=1)
    nonfinite = ~np.isfinite(allv).all(axis=1)
    zero_dir = (D == 0).all(axis=1) & ~nonfinite
    live = ~nonfinite & ~zero_dir
    disc_sign = np.zeros(n, dtype=np.int8)
    below = np.zeros(n, dtype=bool)
    above = np.zeros(n, dtype=bool)
    t = np.full(n, np.nan)
    t_lo = np.full(n, np.nan)
    t_err = np.full(n, np.inf)
    decided = ~live
    forced = fl.resolve_force(force_exact)
    f32 = prep.prec.dtype == np.float32
    ok = live.copy()
    if not f32:
        mag = np.abs(allv[:, :10])
        ok &= ((mag >= _DD_LOW) | (mag == 0)).all(axis=1) & (mag <= _DD_HIGH).all(axis=1)
    if ok.any():
        ds, dec, tt, tl, te = _dd_roots(O, D, C, r, sg, ok)
        i = np.flatnonzero(ok)
        t[i], t_lo[i], t_err[i] = tt, tl, te
        # A comparison with an endpoint is decided where |estimate - endpoint| > bound.
        est = fl.DD(
            np.where(np.isnan(tt), 0.0, tt),
            np.where(np.isnan(tl), 0.0, tl),
            np.where(np.isinf(te), 0.0, te),
        )
        lo_dd = fl.DD(*fl.two_sum(ends[0][i], ends[1][i]))
        hi_dd = fl.DD(*fl.two_sum(ends[2][i], ends[3][i]))
        s_lo, d_lo = (est - lo_dd).sign()
        s_hi, d_hi = (est - hi_dd).sign()
        root_ok = np.isfinite(te) & d_lo & d_hi
        neg = dec & (ds < 0)
        known = neg | (dec & (ds >= 0) & root_ok)
        if not forced:
            disc_sign[i] = np.where(known, ds, 0)
            below[i] = known & ~neg & (s_lo < 0)
            above[i] = known & ~neg & (s_hi > 0)
            decided[i] = known
    by_filter = decided.copy()
    for j in np.flatnonzero(~decided).tolist():
        a, h, disc = exact_sphere_row(O[j], D[j], C[j], r[j])
        disc_sign[j] = (disc > 0) - (disc < 0)
        if disc < 0:
            continue
        x_lo = mpq(float(ends[0][j])) + mpq(float(ends[1][j]))
        x_hi = mpq(float(ends[2][j])) + mpq(float(ends[3][j]))
        below[j] = compare_root(a, h, disc, int(sg[j]), x_lo) < 0
        above[j] = compare_root(a, h, disc, int(sg[j]), x_hi) > 0
    return RootPosition(
        disc_sign=disc_sign,
        below=below,
        above=above,
        t=t,
        t_lo=t_lo,
        t_err=t_err,
        zero_direction=zero_dir,
        nonfinite=nonfinite,
        filter_decided=by_filter,
        forced_exact=forced,
        precision=prep.prec,
    )
