"""The base of the intersector-level properties: what any target (built in or third party)
must get right, and the machinery the catalogue modules share.

Semantics (docs/design.md section 5): a ray starts at t = 0 and a hit needs exact t > 0 and
t <= tmax; triangles are closed; a ray that must be hit is one whose exact crossing is
interior, or goes through a shared edge or a surrounded vertex; ties accept either face.
Every verdict is decided by the exact oracle (:mod:`harness.oracle`); where a claim needs a
tolerance, it is one of the documented :class:`~.tolerances.Tolerances`:

- *lateral*: ``lateral_ulps`` float32 ulps of the case's coordinate magnitude, measured in
  the plane perpendicular to the ray (how far outside a triangle a reported hit may lie, and
  how far inside a crossing must lie for a miss to count);
- *t*: ``t_cond`` times the problem's conditioning (how far the exact t moves when every
  input moves by one ulp, :func:`~.tolerances.conditioning`) plus ``t_ulps`` ulps of t.

Options are class attributes (``tolerances``, ``families``, ``family_params``); a campaign
plugin (``--plugin``) that assigns them, e.g.
``REGISTRY["tri.clear_miss"].tolerances = Tolerances(lateral_ulps=32)``, changes them in the
runner and in every worker.

A target that raises on a ray (narrowed from the call by bisection) or refuses to build a scene
gives no answer for those rays: the property that ran them does not evaluate them (neither
held nor violated), and the runner reports them as api.no_raise / api.builds, as it reports
deaths and hangs as api.no_crash / api.no_hang.

Each target is judged by its contract (docs/design.md section 6.6,
:class:`harness.targets.Contract`): a target without a per-ray tmax (``tmax: none``) is
judged on rays with tmax = +inf, which is also what :class:`~.scenes.SceneRunner` passes it;
a property that does not apply under a contract says why (:meth:`Property.contract_reason`);
a case where the only thing wrong is a declared convention is a convention event
(:attr:`IntersectorEvaluation.conventions`), counted apart from the violations.

The properties are in :mod:`.intersector_hits` (each ray's answer: hits, misses, the nearest
face), :mod:`.intersector_t` (the reported t: its accuracy, tmax, behind the origin) and
:mod:`.intersector_api` (the interface over calls); this module holds their base
class, :func:`judge_reported_hits` (a reported hit judged against the t tolerance) and the
exact nearest-hit searches they share.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np
from gmpy2 import mpq

from harness.oracle import (
    TriangleResult,
    collect_results,
    filter_failed,
    nearest_hit,
    ray_triangle,
)
from harness.oracle.mesh import BVH_MIN_FACES, cull_boxes, segment_box
from harness.targets.contract import contract_of
from robustray.errors import InvalidArgument
from robustray.precision import FLOAT32

from .base import MEASURE, Property
from .metric import Metric
from .outcome import BatchOutcome, Judged, Unanswered, first_signature, judged_cases
from .scenes import Answer, Flat, SceneRunner, face_oracle
from .tolerances import Tolerances, conditioning

__all__ = [
    "IntersectorEvaluation",
    "IntersectorProperty",
    "JudgedHits",
    "NearestHits",
    "answer_detail",
    "answered",
    "case_variant",
    "judged_batch",
    "judge_reported_hits",
    "hit_faces",
    "hit_pairs",
    "nearest_exact",
    "nearest_filtered",
    "nearest_rows",
    "oracle_detail",
    "ray_detail",
    "t_tolerance_rows",
]

_MPQ = type(mpq(0))

#: What an intersector property's evaluate() owes every violated row.
_FILL = "must call IntersectorEvaluation.why for every violated row"


# ---- evaluation record ---------------------------------------------------------------------


@dataclass
class IntersectorEvaluation:
    """What a property found on a batch: per-row flags, scores, metrics, the failure
    signature's columns (:meth:`why`) and (on request) details. ``score`` holds each row's
    score (:attr:`Property.score_description`; NaN where a row has none), or None when no row
    has one.

    ``conventions`` marks rows where the only thing wrong was a convention the target's
    contract declares (never also violated).

    ``raised`` and ``refused`` mark the rows the target gave no answer for (it raised on
    them, or refused their scene; :meth:`unanswered_by` collects them from the answers): they
    are not evaluated, whatever ``violated`` says of them, and :meth:`outcome` reports them
    as unanswered cases.
    """

    n: int
    violated: np.ndarray
    undecided: np.ndarray | None = None
    conventions: np.ndarray | None = None
    metrics: dict[str, Metric] = field(default_factory=dict)
    oracle: dict[str, Any] = field(default_factory=dict)
    target: dict[str, Any] = field(default_factory=dict)
    score: np.ndarray | None = None
    signature: dict[str, np.ndarray] = field(default_factory=dict)
    raised: np.ndarray | None = None
    refused: np.ndarray | None = None
    raise_error: str | None = None
    refuse_error: str | None = None

    def unanswered_by(self, *answers: Answer) -> None:
        """The rows any of ``answers`` left unanswered (in batch row order) are not evaluated."""
        for a in answers:
            self.note_raised(a.raised, a.error)
            self.refused = a.refused if self.refused is None else self.refused | a.refused
            self.refuse_error = self.refuse_error or a.refuse_error

    def note_raised(self, rows: np.ndarray, error: str | None) -> None:
        """Rows (an (n,) mask) on which a call of the target raised."""
        self.raised = rows if self.raised is None else self.raised | rows
        if rows.any():
            self.raise_error = self.raise_error or error

    @property
    def unanswered(self) -> np.ndarray:
        """(n,) rows not evaluated: the target raised on them or refused their scene."""
        out = np.zeros(self.n, bool)
        for m in (self.raised, self.refused):
            if m is not None:
                out |= m
        return out

    def outcome(self) -> BatchOutcome:
        """The batch's outcome: the evaluated rows' verdicts, the unanswered ones by kind (a
        row of a refused scene is "build", any other row the target raised on "raise")."""
        gone = self.unanswered
        refused = np.zeros(self.n, bool) if self.refused is None else self.refused
        undecided = None if self.undecided is None else self.undecided & ~gone
        conventions = None if self.conventions is None else self.conventions & ~gone
        out = BatchOutcome.from_mask(
            self.violated & ~gone, undecided, self.metrics, self.score, conventions=conventions
        )
        out.cases -= int(gone.sum())
        out.unanswered = {
            k: u
            for k, u in (
                ("build", Unanswered.from_mask(refused, self.refuse_error)),
                ("raise", Unanswered.from_mask(gone & ~refused, self.raise_error)),
            )
            if u.count
        }
        return out

    def scored(self, rows: np.ndarray, values: np.ndarray) -> None:
        """Set the score of batch rows ``rows`` to ``values`` (float64). Unlike metrics,
        scores are kept with :data:`~.base.MEASURE` off: the shrinker ranks by them."""
        if self.score is None:
            self.score = np.full(self.n, np.nan)
        self.score[np.asarray(rows, np.int64)] = np.asarray(values, np.float64)

    def why(self, rows, **values: Any) -> None:
        """Record signature fields for batch ``rows`` (an index array or a bool mask): each
        value a scalar for all of them or one per row (str, int or bool)."""
        idx = np.flatnonzero(rows) if np.asarray(rows).dtype == bool else np.asarray(rows)
        for name, v in values.items():
            col = self.signature.setdefault(name, np.full(self.n, None, dtype=object))
            if np.ndim(v):
                for i, x in zip(idx.tolist(), list(v), strict=True):
                    col[i] = x.item() if isinstance(x, np.generic) else x
            else:
                col[idx] = v.item() if isinstance(v, np.generic) else v

    def metric(self, name: str, values: np.ndarray, rows: np.ndarray) -> None:
        """Add metric ``name`` over ``values`` (one per row of ``rows``, batch indices)."""
        if not MEASURE.get():
            return
        m = Metric.of(np.asarray(values, np.float64))
        if m.worst is not None and len(rows):
            m.worst = str(int(rows[int(m.worst)]))
        self.metrics[name] = m

    def show(self, flat: Flat, ans: Answer, extra: dict[str, Any] | None = None, **rays) -> None:
        """Fill in what describe_case shows for row 0: the oracle's answer on every face
        (:func:`oracle_detail`, ``rays`` replacing ``O``, ``D``, ``T``), then ``extra``, and
        what the target answered."""
        self.oracle = {**oracle_detail(flat, 0, **rays), **(extra or {})}
        self.target = answer_detail(ans, 0)


def _json(v: Any) -> Any:
    """A JSON-safe, exact form of one detail value."""
    if v is None or isinstance(v, (bool, str)):
        return v
    if isinstance(v, _MPQ):
        return {"exact": f"{v.numerator}/{v.denominator}", "hex": float(v).hex()}
    if isinstance(v, (np.bool_,)):
        return bool(v)
    if isinstance(v, (int, np.integer)):
        return int(v)
    if isinstance(v, (float, np.floating)):
        return float(v).hex()
    if isinstance(v, np.ndarray):
        return [_json(x) for x in v.tolist()] if v.dtype != object else [_json(x) for x in v]
    if isinstance(v, (list, tuple)):
        return [_json(x) for x in v]
    if isinstance(v, dict):
        return {str(k): _json(x) for k, x in v.items()}
    return str(v)


def answer_detail(ans: Answer, i: int) -> dict[str, Any]:
    """What the target answered for row ``i`` (and the text of its raise, if it raised)."""
    out: dict[str, Any] = {"t": float(ans.t[i]), "prim": int(ans.prim[i])}
    if ans.b1 is not None:
        out["b1"], out["b2"] = float(ans.b1[i]), float(ans.b2[i])
    if ans.raised[i]:
        out["raised"] = ans.error
    if ans.refused[i]:
        out["refused"] = ans.refuse_error
    return out


def oracle_detail(flat: Flat, i: int, O=None, D=None, T="batch") -> dict[str, Any]:
    """Per face: the exact kind, whether it is hit and the exact t of its plane crossing."""
    rows = np.array([i])
    res = flat.per_face(rows, O=O, D=D, T=T)
    kind, hit, t = res.kind, res.hit, res.t
    faces = [
        {"face": j, "kind": str(kind[j, 0]), "hit": bool(hit[j, 0]), "t": t[j, 0]}
        for j in range(res.F)
    ]
    return {"faces": faces}


def ray_detail(O, D, T, i: int) -> dict[str, Any]:
    """Row ``i`` of the rays ``O``, ``D``, ``T`` (for a property that derives its own rays)."""
    return {"origin": O[i], "direction": D[i], "tmax": T[i]}


# ---- the base class ------------------------------------------------------------------------


class IntersectorProperty(Property):
    """A property of any target, checked against the exact oracle (see module docs).

    Subclasses implement :meth:`evaluate`; :meth:`check` and :meth:`describe_case` are both
    built on it, so a counterexample is described by the very computation that flagged it.
    """

    level = "intersector"
    precisions = ("float32",)
    tolerances: ClassVar[Tolerances] = Tolerances()

    def evaluate(self, batch: Any, target: Any, detail: bool) -> IntersectorEvaluation:
        """The target's answers on ``batch`` judged against the oracle, ray by ray; with
        ``detail`` the evaluation also carries what a counterexample shows."""
        raise NotImplementedError(f"{type(self).__name__} must implement evaluate()")

    def check(self, batch: Any, target: Any) -> BatchOutcome:
        with collect_results() as asked:
            ev = self.evaluate(judged_batch(batch, target), target, detail=False)
        if asked:
            # Every oracle question of the check (docs/design.md section 3): the filter's
            # failure rate, 1 per question (a face of a ray) it sent to the exact tier.
            ev.metrics.setdefault(
                "oracle.filter_failed", Metric.of(filter_failed(asked), per_case=False)
            )
        return ev.outcome()

    def _judged(self, batch: Any, target: Any) -> IntersectorEvaluation:
        """:meth:`evaluate` of ``batch`` on ``target`` with the metrics and the detail off."""
        token = MEASURE.set(False)
        try:
            return self.evaluate(judged_batch(batch, target), target, detail=False)
        finally:
            MEASURE.reset(token)

    def judge_signed(self, case: Any, target: Any) -> tuple[BatchOutcome, dict[str, Any] | None]:
        """One :meth:`evaluate` (metrics off): the outcome and row 0's signature fields."""
        ev = self._judged(case, target)
        outcome = BatchOutcome.from_mask(
            ev.violated, ev.undecided, ev.metrics, ev.score, conventions=ev.conventions
        )
        return outcome, first_signature(self.id, bool(ev.violated[0]), ev.signature, _FILL)

    def judge_cases(self, batch: Any, target: Any) -> list[Judged]:
        ev = self._judged(batch, target)
        return judged_cases(self.id, ev.violated, ev.score, ev.signature, _FILL)

    def describe_case(self, case: Any, target: Any) -> tuple[dict, dict]:
        if case.n_cases != 1:
            raise InvalidArgument(
                f"describe_case takes a one-case batch; got {case.n_cases} cases (use take([i]))"
            )
        ev = self.evaluate(judged_batch(case, target), target, detail=True)
        if ev.unanswered[0]:
            # Nothing to judge: the target's answer (the raise or the refusal) says why.
            oracle = {"violated": False, "not_evaluated": True, **ev.oracle}
        else:
            oracle = {"violated": bool(ev.violated[0]), **ev.oracle}
        if ev.undecided is not None and ev.undecided[0]:
            oracle["undecided"] = True
        if ev.conventions is not None and ev.conventions[0]:
            oracle["convention_event"] = True
        declared = contract_of(target).differences()
        if declared:
            oracle["contract"] = declared
        oracle["tolerances"] = self.tolerances.to_json()
        return _json(oracle), _json(ev.target)


def judged_batch(batch: Any, target: Any) -> Any:
    """The batch as ``target``'s contract has it judged: with tmax = +inf on every ray for a
    target without a per-ray tmax (``tmax: none``), since that is what it is asked; else
    ``batch`` itself."""
    if contract_of(target).has_tmax:
        return batch
    return dataclasses.replace(batch, tmax=np.full_like(batch.tmax, np.inf))


def answered(batch: Any, target: Any) -> tuple[Flat, Answer, IntersectorEvaluation]:
    """The batch flattened, the target's answers to the batch's own rays, and an evaluation
    with no violation yet, whose unanswered rows (the target raised on them or refused their
    scene) are not evaluated."""
    flat = Flat.of(batch)
    ans = SceneRunner(batch, target).intersect(batch.origins, batch.directions, batch.tmax)
    ev = IntersectorEvaluation(flat.N, np.zeros(flat.N, bool))
    ev.unanswered_by(ans)
    return flat, ans, ev


def t_tolerance_rows(tol: Tolerances, flat: Flat, rows, face, t64, b64, O=None, D=None):
    """float64 t tolerance and conditioning for (row, face) pairs whose exact t rounds to
    ``t64`` (float64) with barycentrics rounding to ``b64`` (n, 3)."""
    p0, p1, p2 = flat.face_rows(face, rows)
    o = (flat.O if O is None else O)[rows]
    d = (flat.D if D is None else D)[rows]
    cond = conditioning(o, d, p0, p1, p2, t64, b64)
    return tol.t_tolerance(cond, t64), cond


@dataclass
class NearestHits:
    """The exact nearest hit of each row over a set of (face, row) pairs
    (:func:`nearest_filtered`).

    ``face`` (-1 without a hit) and ``t64`` (the float64 nearest to its exact t, NaN without
    a hit) per row; ``pairs`` is the oracle's result over the pairs and ``pair`` the index of
    each row's nearest pair in it (-1 without a hit), so that exact comparisons of the
    nearest t (:meth:`compare`) and its exact value (:meth:`t_exact`) are asked of those
    pairs alone. ``pair_t64`` holds the float64 reading of the exact t of every pair of
    ``pairs`` that was read (NaN elsewhere).
    """

    face: np.ndarray
    t64: np.ndarray
    pairs: TriangleResult | None
    pair: np.ndarray
    pair_t64: np.ndarray | None = None
    #: the exact sign of ``t - RN(t)`` per pair index, as asked so far
    _residual: dict[int, int] = field(default_factory=dict, repr=False)

    def residual(self, p: np.ndarray) -> np.ndarray:
        """The exact sign (int8) of ``t - t64`` of pairs ``p`` (indices into :attr:`pairs`,
        each read in :attr:`pair_t64`), each pair asked of the oracle once
        (:meth:`~harness.oracle.TriangleResult.t_sign`)."""
        assert self.pairs is not None and self.pair_t64 is not None, "no pair was read"
        p = np.asarray(p, np.int64)
        todo = np.unique(p[~np.isin(p, list(self._residual))])
        if todo.size:
            got = self.pairs.t_sign(todo, self.pair_t64[todo])
            self._residual.update(zip(todo.tolist(), got.tolist(), strict=True))
        return np.array([self._residual[i] for i in p.tolist()], np.int8)

    def compare(self, k: np.ndarray, c: np.ndarray) -> np.ndarray:
        """The exact sign (int8) of (nearest t - ``c``) for rows ``k`` (which have a hit) and
        float64 values ``c``.

        Rounding is monotone, so ``c`` below (above) the float64 reading of t is below
        (above) t; only where they are equal is the exact sign of ``t - t64`` asked
        (:meth:`residual`, once per pair)."""
        assert self.pairs is not None, "no row has a hit"
        t64 = self.t64[k]
        out = np.sign(t64 - c).astype(np.int8)
        eq = np.flatnonzero(t64 == c)
        if eq.size:
            out[eq] = self.residual(self.pair[k[eq]])
        return out

    def t_exact(self, k: int) -> Any:
        """The exact nearest t (mpq) of row ``k``, None without a hit."""
        return self.t_exact_rows(np.array([k]))[0]

    def t_exact_rows(self, k: np.ndarray) -> np.ndarray:
        """The exact nearest t (mpq; None without a hit) of rows ``k``, in one oracle call."""
        out = np.full(k.size, None, dtype=object)
        has = np.flatnonzero(self.pair[k] >= 0) if self.pairs is not None else k[:0]
        if has.size:
            out[has] = self.pairs.t_at(self.pair[k[has]])
        return out


def nearest_exact(flat: Flat, rows: np.ndarray, hits: np.ndarray):
    """Exact nearest t (mpq or None) and its face over the faces ``hits`` (F, n) marks hit.

    Ties go to the lowest face index. The exact t of every hit (face, row) pair comes from
    one oracle call. :func:`nearest_filtered` answers the same question through the float
    filter, asking exact t of tied pairs only.
    """
    n = rows.size
    best_t = np.full(n, None, dtype=object)
    best_f = np.full(n, -1, np.int64)
    faces, ks = np.nonzero(hits)  # face-major: ascending face, then row
    if not faces.size:
        return best_t, best_f
    t_pairs = face_oracle(flat, faces, rows[ks])[0].t
    for j, k, ti in zip(faces.tolist(), ks.tolist(), t_pairs, strict=True):
        if best_t[k] is None or ti < best_t[k]:
            best_t[k], best_f[k] = ti, j
    return best_t, best_f


def nearest_filtered(
    flat: Flat,
    rows: np.ndarray,
    hits: np.ndarray,
    pairs: tuple[TriangleResult, np.ndarray] | None = None,
) -> NearestHits:
    """The exact nearest hit over the faces ``hits`` (F, n) marks hit, for each of ``rows``
    (what :func:`nearest_exact` finds).

    Ties go to the lowest face index. One oracle call holds every hit (face, row) pair
    (``pairs``: a result already holding them and the (F, n) index of each pair in it, as
    :func:`hit_pairs` gives; else a new call); the order is read from the correctly rounded
    t of each pair: rounding is monotone, so a pair whose float64 t is below another's is
    nearer exactly. Only the pairs sharing a row's least float64 t are compared further:
    exactly equal to it (a tie) when the rounding of their ``t - t64`` is 0 for all of them,
    else by their exact t.
    """
    n = rows.size
    best_f = np.full(n, -1, np.int64)
    best_t = np.full(n, np.nan)
    pair = np.full(n, -1, np.int64)
    faces, ks = np.nonzero(hits)  # face-major: ascending face, then row
    if not faces.size:
        return NearestHits(best_f, best_t, None, pair)
    if pairs is None:
        res = face_oracle(flat, faces, rows[ks])[0]
        pid = np.arange(faces.size)
    else:
        res, index = pairs
        pid = index[faces, ks]
    idx = np.arange(faces.size)
    t64 = res.t_minus64(pid)
    pair_t64 = np.full(res.code.size, np.nan)
    pair_t64[pid] = t64
    # least t64 per row, then the pairs attaining it (ascending face within each row)
    np.fmin.at(best_t, ks, t64)
    at_min = t64 == best_t[ks]
    cand = idx[at_min]
    count = np.bincount(ks[cand], minlength=n)
    first = np.full(n, faces.size, np.int64)
    np.minimum.at(first, ks[cand], cand)  # the lowest face attaining the least t64
    pair[count > 0] = first[count > 0]
    near = NearestHits(best_f, best_t, res, pair, pair_t64)
    multi = np.flatnonzero(count > 1)
    if multi.size:
        sel = cand[np.isin(ks[cand], multi)]
        exact_tie = near.residual(pid[sel]) == 0
        still = np.unique(ks[sel[~exact_tie]])  # rows whose tied floats hide an order
        if still.size:
            grp = sel[np.isin(ks[sel], still)]
            t_ex = res.t_at(pid[grp])
            for k in still.tolist():
                mine = grp[ks[grp] == k]  # ascending face
                vals = t_ex[np.isin(grp, mine)]
                pair[k] = mine[min(range(mine.size), key=lambda m: (vals[m], m))]
    has = pair >= 0
    best_f[has] = faces[pair[has]]
    pair[has] = pid[pair[has]]
    return near


def hit_pairs(
    flat: Flat, rows: np.ndarray, within: np.ndarray | None = None
) -> tuple[np.ndarray, TriangleResult | None, np.ndarray]:
    """``(hits, result, index)``: ``hits`` (F, n) bool, the faces each of ``rows`` hits
    within its tmax (``flat.per_face(rows).hit``), without the triangle test on the (face,
    row) pairs whose segment provably misses the face's bounding box (a hit point lies on
    the closed face, inside its box): first where the face's box is disjoint from the
    segment's box (:func:`harness.oracle.mesh.segment_box`, finite segments only), then by
    the rigorous slab test (:func:`harness.oracle.mesh.cull_boxes`).

    ``within`` (n,) float64, optional: only hits at exact ``t <= within`` are asked about
    (NaN: every hit). The boxes are then tested against the segment up to
    ``min(tmax, within)``, so a face hit only beyond ``within`` may read as not hit (or as
    hit, where its box reaches the shorter segment); every hit at ``t <= within`` is found.

    ``result`` is the oracle's answer on the (face, row) pairs the boxes did not cull (None
    where there were none) and ``index`` (F, n) int64 the index of each pair in it (-1 for
    a culled pair), for the questions asked next about the hit pairs (:func:`nearest_filtered`).
    """
    rows = np.asarray(rows, np.int64)
    n, F = rows.size, flat.F
    tri = flat.verts[:, flat.faces]  # (S, F, 3 vertices, 3), float32
    # Vertex by vertex: numpy reduces a short axis many times slower than elementwise ops.
    v0, v1, v2 = tri[:, :, 0], tri[:, :, 1], tri[:, :, 2]
    lo = np.minimum(np.minimum(v0, v1), v2).astype(np.float64)
    hi = np.maximum(np.maximum(v0, v1), v2).astype(np.float64)
    scene = rows // flat.R
    end = flat.T[rows].astype(np.float64)
    if within is not None:
        w = np.asarray(within, np.float64)
        end = np.where(np.isnan(w), end, np.minimum(end, w))  # a NaN tmax stays NaN
    O64, D64 = flat.O[rows].astype(np.float64), flat.D[rows].astype(np.float64)
    maybe = np.ones((F, n), bool)
    s_lo, s_hi, boxed = segment_box(O64, D64, end)
    k = np.flatnonzero(boxed)
    if k.size:
        # axis by axis on (S, F) planes: contiguous gathers of the rows' scenes, (F, k) each
        sk = scene[k]
        ov = None
        for c in range(3):
            L = np.ascontiguousarray(lo[..., c].T)[:, sk]
            H = np.ascontiguousarray(hi[..., c].T)[:, sk]
            part = (L <= s_hi[k, c]) & (H >= s_lo[k, c])
            ov = part if ov is None else ov & part
        maybe[:, k] = ov
    face, kk = np.nonzero(maybe)  # face-major pairs
    out = np.zeros((F, n), bool)
    index = np.full((F, n), -1, np.int64)
    if not face.size:
        return out, None, index
    sc = scene[kk]
    culled = cull_boxes(O64[kk], D64[kk], end[kk], lo[sc, face], hi[sc, face])
    face, kk = face[~culled], kk[~culled]
    if not face.size:
        return out, None, index
    r = rows[kk]
    p0, p1, p2 = flat.face_rows(face, r)
    res = ray_triangle(flat.O[r], flat.D[r], p0, p1, p2, flat.T[r], prec=FLOAT32)
    out[face, kk] = res.hit
    index[face, kk] = np.arange(face.size)
    return out, res, index


def hit_faces(flat: Flat, rows: np.ndarray, within: np.ndarray | None = None) -> np.ndarray:
    """(F, n) bool: the faces each of ``rows`` hits within its tmax (the ``hits`` of
    :func:`hit_pairs`)."""
    return hit_pairs(flat, rows, within)[0]


def nearest_rows(flat: Flat, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Exact nearest t (mpq or None) and face (-1 on a miss) within tmax for ``rows``.

    Ties go to the lowest face index. Meshes of :data:`~harness.oracle.mesh.BVH_MIN_FACES`
    faces or more are searched scene by scene with the oracle's BVH mode, whose culling is
    conservative (the answer is the brute-force one); smaller scenes test every face.
    """
    if flat.F < BVH_MIN_FACES:
        return nearest_exact(flat, rows, flat.per_face(rows).hit)
    best_t = np.full(rows.size, None, dtype=object)
    best_f = np.full(rows.size, -1, np.int64)
    scene = rows // flat.R
    for s in np.unique(scene).tolist():
        k = np.flatnonzero(scene == s)
        r = rows[k]
        res = nearest_hit(
            flat.verts[s], flat.faces, flat.O[r], flat.D[r], flat.T[r], prec=FLOAT32, accel="bvh"
        )
        best_t[k], best_f[k] = res.t, res.face
    return best_t, best_f


def case_variant(flat: Flat, k: int) -> np.ndarray:
    """A variant in [0, k) per row that depends only on the row's ray (its float bits).

    Properties that derive rays (tri.tmax, tri.behind_origin) choose the derivation per case
    from this, not from the row index, so that a case taken out of its batch (shrinking,
    describe_case, replay) is derived the same way.
    """
    bits = np.concatenate([flat.O, flat.D], axis=1).view(np.uint32).astype(np.uint64)
    mix = (bits * np.array([1, 3, 5, 7, 11, 13], np.uint64)).sum(axis=1)
    return ((mix ^ (mix >> np.uint64(7))) % np.uint64(k)).astype(np.int64)


# ---- reported hits judged against the t tolerance -------------------------------------------


@dataclass
class JudgedHits:
    """The reported hits :func:`judge_reported_hits` judged, one entry each.

    ``rows`` are batch rows (ascending); ``offset`` the float64 nearest to the exact
    ``t - c`` (t: where each row's ray meets its reported face's plane; c: the float the
    claim measures it against, ``against``), ``tolerance`` the t tolerance there (float64,
    +inf where the conditioning is not finite), ``conditioning`` and ``t64`` (the float64
    nearest to the exact t) what it was computed from, ``readings`` what the property
    measured for each (a metric's values; the property fills them), ``face_kind`` the
    oracle's kind of the reported face (:data:`harness.oracle.KINDS`: interior, edge,
    vertex, miss...).
    """

    rows: np.ndarray
    offset: np.ndarray
    tolerance: np.ndarray
    conditioning: np.ndarray
    t64: np.ndarray
    readings: np.ndarray
    face_kind: np.ndarray
    _result: TriangleResult = field(repr=False)
    _picked: np.ndarray = field(repr=False)
    _against: np.ndarray | None = field(repr=False)

    def t_exact(self, k: int) -> Any:
        """The exact t (mpq) of judged hit ``k``."""
        return self._result.t_at(self._picked[k : k + 1])[0]

    def beyond(self, sign: int) -> np.ndarray:
        """Exactly ``sign (t - c) > tolerance`` per judged hit (``|t - c|`` for sign 0);
        False where the tolerance is not finite or c was not.

        Rounding is monotone and odd, so the float64 reading :attr:`offset` decides the
        comparison with the float64 tolerance wherever they differ; where they are equal
        the exact ``t - c`` is compared."""
        x = np.abs(self.offset) if sign == 0 else sign * self.offset
        tol = self.tolerance
        out = x > tol
        tie = np.flatnonzero((x == tol) & np.isfinite(tol))
        if tie.size:
            t = self._result.t_at(self._picked[tie])
            c = np.zeros(tie.size) if self._against is None else self._against[tie]
            for m, k in enumerate(tie.tolist()):
                e = t[m] - mpq(float(c[m]))
                out[k] = (abs(e) if sign == 0 else sign * e) > mpq(float(tol[k]))
        return out


def judge_reported_hits(
    tolerances: Tolerances,
    flat: Flat,
    ans: Answer,
    *,
    select: Callable[[TriangleResult, np.ndarray], np.ndarray],
    against: np.ndarray | None = None,
    O: np.ndarray | None = None,
    D: np.ndarray | None = None,
    reported: TriangleResult | None = None,
) -> JudgedHits | None:
    """The reported hits a claim on t is about, with what judging them against the t tolerance
    of their reported face needs.

    The oracle answers, for every row the target reported a hit on, where its ray (``O``,
    ``D`` (N, 3) when the property derived its own rays) meets the reported face's plane;
    ``select(result, rows)`` picks, as a bool mask over those rows, the hits the claim is
    about (from the oracle's exact classification). For each picked hit the oracle reads the
    float64 nearest to its exact t, to ``t - c`` with ``c = against[row]`` (``against``
    (N,) float64; 0 when None; NaN where c is not finite) and to its barycentrics, which
    give its t tolerance. The property then decides its verdicts from
    :attr:`JudgedHits.offset` and :meth:`JudgedHits.beyond` (exact) and fills
    :attr:`JudgedHits.readings`. Returns None when no hit was picked. ``reported``: the
    oracle's result on those (reported face, row) pairs (tmax unbounded) where the caller
    already holds it (:meth:`~harness.oracle.TriangleResult.take` of a larger result).
    """
    rows = np.flatnonzero(ans.hit)
    if not rows.size:
        return None
    face = ans.prim[rows]
    res = face_oracle(flat, face, rows, O=O, D=D)[0] if reported is None else reported
    picked = np.flatnonzero(select(res, rows))
    if not picked.size:
        return None
    r = rows[picked]
    c = None if against is None else np.asarray(against, np.float64)[r]
    t64, offset, b64 = res.readings(picked, c)
    tol, cond = t_tolerance_rows(tolerances, flat, r, face[picked], t64, b64, O=O, D=D)
    return JudgedHits(
        r,
        offset,
        tol,
        cond,
        t64,
        np.full(picked.size, np.nan),
        res.kind[picked],
        res,
        picked,
        c,
    )
