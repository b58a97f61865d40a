"""Reproducer for the ``pyvista`` target (``PolyData.multi_ray_trace``; the calls of
:mod:`harness.targets.pyvista`)."""

from __future__ import annotations

from harness.bugreport import Writer
from harness.bugreport.trimesh import T_FROM_LOCATIONS

__all__ = ["writer"]


def writer(base: str, retry: bool = False) -> Writer:
    """The reproducer of the ``pyvista`` target (``retry`` as its parameter)."""
    code = (
        "mesh = pv.PolyData.from_regular_faces(V, F.astype(np.int64))\n"
        "with np.errstate(all='ignore'):\n"
        "    locations, hit_rays, hit_faces = mesh.multi_ray_trace(\n"
        f"        O.astype(np.float64), D.astype(np.float64), first_point=True, retry={retry}\n"
        "    )\n" + T_FROM_LOCATIONS + "VERSION = pv.__version__\n"
    )
    return Writer(
        library="PyVista",
        distributions=("pyvista", "trimesh", "embreex"),
        pip="pip install pyvista trimesh embreex numpy",
        api=f"`PolyData.multi_ray_trace(first_point=True, retry={retry})`",
        imports="import pyvista as pv",
        code=code,
        conversions=(
            "multi_ray_trace reports hit points, not t: t = ((x - o) . d) / (d . d) in float64.",
            "tmax: a hit beyond the ray's tmax is read as a miss (t > TMAX[i]), as "
            "robustray's adapter does.",
        ),
    )
