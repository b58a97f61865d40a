"""Built-in target ``pcu``: point-cloud-utils' ``RayMeshIntersector.intersect_rays``.

Install: ``pip install 'robustray[pcu]'``. Semantics, each checked by
tests/unit/targets/ecosystem/test_pcu.py on point-cloud-utils 0.34.0:

- Engine: point-cloud-utils' ``EmbreeIntersector`` (``src/common/embree_intersector.cpp``, a copy
  of libigl's ``igl::embree::EmbreeIntersector``): Embree 4 bundled in the wheel, scene flag
  ``RTC_SCENE_FLAG_ROBUST``, one ``rtcIntersect1`` per ray in a C++ loop, float32. Measured
  bit-identical to the ``libigl:embree`` target.
- intersect: ``pcu.RayMeshIntersector(V, F)`` (the scene is built once), then
  ``intersect_rays(ray_o, ray_d, ray_near=0, ray_far)``: closest hit, t in units of |d|.
- tmax: **native**, but ``ray_far`` is one value per call: the adapter groups the rays by tmax
  value and makes one call per distinct value (NaN and negative tmax included, passed as
  they are). The float32 tmax reaches Embree's float32 tfar exactly. Embree compares its
  rounded t with tfar, inclusively.
- t interval at 0: **closed** (ray_near = 0, inclusive: an origin on a triangle is a hit at
  t = 0 or -0).
- prim: ``f_id`` (-1 on a miss). Barycentrics: ``bc`` = (1 - u - v, u, v) per ray, with (u, v)
  Embree's weights of the face's second and third vertex: robustray's b1, b2 = bc[:, 1],
  bc[:, 2]. A call with one ray returns squeezed arrays (a scalar f_id and t, bc of shape
  (3,)): the adapter reshapes them.
- Non-finite rays: passed as they are; contract ``nonfinite = "miss"`` (measured: they miss).
- Not used: the function ``pcu.ray_mesh_intersection(v, f, ray_o, ray_d)``, which rebuilds
  the scene on every call and, given ONE ray as (1, 3) arrays, reads its origin as a
  single-origin (3,) column (``ray_o.size() == 3``: ``ray_o(1, 0)``, ``ray_o(2, 0)``), out of
  bounds, and answers with garbage (point-cloud-utils 0.34.0; fwilliams/point-cloud-utils
  #101). ``RayMeshIntersector`` answers one (1, 3) ray correctly (measured, with a
  garbage-filled buffer after the ray).
"""

from __future__ import annotations

import numpy as np

from . import ecosystem as eco
from .contract import Contract

__all__ = ["CONTRACT", "PCUIntersector", "factory", "version_info"]

#: The target's contract (docs/design.md section 6.6).
CONTRACT = Contract(t_min="closed", tmax="native", nonfinite="miss", precision="float32")


_pcu = eco.lazy_library("point_cloud_utils", target="pcu", extra="pcu")


def version_info() -> dict[str, str]:
    """The installed point-cloud-utils version."""
    return eco.distribution_versions("point-cloud-utils")


class PCUIntersector(eco.Intersector):
    """One ``pcu.RayMeshIntersector`` over the scene."""

    name = "pcu"
    contract = CONTRACT

    def __init__(self, vertices: np.ndarray, faces: np.ndarray) -> None:
        self._isect = _pcu().RayMeshIntersector(
            *eco.scene_arrays(vertices, faces, np.float32, np.int32)
        )

    def version_info(self) -> dict[str, str]:
        """The versions of the wrapped library (:func:`version_info`)."""
        return version_info()

    def intersect(self, origins, directions, tmax) -> dict[str, np.ndarray]:
        """``intersect_rays`` with ray_far = tmax, one call per distinct tmax value."""
        out = eco.miss_answer(tmax.shape[0], np.float32, barycentrics=True)
        for value, rows in eco.tmax_groups(tmax):
            fid, bc, t = self._isect.intersect_rays(origins[rows], directions[rows], 0.0, value)
            fid = np.asarray(fid).reshape(-1)
            bc = np.asarray(bc).reshape(-1, 3)
            t = np.asarray(t).reshape(-1)
            hit = fid >= 0
            sel = rows[hit]
            out["prim"][sel] = fid[hit]
            out["t"][sel] = t[hit]
            out["b1"][sel] = bc[hit, 1]
            out["b2"][sel] = bc[hit, 2]
        return out


def factory(vertices: np.ndarray, faces: np.ndarray) -> PCUIntersector:
    """The ``pcu`` target over one scene."""
    return PCUIntersector(vertices, faces)


eco.declare(factory, "pcu", CONTRACT, version_info)
