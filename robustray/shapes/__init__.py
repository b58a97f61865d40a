"""Ray/shape intersection kernels with pbrt's conservative error bounds."""

from __future__ import annotations

from .box import intersect_box
from .sphere import SphereHits, intersect_sphere
from .triangle import TriangleHits, hit_point_from_t, intersect_triangle

__all__ = [
    "SphereHits",
    "TriangleHits",
    "hit_point_from_t",
    "intersect_box",
    "intersect_sphere",
    "intersect_triangle",
]
