"""Built-in target ``exact``: ray/mesh intersection in exact rational arithmetic (gmpy2.mpq).

A reference for tests: on the float32 inputs as given (each float is an exact rational), it
decides every hit exactly, so it never raises a false alarm on any property that uses the
semantics of docs/design.md section 5: a hit needs exact t > 0 and t <= tmax, triangles are
closed (edges and vertices belong to them), the nearest face wins and ties go to the lowest
face index. Slow (pure Python, about 20 rational operations per ray and face) but correct.

Conventions for the cases the semantics leave open, documented because tests rely on them:
a ray parallel to a triangle's plane (det = 0, including a ray lying in the plane) and a
degenerate (zero-area) triangle are misses; a ray with a non-finite origin or direction, or a
NaN tmax, is a miss (docs/design.md section 9); tmax = +inf bounds nothing.
"""

from __future__ import annotations

import math

import gmpy2
import numpy as np
from gmpy2 import mpq

__all__ = ["ExactIntersector", "factory", "name", "precision", "version_info"]

#: The target's name (the target protocol, docs/design.md section 6).
name = "exact"
#: The precision the target declares (its answers are checked against it).
precision = "float64"

_ZERO = mpq(0)
_ONE = mpq(1)


def _q(x: np.floating) -> mpq:
    return mpq(float(x))  # float32 -> float64 is exact, float64 -> mpq is exact


def _vec(row: np.ndarray) -> tuple[mpq, mpq, mpq]:
    return _q(row[0]), _q(row[1]), _q(row[2])


def _sub(a, b):
    return a[0] - b[0], a[1] - b[1], a[2] - b[2]


def _cross(a, b):
    return a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]


def _dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


class ExactIntersector:
    """Exact nearest hit over a small mesh; see the module docstring for the semantics.

    ``intersect`` answers t, b1, b2 correctly rounded to float64 (gmpy2's mpq -> float
    conversion rounds to nearest); :meth:`intersect_exact` gives the exact values.
    """

    name = "exact"
    precision = "float64"

    def __init__(self, vertices: np.ndarray, faces: np.ndarray) -> None:
        self._faces = []
        for f in faces:
            if not np.isfinite(vertices[f]).all():
                self._faces.append(None)  # a face with a non-finite vertex is never hit
                continue
            p0, p1, p2 = (_vec(vertices[i]) for i in f)
            self._faces.append((p0, _sub(p1, p0), _sub(p2, p0)))

    def _nearest_one(self, o, d, tmax, first: bool):
        best = None  # (t, prim, b1, b2)
        for prim, face in enumerate(self._faces):
            if face is None:
                continue
            p0, e1, e2 = face
            pvec = _cross(d, e2)
            det = _dot(e1, pvec)
            if det == _ZERO:
                continue
            s = _sub(o, p0)
            b1 = _dot(s, pvec) / det
            if b1 < _ZERO or b1 > _ONE:
                continue
            qvec = _cross(s, e1)
            b2 = _dot(d, qvec) / det
            if b2 < _ZERO or b1 + b2 > _ONE:
                continue
            t = _dot(e2, qvec) / det
            if t <= _ZERO or (tmax is not None and t > tmax):
                continue
            if best is None or t < best[0]:  # strict: ties keep the lower index
                best = (t, prim, b1, b2)
                if first:
                    break
        return best

    def _each(self, origins, directions, tmax, first: bool):
        for i in range(origins.shape[0]):
            row = (*origins[i], *directions[i])
            tm = float(tmax[i])
            if not all(math.isfinite(float(c)) for c in row) or math.isnan(tm) or tm < 0:
                yield None  # no hit can have 0 < t <= tmax < 0; NaN rays miss
                continue
            bound = None if tm == math.inf else mpq(tm)
            yield self._nearest_one(_vec(origins[i]), _vec(directions[i]), bound, first)

    def intersect_exact(self, origins, directions, tmax) -> list[tuple | None]:
        """Per ray, None (miss) or (t, prim, b1, b2) with t, b1, b2 exact ``gmpy2.mpq``."""
        return list(self._each(origins, directions, tmax, first=False))

    def intersect(self, origins, directions, tmax) -> dict[str, np.ndarray]:
        """Nearest hit per ray: {"t", "prim", "b1", "b2"}, values rounded to float64."""
        n = origins.shape[0]
        out = {
            "t": np.full(n, np.inf),
            "prim": np.full(n, -1, np.int64),
            "b1": np.zeros(n),
            "b2": np.zeros(n),
        }
        for i, hit in enumerate(self._each(origins, directions, tmax, first=False)):
            if hit is not None:
                t, prim, b1, b2 = hit
                out["t"][i], out["prim"][i] = float(t), prim
                out["b1"][i], out["b2"][i] = float(b1), float(b2)
        return out

    def occluded(self, origins, directions, tmax) -> np.ndarray:
        """True where some face is hit exactly at 0 < t <= tmax."""
        hits = self._each(origins, directions, tmax, first=True)
        return np.fromiter((h is not None for h in hits), bool, count=origins.shape[0])


def version_info() -> dict[str, str]:
    """The gmpy2 version (and the GMP it wraps) that does the arithmetic."""
    return {"gmpy2": gmpy2.version(), "gmp": gmpy2.mp_version()}


def factory(vertices: np.ndarray, faces: np.ndarray) -> ExactIntersector:
    """An ``exact`` intersector over one scene."""
    return ExactIntersector(vertices, faces)
