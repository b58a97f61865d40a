"""Public hypothesis strategies for rays, primitives and every case family.

Raw-geometry strategies build values that are exactly representable in the working
precision (``st.floats(width=32)`` for float32), so what hypothesis shrinks is what the
kernel sees. Family strategies draw the family's readable parameters (barycentrics, angle
to the surface, distance, scale) and build a single-case batch, so a failure shrinks to a
readable case. Use them directly with ``@given``::

    from hypothesis import given
    from harness import strategies as rs
    from robustray import FLOAT32

    @given(rs.grazing_rays(FLOAT32, theta_min=1e-9))
    def test_grazing_hits(batch):
        assert batch.must_hit.all()          # the construction guarantees a crossing

    @given(rs.rays(FLOAT32), rs.triangles(FLOAT32))
    def test_no_crash(ray, tri):
        origin, direction = ray              # (3,) float32 arrays, direction nonzero

    @given(rs.interval_values(FLOAT32))
    def test_pick_inside(iv):
        low, high, pick = iv                 # float32 scalars with low <= pick <= high
        assert low <= pick <= high
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
from hypothesis import strategies as st

from harness.families import get
from robustray.errors import InvalidArgument
from robustray.precision import FLOAT32, Precision

__all__ = [
    "boxes",
    "edge_rays",
    "family_cases",
    "floats",
    "grazing_rays",
    "interval_values",
    "rays",
    "spheres",
    "triangles",
    "vectors",
    "vertex_rays",
]


def _prec(prec: object) -> Precision:
    if prec is None:
        return FLOAT32
    if not isinstance(prec, Precision):
        raise InvalidArgument(f"prec={prec!r} must be robustray.FLOAT32 or FLOAT64")
    return prec


def _inward(prec: Precision, lo: float, hi: float) -> tuple[float, float]:
    """[lo, hi] shrunk to the nearest values representable in ``prec`` (st.floats needs it)."""
    a, b = prec.type(lo), prec.type(hi)
    if a < lo:
        a = np.nextafter(a, prec.type(np.inf))
    if b > hi:
        b = np.nextafter(b, prec.type(-np.inf))
    return float(a), float(b)


def floats(prec: Precision | None = None, min_magnitude: float = 1e-8, max_magnitude: float = 1e8):
    """Finite values of the working precision with |x| = 0 or in [min, max] magnitude.

    Both signs; exactly representable (drawn at the format's width).
    """
    prec = _prec(prec)
    if not 0 < min_magnitude <= max_magnitude:
        raise InvalidArgument(
            f"min_magnitude={min_magnitude!r}, max_magnitude={max_magnitude!r}: need "
            "0 < min_magnitude <= max_magnitude"
        )
    lo, hi = _inward(prec, min_magnitude, max_magnitude)
    pos = st.floats(min_value=lo, max_value=hi, width=prec.bits, allow_subnormal=False)
    return st.one_of(st.just(0.0), pos, pos.map(lambda x: -x)).map(prec.type)


def vectors(
    prec: Precision | None = None,
    min_magnitude: float = 1e-8,
    max_magnitude: float = 1e8,
    nonzero: bool = False,
):
    """(3,) arrays of :func:`floats`; ``nonzero`` excludes the zero vector."""
    prec = _prec(prec)
    v = st.tuples(*[floats(prec, min_magnitude, max_magnitude)] * 3).map(
        lambda t: np.array(t, dtype=prec.dtype)
    )
    return v.filter(lambda a: np.any(a != 0)) if nonzero else v


def rays(prec: Precision | None = None, min_magnitude: float = 1e-8, max_magnitude: float = 1e8):
    """(origin, direction) pairs of (3,) arrays; the direction is nonzero."""
    prec = _prec(prec)
    return st.tuples(
        vectors(prec, min_magnitude, max_magnitude),
        vectors(prec, min_magnitude, max_magnitude, nonzero=True),
    )


def triangles(
    prec: Precision | None = None, min_magnitude: float = 1e-8, max_magnitude: float = 1e8
):
    """(3, 3) vertex arrays (possibly degenerate: filter with the oracle if that matters)."""
    prec = _prec(prec)
    return st.tuples(*[vectors(prec, min_magnitude, max_magnitude)] * 3).map(
        lambda t: np.stack(t).astype(prec.dtype)
    )


def boxes(prec: Precision | None = None, min_magnitude: float = 1e-8, max_magnitude: float = 1e8):
    """(2, 3) arrays [pMin, pMax] with pMin <= pMax componentwise (flat boxes included)."""
    prec = _prec(prec)
    return st.tuples(
        vectors(prec, min_magnitude, max_magnitude), vectors(prec, min_magnitude, max_magnitude)
    ).map(lambda t: np.stack([np.minimum(*t), np.maximum(*t)]).astype(prec.dtype))


def spheres(
    prec: Precision | None = None,
    min_radius: float = 1e-4,
    max_radius: float = 1e4,
    max_center: float = 1e8,
):
    """(center (3,), radius scalar) with radius > 0 in [min_radius, max_radius]."""
    prec = _prec(prec)
    lo, hi = _inward(prec, min_radius, max_radius)
    radius = st.floats(min_value=lo, max_value=hi, width=prec.bits, allow_subnormal=False).map(
        prec.type
    )
    return st.tuples(vectors(prec, 1e-8, max_center), radius)


def family_cases(name: str, params: Mapping[str, Any] | None = None, prec: Precision | None = None):
    """Single-case batches of family ``name`` (see ``harness.families.FAMILIES``).

    Scene families give a :class:`~harness.families.CaseBatch` with S = R = 1, operand
    families an :class:`~harness.families.OperandBatch` with N = 1.
    """
    return get(name).strategy(params, _prec(prec))


def grazing_rays(
    prec: Precision | None = None, theta_min: float = 1e-12, theta_max: float = 1e-1, **params: Any
):
    """Grazing-family cases: angle to the surface log-uniform in [theta_min, theta_max]."""
    return family_cases("grazing", {"theta_min": theta_min, "theta_max": theta_max, **params}, prec)


def edge_rays(prec: Precision | None = None, **params: Any):
    """Edge-family cases: a ray exactly through a point of an edge shared by two triangles."""
    return family_cases("edge", params, prec)


def vertex_rays(prec: Precision | None = None, fan_size: int = 6, **params: Any):
    """Vertex-family cases: a ray exactly through a vertex its fan surrounds."""
    return family_cases("vertex", {"fan_size": fan_size, **params}, prec)


def interval_values(prec: Precision | None = None, mix: str = "mixed"):
    """(low, high, pick) scalars: an interval like pbrt's getFloat and an exact pick in it."""
    return family_cases("interval_operands", {"arity": 1, "mix": mix}, prec).map(
        lambda b: (b.arrays["low"][0, 0], b.arrays["high"][0, 0], b.arrays["pick"][0, 0])
    )
