"""Reference-level triangle properties: ``tri.t_bound`` and ``tri.p_error`` (docs/design.md
section 5).

The error bounds of pbrt's watertight test (:func:`robustray.shapes.triangle.intersect_triangle`):
its deltaT bounds the error of the reported t and its pError box contains the exact point,
decided by the filtered triangle oracle (:func:`harness.oracle.ray_triangle`), a certified
double-double tier of their own and the exact tier behind it. The kernel's third claim, its
edge signs, is :mod:`.reference_edge_sign`'s.

Variants (see :mod:`.reference`): ``tri.p_error`` checks pbrt's ``sum b_i p_i`` box and
``tri.p_error.corrected`` :func:`robustray.shapes.triangle.hit_point_from_t`. The faithful one
fails with a documented counterexample (docs/findings.md).
"""

from __future__ import annotations

from typing import Any

import numpy as np

import robustray.shapes.triangle as rtri
from harness.oracle import expansions as xp
from harness.oracle import filters as fl
from harness.oracle.exact import scaled_ints, scaled_ints_and_scale
from harness.oracle.triangle import VERTEX, exact_core_ints, plane_crossing_dd

from .metric import Metric
from .outcome import failed_labels
from .reference import (
    DETAIL,
    FILTER_FAILED_PER_CASE,
    Evaluation,
    FaceStack,
    ReferenceProperty,
    exact_or_none,
    exact_quotient,
    filter_failed_per,
    filter_metric,
    int_ratio,
    questions_sent,
    register_reference,
)

__all__ = [
    "TRI_FAMILIES",
    "TriPError",
    "TriTBound",
    "p_error_exact",
    "p_error_filter",
]

#: The scene families of the triangle bounds.
TRI_FAMILIES = ("random", "grazing", "edge", "vertex", "far", "tiny", "sliver")


class TriTBound(ReferenceProperty):
    """pbrt's deltaT bounds the error of the reported t, and a reported hit has exact t > 0."""

    base_id = "tri.t_bound"
    claim = (
        "For every hit reported by intersect_triangle (v4 and v3 edge forms), the ray's line "
        "meets the triangle's plane at an exact t with |t - t_exact| <= delta_t and t_exact > 0."
    )
    families = TRI_FAMILIES
    cost = 2.0
    hunt_family = "grazing"
    score_description = (
        "|t - t_exact| / delta_t, or -t_exact / delta_t for a hit at or behind the origin, the "
        "larger over the faces and edge forms (exact, rounded once; inf for a hit with no "
        "exact plane point or a NaN t or bound)"
    )
    metrics = {
        "ratio": "|t - t_exact| / delta_t on hits (<= 1 when the bound holds)",
        "error_ulps": "|t - t_exact| in ulps of t",
        "oracle.filter_failed": FILTER_FAILED_PER_CASE,
        "oracle.filter_failed.t_bound": filter_failed_per(
            "judged hit whose verdict and readings", by="double-double"
        ),
    }

    def hunt_strategy(self, prec: Any) -> Any:
        """One-case ``grazing`` batches: the t error grows as the ray grazes the plane."""
        return self.hunt_family_strategy(prec)

    def score(self, case: Any, target: Any) -> float:
        """max |t - t_exact| / delta_t over the faces and edge forms of a one-case batch
        (> 1 is a violation; 0 when nothing is hit)."""
        m = self.evaluate(case).metrics["ratio"]
        return 0.0 if m.max is None else float(m.max)

    def evaluate(self, batch: Any) -> Evaluation:
        stack = FaceStack.of(batch)
        n = stack.n
        violated = np.zeros(n, dtype=bool)
        score = np.full(n, np.nan)
        metrics: dict[str, Metric] = {}
        answer: dict[str, Any] = {}
        orcs = []
        unsure = []
        # signature: per edge form, which part of the claim fails on some face
        fails = {
            (form, part): np.zeros(n, dtype=bool)
            for form in ("v4", "v3")
            for part in _T_BOUND_PARTS
        }
        orc = stack.oracle(batch.prec)
        cache = _crossing_cache(stack.n * stack.faces)  # shared by the edge forms
        for form in ("v4", "v3"):
            hits = stack.hits(form, batch.prec)
            bad_all, ratio_all, ulps_all, tier_all, worse_all, parts_all = _t_bound_rows(
                stack.o, stack.d, stack.p0, stack.p1, stack.p2, hits, orc, cache
            )
            orcs.append(orc)  # once per form, as each form is judged against it
            for f in range(stack.faces):
                rows = stack.face(f)
                h, bad = hits.hit[rows], bad_all[rows]
                score = np.fmax(score, worse_all[rows])
                for part, failed in parts_all.items():
                    fails[form, part] |= failed[rows]
                violated |= bad
                on = np.flatnonzero(h)  # the hit rows: the cases the readings belong to
                metrics.setdefault("ratio", Metric()).add(ratio_all[rows][h], rows=on)
                metrics.setdefault("error_ulps", Metric()).add(ulps_all[rows][h], rows=on)
                metrics[f"violated.{form}"] = metrics.get(f"violated.{form}", Metric()).merge(
                    Metric.of(bad.astype(np.int64))
                )
                unsure.append(tier_all[rows][h])
                if f == 0:
                    answer[f"{form}.hit"], answer[f"{form}.t"] = h, hits.t[rows]
                    answer[f"{form}.delta_t"] = hits.delta_t[rows]
        metrics["oracle.filter_failed"] = filter_metric(*orcs)
        metrics["oracle.filter_failed.t_bound"] = questions_sent(unsure)
        return Evaluation(
            violated=violated,
            score=score,
            metrics=metrics,
            oracle={"t_exact_face0": orc.take(np.arange(n)).t} if DETAIL.get() else {},
            answer=answer,
            signature={
                "sub_claim": failed_labels(
                    (f"{form}.{part}", m) for (form, part), m in fails.items()
                )
            },
        )


def _t_bound_rows(o, d, p0, p1, p2, hits, orc, cache=None):
    """tri.t_bound's verdict and readings on the rows ``hits`` reports hit, (N,) each:
    (violated, |t - t_exact| / delta_t, |t - t_exact| / ulp(t), decided by the exact tier,
    score).

    The filter (:func:`_t_bound_filter`) decides what it can; the exact tier (``mpq``,
    :meth:`~harness.oracle.TriangleResult.t_at`) the rest, and every row when
    :func:`harness.oracle.force_exact` is on. The score of a violated row,
    ``max(|t - t_exact|, -t_exact) / delta_t`` (inf without an exact plane point or with a NaN
    t or bound; NaN on the other rows), is always computed exactly: violations are rare."""
    n = o.shape[0]
    bad = np.zeros(n, dtype=bool)
    ratio = np.full(n, np.nan)
    ulps = np.full(n, np.nan)
    exact_tier = np.zeros(n, dtype=bool)
    rows = np.flatnonzero(hits.hit)
    if not rows.size:
        parts = {k: np.zeros(n, dtype=bool) for k in _T_BOUND_PARTS}
        return bad, ratio, ulps, exact_tier, np.full(n, np.nan), parts
    t, dt = hits.t[rows], hits.delta_t[rows]
    with np.errstate(invalid="ignore"):
        spacing = np.abs(np.spacing(t))
    rest = rows
    if not fl.exact_forced():
        dec, b, r, u = _t_bound_filter(
            o[rows],
            d[rows],
            p0[rows],
            p1[rows],
            p2[rows],
            t,
            dt,
            spacing,
            orc.code[rows],
            rows,
            cache,
        )
        got = rows[dec]
        bad[got], ratio[got], ulps[got] = b[dec], r[dec], u[dec]
        rest = rows[~dec]
        spacing = spacing[~dec]
    exact_tier[rest] = True
    if rest.size:
        parts = (x[rest] for x in (o, d, p0, p1, p2))
        bad[rest], ratio[rest], ulps[rest] = _t_bound_exact(
            *parts, hits.t[rest], hits.delta_t[rest], spacing, orc.has_plane_point[rest]
        )
    return (bad, ratio, ulps, exact_tier, *_t_bound_scores(hits, orc, np.flatnonzero(bad)))


def _t_bound_exact(o, d, p0, p1, p2, t, dt, spacing, plane):
    """The exact tier of :func:`_t_bound_rows` on m hit rows: (violated, |t - t_exact| /
    delta_t, |t - t_exact| / ulp(t)), each (m,).

    The coordinates of a row are integers at one scale (:func:`~harness.oracle.exact.
    scaled_ints`), so ``t_exact = num / den`` with exact integers
    (:func:`~harness.oracle.triangle.exact_core_ints`; the scale cancels), and t, delta_t
    and ulp(t) are integers ``J`` at a scale ``2^S`` of their own: then ``|t - t_exact| =
    |J_t 2^S den - num| / |den|``, and each reading is a quotient of integers, which
    Python's int division rounds correctly (:func:`~.reference.int_ratio`: 0 for a zero
    error, inf over a zero bound). A row without an exact plane point or with a NaN t or
    bound is violated and has no reading (NaN)."""
    m = o.shape[0]
    bad = np.ones(m, dtype=bool)
    ratio = np.full(m, np.nan)
    ulps = np.full(m, np.nan)
    with np.errstate(invalid="ignore"):
        fine = plane & np.isfinite(t) & np.isfinite(dt)
    rows = np.flatnonzero(fine)
    if not rows.size:
        return bad, ratio, ulps
    cols = [x[rows].astype(np.float64) for x in (o, d, p0, p1, p2)]
    core = exact_core_ints(scaled_ints(np.concatenate(cols, axis=1)))
    num, den = core["num"], core["den"]
    readings = np.stack([x[rows].astype(np.float64) for x in (t, dt, spacing)], axis=1)
    J, S = scaled_ints_and_scale(readings)
    up = np.maximum(S, 0).astype(object)  # t den - num = (J_t den 2^up - num 2^down) 2^S'
    down = np.maximum(-S, 0).astype(object)
    err = np.abs(((J[:, 0] * den) << up) - (num << down))
    abs_den = np.abs(den) << up
    t_pos = (num * den) > 0
    bounds = J[:, 1] * abs_den
    bad[rows] = (err > bounds) | ~t_pos
    ratio[rows] = [int_ratio(a, b) for a, b in zip(err.tolist(), bounds.tolist(), strict=True)]
    ulps[rows] = [
        int_ratio(a, b) for a, b in zip(err.tolist(), (J[:, 2] * abs_den).tolist(), strict=True)
    ]
    return bad, ratio, ulps


#: The parts of tri.t_bound's claim a violated row can fail (its failure signature).
_T_BOUND_PARTS = ("no_plane_point", "t_error_over_delta_t", "t_exact_not_positive")


def _t_bound_scores(hits, orc, rows):
    """tri.t_bound's score on the violated ``rows`` (see :func:`_t_bound_rows`), (N,) float64
    with NaN elsewhere, and which parts of the claim (:data:`_T_BOUND_PARTS`) each fails,
    (N,) bool each: both exact."""
    n = hits.hit.shape[0]
    score = np.full(n, np.nan)
    parts = {k: np.zeros(n, dtype=bool) for k in _T_BOUND_PARTS}
    if not rows.size:
        return score, parts
    t_ex = orc.t_at(rows)
    tt, dt_q = exact_or_none(hits.t[rows]), exact_or_none(hits.delta_t[rows])
    for k, i in enumerate(rows.tolist()):
        if t_ex[k] is None or tt[k] is None or dt_q[k] is None:
            score[i] = np.inf
            parts["no_plane_point"][i] = True
        else:
            err = abs(tt[k] - t_ex[k])
            parts["t_error_over_delta_t"][i] = err > dt_q[k]
            parts["t_exact_not_positive"][i] = t_ex[k] <= 0
            score[i] = exact_quotient(max(err, -t_ex[k]), dt_q[k])
    return score, parts


def _t_bound_filter(o, d, p0, p1, p2, t, dt, spacing, code, rows=None, cache=None):
    """The filtered tier of :func:`_t_bound_rows` on m hit rows: (decided, violated,
    ratio, error_ulps), each (m,).

    With ``t_exact = num / den`` (:func:`~harness.oracle.triangle.plane_crossing_dd` for
    float32; for float64, whose t cancels 52 bits of ``t den``, :func:`_t_error_terms`) and
    ``e = t den - num = (t - t_exact) den``: the claim fails where ``|e| - delta_t |den| > 0``
    or ``num den <= 0`` (``t_exact <= 0``), and the readings are the correctly rounded
    ``|e| / (delta_t |den|)`` and ``|e| / (ulp(t) |den|)``
    (:func:`~harness.oracle.filters.round_quotient`). Every sign and rounding is certified
    by :class:`~harness.oracle.filters.DD` (error bounds there; degree 4 in the inputs, whose
    range :func:`~harness.oracle.filters.safe_degree` checks); a row where one is not, or
    without a plane point, a finite t or a finite bound, is left undecided. ``rows`` (the
    rows' indices in the batch's face stack) and ``cache`` (:func:`_crossing_cache`) keep the
    float64 crossing terms of each row for the next edge form: they do not depend on it."""
    m = t.size
    decided = np.zeros(m, dtype=bool)
    bad = np.zeros(m, dtype=bool)
    ratio = np.full(m, np.nan)
    ulps = np.full(m, np.nan)
    t64, dt64, sp64 = (x.astype(np.float64) for x in (t, dt, spacing))
    wide = [x.astype(np.float64) for x in (o, d, p0, p1, p2)]
    with np.errstate(invalid="ignore"):
        ok = (code <= VERTEX) & np.isfinite(t64) & np.isfinite(dt64) & np.isfinite(sp64)
    is32 = t.dtype == np.float32
    ok &= fl.safe_degree(*wide, t64, dt64, sp64, degree=4, float32=is32)
    idx = np.flatnonzero(ok)
    if not idx.size:
        return decided, bad, ratio, ulps
    with np.errstate(all="ignore"):
        if is32:
            num, den = plane_crossing_dd(*(w[idx] for w in wide))
            e = fl.DD(t64[idx]) * den - num
        else:
            # A float64 t has 52 bits that cancel in t den - num: double-double num and den
            # leave the readings' rounding undecided; (o + t d - p0) . n from exact terms
            # does not.
            num, den, e = _t_error(_cached_terms(wide, idx, rows, cache), t64[idx])
        sn, dn = num.sign()
        sd, dd_ = den.sign()
        # e has degree 4 (t . den) and 3 (num): exactly 0 below the inputs' grid (an exact t).
        zero = fl.zero_threshold(fl.grid_exponent(*(w[idx] for w in wide), t64[idx]), 3, 4)
        se, de = e.sign(zero)
        abs_e, abs_den = e.times_sign(se), den.times_sign(sd)
        so, do = (abs_e - abs_den * dt64[idx]).sign()
        r, dr = fl.round_quotient(abs_e, abs_den * dt64[idx], zero)
        u, du = fl.round_quotient(abs_e, abs_den * sp64[idx], zero)
    known = dn & dd_ & (sd != 0) & de & do & dr & du
    decided[idx] = known
    bad[idx] = (so > 0) | (sn.astype(np.int16) * sd <= 0)
    ratio[idx], ulps[idx] = r, u
    return decided, bad, ratio, ulps


def _crossing_cache(n: int) -> dict[str, np.ndarray]:
    """An empty store of :func:`_crossing_terms` for n rows (the rays against the faces of a
    :class:`~.reference.FaceStack`)."""
    return {"terms": np.zeros((8, n)), "done": np.zeros(n, dtype=bool)}


def _cached_terms(wide, idx, rows, cache):
    """:func:`_crossing_terms` of the rows ``idx`` of ``wide`` (o, d, p0, p1, p2), taken
    from ``cache`` where a previous call computed them (``rows``: the batch indices of
    ``wide``'s rows; no cache: computed)."""
    if cache is None:
        return _crossing_terms(*(w[idx] for w in wide))
    at = rows[idx]
    new = np.flatnonzero(~cache["done"][at])
    if new.size:
        cache["terms"][:, at[new]] = _crossing_terms(*(w[idx[new]] for w in wide))
        cache["done"][at[new]] = True
    return cache["terms"][:, at]


def _crossing_terms(O, D, P0, P1, P2):
    """``num`` and ``den`` of the exact ``t_exact = num / den`` to order ``u^3``, for
    float64 rows where a t has cancelled 52 bits of ``t den`` against ``num``: an (8, m)
    array of num's three terms, its bound, den's three terms and its bound
    (:func:`_t_error` forms ``e = t den - num`` from them).

    ``num = A_0 . n`` and ``den = d . n`` with ``A_0 = p0 - o`` and ``n = (p1 - p0) x (p2 -
    p0)`` (the quantities of :func:`~harness.oracle.triangle.plane_crossing_dd`: ``A_0 .
    (A_1 x A_2) = A_0 . n``). The differences are exact pairs
    (:func:`~harness.oracle.filters.two_sum`); each ``n_k`` (16 exact products), ``num``
    and ``den`` (the exact products of their terms) are compressed to three terms
    (:func:`~harness.oracle.expansions.compress`), and ``e`` is the
    :func:`~harness.oracle.expansions.exact_sum` of ``t`` times den's terms (exact pairs)
    minus num's.

    Error bound
    -----------
    Each compression is within its bound (order ``u^3`` of its value), propagated through
    the products as ``sum_k (sum |x_k terms|) err(n_k)``; the bound's own roundings are
    absorbed by DD.sign's factor 2. Degree 3 in the inputs (4 with t in :func:`_t_error`):
    the caller checks :func:`~harness.oracle.filters.safe_degree`."""
    prod = xp.expansion_product

    def diff(P, Q, k):
        return list(fl.two_sum(P[:, k], -Q[:, k]))

    e1 = [diff(P1, P0, k) for k in range(3)]
    e2 = [diff(P2, P0, k) for k in range(3)]
    n = [
        xp.compress(prod(e1[i], e2[j]) + prod([-x for x in e1[j]], e2[i]), 3)
        for i, j in ((1, 2), (2, 0), (0, 1))
    ]

    def dot(vec):  # (terms, bound) of sum_k vec_k . n_k
        terms, err = xp.compress([x for k in range(3) for x in prod(vec[k], n[k][0])], 3)
        for k in range(3):
            mag = np.abs(vec[k][0])
            for x in vec[k][1:]:
                mag = mag + np.abs(x)
            err = err + mag * n[k][1]
        return terms, err

    num_t, num_err = dot([diff(P0, O, k) for k in range(3)])
    den_t, den_err = dot([[D[:, k]] for k in range(3)])
    return np.stack([*num_t, num_err, *den_t, den_err])


def _as_dd(parts, err):
    """The exact sum of ``parts`` as a :class:`~harness.oracle.filters.DD` whose bound also
    carries ``err`` (what the parts themselves are off by)."""
    total = xp.exact_sum(*parts)
    return fl.DD(total.hi, total.lo, err if total.err is None else total.err + err)


def _t_error(terms, t):
    """``num``, ``den`` and ``e = t den - num`` as :class:`~harness.oracle.filters.DD`
    values from :func:`_crossing_terms` (``e`` the exact sum of ``t`` times den's terms,
    exact pairs, minus num's, with the propagated bound ``|t| err(den) + err(num)``)."""
    num_t, num_err, den_t, den_err = list(terms[0:3]), terms[3], list(terms[4:7]), terms[7]
    e_t = [*xp.expansion_product(den_t, [t]), *(-x for x in num_t)]
    bound = np.abs(t) * den_err + num_err
    return _as_dd(num_t, num_err), _as_dd(den_t, den_err), _as_dd(e_t, bound)


def _p_deviations(terms, o, d, p):
    """``num``, ``den`` and, per component k, ``w_k = (o_k - p_k) den + num d_k = (p_exact_k -
    p_k) den`` as :class:`~harness.oracle.filters.DD` values from :func:`_crossing_terms`
    (float64 rows (m, 3) ``o``, ``d``, ``p``).

    Error bound
    -----------
    ``o_k - p_k`` is an exact pair (:func:`~harness.oracle.filters.two_sum`); its products
    with den's terms and num's terms' products with ``d_k`` are exact pairs
    (:func:`~harness.oracle.expansions.expansion_product`), summed exactly
    (:func:`~harness.oracle.expansions.exact_sum`). What num's and den's terms are off by
    propagates as ``|o_k - p_k| err(den) + |d_k| err(num)``; the bound's own roundings are
    absorbed by DD.sign's factor 2, as in :func:`_crossing_terms`. Degree 4 in the inputs:
    the caller checks :func:`~harness.oracle.filters.safe_degree`."""
    num_t, num_err, den_t, den_err = list(terms[0:3]), terms[3], list(terms[4:7]), terms[7]
    deviations = []
    for k in range(3):
        gap = list(fl.two_sum(o[:, k], -p[:, k]))
        parts = [*xp.expansion_product(den_t, gap), *xp.expansion_product(num_t, [d[:, k]])]
        bound = (np.abs(gap[0]) + np.abs(gap[1])) * den_err + np.abs(d[:, k]) * num_err
        deviations.append(_as_dd(parts, bound))
    return _as_dd(num_t, num_err), _as_dd(den_t, den_err), deviations


class TriPError(ReferenceProperty):
    """pbrt's pError box contains the exact ray/plane intersection point."""

    base_id = "tri.p_error"
    has_corrected = True
    claim = (
        "For every hit reported by intersect_triangle, |p - p_exact| <= p_error componentwise, "
        "where p_exact = o + t_exact d is the exact intersection of the ray with the plane "
        "(faithful: pbrt's sum b_i p_i box; corrected: hit_point_from_t)."
    )
    families = TRI_FAMILIES
    cost = 2.0
    metrics = {
        "ratio": "max_k |p_k - p_exact_k| / p_error_k on hits (<= 1 when the bound holds)",
        "oracle.filter_failed": FILTER_FAILED_PER_CASE,
        "oracle.filter_failed.p_error": filter_failed_per(
            "judged hit whose verdict and reading", by="double-double"
        ),
    }
    score_description = (
        "max_k |p_k - p_exact_k| / p_error_k, the larger over the faces (float64 reading; inf "
        "for a hit with no exact plane point or a NaN point or bound)"
    )

    def evaluate(self, batch: Any) -> Evaluation:
        stack = FaceStack.of(batch)
        n = stack.n
        violated = np.zeros(n, dtype=bool)
        score = np.full(n, np.nan)
        ratio = Metric()
        unsure = []
        answer: dict[str, Any] = {}
        # signature: which components of the box miss the exact point (on some face)
        fails = {k: np.zeros(n, dtype=bool) for k in ("no_plane_point", "x", "y", "z")}
        orc = stack.oracle(batch.prec)
        hits = stack.hits("v4", batch.prec)
        o, d, p0, p1, p2 = stack.o, stack.d, stack.p0, stack.p1, stack.p2
        if self.variant == "faithful":
            p, pe = hits.p, hits.p_error
        else:
            p, pe = rtri.hit_point_from_t(o, d, hits, prec=batch.prec)
        bad_all, worst_all, missing_all, tier_all = _p_error_rows(
            o, d, p0, p1, p2, p, pe, hits.hit, orc
        )
        for f in range(stack.faces):
            face = stack.face(f)
            h, bad, worst = hits.hit[face], bad_all[face], worst_all[face]
            violated |= bad
            score = np.fmax(score, np.where(missing_all[face], np.inf, worst))
            # The sub-claims, exactly, on the violated rows only (violations are rare).
            rows = np.flatnonzero(bad)
            if rows.size:
                at = rows + f * n  # the rows in the stack
                *_, miss, comp = p_error_exact(
                    *(x[at] for x in (o, d, p0, p1, p2, p, pe)),
                    orc.has_plane_point[at],
                    parts=True,
                )
                fails["no_plane_point"][rows] |= miss
                for k in range(3):
                    fails["xyz"[k]][rows] |= comp[:, k]
            ratio.add(worst[h], rows=np.flatnonzero(h))
            unsure.append(tier_all[face][h])
            if f == 0:
                answer.update({"hit": h, "p": p[face], "p_error": pe[face], "t": hits.t[face]})
        return Evaluation(
            violated=violated,
            score=np.where(violated, score, np.nan),
            metrics={
                "ratio": ratio,
                "oracle.filter_failed": filter_metric(orc),
                "oracle.filter_failed.p_error": questions_sent(unsure),
            },
            oracle={"t_exact_face0": orc.take(np.arange(n)).t} if DETAIL.get() else {},
            answer=answer,
            signature={"component": failed_labels(fails.items())},
        )


def _p_error_rows(o, d, p0, p1, p2, p, pe, hit, orc):
    """tri.p_error's verdict and reading on the rows ``hit``, (N,) each: (violated,
    max_k |p_k - p_exact_k| / p_error_k, a hit without an exact plane point or with a NaN
    point or bound (violated, no reading), decided by the exact tier).

    The filter (:func:`p_error_filter`) decides what it can; the exact tier (``mpq``,
    :meth:`~harness.oracle.TriangleResult.t_at`) the rest, and every row when
    :func:`harness.oracle.force_exact` is on."""
    n = o.shape[0]
    bad = np.zeros(n, dtype=bool)
    worst = np.full(n, np.nan)
    missing = np.zeros(n, dtype=bool)
    exact_tier = np.zeros(n, dtype=bool)
    rest = np.flatnonzero(hit)
    if rest.size and not fl.exact_forced():
        dec, b, w = p_error_filter(
            *(x[rest] for x in (o, d, p0, p1, p2, p, pe)), orc.has_plane_point[rest]
        )
        got = rest[dec]
        bad[got], worst[got] = b[dec], w[dec]
        rest = rest[~dec]
    exact_tier[rest] = True
    if rest.size:
        parts = (x[rest] for x in (o, d, p0, p1, p2, p, pe))
        bad[rest], worst[rest], missing[rest] = p_error_exact(*parts, orc.has_plane_point[rest])
    return bad, worst, missing, exact_tier


def p_error_exact(o, d, p0, p1, p2, p, pe, plane, *, parts=False):
    """The exact tier of :func:`_p_error_rows` on m hit rows: (violated, worst ratio,
    missing), each (m,); with ``parts``, also (m, 3) bool: which components fail.

    Every input of a row is an integer at one scale (:func:`~harness.oracle.exact.scaled_ints`),
    ``num`` and ``den`` of ``t_exact`` are exact integers
    (:func:`~harness.oracle.triangle.exact_core_ints`), and so is ``w_k = (o_k - p_k) den +
    num d_k = (p_exact_k - p_k) den``: component k fails where ``|w_k| > p_error_k |den|``
    and its ratio is ``|w_k| / (p_error_k |den|)``, a quotient of integers of degree 4 (the
    scale cancels), which Python's int division rounds correctly. A ratio past the float64
    range reads as +-inf; a zero bound reads 0 for a zero deviation and inf otherwise. Rows
    without an exact plane point or with a non-finite point or bound are ``missing``:
    violated, no reading."""
    m = o.shape[0]
    with np.errstate(invalid="ignore"):
        finite = plane & np.isfinite(p).all(axis=1) & np.isfinite(pe).all(axis=1)
    missing = ~finite
    bad = missing.copy()
    worst = np.full(m, np.nan)
    comp = np.zeros((m, 3), dtype=bool)
    rows = np.flatnonzero(finite)
    if not rows.size:
        return (bad, worst, missing, comp) if parts else (bad, worst, missing)
    cols = [x[rows].astype(np.float64) for x in (o, d, p0, p1, p2, p, pe)]
    I = scaled_ints(np.concatenate(cols, axis=1))
    core = exact_core_ints(I[:, :15])
    num, den = core["num"], core["den"]
    abs_den = np.abs(den)
    ratios = []
    fails = np.zeros(rows.size, dtype=bool)
    for k in range(3):
        w = np.abs((I[:, k] - I[:, 15 + k]) * den + num * I[:, 3 + k])
        bound = I[:, 18 + k] * abs_den
        comp[rows, k] = (w > bound).astype(bool)
        fails |= comp[rows, k]
        ratios.append([int_ratio(a, b) for a, b in zip(w.tolist(), bound.tolist(), strict=True)])
    bad[rows] = fails
    worst[rows] = np.max(np.array(ratios, dtype=np.float64), axis=0)
    return (bad, worst, missing, comp) if parts else (bad, worst, missing)


def p_error_filter(o, d, p0, p1, p2, p, pe, plane):
    """The filtered tier of :func:`_p_error_rows` on m hit rows: (decided, violated, worst
    ratio), each (m,).

    With ``t_exact = num / den`` (:func:`~harness.oracle.triangle.plane_crossing_dd`) and
    ``w_k = (o_k - p_k) den + num d_k = (p_exact_k - p_k) den``: component k fails where
    ``|w_k| - p_error_k |den| > 0``, and its ratio is the correctly rounded
    ``|w_k| / (p_error_k |den|)`` (:func:`~harness.oracle.filters.round_quotient`); the
    largest of the three correctly rounded ratios is the correctly rounded largest ratio
    (rounding is monotone), the exact tier's reading.

    Error bound
    -----------
    ``o_k - p_k`` is an exact :func:`~harness.oracle.filters.two_sum`; ``num`` and ``den``
    carry the bounds of :func:`plane_crossing_dd`; every product and sum after them the
    :class:`~harness.oracle.filters.DD` bound of its operation. ``w_k`` and ``p_error_k
    den`` have degree 4 in the inputs, checked by
    :func:`~harness.oracle.filters.safe_degree`. ``w_k`` is exactly 0 below the inputs'
    grid threshold of degree 4 (:func:`~harness.oracle.filters.zero_threshold`: a point
    computed exactly). A row is undecided where a sign or a rounding is not certified, or
    it has no exact plane point, a non-finite point or bound, or a negative bound component
    (those are left to the exact tier); a zero bound component is decided by the sign of
    ``w_k`` alone, and a component in which the three vertices agree by comparing ``p_k``
    with them (the plane is ``x_k = p0_k``: ``p_exact_k`` is that value)."""
    m = o.shape[0]
    decided = np.zeros(m, dtype=bool)
    bad = np.zeros(m, dtype=bool)
    worst = np.full(m, np.nan)
    wide = [x.astype(np.float64) for x in (o, d, p0, p1, p2, p)]
    e64 = pe.astype(np.float64)
    with np.errstate(invalid="ignore"):
        ok = plane & np.isfinite(wide[5]).all(axis=1) & np.isfinite(e64).all(axis=1)
        ok &= (e64 >= 0).all(axis=1)
    ok &= fl.safe_degree(*wide, e64, degree=4, float32=p.dtype == np.float32)
    idx = np.flatnonzero(ok)
    if not idx.size:
        return decided, bad, worst
    ow, dw, pw, ew = (x[idx] for x in (wide[0], wide[1], wide[5], e64))
    p0w, p1w, p2w = (x[idx] for x in wide[2:5])
    known = np.ones(idx.size, dtype=bool)
    fails = np.zeros(idx.size, dtype=bool)
    ratios = []
    with np.errstate(all="ignore"):
        if p.dtype == np.float32:
            num, den = plane_crossing_dd(*(w[idx] for w in wide[:5]))
            deviations = [den * (fl.DD(ow[:, k]) - pw[:, k]) + num * dw[:, k] for k in range(3)]
        else:
            # A float64 hit point cancels about 52 bits of o_k den + num d_k: the
            # double-double num and den leave its sign undecided; their exact terms do not.
            num, den, deviations = _p_deviations(
                _crossing_terms(*(w[idx] for w in wide[:5])), ow, dw, pw
            )
        sd, dd_ = den.sign()
        known &= dd_ & (sd != 0)
        abs_den = den.times_sign(sd)
        zero = fl.zero_threshold(fl.grid_exponent(*(w[idx] for w in wide)), 4, 4)
        for k, w in enumerate(deviations):
            sw, dw_ = w.sign(zero)
            abs_w = w.times_sign(sw)
            bound = abs_den * ew[:, k]
            so, do = (abs_w - bound).sign()
            r, dr = fl.round_quotient(abs_w, bound, zero)
            # A zero bound component holds only for a zero deviation: the reading is then 0,
            # else inf (the exact tier's int_ratio), both decided by the sign of w_k.
            flat = ew[:, k] == 0
            so = np.where(flat, np.abs(sw), so)
            r = np.where(flat, np.where(sw == 0, 0.0, np.inf), r)
            decided_k = dw_ & (do | flat) & (dr | flat)
            # A triangle whose vertices share coordinate k lies in the plane x_k = that
            # value, so p_exact_k is it exactly (an exact zero no bounded sum certifies).
            shared = (p0w[:, k] == p1w[:, k]) & (p0w[:, k] == p2w[:, k])
            on_plane = shared & (pw[:, k] == p0w[:, k])
            off_flat = shared & ~on_plane & flat
            so = np.where(on_plane, -1, np.where(off_flat, 1, so))
            r = np.where(on_plane, 0.0, np.where(off_flat, np.inf, r))
            known &= decided_k | on_plane | off_flat
            fails |= so > 0
            ratios.append(r)
    decided[idx] = known
    bad[idx] = fails
    worst[idx] = np.maximum.reduce(ratios)
    return decided, bad, worst


register_reference(TriTBound, TriPError)
