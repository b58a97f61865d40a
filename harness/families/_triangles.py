"""Triangle families: random, tiny, sliver, grazing and axis-aligned rays at one triangle."""

from __future__ import annotations

import numpy as np

from ._common import (
    D_CORNERS,
    D_DIST,
    D_PLACEMENT,
    ONE_TRIANGLE,
    P_AIM,
    P_DIST,
    P_PLACEMENT,
    TAU,
    aim_draws,
    aimed_rays,
    bit_signs,
    cast,
    certify_triangles,
    fold_barycentrics,
    mean3,
    p_rays,
    placed_triangle,
    scene_parts,
    translation,
    unbounded,
    unit,
    vnorm,
)
from ._rows import frame_axis
from ._spec import Draw, Family, Parameter, parameters

__all__ = [
    "CAP",
    "FAMILIES",
    "NEEDLE",
    "P_THETA",
    "grazing_build",
    "grazing_draws",
    "random_build",
    "random_draws",
]

P_THETA = [
    Parameter("theta_min", 1e-12, "smallest angle to the surface (rad)", 1e-15, 1.0),
    Parameter("theta_max", 1e-1, "largest angle to the surface (rad), log-uniform", 1e-15, 1.5),
    Parameter("margin", 0.05, "smallest barycentric of the design crossing point", 0.0, 0.3),
]


# ---- random, tiny, sliver -------------------------------------------------------------------

#: The ``shape`` of a sliver (meta ``shape``).
CAP, NEEDLE = 0, 1


def random_draws(params):
    return (
        *D_PLACEMENT,
        D_CORNERS,
        *aim_draws(),
    )


def _triangle_scene(tri64, scale, draws, params, prec, meta_extra=None):
    tri = cast(prec, tri64)
    rays = aimed_rays(tri, scale, draws, params, prec)
    must = certify_triangles(tri, rays["origins"], rays["directions"], rays["tmax"])
    meta = {"scale": scale, **rays["meta"], **(meta_extra or {})}
    return scene_parts(
        tri, ONE_TRIANGLE, rays["origins"], rays["directions"], rays["tmax"], must, meta
    )


def random_build(draws, params, prec):
    scale = draws["scale"]
    tri = placed_triangle(translation(draws, params), scale, draws["corners"])
    return _triangle_scene(tri, scale, draws, params, prec)


def tiny_draws(params):
    return (
        Draw("position", "log", "position_min", "position_max", level="scene"),
        Draw("position_z", "uniform", -1.0, 1.0, level="scene"),
        Draw("position_phi", "uniform", 0.0, TAU, level="scene"),
        Draw("relative_size", "log", "relative_min", "relative_max", level="scene"),
        D_CORNERS,
        *aim_draws(),
    )


def tiny_build(draws, params, prec):
    centre = draws["position"][:, None] * unit(draws["position_z"], draws["position_phi"])
    scale = draws["position"] * draws["relative_size"]
    tri = placed_triangle(centre, scale, draws["corners"])
    return _triangle_scene(
        tri,
        scale,
        draws,
        params,
        prec,
        {"relative_size": draws["relative_size"], "position": draws["position"]},
    )


def _frame(z, phi, psi):
    """A random orthonormal frame (e1, e2) per scene from three angles, as (S, 3) arrays."""
    e1 = unit(z, phi)
    e2 = frame_axis([np.ascontiguousarray(e1[:, c]) for c in range(3)], np.cos(psi), np.sin(psi))
    return e1, np.stack(e2, axis=-1)


def sliver_draws(params):
    return (
        *D_PLACEMENT,
        Draw("aspect", "log", "aspect_min", "aspect_max", level="scene"),
        Draw("shape", "int", CAP, NEEDLE, level="scene"),
        Draw("apex_position", "uniform", 0.0, 1.0, level="scene"),
        Draw("frame_z", "uniform", -1.0, 1.0, level="scene"),
        Draw("frame_phi", "uniform", 0.0, TAU, level="scene"),
        Draw("frame_psi", "uniform", 0.0, TAU, level="scene"),
        *aim_draws(),
    )


def sliver_build(draws, params, prec):
    """Caps (apex close to the long base) and needles (two vertices close together)."""
    scale = draws["scale"]
    c = translation(draws, params)
    e1, e2 = _frame(draws["frame_z"], draws["frame_phi"], draws["frame_psi"])
    ls = scale[:, None]
    h = (draws["aspect"] * scale)[:, None]
    s = draws["apex_position"][:, None]
    cap = np.stack([c - 0.5 * ls * e1, c + 0.5 * ls * e1, c + (s - 0.5) * ls * e1 + h * e2], 1)
    needle = np.stack([c - 0.5 * ls * e1, c + 0.5 * ls * e1, c + 0.5 * ls * e1 + h * e2], 1)
    tri = np.where((draws["shape"] == CAP)[:, None, None], cap, needle)
    out = _triangle_scene(
        tri, scale, draws, params, prec, {"aspect": draws["aspect"], "shape": draws["shape"]}
    )
    v = out["vertices"].astype(np.float64)
    edges = vnorm(v - np.roll(v, 1, axis=1))
    area2 = vnorm(np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0]))
    with np.errstate(all="ignore"):
        out["meta"]["aspect_actual"] = area2 / np.max(edges, axis=-1) ** 2
    return out


# ---- grazing --------------------------------------------------------------------------------


def grazing_draws(params):
    return (
        *D_PLACEMENT,
        Draw("theta", "log", "theta_min", "theta_max"),
        Draw("phi", "uniform", 0.0, TAU),
        D_DIST,
        Draw("axis", "int", 0, 2, level="scene"),
        Draw("side", "int", 0, 1),
        Draw("bary", "uniform", 0.0, 1.0, shape=(2,)),
        Draw("alpha", "uniform", 0.0, TAU),
        Draw("jitter", "uniform", -0.5, 0.5, shape=(2,)),
        Draw("radii", "uniform", 0.5, 1.0, shape=(3,)),
    )


def grazing_build(draws, params, prec):
    """A ray at angle theta to a triangle in an axis plane, crossing it at an interior point.

    The plane is x_axis = 0 exactly, so the direction's normal component can be as small as
    tan(theta) |d_plane| with theta down to 1e-12 (a general plane could not be represented
    that finely). The exact crossing of the rounded ray is computed, and the triangle is
    built around it with the drawn barycentrics (at least ``margin`` each); ``must_hit`` is
    then decided exactly. The far family translates within the plane only, keeping it exact.
    """
    s = draws["scale"].shape[0]
    scale = draws["scale"]
    axis = draws["axis"]
    th, ph = draws["theta"][:, 0], draws["phi"][:, 0]
    sigma = np.where(draws["side"][:, 0] == 0, 1.0, -1.0)
    # local frame: x, y in the plane, z along the normal; world index of local axis i
    perm = np.stack([(axis + 1) % 3, (axis + 2) % 3, axis], axis=-1)  # (S, 3)
    centre = translation(draws, params)
    centre_local = np.take_along_axis(centre, perm, axis=-1)
    if "translation" in draws:
        # far: keep the whole distance but move it into the plane, which stays x_axis = 0
        reach = vnorm(centre)
        inplane = np.linalg.norm(centre_local[:, :2], axis=-1)
        flat = inplane < 1e-3 * reach
        centre_local[flat, 0] = reach[flat]
        inplane = np.where(flat, reach, inplane)
        centre_local[:, :2] *= (reach / inplane)[:, None]
    dxy = cast(prec, np.stack([np.cos(ph), np.sin(ph)], -1)).astype(np.float64)
    nxy = np.linalg.norm(dxy, axis=-1)
    dz = cast(prec, -sigma * np.tan(th) * nxy).astype(np.float64)
    length = draws["distance"][:, 0] * scale
    oxy = cast(prec, centre_local[:, :2] - length[:, None] * dxy / nxy[:, None]).astype(np.float64)
    oz = cast(prec, sigma * length * np.tan(th)).astype(np.float64)
    t_star = -oz / dz
    x = oxy + t_star[:, None] * dxy
    b = fold_barycentrics(draws["bary"][:, 0, 0], draws["bary"][:, 0, 1])
    m = params["margin"]
    b = m + (1.0 - 3.0 * m) * b
    ang = draws["alpha"][:, 0, None] + TAU * np.arange(3) / 3.0
    ang = ang + np.concatenate([np.zeros((s, 1)), draws["jitter"][:, 0]], axis=-1)
    u = (draws["radii"][:, 0] * scale[:, None])[..., None] * np.stack(
        [np.cos(ang), np.sin(ang)], -1
    )
    u = u - np.einsum("sk,skc->sc", b, u)[:, None, :]
    vxy = cast(prec, x[:, None, :] + u)
    local_v = np.concatenate([vxy, np.zeros((s, 3, 1), prec.dtype)], axis=-1)
    local_o = cast(prec, np.concatenate([oxy, oz[:, None]], -1))
    local_d = cast(prec, np.concatenate([dxy, dz[:, None]], -1))
    inv = np.argsort(perm, axis=-1)
    verts = np.take_along_axis(local_v, inv[:, None, :], axis=-1)
    origins = np.take_along_axis(local_o, inv, axis=-1)[:, None, :]
    directions = np.take_along_axis(local_d, inv, axis=-1)[:, None, :]
    tmax = unbounded(prec, s)
    must = certify_triangles(verts, origins, directions, tmax)
    actual = np.arctan2(np.abs(dz), nxy)
    meta = {
        "theta": th[:, None],
        "theta_actual": actual[:, None],
        "scale": scale,
        "b0": b[:, 0:1],
        "b1": b[:, 1:2],
        "b2": b[:, 2:3],
        "distance": length[:, None],
        "axis": axis,
        "offset": vnorm(origins[:, 0].astype(np.float64)),
    }
    return scene_parts(verts, ONE_TRIANGLE, origins, directions, tmax, must, meta)


# ---- axis ------------------------------------------------------------------------------------


def axis_draws(params):
    return (
        *random_draws(params),
        Draw("nonzero_axes", "int", 1, 2),
        Draw("primary_axis", "int", 0, 2),
        Draw("second_axis", "int", 1, 2),
        Draw("signs", "int", 0, 7),
        Draw("zero_signs", "int", 0, 7),
        Draw("magnitude", "log", 1e-2, 1e2, shape=(2,)),
        Draw("parallel", "uniform", 0.0, 1.0),
    )


def axis_build(draws, params, prec):
    """Axis-aligned directions (one or two nonzero components) with +0/-0 in the others.

    Origins are target - distance * d, so zero components of d leave the origin's coordinate
    equal to the target's. A ``parallel_fraction`` of rays gets a triangle whose vertices all
    share the origin's coordinate on a zero axis of d: the ray lies in the triangle's plane
    (pbrt's 0/0 cases), and must_hit is False there.
    """
    scale = draws["scale"]
    tri64 = placed_triangle(translation(draws, params), scale, draws["corners"])
    s, r = draws["aim"].shape
    k1 = draws["primary_axis"]
    k2 = (k1 + draws["second_axis"]) % 3
    onehot = np.eye(3)
    mask1 = onehot[k1]
    mask2 = onehot[k2] * (draws["nonzero_axes"] == 2)[..., None]
    sign = bit_signs(draws["signs"])
    zsign = bit_signs(draws["zero_signs"])
    mag = mask1 * draws["magnitude"][..., :1] + mask2 * draws["magnitude"][..., 1:]
    nonzero = (mask1 + mask2) > 0
    d64 = np.where(nonzero, sign * mag, np.copysign(0.0, zsign))
    directions = cast(prec, d64)
    tri = cast(prec, tri64)
    p = tri.astype(np.float64)
    b = fold_barycentrics(draws["bary"][..., 0], draws["bary"][..., 1])
    target = np.einsum("srk,skc->src", b, p)
    aimed = draws["aim"] < params["aim_fraction"]
    miss = mean3(p)[:, None, :] + scale[:, None, None] * draws["miss_target"]
    target = np.where(aimed[..., None], target, miss)
    length = draws["distance"] * scale[:, None]
    d64 = directions.astype(np.float64)
    unit_d = d64 / vnorm(d64)[..., None]
    origins = cast(prec, target - length[..., None] * unit_d)
    # parallel cases: the triangle takes the origin's coordinate on the first zero axis of d
    parallel = draws["parallel"][:, 0] < params["parallel_fraction"]
    zero_axis = np.argmin(nonzero[:, 0], axis=-1)
    rows = np.flatnonzero(parallel)
    tri = tri.copy()
    tri[rows, :, zero_axis[rows]] = origins[rows, 0, zero_axis[rows]][:, None]
    tmax = unbounded(prec, s, r)
    # Ray 0 of a parallel scene lies in its triangle's plane: d is +-0 on the zero axis and
    # the vertices were given the origin's coordinate there, so a, b, c = p - o and d all lie
    # in the plane normal to that axis, every triple product d.(b x c) is exactly 0, and the
    # strict-sign test of triangle_crossing_exact says no crossing.
    in_plane = np.zeros((s, r), bool)
    in_plane[rows, 0] = True
    must = certify_triangles(tri, origins, directions, tmax, known_miss=in_plane)
    meta = {
        "scale": scale,
        "aimed": aimed,
        "nonzero_axes": draws["nonzero_axes"],
        "parallel": parallel,
        "distance": length,
    }
    return scene_parts(tri, ONE_TRIANGLE, origins, directions, tmax, must, meta)


#: The families this module declares (collected by harness.families.FAMILIES).
FAMILIES = (
    Family(
        "random",
        "random triangles (log-uniform scale) and rays, some aimed at random "
        "barycentrics, some at the neighbourhood",
        "scene",
        parameters(P_PLACEMENT, P_AIM, p_rays(1)),
        random_draws,
        random_build,
    ),
    Family(
        "grazing",
        "rays at angle theta (log-uniform down to 1e-12 rad) to a triangle in an "
        "axis plane, crossing it at an interior point",
        "scene",
        parameters(P_PLACEMENT, P_THETA),
        grazing_draws,
        grazing_build,
    ),
    Family(
        "tiny",
        "triangles of size down to 1e-6 of their distance from the origin",
        "scene",
        parameters(
            Parameter("position_min", 1e-2, "smallest distance from the origin", 1e-30, 1e30),
            Parameter("position_max", 1e4, "largest distance from the origin", 1e-30, 1e30),
            Parameter("relative_min", 1e-6, "smallest size relative to the distance", 1e-12, 1.0),
            Parameter("relative_max", 1e-2, "largest size relative to the distance", 1e-12, 1.0),
            P_DIST,
            P_AIM,
        ),
        tiny_draws,
        tiny_build,
    ),
    Family(
        "sliver",
        "caps and needles with aspect ratio down to 1e-6",
        "scene",
        parameters(
            P_PLACEMENT,
            P_AIM,
            Parameter("aspect_min", 1e-6, "smallest height / base", 1e-12, 1.0),
            Parameter("aspect_max", 1e-1, "largest height / base", 1e-12, 1.0),
        ),
        sliver_draws,
        sliver_build,
    ),
    Family(
        "axis",
        "axis-aligned directions (one or two nonzero components) with +0/-0 in the "
        "others, including rays in the triangle's plane",
        "scene",
        parameters(
            P_PLACEMENT,
            P_AIM,
            p_rays(1),
            Parameter(
                "parallel_fraction",
                0.1,
                "scenes whose triangle contains the ray's zero axis (ray in the plane)",
                0.0,
                1.0,
            ),
        ),
        axis_draws,
        axis_build,
    ),
)
