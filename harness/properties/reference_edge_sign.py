"""Reference-level triangle property ``tri.edge_sign`` (docs/design.md section 5).

Where a float edge function of pbrt's watertight test
(:func:`robustray.shapes.triangle.intersect_triangle`) rounds to zero, the kernel decides with
the exact signs (:func:`harness.oracle.predicates.edge_signs`): the sheared coordinates and the
float edge functions are recomputed here from pbrt's definitions, not taken from the kernel.
"""

from __future__ import annotations

from typing import Any

import numpy as np

import robustray.eft as reft
from harness.oracle.predicates import edge_signs

from .metric import Metric
from .outcome import failed_labels
from .reference import (
    Evaluation,
    FaceStack,
    ReferenceProperty,
    filter_failed_per,
    filter_metric,
    register_reference,
    violated_per,
)

__all__ = ["TriEdgeSign"]


def _max_component_index(abs_d: np.ndarray) -> np.ndarray:
    """pbrt's ``MaxComponentIndex`` (v4; v3 ``MaxDimension``) of each row of |d|:
    ``(x > y) ? ((x > z) ? 0 : 2) : ((y > z) ? 1 : 2)``. The comparisons are strict, so ties
    go to the higher index, and a NaN component makes its comparisons false."""
    x, y, z = abs_d[:, 0], abs_d[:, 1], abs_d[:, 2]
    return np.where(x > y, np.where(x > z, 0, 2), np.where(y > z, 1, 2))


def _sheared(o, d, p0, p1, p2, prec):
    """Steps 1-3 of pbrt's watertight test (translate, permute, shear x and y) in the working
    dtype, as :func:`robustray.shapes.triangle.intersect_triangle` performs them: the float
    coordinates its edge functions are computed from. The permutation is derived here from
    pbrt's definition, not taken from the kernel. Returns ((x0, x1, x2), (y0, y1, y2))."""
    with np.errstate(all="ignore"):
        kz = _max_component_index(np.abs(d))
        kx = (kz + 1) % 3
        ky = (kx + 1) % 3
        rows = np.arange(o.shape[0])
        dx, dy, dz = d[rows, kx], d[rows, ky], d[rows, kz]
        sx, sy = -dx / dz, -dy / dz
        xs, ys = [], []
        for p in (p0, p1, p2):
            pt = p - o
            xs.append(pt[rows, kx] + sx * pt[rows, kz])
            ys.append(pt[rows, ky] + sy * pt[rows, kz])
    return tuple(xs), tuple(ys)


# The edge function e_k uses the vertices (a, b): e0 = x1 y2 - y1 x2, e1 = x2 y0 - y2 x0,
# e2 = x0 y1 - y0 x1 (pbrt-v3/v4 IntersectTriangle).
_EDGE_PAIRS = ((1, 2), (2, 0), (0, 1))


def _float_edges(xs, ys, form, prec):
    """The edge functions in the working dtype *before* pbrt's double fallback, computed
    independently of the triangle module (v3: plain products; v4: DifferenceOfProducts)."""
    out = []
    with np.errstate(all="ignore"):
        for a, b in _EDGE_PAIRS:
            if form == "v3":
                out.append(xs[a] * ys[b] - ys[a] * xs[b])
            else:
                out.append(reft.difference_of_products(xs[a], ys[b], ys[a], xs[b], prec=prec))
    return out


class TriEdgeSign(ReferenceProperty):
    """Where a float edge function rounds to zero, the kernel decides with the exact signs."""

    base_id = "tri.edge_sign"
    claim = (
        "For every ray where an edge function of intersect_triangle rounds to zero in the "
        "working precision, a reported hit has exact edge functions (of the kernel's sheared "
        "float coordinates) of one sign, and b_i = 0 exactly where the exact e_i = 0 "
        "(float32: v3 and v4 forms, by pbrt's double recompute; float64: v4 form, whose "
        "DifferenceOfProducts keeps the sign; pbrt has no fallback in double builds)."
    )
    families = ("edge", "vertex")
    cost = 2.0
    metrics = {
        "rounded_to_zero.<form>": "1 per ray and face where some float edge function is 0",
        "inexact_zero.<form>": "1 where such a float zero is not an exact zero (the cases "
        "pbrt's double fallback exists for)",
        "violated.<form>": violated_per("edge form"),
        "unclaimed.v3_float64_wrong_sign_hit": "float64 v3 hits with mixed exact edge signs "
        "or a b_i = 0 whose exact e_i is not 0 (measured, not claimed: no fallback in double)",
        "excluded.underflow": "1 where an exact nonzero e_i or e_i / det is below the "
        "smallest normal (the zero could be an underflow, outside the assumptions)",
        "oracle.filter_failed": filter_failed_per(
            "ray and face with a float zero whose exact edge signs", by="double-double"
        ),
    }
    score_description = None  # the kernel's sign decision is exact, or it is not

    def evaluate(self, batch: Any) -> Evaluation:
        prec = batch.prec
        n = batch.n_cases
        violated = np.zeros(n, dtype=bool)
        metrics: dict[str, Metric] = {}
        answer: dict[str, Any] = {}
        oracle: dict[str, Any] = {}
        tiny = float(np.finfo(prec.dtype).tiny)
        excluded_all = np.zeros(n, dtype=bool)
        fails = {
            f"{form}.{part}": np.zeros(n, dtype=bool)
            for form in ("v4", "v3")
            for part in ("mixed_signs", "zero_mismatch")
        }
        stack = FaceStack.of(batch)
        m = stack.n * stack.faces
        xs, ys = _sheared(stack.o, stack.d, stack.p0, stack.p1, stack.p2, prec)
        float_edges = {form: _float_edges(xs, ys, form, prec) for form in ("v4", "v3")}
        zeros = {
            form: (fe[0] == 0) | (fe[1] == 0) | (fe[2] == 0) for form, fe in float_edges.items()
        }
        # The exact signs depend on the sheared coordinates alone: one question per row
        # where either form has a float zero.
        asked = np.flatnonzero(zeros["v4"] | zeros["v3"])
        exact = edge_signs([x[asked] for x in xs], [y[asked] for y in ys], tiny)
        signs = np.zeros((m, 3), dtype=np.int8)
        signs[asked] = exact.signs
        small = np.zeros(m, dtype=bool)
        small[asked] = exact.small
        nonfinite = np.zeros(m, dtype=bool)
        nonfinite[asked] = exact.nonfinite
        positive, negative = (signs > 0).any(axis=1), (signs < 0).any(axis=1)
        for form in ("v4", "v3"):
            claimed = prec.name == "float32" or form == "v4"
            fe_all, zero_all = float_edges[form], zeros[form]
            hits_all = stack.hits(form, prec)
            bs_all = (hits_all.b0, hits_all.b1, hits_all.b2)
            known_all = zero_all & ~nonfinite
            inexact_all = known_all & (
                ((fe_all[0] == 0) & (signs[:, 0] != 0))
                | ((fe_all[1] == 0) & (signs[:, 1] != 0))
                | ((fe_all[2] == 0) & (signs[:, 2] != 0))
            )
            excluded_rows = zero_all & (nonfinite | small)
            judged = zero_all & ~excluded_rows & hits_all.hit
            mixed_all = judged & positive & negative
            mismatch_all = judged & (
                ((bs_all[0] == 0) != (signs[:, 0] == 0))
                | ((bs_all[1] == 0) != (signs[:, 1] == 0))
                | ((bs_all[2] == 0) != (signs[:, 2] == 0))
            )
            for f in range(stack.faces):
                face = stack.face(f)
                zero, inexact = zero_all[face], inexact_all[face]
                mixed, zero_mismatch = mixed_all[face], mismatch_all[face]
                bad = mixed | zero_mismatch
                if claimed:
                    fails[f"{form}.mixed_signs"] |= mixed
                    fails[f"{form}.zero_mismatch"] |= zero_mismatch
                key = f"{form}.face{f}"
                for name, vals, rows in (
                    (f"rounded_to_zero.{form}", zero, None),
                    (f"inexact_zero.{form}", inexact[zero], np.flatnonzero(zero)),
                ):
                    metrics[name] = metrics.get(name, Metric()).merge(
                        Metric.of(vals.astype(np.int64), rows=rows)
                    )
                excluded_all |= excluded_rows[face]
                if claimed:
                    violated |= bad
                    metrics[f"violated.{form}"] = metrics.get(f"violated.{form}", Metric()).merge(
                        Metric.of(bad.astype(np.int64))
                    )
                else:
                    name = "unclaimed.v3_float64_wrong_sign_hit"
                    metrics[name] = metrics.get(name, Metric()).merge(
                        Metric.of(bad[zero].astype(np.int64), rows=np.flatnonzero(zero))
                    )
                if f == 0:
                    answer[f"{key}.hit"] = hits_all.hit[face]
                    answer[f"{key}.b"] = np.stack([b[face] for b in bs_all], axis=1)
                    answer[f"{key}.float_edges"] = np.stack([e[face] for e in fe_all], axis=1)
                    oracle[f"{key}.exact_edge_signs"] = np.where(
                        known_all[face][:, None], signs[face], 0
                    ).astype(np.int8)
        metrics["excluded.underflow"] = Metric.of(excluded_all.astype(np.int64))
        metrics["oracle.filter_failed"] = filter_metric(exact)
        return Evaluation(
            violated=violated,
            metrics=metrics,
            oracle=oracle,
            answer=answer,
            signature={"sub_claim": failed_labels(fails.items())},
        )


register_reference(TriEdgeSign)
