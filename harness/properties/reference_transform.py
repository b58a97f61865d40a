"""Reference-level transform property: ``transform.point_error``.

pbrt-v3's ``Transform(p, &pError)``, ``Transform(p, pErrIn, &pErrOut)`` and their vector
forms (:meth:`robustray.transform.Transform.apply_point_with_error`,
:meth:`~robustray.transform.Transform.apply_vector_with_error`) return a componentwise bound
on the distance of the computed image from the exact image, under the stored matrix, of every
point of the input's error box. The ``transforms`` family gives one matrix per case; the whole
batch goes through one row-wise transform (:attr:`robustray.transform.Transform.rows`), which
is, row for row, the arithmetic of one transform per case.

Each claim is decided exactly (docs/design.md section 3): the deviation of a component,
``|sum_j m_rj x_j (+ m_r3) - out_r| + sum_j |m_rj| e_j``, is a sum of exact products of
floats, so a certified float filter (:func:`_deviation_filter`: every product split by
:func:`~harness.oracle.filters.two_prod`, the sums by exact expansions) decides the sign of
``bound_r - deviation`` and rounds ``deviation / bound_r`` once, and the exact tier (``mpq``)
takes the rows it leaves. ``oracle.filter_failed`` records that fraction.
"""

from __future__ import annotations

from typing import Any

import numpy as np

import robustray.transform as rtf
from harness.oracle import expansions as xp
from harness.oracle import filters as fl

from .metric import Metric
from .outcome import failed_labels
from .reference import (
    Evaluation,
    ReferenceProperty,
    exact_or_none,
    filter_failed_per,
    questions_sent,
    register_reference,
)

__all__ = ["TransformPointError"]

_KINDS = ("point", "point_with_error", "vector", "vector_with_error")


def _deviation_filter(m, x, e, out, err, translate: bool, float32: bool):
    """The filter of :func:`_deviation_exact` on every row: ``(decided, violated_r,
    ratio)`` with ``violated_r`` (N, 3) bool and ``ratio`` (N,) float64, meaningful where
    ``decided``.

    Per component r: ``image_r - out_r = sum_j m_rj x_j (+ m_r3) - out_r`` is the exact sum
    of the two parts of each :func:`~harness.oracle.filters.two_prod` and of the floats
    ``m_r3`` and ``-out_r``, distilled by :func:`~harness.oracle.expansions.expansion_sum` to a
    double-double with a bound; times its sign it is ``|image_r - out_r|``, and with the
    parts of ``|m_rj| e_j`` the deviation is one more expansion (the bounds added), as is
    ``bound_r - deviation``. Decided where both signs are certain
    (:func:`~harness.oracle.expansions.exact_sign`) and the rounding of ``deviation / bound_r``
    is (:func:`~harness.oracle.expansions.rounded_ratio`; a zero deviation reads 0, a nonzero
    one over a zero bound inf). Rows with inputs outside
    :func:`~harness.oracle.filters.safe_degree` of degree 2 are left to the exact tier.
    """
    n = x.shape[0]
    cols = [m.reshape(n, 16), x, out, err] + ([] if e is None else [e])
    with np.errstate(invalid="ignore"):
        ok = np.isfinite(np.concatenate(cols, axis=1)).all(axis=1)
    ok &= fl.safe_degree(*cols, degree=2, float32=float32)
    violated = np.zeros((n, 3), dtype=bool)
    ratio = np.zeros(n)
    decided = ok.copy()
    for r in range(3):
        terms = []
        for j in range(3):
            terms += list(fl.two_prod(m[:, r, j], x[:, j]))
        if translate:
            terms.append(m[:, r, 3])
        terms.append(-out[:, r])
        diff = xp.expansion_sum(terms, passes=3)
        s_dev, d_dev = xp.exact_sign(diff)
        # |image - out| is diff times its sign; the incoming error's terms are added exactly
        f = np.where(s_dev < 0, -1.0, 1.0)
        dev_terms = [diff.hi * f, diff.lo * f]
        if e is not None:
            for j in range(3):
                dev_terms += list(fl.two_prod(np.abs(m[:, r, j]), e[:, j]))
        dev = xp.expansion_sum(dev_terms, passes=3)
        dev = fl.DD(dev.hi, dev.lo, dev.err + diff.err)
        gap = xp.expansion_sum([err[:, r], -dev.hi, -dev.lo], passes=3)
        s_gap, d_gap = xp.exact_sign(fl.DD(gap.hi, gap.lo, gap.err + dev.err))
        s_zero, d_zero = xp.exact_sign(dev)
        q, d_q = xp.rounded_ratio(dev, err[:, r])
        zero = d_zero & (s_zero == 0)
        no_bound = err[:, r] == 0  # the reading is then inf (0 for a zero deviation)
        decided &= d_dev & d_gap & (d_q | zero | no_bound)
        violated[:, r] = s_gap < 0
        ratio = np.maximum(ratio, np.where(zero, 0.0, np.where(no_bound, np.inf, q)))
    return decided, violated, ratio


def _deviation_exact(m, x, e, out, err, translate: bool, rows):
    """The exact verdicts and readings of the rows ``rows``: ``(violated_r, ratio, skip)``,
    ``skip`` where an input or output is not finite (overflow: outside the bound's
    assumptions; neither violated nor read)."""
    n = x.shape[0]
    violated = np.zeros((n, 3), dtype=bool)
    ratio = np.full(n, np.nan)
    skip = np.zeros(n, dtype=bool)
    zero = np.zeros(3, dtype=x.dtype)
    for i in rows.tolist():
        em = exact_or_none(m[i])
        ex, ee = exact_or_none(x[i]), exact_or_none(e[i] if e is not None else zero)
        eo, eerr = exact_or_none(out[i]), exact_or_none(err[i])
        if any(v is None for v in (*eo, *eerr, *em.ravel(), *ex)):
            skip[i] = True
            continue
        worst = 0.0
        for r in range(3):
            image = sum(em[r, j] * ex[j] for j in range(3))
            if translate:
                image += em[r, 3]
            dev = abs(image - eo[r]) + sum(abs(em[r, j]) * ee[j] for j in range(3))
            violated[i, r] = dev > eerr[r]
            worst = max(worst, float(dev / eerr[r]) if eerr[r] else (0.0 if dev == 0 else np.inf))
        ratio[i] = worst
    return violated, ratio, skip


class TransformPointError(ReferenceProperty):
    """pbrt-v3's transformed-point (and vector) error bounds hold, with and without input error."""

    base_id = "transform.point_error"
    claim = (
        "Transform.apply_point_with_error / apply_vector_with_error return a componentwise "
        "bound on the distance from the exact image (under the stored matrix) of every point "
        "of the input error box, with and without incoming error."
    )
    families = ("transforms",)
    metrics = {
        "ratio.point": "worst |exact - computed| / bound over the components (no input error)",
        "ratio.point_with_error": "the same with incoming error (worst corner of the box)",
        "ratio.vector": "the same for vectors (no input error)",
        "ratio.vector_with_error": "vectors with incoming error",
        "oracle.filter_failed": filter_failed_per("case and bound whose verdict and reading"),
    }
    score_description = (
        "worst |exact - computed| / bound over the components, points and vectors, with and "
        "without input error (float64 reading)"
    )

    def evaluate(self, batch: Any) -> Evaluation:
        prec = batch.prec
        a = batch.arrays
        n = batch.n_cases
        m_all, pts, perr, vec = a["matrix"], a["point"], a["point_error"], a["vector"]
        violated = np.zeros(n, dtype=bool)
        ratios: dict[str, np.ndarray] = {}
        outs: dict[str, np.ndarray] = {}
        errs: dict[str, np.ndarray] = {}
        # signature: which of the four bounds fails, and in which components
        fails: dict[str, np.ndarray] = {}
        failed = []
        t = rtf.Transform(m_all, m_all, prec=prec)  # m_inv unused by the checks
        m64 = m_all.astype(np.float64)
        f32 = prec.dtype == np.float32
        forced = fl.exact_forced()
        for kind, x, e in (
            ("point", pts, None),
            ("point_with_error", pts, perr),
            ("vector", vec, None),
            ("vector_with_error", vec, perr),
        ):
            with np.errstate(all="ignore"):
                if kind.startswith("point"):
                    out, err = t.apply_point_with_error(x, e)
                else:
                    out, err = t.apply_vector_with_error(x, e)
            outs[kind], errs[kind] = out, err
            translate = kind.startswith("point")
            args = (
                x.astype(np.float64),
                None if e is None else e.astype(np.float64),
                out.astype(np.float64),
                err.astype(np.float64),
                translate,
            )
            with np.errstate(all="ignore"):  # rows past the range are left to the exact tier
                decided, bad_r, ratio = _deviation_filter(m64, *args, float32=f32)
            if forced:
                decided[:] = False
            failed.append(~decided)
            rest = np.flatnonzero(~decided)
            bad_x, ratio_x, _ = _deviation_exact(m_all, x, e, out, err, translate, rest)
            bad_r[rest], ratio[rest] = bad_x[rest], ratio_x[rest]
            violated |= bad_r.any(axis=1)
            ratios[kind] = ratio
            for r in range(3):
                fails[f"{kind}.{'xyz'[r]}"] = bad_r[:, r]
        with np.errstate(all="ignore"):
            score = np.fmax.reduce(np.stack(list(ratios.values())), axis=0)
        # Each reading names its case (the first axis of the ratios).
        metrics = {
            f"ratio.{k}": Metric.of(v[~np.isnan(v)], rows=np.nonzero(~np.isnan(v))[0])
            for k, v in ratios.items()
        }
        metrics["oracle.filter_failed"] = questions_sent(failed)
        return Evaluation(
            violated=violated,
            score=np.where(violated, score, np.nan),
            metrics=metrics,
            oracle={"matrix": m_all.reshape(n, 16), "point": pts, "point_error": perr},
            answer={
                **{f"{k}.out": v for k, v in outs.items()},
                **{f"{k}.error": v for k, v in errs.items()},
            },
            signature={"bound": failed_labels(fails.items())},
        )


register_reference(TransformPointError)
