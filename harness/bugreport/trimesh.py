"""Reproducers for the ``trimesh`` and ``trimesh:embree`` targets (``intersects_id`` of
trimesh's numpy and embreex engines; the calls of :mod:`harness.targets.trimesh`)."""

from __future__ import annotations

from harness.bugreport import Writer

__all__ = ["T_FROM_LOCATIONS", "writer"]

#: Script code shared with the PyVista writer: t of each hit point on its ray, in float64.
T_FROM_LOCATIONS = """\
face, t = [-1] * len(O), [math.inf] * len(O)
rays = np.asarray(hit_rays, np.int64)
if rays.size:
    # No t from the library: t = ((x - o) . d) / (d . d) of each hit point x, in float64.
    x = np.asarray(locations, np.float64).reshape(-1, 3)
    o, d = O.astype(np.float64)[rays], D.astype(np.float64)[rays]
    t_hits = np.einsum("ij,ij->i", x - o, d) / np.einsum("ij,ij->i", d, d)
    for f_id, r, t_hit in zip(np.asarray(hit_faces).tolist(), rays.tolist(), t_hits.tolist()):
        if not t_hit > float(TMAX[r]):
            face[r], t[r] = int(f_id), t_hit
"""

_MESH = """\
mesh = trimesh.Trimesh(V.astype(np.float64), F.astype(np.int64), process=False, validate=False)
"""


def writer(base: str, scale_to_box: bool = True) -> Writer:
    """The reproducer of ``trimesh`` (numpy engine) or ``trimesh:embree`` (``scale_to_box``)."""
    if base == "trimesh":
        engine = "trimesh.ray.ray_triangle.RayMeshIntersector(mesh)"
        imports = "import trimesh\nimport trimesh.ray.ray_triangle"
        pip = "pip install trimesh rtree numpy"
        api = "`ray_triangle.RayMeshIntersector.intersects_id` (numpy engine)"
    else:
        engine = f"trimesh.ray.ray_pyembree.RayMeshIntersector(mesh, scale_to_box={scale_to_box})"
        imports = "import trimesh\nimport trimesh.ray.ray_pyembree"
        pip = "pip install trimesh embreex numpy"
        api = f"`ray_pyembree.RayMeshIntersector.intersects_id` (scale_to_box={scale_to_box})"
    code = (
        _MESH
        + f"engine = {engine}\n"
        + "with np.errstate(all='ignore'):\n"
        + "    hit_faces, hit_rays, locations = engine.intersects_id(\n"
        + "        O.astype(np.float64), D.astype(np.float64), multiple_hits=False,"
        + " return_locations=True\n"
        + "    )\n"
        + T_FROM_LOCATIONS
        + "VERSION = trimesh.__version__\n"
    )
    return Writer(
        library="trimesh",
        distributions=("trimesh", "rtree", "embreex"),
        pip=pip,
        api=api,
        imports=imports,
        code=code,
        conversions=(
            "trimesh reports hit locations, not t: t = ((x - o) . d) / (d . d) in float64.",
            "tmax: a hit beyond the ray's tmax is read as a miss (t > TMAX[i]), as "
            "robustray's adapter does.",
            "The mesh is built with process=False (trimesh's processing would merge "
            "vertices and drop faces).",
        ),
    )
