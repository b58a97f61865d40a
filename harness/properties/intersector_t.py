"""Intersector-level properties of the reported t: its accuracy and its range.

``tri.t_accuracy`` (the reported t against the exact t of the reported face), ``tri.tmax`` (no
hit beyond tmax) and ``tri.behind_origin`` (no hit at or behind the ray's origin), each
judging every reported hit through :func:`.intersector.judge_reported_hits` with the t
tolerance of :mod:`.tolerances`.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from harness.oracle.triangle import INTERIOR, VERTEX

from .base import register
from .intersector import (
    IntersectorEvaluation,
    IntersectorProperty,
    JudgedHits,
    NearestHits,
    answered,
    case_variant,
    judge_reported_hits,
    nearest_filtered,
    ray_detail,
)
from .scenes import Flat, SceneRunner, face_oracle
from .tolerances import ulp32

__all__ = ["BehindOrigin", "TAccuracy", "TMax", "ray_triangle_rows"]


# ---- tri.t_accuracy ------------------------------------------------------------------------


class TAccuracy(IntersectorProperty):
    id = "tri.t_accuracy"
    claim = (
        "The reported t is within t_cond times the problem's conditioning plus t_ulps ulps "
        "of the exact t of the reported face."
    )
    families = ("random", "grazing", "far", "tiny", "sliver")
    metrics = {
        "error_ulps": "|t - exact t| in float32 ulps of the exact t",
        "error_over_conditioning": "|t - exact t| / conditioning (how many one-ulp input "
        "perturbations' worth of error)",
        "error_over_tolerance": "|t - exact t| / t tolerance (above 1 is a violation)",
    }
    hunt_family = "grazing"
    score_description = (
        "|t - exact t| / t tolerance (float64 reading; above 1 for every violation, inf for a "
        "non-finite reported t)"
    )

    def hunt_strategy(self, prec: Any) -> Any:
        """One-case ``grazing`` batches: the t error of a float method grows as the ray
        approaches the plane, and the strategy shrinks on the angle to it."""
        return self.hunt_family_strategy(prec)

    def score(self, case: Any, target: Any) -> float:
        """The case's |t - exact t| / t tolerance (> 1 is a violation; 0 on a miss, inf on a
        non-finite reported t)."""
        m = self.evaluate(case, target, detail=False).metrics.get("error_over_tolerance")
        return 0.0 if m is None or m.max is None else float(m.max)

    def evaluate(self, batch, target, detail):
        flat, ans, ev = answered(batch, target)
        violated = ev.violated
        tr = ans.t
        hits = judge_reported_hits(
            self.tolerances,
            flat,
            ans,
            select=lambda res, rows: res.has_plane_point,
            against=np.where(np.isfinite(tr), tr, np.nan),
        )
        info: dict[str, Any] = {}
        if hits is not None:
            # offset = t - t_reported, to the nearest float64 (exact sign; |offset| is the
            # float64 reading of the exact error)
            finite = np.isfinite(tr[hits.rows])
            violated[hits.rows] = ~finite | (np.isfinite(hits.tolerance) & hits.beyond(0))
            why = np.where(
                finite, np.where(hits.offset < 0, "t_too_large", "t_too_small"), "t_not_finite"
            )
            err = hits.readings = np.where(finite, np.abs(hits.offset), np.inf)
            _why_judged(ev, hits, why)
            with np.errstate(all="ignore"):
                ev.scored(hits.rows, np.where(np.isinf(err), np.inf, err / hits.tolerance))
                ev.metric("error_ulps", err / ulp32(hits.t64), hits.rows)
                ev.metric("error_over_conditioning", err / hits.conditioning, hits.rows)
                ev.metric("error_over_tolerance", err / hits.tolerance, hits.rows)
            if hits.rows[0] == 0:
                info = {
                    "exact_t": hits.t_exact(0),
                    "conditioning": float(hits.conditioning[0]),
                    "t_tolerance": float(hits.tolerance[0]),
                    "error": float(err[0]),
                }
        if detail:
            ev.show(flat, ans, info)
        return ev


# ---- tri.tmax ------------------------------------------------------------------------------


class TMax(IntersectorProperty):
    """Reported hits beyond tmax.

    tmax is the family's where it is finite (``near_tmax`` sets it a gap above or below the
    exact t of the crossing); on an unbounded ray it is derived from the exact nearest t:
    the largest float32 below it, or the largest at or below half of it, chosen per case by
    :func:`case_variant` (meta signature ``tmax_rule``).
    """

    id = "tri.tmax"
    claim = (
        "No reported hit lies beyond tmax by more than the t tolerance (the family's finite "
        "tmax, else tmax set just below the exact nearest t, or at half of it)."
    )
    families = ("random", "grazing", "far", "edge", "near_tmax")
    metrics = {
        "overshoot_over_tolerance": "for hits whose exact t exceeds tmax: (t - tmax) / t tolerance",
    }
    score_description = (
        "how far beyond tmax the reported hit lies, (t - tmax) / t tolerance (float64 reading; "
        "above 1 for every violation)"
    )

    def contract_reason(self, contract):
        """A target without a per-ray tmax (``tmax: none``) has nothing to honour."""
        return None if contract.has_tmax else "contract: tmax none (the target takes no tmax)"

    def evaluate(self, batch, target, detail):
        flat = Flat.of(batch)
        runner = SceneRunner(batch, target)
        T = flat.T.copy()
        given = np.isfinite(flat.T)
        # the exact nearest t only where tmax is derived from it (and for the detail of row 0)
        asked = ~given
        asked[0] |= detail
        ask = np.flatnonzero(asked)
        if ask.size:
            faces = flat.per_face(ask, T=None)
            # the pairs' answers are asked of one result (pair j * n + k: face j, row ask[k])
            index = np.arange(flat.F * ask.size).reshape(flat.F, ask.size)
            near = nearest_filtered(flat, ask, faces.hit, (faces.result, index))
        else:
            near = nearest_filtered(flat, ask, np.zeros((flat.F, 0), bool))
        variant = case_variant(flat, 2)
        derive = np.flatnonzero((near.face >= 0) & ~given[ask])  # indices into ask
        below = derive[variant[ask[derive]] == 0]
        half = derive[variant[ask[derive]] != 0]
        T[ask[below]] = _pred32(near, below)
        T[ask[half]] = _floor32_half(near, half)
        ans = runner.intersect(batch.origins, batch.directions, T.reshape(flat.S, flat.R))
        violated = np.zeros(flat.N, bool)
        ev = IntersectorEvaluation(flat.N, violated)
        ev.unanswered_by(ans)
        rule = np.where(
            given, "family_tmax", np.where(variant == 0, "just_below_nearest_t", "half_nearest_t")
        )

        def beyond(res, rows):
            # exact t > tmax: for tmax > 0, 0 < t (the oracle without tmax) but not 0 < t <=
            # tmax (with it); for tmax <= 0 the sign of the rounded t - tmax
            Tr = T[rows]
            within = face_oracle(flat, ans.prim[rows], rows, T=Tr)[0].in_range
            out = res.in_range & ~within & np.isfinite(Tr)
            low = np.flatnonzero(res.has_plane_point & np.isfinite(Tr) & (Tr <= 0))
            if low.size:
                out[low] = res.t_sign(low, Tr[low]) > 0
            return out

        # offset: t - tmax to the nearest float64, the reading of the overshoot
        reported = np.flatnonzero(ans.hit)
        held = None  # the reported pairs' answers where every row was asked about above
        if ask.size == flat.N:
            held = faces.result.take(ans.prim[reported] * flat.N + reported)
        hits = judge_reported_hits(
            self.tolerances, flat, ans, select=beyond, against=T, reported=held
        )
        info = _reported_t_info(hits)
        if hits is not None:
            finite = np.isfinite(hits.tolerance)
            violated[hits.rows] = ~finite | hits.beyond(1)
            with np.errstate(all="ignore"):
                hits.readings = np.where(finite, hits.offset / hits.tolerance, np.inf)
            why = np.where(finite, "beyond_tmax", "beyond_tmax_tolerance_not_finite")
            _why_judged(ev, hits, why, tmax_rule=rule[hits.rows])
            ev.scored(hits.rows, hits.readings)
            ev.metric("overshoot_over_tolerance", hits.readings, hits.rows)
        if detail:
            nearest_t = near.t_exact(0)  # row 0 is ask[0]
            ev.show(flat, ans, {"nearest_t": nearest_t, "tmax_used": T[0], **info}, T=None)
            ev.target["tmax_given"] = T[0]
        return ev


def _pred32(near: NearestHits, k: np.ndarray) -> np.ndarray:
    """The largest float32 strictly below the exact positive nearest t of rows ``k``: from
    the float32 nearest to its float64 reading, stepped down while not below t and up while
    the next float32 is still below it, each step an exact comparison
    (:meth:`NearestHits.compare`)."""
    with np.errstate(over="ignore"):
        c = near.t64[k].astype(np.float32)
    down = np.arange(k.size)
    while down.size:
        down = down[near.compare(k[down], c[down].astype(np.float64)) <= 0]
        c[down] = np.nextafter(c[down], np.float32(-np.inf))
    up = np.arange(k.size)
    while up.size:
        nxt = np.nextafter(c[up], np.float32(np.inf))
        go = near.compare(k[up], nxt.astype(np.float64)) > 0
        up = up[go]
        c[up] = nxt[go]
    return c


def _floor32_half(near: NearestHits, k: np.ndarray) -> np.ndarray:
    """The largest float32 at or below half the exact nearest t of rows ``k`` (t / 2 - c has
    the sign of t - 2 c, and 2 c is exact)."""
    with np.errstate(over="ignore"):
        c = (near.t64[k] / 2).astype(np.float32)
    down = np.arange(k.size)
    while down.size:
        down = down[near.compare(k[down], 2 * c[down].astype(np.float64)) < 0]
        c[down] = np.nextafter(c[down], np.float32(-np.inf))
    return c


# ---- tri.behind_origin ---------------------------------------------------------------------


class BehindOrigin(IntersectorProperty):
    """Reported hits at or behind the ray's origin.

    On a target whose ray interval is closed at 0 (contract ``t_min: closed``) a hit at
    exactly t = 0 is that convention, a convention event; t < 0 still fails.
    """

    id = "tri.behind_origin"
    claim = (
        "No reported hit has exact t = 0 (the origin on the face) or exact t < 0 beyond the "
        "t tolerance (rays reversed, started at a vertex, or at an exact point of a face)."
    )
    families = ("random", "edge", "vertex", "grazing", "near_origin")
    metrics = {
        "behind_over_tolerance": "for reported hits with exact t <= 0: -t / t tolerance (0 for "
        "hits at exactly t = 0)",
    }
    score_description = (
        "how far behind the origin the reported hit lies, -t / t tolerance (float64 reading; "
        "0 for a hit at exactly t = 0)"
    )

    @staticmethod
    def rays(batch, flat: Flat) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The modified rays, (N, 3) each, and the derivation per row (a name).

        Per row, v = :func:`case_variant` (0..8) picks the derivation. v % 3 == 0: the
        direction reversed (the crossing moves to -t; ``"reversed"``); 1: the origin moved
        to vertex v // 3 of face 0 (t = 0 on every face touching it; ``"origin_at_vertex"``);
        2: the origin moved to the exact crossing point on face 0 when that point is a
        float32 point (``"origin_on_crossing"``), else reversed as in 0.
        """
        O, D = flat.O.copy(), flat.D.copy()
        vv = case_variant(flat, 9)
        v = vv % 3
        rev = v == 0
        for k in range(3):
            pick = np.flatnonzero((v == 1) & (vv // 3 == k))
            O[pick] = flat.face_rows(np.zeros(pick.size, np.int64), pick)[k]
        two = np.flatnonzero(v == 2)
        if two.size:
            res = ray_triangle_rows(flat, two)
            P = res.point32(np.arange(two.size))
            moved = (res.code >= INTERIOR) & (res.code <= VERTEX) & ~np.isnan(P).any(axis=1)
            O[two[moved]] = P[moved]
            rev[two] = ~moved
        with np.errstate(all="ignore"):
            D[rev] = -D[rev]  # exact: negation
        how = np.where(rev, "reversed", np.where(v == 1, "origin_at_vertex", "origin_on_crossing"))
        return O, D, how

    def evaluate(self, batch, target, detail):
        flat = Flat.of(batch)
        O, D, how = self.rays(batch, flat)
        S, R = flat.S, flat.R
        runner = SceneRunner(batch, target)
        ans = runner.intersect(O.reshape(S, R, 3), D.reshape(S, R, 3), batch.tmax)
        violated = np.zeros(flat.N, bool)
        closed = runner.contract.closed_at_zero
        conventions = np.zeros(flat.N, bool)
        ev = IntersectorEvaluation(flat.N, violated, conventions=conventions)
        ev.unanswered_by(ans)
        # exact t <= 0: a plane point, not 0 < t (the oracle is asked without tmax); offset
        # is t to the nearest float64 (0 exactly where t = 0)
        hits = judge_reported_hits(
            self.tolerances,
            flat,
            ans,
            select=lambda res, rows: res.has_plane_point & ~res.in_range,
            O=O,
            D=D,
        )
        if hits is not None:
            at_zero = hits.offset == 0
            finite = np.isfinite(hits.tolerance)
            convention = at_zero & closed
            conventions[hits.rows] = convention
            bad = ~finite | at_zero | hits.beyond(-1)
            violated[hits.rows] = bad & ~convention
            with np.errstate(all="ignore"):
                reading = np.where(at_zero, 0.0, -hits.offset / hits.tolerance)
            hits.readings = np.where(finite | convention, reading, np.inf)
            why = np.where(at_zero, "at_origin", "behind_origin")
            _why_judged(ev, hits, why, derivation=how[hits.rows])
            ev.scored(hits.rows, hits.readings)
            ev.metric("behind_over_tolerance", hits.readings, hits.rows)
        info = _reported_t_info(hits)
        if detail:
            ev.show(flat, ans, {"ray_used": ray_detail(O, D, flat.T, 0), **info}, O=O, D=D)
        return ev


def _why_judged(ev: IntersectorEvaluation, hits: JudgedHits, why: np.ndarray, **extra) -> None:
    """Signature of the violated judged hits: the sub-claim (``why``, one per judged hit), the
    reported face's oracle kind, and ``extra`` columns (one value per judged hit)."""
    bad = ev.violated[hits.rows]
    ev.why(
        hits.rows[bad],
        sub_claim=np.asarray(why)[bad],
        reported_face_kind=hits.face_kind[bad],
        **{k: np.asarray(v)[bad] for k, v in extra.items()},
    )


def _reported_t_info(hits: JudgedHits | None) -> dict[str, Any]:
    """describe_case's detail of a judged hit on row 0: its face's exact t and tolerance."""
    if hits is None or hits.rows[0] != 0:
        return {}
    return {"reported_face_t": hits.t_exact(0), "t_tolerance": float(hits.tolerance[0])}


def ray_triangle_rows(flat: Flat, rows: np.ndarray):
    """The oracle's result of face 0 (tmax unbounded) for ``rows``."""
    return face_oracle(flat, np.zeros(rows.size, np.int64), rows)[0]


for _cls in (TAccuracy, TMax, BehindOrigin):
    register(_cls())
