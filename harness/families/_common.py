"""Shared pieces of the scene builders: units, aimed rays, scene parts, shared parameters."""

from __future__ import annotations

import math

import numpy as np

from robustray.precision import Precision

from ._exact import triangle_crossing
from ._rows import columns, norm3, sum3
from ._spec import RAYS_PARAM, Draw, Parameter

__all__ = [
    "D_CENTER",
    "D_CORNERS",
    "D_DIST",
    "D_PLACEMENT",
    "D_SCALE",
    "NO_FACES",
    "ONE_TRIANGLE",
    "P_AIM",
    "P_DIST",
    "P_FAR",
    "P_OFFSET",
    "P_PLACEMENT",
    "P_SCALE",
    "TAU",
    "aim_draws",
    "aimed_rays",
    "all_zero",
    "angle_to_plane",
    "bit_signs",
    "cast",
    "certify_triangles",
    "dot",
    "fold_barycentrics",
    "mean3",
    "mod_tau",
    "p_dist",
    "p_offset",
    "p_rays",
    "placed_triangle",
    "scene_parts",
    "translation",
    "unbounded",
    "unit",
    "vnorm",
]

TAU = 2.0 * math.pi
ONE_TRIANGLE = np.array([[0, 1, 2]], dtype=np.int32)
NO_FACES = np.zeros((0, 3), dtype=np.int32)


def scene_parts(vertices, faces, origins, directions, tmax, must_hit, meta, extras=None) -> dict:
    """What a scene builder returns: the fields of a :class:`~harness.families.CaseBatch`."""
    return {
        "vertices": vertices,
        "faces": faces,
        "origins": origins,
        "directions": directions,
        "tmax": tmax,
        "must_hit": must_hit,
        "meta": meta,
        "extras": {} if extras is None else extras,
    }


def unbounded(prec: Precision, s: int, r: int = 1) -> np.ndarray:
    """tmax = +inf for (s, r) rays."""
    return np.full((s, r), prec.infinity, prec.dtype)


def translation(draws: dict, params: dict) -> np.ndarray:
    """Per-scene translation: the far family's offset, else a random centre near the origin."""
    if "translation" in draws:
        return draws["translation"]
    return draws["center"] * (params["offset"] * draws["scale"])[:, None]


def unit(z: np.ndarray, phi: np.ndarray) -> np.ndarray:
    """Uniform sphere directions from z in [-1, 1] and phi in [0, 2 pi) (pbrt's sampler)."""
    r = np.sqrt(np.maximum(0.0, 1.0 - z * z))
    return np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=-1)


def bit_signs(bits: np.ndarray) -> np.ndarray:
    """Signs +-1.0 of the three axes from the bits of an int draw in 0..7 (bit a: axis a < 0)."""
    return 1.0 - 2.0 * ((bits[..., None] >> np.arange(3)) & 1)


def fold_barycentrics(b1: np.ndarray, b2: np.ndarray) -> np.ndarray:
    """Uniform points of the unit square folded onto the triangle: (..., 3) barycentrics."""
    flip = b1 + b2 > 1.0
    b1 = np.where(flip, 1.0 - b1, b1)
    b2 = np.where(flip, 1.0 - b2, b2)
    return np.stack([1.0 - b1 - b2, b1, b2], axis=-1)


def cast(prec: Precision, x: np.ndarray) -> np.ndarray:
    """``x`` rounded to the working dtype (the one rounding of the construction)."""
    with np.errstate(over="ignore"):
        return np.asarray(x).astype(prec.dtype)


def dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``np.sum(a * b, axis=-1)`` over a last axis of 3, bit for bit (:func:`sum3`)."""
    return sum3(*(x * y for x, y in zip(columns(a), columns(b), strict=True)))


def mod_tau(x: np.ndarray) -> np.ndarray:
    """``np.mod(x, TAU)`` bit for bit, without the slow fmod where -TAU < x < 2 TAU.

    numpy's float remainder is fmod(x, TAU) (exact), plus TAU when that is negative, and +0
    when it is zero. For -TAU < x < 0 fmod returns x, so the result is the rounded x + TAU;
    for 0 <= x < TAU it is x (+0 for -0: x + 0.0); for TAU <= x < 2 TAU it is x - TAU,
    which is exact (Sterbenz: TAU / 2 <= x <= 2 TAU), as fmod's is. Other values (and NaN)
    take np.mod itself.
    """
    with np.errstate(invalid="ignore"):
        out = x + np.where(x < 0, TAU, np.where(x >= TAU, -TAU, 0.0))  # x - TAU is x + -TAU
        other = ~((x > -TAU) & (x < 2 * TAU))
    if other.any():
        out[other] = np.mod(x[other], TAU)
    return out


def mean3(p: np.ndarray) -> np.ndarray:
    """``p.mean(axis=1)`` of float64 (S, 3, 3) triangles, bit for bit: sum3 of the rows / 3."""
    return sum3(p[:, 0], p[:, 1], p[:, 2]) / 3


def vnorm(v: np.ndarray) -> np.ndarray:
    """``np.linalg.norm(v, axis=-1)`` over a last axis of 3, bit for bit (:func:`norm3`)."""
    return norm3(*columns(v))


def all_zero(v: np.ndarray) -> np.ndarray:
    """``np.all(v == 0, axis=-1)`` over a last axis of 3."""
    return (v[..., 0] == 0) & (v[..., 1] == 0) & (v[..., 2] == 0)


def angle_to_plane(d: np.ndarray, n: np.ndarray) -> np.ndarray:
    """Angle (rad, float64) between direction d and the plane of normal n."""
    d = d.astype(np.float64)
    n = n.astype(np.float64)
    with np.errstate(all="ignore"):
        s = np.abs(dot(d, n)) / (vnorm(d) * vnorm(n))
    return np.arcsin(np.clip(s, 0.0, 1.0))


# ---- shared parameter and draw sets -------------------------------------------------------


def p_rays(default: int) -> Parameter:
    return Parameter(RAYS_PARAM, default, "rays per scene (R)", 1, 4096)


P_SCALE = [
    Parameter("scale_min", 1e-4, "smallest scene size (world units)", 1e-30, 1e30),
    Parameter(
        "scale_max", 1e4, "largest scene size (world units), log-uniform between", 1e-30, 1e30
    ),
]


_DIST_DOC = "ray-origin distance, relative to the scene size"


def p_dist(smallest: float, largest: float, lo: float, hi: float) -> list[Parameter]:
    """``distance_min`` and ``distance_max`` (defaults ``smallest``, ``largest``, each in
    [lo, hi]): the ray origins' distance, relative to the scene size."""
    return [
        Parameter(f"distance_{end}", default, f"{word} {_DIST_DOC}", lo, hi)
        for end, word, default in (("min", "smallest", smallest), ("max", "largest", largest))
    ]


def p_offset(default: float) -> Parameter:
    return Parameter(
        "offset", default, "scene centres lie within +-offset * scale of the origin", 0.0, 1e6
    )


P_DIST = p_dist(1e-1, 1e2, 1e-6, 1e6)
P_OFFSET = p_offset(4.0)

P_AIM = Parameter("aim_fraction", 0.75, "fraction of rays aimed at the triangle", 0.0, 1.0)
P_FAR = [
    Parameter("far_min", 1e3, "smallest distance of the scene from the origin", 1.0, 1e30),
    Parameter("far_max", 1e8, "largest distance of the scene from the origin", 1.0, 1e30),
]

D_SCALE = Draw("scale", "log", "scale_min", "scale_max", level="scene")
D_CENTER = Draw("center", "uniform", -1.0, 1.0, level="scene", shape=(3,))
# A scene's size and centre (the draws) and its size, ray distance and centre range (the
# parameters): where most scene families start.
D_PLACEMENT = (D_SCALE, D_CENTER)
P_PLACEMENT = [*P_SCALE, *P_DIST, P_OFFSET]
D_DIST = Draw("distance", "log", "distance_min", "distance_max")
#: A random triangle's corners, uniform in [-1, 1]^3 before :func:`placed_triangle` scales them.
D_CORNERS = Draw("corners", "uniform", -1.0, 1.0, level="scene", shape=(3, 3))


def placed_triangle(centre: np.ndarray, scale: np.ndarray, corners: np.ndarray) -> np.ndarray:
    """(S, 3, 3) vertices: each scene's ``corners`` (S, 3, 3) scaled by ``scale`` (S,) about
    ``centre`` (S, 3)."""
    return centre[:, None, :] + scale[:, None, None] * corners


def aim_draws() -> tuple[Draw, ...]:
    return (
        Draw("aim", "uniform", 0.0, 1.0),
        Draw("bary", "uniform", 0.0, 1.0, shape=(2,)),
        Draw("approach_z", "uniform", -1.0, 1.0),
        Draw("approach_phi", "uniform", 0.0, TAU),
        D_DIST,
        Draw("miss_target", "uniform", -1.5, 1.5, shape=(3,)),
    )


def aimed_rays(
    tri: np.ndarray, scale: np.ndarray, draws: dict, params: dict, prec: Precision
) -> dict:
    """Rays aimed at random barycentric points of one triangle per scene (or near it).

    ``tri``: (S, 3, 3) vertices already in the working dtype. A ray is aimed when
    ``aim < aim_fraction``; otherwise its target is a random point of the triangle's
    neighbourhood. The origin lies ``distance * scale`` away along a uniform direction and
    the direction is target - origin rounded to the working dtype, so the exact crossing is
    near, not at, the target: ``must_hit`` is decided exactly by
    :func:`~harness.families._exact.triangle_crossing`.
    """
    s, r = draws["aim"].shape
    p = tri.astype(np.float64)
    b = fold_barycentrics(draws["bary"][..., 0], draws["bary"][..., 1])  # (S, R, 3)
    hit_target = np.einsum("srk,skc->src", b, p)
    centre = mean3(p)[:, None, :]
    miss_target = centre + scale[:, None, None] * draws["miss_target"]
    aimed = draws["aim"] < params["aim_fraction"]
    target = np.where(aimed[..., None], hit_target, miss_target)
    w = unit(draws["approach_z"], draws["approach_phi"])
    length = draws["distance"] * scale[:, None]
    origins = cast(prec, target - length[..., None] * w)
    directions = cast(prec, target - origins.astype(np.float64))
    tmax = np.full((s, r), prec.infinity, dtype=prec.dtype)
    return {
        "origins": origins,
        "directions": directions,
        "tmax": tmax,
        "meta": {
            "aimed": aimed,
            "b1": b[..., 1],
            "b2": b[..., 2],
            "distance": length,
        },
    }


def certify_triangles(
    tri: np.ndarray,
    origins: np.ndarray,
    directions: np.ndarray,
    tmax: np.ndarray,
    known_miss: np.ndarray | None = None,
) -> np.ndarray:
    """Exact must_hit for one triangle per scene, (S, R) rays.

    ``known_miss`` (S, R), optional: rays the caller has proved not to cross (they are False
    without a call to the predicate).
    """
    s, r = tmax.shape
    p = np.repeat(tri, r, axis=0)
    o, d, t = origins.reshape(-1, 3), directions.reshape(-1, 3), tmax.reshape(-1)
    if known_miss is None:
        return triangle_crossing(p[:, 0], p[:, 1], p[:, 2], o, d, t).reshape(s, r)
    out = np.zeros(s * r, bool)
    todo = np.flatnonzero(~known_miss.reshape(-1))
    p = p[todo]
    out[todo] = triangle_crossing(p[:, 0], p[:, 1], p[:, 2], o[todo], d[todo], t[todo])
    return out.reshape(s, r)
