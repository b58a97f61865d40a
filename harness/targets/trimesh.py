"""Built-in targets ``trimesh`` and ``trimesh:embree``: trimesh's ray queries.

Install: ``pip install 'robustray[trimesh]'`` (with ``rtree``, which trimesh's numpy engine
needs and trimesh does not install). Semantics, each checked by
tests/unit/targets/ecosystem/test_trimesh.py on trimesh 5.2.5:

- The scene: ``trimesh.Trimesh(V, F, process=False, validate=False)``, kept as given. (Trimesh's
  default ``process=True`` merges vertices closer than 1e-8 and drops faces with non-finite
  vertices, renumbering the others: a different scene.)
- The query: ``intersects_id(o, d, multiple_hits=False, return_locations=True)`` -> (face, ray,
  location) for the rays that hit; closest hit. Neither engine returns t or barycentrics.
  t is computed by the adapter from the location, ``((x - o) . d) / (d . d)`` in float64
  (:func:`~.ecosystem.t_from_points`: a few float64 roundings on top of the location's own, and
  the same quantity trimesh minimises to pick the closest hit), returned in float64. No b1, b2
  (trimesh computes none; computing them here would not be trimesh's answer).
- tmax: **clipped** by the adapter on that t (:func:`~.ecosystem.clip_to_tmax`): trimesh has no
  tmax. t interval at 0: **closed** (an origin on a triangle is a hit at t = 0).
- ``trimesh`` (the numpy engine, ``trimesh.ray.ray_triangle.RayMeshIntersector``): an r-tree
  broad phase (``rtree``), then plane/line intersection (``intersections.planes_lines``) and a
  barycentric inside test with tolerance ``tol.zero`` = 1e-13, all in float64. A ray with
  ``|d . n| <= 1e-5`` (n the unit face normal, d as given, not normalised) is treated as
  parallel and never hits: an absolute threshold, so a short d or a grazing ray misses. Hits
  with ``(x - o) . d > -1e-6`` are kept, so a hit slightly behind the origin is reported (with
  its negative t). Its candidate arrays grow as rays x candidate faces, so the adapter calls
  it on chunks of :data:`CHUNK` rays (rays are independent: the answers do not depend on the
  chunking). A NaN origin or direction makes the r-tree query raise ``RTreeError`` for the
  whole call ("Coordinates must not have minimums more than maximums"): the adapter lets it
  raise, and declares ``nonfinite = "may_raise"``. Precision float64.
- ``trimesh:embree`` (``trimesh.ray.ray_pyembree.RayMeshIntersector``, parameter
  ``scale_to_box``, default true as in trimesh): directions are normalised, vertices and
  origins translated and scaled (``scale_to_box``: to about a 100-unit box) in float64 and
  rounded to float32 for embreex (Embree 4, embreex's default scene flags: robust, measured),
  which only picks the face; the location is then recomputed by the same ``planes_lines`` in
  float64, which drops the hit where ``|d_unit . n| <= 1e-5`` even though Embree found it.
  Non-finite rays miss (contract ``"miss"``). Precision float32 (Embree decides the face).
  Each scene makes an Embree device of its own, and the process dies once about 1,013 scenes
  are alive: ``embree_factory.build_batch`` builds a batch's scenes at most 256 alive at once
  (:class:`~.ecosystem.SceneChunks`), the same scenes and answers as one by one.
- Library warnings (numpy's floating-point warnings inside trimesh) are silenced around the
  call: they are not answers.
"""

from __future__ import annotations

import functools

import numpy as np

from . import ecosystem as eco
from .contract import Contract

__all__ = [
    "CHUNK",
    "CONTRACT",
    "EMBREE_CONTRACT",
    "TrimeshIntersector",
    "embree_build_batch",
    "embree_factory",
    "factory",
    "version_info",
]

#: Rays per call of the numpy engine (its memory grows as rays x candidate faces).
CHUNK = 500

#: The target's contract (docs/design.md section 6.6).
CONTRACT = Contract(t_min="closed", tmax="clipped", nonfinite="may_raise", precision="float64")
#: The contract of the target's Embree-backed variant.
EMBREE_CONTRACT = Contract(t_min="closed", tmax="clipped", nonfinite="miss", precision="float32")


_trimesh = eco.lazy_library("trimesh", target="trimesh", extra="trimesh")


def version_info() -> dict[str, str]:
    """The installed trimesh version and those of its two engines' libraries."""
    return eco.distribution_versions("trimesh", "rtree", "embreex")


def _first_hits(intersector, origins, directions, chunk: int | None) -> dict[str, np.ndarray]:
    """trimesh's closest hit per ray: prim and t from ``intersects_id``'s locations (float64).

    ``chunk`` rays per call (None: one call).
    """
    n = origins.shape[0]
    out = eco.miss_answer(n, np.float64, barycentrics=False)
    o, d = eco.float64_rays(origins, directions)
    step = chunk or max(n, 1)
    for start in range(0, n, step):
        part = slice(start, start + step)
        with np.errstate(all="ignore"):
            face, ray, location = intersector.intersects_id(
                o[part], d[part], multiple_hits=False, return_locations=True
            )
        ray = np.asarray(ray, np.int64) + start
        if ray.size:
            out["prim"][ray] = np.asarray(face, np.int64)
            out["t"][ray] = eco.t_from_points(np.asarray(location).reshape(-1, 3), o[ray], d[ray])
    return out


class TrimeshIntersector(eco.Intersector):
    """The scene as a ``trimesh.Trimesh`` (unprocessed) and one of trimesh's ray engines."""

    def __init__(
        self, vertices: np.ndarray, faces: np.ndarray, engine: str, scale_to_box: bool = True
    ) -> None:
        trimesh = _trimesh()
        self.engine = engine
        self.name = "trimesh" if engine == "numpy" else "trimesh:embree"
        self.contract = CONTRACT if engine == "numpy" else EMBREE_CONTRACT
        v, f = eco.scene_arrays(vertices, faces, np.float64, np.int64)
        mesh = trimesh.Trimesh(v, f, process=False, validate=False)
        if engine == "numpy":
            eco.import_library("rtree", target=self.name, extra="trimesh")
            self._ray = eco.import_library(
                "trimesh.ray.ray_triangle", target=self.name, extra="trimesh"
            ).RayMeshIntersector(mesh)
            self._chunk = CHUNK
        else:
            self.scale_to_box = eco.check_bool(self.name, "scale_to_box", scale_to_box)
            self._ray = eco.import_library(
                "trimesh.ray.ray_pyembree", target=self.name, extra="trimesh"
            ).RayMeshIntersector(mesh, scale_to_box=scale_to_box)
            self._chunk = None

    def version_info(self) -> dict[str, str]:
        """The wrapped library\'s versions and this intersector\'s settings."""
        extra = {} if self.engine == "numpy" else {"scale_to_box": str(self.scale_to_box)}
        return {**version_info(), **extra}

    def intersect(self, origins, directions, tmax) -> dict[str, np.ndarray]:
        """trimesh's closest hit, t from its location, clipped at tmax (module docs)."""
        return eco.clip_to_tmax(_first_hits(self._ray, origins, directions, self._chunk), tmax)


def factory(vertices: np.ndarray, faces: np.ndarray) -> TrimeshIntersector:
    """The ``trimesh`` target: the numpy engine."""
    return TrimeshIntersector(vertices, faces, "numpy")


def embree_factory(
    vertices: np.ndarray, faces: np.ndarray, scale_to_box: bool = True
) -> TrimeshIntersector:
    """The ``trimesh:embree`` target: the embreex engine."""
    return TrimeshIntersector(vertices, faces, "embree", scale_to_box)


def embree_build_batch(
    vertices: np.ndarray, faces: np.ndarray, scale_to_box: bool = True
) -> eco.SceneChunks:
    """S ``trimesh:embree`` scenes, at most :data:`~.ecosystem.ALIVE` alive at once.

    Each scene makes an Embree device of its own, and the process dies with about 1,000 alive
    (docs/findings.md); a campaign batch holds up to thousands of one-ray scenes. The answers
    are the per-scene ones (:class:`~.ecosystem.SceneChunks`).
    """
    return eco.SceneChunks(
        functools.partial(embree_factory, scale_to_box=scale_to_box), vertices, faces
    )


embree_factory.build_batch = embree_build_batch  # type: ignore[attr-defined]
eco.declare(factory, "trimesh", CONTRACT, version_info)
eco.declare(embree_factory, "trimesh:embree", EMBREE_CONTRACT, version_info)
