"""Built-in target ``mitsuba``: Mitsuba 3's ``Scene.ray_intersect_preliminary`` and ``ray_test``.

Install: ``pip install 'robustray[mitsuba]'``. Parameters:

- ``variant`` (default ``"scalar_rgb"``): the Mitsuba variant. ``scalar_*`` variants take one
  ray per call (the adapter loops in Python); ``llvm_*`` (Dr.Jit's LLVM backend, which loads
  the system's libLLVM at run time) and ``cuda_*`` variants take the batch in one vectorised
  call. ``mitsuba?variant=llvm_ad_rgb``.
- ``robust`` (default ``false``): the scene property ``embree_use_robust_intersections``
  (Mitsuba >= 3.6), which sets Embree's ``RTC_SCENE_FLAG_ROBUST``. Mitsuba's default is off.

Semantics, each checked by tests/unit/targets/ecosystem/test_mitsuba.py on Mitsuba 3.9.1
(Dr.Jit 1.5.0):

- Engine: Embree 3.13 (``libembree3.so`` in the wheel) for the CPU variants, float32;
  ``RTC_SCENE_FLAG_NONE`` (Embree's fast mode) unless ``robust``
  (``src/render/scene_embree.inl``). On 20,000 random rays, the default scene's answers are
  bit-identical to the ``embree-fast`` target's and the robust scene's to ``embree``'s.
- Rays: ``mi.Ray3f(o, d)`` with ``ray.maxt = tmax`` set explicitly (the constructor's third
  positional argument is the time, not maxt); tnear is 0. t in units of |d| (Mitsuba does
  not normalise d). The float32 inputs reach Mitsuba's float32 fields exactly.
- tmax: **native**, per ray, inclusive (Embree's tfar).
- t interval at 0: **open** by default (fast-mode Embree rejects t = 0: an origin on a triangle
  misses it); **closed** with ``robust`` (t = 0 or -0 is a hit). The contract follows.
- prim: ``pi.prim_index`` where ``pi.is_valid()`` (on a miss prim_index is uninitialised in
  the vectorised variants, so it is replaced by -1 there, with t = +inf). Barycentrics:
  ``pi.prim_uv`` = Embree's (u, v), the weights of the face's second and third vertex:
  robustray's b1, b2 as they are (``SurfaceInteraction.uv`` would be texture coordinates).
- occluded: ``scene.ray_test(ray)`` with the same maxt, passed through as Mitsuba answers it
  (measured: True for every ray with maxt < 0, whatever the geometry, where
  ``ray_intersect_preliminary`` says miss; ``api.occluded_consistent`` judges that).
- Non-finite rays: passed to Mitsuba as they are; contract ``nonfinite = "miss"``. Measured:
  NaN and infinite origins and directions and a zero direction miss; in the default (fast)
  mode a denormal direction (0, 0, -1e-40) towards the triangle with maxt = +inf is a *valid*
  hit with t = NaN (the exact t, 1e40, exceeds the float32 range); robust mode misses it.
- The variant is process-wide state in Mitsuba: every call sets this target's variant first.
- A batch of no rays is answered with empty arrays without calling Mitsuba: Dr.Jit 1.5.0
  aborts the process on a zero-size ray batch ("jit_var(r0): unknown variable!").
"""

from __future__ import annotations

import dataclasses

import numpy as np

from . import ecosystem as eco
from .contract import Contract
from .errors import TargetUnusable

__all__ = ["CONTRACT", "MitsubaIntersector", "factory", "version_info"]

_FAST = Contract(t_min="open", tmax="native", nonfinite="miss", precision="float32")
_ROBUST = dataclasses.replace(_FAST, t_min="closed")
#: The target's contract (docs/design.md section 6.6).
CONTRACT = _FAST


_mitsuba = eco.lazy_library("mitsuba", target="mitsuba", extra="mitsuba")


def version_info() -> dict[str, str]:
    """The installed Mitsuba and Dr.Jit versions."""
    return eco.distribution_versions("mitsuba", "drjit")


class MitsubaIntersector(eco.Intersector):
    """One Mitsuba scene holding the triangles as a ``mi.Mesh``, in one variant."""

    name = "mitsuba"

    def __init__(self, vertices: np.ndarray, faces: np.ndarray, variant: str, robust: bool) -> None:
        self.variant = eco.check_string("mitsuba", "variant", variant)
        self.robust = eco.check_bool("mitsuba", "robust", robust)
        mi = self._mi = _mitsuba()
        if variant not in mi.variants():
            raise TargetUnusable(
                f"target 'mitsuba': parameter variant={variant!r} is not a variant of this "
                f"Mitsuba build; it has: {', '.join(mi.variants())}"
            )
        self.contract = _ROBUST if robust else _FAST
        self._scalar = variant.startswith("scalar_")
        self._select()
        mesh = mi.Mesh("target", vertices.shape[0], faces.shape[0])
        params = mi.traverse(mesh)
        positions, indices = params["vertex_positions"], params["faces"]
        params["vertex_positions"] = type(positions)(np.ascontiguousarray(vertices).ravel())
        params["faces"] = type(indices)(np.ascontiguousarray(faces, np.uint32).ravel())
        params.update()
        self._scene = mi.load_dict(
            {"type": "scene", "target": mesh, "embree_use_robust_intersections": robust}
        )

    def _select(self) -> None:
        try:
            self._mi.set_variant(self.variant)
        except Exception as exc:  # e.g. an llvm variant without a loadable libLLVM
            raise TargetUnusable(
                f"target 'mitsuba': variant {self.variant!r} does not load here: "
                f"{type(exc).__name__}: {exc}"
            ) from exc

    def version_info(self) -> dict[str, str]:
        """The wrapped library\'s versions and this intersector\'s settings."""
        return {**version_info(), "variant": self.variant, "robust": str(self.robust)}

    def _vector_ray(self, origins, directions, tmax):
        mi = self._mi
        o = [mi.Float(np.ascontiguousarray(origins[:, k])) for k in range(3)]
        d = [mi.Float(np.ascontiguousarray(directions[:, k])) for k in range(3)]
        ray = mi.Ray3f(mi.Point3f(*o), mi.Vector3f(*d))
        ray.maxt = mi.Float(np.ascontiguousarray(tmax))
        return ray

    def _scalar_rays(self, origins, directions, tmax):
        mi = self._mi
        for o, d, tm in zip(origins.tolist(), directions.tolist(), tmax.tolist(), strict=True):
            ray = mi.Ray3f(mi.Point3f(*o), mi.Vector3f(*d))
            ray.maxt = tm  # a float32 value as a double: exact into Mitsuba's float32 field
            yield ray

    def intersect(self, origins, directions, tmax) -> dict[str, np.ndarray]:
        """``ray_intersect_preliminary`` with maxt = tmax (module docs)."""
        n = tmax.shape[0]
        out = eco.miss_answer(n, np.float32, barycentrics=True)
        if n == 0:
            return out
        self._select()
        if self._scalar:
            for i, ray in enumerate(self._scalar_rays(origins, directions, tmax)):
                pi = self._scene.ray_intersect_preliminary(ray)
                if pi.is_valid():
                    out["t"][i] = pi.t
                    out["prim"][i] = pi.prim_index
                    out["b1"][i], out["b2"][i] = pi.prim_uv
            return out
        pi = self._scene.ray_intersect_preliminary(self._vector_ray(origins, directions, tmax))
        valid = np.asarray(pi.is_valid(), bool)
        uv = np.asarray(pi.prim_uv, np.float32)  # (2, N)
        out["t"][valid] = np.asarray(pi.t, np.float32)[valid]
        out["prim"][valid] = np.asarray(pi.prim_index, np.int64)[valid]
        out["b1"][valid] = uv[0][valid]
        out["b2"][valid] = uv[1][valid]
        return out

    def occluded(self, origins, directions, tmax) -> np.ndarray:
        """``ray_test`` with maxt = tmax, as Mitsuba answers it (module docs)."""
        n = tmax.shape[0]
        if n == 0:
            return np.zeros(0, bool)
        self._select()
        if self._scalar:
            rays = self._scalar_rays(origins, directions, tmax)
            return np.array([bool(self._scene.ray_test(r)) for r in rays], bool)
        return np.asarray(self._scene.ray_test(self._vector_ray(origins, directions, tmax)), bool)


def factory(
    vertices: np.ndarray, faces: np.ndarray, variant: str = "scalar_rgb", robust: bool = False
) -> MitsubaIntersector:
    """The ``mitsuba`` target over one scene, in ``variant``, Embree robust mode if ``robust``."""
    return MitsubaIntersector(vertices, faces, variant, robust)


eco.declare(factory, "mitsuba", CONTRACT, version_info)
