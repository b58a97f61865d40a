"""Reproducers for the ``libigl``, ``libigl:ray_mesh_intersect`` and ``libigl:embree`` targets
(libigl's Python bindings; the calls of :mod:`harness.targets.libigl`)."""

from __future__ import annotations

from harness.bugreport import Writer

__all__ = ["writer"]

_CLIP = (
    "tmax: libigl takes no per-ray bound, so a hit beyond the ray's tmax is read as a miss "
    "(t > TMAX[i]), as robustray's adapter does."
)
_FLOAT = "libigl stores t as a C++ float (igl::Hit): the double it returns is a float32 value."

_AABB = """\
V64, F64 = V.astype(np.float64), F.astype(np.int64)
tree = igl.AABB()
tree.init(V64, F64)
ids, ts, uv = tree.intersect_ray_first(V64, F64, O.astype(np.float64), D.astype(np.float64))
face, t = [], []
for i in range(len(O)):
    hit = ids[i] >= 0 and not float(ts[i]) > float(TMAX[i])
    face.append(int(ids[i]) if hit else -1)
    t.append(float(ts[i]) if hit else math.inf)
VERSION = importlib.metadata.version("libigl")
"""

_BRUTE = """\
V64, F64 = V.astype(np.float64), F.astype(np.int64)
face, t = [], []
for i in range(len(O)):
    hits = igl.ray_mesh_intersect(O[i].astype(np.float64), D[i].astype(np.float64), V64, F64)
    # Every hit, sorted by t: the first is the closest.
    hit = bool(hits) and not float(hits[0][1]) > float(TMAX[i])
    face.append(int(hits[0][0]) if hit else -1)
    t.append(float(hits[0][1]) if hit else math.inf)
VERSION = importlib.metadata.version("libigl")
"""

_EMBREE = """\
embree = igl.embree.EmbreeIntersector()
embree.init(np.asfortranarray(V), np.asfortranarray(F))
face, t = [], []
for i in range(len(O)):
    f_id, t_hit, u, v = embree.intersectRay_first(O[i], D[i], 0.0, float(TMAX[i]))
    face.append(int(f_id) if f_id >= 0 else -1)
    t.append(float(t_hit) if f_id >= 0 else math.inf)
VERSION = importlib.metadata.version("libigl")
"""


#: Each target's call into libigl: (api, imports, code, conversions).
_CALLS = {
    "libigl": (
        "`igl.AABB().intersect_ray_first`",
        "import igl",
        _AABB,
        (_CLIP, _FLOAT, "A miss is face -1 (libigl gives t = NaN there)."),
    ),
    "libigl:ray_mesh_intersect": (
        "`igl.ray_mesh_intersect`, all hits, first taken",
        "import igl",
        _BRUTE,
        (_CLIP, _FLOAT, "An empty hit list is a miss."),
    ),
    "libigl:embree": (
        "`igl.embree.EmbreeIntersector.intersectRay_first` with tfar = tmax",
        "import igl\nimport igl.embree",
        _EMBREE,
        ("A miss is face -1 (libigl leaves t uninitialised there).",),
    ),
}


def writer(base: str) -> Writer:
    """The reproducer of target ``base`` (no parameters)."""
    api, imports, code, conversions = _CALLS.get(base, _CALLS["libigl:embree"])
    return Writer(
        library="libigl",
        distributions=("libigl",),
        pip="pip install libigl numpy",
        api=api,
        imports=imports,
        code=code,
        conversions=conversions,
    )
