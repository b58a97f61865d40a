"""Ray/shape intersection kernels with pbrt's conservative error bounds."""

from __future__ import annotations

from .box import intersect_box
from .triangle import TriangleHits, intersect_triangle

__all__ = ["TriangleHits", "intersect_box", "intersect_triangle"]
