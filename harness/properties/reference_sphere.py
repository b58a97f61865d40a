"""Reference-level sphere properties: ``sphere.t_bound`` and ``sphere.p_error``.

Both check :func:`robustray.shapes.sphere.intersect_sphere` in its two faithful variants,
``"v4"`` (pbrt-v4, Interval) and ``"v3"`` (pbrt-v3, EFloat), on the sphere families
(``sphere_random``, ``sphere_far``, ``sphere_tangent``), in both precisions, and decide every
claim exactly (``gmpy2.mpq``; roots by exact comparisons of squares, as in
``tests/properties/test_sphere_vs_oracle.py``). A sphere centred at c (the scene's vertex 0)
is intersected through ``object_from_world = translate(-c)``, whose matrix is exact, so the
exact object-space ray is ``(o - c, d)`` and the exact answers are those of
:func:`harness.oracle.ray_sphere`.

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
from harness.oracle import compare_root, ray_sphere, sqrt_enclosure
from robustray.floats import ulp_distance
from robustray.transform import translate

from .base import Metric
from .reference import (
    Evaluation,
    ReferenceProperty,
    exact_or_none,
    exact_quotient,
    register_reference,
)

__all__ = ["SpherePError", "SphereTBound", "sphere_hits"]

_VARIANTS = ("v4", "v3")
_FAMILIES = ("sphere_random", "sphere_far", "sphere_tangent")


def sphere_hits(batch: Any, variant: str):
    """intersect_sphere on every ray of a sphere batch, and the object-to-world matrices.

    Returns (hits fields as (N, ...) arrays in a dict, centres (N, 3)). Rays of scenes centred
    at the origin go through one call with the identity (None); the others per scene with
    ``translate(-centre)``.
    """
    prec = batch.prec
    n, r = batch.n_cases, batch.rays_per_scene
    o = batch.origins.reshape(n, 3)
    d = batch.directions.reshape(n, 3)
    tm = batch.tmax.reshape(n)
    rad = np.repeat(batch.extras["radius"], r)
    centre = np.repeat(batch.vertices[:, 0, :], r, axis=0)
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
    at_zero = ~centre.any(axis=1)
    out: dict[str, np.ndarray] = {}
    groups = [np.flatnonzero(at_zero)] if at_zero.any() else []
    for s in np.unique(np.flatnonzero(~at_zero) // r):
        groups.append(np.arange(s * r, (s + 1) * r))
    for idx in groups:
        if idx.size == 0:
            continue
        wto = None if not centre[idx[0]].any() else translate(-centre[idx[0]], prec=prec)
        h = rsph.intersect_sphere(
            o[idx], d[idx], tm[idx], rad[idx], object_from_world=wto, variant=variant, prec=prec
        )
        for f in fields:
            a = getattr(h, f)
            if f not in out:
                out[f] = np.zeros((n,) + a.shape[1:], dtype=a.dtype)
            out[f][idx] = a
    return out, centre, rad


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
    families = _FAMILIES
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
        "violated.<variant>": "1 where the claim fails for that variant",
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
        o = batch.origins.reshape(n, 3)
        d = batch.directions.reshape(n, 3)
        violated = np.zeros(n, dtype=bool)
        metrics: dict[str, Metric] = {}
        answer: dict[str, Any] = {}
        score = np.full(n, -np.inf)
        violation_score = np.full(n, np.nan)
        first = True
        for variant in _VARIANTS:
            hits, centre, rad = sphere_hits(batch, variant)
            if first:
                ex = ray_sphere(o, d, centre, rad, batch.tmax.reshape(n), prec=batch.prec)
                first = False
            bad = np.zeros(n, dtype=bool)
            no_root = np.zeros(n, dtype=bool)
            pos = np.full(n, np.nan)
            outside = np.full(n, np.nan)
            h = hits["hit"]
            for i in np.flatnonzero(h):
                a, hh, disc = ex.a[i], ex.h[i], ex.disc[i]
                vals = (hits["t_offset"][i], hits["t_low"][i], hits["t_high"][i])
                if disc is None or a == 0 or not all(math.isfinite(float(v)) for v in vals):
                    bad[i] = True
                    continue
                if disc < 0:
                    bad[i] = no_root[i] = True
                    outside[i] = math.inf
                    continue
                sign = -1 if hits["root"][i] == 0 else 1
                off = mpq(float(vals[0]))
                lo, hi = off + mpq(float(vals[1])), off + mpq(float(vals[2]))
                ok = (
                    compare_root(a, hh, disc, sign, lo) >= 0
                    and compare_root(a, hh, disc, sign, hi) <= 0
                )
                bad[i] = not ok
                t_ex = _root_value(sign, a, hh, disc)
                if hi > lo:
                    pos[i] = float((t_ex - lo) / (hi - lo))
                    outside[i] = float(max(lo - t_ex, t_ex - hi) / (hi - lo))
                else:
                    outside[i] = 0.0 if ok else math.inf
            violated |= bad
            score = np.fmax(score, outside)
            # A hit with no finite interval to measure is as far outside as it gets.
            violation_score = np.fmax(
                violation_score, np.where(bad & np.isnan(outside), np.inf, outside)
            )
            metrics[f"violated.{variant}"] = Metric.of(bad.astype(np.int64))
            metrics[f"no_root.{variant}"] = Metric.of(no_root[h].astype(np.int64))
            metrics[f"position.{variant}"] = Metric.of(pos[h & ~np.isnan(pos)])
            # |t_exact - midpoint| / half-width: <= 1 when the interval encloses the root.
            metrics[f"ratio.{variant}"] = Metric.of(np.abs(2 * pos[h & ~np.isnan(pos)] - 1))
            metrics[f"outside.{variant}"] = Metric.of(outside[h & ~np.isnan(outside)])
            lo_f = np.where(h, hits["t_low"], 0).astype(batch.prec.dtype)
            hi_f = np.where(h, hits["t_high"], 0).astype(batch.prec.dtype)
            metrics[f"width_ulps.{variant}"] = Metric.of(
                np.asarray(ulp_distance(lo_f, hi_f)).astype(np.float64)[h]
            )
            for f in ("hit", "t", "t_low", "t_high", "t_offset", "root"):
                answer[f"{variant}.{f}"] = hits[f]
        return Evaluation(
            violated=violated,
            score=np.where(violated, violation_score, np.nan),
            metrics=metrics,
            oracle={"disc": ex.disc, "a": ex.a, "h": ex.h, "outside_score": score},
            answer=answer,
        )


def _box_meets_sphere(p, e, r) -> bool:
    """min over the box p +- e of |x|^2 <= r^2 <= max over it, exactly."""
    lo2 = hi2 = mpq(0)
    for k in range(3):
        lo, hi = p[k] - e[k], p[k] + e[k]
        lo2 += mpq(0) if lo <= 0 <= hi else min(lo * lo, hi * hi)
        hi2 += max(lo * lo, hi * hi)
    return lo2 <= r * r <= hi2


def _witnesses(p, e):
    """The point of the box p +- e nearest to 0 and its farthest corner (exact)."""
    near, far = [], []
    for k in range(3):
        lo, hi = p[k] - e[k], p[k] + e[k]
        near.append(mpq(0) if lo <= 0 <= hi else (lo if lo > 0 else hi))
        far.append(hi if abs(hi) >= abs(lo) else lo)
    return near, far


class SpherePError(ReferenceProperty):
    """pbrt's sphere pError boxes meet the exact sphere (object and world space)."""

    base_id = "sphere.p_error"
    claim = (
        "For every hit reported by intersect_sphere (v4 and v3), the object-space box "
        "p_object +- p_error_object meets the exact sphere, and the world box p +- p_error "
        "contains the exact world images of the object box's nearest point and farthest "
        "corner (one inside or on, one outside or on the sphere), so it meets the world sphere."
    )
    families = _FAMILIES
    cost = 2.0
    metrics = {
        "object_ratio.<variant>": "||p_object| - r| / |p_error_object| (the point's distance "
        "from the sphere in units of the box's reach)",
        "world_ratio.<variant>": "max_k |image_k - p_k| / p_error_k over both witnesses",
        "violated.<variant>": "1 where the claim fails for that variant",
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
        for variant in _VARIANTS:
            hits, centre, rad = sphere_hits(batch, variant)
            h = hits["hit"]
            po, eo = exact_or_none(hits["p_object"]), exact_or_none(hits["p_error_object"])
            pw, ew = exact_or_none(hits["p"]), exact_or_none(hits["p_error"])
            qc, qr = exact_or_none(centre), exact_or_none(rad)
            bad = np.zeros(n, dtype=bool)
            obj_ratio = np.full(n, np.nan)
            world_ratio = np.full(n, np.nan)
            for i in np.flatnonzero(h):
                row = [*po[i], *eo[i], *pw[i], *ew[i]]
                if any(v is None for v in row):
                    bad[i] = True
                    score[i] = np.inf
                    continue
                p, e = list(po[i]), list(eo[i])
                ok = _box_meets_sphere(p, e, qr[i])
                near, far = _witnesses(p, e)
                # object_from_world.inverse() = translate(+c): exact images are x + c.
                worst = 0.0
                for w in (near, far):
                    for k in range(3):
                        dev = abs(w[k] + qc[i][k] - pw[i][k])
                        if dev > ew[i][k]:
                            ok = False
                        worst = max(worst, exact_quotient(dev, ew[i][k]))
                bad[i] = not ok
                world_ratio[i] = worst
                p2 = sum(x * x for x in p)
                dist = float(abs(p2 - qr[i] * qr[i])) / (2 * float(qr[i]))
                reach = math.sqrt(sum(float(x) ** 2 for x in e))
                obj_ratio[i] = dist / reach if reach else (0.0 if dist == 0 else math.inf)
                if bad[i]:
                    score[i] = np.fmax(score[i], max(obj_ratio[i], world_ratio[i]))
            violated |= bad
            metrics[f"violated.{variant}"] = Metric.of(bad.astype(np.int64))
            metrics[f"object_ratio.{variant}"] = Metric.of(obj_ratio[h])
            metrics[f"world_ratio.{variant}"] = Metric.of(world_ratio[h])
            for f in ("hit", "p", "p_error", "p_object", "p_error_object"):
                answer[f"{variant}.{f}"] = hits[f]
        return Evaluation(
            violated=violated,
            score=score,
            metrics=metrics,
            oracle={"centre": centre, "radius": rad},
            answer=answer,
        )


register_reference(SphereTBound, SpherePError)
