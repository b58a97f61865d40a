"""Lattice families of shared features: two triangles sharing an edge, a fan around a vertex."""

from __future__ import annotations

import math

import numpy as np

from ._common import (
    D_PLACEMENT,
    P_PLACEMENT,
    TAU,
    all_zero,
    angle_to_plane,
    dot,
    mod_tau,
    scene_parts,
    translation,
    unbounded,
    unit,
    vnorm,
)
from ._lattice import (
    E_BITS,
    cross_int,
    exact_cast,
    lattice_frame,
    lattice_ray_draws,
    lattice_world,
    ray_vector,
    round_int,
)
from ._rows import cross_rows, norm3, perpendicular_rows, sum3
from ._spec import Draw, Family, Parameter, parameters

__all__ = [
    "EDGE_STEPS",
    "FAMILIES",
    "P_FAN",
    "edge_build",
    "edge_draws",
    "fan_chunk_weight",
    "fan_winding",
    "min_arcsin",
    "sum_rows",
    "vertex_build",
    "vertex_draws",
    "winding_atan2",
]

P_FAN = [
    Parameter("fan_size", 6, "triangles around the vertex (k)", 3, 32),
    Parameter("bump", 0.5, "ring heights along the ray, relative to the ring radius", 0.0, 4.0),
]


def fan_chunk_weight(params) -> float:
    # a fan's build works on k-wide rows: measured fastest at 8192 cases per slice for k = 6
    return params["fan_size"] / 3.0


# ---- edge ------------------------------------------------------------------------------------

EDGE_STEPS = 64  # the shared edge is split in 64 equal lattice steps


def edge_draws(params):
    return (
        *D_PLACEMENT,
        Draw("edge_z", "uniform", -1.0, 1.0, level="scene"),
        Draw("edge_phi", "uniform", 0.0, TAU, level="scene"),
        Draw("edge_length", "uniform", 0.25, 1.0, level="scene"),
        Draw("edge_fraction", "uniform", 0.0, 1.0, level="scene"),
        Draw("apex_z", "uniform", -1.0, 1.0, level="scene", shape=(2,)),
        Draw("apex_phi", "uniform", 0.0, TAU, level="scene", shape=(2,)),
        Draw("apex_length", "uniform", 0.25, 1.0, level="scene", shape=(2,)),
        *lattice_ray_draws(),
    )


def _fix_zero_volume(sv: np.ndarray, d: np.ndarray, e: np.ndarray):
    """Nudge apex vectors s with d . (e x s) = 0 so that the volume becomes nonzero.

    d . (e x s) = s . (d x e), so one lattice step along the axis k of the largest
    |(d x e)_k| changes the volume by (d x e)_k != 0 (the caller makes d x e nonzero).
    """
    de = cross_int(d, e)
    vol = dot(sv, de)
    bad = np.flatnonzero(vol == 0)
    if bad.size:
        sv = sv.copy()
        k = np.argmax(np.abs(de[bad]), axis=-1)
        sv[bad, k] += 1
        vol = dot(sv, de)
    return sv, vol


def edge_build(draws, params, prec):
    """Two triangles (A, B, C1) and (B, A, C2) sharing AB, and a ray through a point P of AB.

    On the lattice, AB = 64 w for an integer w and P = A + j w with 0 < j < 64, so P lies
    exactly inside the segment. The ray is O + t d with d = P - O exactly (t = 1 at P). The
    apexes are C_i = P + s_i; the sign of d . (AB x s_i) says on which side of the plane
    through AB and d the apex lies, and C2 is reflected through P (s2 -> -s2, which negates
    that volume exactly) when both apexes fall on the same side. So the projections along d
    lie on opposite sides of the edge: the ray crosses the surface at P.
    """
    s = draws["scale"].shape[0]
    q, t_int = lattice_frame(prec, draws["scale"], translation(draws, params))
    g = 2.0**E_BITS
    w = round_int(
        (draws["edge_length"] * g / EDGE_STEPS)[:, None] * unit(draws["edge_z"], draws["edge_phi"])
    )
    w[all_zero(w), 0] = 1
    e = EDGE_STEPS * w
    j = np.clip(np.round(draws["edge_fraction"] * EDGE_STEPS), 1, EDGE_STEPS - 1).astype(np.int64)
    a = -j[:, None] * w
    bvert = a + e
    d, _ = ray_vector(draws, "ray_z", "ray_phi", "distance")
    d[all_zero(d), 0] = 1
    # a ray along the edge sees no sides: step it off the edge's line, along the axis the
    # edge is least aligned with
    along = all_zero(cross_int(d, e))
    d[along, np.argmin(np.abs(e[along]), axis=-1)] += 1
    apex = round_int(
        (draws["apex_length"] * g)[..., None] * unit(draws["apex_z"], draws["apex_phi"])
    )
    s1, v1 = _fix_zero_volume(apex[:, 0], d, e)
    s2, v2 = _fix_zero_volume(apex[:, 1], d, e)
    same = np.sign(v1) == np.sign(v2)
    s2 = np.where(same[:, None], -s2, s2)
    v2 = np.where(same, -v2, v2)
    must = (v1 != 0) & (v2 != 0) & (np.sign(v1) != np.sign(v2))
    p = np.zeros((s, 3), np.int64)
    n = np.stack([a, bvert, p + s1, p + s2, p - d], axis=1)
    world = lattice_world(prec, n, q, t_int)
    verts = world[:, :4]
    origins = world[:, 4:5]
    directions = lattice_world(prec, d[:, None, :], q, np.zeros_like(t_int))
    tmax = unbounded(prec, s)
    theta = np.minimum(angle_to_plane(d, cross_int(e, s1)), angle_to_plane(d, cross_int(e, s2)))
    meta = {
        "edge_fraction": (j / EDGE_STEPS)[:, None],
        "theta": theta[:, None],
        "distance": (vnorm(d.astype(np.float64)) * q)[:, None],
        "scale": q * g,
        "quantum": q,
        "offset": vnorm(world[:, 0].astype(np.float64)),
    }
    return scene_parts(
        verts,
        np.array([[0, 1, 2], [1, 0, 3]], np.int32),
        origins,
        directions,
        tmax,
        must[:, None],
        meta,
    )


# ---- vertex ----------------------------------------------------------------------------------


def vertex_draws(params):
    k = params["fan_size"]
    return (
        *D_PLACEMENT,
        Draw("fan_phase", "uniform", 0.0, TAU, level="scene"),
        Draw("fan_jitter", "uniform", -0.2, 0.2, level="scene", shape=(k,)),
        Draw("fan_radii", "uniform", 0.3, 1.0, level="scene", shape=(k,)),
        Draw("fan_heights", "uniform", -1.0, 1.0, level="scene", shape=(k,)),
        *lattice_ray_draws(),
    )


def vertex_build(draws, params, prec):
    """A fan of k triangles (V, W_i, W_i+1) around V and a ray with d = V - O exactly.

    The ring is laid out around d (angles in sectors of 2 pi / k, jittered by at most 0.2 of
    a sector, so gaps stay below pi for k >= 3) with heights along d up to ``bump`` times the
    ring radius, then rounded to the lattice. Surrounded is checked exactly: every
    d . (W_i x W_i+1) (V at the lattice origin) has the same strict sign, and the projected
    angles sum to one turn (float64, whose error is far below the pi it would take to change
    the rounded winding number).
    """
    s = draws["scale"].shape[0]
    k = params["fan_size"]
    q, t_int = lattice_frame(prec, draws["scale"], translation(draws, params))
    g = 2.0**E_BITS
    d, _ = ray_vector(draws, "ray_z", "ray_phi", "distance")
    d[all_zero(d), 0] = 1
    # Everything below works on contiguous coordinate rows, (S,) per scene and (k, S) per fan
    # vertex: every product is one elementwise pass and the reductions over the fan (all, min,
    # sum) run across k rows. Each element sees the operations it saw in the (S, 3) and (S, k)
    # arrays of the plain formulas (np.cross is these products and differences), so the bits
    # are the same.
    dc = [np.ascontiguousarray(d[:, c]) for c in range(3)]
    df = [x.astype(np.float64) for x in dc]
    dnorm = norm3(*df)
    dh = [x / dnorm for x in df]
    # the helper axis's zero components fix the signs of zero components of u1 and u2, which
    # reach arctan2 below
    u1 = perpendicular_rows(dh)
    u2 = cross_rows(dh, u1)
    jitter, radii, heights = (
        np.ascontiguousarray(draws[key].T) for key in ("fan_jitter", "fan_radii", "fan_heights")
    )
    phi = draws["fan_phase"] + TAU * (np.arange(k)[:, None] + jitter) / k
    rad = radii * g
    hgt = heights * params["bump"] * rad
    rc, rs = rad * np.cos(phi), rad * np.sin(phi)
    # lattice points as integer-valued float64: |x| <= 4096 sqrt(1 + bump^2) + 1/2 < 2^15,
    # so the cross products of neighbours (< 2^31) are exact in float64 too
    ringf = []
    for c in range(3):
        x = rc * u1[c]
        x += rs * u2[c]
        x += hgt * dh[c]
        ringf.append(np.round(x, out=x))
    nxt = [np.concatenate([x[1:], x[:1]]) for x in ringf]  # np.roll(x, -1, axis=0)
    nf = cross_rows(ringf, nxt)  # exact, shared with theta below
    # d . n_i in float64 has the sign of the exact integer: |d_c| <= 2^21 and |n_c| < 2^31,
    # so the products (< 2^52) and the first sum (< 2^53) are exact, and rounding the last
    # sum keeps its sign (and an exact zero). It decides "surrounded" as the int64 sum would.
    dn = (df[0] * nf[0] + df[1] * nf[1]) + df[2] * nf[2]
    same_sign = np.all(dn > 0, axis=0) | np.all(dn < 0, axis=0)
    px = sum3(*(ringf[c] * u1[c] for c in range(3)))
    py = sum3(*(ringf[c] * u2[c] for c in range(3)))
    winding = fan_winding(px, py)
    must = same_sign & (np.abs(winding) == 1)
    # angle_to_plane(d, normals) on rows: |d.n| / (|d| |n|), the same operations (the sign
    # of a zero dot product, which sum3 would fix, does not survive the abs)
    with np.errstate(all="ignore"):
        sin_t = np.abs(dn) / (dnorm * norm3(*nf))
    theta = min_arcsin(sin_t)
    # lattice_world's q * (T + n), on rows: V (n = 0), the ring, O (n = -d) and d (T = 0).
    # A float64 from an int64 is never -0, so T + 0 = T, d + 0 = d and T + (-d) = T - d
    # bit for bit.
    tt = [t_int[:, c].astype(np.float64) for c in range(3)]
    vertices = np.empty((s, k + 1, 3), prec.dtype)
    origins = np.empty((s, 1, 3), prec.dtype)
    directions = np.empty((s, 1, 3), prec.dtype)
    for c in range(3):
        vertices[:, 0, c] = exact_cast(prec, tt[c] * q)
        ring = ringf[c]  # not needed any more: consumed in place
        ring += tt[c]
        ring *= q
        vertices[:, 1:, c] = exact_cast(prec, ring).T
        origins[:, 0, c] = exact_cast(prec, (tt[c] - df[c]) * q)
        directions[:, 0, c] = exact_cast(prec, df[c] * q)
    faces = np.stack(
        [
            np.zeros(k, np.int32),
            1 + np.arange(k, dtype=np.int32),
            1 + (np.arange(k, dtype=np.int32) + 1) % k,
        ],
        axis=-1,
    )
    w0 = vertices[:, 0].astype(np.float64)
    meta = {
        "theta": theta[:, None],
        "winding": winding,
        "distance": (dnorm * q)[:, None],
        "scale": q * g,
        "quantum": q,
        "offset": norm3(w0[:, 0], w0[:, 1], w0[:, 2]),
    }
    return scene_parts(
        vertices, faces, origins, directions, unbounded(prec, s), must[:, None], meta
    )


def winding_atan2(px: np.ndarray, py: np.ndarray) -> np.ndarray:
    """Winding number of the closed polygons of (k, S) points (px, py) around 0 (int64, S).

    The sum of the turning angles from each point to the next, each in [-pi, pi), in turns.
    """
    ang = np.arctan2(py, px)
    step = mod_tau(np.concatenate([ang[1:], ang[:1]]) - ang + math.pi) - math.pi
    return np.round(sum_rows(step) / TAU).astype(np.int64)


def fan_winding(px: np.ndarray, py: np.ndarray) -> np.ndarray:
    """:func:`winding_atan2` bit for bit, with arctan2 only where a turn is near 0 or pi.

    Let a_i in (-pi, pi] be the exact angle of point i and t_i the exact turn to point i+1,
    taken in (-pi, pi). Where every |sin t_i| > 2^-20 (checked with the float cross product
    cr_i: its error is below 2^-51 (|x_i| + |y_i|)(|x_i+1| + |y_i+1|), which bounds
    |P_i| |P_i+1| as well), each turn keeps a margin of 9e-7 from 0 and pi. The formula's
    step is then t_i to within 1e-14 (arctan2 within an ulp, four roundings, no branch of
    mod_tau changes), so the rounded sum over k <= 32 steps is the exact winding sum(m_i)
    with a_i+1 = a_i + t_i - 2 pi m_i. And m_i = 1 exactly when t_i > 0, y_i >= 0 and
    y_i+1 < 0 (a left turn of less than pi from the upper half plane, +0 included, to the
    lower one passes the cut at pi), m_i = -1 when t_i < 0, y_i < 0 and y_i+1 >= 0, else 0.
    sum3 never returns -0, so y >= 0 is exactly arctan2's upper half (angle 0 or pi at y = 0).
    """
    nx, ny = np.concatenate([px[1:], px[:1]]), np.concatenate([py[1:], py[:1]])
    cr = px * ny - py * nx
    l1 = np.abs(px) + np.abs(py)
    tol = (l1 * np.concatenate([l1[1:], l1[:1]])) * 2.0**-20
    left = cr > tol
    right = cr < -tol
    up = py >= 0
    nup = np.concatenate([up[1:], up[:1]])
    cut = (left & up & ~nup).sum(axis=0) - (right & ~up & nup).sum(axis=0)
    winding = cut.astype(np.int64)
    unsure = np.flatnonzero(~np.all(left | right, axis=0))
    if unsure.size:
        winding[unsure] = winding_atan2(px[:, unsure], py[:, unsure])
    return winding


def sum_rows(x: np.ndarray) -> np.ndarray:
    """``np.sum(x.T, axis=1)`` of float64 (k, S) rows with k < 128, bit for bit.

    numpy sums a contiguous axis of n < 128 elements as +0 + pairwise(x): sequentially for
    n < 8, else in 8 running sums over whole blocks of 8, combined as ((r0 + r1) + (r2 +
    r3)) + ((r4 + r5) + (r6 + r7)), then the rest sequentially (tested against np.sum in
    tests/unit/test_families_perf_identity.py). Here every addition is a pass over S.
    """
    k = len(x)
    if k < 8:
        res = x[0]
        for row in x[1:]:
            res = res + row
        return res + 0.0
    whole = k - k % 8
    r = [x[j] for j in range(8)]
    for i in range(8, whole, 8):
        r = [r[j] + x[i + j] for j in range(8)]
    res = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]))
    for row in x[whole:]:
        res = res + row
    return res + 0.0


def min_arcsin(x: np.ndarray) -> np.ndarray:
    """``np.min(np.arcsin(np.clip(x, 0, 1)), axis=0)`` of (k, S) rows, bit for bit.

    The arcsin is taken of the S column minima only. arcsin(c) / c increases on (0, 1], so a
    clipped value c more than 2^-40 c_min above its column's smallest c_min has an exact
    arcsin more than 2^-40 relatively above, and a computed arcsin (within an ulp, 2^-52
    relatively) cannot come out at or below that of c_min. Columns with another value that
    close (ties apart: equal values give equal arcsin) take the formula itself; a NaN makes
    the minimum NaN either way.
    """
    c = np.clip(x, 0.0, 1.0)
    low = np.min(c, axis=0)
    close = np.any((c > low) & (c <= low * (1.0 + 2.0**-40)), axis=0)
    theta = np.arcsin(low)
    cols = np.flatnonzero(close)
    if cols.size:
        theta[cols] = np.min(np.arcsin(c[:, cols]), axis=0)
    return theta


#: The families this module declares (collected by harness.families.FAMILIES).
FAMILIES = (
    Family(
        "edge",
        "two triangles sharing an edge, projections on opposite sides, ray exactly "
        "through a lattice point of the shared edge",
        "scene",
        parameters(P_PLACEMENT),
        edge_draws,
        edge_build,
    ),
    Family(
        "vertex",
        "a fan of k triangles around a vertex that it surrounds along the ray, ray "
        "exactly through the vertex",
        "scene",
        parameters(P_PLACEMENT, P_FAN),
        vertex_draws,
        vertex_build,
        chunk_weight=fan_chunk_weight,
    ),
)
