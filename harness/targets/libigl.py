"""Built-in targets ``libigl``, ``libigl:ray_mesh_intersect`` and ``libigl:embree``: libigl's
Python bindings (``import igl``).

Install: ``pip install 'robustray[libigl]'``. Semantics, each checked by
tests/unit/targets/ecosystem/test_libigl.py on libigl 2.6.3:

- ``libigl``: ``igl.AABB().init(V, F)`` and ``tree.intersect_ray_first(V, F, O, D, min_t)``,
  libigl's batched call (a C++ loop over the rays). Engine: libigl's own AABB tree and, at its
  leaves, ``intersect_triangle1`` (Moller-Trumbore, ``raytri.c``) in double on the
  float32 vertices given. Its parallelism test is ``|det| < 1e-6``, an ABSOLUTE epsilon
  (``IGL_RAY_TRI_EPSILON``) on det = e1 . (d x e2), which scales with |d| and the triangle's
  area: a small triangle, or a short d, is never hit. That is libigl's test, passed through.
- ``libigl:ray_mesh_intersect``: ``igl.ray_mesh_intersect(o, d, V, F)`` per ray (every face
  tested, the same triangle test), all hits sorted by t; the first is taken. The binding's
  ``first=True`` is not used: on a miss it returns one hit of face 0 with an uninitialised t
  (it ignores the C++ call's boolean result).
- Both: t interval at 0 **open** (libigl accepts t > 0); t in units of |d|; the hit's t, u, v
  are stored as C++ float (``igl::Hit``), so the float64 values returned are float32 numbers
  (the double result rounded once). tmax: **clipped** by the adapter on that t
  (:func:`~.ecosystem.clip_to_tmax`): the batched call's ``min_t`` is one value per call and
  exclusive, so it is left at +inf. prim: the face index (-1 on a miss). Barycentrics: libigl's
  (u, v) are the weights of the face's second and third vertex, robustray's b1, b2, returned
  in float64 as libigl gives them. On a miss ``intersect_ray_first`` gives t = NaN and
  uninitialised (u, v); the adapter writes the miss as t = +inf, prim = -1, b = 0.
- ``libigl:embree``: ``igl.embree.EmbreeIntersector`` (``init(V, F)`` with float32 / int32
  Fortran-ordered arrays) and ``intersectRay_first(o, d, tnear=0, tfar=tmax)`` per ray, in a
  Python loop. Engine: Embree 4 with ``RTC_SCENE_FLAG_ROBUST`` (libigl's
  ``include/igl/embree/EmbreeIntersector.cpp``), float32; bit-identical to the ``pcu`` target
  (point-cloud-utils wraps the same class). tmax: **native** (tfar per ray, inclusive on
  Embree's rounded t); t interval at 0: **closed**. On a miss it returns face -1 with an
  uninitialised t.
- Non-finite rays: passed to libigl as they are; contract ``nonfinite = "miss"`` (measured:
  they miss).
"""

from __future__ import annotations

import numpy as np

from . import ecosystem as eco
from .contract import Contract

__all__ = [
    "CONTRACT",
    "EMBREE_CONTRACT",
    "LibiglIntersector",
    "embree_factory",
    "factory",
    "ray_mesh_intersect_factory",
    "version_info",
]

#: The target's contract (docs/design.md section 6.6).
CONTRACT = Contract(t_min="open", tmax="clipped", nonfinite="miss", precision="float64")
#: The contract of the target's Embree-backed variant.
EMBREE_CONTRACT = Contract(t_min="closed", tmax="native", nonfinite="miss", precision="float32")


_igl = eco.lazy_library("igl", target="libigl", extra="libigl")
_igl_embree = eco.lazy_library("igl.embree", target="libigl:embree", extra="libigl")


def version_info() -> dict[str, str]:
    """The installed libigl (Python bindings) version."""
    return eco.distribution_versions("libigl")


class LibiglIntersector(eco.Intersector):
    """The scene in one of libigl's three ray queries (``method``: "aabb", "ray_mesh_intersect"
    or "embree"; module docs)."""

    def __init__(self, vertices: np.ndarray, faces: np.ndarray, method: str) -> None:
        self.method = method
        self.name = {"aabb": "libigl"}.get(method, f"libigl:{method}")
        self.contract = EMBREE_CONTRACT if method == "embree" else CONTRACT
        igl = _igl()
        self._V, self._F = eco.scene_arrays(vertices, faces, np.float64, np.int64)
        if method == "aabb":
            self._tree = igl.AABB()
            self._tree.init(self._V, self._F)
        elif method == "ray_mesh_intersect":
            self._cast = igl.ray_mesh_intersect
        else:
            self._embree = _igl_embree().EmbreeIntersector()
            self._embree.init(
                np.asfortranarray(vertices, np.float32), np.asfortranarray(faces, np.int32)
            )

    def version_info(self) -> dict[str, str]:
        """The versions of the wrapped library (:func:`version_info`)."""
        return version_info()

    def intersect(self, origins, directions, tmax) -> dict[str, np.ndarray]:
        """The closest hit per ray by the method's own query (module docs)."""
        n = tmax.shape[0]
        if self.method == "embree":
            return self._intersect_embree(origins, directions, tmax)
        out = eco.miss_answer(n, np.float64, barycentrics=True)
        o, d = eco.float64_rays(origins, directions)
        if self.method == "aabb":
            face, t, uv = self._tree.intersect_ray_first(self._V, self._F, o, d)
            hit = face >= 0
            out["prim"][hit] = face[hit]
            out["t"][hit] = t[hit]
            out["b1"][hit] = uv[hit, 0]
            out["b2"][hit] = uv[hit, 1]
        else:
            for i in range(n):
                hits = self._cast(o[i], d[i], self._V, self._F)
                if hits:  # sorted by t: the first is the closest
                    out["prim"][i], out["t"][i], out["b1"][i], out["b2"][i] = hits[0]
        return eco.clip_to_tmax(out, tmax)

    def _intersect_embree(self, origins, directions, tmax) -> dict[str, np.ndarray]:
        out = eco.miss_answer(tmax.shape[0], np.float32, barycentrics=True)
        cast = self._embree.intersectRay_first
        for i, tfar in enumerate(tmax.tolist()):
            # tfar: the float32 tmax as a double, which Embree's float32 tfar holds exactly.
            face, t, u, v = cast(origins[i], directions[i], 0.0, tfar)
            if face >= 0:
                out["prim"][i], out["t"][i], out["b1"][i], out["b2"][i] = face, t, u, v
        return out


def factory(vertices: np.ndarray, faces: np.ndarray) -> LibiglIntersector:
    """The ``libigl`` target: ``AABB.intersect_ray_first``, batched."""
    return LibiglIntersector(vertices, faces, "aabb")


def ray_mesh_intersect_factory(vertices: np.ndarray, faces: np.ndarray) -> LibiglIntersector:
    """The ``libigl:ray_mesh_intersect`` target: ``igl.ray_mesh_intersect`` per ray."""
    return LibiglIntersector(vertices, faces, "ray_mesh_intersect")


def embree_factory(vertices: np.ndarray, faces: np.ndarray) -> LibiglIntersector:
    """The ``libigl:embree`` target: ``igl.embree.EmbreeIntersector`` per ray."""
    return LibiglIntersector(vertices, faces, "embree")


eco.declare(factory, "libigl", CONTRACT, version_info)
eco.declare(ray_mesh_intersect_factory, "libigl:ray_mesh_intersect", CONTRACT, version_info)
eco.declare(embree_factory, "libigl:embree", EMBREE_CONTRACT, version_info)
