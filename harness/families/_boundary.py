"""Both sides of every boundary: near misses outside a triangle, origins beside its surface,
tmax beside its hit.

The other triangle families aim at points inside a triangle, at its shared edges and at its
vertices: they probe the hits. These build the cases just across each boundary, at a gap
drawn log-uniformly from one ulp to ``gap_max`` (default 1e-3), relative to the triangle's
size (its longest edge) or to the exact t, so that a method that moves a boundary by a
tolerance is caught on one side of it:

- ``outside``: rays whose line passes just outside a triangle, across an edge, along an
  edge's line beyond a vertex, or off a vertex away from the centroid; every ray is
  certified an exact miss of the closed triangle (:func:`~._exact.triangle_line_miss`). A
  method that fattens its triangles by a tolerance hits them (``tri.clear_miss``).
- ``near_origin``: rays whose origin lies just in front of a triangle (the crossing is at an
  exact t > 0, certified) or just behind it (at an exact t < 0, certified), the origin moved
  off a point of the triangle along the axis its normal is largest on. A method with a
  minimum t misses the first (``tri.interior_hit``); one that accepts t <= 0 hits the
  second (``tri.behind_origin``).
- ``near_tmax``: rays with tmax just above the exact t of an interior crossing (certified
  t <= tmax) or just below it (certified t > tmax). A method that shortens tmax misses the
  first (``tri.interior_hit``), one that pads it hits the second (``tri.tmax``).

Every ray passes exactly through a float point X (``o + d = X``, checked with TwoSum) near
the triangle's plane: the gap is realised to within the rounding of X itself. Where the
certificate fails (at gaps of an ulp or two, the rounding of X can put the ray on the other
side) the gap is doubled and the ray rebuilt, up to :data:`MAX_DOUBLINGS` times; meta
``certified`` says where the family's side holds exactly (every ray of the default
parameters in practice) and ``doublings`` how often the gap was doubled.
"""

from __future__ import annotations

import functools

import numpy as np

from ._common import (
    D_CORNERS,
    D_PLACEMENT,
    ONE_TRIANGLE,
    P_SCALE,
    TAU,
    cast,
    fold_barycentrics,
    mean3,
    p_dist,
    p_offset,
    p_rays,
    placed_triangle,
    scene_parts,
    translation,
    unbounded,
    vnorm,
)
from ._exact import exact_sum_mask, triangle_crossing, triangle_line_miss
from ._spec import Draw, Family, Parameter, parameters

__all__ = [
    "ACROSS",
    "ALONG",
    "CORNER",
    "FAMILIES",
    "MAX_DOUBLINGS",
    "PLACEMENTS",
    "outside_build",
    "near_origin_build",
    "near_tmax_build",
]

#: Where an ``outside`` ray passes (meta ``placement``): across edge k, along the line of
#: edge k beyond its end vertex, or off vertex k away from the centroid.
PLACEMENTS = ("across", "along", "corner")
ACROSS, ALONG, CORNER = range(len(PLACEMENTS))

#: How often a gap is doubled where its certificate fails, at most.
MAX_DOUBLINGS = 16

# The scenes sit near the origin and the rays start near them, so that the case's coordinate
# magnitude (which the lateral and t tolerances are measured in) stays within a few sizes of
# the triangle: the gaps are relative to the triangle's size.
P_NEAR = [
    *P_SCALE,
    *p_dist(0.5, 4.0, 1e-3, 1e3),
    p_offset(1.0),
    Parameter("gap_max", 1e-3, "largest gap, relative to the triangle's size (or to t)", 1e-9, 0.1),
    Parameter("margin", 0.05, "smallest barycentric of an aimed interior point", 0.0, 0.3),
    p_rays(1),
]


def _triangle_draws() -> tuple[Draw, ...]:
    return (
        *D_PLACEMENT,
        D_CORNERS,
        Draw("gap", "uniform", 0.0, 1.0),
        Draw("side", "int", 0, 1),
        Draw("tilt", "uniform", 0.0, 1.2),
        Draw("spin", "uniform", 0.0, TAU),
        Draw("distance", "log", "distance_min", "distance_max"),
    )


def _degenerate_quietly(build):
    """``build`` with numpy's divide and invalid warnings off: a drawn triangle may be
    degenerate (hypothesis draws any corners), and its NaN normal and directions are what
    certification then rejects (the case is built, never certified, so never must-hit)."""

    @functools.wraps(build)
    def quiet(*args, **kwargs):
        with np.errstate(divide="ignore", invalid="ignore"):
            return build(*args, **kwargs)

    return quiet


def _triangle(draws, params, prec):
    """(S, 3, 3) vertices in the working dtype, their float64 copy, the unit normals (S, 3)
    and the sizes (longest edge, S,)."""
    scale = draws["scale"]
    tri = cast(prec, placed_triangle(translation(draws, params), scale, draws["corners"]))
    p = tri.astype(np.float64)
    n = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    with np.errstate(all="ignore"):
        n_hat = n / vnorm(n)[:, None]
    size = np.max(vnorm(p - np.roll(p, 1, axis=1)), axis=1)
    return tri, p, n_hat, size


def _gap(u: np.ndarray, size: np.ndarray, params, ulp_of: np.ndarray) -> np.ndarray:
    """Absolute gaps (S, R), log-uniform between one ulp (``ulp_of``, (S, R)) and
    ``gap_max * size``."""
    lo = np.log(ulp_of)
    hi = np.log(np.maximum(params["gap_max"] * size[:, None], ulp_of))
    return np.exp(lo + u * (hi - lo))


def _approach(draws, n_hat: np.ndarray) -> np.ndarray:
    """Unit directions (S, R, 3) at angle ``tilt`` (at most 1.2 rad) from the normal, turned
    by ``spin`` about it, on the side ``side``: never close to the plane, so that the point
    where a ray meets the plane stays within a few roundings of the point it aims at."""
    nh = np.broadcast_to(n_hat[:, None, :], (*draws["tilt"].shape, 3))
    helper = np.where(np.abs(nh[..., :1]) < 0.9, [1.0, 0.0, 0.0], [0.0, 1.0, 0.0])
    a = np.cross(nh, helper)
    a /= vnorm(a)[..., None]
    b = np.cross(nh, a)
    tangent = np.cos(draws["spin"])[..., None] * a + np.sin(draws["spin"])[..., None] * b
    sign = np.where(draws["side"] == 0, 1.0, -1.0)[..., None]
    th = draws["tilt"][..., None]
    return sign * (np.cos(th) * nh + np.sin(th) * tangent)


def _through(
    x: np.ndarray, origin64: np.ndarray, prec
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rays through the float points ``x`` from near ``origin64``: (o, d, exact) with
    ``o + d == x`` exactly where ``exact``.

    d = x - o is rounded; o is then moved to x - d (rounded) and d recomputed, which makes
    the difference exact in a step or two for nearly every ray (TwoSum says where)."""
    o = cast(prec, origin64)
    d, exact = exact_sum_mask(x, -o)
    for _ in range(3):
        if exact.all():
            break
        o = np.where(exact, o, (x - d).astype(prec.dtype))
        d, exact = exact_sum_mask(x, -o)
    return o, d.astype(prec.dtype), exact.all(axis=-1)


def _per_ray(tri: np.ndarray, r: int) -> list[np.ndarray]:
    """The three vertices of each scene's triangle for each of its r rays, (S * R, 3) each."""
    p = np.repeat(tri, r, axis=0)
    return [p[:, k] for k in range(3)]


def _rebuild(build_rows, certify, shape, base_gap):
    """Build every ray at ``base_gap`` and double the gap of the rays ``certify`` refuses,
    at most :data:`MAX_DOUBLINGS` times. ``build_rows(gap, rows)`` returns the rays of the
    flat ``rows``; ``certify(rays, rows)`` their certificate. Returns the rays, the gaps,
    the certificate and the number of doublings per ray."""
    n = int(np.prod(shape))
    gap = base_gap.reshape(n).copy()
    rows = np.arange(n)
    rays = build_rows(gap, rows)
    ok = certify(rays, rows)
    doublings = np.zeros(n, np.int64)
    for _ in range(MAX_DOUBLINGS):
        redo = np.flatnonzero(~ok)
        if not redo.size:
            break
        gap[redo] *= 2.0
        doublings[redo] += 1
        part = build_rows(gap[redo], redo)
        for k in rays:
            rays[k][redo] = part[k]
        ok[redo] = certify(part, redo)
    return rays, gap, ok, doublings


# ---- outside ---------------------------------------------------------------------------------


def outside_draws(params):
    return (
        *_triangle_draws(),
        Draw("placement", "int", 0, len(PLACEMENTS) - 1),
        Draw("feature", "int", 0, 2),
        Draw("position", "uniform", 0.0, 1.0),
    )


@_degenerate_quietly
def outside_build(draws, params, prec):
    """Rays just outside a triangle: across edge k at a point ``position`` along it, along
    edge k's line beyond its end vertex, or off vertex k away from the centroid (meta
    ``placement``, ``feature`` k), the aimed point a gap outside; certified exact misses of
    the closed triangle."""
    s, r = draws["gap"].shape
    tri, p, n_hat, size = _triangle(draws, params, prec)
    k = draws["feature"]
    rows = np.arange(s)[:, None]
    a = p[rows, (k + 1) % 3]  # edge k runs from vertex k+1 to vertex k+2, opposite vertex k
    b = p[rows, (k + 2) % 3]
    c = p[rows, k]
    e = b - a
    e_hat = e / vnorm(e)[..., None]
    nh = np.broadcast_to(n_hat[:, None, :], e.shape)
    out = np.cross(e_hat, nh)
    out *= np.where(np.sum(out * (c - a), -1) > 0, -1.0, 1.0)[..., None]  # away from vertex k
    centre = mean3(p)[:, None, :]
    away = c - centre
    away /= vnorm(away)[..., None]
    place = draws["placement"]
    anchor = np.where(
        (place == ACROSS)[..., None],
        a + draws["position"][..., None] * e,
        np.where((place == ALONG)[..., None], b, c),
    )
    step = np.where(
        (place == ACROSS)[..., None], out, np.where((place == ALONG)[..., None], e_hat, away)
    )
    w = _approach(draws, n_hat)
    length = (draws["distance"] * draws["scale"][:, None])[..., None]
    ulp = np.spacing(np.broadcast_to(size[:, None], (s, r)).astype(prec.dtype)).astype(np.float64)
    base = _gap(draws["gap"], size, params, ulp)
    flat = lambda x: x.reshape(s * r, *x.shape[2:])  # noqa: E731 (local reshape)
    anchor_f, step_f, w_f, len_f = flat(anchor), flat(step), flat(w), flat(length)
    p0, p1, p2 = _per_ray(tri, r)

    def build_rows(gap, idx):
        x64 = anchor_f[idx] + gap[:, None] * step_f[idx]
        x = cast(prec, x64)
        o, d, exact = _through(x, x.astype(np.float64) - len_f[idx] * w_f[idx], prec)
        return {"o": o, "d": d, "exact": exact}

    def certify(rays, idx):
        return triangle_line_miss(p0[idx], p1[idx], p2[idx], rays["o"], rays["d"])

    rays, gap, ok, doublings = _rebuild(build_rows, certify, (s, r), base)
    origins = rays["o"].reshape(s, r, 3)
    directions = rays["d"].reshape(s, r, 3)
    tmax = unbounded(prec, s, r)
    must = triangle_crossing(p0, p1, p2, rays["o"], rays["d"], tmax.reshape(-1)).reshape(s, r)
    meta = {
        "placement": place,
        "feature": k,
        # The gap in units of the triangle's size (NaN for a triangle of size 0).
        "gap": _relative(gap, np.repeat(size, r)).reshape(s, r),
        "doublings": doublings.reshape(s, r),
        "certified": ok.reshape(s, r),
        "exact_aim": rays["exact"].reshape(s, r),
        "scale": draws["scale"],
    }
    return scene_parts(tri, ONE_TRIANGLE, origins, directions, tmax, must, meta)


# ---- near_origin and near_tmax ---------------------------------------------------------------


def _interior_draws():
    return (*_triangle_draws(), Draw("bary", "uniform", 0.0, 1.0, shape=(2,)))


def _interior_point(draws, p, params) -> np.ndarray:
    """(S, R, 3) float64 points inside each triangle, every barycentric at least ``margin``."""
    b = fold_barycentrics(draws["bary"][..., 0], draws["bary"][..., 1])
    m = params["margin"]
    b = m + (1.0 - 3.0 * m) * b
    return np.einsum("srk,skc->src", b, p)


@_degenerate_quietly
def near_origin_build(draws, params, prec):
    """Rays from an origin just in front of a triangle (meta ``side`` +1: its interior
    crossing at an exact t > 0) or just behind it (-1: at an exact t < 0).

    The origin is the float point X nearest an interior point of the triangle, moved by a gap
    along the axis the normal is largest on, to the side that puts the triangle ahead of (or
    behind) the ray; the direction leaves it at ``tilt`` from the normal."""
    s, r = draws["gap"].shape
    tri, p, n_hat, size = _triangle(draws, params, prec)
    x = cast(prec, _interior_point(draws, p, params))
    w = _approach(draws, n_hat)
    length = draws["distance"] * draws["scale"][:, None]
    d = cast(prec, length[..., None] * w)
    axis = np.argmax(np.abs(n_hat), axis=-1)  # (S,)
    n_axis = np.take_along_axis(n_hat, axis[:, None], axis=1)  # (S, 1)
    nd = np.sum(n_hat[:, None, :] * d.astype(np.float64), -1)  # (S, R)
    front = draws["side"] == 0
    # moving the origin by delta along the axis moves n . (o - p0) by delta n_axis, and the
    # crossing is at t = -n . (o - p0) / (n . d): ahead when delta n_axis (n . d) < 0
    sign = -np.sign(n_axis * nd) * np.where(front, 1.0, -1.0)
    xa = np.take_along_axis(x, np.broadcast_to(axis[:, None, None], (s, r, 1)), axis=-1)[..., 0]
    ulp = np.spacing(np.abs(xa)).astype(np.float64)
    ulp = np.where(ulp > 0, ulp, np.spacing(size[:, None].astype(prec.dtype)).astype(np.float64))
    base = _gap(draws["gap"], size, params, ulp)
    flat = lambda a: a.reshape(s * r, *a.shape[2:])  # noqa: E731 (local reshape)
    x_f, d_f, sign_f, xa_f = flat(x), flat(d), sign.reshape(-1), xa.reshape(-1)
    axis_f = np.repeat(axis, r)
    p0, p1, p2 = _per_ray(tri, r)
    front_f = front.reshape(-1)

    def build_rows(gap, idx):
        o = x_f[idx].copy()
        o[np.arange(idx.size), axis_f[idx]] = cast(prec, xa_f[idx] + sign_f[idx] * gap)
        return {"o": o}

    def certify(rays, idx):
        o, dd = rays["o"], d_f[idx]
        inf = np.full(idx.size, np.inf)
        ahead = triangle_crossing(p0[idx], p1[idx], p2[idx], o, dd, inf)
        behind = triangle_crossing(p0[idx], p1[idx], p2[idx], o, -dd, inf)
        return np.where(front_f[idx], ahead, behind)

    rays, gap, ok, doublings = _rebuild(build_rows, certify, (s, r), base)
    origins = rays["o"].reshape(s, r, 3)
    tmax = unbounded(prec, s, r)
    must = front & ok.reshape(s, r)
    meta = {
        "side": np.where(front, 1, -1),
        # The gap in units of the triangle's size (NaN for a triangle of size 0).
        "gap": _relative(gap, np.repeat(size, r)).reshape(s, r),
        "doublings": doublings.reshape(s, r),
        "certified": ok.reshape(s, r),
        "scale": draws["scale"],
    }
    return scene_parts(tri, ONE_TRIANGLE, origins, d, tmax, must, meta)


def _relative(gap: np.ndarray, size: np.ndarray) -> np.ndarray:
    return np.divide(gap, size, out=np.full(gap.shape, np.nan), where=size != 0)


def near_tmax_draws(params):
    return (*_interior_draws(), Draw("t_exponent", "int", -8, 8))


@_degenerate_quietly
def near_tmax_build(draws, params, prec):
    """Rays through an interior point of a triangle with tmax just above the exact t of the
    crossing (meta ``side`` +1: t <= tmax, certified) or just below it (-1: t > tmax).

    The ray passes exactly through the float point X nearest an interior point, with
    ``o + d = X`` (t near 1), and then d is scaled by 2^-``t_exponent`` (exact) so that t
    lies near 2^``t_exponent``; tmax is that power of two moved by the gap, relative to t,
    in whole float steps."""
    s, r = draws["gap"].shape
    tri, p, n_hat, size = _triangle(draws, params, prec)
    x = cast(prec, _interior_point(draws, p, params))
    w = _approach(draws, n_hat)
    length = (draws["distance"] * draws["scale"][:, None])[..., None]
    o, d, exact = _through(x, x.astype(np.float64) - length * w, prec)
    scale_t = np.ldexp(1.0, draws["t_exponent"])  # t ~ 2^e
    d = (d / scale_t[..., None].astype(prec.dtype)).astype(prec.dtype)
    above = draws["side"] == 0
    t_nominal = scale_t.astype(prec.dtype)
    # one float step of t above (spacing) and below (half of it at a power of two)
    ulp = np.spacing(t_nominal).astype(np.float64) * np.where(above, 1.0, 0.5)
    base = _gap(draws["gap"], np.ones(s), params, ulp / scale_t) * scale_t
    flat = lambda a: a.reshape(s * r, *a.shape[2:])  # noqa: E731 (local reshape)
    o_f, d_f = flat(o), flat(d)
    above_f, t_f = above.reshape(-1), scale_t.reshape(-1)
    p0, p1, p2 = _per_ray(tri, r)

    def build_rows(gap, idx):
        sign = np.where(above_f[idx], 1.0, -1.0)
        return {"t": cast(prec, t_f[idx] + sign * gap)}

    def certify(rays, idx):
        within = triangle_crossing(p0[idx], p1[idx], p2[idx], o_f[idx], d_f[idx], rays["t"])
        crosses = triangle_crossing(
            p0[idx], p1[idx], p2[idx], o_f[idx], d_f[idx], np.full(idx.size, np.inf)
        )
        return np.where(above_f[idx], within, crosses & ~within)

    rays, gap, ok, doublings = _rebuild(build_rows, certify, (s, r), base)
    tmax = rays["t"].reshape(s, r)
    must = above & ok.reshape(s, r)
    meta = {
        "side": np.where(above, 1, -1),
        "gap": (gap / t_f).reshape(s, r),
        "doublings": doublings.reshape(s, r),
        "certified": ok.reshape(s, r),
        "exact_aim": exact,
        "scale": draws["scale"],
    }
    return scene_parts(tri, ONE_TRIANGLE, o, d, tmax, must, meta)


FAMILIES = (
    Family(
        "outside",
        "rays passing just outside a triangle (across an edge, along an edge past a vertex, "
        "off a vertex) at gaps from one ulp to 1e-3 of its size, certified exact misses",
        "scene",
        parameters(P_NEAR),
        outside_draws,
        outside_build,
    ),
    Family(
        "near_origin",
        "rays from an origin just in front of or just behind a triangle (gaps from one ulp "
        "to 1e-3 of its size), the side certified exactly",
        "scene",
        parameters(P_NEAR),
        lambda params: _interior_draws(),
        near_origin_build,
    ),
    Family(
        "near_tmax",
        "rays through a triangle's interior with tmax just above or just below the exact "
        "t of the crossing (gaps from one ulp to 1e-3 of t), the side certified exactly",
        "scene",
        parameters(P_NEAR),
        near_tmax_draws,
        near_tmax_build,
    ),
)
