"""Built-in target ``pyvista``: PyVista's ``PolyData.multi_ray_trace(origins, directions,
first_point=True, retry=...)``.

Install: ``pip install 'robustray[pyvista]'``. Parameter ``retry`` (default false, as in
PyVista): re-cast the rays that got no hit with VTK (``pyvista?retry=true``). Semantics, each
checked by tests/unit/targets/ecosystem/test_pyvista.py on PyVista 0.49.3:

- The scene: ``pv.PolyData.from_regular_faces(V, F)``.
- Engine: not VTK. ``multi_ray_trace`` builds ``trimesh.Trimesh(self.points,
  self.regular_faces)`` with trimesh's default ``process=True`` (vertices closer than 1e-8
  merged; faces with a non-finite vertex dropped and the remaining faces renumbered, so a
  reported cell index can name another face) and calls ``mesh.ray.intersects_location``:
  trimesh's embreex engine when embreex imports (it does with robustray: see the ``trimesh``
  target, ``trimesh:embree``, for its semantics: Embree 4 on a scaled float32 copy, the
  location recomputed in float64, hits with ``|d_unit . n| <= 1e-5`` dropped), else its numpy
  engine. :func:`version_info` records which. With ``retry``, each ray without a hit is
  traced again by ``PolyData.ray_trace`` (``vtkOBBTree.IntersectWithLine`` on the segment from
  o to o + (|centre - o| + length) d/|d|), and a hit it finds is kept only when its location
  is not (0, 0, 0) (PyVista tests ``locs.any()``).
- Returns hit points with ray and cell indices; no t, no barycentrics, no tmax. t is computed
  by the adapter from the point, ``((x - o) . d) / (d . d)`` in float64
  (:func:`~.ecosystem.t_from_points`), returned in float64; prim is the reported cell index.
- tmax: **clipped** by the adapter on that t. t interval at 0: **closed**.
- Non-finite rays: passed as they are; contract ``nonfinite = "miss"`` (measured: they miss).
  Precision float32 (Embree decides the face).
- A scene without faces is passed as it is: ``multi_ray_trace`` raises
  ``NotAllTrianglesError`` ("Input mesh for multi_ray_trace must be all triangles").
"""

from __future__ import annotations

import functools

import numpy as np

from . import ecosystem as eco
from .contract import Contract

__all__ = ["CONTRACT", "PyVistaIntersector", "factory", "trimesh_engine", "version_info"]

#: The target's contract (docs/design.md section 6.6).
CONTRACT = Contract(t_min="closed", tmax="clipped", nonfinite="miss", precision="float32")


_pyvista = eco.lazy_library("pyvista", target="pyvista", extra="pyvista")
_trimesh = eco.lazy_library("trimesh", target="pyvista", extra="pyvista")


@functools.cache
def trimesh_engine() -> str:
    """The module of the ray engine trimesh gives ``multi_ray_trace`` here."""
    mesh = _trimesh().Trimesh([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 1, 2]])
    return type(mesh.ray).__module__


def version_info() -> dict[str, str]:
    """PyVista's version, those of the libraries it runs, and trimesh's ray engine."""
    return {
        **eco.distribution_versions("pyvista", "trimesh", "embreex", "vtk"),
        "trimesh_engine": trimesh_engine(),
    }


class PyVistaIntersector(eco.Intersector):
    """The scene as a ``pv.PolyData``, queried with ``multi_ray_trace``."""

    name = "pyvista"
    contract = CONTRACT

    def __init__(self, vertices: np.ndarray, faces: np.ndarray, retry: bool = False) -> None:
        self.retry = eco.check_bool("pyvista", "retry", retry)
        # multi_ray_trace imports trimesh only when called: fail here, naming the extra.
        _trimesh()
        self._mesh = _pyvista().PolyData.from_regular_faces(
            *eco.scene_arrays(vertices, faces, np.float32, np.int64)
        )

    def version_info(self) -> dict[str, str]:
        """The wrapped library\'s versions and this intersector\'s settings."""
        return {**version_info(), "retry": str(self.retry)}

    def intersect(self, origins, directions, tmax) -> dict[str, np.ndarray]:
        """``multi_ray_trace(first_point=True)``, t from the points, clipped at tmax."""
        out = eco.miss_answer(tmax.shape[0], np.float64, barycentrics=False)
        o, d = eco.float64_rays(origins, directions)
        with np.errstate(all="ignore"):
            points, ray, cell = self._mesh.multi_ray_trace(o, d, first_point=True, retry=self.retry)
        ray = np.asarray(ray, np.int64)
        if ray.size:
            out["prim"][ray] = np.asarray(cell, np.int64)
            out["t"][ray] = eco.t_from_points(np.asarray(points).reshape(-1, 3), o[ray], d[ray])
        return eco.clip_to_tmax(out, tmax)


def factory(vertices: np.ndarray, faces: np.ndarray, retry: bool = False) -> PyVistaIntersector:
    """The ``pyvista`` target over one scene."""
    return PyVistaIntersector(vertices, faces, retry)


eco.declare(factory, "pyvista", CONTRACT, version_info)
