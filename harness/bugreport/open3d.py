"""Reproducer for the ``open3d`` target (``open3d.t.geometry.RaycastingScene.cast_rays``; the
calls of :mod:`harness.targets.open3d`)."""

from __future__ import annotations

from harness.bugreport import Writer

__all__ = ["writer"]

_CODE = """\
scene = o3d.t.geometry.RaycastingScene()
scene.add_triangles(o3d.core.Tensor(V), o3d.core.Tensor(F.astype(np.uint32)))
ans = scene.cast_rays(o3d.core.Tensor(np.concatenate([O, D], axis=1)))
ids = ans["primitive_ids"].numpy().astype(np.int64)
ts = ans["t_hit"].numpy()
face, t = [], []
for i in range(len(O)):
    hit = ids[i] != scene.INVALID_ID and not float(ts[i]) > float(TMAX[i])
    face.append(int(ids[i]) if hit else -1)
    t.append(float(ts[i]) if hit else math.inf)
VERSION = o3d.__version__
"""

# RaycastingScene.test_occlusions with tfar = the ray's tmax (one call per ray: tfar is one
# number per call), as the adapter asks it.
_OCCLUDED = """\
occluded = []
for i in range(len(OCC_O)):
    ray = o3d.core.Tensor(np.concatenate([OCC_O[i : i + 1], OCC_D[i : i + 1]], axis=1))
    got = scene.test_occlusions(ray, tnear=0.0, tfar=float(OCC_TMAX[i])).numpy()
    occluded.append(bool(got[0]))
"""


def writer(base: str) -> Writer:
    """The reproducer of the ``open3d`` target (no parameters)."""
    return Writer(
        library="Open3D",
        distributions=("open3d",),
        pip="pip install open3d numpy",
        api="`RaycastingScene.cast_rays`",
        imports="import open3d as o3d",
        code=_CODE,
        conversions=(
            "tmax: cast_rays takes no bound (Open3D passes tfar = +inf to Embree), so a hit "
            "beyond the ray's tmax is read as a miss (t > TMAX[i]), as robustray's adapter "
            "does.",
            "A miss is face -1 (Open3D's primitive id INVALID_ID).",
            "Occlusion: test_occlusions with tnear = 0 and tfar = the ray's tmax.",
        ),
        occluded_code=_OCCLUDED,
    )
