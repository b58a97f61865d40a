"""intersect_triangle: pbrt's arithmetic bit for bit, and its bounds checked exactly.

Exact values are gmpy2 rationals (every finite float converts exactly). The scalar reference
``_pbrt_scalar`` below is a literal, one-ray transcription of pbrt's IntersectTriangle in
numpy scalars of the working dtype (independent of the vectorised kernel), with an exact
rational fma for v4's DifferenceOfProducts.
"""

from __future__ import annotations

import numpy as np
import pytest
from gmpy2 import mpq

from robustray import FLOAT32, FLOAT64, InvalidArgument, PrecisionMismatch, intersect_triangle
from robustray.shapes import _watertight as wt_mod
from robustray.shapes import hit_point_from_t
from robustray.shapes import triangle as tri_mod
from tests.exact import cross, dot, sub

PRECS = [FLOAT32, FLOAT64]
FORMS = ["v4", "v3"]


# --------------------------------------------------------------------------------------------
# Exact helpers
# --------------------------------------------------------------------------------------------


def q(x) -> mpq:
    return mpq(float(x))


def qv(v) -> list[mpq]:
    return [q(c) for c in v]


def exact_hit(o, d, p0, p1, p2):
    """Exact closed-triangle classification: (hit, t, barycentric numerators, plane t).

    hit is True when the line meets the closed, non-degenerate triangle at t > 0; t is the
    exact ray-plane parameter (None if the ray is parallel or the triangle degenerate).
    """
    o, d, p0, p1, p2 = qv(o), qv(d), qv(p0), qv(p1), qv(p2)
    n = cross(sub(p1, p0), sub(p2, p0))
    nd = dot(n, d)
    if n == [0, 0, 0] or nd == 0:
        return False, None, None
    t = dot(n, sub(p0, o)) / nd
    a, b, c = sub(p0, o), sub(p1, o), sub(p2, o)
    u = [dot(d, cross(b, c)), dot(d, cross(c, a)), dot(d, cross(a, b))]
    inside = all(x >= 0 for x in u) or all(x <= 0 for x in u)
    return inside and t > 0, t, u


def in_box(exact_value: mpq, value, err) -> bool:
    return q(value) - q(err) <= exact_value <= q(value) + q(err)


# --------------------------------------------------------------------------------------------
# A literal scalar transcription of pbrt (one ray), for bit-exact comparison
# --------------------------------------------------------------------------------------------


def _round(x: mpq, t):
    """x rounded to nearest-even in dtype t (exact comparison with the neighbours)."""
    cand = t(float(x))
    lo, hi = np.nextafter(cand, t(-np.inf)), np.nextafter(cand, t(np.inf))
    best = cand
    for c in (lo, hi):
        dc, db = abs(q(c) - x), abs(q(best) - x)
        if dc < db or (dc == db and int(np.asarray(c).view(_uint(t))) % 2 == 0):
            best = c
    if best == 0 and x < 0:
        return t(-0.0)
    return best


def _uint(t):
    return np.uint32 if t is np.float32 else np.uint64


def _dop(a, b, c, d, t):
    w = c * d
    r = _round(q(a) * q(b) - q(w), t) if np.isfinite(w) else a * b - w
    e = _round(-q(c) * q(d) + q(w), t) if np.isfinite(w) else -c * d + w
    return r + e


def _pbrt_scalar(o, d, tmax, p0, p1, p2, prec, form):
    """One ray through pbrt-v4 IntersectTriangle (form "v4") or v3 Triangle::Intersect."""
    t = prec.type
    o, d, p0, p1, p2 = (np.asarray(v, prec.dtype) for v in (o, d, p0, p1, p2))
    tmax = t(tmax)
    with np.errstate(all="ignore"):
        if wt_mod.degenerate(p0[None], p1[None], p2[None], prec, form)[0]:
            return None
        p0t, p1t, p2t = p0 - o, p1 - o, p2 - o
        ad = np.abs(d)
        kz = (0 if ad[0] > ad[2] else 2) if ad[0] > ad[1] else (1 if ad[1] > ad[2] else 2)
        kx = kz + 1
        if kx == 3:
            kx = 0
        ky = kx + 1
        if ky == 3:
            ky = 0
        dd = d[[kx, ky, kz]]
        p0t, p1t, p2t = p0t[[kx, ky, kz]], p1t[[kx, ky, kz]], p2t[[kx, ky, kz]]
        sx = -dd[0] / dd[2]
        sy = -dd[1] / dd[2]
        sz = t(1) / dd[2]
        for pt in (p0t, p1t, p2t):
            pt[0] += sx * pt[2]
            pt[1] += sy * pt[2]
        if form == "v4":
            e0 = _dop(p1t[0], p2t[1], p1t[1], p2t[0], t)
            e1 = _dop(p2t[0], p0t[1], p2t[1], p0t[0], t)
            e2 = _dop(p0t[0], p1t[1], p0t[1], p1t[0], t)
        else:
            e0 = p1t[0] * p2t[1] - p1t[1] * p2t[0]
            e1 = p2t[0] * p0t[1] - p2t[1] * p0t[0]
            e2 = p0t[0] * p1t[1] - p0t[1] * p1t[0]
        fallback = prec is FLOAT32 and (e0 == 0 or e1 == 0 or e2 == 0)
        if fallback:
            f = np.float64
            e0 = t(f(p2t[1]) * f(p1t[0]) - f(p2t[0]) * f(p1t[1]))
            e1 = t(f(p0t[1]) * f(p2t[0]) - f(p0t[0]) * f(p2t[1]))
            e2 = t(f(p1t[1]) * f(p0t[0]) - f(p1t[0]) * f(p0t[1]))
        if (e0 < 0 or e1 < 0 or e2 < 0) and (e0 > 0 or e1 > 0 or e2 > 0):
            return None
        det = e0 + e1 + e2
        if det == 0:
            return None
        p0t[2] *= sz
        p1t[2] *= sz
        p2t[2] *= sz
        ts = e0 * p0t[2] + e1 * p1t[2] + e2 * p2t[2]
        if det < 0 and (ts >= 0 or ts < tmax * det):
            return None
        if det > 0 and (ts <= 0 or ts > tmax * det):
            return None
        inv = t(1) / det
        b0, b1, b2 = e0 * inv, e1 * inv, e2 * inv
        tt = ts * inv
        max_zt = max(abs(p0t[2]), max(abs(p1t[2]), abs(p2t[2])))
        delta_z = prec.gamma(3) * max_zt
        max_xt = max(abs(p0t[0]), max(abs(p1t[0]), abs(p2t[0])))
        max_yt = max(abs(p0t[1]), max(abs(p1t[1]), abs(p2t[1])))
        delta_x = prec.gamma(5) * (max_xt + max_zt)
        delta_y = prec.gamma(5) * (max_yt + max_zt)
        delta_e = t(2) * (prec.gamma(2) * max_xt * max_yt + delta_y * max_xt + delta_x * max_yt)
        max_e = max(abs(e0), max(abs(e1), abs(e2)))
        delta_t = (
            t(3) * (prec.gamma(3) * max_e * max_zt + delta_e * max_zt + delta_z * max_e) * abs(inv)
        )
        if tt <= delta_t:
            return None
        p = b0 * p0 + b1 * p1 + b2 * p2
        err = prec.gamma(7) * (np.abs(b0 * p0) + np.abs(b1 * p1) + np.abs(b2 * p2))
        return dict(t=tt, delta_t=delta_t, b0=b0, b1=b1, b2=b2, p=p, p_error=err, fallback=fallback)


# --------------------------------------------------------------------------------------------
# Case generators (seeded numpy)
# --------------------------------------------------------------------------------------------


def _log_uniform(rng, lo, hi, size):
    return 10.0 ** rng.uniform(np.log10(lo), np.log10(hi), size)


def random_cases(rng, n, prec, *, grazing=False):
    """Random triangles (log-uniform size and offset) and rays aimed at random points of
    their plane (mostly inside), from log-uniform distances."""
    dt = prec.dtype
    center = rng.choice([-1, 1], (n, 3)) * _log_uniform(rng, 1e-3, 1e7, (n, 3))
    size = _log_uniform(rng, 1e-4, 1e4, (n, 1))
    p = center[:, None, :] + size[:, None, :] * rng.normal(size=(n, 3, 3))
    p = p.astype(dt)
    bary = rng.dirichlet([1, 1, 1], n) * 1.2 - 0.0667
    target = np.einsum("ni,nij->nj", bary.astype(np.float64), p.astype(np.float64))
    normal = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]).astype(np.float64)
    normal /= np.linalg.norm(normal, axis=1, keepdims=True) + 1e-300
    if grazing:
        ang = 10.0 ** rng.uniform(-6, -1, n)
        tang = rng.normal(size=(n, 3))
        tang -= (tang * normal).sum(1, keepdims=True) * normal
        tang /= np.linalg.norm(tang, axis=1, keepdims=True)
        w = np.cos(ang)[:, None] * tang + np.sin(ang)[:, None] * normal
    else:
        w = rng.normal(size=(n, 3))
        w /= np.linalg.norm(w, axis=1, keepdims=True)
    dist = size[:, 0] * _log_uniform(rng, 1e-2, 1e3, n)
    o = (target - dist[:, None] * w).astype(dt)
    d = (w * _log_uniform(rng, 1e-2, 1e2, (n, 1))).astype(dt)
    return o, d, p[:, 0], p[:, 1], p[:, 2]


# --------------------------------------------------------------------------------------------
# API, dtypes, validation
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("prec", PRECS, ids=str)
@pytest.mark.parametrize("form", FORMS)
def test_output_dtypes_and_miss_values(prec, form):
    dt = prec.dtype
    o = np.array([[0.2, 0.2, -1], [5, 5, -1]], dt)
    d = np.array([0, 0, 1], dt)
    p0, p1, p2 = (np.array(v, dt) for v in ([0, 0, 0], [1, 0, 0], [0, 1, 0]))
    h = intersect_triangle(o, d, np.array([np.inf, np.inf], dt), p0, p1, p2, edge_form=form)
    assert h.hit.dtype == np.bool_ and h.hit.tolist() == [True, False]
    for name in ("t", "delta_t", "b0", "b1", "b2", "p", "p_error"):
        assert getattr(h, name).dtype == dt, name
    assert h.p.shape == (2, 3) and h.p_error.shape == (2, 3)
    assert h.t[1] == np.inf
    assert np.isnan([h.delta_t[1], h.b0[1], h.b1[1], h.b2[1]]).all()
    assert np.isnan(h.p[1]).all() and np.isnan(h.p_error[1]).all()
    assert abs(h.b0[0] + h.b1[0] + h.b2[0] - 1) <= 4 * prec.unit_roundoff and len(h) == 2


@pytest.mark.parametrize("prec", PRECS, ids=str)
def test_without_bounds_same_hits_nan_bounds(prec):
    rng = np.random.default_rng(5)
    o, d, p0, p1, p2 = random_cases(rng, 400, prec)
    a = intersect_triangle(o, d, prec.infinity, p0, p1, p2)
    b = intersect_triangle(o, d, prec.infinity, p0, p1, p2, bounds=False)
    # Dropping the t > deltaT test can only add hits.
    assert (b.hit | ~a.hit).all()
    both = a.hit & b.hit
    assert np.array_equal(a.t[both], b.t[both]) and np.array_equal(a.p[both], b.p[both])
    assert np.isnan(b.delta_t).all() and np.isnan(b.p_error).all()
    assert b.t.dtype == prec.dtype


def test_bad_arguments_are_named():
    f = np.zeros(3, np.float32)
    with pytest.raises(PrecisionMismatch, match="p1"):
        intersect_triangle(f, f, 1.0, f, np.zeros(3), f)
    with pytest.raises(InvalidArgument, match="edge_form"):
        intersect_triangle(f, f, 1.0, f, f, f, edge_form="v5")
    with pytest.raises(InvalidArgument, match="origins"):
        intersect_triangle(np.zeros((2, 2), np.float32), f, 1.0, f, f, f)
    with pytest.raises(InvalidArgument, match="row counts"):
        intersect_triangle(np.zeros((2, 3), np.float32), np.zeros((3, 3), np.float32), 1.0, f, f, f)


# --------------------------------------------------------------------------------------------
# Bit-exact agreement with pbrt's arithmetic
# --------------------------------------------------------------------------------------------


def test_permutation_ties_go_to_the_higher_index():
    ad = np.array(
        [[1, 1, 1], [1, 1, 0], [1, 0, 1], [0, 1, 1], [2, 1, 1], [1, 2, 2], [0, 0, 0], [3, 2, 1]],
        np.float32,
    )
    assert wt_mod.max_dimension(ad).tolist() == [2, 1, 2, 2, 0, 2, 2, 0]


@pytest.mark.parametrize("prec", PRECS, ids=str)
@pytest.mark.parametrize("form", FORMS)
def test_bit_exact_against_scalar_transcription(prec, form):
    rng = np.random.default_rng(11)
    o, d, p0, p1, p2 = random_cases(rng, 150, prec)
    # Ties of |d| components (permutation rule) and axis-aligned rays (zero components).
    d[:10] = np.array([1, -1, 1], prec.dtype) * rng.choice([1, 2, 4], (10, 1))
    d[10:20] = np.array([-2, 2, 0], prec.dtype)
    d[20:30] = np.array([0, 0, -3], prec.dtype)
    tmax = np.where(rng.random(150) < 0.3, rng.uniform(0, 5, 150), np.inf).astype(prec.dtype)
    h = intersect_triangle(o, d, tmax, p0, p1, p2, edge_form=form)
    for i in range(150):
        ref = _pbrt_scalar(o[i], d[i], tmax[i], p0[i], p1[i], p2[i], prec, form)
        assert h.hit[i] == (ref is not None), i
        if ref is None:
            continue
        for name in ("t", "delta_t", "b0", "b1", "b2"):
            assert getattr(h, name)[i] == ref[name], (i, name)
        assert np.array_equal(h.p[i], ref["p"]) and np.array_equal(h.p_error[i], ref["p_error"])


def _fallback_case(p2):
    """A float32 case whose v3 edge function e2 rounds to exactly 0 but is -2^-24 exactly.

    Ray from the origin along +z (kz = 2, Sx = Sy = -0: no permutation, the shear adds -0),
    so the edge functions come from the vertex x, y as given. e2 = x0*y1 - y0*x1 with
    x0*y1 = -(1 + 2^-12)^2 = -(1 + 2^-11 + 2^-24), which rounds (tie to even) to
    -(1 + 2^-11) = y0*x1.
    """
    f = np.float32
    a, c = f(1 + 2**-12), f(1 + 2**-11)
    p0 = np.array([a, 1, 1], f)
    p1 = np.array([-c, -a, 1], f)
    return np.zeros(3, f), np.array([0, 0, 1], f), p0, p1, np.array(p2, f)


@pytest.mark.parametrize("p2, hit", [([1, -1, 1], False), ([-1, 1, 1], True)])
def test_double_fallback_fires_when_an_edge_function_is_zero(p2, hit):
    o, d, p0, p1, p2 = _fallback_case(p2)
    x0, y0, x1, y1 = p0[0], p0[1], p1[0], p1[1]
    assert x0 * y1 - y0 * x1 == 0  # float32 e2 is exactly zero ...
    exact_e2 = q(x0) * q(y1) - q(y0) * q(x1)
    assert exact_e2 == -mpq(1, 2**24)  # ... but the exact value is not
    exact, _, _ = exact_hit(o, d, p0, p1, p2)
    assert exact == hit
    h = intersect_triangle(o[None], d[None], np.float32(np.inf), p0, p1, p2, edge_form="v3")
    ref = _pbrt_scalar(o, d, np.inf, p0, p1, p2, FLOAT32, "v3")
    # With e0, e1 > 0 the recomputed e2 < 0 makes the signs mixed: pbrt (correctly) misses,
    # where the float32 zero alone would have counted as a hit on the edge.
    assert h.hit[0] == hit == (ref is not None)
    if hit:
        assert ref["fallback"] and h.b2[0] == ref["b2"]
        assert q(h.b2[0]) > 0  # e2/det with e2 = -2^-24 and det < 0


def test_double_fallback_is_float32_only_and_only_on_zero():
    # float64: the fallback function returns its inputs untouched (pbrt: sizeof(Float) test).
    e = [np.array([0.0]), np.array([1.0]), np.array([2.0])]
    out = wt_mod.edge_fallback_double(*e, *([np.array([1.0])] * 6), FLOAT64)
    assert all(a is b for a, b in zip(out, e, strict=True))
    # float32 without a zero edge function: untouched.
    e32 = [np.array([1.0], np.float32)] * 3
    out = wt_mod.edge_fallback_double(*e32, *([np.array([1.0], np.float32)] * 6), FLOAT32)
    assert all(a is b for a, b in zip(out, e32, strict=True))
    # float64 kernel on the float32 fallback case: e2 is computed exactly nonzero directly.
    o, d, p0, p1, p2 = (v.astype(np.float64) for v in _fallback_case([-1, 1, 1]))
    h = intersect_triangle(o[None], d[None], np.inf, p0, p1, p2, edge_form="v3")
    ref = _pbrt_scalar(o, d, np.inf, p0, p1, p2, FLOAT64, "v3")
    assert h.hit[0] and not ref["fallback"] and h.b2[0] == ref["b2"] and h.b2[0] > 0


def test_pbrt_bad_cases_regression():
    """pbrt Triangle.BadCases: a collinear triangle; Intersect must return false."""
    f = np.float32
    p0 = np.array([-1113.45459, -79.049614, -56.2431908], f)
    p1 = np.array([-1113.45459, -87.0922699, -56.2431908], f)
    p2 = np.array([-1113.45459, -79.2090149, -56.2431908], f)
    o = np.array([-1081.47925, 99.9999542, 87.7701111], f)
    d = np.array([-32.1072998, -183.355865, -144.607635], f)
    for form in FORMS:
        h = intersect_triangle(o, d, f(0.9999), p0, p1, p2, edge_form=form)
        assert not h.hit[0], form
        h = intersect_triangle(o, d, f(np.inf), p0, p1, p2, edge_form=form)
        assert not h.hit[0], form


@pytest.mark.parametrize("prec", PRECS, ids=str)
@pytest.mark.parametrize("form", FORMS)
def test_degenerate_triangles_never_hit(prec, form):
    rng = np.random.default_rng(3)
    dt = prec.dtype
    a = rng.normal(size=(200, 3)).astype(dt)
    b = rng.normal(size=(200, 3)).astype(dt)
    # Collinear: the third vertex repeats one of the others, or all three coincide.
    cases = [(a, b, a), (a, a, b), (a, b, b), (a, a, a)]
    for p0, p1, p2 in cases:
        o = ((p0 + p1) / 2 - rng.normal(size=(200, 3))).astype(dt)
        dd = ((p0 + p1) / 2 - o).astype(dt)
        h = intersect_triangle(o, dd, prec.infinity, p0, p1, p2, edge_form=form)
        assert not h.hit.any()


@pytest.mark.parametrize("prec", PRECS, ids=str)
@pytest.mark.parametrize("form", FORMS)
def test_given_degenerate_flags_are_step_zero(prec, form):
    """Flags decided by the caller give the kernel's own answers when they are its own step
    0, and a flag set on a triangle that is hit turns that hit into a miss (they are used)."""
    rng = np.random.default_rng(4)
    dt = prec.dtype
    p0, p1 = rng.normal(size=(2, 300, 3)).astype(dt)
    p2 = np.where(rng.random((300, 1)) < 0.3, p0, rng.normal(size=(300, 3))).astype(dt)
    o = rng.normal(size=(300, 3)).astype(dt) * 4
    d = ((p0 + p1 + p2) / 3 - o).astype(dt)
    own = intersect_triangle(o, d, prec.infinity, p0, p1, p2, edge_form=form)
    flags = wt_mod.degenerate(p0, p1, p2, prec, form)
    assert flags.any() and not flags.all()
    given = intersect_triangle(o, d, prec.infinity, p0, p1, p2, edge_form=form, degenerate=flags)
    for name in ("t", "b0", "b1", "b2", "delta_t", "p_error"):
        a, b = getattr(own, name), getattr(given, name)
        assert a.dtype == b.dtype == dt
        assert np.array_equal(a.view(np.uint8), b.view(np.uint8)), name
    forced = flags | own.hit
    assert own.hit.any()
    assert not intersect_triangle(
        o, d, prec.infinity, p0, p1, p2, edge_form=form, degenerate=forced
    ).hit.any()


def test_degenerate_flags_of_the_wrong_shape_or_type_are_named():
    f = np.zeros((2, 3), np.float32)
    for bad in (np.zeros(3, bool), np.zeros(2, np.int64), [1, 0]):
        with pytest.raises(InvalidArgument, match=r"degenerate=.*shape \(2,\)"):
            intersect_triangle(f, f, 1.0, f, f, f, degenerate=bad)


# --------------------------------------------------------------------------------------------
# The bounds, checked exactly
# --------------------------------------------------------------------------------------------


def _check_bounds(o, d, tmax, p0, p1, p2, h):
    """Every reported hit: exact t in t +- delta_t and 0 < exact t <= tmax."""
    for i in np.flatnonzero(h.hit):
        _, t_exact, _ = exact_hit(o[i], d[i], p0[i], p1[i], p2[i])
        assert t_exact is not None, i
        assert in_box(t_exact, h.t[i], h.delta_t[i]), (i, float(t_exact), h.t[i], h.delta_t[i])
        assert t_exact > 0, i
        assert np.isinf(tmax[i]) or t_exact <= q(tmax[i]), i


@pytest.mark.parametrize("prec", PRECS, ids=str)
@pytest.mark.parametrize("form", FORMS)
@pytest.mark.parametrize("grazing", [False, True], ids=["steep", "grazing"])
def test_t_bound_and_range_hold_exactly(prec, form, grazing):
    rng = np.random.default_rng(100 + grazing)
    n = 300
    o, d, p0, p1, p2 = random_cases(rng, n, prec, grazing=grazing)
    tmax = np.where(rng.random(n) < 0.3, rng.uniform(0, 3, n), np.inf).astype(prec.dtype)
    h = intersect_triangle(o, d, tmax, p0, p1, p2, edge_form=form)
    assert h.hit.sum() >= (10 if grazing else n // 10)
    _check_bounds(o, d, tmax, p0, p1, p2, h)


@pytest.mark.parametrize("prec", PRECS, ids=str)
@pytest.mark.parametrize("form", FORMS)
def test_interior_hits_are_found(prec, form):
    """An exact hit well inside the triangle (every barycentric >= 1e-3) is reported."""
    rng = np.random.default_rng(7)
    o, d, p0, p1, p2 = random_cases(rng, 300, prec)
    h = intersect_triangle(o, d, prec.infinity, p0, p1, p2, edge_form=form)
    for i in range(300):
        hit, t_exact, u = exact_hit(o[i], d[i], p0[i], p1[i], p2[i])
        if hit and all(abs(x) >= abs(sum(u)) / 1000 for x in u):
            assert h.hit[i], i


def _exact_point(o, d, t_exact):
    return [q(o[k]) + t_exact * q(d[k]) for k in range(3)]


@pytest.mark.parametrize("prec", PRECS, ids=str)
@pytest.mark.parametrize("grazing", [False, True], ids=["steep", "grazing"])
def test_p_error_box_meets_the_exact_plane(prec, grazing):
    """What pbrt's pError does guarantee: p +- p_error reaches the triangle's exact plane
    (|N . (p - p0)| <= sum |N_k| p_error_k), which is what ray offsetting relies on."""
    rng = np.random.default_rng(21 + grazing)
    o, d, p0, p1, p2 = random_cases(rng, 300, prec, grazing=grazing)
    h = intersect_triangle(o, d, prec.infinity, p0, p1, p2)
    assert h.hit.sum() >= 10
    for i in np.flatnonzero(h.hit):
        n = cross(sub(qv(p1[i]), qv(p0[i])), sub(qv(p2[i]), qv(p0[i])))
        dist = abs(dot(n, sub(qv(h.p[i]), qv(p0[i]))))
        assert dist <= sum(abs(n[k]) * q(h.p_error[i][k]) for k in range(3)), i


# The smallest-effort counterexample found (seed 21, case 236 of random_cases, float32):
# a triangle ~1e4 across seen from an origin ~1e6 away. The exact hit point is 57 times
# p_error away from p along the plane. docs/findings.md, "intersect_triangle p_error".
_P_ERROR_CASE = {
    "o": ["-0x1.56eb36p+19", "-0x1.3b3cb6p+20", "-0x1.b35d4ap+19"],
    "d": ["0x1.3e472ep-3", "0x1.1b5892p-2", "0x1.93ae0cp-3"],
    "p0": ["-0x1.3fa0f0p+9", "-0x1.54983ep+15", "-0x1.d67d54p+11"],
    "p1": ["-0x1.f6a7cap+12", "-0x1.7d97c6p+15", "-0x1.454180p+9"],
    "p2": ["-0x1.be566cp+10", "-0x1.1f7b90p+15", "-0x1.44ee6cp+10"],
}


def _p_error_case(prec):
    return [
        np.array([float.fromhex(c) for c in _P_ERROR_CASE[k]], prec.dtype)
        for k in ("o", "d", "p0", "p1", "p2")
    ]


@pytest.mark.xfail(
    strict=True,
    reason="pbrt finding: p_error = gamma(7) sum|b_i p_i| bounds the distance to the plane, "
    "not to the exact ray hit point (barycentric error moves p along the plane); "
    "docs/findings.md 'intersect_triangle p_error'",
)
@pytest.mark.parametrize("prec", PRECS, ids=str)
def test_exact_hit_point_lies_in_p_error_box(prec):
    o, d, p0, p1, p2 = _p_error_case(prec)
    h = intersect_triangle(o, d, prec.infinity, p0, p1, p2)
    assert h.hit[0]
    _, t_exact, _ = exact_hit(o, d, p0, p1, p2)
    x = _exact_point(o, d, t_exact)
    assert all(in_box(x[k], h.p[0][k], h.p_error[0][k]) for k in range(3))


@pytest.mark.parametrize("prec", PRECS, ids=str)
@pytest.mark.parametrize("grazing", [False, True], ids=["steep", "grazing"])
def test_corrected_hit_point_contains_the_exact_hit(prec, grazing):
    rng = np.random.default_rng(21 + grazing)
    o, d, p0, p1, p2 = random_cases(rng, 300, prec, grazing=grazing)
    # The pbrt counterexample is included.
    case = _p_error_case(prec)
    o, d, p0, p1, p2 = (
        np.vstack([a, c[None]]) for a, c in zip((o, d, p0, p1, p2), case, strict=True)
    )
    h = intersect_triangle(o, d, prec.infinity, p0, p1, p2)
    p, err = hit_point_from_t(o, d, h)
    assert p.dtype == err.dtype == prec.dtype and h.hit[-1]
    assert np.isnan(p[~h.hit]).all() and np.isnan(err[~h.hit]).all()
    for i in np.flatnonzero(h.hit):
        _, t_exact, _ = exact_hit(o[i], d[i], p0[i], p1[i], p2[i])
        x = _exact_point(o[i], d[i], t_exact)
        assert all(in_box(x[k], p[i][k], err[i][k]) for k in range(3)), i


# --------------------------------------------------------------------------------------------
# Watertightness: shared edges and vertex fans on an exact grid
# --------------------------------------------------------------------------------------------


def _grid(rng, magnitude, prec):
    """A float grid step g and a base point B (grid multiples near ``magnitude``) such that
    every B + i g, |i| < 2^10, and their sums and differences below are exact."""
    bits = prec.significand_bits
    e = int(np.floor(np.log2(magnitude))) - (bits - 13)
    g = 2.0**e
    base = np.round(rng.uniform(0.5, 1, 3) * magnitude / g) * g * rng.choice([-1, 1], 3)
    return g, base


def _exact_ray_through(rng, point, g, grazing, normal_int):
    """A ray with a small-integer direction through ``point`` exactly: o = P - s d.

    The direction is the (rounded, small-integer) normal plus noise, or for grazing rays a
    tangent scaled by 32 plus the normal (about 0.3 degrees to the surface).
    """
    nf = np.round(normal_int / np.abs(normal_int).max() * 8).astype(np.int64)
    if grazing:
        tang = np.cross(nf, rng.integers(-4, 5, 3))
        if not tang.any():
            tang = np.cross(nf, [1, 2, 3])
        dir_int = tang * 32 + nf * rng.choice([-1, 1])
    else:
        dir_int = nf * rng.choice([-1, 1]) + rng.integers(-2, 3, 3)
    if not dir_int.any():
        dir_int = nf
    s = rng.integers(1, 64) * g
    return point - s * dir_int, dir_int.astype(np.float64)


def _edge_cases(prec, magnitude, grazing, n=60, seed=0):
    rng = np.random.default_rng(seed)
    dt = prec.dtype
    rows = []
    while len(rows) < n:
        g, base = _grid(rng, magnitude, prec)
        a = base + g * rng.integers(-64, 65, 3) * 4
        e = rng.integers(-16, 17, 3) * 4
        if not e.any():
            continue
        b = a + g * e
        k = rng.integers(1, 4)
        on_edge = a + g * e * k / 4  # exact: multiples of g by construction
        side = rng.integers(-64, 65, 3) * 2
        c = on_edge + g * side
        r = on_edge - g * side + g * rng.integers(-2, 3, 3)
        normal_int = np.cross(e, side)
        if not normal_int.any():
            continue
        o, dvec = _exact_ray_through(rng, on_edge, g, grazing, normal_int)
        rows.append((o, dvec, a, b, c, r, on_edge))
    arr = [np.array([row[j] for row in rows]) for j in range(7)]
    return [x.astype(dt) for x in arr], arr


@pytest.mark.parametrize("prec", PRECS, ids=str)
@pytest.mark.parametrize("magnitude", [1.0, 1e3, 1e5, 1e8])
@pytest.mark.parametrize("grazing", [False, True], ids=["steep", "grazing"])
def test_watertight_shared_edge(prec, magnitude, grazing):
    (o, d, a, b, c, r, pt), exact64 = _edge_cases(prec, magnitude, grazing, seed=int(magnitude))
    # The construction is exact in the working dtype: the ray passes through the edge point.
    assert all(np.array_equal(x, y) for x, y in zip((o, d, a, b, c, r, pt), exact64, strict=True))
    inf = prec.infinity
    h1 = intersect_triangle(o, d, inf, a, b, c)
    h2 = intersect_triangle(o, d, inf, b, a, r)
    checked = 0
    for i in range(len(o)):
        # Must-hit: the exact crossing is on the shared edge with the two far vertices on
        # opposite sides as seen along the ray (each closed triangle is hit exactly).
        hit1, t1, u1 = exact_hit(o[i], d[i], a[i], b[i], c[i])
        hit2, t2, u2 = exact_hit(o[i], d[i], b[i], a[i], r[i])
        if not (hit1 and hit2) or (sum(u1) > 0) != (sum(u2) > 0):
            continue
        checked += 1
        assert h1.hit[i] or h2.hit[i], (i, o[i], d[i])
    assert checked >= len(o) // 2


def _fan_cases(prec, magnitude, grazing, n=40, k=7, seed=0):
    rng = np.random.default_rng(seed)
    rows = []
    while len(rows) < n:
        g, base = _grid(rng, magnitude, prec)
        v = base + g * rng.integers(-64, 65, 3) * 4
        # A ring around v in a random integer frame, slightly non-planar.
        u1 = rng.integers(-3, 4, 3)
        u2 = np.cross(u1, rng.integers(-3, 4, 3))
        if not u1.any() or not u2.any():
            continue
        normal_int = np.cross(u1, u2)
        ang = np.sort(rng.uniform(0, 2 * np.pi, k))
        if np.diff(np.append(ang, ang[0] + 2 * np.pi)).max() > 2.5:
            continue
        rad = rng.uniform(4, 16, k)
        ring = [
            v
            + g
            * (
                np.round(rad[j] * np.cos(ang[j]) * 4) * u1
                + np.round(rad[j] * np.sin(ang[j]) * 4) * (u2 // np.gcd.reduce(u2))
                + rng.integers(-1, 2, 3)
            )
            for j in range(k)
        ]
        o, dvec = _exact_ray_through(rng, v, g, grazing, normal_int)
        rows.append((o, dvec, v, np.array(ring)))
    return rows


def _surrounds(o, d, v, ring) -> bool:
    """Exactly: the ring, projected along d, winds once around v with consistent turn."""
    dq, vq = qv(d), qv(v)
    signs = []
    for j in range(len(ring)):
        a, b = sub(qv(ring[j]), vq), sub(qv(ring[(j + 1) % len(ring)]), vq)
        s = dot(dq, cross(a, b))
        signs.append(s)
    return all(s > 0 for s in signs) or all(s < 0 for s in signs)


@pytest.mark.parametrize("prec", PRECS, ids=str)
@pytest.mark.parametrize("magnitude", [1.0, 1e3, 1e5, 1e8])
@pytest.mark.parametrize("grazing", [False, True], ids=["steep", "grazing"])
def test_watertight_vertex_fan(prec, magnitude, grazing):
    dt = prec.dtype
    checked = 0
    for o, d, v, ring in _fan_cases(prec, magnitude, grazing, seed=int(magnitude) + 1):
        o32, d32, v32, ring32 = o.astype(dt), d.astype(dt), v.astype(dt), ring.astype(dt)
        assert np.array_equal(o32, o) and np.array_equal(ring32, ring)
        if not _surrounds(o, d, v, ring):
            continue
        checked += 1
        k = len(ring)
        hits = intersect_triangle(
            np.broadcast_to(o32, (k, 3)),
            d32,
            prec.infinity,
            v32,
            ring32,
            np.roll(ring32, -1, axis=0),
        )
        assert hits.hit.any(), (o, d, v, ring)
    assert checked >= 10


# --------------------------------------------------------------------------------------------
# The optimised kernel against a straightforward vectorised reference, bit for bit
# --------------------------------------------------------------------------------------------


def _ref_dop(a, b, c, d, prec):
    """pbrt-v4 DifferenceOfProducts as the plain composition of exact fmas."""
    from robustray import _eft

    w = c * d
    return _eft.fma(a, b, -w, prec) + _eft.fma(-c, d, w, prec)


def _ref_cross(a, b, prec, form):
    ax, ay, az = a[:, 0], a[:, 1], a[:, 2]
    bx, by, bz = b[:, 0], b[:, 1], b[:, 2]
    if form == "v4":
        return [
            _ref_dop(ay, bz, az, by, prec),
            _ref_dop(az, bx, ax, bz, prec),
            _ref_dop(ax, by, ay, bx, prec),
        ]
    A = [v.astype(np.float64) for v in (ax, ay, az)]
    B = [v.astype(np.float64) for v in (bx, by, bz)]
    c = [A[1] * B[2] - A[2] * B[1], A[2] * B[0] - A[0] * B[2], A[0] * B[1] - A[1] * B[0]]
    return [x.astype(prec.dtype) for x in c]


def _reference_kernel(o, d, tmax, p0, p1, p2, prec, form, bounds):
    """The kernel as it was before the performance pass: full (N, 3) broadcasts, a per-ray
    fancy-index permutation, DifferenceOfProducts from two emulated fmas, no chunking and
    no compaction. Returns the TriangleHits fields as a dict."""
    n = max([a.shape[0] for a in (o, d, p0, p1, p2) if a.ndim == 2] + [np.size(tmax)])
    o, d, p0, p1, p2 = (np.broadcast_to(a, (n, 3)) for a in (o, d, p0, p1, p2))
    tmax = np.broadcast_to(tmax, (n,))
    dt = prec.dtype
    with np.errstate(all="ignore"):
        nz = _ref_cross(p2 - p0, p1 - p0, prec, form)
        degenerate = nz[0] * nz[0] + nz[1] * nz[1] + nz[2] * nz[2] == 0
        if form == "v3":
            dpdu, dpdv = (p1 - p2) - (p0 - p2), -(p1 - p2)
            u = _ref_cross(dpdu, dpdv, prec, form)
            degenerate &= u[0] * u[0] + u[1] * u[1] + u[2] * u[2] == 0
        alive = ~degenerate
        r = np.arange(n)
        ad = np.abs(d)
        kz = np.where(
            ad[:, 0] > ad[:, 1],
            np.where(ad[:, 0] > ad[:, 2], 0, 2),
            np.where(ad[:, 1] > ad[:, 2], 1, 2),
        )
        kx = (kz + 1) % 3
        ky = (kx + 1) % 3

        def perm(a):
            return a[r, kx], a[r, ky], a[r, kz]

        dx, dy, dz = perm(d)
        x0, y0, z0 = perm(p0 - o)
        x1, y1, z1 = perm(p1 - o)
        x2, y2, z2 = perm(p2 - o)
        sx, sy, sz = -dx / dz, -dy / dz, prec.type(1) / dz
        x0, y0 = x0 + sx * z0, y0 + sy * z0
        x1, y1 = x1 + sx * z1, y1 + sy * z1
        x2, y2 = x2 + sx * z2, y2 + sy * z2
        if form == "v4":
            e0 = _ref_dop(x1, y2, y1, x2, prec)
            e1 = _ref_dop(x2, y0, y2, x0, prec)
            e2 = _ref_dop(x0, y1, y0, x1, prec)
        else:
            e0, e1, e2 = x1 * y2 - y1 * x2, x2 * y0 - y2 * x0, x0 * y1 - y0 * x1
        if prec is FLOAT32:
            fire = (e0 == 0) | (e1 == 0) | (e2 == 0)
            X0, Y0, X1, Y1, X2, Y2 = (v.astype(np.float64) for v in (x0, y0, x1, y1, x2, y2))
            e0 = np.where(fire, (Y2 * X1 - X2 * Y1).astype(dt), e0)
            e1 = np.where(fire, (Y0 * X2 - X0 * Y2).astype(dt), e1)
            e2 = np.where(fire, (Y1 * X0 - X1 * Y0).astype(dt), e2)
        neg = (e0 < 0) | (e1 < 0) | (e2 < 0)
        pos = (e0 > 0) | (e1 > 0) | (e2 > 0)
        alive &= ~(neg & pos)
        det = e0 + e1 + e2
        alive &= det != 0
        z0, z1, z2 = z0 * sz, z1 * sz, z2 * sz
        ts = e0 * z0 + e1 * z1 + e2 * z2
        alive &= ~((det < 0) & ((ts >= 0) | (ts < tmax * det)))
        alive &= ~((det > 0) & ((ts <= 0) | (ts > tmax * det)))
        inv = prec.type(1) / det
        b0, b1, b2, t = e0 * inv, e1 * inv, e2 * inv, ts * inv
        delta_t = np.full(n, np.nan, dt)
        if bounds:
            g2, g3, g5 = prec.gamma(2), prec.gamma(3), prec.gamma(5)

            def mx(a, b, c):
                return np.maximum(np.abs(a), np.maximum(np.abs(b), np.abs(c)))

            mz, mxx, my, me = mx(z0, z1, z2), mx(x0, x1, x2), mx(y0, y1, y2), mx(e0, e1, e2)
            dz_, dx_, dy_ = g3 * mz, g5 * (mxx + mz), g5 * (my + mz)
            de = prec.type(2) * (g2 * mxx * my + dy_ * mxx + dx_ * my)
            delta_t = prec.type(3) * (g3 * me * mz + de * mz + dz_ * me) * np.abs(inv)
            alive &= ~(t <= delta_t)
        t0, t1, t2 = b0[:, None] * p0, b1[:, None] * p1, b2[:, None] * p2
        p = t0 + t1 + t2
        err = prec.gamma(7) * (np.abs(t0) + np.abs(t1) + np.abs(t2))
        if not bounds:
            err = np.full((n, 3), np.nan, dt)
        miss = ~alive
        nan = dt.type(np.nan)
        return dict(
            hit=alive,
            t=np.where(miss, dt.type(np.inf), t),
            delta_t=np.where(miss, nan, delta_t),
            b0=np.where(miss, nan, b0),
            b1=np.where(miss, nan, b1),
            b2=np.where(miss, nan, b2),
            p=np.where(miss[:, None], nan, p),
            p_error=np.where(miss[:, None], nan, err),
        )


def _layouts(rng, prec, n):
    """(name, o, d, tmax, p0, p1, p2) covering every path of the optimised kernel: one
    triangle or one per ray, a shared origin or direction, mixed and uniform permutations,
    few or most rays surviving the sign test, several chunks, exact zeros (double fallback),
    degenerate triangles, non-finite and zero directions, finite and negative tmax."""
    dt = prec.dtype
    o, d, p0, p1, p2 = random_cases(rng, n, prec)
    tmax = np.where(rng.random(n) < 0.3, rng.uniform(-1, 50, n), np.inf).astype(dt)
    # Small integers: many exact zeros of the edge functions (the double fallback), ties of
    # |d| components, degenerate triangles and rays through edges and vertices.
    io = rng.integers(-4, 5, (n, 3)).astype(dt)
    idir = rng.integers(-2, 3, (n, 3)).astype(dt)
    ip = rng.integers(-3, 4, (3, n, 3)).astype(dt)
    special = idir.copy()
    special[rng.random(n) < 0.05] = np.nan
    special[rng.random(n) < 0.05, 0] = np.inf
    tri = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], dt)
    down = np.array([0.25, 0.25, -1], dt)
    yield "per-ray random", o, d, tmax, p0, p1, p2
    yield "per-ray integers", io, idir, tmax, ip[0], ip[1], ip[2]
    yield "per-ray specials", io, special, tmax, ip[0], ip[1], ip[2]
    yield "one triangle, mixed axes", io, idir, tmax, ip[0, 0], ip[1, 0], ip[2, 0]
    yield "one triangle, one origin", io[0], d, tmax, p0[0], p1[0], p2[0]
    yield "one triangle, one direction", io * dt.type(0.1), down, tmax, *tri
    aimed = (rng.uniform(-0.02, 0.6, (n, 3)) * [1, 1, 0]).astype(dt)
    src = np.array([0.2, 0.2, 3], dt)
    yield "one triangle, most rays hit", src, aimed - src, dt.type(np.inf), *tri
    yield (
        "every ray hits",
        np.array([0.2, 0.2, 2], dt),
        np.array([0, 0, -1], dt),
        np.full(n, 5, dt),
        *tri,
    )
    yield "degenerate triangle", io, idir, tmax, ip[0, 0], ip[0, 0], ip[1, 0]
    yield "single ray", o[:1], d[:1], tmax[:1], p0[:1], p1[:1], p2[:1]
    yield "no rays", o[:0], d[:0], tmax[:0], p0[:0], p1[:0], p2[:0]


def _same_bits(a, b):
    a, b = np.asarray(a), np.asarray(b)
    if a.dtype == bool:
        return np.array_equal(a, b)
    nan = np.isnan(a)
    return np.array_equal(nan, np.isnan(b)) and np.array_equal(
        a[~nan].view(_uint(a.dtype.type)), b[~nan].view(_uint(b.dtype.type))
    )


@pytest.mark.parametrize("bounds", [True, False])
@pytest.mark.parametrize("prec", PRECS, ids=str)
@pytest.mark.parametrize("form", FORMS)
def test_bit_exact_against_straightforward_reference(prec, form, bounds):
    """Every field of every ray, bit for bit (NaN where the reference has NaN), over
    ~3 x 10^5 rays per configuration; the main layouts span several chunks."""
    rng = np.random.default_rng([5, len(form), int(bounds), prec.significand_bits])
    n = tri_mod._CHUNK + 7000
    for name, o, d, tmax, p0, p1, p2 in _layouts(rng, prec, n):
        got = intersect_triangle(o, d, tmax, p0, p1, p2, edge_form=form, bounds=bounds)
        ref = _reference_kernel(o, d, tmax, p0, p1, p2, prec, form, bounds)
        for field, want in ref.items():
            have = getattr(got, field)
            assert have.shape == want.shape and have.dtype == want.dtype, (name, field)
            assert _same_bits(have, want), (name, field)


# -- pbrt's deltaT is not an upper bound for long directions ------------------------------------
# Found by tri.t_bound at 10^6 cases (bench/campaign.py triangles): integer coordinates, so
# the inputs are exact; the exact t is 103/104.
_LONG_V = np.array([[8256, 5568, -8192], [8336, 5664, 0], [9472, 7488, -8192]], np.float32)
_LONG_O = np.array([[19048, 22480, -20480]], np.float32)
_LONG_D = np.array([[-10540, -16520, 14336]], np.float32)


def _t_error_over_delta_t(scale_log2, form):
    from fractions import Fraction

    d = (_LONG_D * np.float32(2.0**scale_log2)).astype(np.float32)
    h = intersect_triangle(_LONG_O, d, np.float32(np.inf), *_LONG_V, edge_form=form)
    assert h.hit[0] and h.t.dtype == np.float32
    t_exact = Fraction(103, 104) / Fraction(2) ** scale_log2  # scaling d by 2^k is exact
    return abs(Fraction(float(h.t[0])) - t_exact) / Fraction(float(h.delta_t[0]))


@pytest.mark.parametrize("form", ["v4", "v3"])
def test_delta_t_holds_for_the_same_ray_with_a_short_direction(form):
    # The same geometry with d scaled by 2^-8: the bound holds, with room to spare.
    assert _t_error_over_delta_t(-8, form) < 1


@pytest.mark.xfail(
    strict=True,
    reason="pbrt's deltaT adds z scaled by Sz = 1/d_z (units of t) to x and y (units of "
    "length) in delta_x and delta_y, which assumes |d| <= 1: with |d| = 2.4e4 the t error is "
    "1.13 x deltaT (docs/findings.md, 'Triangle: deltaT is not an upper bound for long "
    "directions')",
)
@pytest.mark.parametrize("form", ["v4", "v3"])
def test_delta_t_bounds_the_t_error_for_a_long_direction(form):
    assert _t_error_over_delta_t(0, form) <= 1


# The float64 case of the same finding, from tri.p_error.corrected at 10^6 cases (random
# family, shrunk to integers): |d| = 2.2e5, exact t = 14601/14749.
_LONG64_V = np.array([[-13792, 4096, -5568], [-10880, 0, -13568], [-11424, 8192, -12032]], float)
_LONG64_O = np.array([[-82896, -65536, 183700]], float)
_LONG64_D = np.array([[71328, 69632, -195364]], float)


def _long64_t_exact():
    from fractions import Fraction

    p0, p1, p2 = ([Fraction(float(x)) for x in p] for p in _LONG64_V)
    o = [Fraction(float(x)) for x in _LONG64_O[0]]
    d = [Fraction(float(x)) for x in _LONG64_D[0]]
    n = cross(sub(p1, p0), sub(p2, p0))
    return dot(sub(p0, o), n) / dot(d, n)


def _long64_hits(form, t_bound):
    return intersect_triangle(
        _LONG64_O, _LONG64_D, np.inf, *_LONG64_V, edge_form=form, t_bound=t_bound, prec=FLOAT64
    )


@pytest.mark.xfail(
    strict=True,
    reason="pbrt's deltaT assumes |d| <= 1 in float64 too: with |d| = 2.2e5 the t error is "
    "2.47 x deltaT (v4; 2.49 x v3) (docs/findings.md, 'Triangle: deltaT is not an upper bound "
    "for long directions')",
)
@pytest.mark.parametrize("form", ["v4", "v3"])
def test_delta_t_bounds_the_t_error_for_a_long_float64_direction(form):
    from fractions import Fraction

    h = _long64_hits(form, "pbrt")
    assert h.hit[0] and h.delta_t.dtype == np.float64
    assert abs(Fraction(float(h.t[0])) - _long64_t_exact()) <= Fraction(float(h.delta_t[0]))


@pytest.mark.parametrize("form", ["v4", "v3"])
def test_corrected_delta_t_and_its_point_box_hold_for_the_long_float64_direction(form):
    from fractions import Fraction

    t_exact = _long64_t_exact()
    assert t_exact == Fraction(14601, 14749)
    h = _long64_hits(form, "corrected")
    assert h.hit[0] and h.delta_t.dtype == np.float64
    assert abs(Fraction(float(h.t[0])) - t_exact) <= Fraction(float(h.delta_t[0]))
    # hit_point_from_t's box, built on the corrected bound, holds the exact point.
    p, p_error = hit_point_from_t(_LONG64_O, _LONG64_D, h, prec=FLOAT64)
    assert p.dtype == p_error.dtype == np.float64
    for k in range(3):
        exact = Fraction(float(_LONG64_O[0, k])) + t_exact * Fraction(float(_LONG64_D[0, k]))
        assert abs(Fraction(float(p[0, k])) - exact) <= Fraction(float(p_error[0, k]))


@pytest.mark.parametrize("form", ["v4", "v3"])
@pytest.mark.parametrize("scale_log2", [-16, -8, 0, 4, 12])
def test_corrected_delta_t_bounds_the_long_direction_case(form, scale_log2):
    from fractions import Fraction

    d = (_LONG_D * np.float32(2.0**scale_log2)).astype(np.float32)
    h = intersect_triangle(
        _LONG_O, d, np.float32(np.inf), *_LONG_V, edge_form=form, t_bound="corrected"
    )
    assert h.hit[0] and h.delta_t.dtype == np.float32
    t_exact = Fraction(103, 104) / Fraction(2) ** scale_log2
    assert abs(Fraction(float(h.t[0])) - t_exact) <= Fraction(float(h.delta_t[0]))


@pytest.mark.parametrize("prec", [FLOAT32, FLOAT64], ids=str)
def test_corrected_delta_t_holds_exactly_over_rescaled_directions(prec):
    # Directions rescaled by 2^-20 .. 2^20 (exact): pbrt's bound fails on long ones, the
    # corrected one must hold on every hit (checked against the exact oracle).
    from harness import oracle
    from harness.families import gen

    rng = np.random.default_rng(7)
    for family in ("random", "sliver"):
        f = gen(family, {}, 3, 0, 1500, prec).flat()
        P = f["vertices"][:, [0, 1, 2]]
        D = (f["directions"] * np.exp2(rng.integers(-20, 21, len(P)))[:, None]).astype(prec.dtype)
        O = f["origins"]
        T = np.full(len(P), np.inf, prec.dtype)
        h = intersect_triangle(O, D, T, P[:, 0], P[:, 1], P[:, 2], t_bound="corrected")
        assert h.delta_t.dtype == prec.dtype
        res = oracle.ray_triangle(O, D, P[:, 0], P[:, 1], P[:, 2], T)
        hits = np.flatnonzero(h.hit)
        assert hits.size > 100
        for i in hits:
            assert res.t[i] is not None
            assert abs(oracle.exact(h.t[i]) - res.t[i]) <= oracle.exact(h.delta_t[i])


def test_t_bound_is_validated():
    with pytest.raises(InvalidArgument, match="t_bound='tight'"):
        intersect_triangle(_LONG_O, _LONG_D, np.float32(1), *_LONG_V, t_bound="tight")
