"""Reproducer for the ``mitsuba`` target (``Scene.ray_intersect_preliminary``; the calls of
:mod:`harness.targets.mitsuba`)."""

from __future__ import annotations

from harness.bugreport import Writer

__all__ = ["writer"]

_CODE = """\
mi.set_variant({variant!r})
mesh = mi.Mesh("mesh", V.shape[0], F.shape[0])
params = mi.traverse(mesh)
params["vertex_positions"] = type(params["vertex_positions"])(V.ravel())
params["faces"] = type(params["faces"])(F.astype(np.uint32).ravel())
params.update()
scene = mi.load_dict(
    {{"type": "scene", "mesh": mesh, "embree_use_robust_intersections": {robust!r}}}
)
face, t = [], []
for i in range(len(O)):
    ray = mi.Ray3f(mi.Point3f(*O[i].tolist()), mi.Vector3f(*D[i].tolist()))
    ray.maxt = float(TMAX[i])  # Ray3f's third positional argument is the time, not maxt
    pi = scene.ray_intersect_preliminary(ray)
    valid = bool(np.asarray(pi.is_valid()).reshape(-1)[0])
    face.append(int(np.asarray(pi.prim_index).reshape(-1)[0]) if valid else -1)
    t.append(float(np.asarray(pi.t).reshape(-1)[0]) if valid else math.inf)
VERSION = mi.__version__
"""

# Scene.ray_test with ray.maxt = tmax, one ray per call, as the adapter asks it.
_OCCLUDED = """\
occluded = []
for i in range(len(OCC_O)):
    ray = mi.Ray3f(mi.Point3f(*OCC_O[i].tolist()), mi.Vector3f(*OCC_D[i].tolist()))
    ray.maxt = float(OCC_TMAX[i])
    occluded.append(bool(np.asarray(scene.ray_test(ray)).reshape(-1)[0]))
"""


def writer(base: str, variant: str = "scalar_rgb", robust: bool = False) -> Writer:
    """The reproducer of the ``mitsuba`` target in ``variant``, robust Embree if ``robust``."""
    return Writer(
        library="Mitsuba 3",
        distributions=("mitsuba", "drjit"),
        pip="pip install mitsuba numpy",
        api=(
            f"`Scene.ray_intersect_preliminary`, variant {variant!r}, "
            f"embree_use_robust_intersections={robust}"
        ),
        imports="import mitsuba as mi",
        code=_CODE.format(variant=variant, robust=robust),
        conversions=(
            "One ray per call with ray.maxt = tmax (per-ray, inclusive: Embree's tfar).",
            "A miss (pi.is_valid() false) is face -1, t = inf.",
            "Occlusion: Scene.ray_test with ray.maxt = tmax.",
        ),
        occluded_code=_OCCLUDED,
    )
