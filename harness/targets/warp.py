"""Built-in target ``warp``: NVIDIA Warp's ``wp.Mesh`` and ``wp.mesh_query_ray`` in a kernel.

Install: ``pip install 'robustray[warp]'``. Parameter ``device`` (default ``"cpu"``): the Warp
device the mesh lives on and the kernels run on, e.g. ``warp?device=cuda:0`` on a machine with
an NVIDIA GPU; a device Warp does not have makes the target unusable, naming the devices it
has. Semantics, each checked by tests/unit/targets/ecosystem/test_warp.py on Warp 1.20.1
(device "cpu"):

- Engine: Warp's own BVH (``wp.Mesh``'s default constructor) and its watertight ray/triangle
  test ``intersect_ray_tri_woop`` (``warp/native/intersect.h``: Woop, Benthin and Wald, JCGT
  2013, with fma differences of products and a double-precision fallback for an edge function
  of exactly 0), float32. The BVH traversal stack is ``BVH_QUERY_STACK_SIZE`` (32) deep and
  traversal stops silently when it is full (``warp/native/mesh.h``). CPU kernels run on one
  thread. Kernels are compiled once per Warp version and cached on disk
  (``wp.config.kernel_cache_dir``).
- intersect: ``wp.mesh_query_ray(mesh, o, d, max_t)``, closest hit, t in units of |d|.
- tmax: **native**, per ray. Warp accepts a face when ``t < max_t`` (open at tmax); robustray's
  interval is closed at tmax, so the adapter passes ``max_t = nextafter(tmax, +inf)``: for
  floats ``t < nextafter(tmax)`` iff ``t <= tmax``, an exact conversion (a NaN tmax stays
  NaN, which Warp compares false: a miss).
- t interval at 0: **closed** (Warp accepts ``t >= 0``: an origin on a triangle is a hit at
  t = 0).
- prim: ``q.face``. Barycentrics: Warp's ``q.u`` weights the face's FIRST vertex and ``q.v``
  the second (measured: a hit at (0.2, 0.3) of the triangle (0,0,0), (1,0,0), (0,1,0) gives
  u = 0.5, v = 0.2). robustray's b1 = v exactly; b2 = 1 - u - v, computed in float64 by the
  adapter and returned, with b1, in float64: that subtraction is the adapter's only rounding
  (at most 2^-53, far below Warp's float32 u, v).
- occluded: ``wp.mesh_query_ray_anyhit`` with the same max_t.
- Non-finite rays: passed to Warp as they are; contract ``nonfinite = "miss"``. Measured: NaN
  and infinite origins, NaN, zero and denormal directions miss; a direction (0, 0, -inf)
  from above the triangle is reported as a hit at t = 0 (Warp's answer, recorded as it is).
- A miss is written by the adapter's kernel as t = +inf, prim = -1, u = v = 0.
- An empty scene (no faces) is passed to Warp as it is: Warp 1.20.1 builds the mesh, and
  ``mesh_query_ray`` on it kills the process (SIGSEGV), which the campaign's worker isolation
  records as an ``api.no_crash`` counterexample.
"""

from __future__ import annotations

import ast
import functools
import inspect
import textwrap

import numpy as np

from . import ecosystem as eco
from .contract import Contract
from .errors import TargetUnusable

__all__ = ["CONTRACT", "WarpIntersector", "factory", "kernel_source", "version_info"]

#: The target's contract (docs/design.md section 6.6).
CONTRACT = Contract(t_min="closed", tmax="native", nonfinite="miss", precision="float32")


@functools.cache
def _kernels():
    """Warp, initialised, and the two kernels (compiled on their first launch)."""
    wp = eco.import_library("warp", target="warp", extra="warp")
    wp.config.log_level = wp.LOG_WARNING  # no initialisation banner in every worker
    wp.init()

    @wp.kernel
    def closest(
        mesh: wp.uint64,
        origins: wp.array(dtype=wp.vec3),
        directions: wp.array(dtype=wp.vec3),
        max_t: wp.array(dtype=wp.float32),
        t_out: wp.array(dtype=wp.float32),
        face_out: wp.array(dtype=wp.int32),
        u_out: wp.array(dtype=wp.float32),
        v_out: wp.array(dtype=wp.float32),
    ):
        i = wp.tid()
        q = wp.mesh_query_ray(mesh, origins[i], directions[i], max_t[i])
        if q.result:
            t_out[i] = q.t
            face_out[i] = q.face
            u_out[i] = q.u
            v_out[i] = q.v
        else:
            t_out[i] = wp.inf
            face_out[i] = -1
            u_out[i] = 0.0
            v_out[i] = 0.0

    @wp.kernel
    def anyhit(
        mesh: wp.uint64,
        origins: wp.array(dtype=wp.vec3),
        directions: wp.array(dtype=wp.vec3),
        max_t: wp.array(dtype=wp.float32),
        hit_out: wp.array(dtype=wp.int32),
    ):
        i = wp.tid()
        hit_out[i] = wp.where(
            wp.mesh_query_ray_anyhit(mesh, origins[i], directions[i], max_t[i]), 1, 0
        )

    return wp, closest, anyhit


def kernel_source(name: str) -> str:
    """The source of the adapter's Warp kernel ``name`` ("closest" or "anyhit"), decorator
    included, dedented: read from this module's text (Warp need not be installed), so that
    a bug report's reproducer (:mod:`harness.bugreport.warp`) runs this very kernel."""
    src = textwrap.dedent(inspect.getsource(_kernels))
    for node in ast.walk(ast.parse(src)):
        if isinstance(node, ast.FunctionDef) and node.name == name and node.decorator_list:
            lines = src.splitlines()[node.decorator_list[0].lineno - 1 : node.end_lineno]
            return textwrap.dedent("\n".join(lines)) + "\n"
    raise ValueError(
        f"name={name!r} is not a kernel of the warp adapter; expected 'closest' or 'anyhit'"
    )


def version_info() -> dict[str, str]:
    """The installed Warp version."""
    return eco.distribution_versions("warp-lang")


class WarpIntersector(eco.Intersector):
    """One ``wp.Mesh`` on ``device`` and the kernels that query it."""

    name = "warp"
    contract = CONTRACT

    def __init__(self, vertices: np.ndarray, faces: np.ndarray, device: str = "cpu") -> None:
        eco.check_string("warp", "device", device)
        wp, self._closest, self._anyhit = _kernels()
        self._wp = wp
        try:
            self.device = str(wp.get_device(device))
        except (ValueError, RuntimeError) as exc:
            raise TargetUnusable(
                f"target 'warp': Warp has no device {device!r} on this machine ({exc}); its "
                f"devices: {', '.join(str(d) for d in wp.get_devices())}"
            ) from exc
        v, f = eco.scene_arrays(vertices, faces, np.float32, np.int32)
        self._points = wp.array(v, dtype=wp.vec3, device=self.device)
        self._indices = wp.array(f.reshape(-1), dtype=wp.int32, device=self.device)
        self._mesh = wp.Mesh(points=self._points, indices=self._indices)

    def version_info(self) -> dict[str, str]:
        """The wrapped library\'s versions and this intersector\'s settings."""
        return {**version_info(), "device": self.device}

    def _inputs(self, origins, directions, tmax):
        wp = self._wp
        # Warp accepts t < max_t; t < nextafter(tmax, +inf) iff t <= tmax (module docs).
        max_t = np.nextafter(tmax.astype(np.float32), np.float32(np.inf))
        return [
            self._mesh.id,
            wp.array(origins, dtype=wp.vec3, device=self.device),
            wp.array(directions, dtype=wp.vec3, device=self.device),
            wp.array(max_t, dtype=wp.float32, device=self.device),
        ]

    def intersect(self, origins, directions, tmax) -> dict[str, np.ndarray]:
        """``mesh_query_ray`` per ray with max_t = nextafter(tmax, +inf)."""
        wp, n = self._wp, tmax.shape[0]
        outs = [
            wp.empty(n, dtype=dtype, device=self.device)
            for dtype in (wp.float32, wp.int32, wp.float32, wp.float32)
        ]
        wp.launch(
            self._closest,
            dim=n,
            inputs=self._inputs(origins, directions, tmax),
            outputs=outs,
            device=self.device,
        )
        t, face, u, v = (a.numpy() for a in outs)
        u64, v64 = u.astype(np.float64), v.astype(np.float64)
        hit = face >= 0
        return {
            "t": t,
            "prim": face,
            "b1": v64,
            # Warp's u weights the first vertex: the third vertex's weight is 1 - u - v.
            "b2": np.where(hit, 1.0 - u64 - v64, 0.0),
        }

    def occluded(self, origins, directions, tmax) -> np.ndarray:
        """``mesh_query_ray_anyhit`` per ray with the same max_t."""
        wp, n = self._wp, tmax.shape[0]
        hit = wp.empty(n, dtype=wp.int32, device=self.device)
        wp.launch(
            self._anyhit,
            dim=n,
            inputs=self._inputs(origins, directions, tmax),
            outputs=[hit],
            device=self.device,
        )
        return hit.numpy() != 0


def factory(vertices: np.ndarray, faces: np.ndarray, device: str = "cpu") -> WarpIntersector:
    """The ``warp`` target over one scene, on Warp device ``device``."""
    return WarpIntersector(vertices, faces, device)


eco.declare(factory, "warp", CONTRACT, version_info)
