"""Reference-level box property: ``box.conservative`` (docs/design.md section 5).

pbrt's slab test (:func:`robustray.shapes.box.intersect_box`) must keep every hit of the
exact ray segment, decided by the filtered box oracle (:func:`harness.oracle.ray_box`).
Variants (see :mod:`.reference`): ``box.conservative`` checks pbrt's two IntersectP forms
(generic and precomputed) and ``box.conservative.corrected`` robustray's corrected test. The
faithful one fails with a documented counterexample (docs/findings.md).
"""

from __future__ import annotations

from typing import Any

import numpy as np

import robustray.shapes.box as rbox
from harness.oracle import ray_box

from .metric import Metric
from .outcome import failed_labels
from .reference import (
    DETAIL,
    FILTER_FAILED_PER_CASE,
    Evaluation,
    ReferenceProperty,
    batch_rays,
    filter_failed_per,
    filter_metric,
    questions_sent,
    register_reference,
)

__all__ = ["BoxConservative"]


class BoxConservative(ReferenceProperty):
    """pbrt's slab test never misses a box that the ray segment meets exactly."""

    base_id = "box.conservative"
    has_corrected = True
    claim = (
        "intersect_box reports a hit for every ray whose segment 0 <= t <= tmax meets the "
        "closed box exactly (faithful: pbrt's generic and precomputed IntersectP)."
    )
    # box_graze (harness.families.extra): off-lattice rays touching an edge or corner, where
    # the slab distances are inexact and the 1 + 2 gamma(3) factor is what keeps the hit.
    families = ("box_face", "box_edge", "box_corner", "box_graze")
    metrics = {
        "t0_rel_error": "|t0 - t_enter| / t_enter on hits (exact, rounded once)",
        "t1_over_exit": "t1 / t_exit on hits with a finite exit (>= 1 when t1 is conservative)",
        "exit_ratio": "t_exit / t1 on hits with a finite exit (<= 1 when t1 is conservative)",
        "oracle.filter_failed": FILTER_FAILED_PER_CASE,
        "oracle.filter_failed.readings": filter_failed_per(
            "kernel's hit whose readings (t0_rel_error, t1_over_exit, exit_ratio)",
            by="double-double",
        ),
        "missed.<variant>": "1 where that kernel variant missed an exact hit",
    }
    score_description = (
        "the share of the missed segment that lies in the closed box, (t_exit - t_enter) / "
        "t_exit with both clipped to [0, tmax]: 0 when it meets the box at one point, 1 when "
        "it starts in the box (exact, rounded once)"
    )

    def _kernels(self) -> tuple[str, ...]:
        return ("generic", "precomputed") if self.variant == "faithful" else ("corrected",)

    def evaluate(self, batch: Any) -> Evaluation:
        o, d, tm = batch_rays(batch)
        corners = np.repeat(batch.vertices[:, :8], batch.rays_per_scene, axis=0)
        lo, hi = corners.min(axis=1), corners.max(axis=1)
        oracle = ray_box(o, d, tm, lo, hi, prec=batch.prec)
        violated = np.zeros(batch.n_cases, dtype=bool)
        metrics: dict[str, Metric] = {"oracle.filter_failed": filter_metric(oracle)}
        answer: dict[str, Any] = {}
        misses = []
        unsure = []
        for kern in self._kernels():
            hit, t0, t1 = rbox.intersect_box(o, d, tm, lo, hi, variant=kern, prec=batch.prec)
            missed = oracle.hit & ~hit
            misses.append((kern, missed))
            violated |= missed
            metrics[f"missed.{kern}"] = Metric.of(missed.astype(np.int64))
            answer[f"{kern}.hit"], answer[f"{kern}.t0"], answer[f"{kern}.t1"] = hit, t0, t1
            both = hit & oracle.hit
            enter_err, t1_over, exit_over, exact_tier = oracle.readings(t0, t1, both)
            entered, on = both & np.isfinite(t0), np.flatnonzero(both)
            metrics.setdefault("t0_rel_error", Metric()).add(
                enter_err[entered], rows=np.flatnonzero(entered)
            )
            metrics.setdefault("t1_over_exit", Metric()).add(t1_over[both], rows=on)
            # Tightness of the far-slab enlargement: exact exit over the returned t1 (<= 1
            # when t1 is conservative).
            metrics.setdefault("exit_ratio", Metric()).add(exit_over[both], rows=on)
            unsure.append(exact_tier[both])
        metrics["oracle.filter_failed.readings"] = questions_sent(unsure)
        score = np.full(batch.n_cases, np.nan)
        rows = np.flatnonzero(violated)
        score[rows] = oracle.inside_share(rows)
        detail = {"t_enter": oracle.t_enter, "t_exit": oracle.t_exit} if DETAIL.get() else {}
        return Evaluation(
            violated=violated,
            score=score,
            metrics=metrics,
            oracle={"hit": oracle.hit, "touch": oracle.touch, **detail, "pmin": lo, "pmax": hi},
            answer=answer,
            # which kernels miss, and whether the exact segment only touches the box (meets
            # its boundary alone) or passes through its interior
            signature={
                "kernels": failed_labels(misses),
                "touch": np.where(violated, oracle.touch.astype(object), None),
            },
        )


register_reference(BoxConservative)
