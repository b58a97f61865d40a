"""Exact sums of float64 terms (expansions) for the filtered tier.

An expansion is a list of float64 arrays whose sum, taken exactly, is the value meant: the
pairs of :func:`~harness.oracle.filters.two_prod` of a product, the parts of a
:class:`~harness.oracle.filters.DD`, the terms of a polynomial. Where the terms cancel (a
deviation ``t d - a`` with ``t`` close to ``a / d``), rounding them one by one in
:class:`~harness.oracle.filters.DD` arithmetic loses the low parts that are the result; the
helpers here keep them.

Every helper is built on one error-free step, the pass of VecSum (:func:`distil`; Ogita,
Rump and Oishi, "Accurate sum and dot product", SIAM J. Sci. Comput. 26 (2005), Algorithm
4.1): each pass keeps the exact sum of the terms and pushes it into the last ones, after
pass k the terms but the last k are of order ``u^k`` of the sum's magnitudes (section 4).
What differs is how the terms left below are accounted for:

- :func:`compress` and :func:`expansion_sum` keep the top terms and bound the others by the
  float64 sum of their magnitudes (a few terms to carry on, or a :class:`DD` ``hi + lo``);
- :func:`exact_sum` makes two passes and sums the others in float64 into the result
  (SumK with K = 3, the same paper's Algorithm 4.8), with the bound of a recursive sum.

:func:`exact_sign` reads the sign of such a sum; :func:`round_ratio` and
:func:`rounded_ratio` give the correctly rounded float64 of its quotient by a float64.
"""

from __future__ import annotations

import numpy as np

from .filters import DD, U, midpoint_step, round_quotient, two_prod, two_sum

__all__ = [
    "compress",
    "distil",
    "exact_sign",
    "exact_sum",
    "expansion_product",
    "expansion_sum",
    "round_ratio",
    "rounded_ratio",
]


def distil(terms: list[np.ndarray], passes: int) -> list[np.ndarray]:
    """``passes`` passes of VecSum over float64 arrays: the cascade
    ``(t_i, t_(i-1)) = two_sum(t_i, t_(i-1))`` for i = 1 .. n - 1 (Ogita, Rump and Oishi
    2005, Algorithm 4.1). Every step is a :func:`~harness.oracle.filters.two_sum`, exact for
    finite float64 without overflow, so the terms returned have the exact sum of ``terms``;
    the leading part is last."""
    p = [np.asarray(t, dtype=np.float64) for t in terms]
    for _ in range(passes):
        for i in range(1, len(p)):
            p[i], p[i - 1] = two_sum(p[i], p[i - 1])
    return p


def expansion_product(xs: list[np.ndarray], ys: list[np.ndarray]) -> list[np.ndarray]:
    """The exact product of two sums of float64 arrays, ``(sum xs) (sum ys)``, as a list
    of float64 arrays that sums to it exactly: the :func:`two_prod` pair of every ``x y``.
    Assumptions: those of :func:`two_prod` for every pair (:func:`safe_degree` of the
    expression's degree)."""
    out: list[np.ndarray] = []
    for x in xs:
        for y in ys:
            out += two_prod(x, y)
    return out


def compress(
    terms: list[np.ndarray], keep: int, passes: int | None = None
) -> tuple[list[np.ndarray], np.ndarray]:
    """``(top, err)``: ``keep`` float64 arrays whose sum is within ``err`` of the exact sum
    of ``terms``.

    ``passes`` (``keep`` by default) passes of :func:`distil` gather the sum into the last
    terms; the ``keep`` last are kept and the others are bounded by the float64 sum of their
    magnitudes times ``1 + 2^-40`` (covering its roundings, each a factor ``1 - u`` at worst,
    for fewer than 2^12 terms). This keeps a polynomial of exact products to order
    ``u^keep`` for a later cancellation, with ``keep`` terms instead of all of them.
    """
    p = distil(terms, keep if passes is None else passes)
    err = np.zeros_like(p[-1])
    for x in p[: len(p) - keep]:
        err = err + np.abs(x)
    return p[len(p) - keep :], err * (1.0 + 2.0**-40)


def expansion_sum(terms: list[np.ndarray], passes: int | None = None) -> DD:
    """The exact sum ``X`` of two or more float64 arrays as a :class:`DD` ``(S, L, err)``
    with ``|S + L - X| <= err``, however much the terms cancel: :func:`compress` to two
    terms. ``S`` and ``L`` are the last two (the last two_sum made them, so ``S`` is the
    float nearest to ``S + L``); :meth:`DD.sign`'s floor absorbs underflow in ``err``.
    ``passes`` (as many as terms by default) only sets how small ``err`` gets.
    """
    (low, high), err = compress(terms, 2, len(terms) if passes is None else passes)
    return DD(high, low, err)


def exact_sum(*terms: np.ndarray) -> DD:
    """The exact sum of float64 arrays as a :class:`DD` with a rigorous error bound.

    Two passes of :func:`distil`; the terms but the last are then summed in float64 and
    joined to it by a final :func:`two_sum` (SumK with K = 3). Its bound is tighter than
    :func:`expansion_sum`'s after two passes, since the low terms go into the result.

    Error bound
    -----------
    The passes are error-free. The recursive sum of the m = n - 1 other terms errs by at
    most ``gamma(m - 1) sum |p_i|`` (Higham 2nd ed. eq. 4.4); the bound used is
    ``2 (m - 1) u`` times the float64 sum of ``|p_i|`` (that factor covers ``gamma(m - 1)``
    and the at most ``m - 1`` roundings of the sum of magnitudes, for n < 2^40). Two terms
    give an exact result (``err`` None). Assumption: no overflow (:func:`two_sum` is exact
    for all finite float64, subnormals included).
    """
    p = [np.asarray(t, dtype=np.float64) for t in terms]
    if len(p) == 1:
        return DD(p[0])
    if len(p) == 2:
        hi, lo = two_sum(p[0], p[1])
        return DD(hi, lo)
    p = distil(p, 2)
    rest = p[0]
    mag = np.abs(p[0])
    for x in p[1:-1]:
        rest = rest + x
        mag = mag + np.abs(x)
    hi, lo = two_sum(p[-1], rest)
    return DD(hi, lo, (2.0 * (len(p) - 2) * U) * mag)


def exact_sign(x: DD) -> tuple[np.ndarray, np.ndarray]:
    """:meth:`DD.sign`, also decided where the bound is 0: the value
    is then exactly ``hi + lo`` and ``hi``, the float nearest to it, has its sign."""
    s, d = x.sign()
    return s, d if x.err is None else d | (x.err == 0)


def round_ratio(num: DD, den: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(q, decided)``: the float64 nearest to ``num / den`` (ties to even) where decided,
    for a float64 divisor; unlike :func:`round_quotient` it settles exact ties.

    The test of :func:`round_quotient` (the sign of ``num - m den`` at the midpoints ``m``
    around a candidate) is evaluated exactly: ``m den`` is the four parts of
    :func:`two_prod` of ``den`` with the candidate and with the half spacing (a power of two),
    so ``num - m den`` is the exact sum of six floats (:func:`expansion_sum`), and its sign is
    certain where :func:`exact_sign` says so with ``num``'s own bound added. A sign of 0 is a
    tie, settled by parity. Undecided: a sign left uncertain, ``den`` zero or beyond
    ``[2^-900, 2^900]``, ``|num.hi|`` or ``|q|`` beyond ``[2^-900, 2^900]`` (the products
    stay normal and their :func:`two_prod` exact).
    """
    n = np.shape(num.hi)[0]
    lo = np.zeros(n) if num.lo is None else num.lo
    err = np.zeros(n) if num.err is None else num.err
    with np.errstate(all="ignore"):
        q = num.hi / den
        box = 2.0**-900, 2.0**900
        ok = np.ones(n, dtype=bool)
        for v in (den, num.hi, q):
            ok &= (np.abs(v) >= box[0]) & (np.abs(v) <= box[1])
    q = np.where(ok, q, 1.0)
    decided = np.zeros(n, dtype=bool)
    sd = np.sign(den)
    todo = np.flatnonzero(ok)
    for _ in range(3):
        if not todo.size:
            break
        qt, dt = q[todo], den[todo]
        up = np.nextafter(qt, np.inf)
        down = np.nextafter(qt, -np.inf)
        p1, p2 = two_prod(dt, qt)
        signs = []
        for h in ((up - qt) * 0.5, (down - qt) * 0.5):
            p3, p4 = two_prod(dt, h)
            s = expansion_sum([num.hi[todo], lo[todo], -p1, -p2, -p3, -p4])
            signs.append(exact_sign(DD(s.hi, s.lo, s.err + err[todo])))
        (s_hi, d_hi), (s_lo, d_lo) = signs
        sdt = sd[todo]
        q[todo], final, retry = midpoint_step(qt, up, down, s_hi * sdt, d_hi, s_lo * sdt, d_lo)
        decided[todo[final]] = True
        todo = todo[retry]
    return q, decided


def rounded_ratio(num: DD, den: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:func:`round_quotient` of ``num / den`` for a float64 divisor, then
    :func:`round_ratio` (which settles ties, at a higher cost) on the rows it left."""
    q, decided = round_quotient(num, DD(den))
    rest = np.flatnonzero(~decided)
    if rest.size:
        q2, d2 = round_ratio(num.take(rest), den[rest])
        q[rest] = np.where(d2, q2, q[rest])
        decided[rest] = d2
    return q, decided
