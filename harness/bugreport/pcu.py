"""Reproducer for the ``pcu`` target (point-cloud-utils' ``RayMeshIntersector``; the calls of
:mod:`harness.targets.pcu`)."""

from __future__ import annotations

from harness.bugreport import Writer

__all__ = ["writer"]

_CODE = """\
isect = pcu.RayMeshIntersector(V, F)
face, t = [], []
for i in range(len(O)):
    # ray_far is one value per call: one call per ray, with its own tmax.
    f_id, bc, t_hit = isect.intersect_rays(O[i : i + 1], D[i : i + 1], 0.0, float(TMAX[i]))
    f_id, t_hit = int(np.asarray(f_id).reshape(-1)[0]), float(np.asarray(t_hit).reshape(-1)[0])
    face.append(f_id if f_id >= 0 else -1)
    t.append(t_hit if f_id >= 0 else math.inf)
VERSION = importlib.metadata.version("point-cloud-utils")
"""


def writer(base: str) -> Writer:
    """The reproducer of the ``pcu`` target (no parameters)."""
    return Writer(
        library="point-cloud-utils",
        distributions=("point-cloud-utils",),
        pip="pip install point-cloud-utils numpy",
        api="`pcu.RayMeshIntersector.intersect_rays` with ray_far = tmax",
        imports="import point_cloud_utils as pcu",
        code=_CODE,
        conversions=(
            "One call per ray (ray_far is one value per call); a one-ray call answers "
            "squeezed arrays, reshaped here.",
        ),
    )
