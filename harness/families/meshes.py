"""Closed-mesh families: rays from inside a closed mesh, some exactly at vertices and edges.

- ``inside_mesh``: a subdivided icosphere (levels 0..5), or pbrt's Triangle.Watertight uv
  sphere with perturbed radii, exact poles and seam;
- ``heightfield``: a grid of heights closed by four walls and a floor, with every vertex
  shared exactly, so that rays from inside cross flat, axis-aligned and tilted faces, long
  shared edges in axis planes and vertices where up to eight faces meet.

:func:`icosphere` is also the unit icosphere of the benchmarks and of the throughput scene.
"""

from __future__ import annotations

import functools
import math

import numpy as np

from ._common import TAU, all_zero, cast, p_rays, scene_parts, unbounded, unit, vnorm
from ._exact import exact_sum_mask
from ._spec import Draw, Family, Parameter, parameters

__all__ = [
    "AIM_EDGE",
    "AIM_KINDS",
    "AIM_RANDOM",
    "AIM_VERTEX",
    "FAMILIES",
    "heightfield_build",
    "heightfield_draws",
    "heightfield_mesh",
    "icosphere",
    "inside_mesh_build",
    "inside_mesh_draws",
    "origin_triangle_distance",
    "uv_sphere",
]

# Heights and aim fractions are dyadic: heights on a 2^-10 grid, origins on a 2^-8 grid and
# edge points at quarters of an edge. With grid sizes up to 64 and heights below 64 every
# coordinate, difference and edge point needs at most 6 + 12 bits, exact in float32.
_HEIGHT_QUANTUM = 2.0**-10
_ORIGIN_QUANTUM = 2.0**-8

#: The ``aim_kind`` of a ray from inside a mesh: a uniform direction, d = vertex - o, or
#: d = (a point of an edge) - o.
AIM_KINDS = ("random", "vertex", "edge")
#: The ``aim_kind`` codes, named as in :data:`AIM_KINDS`.
AIM_RANDOM, AIM_VERTEX, AIM_EDGE = range(len(AIM_KINDS))


# ---- inside_mesh -----------------------------------------------------------------------------


@functools.lru_cache(maxsize=16)
def icosphere(level: int) -> tuple[np.ndarray, np.ndarray]:
    """Unit icosphere (float64 vertices, int32 faces wound outward), ``level`` subdivisions."""
    t = (1.0 + math.sqrt(5.0)) / 2.0
    v = [
        (-1, t, 0),
        (1, t, 0),
        (-1, -t, 0),
        (1, -t, 0),
        (0, -1, t),
        (0, 1, t),
        (0, -1, -t),
        (0, 1, -t),
        (t, 0, -1),
        (t, 0, 1),
        (-t, 0, -1),
        (-t, 0, 1),
    ]
    f = [
        (0, 11, 5),
        (0, 5, 1),
        (0, 1, 7),
        (0, 7, 10),
        (0, 10, 11),
        (1, 5, 9),
        (5, 11, 4),
        (11, 10, 2),
        (10, 7, 6),
        (7, 1, 8),
        (3, 9, 4),
        (3, 4, 2),
        (3, 2, 6),
        (3, 6, 8),
        (3, 8, 9),
        (4, 9, 5),
        (2, 4, 11),
        (6, 2, 10),
        (8, 6, 7),
        (9, 8, 1),
    ]
    verts = [np.array(x, float) / np.linalg.norm(x) for x in v]
    for _ in range(level):
        cache: dict[tuple[int, int], int] = {}

        def mid(i, j, verts=verts, cache=cache):
            key = (min(i, j), max(i, j))
            if key not in cache:
                m = verts[i] + verts[j]
                verts.append(m / np.linalg.norm(m))
                cache[key] = len(verts) - 1
            return cache[key]

        f = [
            tri
            for a, b, c in f
            for tri in (
                (a, mid(a, b), mid(c, a)),
                (b, mid(b, c), mid(a, b)),
                (c, mid(c, a), mid(b, c)),
                (mid(a, b), mid(b, c), mid(c, a)),
            )
        ]
    return np.array(verts), np.array(f, dtype=np.int32)


@functools.lru_cache(maxsize=16)
def uv_sphere(n_theta: int, n_phi: int) -> tuple[np.ndarray, np.ndarray]:
    """pbrt's Triangle.Watertight mesh layout: (n_theta x n_phi) grid, fans at the poles.

    Vertex (t, p) has theta = pi t / (n_theta - 1), phi = 2 pi p / (n_phi - 1); row 0 and row
    n_theta - 1 are the poles, and column n_phi - 1 duplicates column 0 (the seam) - the
    builder copies those coordinates bit for bit so the mesh is exactly closed.

    Every face is wound inward. pbrt's test (pbrt-v4 ``shapes_test.cpp``, "Triangle,
    Watertight") winds its top fan the other way, outward: its intersector is two-sided, so
    nothing there depends on it, but a mesh whose faces disagree is not consistently
    oriented, and the exact crossing predicate (:func:`harness.oracle.crossing`) then has
    no winding number to certify rays from inside through its vertices and edges.
    """
    t = np.arange(n_theta)[:, None]
    p = np.arange(n_phi)[None, :]
    theta = math.pi * t / (n_theta - 1)
    phi = TAU * p / (n_phi - 1)
    v = np.stack(
        np.broadcast_arrays(
            np.sin(theta) * np.cos(phi), np.sin(theta) * np.sin(phi), np.cos(theta) + 0 * phi
        ),
        -1,
    ).reshape(-1, 3)

    def off(tt, pp):
        return tt * n_phi + pp

    faces = [(off(0, 0), off(1, pp + 1), off(1, pp)) for pp in range(n_phi - 1)]
    for tt in range(1, n_theta - 2):
        for pp in range(n_phi - 1):
            faces.append((off(tt, pp), off(tt, pp + 1), off(tt + 1, pp + 1)))
            faces.append((off(tt, pp), off(tt + 1, pp + 1), off(tt + 1, pp)))
    faces += [
        (off(n_theta - 1, 0), off(n_theta - 2, pp), off(n_theta - 2, pp + 1))
        for pp in range(n_phi - 1)
    ]
    return v, np.array(faces, dtype=np.int32)


def _mesh(params):
    if params["mesh"] == "icosphere":
        return icosphere(params["level"])
    return uv_sphere(params["n_theta"], params["n_phi"])


@functools.lru_cache(maxsize=16)
def _mesh_edges(key) -> np.ndarray:
    _, faces = icosphere(key[1]) if key[0] == "icosphere" else uv_sphere(key[1], key[2])
    e = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    e = np.sort(e, axis=1)
    return np.unique(e, axis=0)


def _edge_key(params):
    if params["mesh"] == "icosphere":
        return ("icosphere", params["level"], 0)
    return ("uv", params["n_theta"], params["n_phi"])


def inside_mesh_draws(params):
    """The draws of an ``inside_mesh`` scene (per-vertex radius noise) and its rays."""
    v, _ = _mesh(params)
    n_edges = len(_mesh_edges(_edge_key(params)))
    return (
        Draw("radius_noise", "uniform", 0.0, 1.0, level="scene", shape=(len(v),)),
        Draw("origin_z", "uniform", -1.0, 1.0),
        Draw("origin_phi", "uniform", 0.0, TAU),
        Draw("aim_kind", "int", 0, len(AIM_KINDS) - 1),
        Draw("dir_z", "uniform", -1.0, 1.0),
        Draw("dir_phi", "uniform", 0.0, TAU),
        Draw("vertex", "int", 0, len(v) - 1),
        Draw("edge", "int", 0, n_edges - 1),
    )


def inside_mesh_build(draws, params, prec):
    """Rays from inside a closed mesh: random directions, exactly at vertices and edge points.

    Vertex radii are 1 + radius_jitter * U (pbrt's Watertight test uses 5); poles and the
    seam of the uv sphere are exact copies. The origin is origin_radius * (uniform direction)
    as in pbrt. ``aim_kind`` AIM_RANDOM: a uniform direction; AIM_VERTEX: d = vertex - o;
    AIM_EDGE: d = midpoint of an edge - o, with the origin snapped so that d is exact (see
    below). meta ``exact_aim`` says where d and the midpoint are exact (TwoSum), i.e. the ray
    passes exactly through the vertex or edge point (every vertex aim; edge aims whose
    midpoint rounds are not).

    must_hit: the mesh is a radial graph over the sphere (each face projects radially onto
    its spherical triangle), so the region it bounds is star-shaped and contains every point
    closer to the centre than every face plane. A ray is guaranteed to hit where |o| is below
    the smallest face-plane distance (computed in float64 with a 1e-6 relative margin, far
    above its rounding error).
    """
    base, faces = _mesh(params)
    s, r = draws["aim_kind"].shape
    radii = 1.0 + params["radius_jitter"] * draws["radius_noise"]
    if params["mesh"] == "uv":
        nt, nph = params["n_theta"], params["n_phi"]
        rr = radii.reshape(s, nt, nph)
        rr[:, 0] = 1.0
        rr[:, -1] = 1.0
        rr[:, :, -1] = rr[:, :, 0]
        radii = rr.reshape(s, -1)
    verts = cast(prec, radii[..., None] * base[None])
    if params["mesh"] == "uv":
        vv = verts.reshape(s, nt, nph, 3)
        vv[:, 0] = np.array([0.0, 0.0, 1.0], prec.dtype)
        vv[:, -1] = np.array([0.0, 0.0, -1.0], prec.dtype)
        vv[:, :, -1] = vv[:, :, 0]
        verts = vv.reshape(s, -1, 3)
    origins = cast(prec, params["origin_radius"] * unit(draws["origin_z"], draws["origin_phi"]))
    kind = draws["aim_kind"]
    vtx = np.take_along_axis(verts, draws["vertex"][..., None].repeat(3, -1), axis=1)
    edges = _mesh_edges(_edge_key(params))
    ea = np.take_along_axis(verts, edges[draws["edge"], 0][..., None].repeat(3, -1), axis=1)
    eb = np.take_along_axis(verts, edges[draws["edge"], 1][..., None].repeat(3, -1), axis=1)
    ssum, sum_exact = exact_sum_mask(ea, eb)
    with np.errstate(all="ignore"):
        mid = ssum * prec.type(0.5)
    mid_exact = np.all(sum_exact, -1) & np.all(
        (mid * prec.type(2) == ssum) & ((mid != 0) | (ssum == 0)), -1
    )
    aim_point = np.where((kind == AIM_VERTEX)[..., None], vtx, mid)
    # Aimed rays: the origin is snapped to a 2^-8 grid, and any coordinate for which
    # aim - o would still round is set to 0 (then d = aim exactly on that axis), so the ray
    # passes exactly through the vertex or (exact) midpoint; the origin stays inside.
    grid = prec.type(256)
    snapped = (np.round(origins * grid) / grid).astype(prec.dtype)
    _, ok = exact_sum_mask(aim_point, -snapped)
    snapped = np.where(ok, snapped, prec.type(0)).astype(prec.dtype)
    origins = np.where((kind == AIM_RANDOM)[..., None], origins, snapped).astype(prec.dtype)
    dvec, d_exact = exact_sum_mask(aim_point, -origins)
    rand_d = cast(prec, unit(draws["dir_z"], draws["dir_phi"]))
    directions = np.where((kind == AIM_RANDOM)[..., None], rand_d, dvec).astype(prec.dtype)
    exact_aim = np.where(
        kind == AIM_VERTEX,
        np.all(d_exact, -1),
        np.where(kind == AIM_EDGE, np.all(d_exact, -1) & mid_exact, False),
    )
    v64 = verts.astype(np.float64)
    # Without jitter every scene has the same vertices; the distance is then computed once
    # (elementwise IEEE operations give the same bits in every row, so nothing changes).
    same = s > 1 and bool(np.all(v64 == v64[:1]))
    v_dist = v64[:1] if same else v64
    closest = np.min(origin_triangle_distance(*(v_dist[:, faces[:, i]] for i in range(3))), 1)
    if same:
        closest = np.repeat(closest, s)
    onorm = vnorm(origins.astype(np.float64))
    zero_dir = all_zero(directions)
    must = (onorm * (1 + 1e-6) < closest[:, None]) & ~zero_dir
    meta = {"aim_kind": kind, "exact_aim": exact_aim, "closest_face": closest}
    return scene_parts(verts, faces, origins, directions, unbounded(prec, s, r), must, meta)


def origin_triangle_distance(a, b, c):
    """Distance from the origin to triangles (a, b, c) (float64, any leading shape).

    The plane distance where the origin projects inside the triangle, else the nearest of
    the three edges' segment distances. Zero where a face plane passes through the origin
    (the radial-graph argument then fails, so nothing is guaranteed).
    """
    n = np.cross(b - a, c - a)
    nn = np.sum(n * n, -1)
    with np.errstate(all="ignore"):
        p = (np.sum(a * n, -1) / nn)[..., None] * n
        inside = (
            (np.sum(np.cross(b - a, p - a) * n, -1) >= 0)
            & (np.sum(np.cross(c - b, p - b) * n, -1) >= 0)
            & (np.sum(np.cross(a - c, p - c) * n, -1) >= 0)
        )

        def seg(x, y):
            e = y - x
            t = np.clip(-np.sum(x * e, -1) / np.sum(e * e, -1), 0.0, 1.0)
            return np.linalg.norm(x + t[..., None] * e, axis=-1)

        edge = np.minimum(np.minimum(seg(a, b), seg(b, c)), seg(c, a))
        plane = np.abs(np.sum(a * n, -1)) / np.sqrt(nn)
    dist = np.where(inside, plane, edge)
    return np.where(plane > 0, dist, 0.0)


# ---- heightfield -----------------------------------------------------------------------------


@functools.lru_cache(maxsize=16)
def heightfield_mesh(n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Topology of the closed n x n heightfield: (faces (F, 3) int32, top (T,), edges (E, 2)).

    Vertex ``i * (n + 1) + j`` is the top vertex over grid point (i, j) and the same index
    plus ``(n + 1)^2`` the floor vertex under it. Faces: two per top cell, two per floor
    cell, and two per boundary segment on each of the four walls (top vertices p, q of the
    segment and the floor vertices p', q' under them). Every undirected edge belongs to
    exactly two faces (a closed 2-manifold; tests/unit/test_mesh_families.py checks it).
    """
    m = n + 1
    idx = np.arange(m * m).reshape(m, m)
    a, b, c, d = idx[:-1, :-1], idx[1:, :-1], idx[1:, 1:], idx[:-1, 1:]
    top = np.concatenate([np.stack([a, b, c], -1), np.stack([a, c, d], -1)]).reshape(-1, 3)
    floor = top[:, ::-1] + m * m
    # Boundary loop of the grid, in order: a closed ring of 4n grid points.
    ring = np.concatenate([idx[:, 0], idx[-1, 1:], idx[-2::-1, -1], idx[0, -2:0:-1]])
    p, q = ring, np.roll(ring, -1)
    walls = np.concatenate(
        [np.stack([p, q + m * m, q], -1), np.stack([p, p + m * m, q + m * m], -1)]
    )
    faces = np.concatenate([top, floor, walls]).astype(np.int32)
    e = np.sort(np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]), axis=1)
    return faces, idx.ravel(), np.unique(e, axis=0)


def heightfield_draws(params):
    """The draws of a ``heightfield`` scene (the heights) and its rays."""
    n = params["grid"]
    faces, _, edges = heightfield_mesh(n)
    n_vertices = 2 * (n + 1) ** 2
    return (
        Draw("height_noise", "uniform", 0.0, 1.0, level="scene", shape=((n + 1) ** 2,)),
        Draw("origin_x", "uniform", 0.0, 1.0),
        Draw("origin_y", "uniform", 0.0, 1.0),
        Draw("origin_z", "uniform", 0.0, 1.0),
        Draw("aim_kind", "int", 0, len(AIM_KINDS) - 1),
        Draw("dir_z", "uniform", -1.0, 1.0),
        Draw("dir_phi", "uniform", 0.0, TAU),
        Draw("vertex", "int", 0, n_vertices - 1),
        Draw("edge", "int", 0, len(edges) - 1),
        Draw("quarter", "int", 1, 3),
    )


def heightfield_build(draws, params, prec):
    """Rays from strictly inside a closed heightfield box.

    Top vertex (i, j) is at ``(i, j, h_ij)`` with ``h_ij = 1 + height_jitter * U`` rounded
    to a multiple of 2^-10; the floor is z = 0. The origin is
    ``(x, y, z)`` with x, y uniform in ``[margin, grid - margin]`` and z in ``[margin,
    1 - margin]``, snapped to a 2^-8 grid: strictly inside, since the top surface is a
    piecewise-linear interpolation of heights >= 1 and the walls are x, y = 0 and grid.
    ``aim_kind`` AIM_RANDOM: a uniform direction; AIM_VERTEX: d = vertex - o; AIM_EDGE:
    d = e - o for the point at ``quarter / 4`` along an edge (``a + k/4 (b - a)``). Every aim
    is exact (all the quantities are dyadic with few bits); meta ``exact_aim`` confirms it
    per ray with TwoSum (d + o == aim exactly) and a float64 recomputation of the edge point.

    must_hit: every ray with a nonzero direction. The mesh is a closed 2-manifold bounding
    the box region and the origin lies strictly inside, so the ray (tmax = +inf) leaves the
    region through a point of some closed face at t > 0.
    """
    n = params["grid"]
    margin = params["margin"]
    faces, top, edges = heightfield_mesh(n)
    s, r = draws["aim_kind"].shape
    m2 = (n + 1) ** 2
    gi, gj = np.divmod(np.arange(m2), n + 1)
    h = 1.0 + params["height_jitter"] * draws["height_noise"]
    h = np.round(h / _HEIGHT_QUANTUM) * _HEIGHT_QUANTUM
    v64 = np.zeros((s, 2 * m2, 3))
    v64[:, :m2, 0] = gi
    v64[:, :m2, 1] = gj
    v64[:, :m2, 2] = h
    v64[:, m2:, 0] = gi
    v64[:, m2:, 1] = gj
    verts = cast(prec, v64)

    def snap(x):
        return np.round(x / _ORIGIN_QUANTUM) * _ORIGIN_QUANTUM

    span = n - 2 * margin
    o64 = np.stack(
        [
            snap(margin + span * draws["origin_x"]),
            snap(margin + span * draws["origin_y"]),
            snap(margin + (1 - 2 * margin) * draws["origin_z"]),
        ],
        -1,
    )
    origins = cast(prec, o64)
    kind = draws["aim_kind"]

    def gather(index):
        return np.take_along_axis(v64, index[..., None].repeat(3, -1), axis=1)

    ea, eb = gather(edges[draws["edge"], 0]), gather(edges[draws["edge"], 1])
    edge_pt64 = ea + (draws["quarter"][..., None] / 4.0) * (eb - ea)
    aim64 = np.where((kind == AIM_VERTEX)[..., None], gather(draws["vertex"]), edge_pt64)
    aim = cast(prec, aim64)
    dvec, d_exact = exact_sum_mask(aim, -origins)
    back, back_exact = exact_sum_mask(dvec, origins)
    rand_d = cast(prec, unit(draws["dir_z"], draws["dir_phi"]))
    directions = np.where((kind == AIM_RANDOM)[..., None], rand_d, dvec).astype(prec.dtype)
    exact_aim = (
        (kind != AIM_RANDOM)
        & np.all(d_exact & back_exact & (back == aim), -1)
        & np.all(aim.astype(np.float64) == aim64, -1)
    )
    zero_dir = all_zero(directions)
    meta = {
        "aim_kind": kind,
        "exact_aim": exact_aim,
        "vertex": draws["vertex"],
        "edge": draws["edge"],
        "quarter": draws["quarter"],
        "min_height": h.min(axis=1),
    }
    return scene_parts(verts, faces, origins, directions, unbounded(prec, s, r), ~zero_dir, meta)


#: The families this module declares (collected by harness.families.FAMILIES).
FAMILIES = (
    Family(
        "inside_mesh",
        "rays from inside a closed mesh (icosphere, or pbrt's Watertight uv "
        "sphere with exact poles and seam), some exactly at vertices and edge points",
        "scene",
        parameters(
            Parameter("mesh", "icosphere", "closed mesh", choices=("icosphere", "uv")),
            Parameter("level", 1, "icosphere subdivision level", 0, 5),
            Parameter("n_theta", 16, "uv sphere rows (pbrt: 16)", 3, 256),
            Parameter("n_phi", 16, "uv sphere columns (pbrt: 16)", 3, 256),
            Parameter("radius_jitter", 0.0, "vertex radii are 1 + jitter * U (pbrt: 5)", 0.0, 10.0),
            Parameter("origin_radius", 0.5, "|origin| (pbrt: 0.5)", 0.0, 0.75),
            p_rays(16),
        ),
        inside_mesh_draws,
        inside_mesh_build,
    ),
    Family(
        "heightfield",
        "rays from inside a closed heightfield box (grid of heights, four walls, a floor, "
        "all vertices shared exactly), some exactly at vertices and quarter points of edges",
        "scene",
        parameters(
            Parameter("grid", 8, "cells per side of the height grid", 1, 64),
            Parameter("height_jitter", 4.0, "heights are 1 + jitter * U", 0.0, 32.0),
            Parameter(
                "margin", 0.05, "origin distance from the walls, floor and z = 1", 2.0**-7, 0.45
            ),
            p_rays(16),
        ),
        heightfield_draws,
        heightfield_build,
    ),
)
