"""Reference-level offsetting and spawning: ``offset.correct_side`` and ``spawn.no_self_hit``
(docs/design.md section 5).

pbrt's OffsetRayOrigin (:func:`robustray.offset.offset_ray_origin`) must move a point past
the tangent plane through every point of its error box, decided by the filtered side
predicate :func:`harness.oracle.predicates.offset_side`; rays spawned from a triangle hit
(:func:`robustray.offset.spawn_ray`, :func:`~robustray.offset.spawn_ray_to`) must not hit
that triangle again.
"""

from __future__ import annotations

from typing import Any

import numpy as np

import robustray.offset as roff
import robustray.shapes.triangle as rtri
from harness.oracle import ray_triangle
from harness.oracle.predicates import offset_side

from .metric import Metric
from .outcome import failed_labels
from .reference import (
    DETAIL,
    FILTER_FAILED_PER_CASE,
    Evaluation,
    ReferenceProperty,
    batch_rays,
    face_vertices,
    filter_metric,
    register_reference,
)

__all__ = ["OffsetCorrectSide", "SpawnNoSelfHit"]


def _inverse(x: np.ndarray) -> np.ndarray:
    """1 / x in float64 (inf for 0): a margin read as reach over offset."""
    with np.errstate(divide="ignore"):
        return 1.0 / np.asarray(x, np.float64)


class OffsetCorrectSide(ReferenceProperty):
    """OffsetRayOrigin puts the origin strictly on w's side of the surface's tangent plane."""

    base_id = "offset.correct_side"
    claim = (
        "offset_ray_origin(p, p_error, n, w) lies strictly on w's side (the +n side when "
        "w . n = 0) of the plane with normal n through every point of the box p +- p_error."
    )
    families = ("offset_points",)
    metrics = {
        "offset_over_reach": "s (po - p) . n / sum |n_k| e_k (> 1 when the side is right)",
        "reach_ratio": "sum |n_k| e_k / s (po - p) . n (< 1 when the side is right)",
        "excluded": "1 for a case with a non-finite input or output",
        "oracle.filter_failed": FILTER_FAILED_PER_CASE,
    }
    score_description = (
        "how far short of the error box's reach along n the offset falls, "
        "(reach - s (po - p) . n) / reach (float64 reading; 0 on the box's boundary, above 1 "
        "on the wrong side, inf for a zero reach)"
    )

    def evaluate(self, batch: Any) -> Evaluation:
        a = batch.arrays
        p, pe, nrm, w = a["p"], a["p_error"], a["n"], a["w"]
        po = roff.offset_ray_origin(p, pe, nrm, w, prec=batch.prec)
        side = offset_side(po, p, pe, nrm, w)
        excluded = side.nonfinite
        violated = ~excluded & (side.margin_sign <= 0)
        ratio = side.offset_over_reach
        # The exact margins and shortfalls of the violated rows only (violations are rare).
        rows = np.flatnonzero(violated)
        margin_v, shortfall_v = side.exact_at(rows)
        score = np.full(violated.size, np.nan)
        score[rows] = shortfall_v
        sub_claim = np.full(violated.size, None, dtype=object)
        sub_claim[rows] = ["on_plane" if m == 0 else "wrong_side" for m in margin_v.tolist()]
        oracle = {"margin": side.exact_at(np.arange(violated.size))[0]} if DETAIL.get() else {}
        return Evaluation(
            violated=violated,
            score=score,
            metrics={
                "offset_over_reach": Metric.of(ratio[~excluded], rows=np.flatnonzero(~excluded)),
                # Tightness: the error box's reach over the offset (< 1 when right).
                "reach_ratio": Metric.of(
                    _inverse(ratio[~excluded]), rows=np.flatnonzero(~excluded)
                ),
                "excluded": Metric.of(excluded.astype(np.int64)),
                "oracle.filter_failed": filter_metric(side),
            },
            oracle=oracle,
            answer={"origin": po, "p": p, "p_error": pe, "n": nrm, "w": w},
            # margin 0: the origin lies on the plane through a corner of the box; < 0: beyond
            signature={"sub_claim": sub_claim},
        )


def _geometric_normal(p0, p1, p2, prec):
    """pbrt Triangle's n = Normalize(Cross(dp02, dp12)) in the working dtype."""
    a, b = p0 - p2, p1 - p2
    c = np.cross(a, b).astype(prec.dtype)
    length = np.sqrt((c * c).sum(axis=1, dtype=prec.dtype)).astype(prec.dtype)
    return (c / length[:, None]).astype(prec.dtype)


class SpawnNoSelfHit(ReferenceProperty):
    """A ray spawned from a triangle hit never re-hits that triangle (pbrt's Reintersect)."""

    base_id = "spawn.no_self_hit"
    claim = (
        "Rays spawned with spawn_ray (along w_out) and spawn_ray_to (toward p_to) from a hit "
        "point of intersect_triangle (p, p_error) never hit the same triangle again."
    )
    families = ("spawned",)
    family_params = {"spawned": {"shape": "triangle"}}
    metrics = {
        "self_hit.spawn_ray": "1 where the spawn_ray ray re-hit the triangle",
        "self_hit.spawn_ray_to": "1 where the spawn_ray_to ray re-hit the triangle",
        "offset_over_reach": "s (origin - p) . n / sum |n_k| e_k of the spawned origin",
        "reach_ratio": "sum |n_k| e_k / s (origin - p) . n of the spawned origin (< 1 when "
        "the side is right)",
        "primary_hits": "1 where the primary ray hit (only those spawn)",
        "oracle.filter_failed": "1 where the float filter sent the spawned origin's side "
        "(offset_over_reach) to the exact tier",
    }
    score_description = None  # a spawned ray re-hits its triangle, or it does not

    def evaluate(self, batch: Any) -> Evaluation:
        prec = batch.prec
        n = batch.n_cases
        o, d, tm = batch_rays(batch)
        p0, p1, p2 = face_vertices(batch, 0)
        hits = rtri.intersect_triangle(o, d, tm, p0, p1, p2, prec=prec)
        h = hits.hit
        nrm = _geometric_normal(p0, p1, p2, prec)
        w_out = batch.extras["w_out"].reshape(n, 3)
        p_to = batch.extras["p_to"].reshape(n, 3)
        p = np.where(h[:, None], hits.p, 0).astype(prec.dtype)
        pe = np.where(h[:, None], hits.p_error, 0).astype(prec.dtype)
        violated = np.zeros(n, dtype=bool)
        metrics = {"primary_hits": Metric.of(h.astype(np.int64))}
        answer: dict[str, Any] = {"primary_hit": h, "p": p, "p_error": pe}
        with np.errstate(all="ignore"):
            spawned = {
                "spawn_ray": roff.spawn_ray(p, pe, nrm, w_out, prec=prec),
                "spawn_ray_to": roff.spawn_ray_to(p, pe, nrm, p_to, prec=prec),
            }
        rehits = []
        for name, (so, sd, stm) in spawned.items():
            re = rtri.intersect_triangle(so, sd, stm, p0, p1, p2, prec=prec)
            bad = h & re.hit
            rehits.append((name, bad))
            violated |= bad
            metrics[f"self_hit.{name}"] = Metric.of(bad[h].astype(np.int64), rows=np.flatnonzero(h))
            answer[f"{name}.origin"], answer[f"{name}.t"] = so, re.t
        # The side of the spawned origin, asked on the primary hits (only those spawn).
        side = offset_side(*(x[h] for x in (spawned["spawn_ray"][0], p, pe, nrm, w_out)))
        ratio = side.offset_over_reach
        read = np.flatnonzero(h)[~np.isnan(ratio)]  # the primary hits with a reading
        metrics["offset_over_reach"] = Metric.of(ratio[~np.isnan(ratio)], rows=read)
        metrics["reach_ratio"] = Metric.of(_inverse(ratio[~np.isnan(ratio)]), rows=read)
        metrics["oracle.filter_failed"] = filter_metric(side)
        detail = (
            {"primary_t_exact": ray_triangle(o, d, p0, p1, p2, tm, prec=prec).t}
            if DETAIL.get()
            else {}
        )
        return Evaluation(
            violated=violated,
            metrics=metrics,
            oracle=detail,
            answer=answer,
            signature={"spawned_ray": failed_labels(rehits)},
        )


register_reference(OffsetCorrectSide, SpawnNoSelfHit)
