"""Special inputs: far-away scenes, spawned rays, non-finite rays, degenerate triangles."""

from __future__ import annotations

import numpy as np

from ._common import (
    D_PLACEMENT,
    ONE_TRIANGLE,
    P_AIM,
    P_FAR,
    P_PLACEMENT,
    TAU,
    all_zero,
    bit_signs,
    cast,
    certify_triangles,
    p_rays,
    scene_parts,
    translation,
    unbounded,
    unit,
)
from ._edge_vertex import (
    EDGE_STEPS,
    P_FAN,
    edge_build,
    edge_draws,
    fan_chunk_weight,
    vertex_build,
    vertex_draws,
)
from ._lattice import E_BITS, lattice_frame, lattice_ray_draws, lattice_world, ray_vector, round_int
from ._spec import Draw, Family, Parameter, parameters
from ._spheres import P_SPHERE_R, sphere_random_build, sphere_random_draws
from ._triangles import P_THETA, grazing_build, grazing_draws, random_build, random_draws

__all__ = [
    "BAD_CASE_VERTICES",
    "COLLINEAR",
    "DEGENERATE_KINDS",
    "FAMILIES",
    "NEAR",
    "PBRT_BAD_CASE",
    "POINT",
    "REPEATED",
    "SLOT_DIRECTION",
    "SLOT_ORIGIN",
    "SLOT_TMAX",
    "SLOT_ZERO_DIRECTION",
    "SPECIALS",
]

# ---- far -------------------------------------------------------------------------------------

# the families far can translate: their draws and builds
_BASES = {
    "random": (random_draws, random_build),
    "grazing": (grazing_draws, grazing_build),
    "edge": (edge_draws, edge_build),
    "vertex": (vertex_draws, vertex_build),
}
FAR_BASES = tuple(_BASES)

P_REL = [
    Parameter("relative_min", 1e-5, "smallest scene size relative to its distance", 1e-12, 1.0),
    Parameter("relative_max", 1e-2, "largest scene size relative to its distance", 1e-12, 1.0),
]


def _far_parameters():
    merged = parameters(P_PLACEMENT, P_AIM, P_THETA, P_FAN)
    for k in ("scale_min", "scale_max", "offset"):
        merged.pop(k)
    return parameters(
        Parameter("base", "random", "the family translated far away", choices=FAR_BASES),
        list(merged.values()),
        P_FAR,
        P_REL,
    )


def far_draws(params):
    base = _BASES[params["base"]][0](params)
    return (
        *(d for d in base if d.name not in ("scale", "center")),
        Draw("far_distance", "log", "far_min", "far_max", level="scene"),
        Draw("far_z", "uniform", -1.0, 1.0, level="scene"),
        Draw("far_phi", "uniform", 0.0, TAU, level="scene"),
        Draw("relative_scale", "log", "relative_min", "relative_max", level="scene"),
    )


def far_build(draws, params, prec):
    """The base family built in translated coordinates, 1e3..1e8 from the origin.

    The scene size is relative_scale * distance (a scene must span many ulps of its
    coordinates to mean anything: at 1e8, a float32 ulp is 8). Lattice bases coarsen their
    lattice to stay exact there; grazing translates within its exact plane only.
    """
    draws = dict(draws)
    draws["scale"] = draws["far_distance"] * draws["relative_scale"]
    draws["translation"] = draws["far_distance"][:, None] * unit(draws["far_z"], draws["far_phi"])
    out = _BASES[params["base"]][1](draws, params, prec)
    out["meta"]["far_distance"] = draws["far_distance"]
    return out


# ---- spawned ---------------------------------------------------------------------------------


def spawned_draws(params):
    base = random_draws(params) if params["shape"] == "triangle" else sphere_random_draws(params)
    return (
        *base,
        Draw("out_z", "uniform", -1.0, 1.0),
        Draw("out_phi", "uniform", 0.0, TAU),
        Draw("to_magnitude", "log", 1e-8, 1e8, shape=(3,)),
        Draw("to_signs", "int", 0, 7),
    )


def spawned_build(draws, params, prec):
    """Primary rays that hit a triangle or sphere, with outgoing directions and far targets.

    The spawn properties intersect the primary ray with robustray's kernel to get p and
    p_error, then spawn along ``extras["w_out"]`` (uniform directions, as pbrt's
    Triangle.Reintersect) and toward ``extras["p_to"]`` (3 x pExp(8) points with random
    signs). Only rays with must_hit are meaningful primaries.
    """
    if params["shape"] == "triangle":
        draws = dict(draws)
        draws["aim"] = np.zeros_like(draws["aim"])  # every primary ray is aimed
        out = random_build(draws, params, prec)
    else:
        out = sphere_random_build(draws, params, prec)
    sign = bit_signs(draws["to_signs"])
    out["extras"] = {
        **out.get("extras", {}),
        "w_out": cast(prec, unit(draws["out_z"], draws["out_phi"])),
        "p_to": cast(prec, sign * draws["to_magnitude"]),
    }
    return out


# ---- nonfinite -------------------------------------------------------------------------------


#: Where ``nonfinite`` puts its special value: origin component k is slot SLOT_ORIGIN + k,
#: direction component k slot SLOT_DIRECTION + k; SLOT_ZERO_DIRECTION makes d = (+-0, +-0, +-0).
SLOT_ORIGIN, SLOT_DIRECTION, SLOT_TMAX, SLOT_ZERO_DIRECTION = 0, 3, 6, 7
#: The special values, by the ``special`` draw.
SPECIALS = ("nan", "+inf", "-inf")
_SPECIAL_VALUES = np.array([np.nan, np.inf, -np.inf])


def nonfinite_draws(params):
    return (
        *random_draws(params),
        Draw("slot", "int", SLOT_ORIGIN, SLOT_ZERO_DIRECTION),
        Draw("special", "int", 0, len(SPECIALS) - 1),
        Draw("zero_signs", "int", 0, 7),
    )


def nonfinite_build(draws, params, prec):
    """Random aimed rays with one NaN or +-inf injected, or a zero direction.

    ``slot`` says where (an origin or direction component, tmax, or the whole direction, set
    to signed zeros) and ``special`` which value (:data:`SPECIALS`). A documented non-finite
    ray is a miss; must_hit is re-decided (only tmax = +inf keeps a guaranteed hit).
    """
    out = random_build(draws, params, prec)
    o, d, tm = out["origins"].copy(), out["directions"].copy(), out["tmax"].copy()
    slot, val = draws["slot"], _SPECIAL_VALUES[draws["special"]].astype(prec.dtype)
    for k in range(3):
        o[..., k] = np.where(slot == SLOT_ORIGIN + k, val, o[..., k])
        d[..., k] = np.where(slot == SLOT_DIRECTION + k, val, d[..., k])
    tm = np.where(slot == SLOT_TMAX, val, tm).astype(prec.dtype)
    zeros = np.copysign(0.0, bit_signs(draws["zero_signs"])).astype(prec.dtype)
    d = np.where((slot == SLOT_ZERO_DIRECTION)[..., None], zeros, d).astype(prec.dtype)
    out.update(origins=o, directions=d, tmax=tm)
    out["must_hit"] = certify_triangles(out["vertices"], o, d, tm)
    out["meta"].update(slot=slot, special=draws["special"])
    return out


# ---- degenerate ------------------------------------------------------------------------------

# pbrt's Triangle.BadCases test (pbrt-v3 src/tests/shapes.cpp, pbrt-v4 src/pbrt/shapes_test.cpp):
# its float32 literals.
BAD_CASE_VERTICES = np.array(
    [
        [-1113.45459, -79.049614, -56.2431908],
        [-1113.45459, -87.0922699, -56.2431908],
        [-1113.45459, -79.2090149, -56.2431908],
    ],
    dtype=np.float32,
)
BAD_CASE_ORIGIN = np.array([-1081.47925, 99.9999542, 87.7701111], dtype=np.float32)
BAD_CASE_DIRECTION = np.array([-32.1072998, -183.355865, -144.607635], dtype=np.float32)
BAD_CASE_TMAX = np.float32(0.9999)
DEGENERATE_KINDS = ("collinear", "repeated", "point", "near", "pbrt_bad_case")
COLLINEAR, REPEATED, POINT, NEAR, PBRT_BAD_CASE = range(len(DEGENERATE_KINDS))


def degenerate_draws(params):
    return (
        *D_PLACEMENT,
        Draw("kind", "int", 0, len(DEGENERATE_KINDS) - 1, level="scene"),
        Draw("edge_z", "uniform", -1.0, 1.0, level="scene"),
        Draw("edge_phi", "uniform", 0.0, TAU, level="scene"),
        Draw("positions", "int", 1, EDGE_STEPS - 1, level="scene", shape=(2,)),
        Draw("nudge_axis", "int", 0, 2, level="scene"),
        Draw("order", "int", 0, 2, level="scene"),
        *lattice_ray_draws(),
    )


def degenerate_build(draws, params, prec):
    """Zero-area triangles on the lattice and the ray through an exact point of them.

    collinear: A, A + 64 w, A + i w; repeated: A, A + 64 w, A; point: A, A, A; near: the
    collinear triangle with its third vertex nudged one lattice step (a sliver of tiny but
    nonzero area); pbrt_bad_case: pbrt's Triangle.BadCases triangle and ray (tmax = 0.9999,
    the v3 meaning). The vertex order is rotated by ``order``. The ray passes exactly through
    A + j w (d = P - O); must_hit is decided exactly and is False for zero area.
    """
    s = draws["scale"].shape[0]
    q, t_int = lattice_frame(prec, draws["scale"], translation(draws, params))
    g = 2.0**E_BITS
    kind = draws["kind"]
    w = round_int((g / EDGE_STEPS) * unit(draws["edge_z"], draws["edge_phi"]))
    w[all_zero(w), 0] = 1
    i, j = draws["positions"][:, 0], draws["positions"][:, 1]
    a = -j[:, None] * w
    b = a + EDGE_STEPS * w
    c = a + i[:, None] * w
    c = np.where((kind == REPEATED)[:, None], a, c)
    nudge = np.eye(3, dtype=np.int64)[draws["nudge_axis"]]
    c = np.where((kind == NEAR)[:, None], c + nudge, c)
    tri = np.stack([a, b, c], 1)
    tri = np.where((kind == POINT)[:, None, None], a[:, None], tri)
    # rotate each scene's vertex order by ``order``: row i becomes row (i + order) % 3, which
    # is np.roll(tri[k], -order, axis=0), for all scenes in one gather
    rot = (np.arange(3)[None, :] + draws["order"][:, None]) % 3
    tri = np.take_along_axis(tri, rot[:, :, None], axis=1)
    d, _ = ray_vector(draws, "ray_z", "ray_phi", "distance")
    d[all_zero(d), 0] = 1
    n = np.concatenate([tri, -d[:, None]], 1)
    world = lattice_world(prec, n, q, t_int)
    verts, origins = world[:, :3].copy(), world[:, 3:].copy()
    directions = lattice_world(prec, d[:, None, :], q, np.zeros_like(t_int))
    tmax = unbounded(prec, s)
    bad = kind == PBRT_BAD_CASE
    verts[bad] = BAD_CASE_VERTICES.astype(prec.dtype)
    origins[bad, 0] = BAD_CASE_ORIGIN.astype(prec.dtype)
    directions[bad, 0] = BAD_CASE_DIRECTION.astype(prec.dtype)
    tmax[bad] = prec.type(BAD_CASE_TMAX)
    # every kind but NEAR has zero area by construction (checked exactly in the tests), so
    # only the nudged slivers need the exact decision
    must = np.zeros((s, 1), bool)
    near = np.flatnonzero(kind == NEAR)
    must[near] = certify_triangles(verts[near], origins[near], directions[near], tmax[near])
    meta = {"kind": kind, "scale": q * g, "quantum": q}
    return scene_parts(verts, ONE_TRIANGLE, origins, directions, tmax, must, meta)


#: The families this module declares (collected by harness.families.FAMILIES).
FAMILIES = (
    Family(
        "far",
        "random, grazing, edge or vertex scenes 1e3..1e8 from the origin, built in "
        "translated coordinates",
        "scene",
        _far_parameters(),
        far_draws,
        far_build,
        chunk_weight=lambda p: fan_chunk_weight(p) if p["base"] == "vertex" else 1.0,
    ),
    Family(
        "spawned",
        "primary rays hitting a triangle or a sphere, with outgoing directions "
        "(extras w_out) and far targets (extras p_to) for the offset/spawn properties",
        "scene",
        parameters(
            Parameter("shape", "triangle", "the surface hit", choices=("triangle", "sphere")),
            P_PLACEMENT,
            P_AIM,
            P_SPHERE_R,
            p_rays(1),
        ),
        spawned_draws,
        spawned_build,
    ),
    Family(
        "nonfinite",
        "NaN / +-inf in one origin, direction or tmax component, or a zero direction",
        "scene",
        parameters(P_PLACEMENT, P_AIM, p_rays(1)),
        nonfinite_draws,
        nonfinite_build,
    ),
    Family(
        "degenerate",
        "zero-area triangles (collinear, repeated vertex, point), near-degenerate "
        "slivers and pbrt's Triangle.BadCases, rays through exact points of them",
        "scene",
        parameters(P_PLACEMENT),
        degenerate_draws,
        degenerate_build,
    ),
)
