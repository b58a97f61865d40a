"""Intersector-level properties of each ray's answer: hits, misses, the nearest face.

``tri.interior_hit``, ``tri.clear_miss``, ``tri.watertight_edge``, ``tri.watertight_vertex``,
``mesh.no_leak``, ``tri.nearest``, ``tri.degenerate`` and ``ray.nonfinite``, on the semantics
and tolerances of :mod:`.intersector`; the claims on the reported t are in
:mod:`.intersector_t`.
"""

from __future__ import annotations

import math
from typing import Any, ClassVar

import numpy as np
from gmpy2 import mpq

from harness.oracle import filters as fl
from harness.oracle import to_float64
from harness.oracle.crossing import EDGE as CROSS_EDGE
from harness.oracle.crossing import INSIDE_MESH, NO_WINDING
from harness.oracle.crossing import VERTEX as CROSS_VERTEX
from harness.oracle.triangle import DEGENERATE, INTERIOR, KINDS, MISS, PARALLEL, plane_t_above
from robustray.precision import FLOAT32

from .base import register
from .intersector import (
    IntersectorEvaluation,
    IntersectorProperty,
    answer_detail,
    answered,
    hit_pairs,
    nearest_filtered,
    nearest_rows,
    ray_detail,
    t_tolerance_rows,
)
from .scenes import Flat, SceneRunner, crossing_rows, face_oracle, nonfinite_rays
from .tolerances import edge_margins, interior_margins, magnitude, ulp32

__all__ = [
    "ClearMiss",
    "Degenerate",
    "InteriorHit",
    "Nearest",
    "NoLeak",
    "NonFinite",
    "WatertightEdge",
    "WatertightVertex",
]


# ---- tri.interior_hit ----------------------------------------------------------------------


class InteriorHit(IntersectorProperty):
    id = "tri.interior_hit"
    claim = (
        "A ray whose exact crossing lies inside a triangle, clear of its edges and of the "
        "ray's ends by the documented tolerances, is reported as a hit (no false miss)."
    )
    families = ("random", "grazing", "far", "tiny", "sliver", "axis", "near_origin", "near_tmax")
    metrics = {
        "missed_depth_ulps": "for every reported miss of an exact interior crossing: how far "
        "inside (perpendicular to the ray) it lay, in ulps of the case's "
        "coordinate magnitude",
        "interior_rate": "fraction of cases with an exact interior crossing in range",
    }
    score_description = (
        "how far inside its triangle the missed crossing lies, perpendicular to the ray, over "
        "the lateral tolerance (float64 reading; above 1 for every violation)"
    )

    def _clear_of_ends(self, flat: Flat, rows: np.ndarray, face: np.ndarray, res) -> np.ndarray:
        """Exactly ``tol < t`` and ``t + tol <= tmax`` (tmax finite) with ``tol`` the t
        tolerance of each (row, face) crossing, whose oracle answers are ``res`` (one per
        row): from the float64 readings of ``t`` (compared with ``tol``) and ``t - tmax``
        (compared with ``-tol``), exact where they are equal."""
        idx = np.arange(rows.size)
        T = flat.T[rows].astype(np.float64)
        bounded = np.isfinite(T)
        # one evaluation reads t, t - tmax and the barycentrics
        t64, x, b64 = res.readings(idx, np.where(bounded, T, np.nan))
        ttol, _ = t_tolerance_rows(self.tolerances, flat, rows, face, t64, b64)
        finite = np.isfinite(ttol)
        # rounding is monotone: t64 above (below) the float tol means t is
        above = t64 > ttol
        level = np.flatnonzero(finite & (t64 == ttol))
        if level.size:
            above[level] = res.t_at(level) > [mpq(float(x)) for x in ttol[level]]
        upper = ~bounded | (x < -ttol)
        tie = np.flatnonzero(bounded & finite & (x == -ttol))
        if tie.size:
            t = res.t_at(tie)
            upper[tie] = [
                t[m] + mpq(float(ttol[k])) <= mpq(float(T[k])) for m, k in enumerate(tie.tolist())
            ]
        return finite & above & upper

    def evaluate(self, batch, target, detail):
        flat, ans, ev = answered(batch, target)
        violated = ev.violated
        res = flat.per_face()  # pair j * N + k: face j, row k
        interior = (res.code == INTERIOR) & res.in_range
        face = np.where(interior.any(0), np.argmax(interior, 0), -1)
        cand = np.flatnonzero((face >= 0) & ~ans.hit & ~ans.unanswered)
        if cand.size:
            f = face[cand]
            p0, p1, p2 = flat.face_rows(f, cand)
            M = magnitude(flat.O[cand], p0, p1, p2)
            lat = self.tolerances.lateral(M)
            inside, distance = interior_margins(
                flat.O[cand], flat.D[cand], p0, p1, p2, lat, FLOAT32
            )
            # t clear of the ray's ends matters only where the crossing is inside by more
            # than the tolerance (and for the detail of a described case)
            ok_t = np.zeros(cand.size, bool)
            ask = np.flatnonzero(inside | detail)
            if ask.size:
                r = cand[ask]
                ok_t[ask] = self._clear_of_ends(
                    flat, r, f[ask], res.result.take(f[ask] * flat.N + r)
                )
            violated[cand] = inside & ok_t
            ev.scored(cand, -distance / lat)
            ev.metric("missed_depth_ulps", -distance / ulp32(M), cand)
            missed = cand[inside & ok_t]
            if missed.size:
                # the verdict is the interior certificate itself (an exact interior crossing
                # in range); the signature adds what else certifies the ray (crossing())
                cr = crossing_rows(flat, missed)
                ev.why(
                    missed,
                    sub_claim="missed",
                    kind=cr.kind_name,
                    certificates=cr.certificate_names,
                    face=face[missed],
                )
        ev.metric("interior_rate", (face >= 0).astype(np.float64), np.arange(flat.N))
        if detail:
            extra: dict[str, Any] = {"interior_face": int(face[0])}
            if cand.size:
                extra.update(
                    inside_by_more_than_tolerance=bool(inside[0]),
                    t_clear_of_ends=bool(ok_t[0]),
                    lateral_tolerance=float(lat[0]),
                    depth_ulps=float(-distance[0] / ulp32(M)[0]),
                )
            ev.show(flat, ans, extra)
        return ev


# ---- tri.clear_miss ------------------------------------------------------------------------


class ClearMiss(IntersectorProperty):
    id = "tri.clear_miss"
    claim = (
        "A reported hit lies on its triangle, or outside it by no more than the lateral "
        "tolerance (no false hit)."
    )
    families = ("random", "far", "tiny", "sliver", "axis", "grazing", "outside")
    metrics = {
        "outside_ulps": "for every reported hit whose exact line misses the face: how far "
        "outside (perpendicular to the ray) it passes, in ulps of the case's "
        "coordinate magnitude",
    }
    score_description = (
        "how far outside its face the reported hit's line passes (or, parallel to the face, "
        "how far from its plane), perpendicular to the ray, over the lateral tolerance "
        "(float64 reading; above 1 for every violation)"
    )

    def evaluate(self, batch, target, detail):
        flat, ans, ev = answered(batch, target)
        violated = ev.violated
        rows = np.flatnonzero(ans.hit)
        info: dict[str, Any] = {}
        if rows.size:
            res, (p0, p1, p2) = face_oracle(flat, ans.prim[rows], rows)
            # Judged: the line misses the face, or never meets its plane. A line meeting the
            # closed face at any t is not a false hit here (the range of t belongs to tri.tmax
            # and tri.behind_origin); degenerate faces belong to tri.degenerate, non-finite
            # rays to ray.nonfinite; a ray lying in the face's plane may be answered either way.
            judged = (res.code == MISS) | ((res.code == PARALLEL) & ~res.in_plane)
            sub = np.flatnonzero(judged)
            if sub.size:
                r = rows[sub]
                M = magnitude(flat.O[r], p0[sub], p1[sub], p2[sub])
                lat = self.tolerances.lateral(M)
                mg = edge_margins(flat.O[r], flat.D[r], p0[sub], p1[sub], p2[sub], lat)
                violated[r] = mg.outside | mg.parallel_far
                ev.why(r[mg.outside], sub_claim="outside", face=ans.prim[r[mg.outside]])
                far = mg.parallel_far & ~mg.outside
                ev.why(r[far], sub_claim="parallel_off_plane", face=ans.prim[r[far]])
                ev.scored(r, mg.distance / lat)
                outside = mg.distance / ulp32(M)
                ev.metric("outside_ulps", outside, r)
                if r[0] == 0:
                    info = {
                        "outside_by_more_than_tolerance": bool(mg.outside[0]),
                        "parallel_off_plane": bool(mg.parallel_far[0]),
                        "lateral_tolerance": float(lat[0]),
                        "outside_ulps": float(outside[0]),
                    }
        if detail:
            ev.show(flat, ans, info, T=None)
        return ev


# ---- watertightness: tri.watertight_edge, tri.watertight_vertex, mesh.no_leak --------------


def _with_far_copy(family: str) -> tuple[tuple[str, str], dict[str, dict[str, str]]]:
    """``families`` and ``family_params`` of a claim about one lattice family (``edge``,
    ``vertex``): that family, and the ``far`` family built on it (the same scenes placed
    1e3..1e8 from the origin, where the coordinates' ulps are large)."""
    return (family, "far"), {"far": {"base": family}}


class _MustHit(IntersectorProperty):
    """Rays that cross the surface must be reported as hits.

    A miss is a violation only where the exact crossing predicate
    (:func:`~harness.oracle.crossing`) certifies the property's crossing (:attr:`certificate`:
    an edge, a vertex fan or a closed mesh around the origin) from the case's own floats, and
    the nearest exact hit lies clear of 0 and of tmax by the t tolerance (a crossing within
    rounding of the ray's ends may be missed by any float method). The family's ``must_hit``
    flag is a hint that selects the rays to ask about: a ray without it is never judged
    (a violation needs a certified crossing, and the families set the flag on every ray they
    build to cross), a ray with it is judged only once certified. Flagged rays the
    predicate refuses (a fold the ray only touches, a degenerate or flipped face, a mesh
    that is not closed) are counted in the ``uncertified_miss_rate`` metric.
    """

    #: The certificate (a :mod:`harness.oracle.crossing` kind) the claim is about.
    certificate: ClassVar[int]
    metrics = {
        "miss_rate": "fraction of guaranteed-hit rays the target missed (any reason)",
        "uncertified_miss_rate": "for every guaranteed-hit ray the target missed: 1 where the "
        "exact crossing predicate does not certify the crossing (the miss is allowed)",
    }
    score_description = (
        "how far inside the nearest face the missed crossing lies, perpendicular to the ray, "
        "over the lateral tolerance (float64 reading; 0 for a crossing exactly through an "
        "edge or a vertex, so that such misses rank equally and the first is the worst)"
    )

    def evaluate(self, batch, target, detail):
        flat, ans, ev = answered(batch, target)
        violated = ev.violated
        hinted = batch.must_hit.reshape(flat.N)
        cand = np.flatnonzero(hinted & ~ans.hit & ~ans.unanswered)
        info: dict[str, Any] = {}
        if cand.size:
            cr = crossing_rows(flat, cand)
            certified = cr.has(self.certificate)
            ev.metric("uncertified_miss_rate", (~certified).astype(np.float64), cand)
            if detail and cand[0] == 0:
                info["crossing"] = {
                    "kind": str(cr.kind_name[0]),
                    "certificates": str(cr.certificate_names[0]),
                    "reason": str(cr.reason_name[0]),
                    "mesh_reason": str(cr.mesh_reason_name[0]),
                    "fan_winding": None if cr.winding[0] == NO_WINDING else int(cr.winding[0]),
                }
            sel = np.flatnonzero(certified)
            r_c = cand[sel]
            t_near, f_near = nearest_rows(flat, r_c)
            ok = np.flatnonzero(f_near >= 0)
            if ok.size:
                r, f = r_c[ok], f_near[ok]
                fres, (p0, p1, p2) = face_oracle(flat, f, r)
                ttol, _ = t_tolerance_rows(
                    self.tolerances,
                    flat,
                    r,
                    f,
                    to_float64(t_near[ok]),
                    to_float64(fres.barycentrics()),
                )
                lat = self.tolerances.lateral(magnitude(flat.O[r], p0, p1, p2))
                mg = edge_margins(flat.O[r], flat.D[r], p0, p1, p2, lat)
                ev.scored(r, np.maximum(0.0, -mg.distance / lat))
                for k, i in enumerate(r.tolist()):
                    tol = ttol[k]
                    if not math.isfinite(tol):
                        continue
                    q = mpq(float(tol))
                    t = t_near[ok][k]
                    T = float(flat.T[i])
                    clear = t > q and (math.isinf(T) or t + q <= mpq(T))
                    violated[i] = clear
                    if i == 0:
                        info.update(
                            nearest_face=int(f[k]),
                            nearest_t=t,
                            t_tolerance=float(tol),
                            clear_of_ray_ends=bool(clear),
                        )
            missed = violated[r_c]
            ev.why(
                r_c[missed],
                sub_claim="missed",
                kind=cr.kind_name[sel][missed],
                certificates=cr.certificate_names[sel][missed],
            )
        ev.metric("miss_rate", (~ans.hit[hinted]).astype(np.float64), np.flatnonzero(hinted))
        if detail:
            ev.show(flat, ans, {"must_hit_hint": bool(hinted[0]), **info})
        return ev


class WatertightEdge(_MustHit):
    id = "tri.watertight_edge"
    claim = (
        "A ray crossing the surface exactly through an edge shared by two triangles hits "
        "one of them (no crack along shared edges)."
    )
    families, family_params = _with_far_copy("edge")
    certificate = CROSS_EDGE


class WatertightVertex(_MustHit):
    id = "tri.watertight_vertex"
    claim = (
        "A ray crossing the surface exactly through a vertex that its fan surrounds hits "
        "one of the fan's triangles (no pinhole at vertices)."
    )
    families, family_params = _with_far_copy("vertex")
    certificate = CROSS_VERTEX


class NoLeak(_MustHit):
    id = "mesh.no_leak"
    claim = "A ray from inside a small closed mesh hits the mesh (nothing leaks out)."
    families = ("inside_mesh",)
    cost = 4.0
    certificate = INSIDE_MESH


# ---- tri.nearest ---------------------------------------------------------------------------


class Nearest(IntersectorProperty):
    id = "tri.nearest"
    claim = (
        "No face is hit nearer than the reported one by more than the t tolerance with a "
        "crossing clear of its edges by the lateral tolerance (ties accept any face)."
    )
    families = ("box_face", "box_edge", "box_corner", "inside_mesh")
    cost = 2.0
    metrics = {
        "excess_over_tolerance": "for violations: (t of the reported face - t of the clear "
        "nearer hit) / t tolerance",
    }
    score_description = (
        "how much nearer than the reported face a clear face is hit, over the t tolerance "
        "(float64 reading; above 1 for every violation)"
    )

    def _judge(self, flat, r, f, fres, fk, t_f64, hits, jres, jindex, ev, info) -> np.ndarray:
        """Rows ``r`` reported face ``f`` while a nearer face is hit; ``fres`` is an oracle
        result holding the reported (face, row) pairs, ``fk`` these rows' indices in it and
        ``t_f64`` the float64 readings of their exact t (NaN without a plane point); ``jres``
        holds the hit (face, row) pairs, at ``jindex`` (F, len(r)). Returns each row's excess
        over the t tolerance (NaN where no violation).

        A violation needs a face hit nearer than t_f by more than the t tolerance whose
        crossing is also clear of its edges by the lateral tolerance: a crossing within
        rounding of an edge (a ray grazing a box edge, say) may be missed by any float method,
        and then the next face is the right answer. ``hits`` (F, len(r)) marks the faces the
        oracle says each row hits. Every (row, other hit face) pair is judged at once: one
        question for their t readings and one tolerance evaluation; ``t_f - t_j >
        tolerance`` is decided from the readings (:func:`_exceeds`), margins only for the
        pairs nearer by more than the tolerance, exact values only for the violations.
        """
        excess = np.full(r.size, np.nan)
        kinds = np.asarray(KINDS)[fres.code[fk]]  # the reported faces' kinds (signature)
        judged = hits & (np.arange(flat.F)[:, None] != f[None, :])
        judged &= ~np.isnan(t_f64)[None, :]  # no plane point: tri.clear_miss's
        ks, js = np.nonzero(judged.T)  # row-major: each row's faces in ascending order
        if ks.size:
            rr = r[ks]
            p0, p1, p2 = flat.face_rows(js, rr)
            pairs = jindex[js, ks]
            tj64, _, bj64 = jres.readings(pairs)
            ttol, _ = t_tolerance_rows(self.tolerances, flat, rr, js, tj64, bj64)
            finite = np.isfinite(ttol)
            nearer = np.zeros(ks.size, bool)
            nearer[finite] = _exceeds(
                fres,
                fk[ks[finite]],
                t_f64[ks[finite]],
                jres,
                pairs[finite],
                tj64[finite],
                ttol[finite],
            )
            sel = np.flatnonzero(nearer)
            if sel.size:
                o = flat.O[rr[sel]]
                M = magnitude(o, p0[sel], p1[sel], p2[sel])
                inside, _ = interior_margins(
                    o,
                    flat.D[rr[sel]],
                    p0[sel],
                    p1[sel],
                    p2[sel],
                    self.tolerances.lateral(M),
                    FLOAT32,
                )
                for m in sel[inside].tolist():
                    k, j, i = int(ks[m]), int(js[m]), int(rr[m])
                    t_f, t_j = fres.t_at(fk[k : k + 1])[0], jres.t_at(pairs[m : m + 1])[0]
                    ev.violated[i] = True
                    ev.why([i], sub_claim="nearer_face_hit", reported_face_kind=kinds[k])
                    excess[k] = max(np.nan_to_num(excess[k]), float(t_f - t_j) / ttol[m])
                    if i == 0:
                        info.update(
                            nearer_face=j,
                            nearer_t=t_j,
                            reported_face_t=t_f,
                            t_tolerance=float(ttol[m]),
                        )
        return excess

    def evaluate(self, batch, target, detail):
        flat, ans, ev = answered(batch, target)
        rows = np.flatnonzero(ans.hit)
        info: dict[str, Any] = {}
        if rows.size:
            f = ans.prim[rows]
            p0, p1, p2 = (p.astype(np.float64) for p in flat.face_rows(f, rows))
            O64, D64 = flat.O[rows].astype(np.float64), flat.D[rows].astype(np.float64)
            within = plane_t_above(O64, D64, p0, p1, p2, float32=True)
            if self.tolerances.t_cond < 0 or self.tolerances.t_ulps < 0:
                within[:] = np.nan  # a negative tolerance lets a face hit beyond t_f violate
            # A violation needs a face hit nearer than the reported one (the t tolerance is at
            # least 0), and where the reported face is hit, the exact nearest hit, its ties and
            # every nearer face lie at t <= t_f <= within: the faces hit beyond it change
            # neither the rows judged nor their verdicts. So rows whose reported face is hit
            # are judged on the faces hit up to within (hit_pairs); the others (a reported
            # face the oracle says is not hit, or t_f not bounded) on every face hit.
            hits, res, index = hit_pairs(flat, rows, within)
            k = np.arange(rows.size)
            bounded = hits[f, k] & ~np.isnan(within)
            judged = [
                self._nearer_rows(
                    flat,
                    rows[bounded],
                    f[bounded],
                    hits[:, bounded],
                    res,
                    index[:, bounded],
                    ev,
                    info,
                )
            ]
            rest = np.flatnonzero(~bounded)
            if rest.size:
                r, fr = rows[rest], f[rest]
                h, res_r, index_r = hit_pairs(flat, r)
                judged.append(self._nearer_rows(flat, r, fr, h, res_r, index_r, ev, info))
            r = np.concatenate([j[0] for j in judged])
            excess = np.concatenate([j[1] for j in judged])
            if r.size:
                order = np.argsort(r)
                ev.scored(r[order], excess[order])
                ev.metric("excess_over_tolerance", excess[order], r[order])
        if detail:
            ev.show(flat, ans, info)
        return ev

    def _nearer_rows(self, flat, rows, f, hits, res, index, ev, info):
        """Judge ``rows`` (reported face ``f``) on the faces ``hits`` (F, n) marks hit, whose
        (face, row) pairs are ``res`` rows ``index`` (:func:`hit_pairs`); returns the rows
        judged (those whose reported face is not the exact nearest and lies beyond it) and
        their excess over the t tolerance (NaN where not violated)."""
        none = (np.zeros(0, np.int64), np.zeros(0))
        if not rows.size:
            return none
        k = np.arange(rows.size)
        f_is_hit = hits[f, k]
        # Only rows where another face is hit need exact t: when the reported face is the
        # only face hit it is the nearest, and with no face hit there is no nearest.
        need = np.flatnonzero(hits.sum(0) - f_is_hit > 0)
        if not need.size:
            return none
        near = nearest_filtered(flat, rows[need], hits[:, need], (res, index[:, need]))
        fn = f[need]
        # the reported face's t: read among the hit pairs where it is hit, else asked alone
        pf = index[fn, need]
        own = f_is_hit[need]
        t_f64 = np.full(need.size, np.nan)
        t_f64[own] = near.pair_t64[pf[own]]
        alone = np.flatnonzero(~own)
        if alone.size:
            fres_a, _ = face_oracle(flat, fn[alone], rows[need][alone])
            t_f64[alone] = fres_a.t_minus64(np.arange(alone.size))
        differ = np.isnan(t_f64) | (t_f64 != near.t64)
        same = np.flatnonzero(~differ)
        if same.size:
            # equal readings: compared through the exact signs of t - t64 of both, and by
            # their exact values where those agree but are not 0
            s_f = np.zeros(same.size, np.int8)
            mine = own[same]
            if mine.any():
                s_f[mine] = near.residual(pf[same[mine]])
            if (~mine).any():
                a = np.searchsorted(alone, same[~mine])
                s_f[~mine] = fres_a.t_sign(a, t_f64[same[~mine]])
            s_n = near.compare(same, t_f64[same])
            differ[same] = s_f != s_n
            hard = same[(s_f == s_n) & (s_f != 0)]
            if hard.size:
                t_f = np.empty(hard.size, dtype=object)
                h_own = own[hard]
                if h_own.any():
                    t_f[h_own] = res.t_at(pf[hard[h_own]])
                if (~h_own).any():
                    t_f[~h_own] = fres_a.t_at(np.searchsorted(alone, hard[~h_own]))
                differ[hard] = t_f != near.t_exact_rows(hard)
        wrong = np.flatnonzero(differ & (near.face != fn))
        if not wrong.size:
            return none
        fres, fk = res, pf[wrong]
        if not own[wrong].all():
            # a reported face not hit: its t is asked of its own (face, row) oracle result
            fres, _ = face_oracle(flat, fn[wrong], rows[need][wrong])
            fk = np.arange(wrong.size)
        r = rows[need][wrong]
        excess = self._judge(
            flat,
            r,
            fn[wrong],
            fres,
            fk,
            t_f64[wrong],
            hits[:, need][:, wrong],
            res,
            index[:, need][:, wrong],
            ev,
            info,
        )
        return r, excess


#: Float64 magnitudes within which :func:`_exceeds`' float bound holds (no underflow of a
#: reading's spacing, no overflow of a difference).
_T_LOW, _T_HIGH = 2.0**-900, 2.0**900


def _exceeds(fres, fk, t_f64, jres, jk, t_j64, tol) -> np.ndarray:
    """Exactly ``t_f - t_j > tol`` for pairs of exact t (``fres`` rows ``fk``, ``jres`` rows
    ``jk``) read as ``t_f64``, ``t_j64`` (their float64 roundings) and float64 ``tol``.

    Error bound
    -----------
    A correctly rounded reading ``a`` of t satisfies ``|t - a| <= spacing(|a|) / 2`` (half
    the larger gap around ``a``). :func:`harness.oracle.filters.sub` of the two readings with
    those bounds, then of ``tol``, carries the running bound of :mod:`harness.oracle.
    filters`; the sign is used where :func:`~harness.oracle.filters.decided` holds. The
    model's assumption (no underflow, no overflow) holds for readings and a nonzero
    tolerance in [2^-900, 2^900]; other pairs and undecided ones are compared exactly.
    """
    out = np.zeros(fk.size, bool)
    with np.errstate(all="ignore"):
        a, b = np.abs(t_f64), np.abs(t_j64)
        safe = (a >= _T_LOW) & (a <= _T_HIGH) & (b >= _T_LOW) & (b <= _T_HIGH)
        safe &= (tol == 0) | ((np.abs(tol) >= _T_LOW) & (np.abs(tol) <= _T_HIGH))
        diff = fl.sub((t_f64, np.spacing(a) * 0.5), (t_j64, np.spacing(b) * 0.5))
        z = fl.sub(diff, fl.exact(tol))
        dec = safe & fl.decided(z) & (not fl.exact_forced())
    out[dec] = z[0][dec] > 0
    rest = np.flatnonzero(~dec)
    if rest.size:
        t_f, t_j = fres.t_at(fk[rest]), jres.t_at(jk[rest])
        out[rest] = [
            x - y > mpq(float(tol[i])) for x, y, i in zip(t_f, t_j, rest.tolist(), strict=True)
        ]
    return out


# ---- tri.degenerate ------------------------------------------------------------------------


class Degenerate(IntersectorProperty):
    id = "tri.degenerate"
    claim = "No hit is reported on a zero-area triangle (collinear or repeated vertices)."
    families = ("degenerate",)
    metrics = {"degenerate_hit_rate": "fraction of rays at zero-area faces reported as hits"}
    score_description = None  # a hit on a zero-area face has no magnitude

    def evaluate(self, batch, target, detail):
        flat, ans, ev = answered(batch, target)
        violated = ev.violated
        deg = flat.per_face().code == DEGENERATE  # (F, N)
        rows = np.flatnonzero(ans.hit)
        bad = rows[deg[ans.prim[rows], rows]]
        violated[bad] = True
        ev.why(bad, sub_claim="hit_on_zero_area_face", face=ans.prim[bad])
        anydeg = np.flatnonzero(deg.any(0))
        ev.metric("degenerate_hit_rate", (ans.hit & deg.any(0))[anydeg].astype(float), anydeg)
        if detail:
            ev.show(flat, ans)
        return ev


# ---- ray.nonfinite -------------------------------------------------------------------------


def _special_inputs(O, D, T, rows: np.ndarray) -> list[str]:
    """For each of ``rows`` (a mask), which of the ray's inputs are special, joined by "+"
    (``"none"`` for an ordinary ray that raised)."""
    with np.errstate(all="ignore"):
        checks = (
            ("nan_origin", np.isnan(O).any(1)),
            ("inf_origin", np.isinf(O).any(1)),
            ("nan_direction", np.isnan(D).any(1)),
            ("inf_direction", np.isinf(D).any(1)),
            ("zero_direction", (D == 0).all(1)),
            ("nan_tmax", np.isnan(T)),
            ("minus_inf_tmax", T == -np.inf),
        )
    return ["+".join(name for name, m in checks if m[i]) or "none" for i in np.flatnonzero(rows)]


class NonFinite(IntersectorProperty):
    """The contract for non-finite rays (docs/design.md section 9).

    A ray with a NaN or infinite origin or direction component, a NaN tmax, tmax = -inf, or a
    zero direction (+-0 in every component) is a miss: t = +inf and prim = -1, and answering
    it must not raise (a raise is api.no_raise's, crashes and hangs are api.no_crash /
    api.no_hang). tmax = +inf is an ordinary unbounded ray and is judged by the other
    properties.
    """

    id = "ray.nonfinite"
    claim = (
        "A ray with a NaN or infinite origin or direction component, a NaN or -inf tmax, or "
        "a zero direction is answered as a miss, without raising."
    )
    families = ("nonfinite",)
    metrics = {"special_hit_rate": "fraction of non-finite rays reported as hits"}
    score_description = None  # a non-finite ray is answered as a miss, or it is not

    def contract_reason(self, contract):
        """A target that promises nothing for non-finite rays (``nonfinite: unspecified`` or
        ``may_raise``) has any answer accepted for them."""
        if contract.nonfinite_judged:
            return None
        return f"contract: nonfinite {contract.nonfinite} (any answer is accepted for such rays)"

    def evaluate(self, batch, target, detail):
        flat = Flat.of(batch)
        ans = SceneRunner(batch, target).intersect(batch.origins, batch.directions, batch.tmax)
        special = nonfinite_rays(flat.O, flat.D, flat.T)
        hit = special & ans.hit
        ev = IntersectorEvaluation(flat.N, hit)
        ev.unanswered_by(ans)
        ev.why(hit, sub_claim="hit")
        ev.why(hit, inputs=_special_inputs(flat.O, flat.D, flat.T, hit))
        sp = np.flatnonzero(special)
        ev.metric("special_hit_rate", ans.hit[sp].astype(float), sp)
        if detail:
            ev.oracle = {
                "nonfinite_ray": bool(special[0]),
                "expected": "miss (t=inf, prim=-1)" if special[0] else "not judged",
                "ray": ray_detail(flat.O, flat.D, flat.T, 0),
            }
            ev.target = answer_detail(ans, 0)
        return ev


for _cls in (
    InteriorHit,
    ClearMiss,
    WatertightEdge,
    WatertightVertex,
    NoLeak,
    Nearest,
    Degenerate,
    NonFinite,
):
    register(_cls())
