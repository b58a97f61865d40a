"""A campaign plugin for the worst-counterexample tests (loaded by file path in every worker).

- family ``worst.receding``: one triangle and one ray per scene. The triangle lies in the
  plane z = x - X (tilted, so that the ray's t depends on x through the conditioning) around
  (X, 0, 0), and the ray starts at (X, 0, 4) heading down -z: it crosses the face at t = 4.
  X = 2^(22 - g) for the case's position g = batch_index * n_cases + i in the task (down to
  X = 1 from g = 22 on). tri.behind_origin reverses a third of these rays (the crossing moves
  to t = -4) and starts the others on the face (t = 0). The t tolerance grows with X (the
  ulps of x), so the depth behind the origin over the tolerance grows with the case's
  position: the first violation of a task is a mild one, the worst is thousands of times
  deeper.
- target ``worst:two_sided``: float64 Moller-Trumbore that tests the line, not the ray: it
  reports the nearest crossing of the line however far behind the origin (a mistake of
  intersectors that forget ``t > 0``).
"""

from __future__ import annotations

import numpy as np

from harness.campaign import register_family, register_target
from harness.families import CaseBatch
from harness.targets.moller_trumbore import mt_candidates, nearest_hits
from robustray.precision import FLOAT64

FAMILY = "worst.receding"
TARGET = "worst:two_sided"


def receding(family, params, seed, batch_index, n_cases, prec):
    g = batch_index * n_cases + np.arange(n_cases)
    x = np.ldexp(1.0, 22 - np.minimum(g, 22))
    zero = np.zeros(n_cases)
    one = np.ones(n_cases)
    p0 = np.stack([x - 1, -one, -one], axis=1)
    p1 = np.stack([x + 1, -one, one], axis=1)
    p2 = np.stack([x, 2 * one, zero], axis=1)
    dt = prec.dtype
    return CaseBatch(
        family=family,
        params=dict(params),
        seed=seed,
        batch_index=batch_index,
        prec=prec,
        vertices=np.stack([p0, p1, p2], axis=1).astype(dt),
        faces=np.array([[0, 1, 2]], np.int32),
        origins=np.stack([x, zero, 4 * one], axis=1)[:, None, :].astype(dt),
        directions=np.tile(np.array([0.0, 0.0, -1.0], dt), (n_cases, 1, 1)),
        tmax=np.full((n_cases, 1), np.inf, dt),
        must_hit=np.ones((n_cases, 1), bool),
        meta={"x": x},
    )


register_family(FAMILY, receding, CaseBatch.from_json)


class TwoSided:
    """Moller-Trumbore in float64 without the test on t's sign."""

    def __init__(self, vertices, faces):
        self.tri = np.asarray(vertices, np.float64)[np.asarray(faces)]

    def intersect(self, origins, directions, tmax):
        o, d = (np.asarray(a, np.float64) for a in (origins, directions))
        t, b1, b2, inside = mt_candidates(self.tri, o, d, FLOAT64, 0.0)
        res = nearest_hits(np.abs(t), b1, b2, inside & (t <= np.asarray(tmax)[:, None]), FLOAT64)
        signed = np.take_along_axis(t, np.maximum(res["prim"], 0)[:, None], axis=1)[:, 0]
        res["t"] = np.where(res["prim"] >= 0, signed, np.inf)
        return res


register_target(TARGET, lambda: TwoSided)
