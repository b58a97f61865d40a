"""Sphere families: exact tangents, far spheres, pbrt-style random spheres."""

from __future__ import annotations

import numpy as np

from ._common import (
    D_PLACEMENT,
    NO_FACES,
    P_FAR,
    P_OFFSET,
    P_SCALE,
    TAU,
    all_zero,
    bit_signs,
    cast,
    p_rays,
    scene_parts,
    translation,
    unbounded,
    unit,
)
from ._exact import CROSSES, TANGENT, sphere_crossing
from ._lattice import cross_int, lattice_frame, lattice_world
from ._rows import cross_rows, frame_axis
from ._spec import Draw, Family, Parameter, parameters

__all__ = ["FAMILIES", "P_SPHERE_R", "sphere_random_build", "sphere_random_draws"]

P_SPHERE_R = [
    Parameter("radius_min", 1e-4, "smallest radius (pbrt: pExp(4))", 1e-30, 1e30),
    Parameter("radius_max", 1e4, "largest radius", 1e-30, 1e30),
    Parameter("origin_min", 1e-8, "smallest |origin coordinate| (pbrt: pExp(8))", 1e-30, 1e30),
    Parameter("origin_max", 1e8, "largest |origin coordinate|", 1e-30, 1e30),
]


# ---- spheres ---------------------------------------------------------------------------------


def sphere_tangent_draws(params):
    return (
        *D_PLACEMENT,
        Draw(
            "quadruple",
            "int",
            -params["quadruple_max"],
            params["quadruple_max"],
            level="scene",
            shape=(4,),
        ),
        Draw("spin", "int", -8, 8, level="scene", shape=(3,)),
        Draw("steps", "int", 1, 4, level="scene"),
        Draw("near", "uniform", 0.0, 1.0, level="scene"),
        Draw("shift", "int", 0, 1, level="scene"),
    )


def sphere_tangent_build(draws, params, prec):
    """A sphere and a ray tangent to it in exact arithmetic (discriminant exactly 0).

    (a, b, c) = (m^2 + n^2 - p^2 - q^2, 2(mq + np), 2(nq - mp)) has integer norm
    N = m^2 + n^2 + p^2 + q^2 (Euler's parametrisation of Pythagorean quadruples), so the
    tangent point T = centre + (a, b, c) lies on the sphere of radius N exactly. The
    direction d = (a, b, c) x w is exactly perpendicular to T - centre, and O = T - k d.
    A ``near_fraction`` of rays is shifted one lattice step along or against the normal's
    dominant axis, making the discriminant exactly positive or negative; the exact sign is
    recorded in meta ``discriminant_sign`` and must_hit is True only where it is positive.
    """
    s = draws["scale"].shape[0]
    q, t_int = lattice_frame(prec, draws["scale"], translation(draws, params))
    mnpq = draws["quadruple"].astype(np.int64)
    mnpq[np.all(mnpq == 0, axis=-1), 0] = 1
    m, n_, p_, q_ = (mnpq[:, i] for i in range(4))
    normal = np.stack(
        [m * m + n_ * n_ - p_ * p_ - q_ * q_, 2 * (m * q_ + n_ * p_), 2 * (n_ * q_ - m * p_)],
        axis=-1,
    )
    radius = m * m + n_ * n_ + p_ * p_ + q_ * q_
    spin = draws["spin"].astype(np.int64)
    d = cross_int(normal, spin)
    for k in range(3):
        bad = all_zero(d)
        if not bad.any():
            break
        spin = spin.copy()
        spin[bad, k] += 1
        d = cross_int(normal, spin)
    origin = normal - draws["steps"][:, None] * d
    near = draws["near"] < params["near_fraction"]
    dom = np.argmax(np.abs(normal), axis=-1)
    shift = np.where(near, 2 * draws["shift"] - 1, 0)
    origin[np.arange(s), dom] += shift
    centre = np.zeros((s, 1, 3), np.int64)
    world = lattice_world(prec, np.concatenate([centre, origin[:, None]], 1), q, t_int)
    directions = lattice_world(prec, d[:, None, :], q, np.zeros_like(t_int))
    rad = cast(prec, radius * q)
    # Unshifted rays are tangent by integer arithmetic: d = normal x spin is exactly
    # perpendicular to the normal (int64, no overflow at these sizes), |normal| = radius, and
    # origin = normal - k d, so in lattice units b = d.oc = -k |d|^2, |oc|^2 - r^2 = k^2 |d|^2
    # and the discriminant is k^2 |d|^4 - |d|^2 k^2 |d|^2 = 0. The world values are q times
    # the lattice values exactly (lattice_world checks every coordinate; the radius is
    # checked here), so the exact discriminant is q^4 * 0 = 0 and sphere_crossing would
    # return TANGENT for these rows; only the shifted rows (and any inexact radius) need it.
    tangent = ~near & (rad.astype(np.float64) == radius * q)
    sign = np.full(s, TANGENT, np.int8)
    rest = np.flatnonzero(~tangent)
    if rest.size:
        sign[rest] = sphere_crossing(world[rest, 0], rad[rest], world[rest, 1], directions[rest, 0])
    meta = {
        "discriminant_sign": sign[:, None].astype(np.int64),
        "near": near,
        "scale": q * radius,
        "quantum": q,
    }
    return scene_parts(
        world[:, :1],
        NO_FACES,
        world[:, 1:],
        directions,
        unbounded(prec, s),
        (sign == CROSSES)[:, None],
        meta,
        {"radius": rad},
    )


def sphere_random_draws(params):
    return (
        Draw("radius", "log", "radius_min", "radius_max", level="scene"),
        Draw("origin_magnitude", "log", "origin_min", "origin_max", shape=(3,)),
        Draw("origin_signs", "int", 0, 7),
        Draw("target", "uniform", -1.0, 1.0, shape=(3,)),
    )


def sphere_random_build(draws, params, prec):
    """pbrt-style random spheres (radius pExp) at the origin and rays from 3 x pExp origins.

    Like pbrt's TestReintersectConvex: the origin's coordinates are log-uniform with random
    signs, the target is uniform in the sphere's bounds; must_hit (a crossing at t > 0) is
    decided exactly.
    """
    s, r = draws["origin_signs"].shape
    rad = cast(prec, draws["radius"])
    sign = bit_signs(draws["origin_signs"])
    origins = cast(prec, sign * draws["origin_magnitude"])
    target = rad.astype(np.float64)[:, None, None] * draws["target"]
    directions = cast(prec, target - origins.astype(np.float64))
    return _sphere_scene(
        np.zeros((s, 3)), rad, origins, directions, prec, {"radius": draws["radius"]}
    )


def _sphere_scene(centre64, rad, origins, directions, prec, meta):
    s, r = origins.shape[:2]
    centre = cast(prec, centre64)
    c = np.repeat(centre, r, axis=0)
    sign = sphere_crossing(
        c, np.repeat(rad, r), origins.reshape(-1, 3), directions.reshape(-1, 3)
    ).reshape(s, r)
    meta = {**meta, "discriminant_sign": sign.astype(np.int64)}
    return scene_parts(
        centre[:, None, :],
        NO_FACES,
        origins,
        directions,
        unbounded(prec, s, r),
        sign == CROSSES,
        meta,
        {"radius": rad},
    )


def sphere_far_draws(params):
    return (
        Draw("radius", "log", "radius_min", "radius_max", level="scene"),
        Draw("far_distance", "log", "far_min", "far_max", level="scene"),
        Draw("far_z", "uniform", -1.0, 1.0, level="scene"),
        Draw("far_phi", "uniform", 0.0, TAU, level="scene"),
        Draw("impact", "uniform", 0.0, "impact_max"),
        Draw("impact_psi", "uniform", 0.0, TAU),
    )


def sphere_far_build(draws, params, prec):
    """A sphere seen from 1e3..1e8 away (pbrt-v3#265, #44), rays aimed near its rim.

    ``frame="object"``: the sphere at the origin and the ray origin far away (pbrt's
    object-space view); ``frame="world"``: the sphere far away and the ray origin at 0.
    The impact parameter (distance of the aim point from the centre, in radii) is drawn up to
    ``impact_max``; must_hit is decided exactly for the rounded ray.
    """
    s, r = draws["impact"].shape
    rad = cast(prec, draws["radius"])
    u = unit(draws["far_z"], draws["far_phi"])
    # the aim points' frame on coordinate rows: e1 = u, e2 at psi = 0 (cos 0 = 1 and sin 0 = 0
    # exactly), e3 = e1 x e2
    e1 = [np.ascontiguousarray(u[:, c]) for c in range(3)]
    e2 = frame_axis(e1, 1.0, 0.0)
    e3 = cross_rows(e1, e2)
    cos_psi, sin_psi = np.cos(draws["impact_psi"]), np.sin(draws["impact_psi"])
    reach = draws["impact"] * rad.astype(np.float64)[:, None]
    far = draws["far_distance"][:, None] * u
    if params["frame"] == "object":
        centre = np.zeros((s, 3))
        origins = np.broadcast_to(cast(prec, far)[:, None], (s, r, 3))
    else:
        centre = far
        origins = np.zeros((s, r, 3), prec.dtype)
    centre_r = cast(prec, centre).astype(np.float64)
    o_r = origins.astype(np.float64)
    directions = np.empty((s, r, 3), prec.dtype)
    for c in range(3):
        perp = cos_psi * e2[c][:, None] + sin_psi * e3[c][:, None]
        aim = centre_r[:, c, None] + reach * perp
        directions[..., c] = cast(prec, aim - o_r[..., c])
    origins = np.ascontiguousarray(origins)
    return _sphere_scene(
        centre,
        rad,
        origins,
        directions,
        prec,
        {
            "impact": draws["impact"],
            "far_distance": draws["far_distance"],
            "radius": draws["radius"],
        },
    )


#: The families this module declares (collected by harness.families.FAMILIES).
FAMILIES = (
    Family(
        "sphere_tangent",
        "rays tangent to a sphere in exact arithmetic (Pythagorean-quadruple "
        "lattice), some shifted one step to either side",
        "scene",
        parameters(
            P_SCALE,
            P_OFFSET,
            Parameter("quadruple_max", 12, "range of the quadruple parameters", 1, 40),
            Parameter(
                "near_fraction", 0.25, "rays shifted one lattice step off tangency", 0.0, 1.0
            ),
        ),
        sphere_tangent_draws,
        sphere_tangent_build,
    ),
    Family(
        "sphere_far",
        "a sphere 1e3..1e8 from the ray origin (pbrt-v3#44, #265), rays aimed near the rim",
        "scene",
        parameters(
            Parameter("radius_min", 1e-1, "smallest radius", 1e-30, 1e30),
            Parameter("radius_max", 1e1, "largest radius", 1e-30, 1e30),
            P_FAR,
            Parameter("impact_max", 1.1, "largest aim offset from the centre, in radii", 0.0, 10.0),
            Parameter(
                "frame",
                "object",
                "sphere at 0 and origin far ('object'), or sphere far and origin at 0 ('world')",
                choices=("object", "world"),
            ),
            p_rays(1),
        ),
        sphere_far_draws,
        sphere_far_build,
    ),
    Family(
        "sphere_random",
        "pbrt-style random spheres and rays (radius pExp(4), origins 3 x "
        "pExp(8) with signs, targets uniform in the bounds)",
        "scene",
        parameters(P_SPHERE_R, p_rays(1)),
        sphere_random_draws,
        sphere_random_build,
    ),
)
