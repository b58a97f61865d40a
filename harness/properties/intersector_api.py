"""Intersector-level properties of the target's interface and its behaviour over calls.

``api.deterministic`` (the same answers again, rebuilt, reordered), ``api.occluded_consistent``
(occluded agrees with intersect) and ``spawn.self_hit_rate`` (a measurement: how often rays
spawned from the target's own hits re-hit their face), on the conventions of
:mod:`.intersector`.
"""

from __future__ import annotations

import numpy as np

from robustray.errors import InvalidArgument

from .base import register
from .intersector import (
    IntersectorEvaluation,
    IntersectorProperty,
    answer_detail,
)
from .outcome import failed_labels
from .scenes import Answer, Flat, SceneRunner

__all__ = ["Deterministic", "OccludedConsistent", "SelfHitRate"]


# ---- api.deterministic ---------------------------------------------------------------------


def _same(a: Answer, b: Answer) -> np.ndarray:
    """Per row: bit-identical answers (NaN equals NaN, -0 differs from +0)."""

    def eq(x, y):
        return ((x == y) & (np.signbit(x) == np.signbit(y))) | (np.isnan(x) & np.isnan(y))

    same = eq(a.t, b.t) & (a.prim == b.prim)
    if a.b1 is not None and b.b1 is not None:
        same &= eq(a.b1, b.b1) & eq(a.b2, b.b2)
    return same


class Deterministic(IntersectorProperty):
    id = "api.deterministic"
    claim = (
        "The same rays give bit-identical answers when asked twice, on a scene built again, "
        "and with the rays of a batch in another order."
    )
    families = ("random", "inside_mesh", "edge")
    family_params = {"random": {"rays_per_scene": 16}}
    metrics = {}
    score_description = None  # answers are bit-identical, or they are not

    def evaluate(self, batch, target, detail):
        flat = Flat.of(batch)
        S, R = flat.S, flat.R
        first = SceneRunner(batch, target)
        O, D, T = batch.origins, batch.directions, batch.tmax
        a = first.intersect(O, D, T)
        b = first.intersect(O, D, T)
        # Reversed ray order within each scene, on a fresh build; answers mapped back.
        rev = np.arange(R)[::-1]
        c_rev = SceneRunner(batch, target).intersect(O[:, rev], D[:, rev], T[:, rev])

        def back(x):
            return None if x is None else x.reshape(S, R)[:, rev].reshape(-1)

        c = Answer(
            t=back(c_rev.t),
            prim=back(c_rev.prim),
            b1=back(c_rev.b1),
            b2=back(c_rev.b2),
            raised=back(c_rev.raised),
            error=c_rev.error,
            excused=back(c_rev.excused),
            refused=back(c_rev.refused),
            refuse_error=c_rev.refuse_error,
        )
        again, rebuilt = ~_same(a, b), ~_same(a, c)
        ev = IntersectorEvaluation(flat.N, again | rebuilt)
        ev.unanswered_by(a, b, c)
        ev.why(
            again | rebuilt,
            sub_claim=failed_labels(
                (("differs_when_asked_again", again), ("differs_rebuilt_reordered", rebuilt))
            )[again | rebuilt],
        )
        if detail:
            ev.oracle = {"expected": "three identical answers"}
            ev.target = {
                "first": answer_detail(a, 0),
                "again": answer_detail(b, 0),
                "rebuilt_reordered": answer_detail(c, 0),
            }
        return ev


# ---- api.occluded_consistent ---------------------------------------------------------------


class OccludedConsistent(IntersectorProperty):
    id = "api.occluded_consistent"
    claim = (
        "occluded(rays, tmax) is True exactly where intersect(rays, tmax) reports a hit, "
        "for the batch's tmax and for tmax set to the target's own reported t."
    )
    families = ("random", "edge", "vertex", "inside_mesh")
    requires = frozenset({"occluded"})
    metrics = {"disagreement_rate": "fraction of (ray, tmax) pairs where the two disagree"}
    score_description = None  # the two queries agree, or they do not

    def evaluate(self, batch, target, detail):
        flat = Flat.of(batch)
        S, R = flat.S, flat.R
        runner = SceneRunner(batch, target)
        if not runner.has_occluded:
            raise InvalidArgument(
                f"{self.id} needs a target with occluded(); this one has none (the runner "
                "skips it for such targets)"
            )
        O, D, T0 = batch.origins, batch.directions, batch.tmax
        a0 = runner.intersect(O, D, T0)
        occ0, r0, e0 = runner.occluded(O, D, T0)
        with np.errstate(all="ignore"):
            own = np.where(a0.hit & np.isfinite(a0.t), a0.t.astype(np.float32), flat.T).astype(
                np.float32
            )
        T1 = own.reshape(S, R)
        a1 = runner.intersect(O, D, T1)
        occ1, r1, e1 = runner.occluded(O, D, T1)
        bad0 = occ0 != a0.hit
        bad1 = occ1 != a1.hit
        ev = IntersectorEvaluation(flat.N, bad0 | bad1)
        ev.unanswered_by(a0, a1)
        ev.note_raised(r0 | r1, e0 or e1)
        # which tmax disagrees, and which way (occluded without a hit, or the reverse)
        labels = failed_labels(
            (
                ("batch_tmax.occluded_without_hit", bad0 & occ0),
                ("batch_tmax.hit_not_occluded", bad0 & ~occ0),
                ("own_t.occluded_without_hit", bad1 & occ1),
                ("own_t.hit_not_occluded", bad1 & ~occ1),
            )
        )
        judged = bad0 | bad1
        ev.why(judged, sub_claim=labels[judged])
        ev.metric(
            "disagreement_rate",
            np.concatenate([bad0, bad1]).astype(float),
            np.concatenate([np.arange(flat.N), np.arange(flat.N)]),
        )
        if detail:
            ev.oracle = {"expected": "occluded == (intersect hit) for each tmax"}
            ev.target = {
                "batch_tmax": {
                    "tmax": flat.T[0],
                    "intersect": answer_detail(a0, 0),
                    "occluded": bool(occ0[0]),
                },
                "own_t_as_tmax": {
                    "tmax": own[0],
                    "intersect": answer_detail(a1, 0),
                    "occluded": bool(occ1[0]),
                },
            }
        return ev


# ---- spawn.self_hit_rate -------------------------------------------------------------------


class SelfHitRate(IntersectorProperty):
    """How often a ray spawned from the target's own hit point re-hits the face it left.

    The hit point is p = o + t d in float32 from the reported t (how a renderer without
    pbrt's error bounds computes it), with no offset. Two rays leave it with tmax = +inf: the
    mirror reflection r = d - 2 (d . n) n / (n . n) (float32, n the face's geometric normal)
    and, where the family supplies one (``spawned``'s extras ``w_out``), a random direction.
    A re-hit is a reported hit on the same face. This measures; it claims nothing (pbrt's own
    tests require 0 re-hits, but only with offset origins).
    """

    id = "spawn.self_hit_rate"
    claim = (
        "Measures the rate at which rays spawned from the target's own hits, without an "
        "offset, re-hit the face they leave."
    )
    families = ("spawned", "grazing", "far")
    metric_only = True
    metrics = {
        "self_hit_rate_reflected": "fraction of reflected spawned rays re-hitting their face",
        "self_hit_rate_random": "fraction of random-direction spawned rays re-hitting their face",
    }

    def evaluate(self, batch, target, detail):
        flat = Flat.of(batch)
        S, R = flat.S, flat.R
        runner = SceneRunner(batch, target)
        a = runner.intersect(batch.origins, batch.directions, batch.tmax)
        h = a.hit & np.isfinite(a.t)
        rows = np.flatnonzero(h)
        f = np.where(h, a.prim, 0)
        p0, p1, p2 = flat.face_rows(f, np.arange(flat.N))
        with np.errstate(all="ignore"):
            t32 = np.where(h, a.t, 0).astype(np.float32)
            p = np.where(h[:, None], flat.O + t32[:, None] * flat.D, flat.O).astype(np.float32)
            n = np.cross(p1 - p0, p2 - p0).astype(np.float32)
            dn = np.sum(flat.D * n, axis=1, dtype=np.float32)
            nn = np.sum(n * n, axis=1, dtype=np.float32)
            refl = (flat.D - (np.float32(2) * dn / nn)[:, None] * n).astype(np.float32)
        inf = np.full((S, R), np.inf, np.float32)
        spawned = {"reflected": refl}
        if "w_out" in batch.extras:
            spawned["random"] = batch.extras["w_out"].reshape(flat.N, 3).astype(np.float32)
        selfhit = np.zeros(flat.N, bool)
        answers = {}
        ev = IntersectorEvaluation(flat.N, selfhit)
        for name, w in spawned.items():
            w = np.where(h[:, None], w, flat.D).astype(np.float32)
            b = runner.intersect(p.reshape(S, R, 3), w.reshape(S, R, 3), inf)
            again = h & b.hit & (b.prim == a.prim)
            selfhit |= again
            ev.why(again, **{f"rehit_{name}": True})
            answers[name] = b
            ev.metric(f"self_hit_rate_{name}", again[rows].astype(float), rows)
        ev.unanswered_by(a, *answers.values())
        if detail:
            ev.oracle = {
                "spawn_origin": p[0],
                "directions": {k: (refl if k == "reflected" else spawned[k])[0] for k in spawned},
            }
            ev.target = {
                "primary": answer_detail(a, 0),
                **{k: answer_detail(b, 0) for k, b in answers.items()},
            }
        return ev


for _cls in (Deterministic, OccludedConsistent, SelfHitRate):
    register(_cls())
