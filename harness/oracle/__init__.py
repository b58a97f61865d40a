"""The exact oracle: certified answers for the inputs as given (docs/design.md section 3).

Every float input is an exact dyadic rational. Quantities built from + - * / are decided
exactly (gmpy2 ``mpq`` or scaled Python integers); square roots are bracketed by exact
integer square roots, and comparisons of sin, cos and acos with a bound are certified at rising
mpmath precision (:mod:`harness.oracle.transcendental`, undecided past a cap), so nothing is
guessed. A float64 filter with a rigorous running error
bound (:mod:`harness.oracle.filters`) decides most cases first; ``force_exact=True`` sends
every case of one call through the exact tier, the :func:`force_exact` context manager (or
the environment variable ``ROBUSTRAY_FORCE_EXACT``) every oracle question asked inside it,
and each result's ``stats()`` reports the filter-failure rate.
"""

from __future__ import annotations

from ._result import collect_results, filter_failed, filter_stats
from .box import BoxResult, ray_box
from .crossing import crossing as crossing
from .exact import (
    evaluate,
    exact,
    exact_product,
    exact_quotient,
    exact_sum,
    mpq_array,
    to_float64,
    transform_point,
)
from .filters import force_exact
from .mesh import NearestHit, nearest_hit
from .predicates import contains, in_error_box, side_of_plane, side_of_sphere
from .sphere import (
    RootPosition,
    SphereResult,
    compare_root,
    ray_sphere,
    root_position,
    sqrt_enclosure,
)
from .transcendental import certified_pi_multiple_sign, certified_sign, transcendental_enclosed
from .triangle import KINDS, TriangleResult, ray_triangle

__all__ = [
    "KINDS",
    "BoxResult",
    "NearestHit",
    "RootPosition",
    "SphereResult",
    "TriangleResult",
    "certified_pi_multiple_sign",
    "certified_sign",
    "collect_results",
    "compare_root",
    "contains",
    "crossing",
    "evaluate",
    "exact",
    "exact_product",
    "exact_quotient",
    "exact_sum",
    "filter_failed",
    "filter_stats",
    "force_exact",
    "in_error_box",
    "mpq_array",
    "nearest_hit",
    "ray_box",
    "ray_sphere",
    "ray_triangle",
    "root_position",
    "side_of_plane",
    "side_of_sphere",
    "sqrt_enclosure",
    "to_float64",
    "transcendental_enclosed",
    "transform_point",
]
