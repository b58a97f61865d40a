"""robustray: a numpy reference implementation of pbrt's robust floating-point machinery.

Imports numpy only (docs/design.md section 1). Every kernel works in an explicit precision,
:data:`FLOAT32` or :data:`FLOAT64`, given or inferred from its inputs.
"""

from __future__ import annotations

from .bvh import BVH
from .efloat import EFloat
from .eft import (
    compensated_sum,
    difference_of_products,
    fma,
    inner_product,
    sum_of_products,
    two_prod,
    two_sum,
)
from .errors import BoundViolation, InvalidArgument, PrecisionMismatch, RobustRayError
from .floats import (
    bits_to_float,
    float_to_bits,
    next_float_down,
    next_float_up,
    ordered_int,
    ulp,
    ulp_distance,
)
from .interval import Interval
from .memory import BlockedArray, MemoryArena, ScratchBuffer
from .mesh import MeshIntersector
from .offset import offset_ray_origin, spawn_ray, spawn_ray_to, spawn_ray_to_interaction
from .precision import FLOAT32, FLOAT64, Precision, precision_of, resolve_precision
from .shapes.box import intersect_box
from .shapes.sphere import SphereHits, intersect_sphere
from .shapes.triangle import TriangleHits, intersect_triangle
from .transform import Transform, look_at, rotate, scale, translate

#: The package version (the project's version in pyproject.toml).
__version__ = "0.1.0"

__all__ = [
    "BVH",
    "FLOAT32",
    "FLOAT64",
    "BlockedArray",
    "BoundViolation",
    "EFloat",
    "Interval",
    "InvalidArgument",
    "MemoryArena",
    "MeshIntersector",
    "Precision",
    "PrecisionMismatch",
    "RobustRayError",
    "ScratchBuffer",
    "SphereHits",
    "Transform",
    "TriangleHits",
    "__version__",
    "bits_to_float",
    "compensated_sum",
    "difference_of_products",
    "float_to_bits",
    "fma",
    "inner_product",
    "intersect_box",
    "intersect_sphere",
    "intersect_triangle",
    "look_at",
    "next_float_down",
    "next_float_up",
    "offset_ray_origin",
    "ordered_int",
    "precision_of",
    "resolve_precision",
    "rotate",
    "scale",
    "spawn_ray",
    "spawn_ray_to",
    "spawn_ray_to_interaction",
    "sum_of_products",
    "translate",
    "two_prod",
    "two_sum",
    "ulp",
    "ulp_distance",
]
