"""Reference-level sphere properties: ``sphere.t_bound`` and ``sphere.p_error``.

Both check :func:`robustray.shapes.sphere.intersect_sphere` in its two faithful variants,
``"v4"`` (pbrt-v4, Interval) and ``"v3"`` (pbrt-v3, EFloat), on the sphere families
(``sphere_random``, ``sphere_far``, ``sphere_tangent``), in both precisions, and decide every
claim exactly: a certified double-double filter first (:func:`harness.oracle.root_position`
for the roots, :func:`_p_error_filter` for the boxes), the exact tier (``gmpy2.mpq`` and
integers; roots by exact comparisons of squares, as in
``tests/properties/test_sphere_vs_oracle.py``) on what it leaves, the fraction recorded as
``oracle.filter_failed``. A sphere centred at c (the scene's vertex 0) is intersected
through ``object_from_world = translate(-c)``, whose matrix is exact, so the exact
object-space ray is ``(o - c, d)`` and the exact answers are those of
:func:`harness.oracle.ray_sphere`; a whole batch goes through one call with a row-wise
transform (one such matrix per ray).

pbrt-v3's t interval is not an enclosure (pbrt-v3#44: its double discriminant ignores the
coefficients' error; docs/findings.md, "Ray/sphere"), so the faithful ``sphere.t_bound``
*fails* in a campaign, with the failures counted under ``violated.v3`` and none under
``violated.v4``. That is a finding about pbrt, shown in the report, not a harness defect.
``sphere.p_error`` holds for both variants away from the poles (pbrt's ``x = 1e-5 r`` pole fix
breaks it in float64 only on rays through the poles, which these families do not aim at).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from gmpy2 import mpq

import robustray.shapes.sphere as rsph
from harness.oracle import expansions as xp
from harness.oracle import filters as fl
from harness.oracle import ray_sphere, root_position, sqrt_enclosure
from harness.oracle.exact import scaled_ints_and_scale
from harness.oracle.sphere import exact_sphere_row, root_estimate_exact_disc
from robustray.floats import ulp_distance
from robustray.transform import Transform

from .metric import Metric
from .outcome import failed_labels
from .reference import (
    DETAIL,
    Evaluation,
    ReferenceProperty,
    batch_rays,
    filter_failed_per,
    int_ratio,
    questions_sent,
    register_reference,
    violated_per,
)

__all__ = ["SPHERE_FAMILIES", "SpherePError", "SphereTBound", "p_error_exact", "sphere_hits"]

_VARIANTS = ("v4", "v3")
#: The scene families of the sphere properties.
SPHERE_FAMILIES = ("sphere_random", "sphere_far", "sphere_tangent")


def sphere_hits(batch: Any, variant: str):
    """intersect_sphere on every ray of a sphere batch, and the centres and radii.

    Returns (hits fields as (N, ...) arrays in a dict, centres (N, 3), radii (N,)). One call
    with a row-wise transform: ``translate(-centre)`` per ray (its matrix, entry for entry),
    the identity where the centre is the origin, so each row is what a call per scene gives.
    """
    prec = batch.prec
    n, r = batch.n_cases, batch.rays_per_scene
    o, d, tm = batch_rays(batch)
    rad = np.repeat(batch.extras["radius"], r)
    centre = np.repeat(batch.vertices[:, 0, :], r, axis=0)
    placed = centre.any(axis=1)[:, None]
    m = np.tile(np.eye(4, dtype=prec.dtype), (n, 1, 1))
    m_inv = m.copy()
    # translate(delta) stores delta and -delta; delta = -centre, both negations exact.
    m[:, :3, 3] = np.where(placed, -centre, 0)
    m_inv[:, :3, 3] = np.where(placed, centre, 0)
    wto = Transform(m, m_inv, prec=prec)
    h = rsph.intersect_sphere(o, d, tm, rad, object_from_world=wto, variant=variant, prec=prec)
    fields = (
        "hit",
        "t",
        "t_low",
        "t_high",
        "t_offset",
        "root",
        "p",
        "p_error",
        "p_object",
        "p_error_object",
    )
    return {f: getattr(h, f) for f in fields}, centre, rad


def _root_value(sign: int, a, h, disc) -> mpq:
    """The root to within 2^-80 (the midpoint of a certified enclosure of sqrt(disc) of width
    2^-bits, with bits raised by -log2(a) so that the division by a keeps the width), for
    metrics only: the verdicts use the exact comparisons of :func:`~harness.oracle.compare_root`."""
    lo, hi = sqrt_enclosure(disc, 82 + max(0, -math.floor(math.log2(a))))
    s = (lo + hi) / 2
    return (-h + sign * s) / a


class SphereTBound(ReferenceProperty):
    """The exact root pbrt chose lies in the returned t interval (pbrt's t_offset convention)."""

    base_id = "sphere.t_bound"
    claim = (
        "For every hit reported by intersect_sphere (v4 and v3), the ray has an exact root and "
        "the root pbrt chose (t0 or t1) lies in [t_offset + t_low, t_offset + t_high] "
        "(v4: t_offset = 0; v3 measures t from its advanced origin)."
    )
    families = SPHERE_FAMILIES
    cost = 2.0
    hunt_family = "sphere_random"
    metrics = {
        "ratio.<variant>": "|t_exact - midpoint| / half-width of [lo, hi] on hits (<= 1 "
        "when the interval encloses the root)",
        "position.<variant>": "(t_exact - lo) / (hi - lo) on hits: where the root lies in the "
        "interval (in [0, 1] when it holds)",
        "width_ulps.<variant>": "floats from t_low to t_high on hits",
        "outside.<variant>": "max(lo - t_exact, t_exact - hi) / (hi - lo): > 0 when violated",
        "no_root.<variant>": "1 where a hit was reported but the exact discriminant is < 0",
        "violated.<variant>": violated_per("variant"),
    }
    score_description = (
        "max(lo - t_exact, t_exact - hi) / (hi - lo), the larger over v4 and v3 (float64 "
        "reading; inf for a hit without an exact root or with a non-finite interval)"
    )

    def hunt_strategy(self, prec: Any) -> Any:
        """One-case ``sphere_random`` batches (pbrt's random spheres and rays)."""
        return self.hunt_family_strategy(prec)

    def score(self, case: Any, target: Any) -> float:
        """max over v4 and v3 of max(lo - t_exact, t_exact - hi) / (hi - lo): negative inside
        the interval, > 0 a violation (inf for a hit without an exact root); -1 on a miss."""
        s = float(self.evaluate(case).oracle["outside_score"][0])
        return -1.0 if s == -math.inf else s

    def evaluate(self, batch: Any) -> Evaluation:
        n = batch.n_cases
        o, d, _ = batch_rays(batch)
        violated = np.zeros(n, dtype=bool)
        metrics: dict[str, Metric] = {}
        answer: dict[str, Any] = {}
        score = np.full(n, -np.inf)
        violation_score = np.full(n, np.nan)
        fails = []  # signature: per variant, which part of the claim fails
        for variant in _VARIANTS:
            hits, centre, rad = sphere_hits(batch, variant)
            h = hits["hit"]
            rows = np.flatnonzero(h)
            sign = np.where(hits["root"][rows] == 0, -1, 1)
            off, t_lo, t_hi = (hits[f][rows] for f in ("t_offset", "t_low", "t_high"))
            pos_of = root_position(
                o[rows],
                d[rows],
                centre[rows],
                rad[rows],
                sign,
                (off, t_lo),
                (off, t_hi),
                prec=batch.prec,
            )
            unb = pos_of.nonfinite | pos_of.zero_direction
            no_r = ~unb & (pos_of.disc_sign < 0)
            lo_b, hi_b = ~unb & pos_of.below, ~unb & pos_of.above
            pos_r, out_r = _t_readings(o, d, centre, rad, rows, sign, off, t_lo, t_hi, pos_of)
            out_r = np.where(no_r, np.inf, np.where(unb, np.nan, out_r))
            pos_r = np.where(no_r | unb, np.nan, pos_r)
            bad = np.zeros(n, dtype=bool)
            no_root, unbounded_, below, above = (np.zeros(n, dtype=bool) for _ in range(4))
            pos, outside = np.full(n, np.nan), np.full(n, np.nan)
            bad[rows] = unb | no_r | lo_b | hi_b
            no_root[rows], unbounded_[rows], below[rows], above[rows] = no_r, unb, lo_b, hi_b
            pos[rows], outside[rows] = pos_r, out_r
            violated |= bad
            fails += [
                (f"{variant}.{part}", m)
                for part, m in (
                    ("not_finite", unbounded_),
                    ("no_root", no_root),
                    ("root_below_low", below),
                    ("root_above_high", above),
                )
            ]
            score = np.fmax(score, outside)
            # A hit with no finite interval to measure is as far outside as it gets.
            violation_score = np.fmax(
                violation_score, np.where(bad & np.isnan(outside), np.inf, outside)
            )
            metrics[f"violated.{variant}"] = Metric.of(bad.astype(np.int64))
            # Readings of a subset of the cases name their cases through ``rows``.
            measured, beside = h & ~np.isnan(pos), h & ~np.isnan(outside)
            on, on_pos, on_out = np.flatnonzero(h), np.flatnonzero(measured), np.flatnonzero(beside)
            metrics[f"no_root.{variant}"] = Metric.of(no_root[h].astype(np.int64), rows=on)
            metrics[f"position.{variant}"] = Metric.of(pos[measured], rows=on_pos)
            # |t_exact - midpoint| / half-width: <= 1 when the interval encloses the root.
            metrics[f"ratio.{variant}"] = Metric.of(np.abs(2 * pos[measured] - 1), rows=on_pos)
            metrics[f"outside.{variant}"] = Metric.of(outside[beside], rows=on_out)
            lo_f = np.where(h, hits["t_low"], 0).astype(batch.prec.dtype)
            hi_f = np.where(h, hits["t_high"], 0).astype(batch.prec.dtype)
            metrics[f"width_ulps.{variant}"] = Metric.of(
                np.asarray(ulp_distance(lo_f, hi_f)).astype(np.float64)[h], rows=on
            )
            for f in ("hit", "t", "t_low", "t_high", "t_offset", "root"):
                answer[f"{variant}.{f}"] = hits[f]
        oracle: dict[str, Any] = {"outside_score": score}
        if DETAIL.get():  # the exact coefficients, for one case's description
            ex = ray_sphere(o, d, centre, rad, batch.tmax.reshape(n), prec=batch.prec)
            oracle.update(disc=ex.disc, a=ex.a, h=ex.h)
        return Evaluation(
            violated=violated,
            score=np.where(violated, violation_score, np.nan),
            metrics=metrics,
            oracle=oracle,
            answer=answer,
            signature={"sub_claim": failed_labels(fails)},
        )


#: An estimate of the root serves the readings where its proven bound is within this
#: fraction of the interval's width: the readings are then within 2^-50 of the exact ratios
#: (before their own two roundings).
_READING_BOUND = 2.0**-50


def _t_readings(o, d, centre, rad, rows, sign, off, t_lo, t_hi, pos_of):
    """(position, outside) readings of the hits ``rows`` (float64, (len(rows),)):
    ``(t - lo) / (hi - lo)`` and ``max(lo - t, t - hi) / (hi - lo)`` for the exact root
    ``t``; where ``hi <= lo``, ``outside`` is 0 inside the interval and inf outside (from
    the exact verdicts) and ``position`` NaN. Meaningful only where the root is real (the
    caller masks the others).

    ``t`` is, first choice first, the filter's double-double estimate
    (:func:`~harness.oracle.root_position`) or the estimate from the exact integer
    coefficients (:func:`~harness.oracle.sphere.root_estimate_exact_disc`, where ``D``
    cancels too much for the first), each where its proven bound is within 2^-50 of the
    interval's width, and the root of :func:`_root_value` (exact rationals, within 2^-83)
    elsewhere: the choice depends on the inputs alone, never on which tier decided the
    verdicts. From an estimate, ``t - lo`` and ``hi - t`` are double-double differences
    rounded once and ``hi - lo`` is exact (Sterbenz: the endpoints are within a factor 2)
    or rounded once."""
    m = rows.size
    pos = np.full(m, np.nan)
    outside = np.full(m, np.nan)
    live = ~(pos_of.nonfinite | pos_of.zero_direction) & (pos_of.disc_sign >= 0)
    width = t_hi.astype(np.float64) - t_lo.astype(np.float64)
    wide = t_hi.astype(np.float64) > t_lo.astype(np.float64)
    flat = live & ~wide
    outside[flat] = np.where(pos_of.below[flat] | pos_of.above[flat], np.inf, 0.0)
    est_t, est_lo, est_err = pos_of.t.copy(), pos_of.t_lo.copy(), pos_of.t_err.copy()
    want = live & wide
    with np.errstate(invalid="ignore"):
        near = want & (est_err <= _READING_BOUND * width)
    redo = np.flatnonzero(want & ~near)
    if redo.size:
        r = rows[redo]
        tt, tl, te = root_estimate_exact_disc(
            o[r].astype(np.float64),
            d[r].astype(np.float64),
            centre[r].astype(np.float64),
            rad[r].astype(np.float64),
            sign[redo],
        )
        est_t[redo], est_lo[redo], est_err[redo] = tt, tl, te
        with np.errstate(invalid="ignore"):
            near[redo] = te <= _READING_BOUND * width[redo]
    if near.any():
        k = np.flatnonzero(near)
        est = fl.DD(est_t[k], est_lo[k])
        o64 = off[k].astype(np.float64)
        from_lo = (est - fl.DD(*fl.two_sum(o64, t_lo[k].astype(np.float64)))).hi
        to_hi = (fl.DD(*fl.two_sum(o64, t_hi[k].astype(np.float64))) - est).hi
        pos[k] = from_lo / width[k]
        outside[k] = np.maximum(-from_lo, -to_hi) / width[k]
    for j in np.flatnonzero(want & ~near).tolist():
        a, hh, disc = exact_sphere_row(o[rows[j]], d[rows[j]], centre[rows[j]], rad[rows[j]])
        t_ex = _root_value(int(sign[j]), a, hh, disc)
        oq = mpq(float(off[j]))
        lo, hi = oq + mpq(float(t_lo[j])), oq + mpq(float(t_hi[j]))
        pos[j] = float((t_ex - lo) / (hi - lo))
        outside[j] = float(max(lo - t_ex, t_ex - hi) / (hi - lo))
    return pos, outside


def p_error_exact(hits: dict, centre: np.ndarray, rad: np.ndarray, hit: np.ndarray):
    """sphere.p_error's verdict and readings on the rows ``hit``, (N,) each: (violated,
    object_ratio, world_ratio, missing: a hit with a non-finite point, bound, centre or
    radius, violated with no readings, and the parts of the claim that fail: a dict of (N,)
    bool "not_finite", "object" (the object box misses the sphere) and "world" (the world box
    misses a witness's image)).

    Exact, vectorised: every input of a row is an integer at one scale ``2^S``
    (:func:`~harness.oracle.exact.scaled_ints_and_scale`), and every quantity below is an
    integer polynomial of degree <= 2 in them. The object box ``p +- e`` meets the sphere
    iff ``min |x|^2 <= r^2 <= max |x|^2`` over the box (per component: 0 where the box
    straddles 0, else the smaller square; the larger square); the world box must contain
    the exact images ``x + c`` of the box's nearest point and farthest corner (the inverse
    of ``translate(-c)``). Readings: ``world_ratio = max(0, dev_k / e_k)`` over both
    witnesses, a quotient of integers at one scale (Python's int division rounds correctly:
    the float64 of the exact ratio); ``object_ratio`` is ``fl(| |p|^2 - r^2 |) / (2 r)``
    over ``sqrt(sum e_k^2)`` in float64, the exact ``| |p|^2 - r^2 |`` rounded once
    (``2^(2S)`` applied by an int division, so subnormal results round once too)."""
    n = hit.shape[0]
    fields = ("p_object", "p_error_object", "p", "p_error")
    cols = [np.asarray(hits[f], dtype=np.float64) for f in fields]
    cols += [np.asarray(centre, np.float64), np.asarray(rad, np.float64).reshape(n, 1)]
    bad = np.zeros(n, dtype=bool)
    missing = np.zeros(n, dtype=bool)
    obj_ratio = np.full(n, np.nan)
    world_ratio = np.full(n, np.nan)
    with np.errstate(invalid="ignore"):
        finite = np.concatenate([np.isfinite(c) for c in cols], axis=1).all(axis=1)
    missing[hit & ~finite] = True
    bad |= missing
    part = {"not_finite": missing.copy(), "object": np.zeros(n, bool), "world": np.zeros(n, bool)}
    rows = np.flatnonzero(hit & finite)
    if not rows.size:
        return bad, obj_ratio, world_ratio, missing, part
    I, S = scaled_ints_and_scale(np.concatenate([c[rows] for c in cols], axis=1))
    P, E, PW, EW, C, R = I[:, 0:3], I[:, 3:6], I[:, 6:9], I[:, 9:12], I[:, 12:15], I[:, 15]
    lo, hi = P - E, P + E
    sq_lo, sq_hi = lo * lo, hi * hi
    straddle = ((lo <= 0) & (hi >= 0)).astype(bool)
    r2 = R * R
    lo2 = np.where(straddle, 0, np.minimum(sq_lo, sq_hi)).sum(axis=1)
    hi2 = np.maximum(sq_lo, sq_hi).sum(axis=1)
    ok = ((lo2 <= r2) & (r2 <= hi2)).astype(bool)
    part["object"][rows] = ~ok
    world_ok = np.ones(rows.size, dtype=bool)
    near = np.where(straddle, 0, np.where((lo > 0).astype(bool), lo, hi))
    far = np.where((np.abs(hi) >= np.abs(lo)).astype(bool), hi, lo)
    worst = np.zeros(rows.size)
    for w in (near, far):
        dev = np.abs(w + C - PW)
        world_ok &= ~(dev > EW).astype(bool).any(axis=1)
        for k in range(3):
            ratio = [
                int_ratio(a, b) for a, b in zip(dev[:, k].tolist(), EW[:, k].tolist(), strict=True)
            ]
            worst = np.maximum(worst, np.array(ratio, dtype=np.float64))
    part["world"][rows] = ~world_ok
    bad[rows] = ~(ok & world_ok)
    world_ratio[rows] = worst
    gap = np.abs((P * P).sum(axis=1) - r2)
    dist = np.array(
        [_scaled_float(g, 2 * s) for g, s in zip(gap.tolist(), S.tolist(), strict=True)]
    )
    obj_ratio[rows] = _object_ratio(dist, cols[5][rows, 0], cols[1][rows])
    return bad, obj_ratio, world_ratio, missing, part


def _object_ratio(gap: np.ndarray, r: np.ndarray, e: np.ndarray) -> np.ndarray:
    """``gap / (2 r)`` over ``sqrt(e_x^2 + e_y^2 + e_z^2)`` in float64 (left to right; inf
    for a zero reach and a nonzero gap, 0 for both zero): ``gap`` is ``| |p|^2 - r^2 |``
    rounded once, whichever tier computed it, so the reading is the same."""
    reach = np.sqrt(e[:, 0] * e[:, 0] + e[:, 1] * e[:, 1] + e[:, 2] * e[:, 2])
    dist = gap / (2 * r)
    with np.errstate(divide="ignore", invalid="ignore"):
        obj = np.where(reach != 0, dist / np.where(reach != 0, reach, 1), 0.0)
    return np.where((reach == 0) & (dist != 0), np.inf, obj)


def _p_error_filter(hits: dict, centre: np.ndarray, rad: np.ndarray, hit: np.ndarray, prec):
    """The double-double filter of :func:`p_error_exact`: ``(decided, bad, object_ratio,
    world_ratio, part)`` (N,) each, meaningful on the rows ``decided`` (finite hits whose
    verdict and readings it settled; the exact tier takes the others).

    Every quantity of the claim is exact or a polynomial of degree <= 2 in the inputs:
    ``p -+ e`` are exact double-doubles (:func:`~harness.oracle.filters.two_sum`); which
    endpoint is nearest to 0 follows from their signs, the farthest is ``p + e`` iff
    ``p e >= 0``; ``|x|^2`` of both witnesses and ``r^2`` are double-double sums with
    running bounds, the world deviations ``dev = w + c - p_w`` and ``|p|^2 - r^2`` sums of
    exact terms by :func:`~harness.oracle.expansions.expansion_sum` (they cancel to a relative
    u), all decided by :func:`~harness.oracle.expansions.exact_sign` (``|dev| <= e_w`` as the
    two signs of ``e_w -+ dev``). Readings: ``dev / e_w`` and ``| |p|^2 - r^2 |`` rounded once by
    :func:`~harness.oracle.expansions.rounded_ratio` and
    :func:`~harness.oracle.filters.round_quotient` (undecided where they cannot certify the
    rounding). Inputs admitted by :func:`~harness.oracle.filters.safe_degree` of degree 2.
    """
    n = hit.shape[0]
    fields = ("p_object", "p_error_object", "p", "p_error")
    P, E, PW, EW = (np.asarray(hits[f], dtype=np.float64) for f in fields)
    C = np.asarray(centre, np.float64)
    R = np.asarray(rad, np.float64)
    decided = np.zeros(n, dtype=bool)
    bad = np.zeros(n, dtype=bool)
    obj_ratio = np.full(n, np.nan)
    world_ratio = np.full(n, np.nan)
    part = {
        "not_finite": np.zeros(n, bool),
        "object": np.zeros(n, bool),
        "world": np.zeros(n, bool),
    }
    with np.errstate(invalid="ignore"):
        finite = np.isfinite(np.concatenate([P, E, PW, EW, C, R[:, None]], axis=1)).all(axis=1)
    rows = hit & finite
    rows &= fl.safe_degree(P, E, PW, EW, C, R, degree=2, float32=prec.dtype == np.float32)
    i = np.flatnonzero(rows)
    if not i.size:
        return decided, bad, obj_ratio, world_ratio, part
    p, e, pw, ew, c, r = P[i], E[i], PW[i], EW[i], C[i], R[i]
    lo = [fl.DD(*fl.two_sum(p[:, k], -e[:, k])) for k in range(3)]
    hi = [fl.DD(*fl.two_sum(p[:, k], e[:, k])) for k in range(3)]
    zero = np.zeros(i.size)

    def pick(mask, x, y):
        # The double-double x where mask, else y (both exact).
        return fl.DD(np.where(mask, x.hi, y.hi), np.where(mask, x.lo, y.lo))

    near, far = [], []
    for k in range(3):
        lo_pos, hi_neg = lo[k].hi > 0, hi[k].hi < 0
        straddle = ~lo_pos & ~hi_neg
        near.append(pick(straddle, fl.DD(zero, zero), pick(lo_pos, lo[k], hi[k])))
        far.append(pick(np.sign(p[:, k]) * np.sign(e[:, k]) >= 0, hi[k], lo[k]))
    rd = fl.DD(r)
    r2 = rd * rd
    lo2 = near[0] * near[0] + near[1] * near[1] + near[2] * near[2]
    hi2 = far[0] * far[0] + far[1] * far[1] + far[2] * far[2]
    s_in, d_in = (r2 - lo2).sign()
    s_out, d_out = (hi2 - r2).sign()
    known = d_in & d_out
    ok_obj = (s_in >= 0) & (s_out >= 0)

    # The six deviations (two witnesses, three components) side by side, one pass for all.
    def six(cols):
        return np.concatenate(cols)

    terms = [
        six([w[k].hi for w in (near, far) for k in range(3)]),
        six([w[k].lo for w in (near, far) for k in range(3)]),
        six([c[:, k] for _ in range(2) for k in range(3)]),
        six([-pw[:, k] for _ in range(2) for k in range(3)]),
    ]
    ew6 = six([ew[:, k] for _ in range(2) for k in range(3)])
    dev = xp.expansion_sum(terms)
    s_dev, d_dev = xp.exact_sign(dev)
    s_up, d_up = xp.exact_sign(fl.DD(ew6) - dev)
    s_dn, d_dn = xp.exact_sign(fl.DD(ew6) + dev)
    q, d_q = xp.rounded_ratio(dev.times_sign(s_dev), ew6)
    # over a zero bound the reading is inf, 0 for a zero deviation (int_ratio's)
    no_bound = ew6 == 0
    q = np.where(s_dev == 0, 0.0, np.where(no_bound, np.inf, q))
    good = d_up & d_dn & d_dev & (d_q | (s_dev == 0) | no_bound)
    known &= good.reshape(6, -1).all(axis=0)
    world_ok = ((s_up >= 0) & (s_dn >= 0)).reshape(6, -1).all(axis=0)
    worst = np.maximum(q.reshape(6, -1).max(axis=0), 0.0)
    squares = [x for k in range(3) for x in fl.two_prod(p[:, k], p[:, k])]
    gap = xp.expansion_sum(squares + [-r2.hi, -r2.lo], passes=3)
    s_gap, d_gap = xp.exact_sign(gap)
    whole = gap.err == 0
    g_val, d_g = fl.round_quotient(gap.times_sign(s_gap), fl.DD(np.ones(i.size)))
    # With no other term left, S is fl(S + L) of the exact sum: its rounding, ties included.
    known &= d_gap & (d_g | whole | (s_gap == 0))
    g_val = np.where(s_gap == 0, 0.0, np.where(whole, np.abs(gap.hi), g_val))
    decided[i] = known
    bad[i] = ~(ok_obj & world_ok)
    part["object"][i] = ~ok_obj
    part["world"][i] = ~world_ok
    world_ratio[i] = worst
    obj_ratio[i] = _object_ratio(g_val, r, e)
    return decided, bad, obj_ratio, world_ratio, part


def _scaled_float(x: int, e: int) -> float:
    """The float64 nearest to ``x 2^e`` (one rounding; OverflowError past the range)."""
    return float(x << e) if e >= 0 else x / (1 << -e)


class SpherePError(ReferenceProperty):
    """pbrt's sphere pError boxes meet the exact sphere (object and world space)."""

    base_id = "sphere.p_error"
    claim = (
        "For every hit reported by intersect_sphere (v4 and v3), the object-space box "
        "p_object +- p_error_object meets the exact sphere, and the world box p +- p_error "
        "contains the exact world images of the object box's nearest point and farthest "
        "corner (one inside or on, one outside or on the sphere), so it meets the world sphere."
    )
    families = SPHERE_FAMILIES
    cost = 2.0
    metrics = {
        "object_ratio.<variant>": "||p_object| - r| / |p_error_object| (the point's distance "
        "from the sphere in units of the box's reach)",
        "world_ratio.<variant>": "max_k |image_k - p_k| / p_error_k over both witnesses",
        "violated.<variant>": violated_per("variant"),
        "oracle.filter_failed": filter_failed_per("judged hit whose verdict and readings"),
    }
    score_description = (
        "the larger of object_ratio and world_ratio, over v4 and v3 (float64 reading; inf for "
        "a hit with a non-finite point or bound)"
    )

    def evaluate(self, batch: Any) -> Evaluation:
        n = batch.n_cases
        violated = np.zeros(n, dtype=bool)
        score = np.full(n, np.nan)
        metrics: dict[str, Metric] = {}
        answer: dict[str, Any] = {}
        fails = []  # signature: per variant, which box fails
        failed = []  # per judged hit: 1 where the filter left it to the exact tier
        for variant in _VARIANTS:
            hits, centre, rad = sphere_hits(batch, variant)
            h = hits["hit"]
            with np.errstate(all="ignore"):  # rows past the range go to the exact tier
                decided, bad, obj_ratio, world_ratio, part = _p_error_filter(
                    hits, centre, rad, h, batch.prec
                )
            if fl.exact_forced():
                decided[:] = False
            failed.append(~decided[h])
            bad_x, obj_x, world_x, missing, part_x = p_error_exact(hits, centre, rad, h & ~decided)
            rest = ~decided
            bad[rest], obj_ratio[rest], world_ratio[rest] = bad_x[rest], obj_x[rest], world_x[rest]
            for key, m in part_x.items():
                part[key][rest] = m[rest]
            worse = np.fmax(obj_ratio, world_ratio)
            score = np.fmax(score, np.where(missing, np.inf, np.where(bad, worse, np.nan)))
            violated |= bad
            fails += [(f"{variant}.{k}", m) for k, m in part.items()]
            metrics[f"violated.{variant}"] = Metric.of(bad.astype(np.int64))
            on = np.flatnonzero(h)
            metrics[f"object_ratio.{variant}"] = Metric.of(obj_ratio[h], rows=on)
            metrics[f"world_ratio.{variant}"] = Metric.of(world_ratio[h], rows=on)
            for f in ("hit", "p", "p_error", "p_object", "p_error_object"):
                answer[f"{variant}.{f}"] = hits[f]
        metrics["oracle.filter_failed"] = questions_sent(failed)
        return Evaluation(
            violated=violated,
            score=score,
            metrics=metrics,
            oracle={"centre": centre, "radius": rad},
            answer=answer,
            signature={"box": failed_labels(fails)},
        )


register_reference(SphereTBound, SpherePError)
