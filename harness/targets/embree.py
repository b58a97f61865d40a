"""Built-in targets ``embree`` (RTC_SCENE_FLAG_ROBUST on) and ``embree-fast`` (off), via embreex.

The adapter hides embreex's interface quirks (``embreex/rtcore_scene.pyx``), each verified on
embreex 4.4.0.post1 / Embree 4.4.0:

- embreex takes float32 C arrays only: the validated caller already passes fresh
  C-contiguous float32 copies.
- ``run(..., dists=a)`` writes the hit distances into ``a``: the adapter passes a copy of
  tmax, which is also how a per-ray tmax reaches Embree (tfar).
- tnear is hard-coded to 0 and Embree's test is inclusive at both ends (tnear <= t <= tfar):
  a ray whose origin lies on a triangle is reported hitting it at t = 0 (measured: t = -0.0).
  That is Embree's answer and is passed through for ``tri.behind_origin`` to judge; it is
  recorded in docs/findings.md. t = tfar is a hit, as the semantics of docs/design.md
  section 5 want.
- ``query="OCCLUDED", output=1`` returns garbage primID/geomID, so it is never used. The plain
  OCCLUDED query reports every ray with tmax < 0 as occluded, geometry or not (embreex reads
  occlusion off the returned tfar being negative); since no hit can have 0 < t <= tmax < 0,
  such rays are answered False here. Whether the plain query agrees with intersect on a
  small probe is checked once per process; if it does not, occlusion is computed from
  intersect with the same tmax. :func:`version_info` records which.
- The ``robust`` default of ``EmbreeScene`` differs between embreex releases (the .pyx says
  False, a generated stub True). The adapter always passes it explicitly, and
  :func:`version_info` reports the default it measured (which answers the default matches).
"""

from __future__ import annotations

import functools
import re

import numpy as np

from . import ecosystem as eco
from .errors import TargetUnusable

__all__ = ["EmbreeIntersector", "fast_factory", "robust_factory", "version_info"]


def _embreex():
    try:
        from embreex import mesh_construction, rtcore, rtcore_scene
    except ImportError as exc:
        raise TargetUnusable(
            "the 'embree' and 'embree-fast' targets need the embreex package "
            f"(pip install embreex); importing it failed: {exc}"
        ) from exc
    return rtcore, rtcore_scene, mesh_construction


@functools.cache
def _device():
    # One device per process: creating a device per scene costs ~100x more than a scene.
    rtcore, _, _ = _embreex()
    return rtcore.EmbreeDevice()


def _scene(vertices: np.ndarray, faces: np.ndarray, robust: bool | None):
    _, rtcore_scene, mesh_construction = _embreex()
    kwargs = {} if robust is None else {"robust": robust}
    scene = rtcore_scene.EmbreeScene(device=_device(), **kwargs)
    mesh_construction.TriangleMesh(scene, vertices, faces)
    return scene


def _run_intersect(scene, origins, directions, tmax):
    dists = np.array(tmax, dtype=np.float32, order="C", copy=True)  # embreex overwrites it
    res = scene.run(origins, directions, dists=dists, output=1)
    # RTC_INVALID_GEOMETRY_ID (0xFFFFFFFF) reads as -1 in embreex's int32 primID.
    prim = res["primID"].astype(np.int64)
    hit = prim >= 0
    return {
        "t": np.where(hit, res["tfar"], np.float32(np.inf)).astype(np.float32),
        "prim": np.where(hit, prim, -1),
        "b1": res["u"].astype(np.float32),
        "b2": res["v"].astype(np.float32),
    }


def _run_occluded_query(scene, origins, directions, tmax):
    dists = np.array(tmax, dtype=np.float32, order="C", copy=True)
    ids = scene.run(origins, directions, dists=dists, query="OCCLUDED")
    # embreex reports tmax < 0 as occluded whatever the geometry; no hit can lie there.
    return (np.asarray(ids) != -1) & (tmax >= np.float32(0))


def _probe_scene():
    """A planar fan of 7 triangles around a vertex, and 4000 seeded rays through its vertex,
    edges and interior: rays where Embree's fast and robust modes measurably differ."""
    rng = np.random.default_rng(20260)
    k = 7
    ang = np.sort(rng.random(k)) * 2 * np.pi
    centre = np.array([0.3, 0.7, 0.1])
    ring = centre + np.stack([np.cos(ang), np.sin(ang), np.zeros(k)], axis=1)
    vertices = np.vstack([centre, ring]).astype(np.float32)
    faces = np.array([[0, 1 + i, 1 + (i + 1) % k] for i in range(k)], np.int32)
    n = 4000
    d = rng.normal(size=(n, 3))
    d[:, 2] = -np.abs(d[:, 2]) - 0.05
    a = rng.random(n)[:, None] * (rng.random(n) < 0.5)[:, None]
    target = vertices[0].astype(np.float64) * (1 - a) + vertices[1].astype(np.float64) * a
    directions = d.astype(np.float32)
    origins = (target - 2 * d).astype(np.float32)
    # Mixed tmax: beyond the surface, exactly short of it, negative, and infinite.
    tmax = rng.choice(np.array([10.0, 1.0, -1.0, np.inf], np.float32), size=n)
    return vertices, faces, origins, directions, tmax


@functools.cache
def _measured() -> dict[str, str]:
    vertices, faces, o, d, tmax = _probe_scene()
    inf = np.full(o.shape[0], np.inf, np.float32)
    prims = {}
    for key, robust in (("default", None), ("robust", True), ("fast", False)):
        prims[key] = _run_intersect(_scene(vertices, faces, robust), o, d, inf)["prim"]
    same_r = np.array_equal(prims["default"], prims["robust"])
    same_f = np.array_equal(prims["default"], prims["fast"])
    default = {(True, False): "True", (False, True): "False"}.get((same_r, same_f))
    scene = _scene(vertices, faces, True)
    by_intersect = _run_intersect(scene, o, d, tmax)["prim"] >= 0
    by_query = _run_occluded_query(scene, o, d, tmax)
    usable = bool(np.array_equal(by_intersect, by_query))
    return {
        "embreex_robust_default": default or "undetermined (fast and robust agreed on the probe)",
        "occluded_via": "rtcOccluded1 (embreex OCCLUDED query, tmax < 0 answered False)"
        if usable
        else "intersect with the same tmax (embreex OCCLUDED query disagreed on the probe)",
    }


@functools.cache
def version_info() -> dict[str, str]:
    """embreex and Embree versions, the measured robust default and the occlusion path."""
    import embreex

    _embreex()
    match = re.search(r"(\d+\.\d+\.\d+)", repr(_device()))
    return {
        "embreex": str(embreex.__version__),
        "embree": match.group(1) if match else repr(_device()),
        **_measured(),
    }


class EmbreeIntersector:
    """One embreex scene with the robust flag set explicitly."""

    precision = "float32"

    def __init__(self, vertices: np.ndarray, faces: np.ndarray, *, robust: bool) -> None:
        self.name = "embree" if robust else "embree-fast"
        self.robust = robust
        self._scene = _scene(*eco.scene_arrays(vertices, faces, np.float32, np.int32), robust)
        self._occluded_by_query = _measured()["occluded_via"].startswith("rtcOccluded1")

    def version_info(self) -> dict[str, str]:
        """Embree's versions and whether the robust flag is set."""
        return {**version_info(), "robust_flag": str(self.robust)}

    def intersect(self, origins, directions, tmax) -> dict[str, np.ndarray]:
        """Nearest hit per ray (rtcIntersect1 per ray, tnear = 0, tfar = tmax)."""
        return _run_intersect(self._scene, origins, directions, tmax)

    def occluded(self, origins, directions, tmax) -> np.ndarray:
        """Whether anything lies in [0, tmax] (Embree's inclusive interval; see module doc)."""
        if self._occluded_by_query:
            return _run_occluded_query(self._scene, origins, directions, tmax)
        return _run_intersect(self._scene, origins, directions, tmax)["prim"] >= 0


def robust_factory(vertices: np.ndarray, faces: np.ndarray) -> EmbreeIntersector:
    """The ``embree`` target: RTC_SCENE_FLAG_ROBUST on."""
    return EmbreeIntersector(vertices, faces, robust=True)


def fast_factory(vertices: np.ndarray, faces: np.ndarray) -> EmbreeIntersector:
    """The ``embree-fast`` target: RTC_SCENE_FLAG_ROBUST off."""
    return EmbreeIntersector(vertices, faces, robust=False)
