"""Targets that declare contracts, take parameters or wrap a library, loadable by spec string.

Load them as ``tests/unit/targets/contract_targets.py:NAME`` (or by absolute path):

- ``closed_exact``: the built-in ``exact`` target with its ray interval closed at 0 (a hit at
  exactly t = 0 is reported) and the contract that says so: otherwise correct.
  ``closed_exact_undeclared`` is the same target without the declaration.
- ``no_tmax``: float64 Moller-Trumbore that takes no per-ray tmax (it ignores the one it is
  given), declaring ``tmax: none``.
- ``raises_on_nan``: float64 Moller-Trumbore that raises on a ray with a non-finite or zero
  component, declaring ``nonfinite: may_raise`` on its intersector.
- ``epsilon``: float64 Moller-Trumbore with a parameter ``t_epsilon`` (default 0), hits with
  t below it rejected: two configurations of one adapter.
- ``my_embree``: a wrapper of Embree through embreex under another name, as a third-party
  binding would be (robust scene flag, tnear = 0, tfar = tmax).
"""

from __future__ import annotations

import numpy as np
from gmpy2 import mpq

from harness.targets.exact_target import ExactIntersector
from harness.targets.moller_trumbore import MollerTrumbore
from robustray.precision import FLOAT64


class _ClosedExact(ExactIntersector):
    """Exact nearest hit over 0 <= t <= tmax (the interval closed at 0)."""

    name = "closed-exact"

    def _nearest_one(self, o, d, tmax, first):
        best = None
        for prim, face in enumerate(self._faces):
            if face is None:
                continue
            p0, e1, e2 = face
            pvec = (
                d[1] * e2[2] - d[2] * e2[1],
                d[2] * e2[0] - d[0] * e2[2],
                d[0] * e2[1] - d[1] * e2[0],
            )
            det = e1[0] * pvec[0] + e1[1] * pvec[1] + e1[2] * pvec[2]
            if det == 0:
                continue
            s = (o[0] - p0[0], o[1] - p0[1], o[2] - p0[2])
            b1 = (s[0] * pvec[0] + s[1] * pvec[1] + s[2] * pvec[2]) / det
            if b1 < 0 or b1 > 1:
                continue
            q = (
                s[1] * e1[2] - s[2] * e1[1],
                s[2] * e1[0] - s[0] * e1[2],
                s[0] * e1[1] - s[1] * e1[0],
            )
            b2 = (d[0] * q[0] + d[1] * q[1] + d[2] * q[2]) / det
            if b2 < 0 or b1 + b2 > 1:
                continue
            t = (e2[0] * q[0] + e2[1] * q[1] + e2[2] * q[2]) / det
            if t < mpq(0) or (tmax is not None and t > tmax):
                continue
            if best is None or t < best[0]:
                best = (t, prim, b1, b2)
                if first:
                    break
        return best


def closed_exact(vertices, faces):
    return _ClosedExact(vertices, faces)


closed_exact.contract = {"t_min": "closed"}
closed_exact.name = "closed-exact"


def closed_exact_undeclared(vertices, faces):
    return _ClosedExact(vertices, faces)


class _NoTmax:
    precision = "float64"

    def __init__(self, vertices, faces):
        self.inner = MollerTrumbore(
            vertices, faces, prec=FLOAT64, det_epsilon=0.0, t_epsilon=0.0, name=type(self).__name__
        )

    def intersect(self, origins, directions, tmax):
        return self.inner.intersect(origins, directions, np.full_like(tmax, np.inf))


def no_tmax(vertices, faces):
    return _NoTmax(vertices, faces)


no_tmax.contract = {"tmax": "none"}


class _RaisesOnNan:
    precision = "float64"
    contract = {"nonfinite": "may_raise"}

    def __init__(self, vertices, faces):
        self.inner = MollerTrumbore(
            vertices, faces, prec=FLOAT64, det_epsilon=0.0, t_epsilon=0.0, name=type(self).__name__
        )

    def intersect(self, origins, directions, tmax):
        bad = (
            not np.isfinite(origins).all()
            or not np.isfinite(directions).all()
            or np.isnan(tmax).any()
            or (tmax == -np.inf).any()
            or (directions == 0).all(axis=1).any()
        )
        if bad:
            raise ValueError("raises_on_nan: rays must be finite with a non-zero direction")
        return self.inner.intersect(origins, directions, tmax)


def raises_on_nan(vertices, faces):
    return _RaisesOnNan(vertices, faces)


def epsilon(vertices, faces, t_epsilon=0.0):
    return MollerTrumbore(
        vertices, faces, prec=FLOAT64, det_epsilon=0.0, t_epsilon=t_epsilon, name="epsilon"
    )


class _MyEmbree:
    """A binding of Embree 4 through embreex, under its own name."""

    name = "my-embree"

    def __init__(self, vertices, faces):
        from embreex import mesh_construction, rtcore, rtcore_scene

        self._scene = rtcore_scene.EmbreeScene(device=rtcore.EmbreeDevice(), robust=True)
        mesh_construction.TriangleMesh(self._scene, vertices, faces)

    def intersect(self, origins, directions, tmax):
        dists = np.array(tmax, np.float32, copy=True)  # embreex writes the distances here
        res = self._scene.run(origins, directions, dists=dists, output=1)
        prim = res["primID"].astype(np.int64)
        hit = prim >= 0
        return {
            "t": np.where(hit, res["tfar"], np.float32(np.inf)),
            "prim": np.where(hit, prim, -1),
        }


def my_embree(vertices, faces):
    return _MyEmbree(vertices, faces)
