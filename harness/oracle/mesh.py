"""Exact nearest hit of rays in a small triangle mesh (brute force over faces)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from robustray import InvalidArgument, Precision, resolve_precision
from robustray._validate import as_float_array
from robustray.errors import describe

from .triangle import ray_triangle

__all__ = ["NearestHit", "nearest_hit"]


@dataclass(eq=False)
class NearestHit:
    """Exact nearest hits (see :func:`nearest_hit`).

    Attributes
    ----------
    face : (N,) int64
        The lowest-index face at the exact nearest t; -1 on a miss.
    t : (N,) object
        Exact nearest t (``mpq``); None on a miss.
    tie : (N,) bool
        More than one face has a hit at exactly that t.
    tie_faces : (N,) object
        Tuple of every face index at the nearest t (sorted; empty on a miss).
    kind : (N,) object
        Kind of the hit on ``face`` ("interior", "edge", "vertex"); None on a miss.
    cases, filter_decided : int
        Ray/face pairs tested and how many the triangle filter decided.
    """

    face: np.ndarray
    t: np.ndarray
    tie: np.ndarray
    tie_faces: np.ndarray
    kind: np.ndarray
    cases: int
    filter_decided: int
    precision: Precision

    @property
    def hit(self) -> np.ndarray:
        return self.face >= 0


def nearest_hit(
    vertices,
    faces,
    origins,
    directions,
    tmax,
    *,
    prec: Precision | None = None,
    force_exact: bool = False,
) -> NearestHit:
    """Exact nearest hit of each ray in the mesh ``(vertices, faces)``.

    Parameters
    ----------
    vertices : (V, 3) float32 or float64
    faces : (F, 3) integer array of vertex indices
    origins, directions : (N, 3) or (3,)
    tmax : (N,) or scalar; rays start at t = 0, a hit needs exact ``0 < t <= tmax`` on the
        closed triangle (kinds interior, edge, vertex of
        :func:`~harness.oracle.triangle.ray_triangle`; degenerate faces and in-plane rays are
        never hits).

    Returns
    -------
    NearestHit
        Ties (several faces at the same exact t, e.g. a ray through a shared edge or vertex)
        are reported in ``tie`` and ``tie_faces``.

    Error bound
    -----------
    None: classification is exact (see :func:`~harness.oracle.triangle.ray_triangle` for the
    filter's bound) and the nearest t is chosen by exact ``mpq`` comparison.
    """
    prec = resolve_precision(prec, vertices=vertices, origins=origins, directions=directions)
    verts = as_float_array(vertices, "vertices", prec, allow_scalar=False)
    if verts.ndim != 2 or verts.shape[1] != 3:
        raise InvalidArgument(f"vertices={describe(vertices)} must have shape (V, 3)")
    f = np.asarray(faces)
    if f.dtype.kind not in "iu" or f.ndim != 2 or f.shape[1] != 3:
        raise InvalidArgument(f"faces={describe(faces)} must be an integer array of shape (F, 3)")
    if f.size and (f.min() < 0 or f.max() >= verts.shape[0]):
        raise InvalidArgument(
            f"faces index vertices 0..{verts.shape[0] - 1}, but contain values in "
            f"[{f.min()}, {f.max()}]"
        )
    per_face = []
    cases = decided = 0
    n = None
    for j in range(f.shape[0]):
        tri = [verts[f[j, k]] for k in range(3)]
        res = ray_triangle(origins, directions, *tri, tmax, prec=prec, force_exact=force_exact)
        n = res.code.size
        cases += n
        decided += int(np.count_nonzero(res.filter_decided))
        per_face.append(res)
    if n is None:
        o = as_float_array(origins, "origins", prec, allow_scalar=False)
        n = o.shape[0] if o.ndim == 2 else 1
    face = np.full(n, -1, dtype=np.int64)
    best_t = np.full(n, None, dtype=object)
    ties = np.empty(n, dtype=object)
    ties[:] = [() for _ in range(n)]
    kinds = np.full(n, None, dtype=object)
    for j, res in enumerate(per_face):
        rows = np.flatnonzero(res.hit)
        if not rows.size:
            continue
        t = res.t
        kind = res.kind
        for i in rows.tolist():
            ti = t[i]
            if best_t[i] is None or ti < best_t[i]:
                best_t[i], face[i], ties[i], kinds[i] = ti, j, (j,), kind[i]
            elif ti == best_t[i]:
                ties[i] = (*ties[i], j)
    tie = np.array([len(x) > 1 for x in ties], dtype=bool)
    return NearestHit(face=face, t=best_t, tie=tie, tie_faces=ties, kind=kinds,
                      cases=cases, filter_decided=decided, precision=prec)
