"""Shared pieces of the transform and offset tests: exact rationals and pbrt's random draws."""

from __future__ import annotations

from gmpy2 import mpq

from robustray import FLOAT32, FLOAT64

PRECS = [FLOAT32, FLOAT64]


def q(x) -> mpq:
    """The exact rational value of a float."""
    return mpq(float(x))


def signed_exp(rng, shape, e: float):
    """pbrt's pExp(e) with a random sign, +-10^U(-e, e) elementwise (the signs drawn first)."""
    return rng.choice([-1, 1], shape) * 10.0 ** rng.uniform(-e, e, shape)
