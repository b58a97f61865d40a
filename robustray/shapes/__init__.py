"""Ray/shape intersection kernels with pbrt's conservative error bounds."""

from __future__ import annotations

from .triangle import TriangleHits, intersect_triangle

__all__ = ["TriangleHits", "intersect_triangle"]
