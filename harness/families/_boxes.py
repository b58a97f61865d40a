"""Box families: lattice boxes and rays exactly through a face, edge or corner point
(``box_face``, ``box_edge``, ``box_corner``), and float boxes with rays that graze an edge or a
corner (``box_graze``).

``box_graze`` is the case the lattice boxes cannot make: a box with random float corners (not
on a lattice) and a ray aimed at a point of an edge or a corner, perturbed by a few ulps, whose
direction touches the closed box there from outside (mixed inward/outward signs on the bound
axes). The exact entry and exit distances then nearly coincide and are *not* exact in floating
point, so a slab test needs pbrt's ``1 + 2 gamma(3)`` far-distance factor (pbrt-v4
``Bounds3::IntersectP``); the lattice families make every slab distance exact and cannot
see it.
"""

from __future__ import annotations

import numpy as np

from robustray.precision import Precision

from ._common import (
    D_PLACEMENT,
    P_PLACEMENT,
    TAU,
    all_zero,
    bit_signs,
    cast,
    scene_parts,
    translation,
    unbounded,
    unit,
    vnorm,
)
from ._lattice import E_BITS, lattice_frame, lattice_ray_draws, lattice_world, ray_vector, round_int
from ._spec import Draw, Family, Parameter, parameters

__all__ = ["BOX_FACES", "CORNER_BITS", "FAMILIES", "GRAZE_BOX_FACES", "nth_bound_axis"]

P_BOX = [
    Parameter(
        "in_plane_fraction", 0.25, "rays lying in a bound face's plane (+-0 component)", 0.0, 1.0
    ),
    Parameter("axis_fraction", 0.25, "rays with only the bound-axis components nonzero", 0.0, 1.0),
]

# ---- boxes -----------------------------------------------------------------------------------

# Corner i of a box has coordinate max on axis a iff bit a of i is set: vertices[:, 0] is
# pMin and vertices[:, 7] is pMax. Faces wind outward: each digit triple is one triangle's
# corners, two per face of the box (-x, +x, -y, +y, -z, +z).
BOX_FACES = np.array(
    [[int(c) for c in tri] for tri in "046 062 137 175 015 054 267 273 023 031 457 476".split()],
    dtype=np.int32,
)
CORNER_BITS = (np.arange(8)[:, None] >> np.arange(3)) & 1  # (8, 3)
# flat indices of corner coordinates in a (lo, hi) pair of 3-vectors laid out as 6 values
_CORNER_TAKE = (3 * CORNER_BITS + np.arange(3)).ravel()


def nth_bound_axis(first: np.ndarray, j: np.ndarray, n_bound: int) -> np.ndarray:
    """The j-th smallest of the bound axes {first + i mod 3 : i < n_bound}, per scene.

    (What ``np.argsort(~bound, kind="stable")[j]`` gives, without sorting S short rows.)
    """
    if n_bound == 1:
        return first.astype(np.int64)
    if n_bound == 3:
        return j.astype(np.int64)
    # two bound axes: {first, first + 1}, or {0, 2} when first is 2
    low = np.where(first == 2, 0, first)
    high = np.where(first == 2, 2, first + 1)
    return np.where(j == 0, low, high).astype(np.int64)


def box_draws(params):
    return (
        *D_PLACEMENT,
        Draw("half_extent", "uniform", 0.25, 1.0, level="scene", shape=(3,)),
        Draw("feature_axis", "int", 0, 2, level="scene"),
        Draw("sides", "int", 0, 7, level="scene"),
        Draw("face_uv", "uniform", 0.0, 1.0, level="scene", shape=(3,)),
        *lattice_ray_draws(),
        Draw("in_plane", "uniform", 0.0, 1.0, level="scene"),
        Draw("in_plane_axis", "int", 0, 2, level="scene"),
        Draw("zero_sign", "int", 0, 7, level="scene"),
        Draw("axis_only", "uniform", 0.0, 1.0, level="scene"),
    )


def _box_build(draws, params, prec, n_bound: int):
    """A box and a ray through an exact point of a face (1 bound axis), edge (2) or corner (3).

    On the lattice, the point P has its bound coordinates equal to the box's and the others
    strictly inside; d = P - O exactly, so the ray touches the closed box at t = 1 and
    ``must_hit`` is True. The direction points into the box on the bound axes, except that
    with probability ``in_plane_fraction`` one bound component is +0 or -0: the ray then lies
    in that face's plane (pbrt's 0 * inf = NaN slab cases). With ``axis_fraction`` the
    other components are zeroed as well (axis-aligned rays).
    """
    s = draws["scale"].shape[0]
    q, t_int = lattice_frame(prec, draws["scale"], translation(draws, params))
    g = 2.0**E_BITS
    h = np.maximum(round_int(draws["half_extent"] * g), 2)
    lo, hi = -h, h
    first = draws["feature_axis"]
    bound = np.zeros((s, 3), bool)
    for i in range(n_bound):
        bound[np.arange(s), (first + i) % 3] = True
    side_max = ((draws["sides"][:, None] >> np.arange(3)) & 1).astype(bool)
    interior = lo + 1 + round_int(draws["face_uv"] * (hi - lo - 2))
    p = np.where(bound, np.where(side_max, hi, lo), interior)
    d, _ = ray_vector(draws, "ray_z", "ray_phi", "distance")
    inward = np.where(side_max, -1, 1)
    d = np.where(bound, inward * np.maximum(np.abs(d), 1), d)
    axis_only = draws["axis_only"] < params["axis_fraction"]
    d = np.where(axis_only[:, None] & ~bound, 0, d)
    in_plane = draws["in_plane"] < params["in_plane_fraction"]
    plane_axis = nth_bound_axis(first, draws["in_plane_axis"] % n_bound, n_bound)
    zero_it = in_plane[:, None] & (np.arange(3) == plane_axis[:, None])
    d = np.where(zero_it, 0, d)
    empty = all_zero(d)
    d[empty, (plane_axis[empty] + 1) % 3] = 1
    # the 8 corners only take the lo or hi coordinate on each axis: convert (and check)
    # lo, hi and the origin, then gather the corners from the converted values
    world = lattice_world(prec, np.stack([lo, hi, p - d], axis=1), q, t_int)
    corners = np.take(world.reshape(s, 9), _CORNER_TAKE, axis=1).reshape(s, 8, 3)
    directions = lattice_world(prec, d[:, None, :], q, np.zeros_like(t_int))
    zsign = bit_signs(draws["zero_sign"])
    directions = np.where(
        directions == 0, np.copysign(0.0, zsign)[:, None].astype(prec.dtype), directions
    ).astype(prec.dtype)
    meta = {
        "in_plane": in_plane,
        "plane_axis": plane_axis,
        "axis_only": axis_only,
        "distance": (vnorm(d.astype(np.float64)) * q)[:, None],
        "scale": q * g,
        "quantum": q,
    }
    return scene_parts(
        corners,
        BOX_FACES,
        world[:, 2:],
        directions,
        unbounded(prec, s),
        np.ones((s, 1), bool),
        meta,
    )


def box_builder(n_bound: int):
    def build(draws, params, prec: Precision):
        return _box_build(draws, params, prec, n_bound)

    build.__doc__ = _box_build.__doc__
    return build


# ---- box_graze ------------------------------------------------------------------------------

# box_graze's corners carry the lattice faces mirrored in x <-> z, so they wind inward; its
# property (box.conservative) reads corners 0 and 7 only.
_MIRROR_XZ = CORNER_BITS[:, ::-1] @ (1 << np.arange(3))
GRAZE_BOX_FACES = _MIRROR_XZ[BOX_FACES].astype(np.int32)


def box_graze_draws(params):
    return (
        *D_PLACEMENT,
        Draw("half_extent", "uniform", 0.1, 1.0, level="scene", shape=(3,)),
        Draw("corner_u", "uniform", 0.0, 1.0, level="scene"),
        Draw("first_axis", "int", 0, 2, level="scene"),
        Draw("sides", "int", 0, 7, level="scene"),
        Draw("face_uv", "uniform", 0.0, 1.0, level="scene", shape=(3,)),
        Draw("ulps", "int", "ulps_min", "ulps_max", level="scene", shape=(3,)),
        Draw("ray_z", "uniform", -1.0, 1.0, level="scene"),
        Draw("ray_phi", "uniform", 0.0, TAU, level="scene"),
        Draw("inward", "int", 1, 6, level="scene"),
        Draw("distance", "log", "distance_min", "distance_max", level="scene"),
    )


def _step_ulps(x: np.ndarray, k: np.ndarray, prec: Precision) -> np.ndarray:
    """x moved k ulps (k > 0 up, k < 0 down), one nextafter at a time (|k| is small)."""
    x = x.copy()
    up, down = prec.type(np.inf), prec.type(-np.inf)
    for _ in range(int(np.abs(k).max(initial=0))):
        x = np.where(k > 0, np.nextafter(x, up), np.where(k < 0, np.nextafter(x, down), x))
        k = k - np.sign(k)
    return x.astype(prec.dtype)


def box_graze_build(draws, params, prec):
    """A float box (centre ``offset * scale * U``, half extents ``scale * U[0.1, 1]``, each
    corner rounded once) and a ray through P: P's bound coordinates (2 for an edge, 3 for a
    corner, ``corner_fraction``) are the box's, each moved ``ulps`` steps (U{ulps_min..max}),
    the others interior. On the bound axes the direction points inward on some axes and
    outward on the others (never all one way), so the exact ray touches or barely misses the
    closed box at P: entry and exit distances nearly coincide. The origin is
    ``distance * scale`` back along the direction; the direction is ``P - O`` rounded.
    ``must_hit`` is not claimed (False): the oracle decides each case.
    """
    s = draws["scale"].shape[0]
    sc = draws["scale"]
    centre = params["offset"] * sc[:, None] * draws["center"]
    half = sc[:, None] * draws["half_extent"]
    lo = cast(prec, centre - half)
    hi = cast(prec, centre + half)
    n_bound = np.where(draws["corner_u"] < params["corner_fraction"], 3, 2)
    bound = np.zeros((s, 3), bool)
    for i in range(3):
        bound[np.arange(s), (draws["first_axis"] + i) % 3] = i < n_bound
    side_max = ((draws["sides"][:, None] >> np.arange(3)) & 1).astype(bool)
    lo64, hi64 = lo.astype(np.float64), hi.astype(np.float64)
    interior = lo64 + (0.05 + 0.9 * draws["face_uv"]) * (hi64 - lo64)
    face = np.where(side_max, hi, lo)
    p_bound = _step_ulps(face, draws["ulps"], prec)
    p = np.where(bound, p_bound, cast(prec, interior)).astype(prec.dtype)
    w = unit(draws["ray_z"], draws["ray_phi"])
    # Inward on a bound axis means toward the box's inside: -1 at the max face, +1 at min.
    inward_sign = np.where(side_max, -1.0, 1.0)
    # Bit i of `inward` picks inward (1) or outward (0) for the i-th bound axis; 1..6 never
    # sets all three bits or none, and for an edge (two bound axes) bits 0 and 1 are forced
    # to differ below.
    rank = np.cumsum(bound, axis=1) - 1
    bits = (draws["inward"][:, None] >> np.clip(rank, 0, 2)) & 1
    edge = n_bound == 2
    first = np.argmax(bound, axis=1)
    first_bit = bits[np.arange(s), first]
    bits = np.where(edge[:, None] & bound & (rank == 1), 1 - first_bit[:, None], bits)
    mag = np.maximum(np.abs(w), 0.05)
    w = np.where(bound, np.where(bits == 1, inward_sign, -inward_sign) * mag, w)
    w = w / vnorm(w)[:, None]
    length = draws["distance"] * sc
    p64 = p.astype(np.float64)
    origins = cast(prec, p64 - length[:, None] * w)
    directions = cast(prec, p64 - origins.astype(np.float64))
    corners = np.where(CORNER_BITS[None] == 1, hi[:, None, :], lo[:, None, :]).astype(prec.dtype)
    meta = {"n_bound": n_bound, "ulps": draws["ulps"], "distance": length[:, None], "scale": sc}
    return scene_parts(
        corners,
        GRAZE_BOX_FACES,
        origins[:, None, :],
        directions[:, None, :],
        unbounded(prec, s),
        np.zeros((s, 1), bool),
        meta,
    )


#: The families this module declares (collected by harness.families.FAMILIES).
FAMILIES = (
    *[
        Family(
            f"box_{feat}",
            f"a box and a ray exactly through a point of a {feat} (from "
            "outside, or in a face plane with a +-0 component)",
            "scene",
            parameters(P_PLACEMENT, P_BOX),
            box_draws,
            box_builder(nb),
        )
        for feat, nb in (("face", 1), ("edge", 2), ("corner", 3))
    ],
    Family(
        "box_graze",
        "float (off-lattice) boxes and rays touching an edge or corner from outside, "
        "aim point moved a few ulps: slab distances inexact and nearly equal",
        "scene",
        parameters(
            Parameter("scale_min", 1e-3, "smallest box size", 1e-30, 1e30),
            Parameter("scale_max", 1e3, "largest box size", 1e-30, 1e30),
            Parameter("offset", 4.0, "box centres within +-offset * scale of the origin", 0.0, 1e6),
            Parameter("distance_min", 0.5, "smallest origin distance / box size", 1e-6, 1e6),
            Parameter("distance_max", 1e2, "largest origin distance / box size", 1e-6, 1e6),
            Parameter("corner_fraction", 0.5, "rays at a corner (else an edge)", 0.0, 1.0),
            Parameter(
                "ulps_min", -2, "smallest ulp step of the aim point's bound coordinates", -64, 64
            ),
            Parameter("ulps_max", 2, "largest ulp step", -64, 64),
        ),
        box_graze_draws,
        box_graze_build,
    ),
)
