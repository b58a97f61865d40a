"""Hostile targets that raise instead of answering: on one ray, on a pair of rays, on the scenes
they will not build, and on non-finite rays (allowed by a declared contract or not).

Each is mt32 (a correct float32 Moller-Trumbore) except where it raises, so that a raise is
the only thing wrong with it.
"""

from __future__ import annotations

import numpy as np

from harness.targets import load_target

_MT32 = load_target("mt32").factory

#: The origin x that ``raises_on_one_ray`` raises on (the ``poisoned`` family plants it).
POISON = np.float32(0.3125)


class _Mt32:
    def __init__(self, vertices, faces):
        self.inner = _MT32(vertices, faces)

    def intersect(self, origins, directions, tmax):
        self.check(origins, directions, tmax)
        return self.inner.intersect(origins, directions, tmax)

    def check(self, origins, directions, tmax):
        pass


class _OneRay(_Mt32):
    def check(self, origins, directions, tmax):
        if (origins[:, 0] == POISON).any():
            raise ValueError("planted: origin x == 0.3125 is not supported")


def raises_on_one_ray(vertices, faces):
    """Raises on any call holding a ray whose origin x is exactly :data:`POISON`."""
    return _OneRay(vertices, faces)


class _Pairs(_Mt32):
    def check(self, origins, directions, tmax):
        if origins.shape[0] > 2:
            raise ValueError("planted: at most two rays per call")


def raises_on_pairs(vertices, faces):
    """Raises on every call of more than two rays (the probe has two), answers them in
    pairs."""
    return _Pairs(vertices, faces)


def refuses_small_scenes(vertices, faces):
    """Refuses (raises while building) a scene whose first face has a doubled area below 1, as
    some libraries refuse tiny triangles; builds every other scene."""
    p0, p1, p2 = (vertices[faces[0, k]].astype(np.float64) for k in range(3))
    if np.linalg.norm(np.cross(p1 - p0, p2 - p0)) < 1.0:
        raise ValueError("planted: triangle too small to build")
    return _Mt32(vertices, faces)


class _NonFinite(_Mt32):
    def check(self, origins, directions, tmax):
        with np.errstate(all="ignore"):
            bad = ~np.isfinite(origins).all(1) | ~np.isfinite(directions).all(1)
            bad |= np.isnan(tmax) | (tmax == -np.inf) | (directions == 0).all(1)
        if bad.any():
            raise FloatingPointError("planted: non-finite ray")


def raises_on_nonfinite(vertices, faces):
    """Raises on any call holding a non-finite or zero-direction ray; no contract declared."""
    return _NonFinite(vertices, faces)


def may_raise_on_nonfinite(vertices, faces):
    """:func:`raises_on_nonfinite`, with the contract that allows it."""
    return _NonFinite(vertices, faces)


may_raise_on_nonfinite.contract = {"nonfinite": "may_raise"}
