"""Built-in target ``open3d``: Open3D's ``open3d.t.geometry.RaycastingScene``.

Install: ``pip install 'robustray[open3d]'`` (Open3D's shared library also needs Debian's
``libusb-1.0-0``). Semantics, each checked by tests/unit/targets/ecosystem/test_open3d.py on
Open3D 0.20.0:

- Engine: Embree 4 (Open3D 0.20 builds Embree 4.4.0, ``3rdparty/embree/embree.cmake``) with
  ``RTC_SCENE_FLAG_ROBUST`` (``cpp/open3d/t/geometry/RaycastingScene.cpp``), float32,
  rays cast in parallel (TBB). Its answers are bit-identical to the ``embree`` target's.
- intersect: ``cast_rays`` on an (N, 6) float32 tensor ``[o, d]``; closest hit; t in units of
  |d| (d is not normalised). Open3D passes tfar = +inf to Embree: ``cast_rays`` has no tmax.
- tmax: **clipped** by the adapter on the returned t (:func:`~.ecosystem.clip_to_tmax`:
  dropped when t > tmax or tmax is NaN). Robust Embree compares its *rounded* t with tfar
  (``test_occlusions`` accepts tfar = 0.99999994 for an exact t = 1 reported as 0.99999994),
  so the clip makes the decision Embree itself makes with tfar = tmax; no rounding is added.
- t interval at 0: **closed** (Embree's tnear = 0 is inclusive: an origin on a triangle is a
  hit at t = 0 or -0).
- prim: ``primitive_ids`` (uint32, ``INVALID_ID`` = 2**32 - 1 on a miss) -> int64, -1 on a
  miss. b1, b2: ``primitive_uvs`` = Embree's (u, v), the weights of the face's second and
  third vertex: robustray's convention as they are.
- occluded: ``test_occlusions(rays, tnear=0, tfar)``, whose tfar is one value per call: rays
  are grouped by tmax value (one call per distinct value; NaN and negative tmax are passed
  as they are, Open3D answers them).
- Batches: ``factory.build_batch`` builds the same one-scene ``RaycastingScene``s, at most
  256 alive at once (:class:`~.ecosystem.SceneChunks`): Open3D kills the process once about
  1,011 are alive, and a campaign batch holds up to thousands of one-ray scenes.
- Non-finite rays: passed to Open3D as they are (measured: all miss, and they do not change
  the answers of the other rays in the batch). Contract ``nonfinite = "miss"``.
"""

from __future__ import annotations

import numpy as np

from . import ecosystem as eco
from .contract import Contract

__all__ = ["CONTRACT", "Open3DIntersector", "build_batch", "factory", "version_info"]

#: Open3D's ``RaycastingScene.INVALID_ID``: the primitive id of a miss.
_INVALID_ID = 0xFFFFFFFF

#: The target's contract (docs/design.md section 6.6).
CONTRACT = Contract(t_min="closed", tmax="clipped", nonfinite="miss", precision="float32")


_open3d = eco.lazy_library(
    "open3d",
    target="open3d",
    extra="open3d",
    hint=" (on Debian Open3D also needs: apt-get install libusb-1.0-0)",
)


def version_info() -> dict[str, str]:
    """The installed Open3D version (Embree is built into it: see the module docs)."""
    return eco.distribution_versions("open3d")


class Open3DIntersector(eco.Intersector):
    """One ``RaycastingScene`` holding the scene's triangles."""

    name = "open3d"
    contract = CONTRACT

    def __init__(self, vertices: np.ndarray, faces: np.ndarray) -> None:
        o3d = self._o3d = _open3d()
        v, f = eco.scene_arrays(vertices, faces, np.float32, np.uint32)
        self._scene = o3d.t.geometry.RaycastingScene()
        self._scene.add_triangles(o3d.core.Tensor(v), o3d.core.Tensor(f))

    def version_info(self) -> dict[str, str]:
        """The versions of the wrapped library (:func:`version_info`)."""
        return version_info()

    def _rays(self, origins: np.ndarray, directions: np.ndarray):
        rays = np.concatenate([origins, directions], axis=1).astype(np.float32)
        return self._o3d.core.Tensor(rays)

    def intersect(self, origins, directions, tmax) -> dict[str, np.ndarray]:
        """``cast_rays``, then hits beyond tmax dropped (module docs)."""
        ans = self._scene.cast_rays(self._rays(origins, directions))
        prim = ans["primitive_ids"].numpy().astype(np.int64)
        miss = prim == _INVALID_ID
        prim[miss] = -1
        uv = ans["primitive_uvs"].numpy()
        out = {
            "t": ans["t_hit"].numpy().astype(np.float32),
            "prim": prim,
            "b1": np.ascontiguousarray(uv[:, 0], np.float32),
            "b2": np.ascontiguousarray(uv[:, 1], np.float32),
        }
        return eco.clip_to_tmax(out, tmax)

    def occluded(self, origins, directions, tmax) -> np.ndarray:
        """``test_occlusions`` with tfar = tmax, one call per distinct tmax value."""
        out = np.zeros(tmax.shape[0], bool)
        for value, rows in eco.tmax_groups(tmax):
            rays = self._rays(origins[rows], directions[rows])
            # value is the float32 tmax as a double; Open3D casts it back to float exactly.
            out[rows] = self._scene.test_occlusions(rays, tnear=0.0, tfar=value).numpy()
        return out


def factory(vertices: np.ndarray, faces: np.ndarray) -> Open3DIntersector:
    """The ``open3d`` target over one scene."""
    return Open3DIntersector(vertices, faces)


def build_batch(vertices: np.ndarray, faces: np.ndarray) -> eco.SceneChunksOccluded:
    """S scenes, one ``RaycastingScene`` each, at most :data:`~.ecosystem.ALIVE` alive at once.

    Open3D dies with about 1,000 scenes alive (docs/findings.md); a campaign batch holds up to
    thousands of one-ray scenes. The answers are the per-scene ones
    (:class:`~.ecosystem.SceneChunks`).
    """
    return eco.SceneChunksOccluded(factory, vertices, faces)


factory.build_batch = build_batch  # type: ignore[attr-defined]
eco.declare(factory, "open3d", CONTRACT, version_info)
