"""intersect_sphere against the exact oracle: t enclosure, p_error, grazing losses, re-hits.

Every verdict is exact (gmpy2 ``mpq``): the object-space ray is the *exact* image of the
caller's ray under the stored world-to-object matrix M1 (affine, so the parameter t is the
same on both sides), the roots are compared with float endpoints by exact comparisons of
squares, and error boxes are compared with the sphere in rationals. Without a transform the
answers are cross-checked with :func:`harness.oracle.ray_sphere`.

Claims tested (both precisions, both variants unless marked):

- ``sphere.t_bound``: the exact root along the caller's ray lies in
  ``[t_offset + t_low, t_offset + t_high]`` (v4: ``t_offset = 0``; v3 measures t from its
  advanced origin). v3 fails near tangency (pbrt-v3#44): strict xfail.
- ``sphere.p_error``: the object-space box ``p_object +- p_error_object`` meets the exact sphere
  (min over the box of |x|^2 <= r^2 <= max), and the world box ``p +- p_error`` contains the
  exact images (under the stored object-to-world matrix M2) of two witnesses of the object
  box, one inside-or-on and one outside-or-on the sphere, so it meets the exact world sphere
  M2(S) too. Fails in float64 at the poles (pbrt's 1e-5 r fix): strict xfail.
- ``spawn.no_self_hit``: rays spawned from hits (SpawnRay outward, SpawnRayTo toward far
  points) are not reported as hitting the sphere again (pbrt's Reintersect tests, with
  pbrt-v4's randomTransform S T R for the transformed sphere); a reported re-hit is called true
  when the exact object-space ray has a root in (0, tmax]. v3 fails under the transforms:
  strict xfail. On R T S transforms (rotation after a non-uniform scale) pbrt-v4 re-hits too,
  because the stored inverse matrix is not the inverse: pinned counterexamples, strict xfail.
- The grazing loss of the conservative discriminant is measured, and every loss is checked to
  be explained by an enclosure that straddles 0 (the exact discriminant is positive and lies in
  v4's discriminant interval).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from gmpy2 import mpq

from harness.families import gen
from harness.oracle import ray_sphere
from robustray import (
    FLOAT32,
    FLOAT64,
    Transform,
    intersect_sphere,
    rotate,
    scale,
    spawn_ray,
    spawn_ray_to,
    translate,
)
from robustray.shapes import sphere as sph
from robustray.transform import compose

PRECS = [FLOAT32, FLOAT64]
VARIANTS = ["v4", "v3"]


# --------------------------------------------------------------------------------------------
# Exact helpers
# --------------------------------------------------------------------------------------------


def q(x) -> mpq:
    return mpq(float(x))


def exact_matrix(m: np.ndarray) -> list[list[mpq]]:
    if not np.array_equal(m[3], np.array([0, 0, 0, 1], dtype=m.dtype)):
        raise AssertionError("the exact helpers assume an affine matrix (last row 0 0 0 1)")
    return [[q(m[i, j]) for j in range(4)] for i in range(3)]


def apply_point(mq, p) -> list[mpq]:
    return [mq[i][0] * p[0] + mq[i][1] * p[1] + mq[i][2] * p[2] + mq[i][3] for i in range(3)]


def apply_vector(mq, v) -> list[mpq]:
    return [mq[i][0] * v[0] + mq[i][1] * v[1] + mq[i][2] * v[2] for i in range(3)]


def dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def exact_quadratics(o, d, radius, world_to_object: Transform | None):
    """Per ray the exact (a, h, disc) of ``|M1 o + t M1 d|^2 = r^2`` (roots (-h -+ sqrt)/a).

    ``h`` is half of pbrt's b and ``disc = h^2 - a k`` a quarter of pbrt's discriminant.
    """
    n = o.shape[0]
    r = np.broadcast_to(radius, (n,))
    m1 = exact_matrix(world_to_object.m) if world_to_object is not None else None
    out = []
    for i in range(n):
        oq = [q(x) for x in o[i]]
        dq = [q(x) for x in d[i]]
        if m1 is not None:
            oq, dq = apply_point(m1, oq), apply_vector(m1, dq)
        a = dot(dq, dq)
        h = dot(dq, oq)
        k = dot(oq, oq) - q(r[i]) * q(r[i])
        out.append((a, h, h * h - a * k))
    return out


def root_ge(sign, a, h, disc, c) -> bool:
    """Exactly whether ``(-h + sign sqrt(disc)) / a >= c`` (a > 0, disc >= 0)."""
    w = a * c + h
    if sign > 0:
        return w <= 0 or disc >= w * w
    return w <= 0 and disc <= w * w


def root_le(sign, a, h, disc, c) -> bool:
    """Exactly whether ``(-h + sign sqrt(disc)) / a <= c``."""
    w = a * c + h
    if sign > 0:
        return w >= 0 and disc <= w * w
    return w >= 0 or disc >= w * w


def t_violations(hits, quads) -> dict[str, list[int]]:
    """Reported hits whose exact root (the one pbrt chose) is outside the returned interval,
    or that have no exact root at all (exact discriminant < 0)."""
    out = {"no_root": [], "outside": []}
    for i in np.flatnonzero(hits.hit).tolist():
        a, h, disc = quads[i]
        if disc < 0:
            out["no_root"].append(i)
            continue
        sign = -1 if hits.root[i] == 0 else 1
        lo = q(hits.t_offset[i]) + q(hits.t_low[i])
        hi = q(hits.t_offset[i]) + q(hits.t_high[i])
        if not (root_ge(sign, a, h, disc, lo) and root_le(sign, a, h, disc, hi)):
            out["outside"].append(i)
    return out


def box_meets_sphere(p, e, r) -> bool:
    """min over the box p +- e of |x|^2 <= r^2 <= max over it, in rationals."""
    lo2 = hi2 = mpq(0)
    for k in range(3):
        lo, hi = q(p[k]) - q(e[k]), q(p[k]) + q(e[k])
        m = mpq(0) if lo <= 0 <= hi else min(lo * lo, hi * hi)
        lo2 += m
        hi2 += max(lo * lo, hi * hi)
    rr = q(r) * q(r)
    return lo2 <= rr <= hi2


def box_witnesses(p, e):
    """The point of the box p +- e nearest to 0 and the farthest corner (exact)."""
    near, far = [], []
    for k in range(3):
        lo, hi = q(p[k]) - q(e[k]), q(p[k]) + q(e[k])
        near.append(mpq(0) if lo <= 0 <= hi else (lo if lo > 0 else hi))
        far.append(hi if abs(hi) >= abs(lo) else lo)
    return near, far


def in_box(x, p, e) -> bool:
    return all(abs(x[k] - q(p[k])) <= q(e[k]) for k in range(3))


def p_error_violations(hits, radius, object_to_world: Transform | None):
    """Object boxes that miss the sphere, and world boxes that miss a witness's image."""
    n = len(hits)
    r = np.broadcast_to(radius, (n,))
    m2 = exact_matrix(object_to_world.m) if object_to_world is not None else None
    bad_obj, bad_world = [], []
    for i in np.flatnonzero(hits.hit).tolist():
        po, eo = hits.p_object[i], hits.p_error_object[i]
        if not box_meets_sphere(po, eo, r[i]):
            bad_obj.append(i)
        near, far = box_witnesses(po, eo)
        if m2 is not None:
            near, far = apply_point(m2, near), apply_point(m2, far)
        pw, ew = hits.p[i], hits.p_error[i]
        if not (in_box(near, pw, ew) and in_box(far, pw, ew)):
            bad_world.append(i)
    return bad_obj, bad_world


# --------------------------------------------------------------------------------------------
# Case generators
# --------------------------------------------------------------------------------------------


def p_exp(rng, e, size=None):
    """pbrt's test helper pExp(rng, e) = 10^U[-e, e] (positive only)."""
    return 10.0 ** rng.uniform(-e, e, size)


def uniform_sphere(rng, n):
    z = 1 - 2 * rng.random(n)
    rad = np.sqrt(np.maximum(0, 1 - z * z))
    phi = 2 * np.pi * rng.random(n)
    return np.stack([rad * np.cos(phi), rad * np.sin(phi), z], axis=1)


def random_transform(rng, prec, variant="v4", order="pbrt"):
    """pbrt-v4 ``randomTransform`` (shapes_test.cpp), returned as object-to-world.

    pbrt builds ``t = Transform(); t = t * Scale(pExp(4) x 3); t = t * Translate(+-pExp(8) x 3);
    t = t * Rotate(20 U(-10, 10) degrees, uniform axis)``, so the matrix is S T R: a point is
    rotated first, then translated, then scaled (non-uniformly). The products are ``variant``'s
    (v4: ``InnerProduct`` entries; v3: pbrt-v3's plain sums; :func:`robustray.transform.compose`).

    ``order="rts"`` composes the same factors the other way, R T S (scale first, then rotate:
    what a scene file's ``Rotate ... Scale ...`` builds). pbrt's test never makes it; there the
    stored inverse ``S^-1 T^-1 R^T`` is far from the inverse of the stored ``R T S``
    (docs/findings.md, 'Ray/sphere: spawned rays re-hit randomly transformed spheres').
    """
    s = p_exp(rng, 4, 3)
    t = p_exp(rng, 8, 3) * np.where(rng.random(3) < 0.5, -1.0, 1.0)
    axis = uniform_sphere(rng, 1)[0]
    theta = float(20 * rng.uniform(-10, 10))
    dt = prec.type
    factors = [
        scale(s.astype(dt), prec=prec),
        translate(t.astype(dt), prec=prec),
        rotate(theta, axis.astype(dt), prec=prec),
    ]
    if order == "rts":
        factors.reverse()
    elif order != "pbrt":
        raise ValueError(f"order={order!r}")
    eye = np.eye(4, dtype=prec.dtype)
    out = Transform(eye, eye, prec=prec)
    for f in factors:
        out = compose(out, f, variant=variant)
    return out


@pytest.mark.parametrize("prec", PRECS, ids=lambda p: p.name)
def test_random_transform_is_pbrt_v4s_order(prec):
    """Pins the generator to pbrt-v4's randomTransform: the matrix is S T R (m_ij = s_i R_ij,
    m_i3 = s_i t_i, one rounding each) and its inverse R^T T^-1 S^-1; ``order="rts"`` is the
    other order (m_ij = R_ij s_j), the one whose spawned rays re-hit (docs/findings.md)."""
    for seed in range(5):
        draws = np.random.default_rng(seed)
        sv = p_exp(draws, 4, 3).astype(prec.dtype)
        tv = (p_exp(draws, 8, 3) * np.where(draws.random(3) < 0.5, -1.0, 1.0)).astype(prec.dtype)
        axis = uniform_sphere(draws, 1)[0].astype(prec.dtype)
        rot = rotate(float(20 * draws.uniform(-10, 10)), axis, prec=prec)
        otw = random_transform(np.random.default_rng(seed), prec)
        assert otw.m.dtype == otw.m_inv.dtype == prec.dtype
        with np.errstate(all="ignore"):
            assert np.array_equal(otw.m[:3, :3], sv[:, None] * rot.m[:3, :3])
            assert np.array_equal(otw.m[:3, 3], sv * tv)
            assert np.array_equal(otw.m_inv[:3, :3], rot.m_inv[:3, :3] * (prec.type(1) / sv))
            rts = random_transform(np.random.default_rng(seed), prec, order="rts")
            assert np.array_equal(rts.m[:3, :3], rot.m[:3, :3] * sv)
            assert np.array_equal(rts.m_inv[:3, 3], (prec.type(1) / sv) * -tv)
        lo, hi = world_bounds(otw, prec.type(2), prec)
        corners = otw.apply_point(np.array([[-2, -2, -2], [2, 2, 2]], prec.dtype))
        assert lo.dtype == prec.dtype and (lo <= corners).all() and (corners <= hi).all()


def world_bounds(otw: Transform, radius, prec):
    """pbrt ``Sphere::Bounds()``: the object box [-r, r]^3 through ``Transform(Bounds3f)``
    (its 8 corners by the plain point transform, then their union)."""
    r = prec.type(radius)
    corners = np.array(
        [[x, y, z] for x in (-r, r) for y in (-r, r) for z in (-r, r)], dtype=prec.dtype
    )
    w = otw.apply_point(corners)
    return w.min(axis=0), w.max(axis=0)


def reintersect_primaries(
    rng, prec, n_trials, *, transformed: bool, partial: bool, variant="v4", order="pbrt"
):
    """pbrt's TestReintersectConvex setup: one sphere (radius pExp(4)) per trial, origin
    (pExp(8), pExp(8), pExp(8)), target uniform in the sphere's world bounds (pbrt's
    ``bbox.Lerp(t)``), d normalised half the time. Yields (kwargs for intersect_sphere, o, d)
    per trial."""
    dt = prec.type
    for _ in range(n_trials):
        r = p_exp(rng, 4)
        kw = {"radius": dt(r)}
        if partial:
            kw["z_min"] = dt(-r if rng.random() < 0.5 else rng.uniform(-r, r))
            kw["z_max"] = dt(r if rng.random() < 0.5 else rng.uniform(-r, r))
            kw["phi_max"] = 360.0 if rng.random() < 0.5 else float(rng.random() * 360)
        u = rng.random(3)
        if transformed:
            otw = random_transform(rng, prec, variant, order)
            kw["object_from_world"] = otw.inverse()
            lo, hi = world_bounds(otw, r, prec)
            ut = u.astype(dt)
            with np.errstate(all="ignore"):
                # pbrt Bounds3::Lerp: Lerp(t, a, b) = (1 - t) a + t b per axis, in Float.
                target = ((dt(1) - ut) * lo + ut * hi).astype(np.float64)
        else:
            target = (2 * u - 1) * r
        o = p_exp(rng, 8, 3)
        d = target - o
        if rng.random() < 0.5:
            d = d / np.linalg.norm(d)
        yield kw, o.astype(dt)[None], d.astype(dt)[None]


def family_rays(name, params, prec, n, seed=0):
    b = gen(name, params, seed=seed, batch_index=0, n_cases=n, prec=prec)
    s, r = b.origins.shape[:2]
    o = b.origins.reshape(-1, 3)
    d = b.directions.reshape(-1, 3)
    tmax = b.tmax.reshape(-1)
    radius = np.repeat(b.extras["radius"], r)
    centre = np.repeat(b.vertices[:, 0, :], r, axis=0)
    return o, d, tmax, radius, centre, b


# --------------------------------------------------------------------------------------------
# sphere.t_bound and sphere.p_error on spheres at the origin (families)
# --------------------------------------------------------------------------------------------


def _check_dtypes(h, prec):
    for name in ("t", "t_low", "t_high", "t_offset", "p", "p_error", "p_object", "normal", "phi"):
        assert getattr(h, name).dtype == prec.dtype, name
    assert h.hit.dtype == np.bool_ and h.root.dtype == np.int8


def _v3_xfail(reason):
    return pytest.param("v3", marks=pytest.mark.xfail(strict=True, reason=reason))


V3_RANDOM = (
    "pbrt-v3's t interval is not an enclosure on pbrt's own random spheres: the double "
    "discriminant is built from the rounded EFloat values (pbrt-v3#44), so once |o|/r is above "
    "~1e2 the cancellation in b^2 - 4ac moves the root by more than the interval's width "
    "(docs/findings.md, Ray/sphere)"
)


@pytest.mark.parametrize("variant", ["v4", _v3_xfail(V3_RANDOM)])
@pytest.mark.parametrize("prec", PRECS, ids=lambda p: p.name)
def test_t_bound_random_family(prec, variant):
    """pbrt-style random spheres: the exact root lies in the returned interval."""
    o, d, tmax, radius, centre, _ = family_rays("sphere_random", {}, prec, 400, seed=1)
    assert not centre.any()
    h = intersect_sphere(o, d, tmax, radius, variant=variant)
    _check_dtypes(h, prec)
    exact = ray_sphere(o, d, centre, radius, tmax)
    quads = exact_quadratics(o, d, radius, None)
    # The helper agrees with the oracle (same exact discriminant, quarter scale).
    assert [qd[2] for qd in quads] == list(exact.disc)
    assert h.hit.sum() > 50
    bad = t_violations(h, quads)
    assert bad == {"no_root": [], "outside": []}, bad


def _per_scene_hits(o, d, tmax, radius, centre, variant):
    """Spheres off the origin: object_from_world = Translate(-centre), one call per ray."""
    prec = FLOAT32 if o.dtype == np.float32 else FLOAT64
    out = []
    for i in range(o.shape[0]):
        wto = translate(-centre[i], prec=prec)
        out.append(
            (
                wto,
                intersect_sphere(
                    o[i], d[i], tmax[i], radius[i], object_from_world=wto, variant=variant
                ),
            )
        )
    return out


def _grazing_violations(prec, variant):
    o, d, tmax, radius, centre, b = family_rays(
        "sphere_tangent", {"near_fraction": 1.0}, prec, 200, seed=2
    )
    n_hit = 0
    bad = {"no_root": [], "outside": []}
    for i, (wto, h) in enumerate(_per_scene_hits(o, d, tmax, radius, centre, variant)):
        _check_dtypes(h, prec)
        n_hit += int(h.hit.sum())
        v = t_violations(h, exact_quadratics(o[i : i + 1], d[i : i + 1], radius[i], wto))
        for k in bad:
            bad[k] += [i] * len(v[k])
    return n_hit, bad


@pytest.mark.parametrize("prec", PRECS, ids=lambda p: p.name)
def test_t_bound_grazing_v4(prec):
    """Rays one lattice step off exact tangency: v4's interval still encloses the root."""
    n_hit, bad = _grazing_violations(prec, "v4")
    assert n_hit > 0
    assert bad == {"no_root": [], "outside": []}, bad


@pytest.mark.xfail(
    strict=True,
    reason="pbrt-v3 Quadratic(EFloat) ignores the coefficients' error in its double "
    "discriminant (pbrt-v3#44): near tangency the t interval misses the exact root or the "
    "ray has no exact root at all (docs/findings.md, Ray/sphere)",
)
@pytest.mark.parametrize("prec", PRECS, ids=lambda p: p.name)
def test_t_bound_grazing_v3(prec):
    n_hit, bad = _grazing_violations(prec, "v3")
    assert n_hit > 0
    assert bad == {"no_root": [], "outside": []}, bad


# --------------------------------------------------------------------------------------------
# The conservative discriminant's losses: measured, and each one explained
# --------------------------------------------------------------------------------------------


def v4_discriminant(o, d, radius, prec, world_to_object=None):
    """v4's discriminant interval for each ray (pbrt's scale: 4 (h^2 - a k))."""
    if world_to_object is None:
        eye = np.eye(4, dtype=prec.dtype)
        world_to_object = Transform(eye, eye, prec=prec)
    with np.errstate(all="ignore"):
        oi, di = sph._object_ray_v4(o, d, world_to_object)
        a, b, _ = sph._coefficients_v4(oi, di, radius, prec)
        return sph._discriminant_v4(oi, di, a, b, radius, prec)


def loss_report(o, d, tmax, radius, prec, variant):
    """(exact hits, hits lost, losses not explained by a straddling discriminant enclosure)."""
    centre = np.zeros(3, dtype=prec.dtype)
    ex = ray_sphere(o, d, centre, radius, tmax)
    true = ex.first_root >= 0
    h = intersect_sphere(o, d, tmax, radius, variant=variant)
    lost = np.flatnonzero(true & ~h.hit)
    unexplained = []
    if variant == "v4" and lost.size:
        disc = v4_discriminant(o[lost], d[lost], np.broadcast_to(radius, o.shape[:1])[lost], prec)
        for j, i in enumerate(lost.tolist()):
            exact4 = 4 * ex.disc[i]
            lo, hi = float(np.asarray(disc.low)[j]), float(np.asarray(disc.high)[j])
            if not (lo < 0 and q(lo) <= exact4 <= q(hi) and exact4 > 0):
                unexplained.append(i)
    return int(true.sum()), int(lost.size), unexplained


def grazing_rays(rng, prec, n, delta_min=1e-12, delta_max=1e-1, distance=(2.0, 1e4)):
    """Rays from distance D (log-uniform, in radii) aimed at impact parameter
    b = r (1 - delta) (delta log-uniform): true grazing hits, decided exactly afterwards."""
    r = np.ones(n)
    dist = 10 ** rng.uniform(np.log10(distance[0]), np.log10(distance[1]), n)
    u = uniform_sphere(rng, n)
    o = u * dist[:, None]
    e = np.cross(u, uniform_sphere(rng, n))
    e /= np.linalg.norm(e, axis=1)[:, None]
    delta = 10 ** rng.uniform(np.log10(delta_min), np.log10(delta_max), n)
    aim = e * (r * (1 - delta))[:, None]
    dt = prec.type
    return o.astype(dt), (aim - o).astype(dt), np.full(n, np.inf, dt), dt(1), delta


@pytest.mark.parametrize("variant", VARIANTS)
@pytest.mark.parametrize("prec", PRECS, ids=lambda p: p.name)
def test_grazing_losses_are_conservative(prec, variant):
    """Every true hit v4 loses has a discriminant enclosure that straddles 0 around the
    positive exact value; the loss rate itself is a measurement (bench/sphere.py --rates)."""
    rng = np.random.default_rng(5)
    o, d, tmax, r, _ = grazing_rays(rng, prec, 400)
    true, lost, unexplained = loss_report(o, d, tmax, r, prec, variant)
    assert true > 300
    assert unexplained == []
    if variant == "v4" and prec is FLOAT32:
        assert lost > 0  # the conservative test does reject some true grazing hits


@pytest.mark.parametrize("prec", PRECS, ids=lambda p: p.name)
def test_v4_discriminant_encloses_exact(prec):
    """v4's interval discriminant contains the exact 4 (h^2 - a k) on random and grazing rays."""
    rng = np.random.default_rng(6)
    o, d, tmax, r, _ = grazing_rays(rng, prec, 200)
    o2, d2, tmax2, radius2, centre2, _ = family_rays("sphere_random", {}, prec, 200, seed=3)
    for oo, dd, rr in ((o, d, r), (o2, d2, radius2)):
        disc = v4_discriminant(oo, dd, rr, prec)
        quads = exact_quadratics(oo, dd, rr, None)
        for i, (_, _, qd) in enumerate(quads):
            lo, hi = float(np.asarray(disc.low)[i]), float(np.asarray(disc.high)[i])
            assert q(lo) <= 4 * qd <= q(hi), i


# --------------------------------------------------------------------------------------------
# sphere.p_error
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("variant", VARIANTS)
@pytest.mark.parametrize("prec", PRECS, ids=lambda p: p.name)
def test_p_error_random_family(prec, variant):
    o, d, tmax, radius, _, _ = family_rays("sphere_random", {}, prec, 400, seed=4)
    h = intersect_sphere(o, d, tmax, radius, variant=variant)
    assert h.hit.sum() > 50
    bad_obj, bad_world = p_error_violations(h, radius, None)
    assert bad_obj == [] and bad_world == []


@pytest.mark.parametrize("variant", VARIANTS)
@pytest.mark.parametrize("prec", PRECS, ids=lambda p: p.name)
def test_t_and_p_error_random_transforms(prec, variant):
    """pbrt-v4 randomTransform spheres: t (v4) and p_error (both) through the transforms."""
    rng = np.random.default_rng(11)
    n_hit = 0
    for kw, o, d in reintersect_primaries(rng, prec, 60, transformed=True, partial=False):
        h = intersect_sphere(o, d, prec.infinity, variant=variant, **kw)
        _check_dtypes(h, prec)
        if not h.hit.any():
            continue
        n_hit += 1
        wto = kw["object_from_world"]
        bad_obj, bad_world = p_error_violations(h, kw["radius"], wto.inverse())
        assert bad_obj == [] and bad_world == []
        if variant == "v4":
            quads = exact_quadratics(o, d, kw["radius"], wto)
            assert t_violations(h, quads) == {"no_root": [], "outside": []}
    assert n_hit > 10


POLE = (
    "pbrt's pole fix x = 1e-5 r (when the refined x = y = 0) moves the point 5e-11 r off the "
    "sphere, far beyond gamma(5)|p| in double precision (docs/findings.md, Ray/sphere)"
)


@pytest.mark.parametrize(
    "prec",
    [FLOAT32, pytest.param(FLOAT64, marks=pytest.mark.xfail(strict=True, reason=POLE))],
    ids=lambda p: p.name,
)
@pytest.mark.parametrize("variant", VARIANTS)
def test_p_error_at_the_poles(prec, variant):
    dt = prec.type
    o = np.array([[0, 0, -3], [0, 0, 7], [0, 0, 0.25]], dt)
    d = np.array([[0, 0, 1], [0, 0, -2], [0, 0, 1]], dt)
    h = intersect_sphere(o, d, prec.infinity, dt(2), variant=variant)
    assert h.hit.all()
    bad_obj, bad_world = p_error_violations(h, dt(2), None)
    assert bad_obj == [] and bad_world == []


# --------------------------------------------------------------------------------------------
# spawn.no_self_hit: pbrt's FullSphere / PartialSphere.Reintersect
# --------------------------------------------------------------------------------------------


def faceforward(v, n):
    return np.where((np.sum(v * n, axis=1) < 0)[:, None], -v, v)


def exact_root_in_range(quad, tmax) -> bool:
    """Exactly whether the ray has a root t with 0 < t <= tmax (a true hit of the sphere)."""
    a, h, disc = quad
    if disc < 0:
        return False
    for sign in (-1, 1):
        above_zero = not root_le(sign, a, h, disc, mpq(0))
        if above_zero and (np.isinf(tmax) or root_le(sign, a, h, disc, q(tmax))):
            return True
    return False


def spawned_rays(h, rng, n_dirs, prec, variant):
    """pbrt-v4 TestReintersectConvex's spawned rays from hit 0 of ``h``: SpawnRay(w) with
    w = FaceForward(uniform, n), and SpawnRayTo(p + FaceForward(p2 - p, n)) for p2 = pExp(8)^3
    (tMax = 1 in v4's test, 1 - ShadowEpsilon from v3's SpawnRayTo)."""
    dt = prec.type
    p, e, n = h.p[:1], h.p_error[:1], h.normal[:1]
    w = faceforward(uniform_sphere(rng, n_dirs).astype(dt), n)
    rep = (np.repeat(p, n_dirs, 0), np.repeat(e, n_dirs, 0), np.repeat(n, n_dirs, 0))
    so, sd, st = spawn_ray(*rep, w)
    p2 = p_exp(rng, 8, (n_dirs, 3)).astype(dt)
    w2 = faceforward(p2 - p, n)
    to, td, tt = spawn_ray_to(*rep, p + w2)
    if variant == "v4":
        tt = np.ones_like(tt)  # pbrt-v4's test uses tMax = 1
    return (so, sd, st), (to, td, tt)


def reintersect_failures(
    prec, variant, n_trials, n_dirs, *, transformed, partial, seed, order="pbrt"
):
    """Count spawned rays reported as re-hitting (SpawnRay outward, SpawnRayTo far points),
    and of those, how many truly hit the sphere (an exact root in (0, tmax] of the exact
    object-space ray M1 o + t M1 d; ``exact_root_in_range``)."""
    rng = np.random.default_rng(seed)
    trials = fails = truly = 0
    for kw, o, d in reintersect_primaries(
        rng, prec, n_trials, transformed=transformed, partial=partial, variant=variant, order=order
    ):
        h = intersect_sphere(o, d, prec.infinity, variant=variant, **kw)
        if not h.hit[0]:
            continue
        if not (np.isfinite(h.p).all() and np.isfinite(h.p_error).all()):
            # A hit whose object-space point overflowed (|pHit|^2 > max float in v3 float32
            # on the largest transforms): outside every bound's assumptions; no rays spawned.
            continue
        trials += 1
        for ro, rd, rt in spawned_rays(h, rng, n_dirs, prec, variant):
            again = intersect_sphere(ro, rd, rt, variant=variant, **kw)
            bad = np.flatnonzero(again.hit)
            fails += bad.size
            if bad.size:
                wto = kw.get("object_from_world")
                quads = exact_quadratics(ro[bad], rd[bad], kw["radius"], wto)
                truly += sum(
                    exact_root_in_range(qd, rt[i]) for qd, i in zip(quads, bad, strict=True)
                )
    return trials, fails, truly


_V3_REHIT_UNDER_TRANSFORM = (
    "pbrt-v3 under pbrt-v4's randomTransform (pbrt-v3 has no transformed Reintersect test): "
    "spawned rays are reported as re-hitting tiny spheres translated far from the origin, "
    "some with no exact root at all (Quadratic(EFloat) ignores the coefficients' error, "
    "pbrt-v3#44) and some truly, from an origin the stored inverse matrix puts inside the "
    "sphere (docs/findings.md, 'Ray/sphere: spawned rays re-hit randomly transformed spheres')"
)


def _rehit_params(v3_transformed_xfail_precs):
    """(prec, variant, transformed, partial) ids like 'full-transformed-float32-v3', with a
    strict xfail on v3's transformed case in the given precisions."""
    out = []
    for (transformed, partial), name in (
        ((False, False), "full"),
        ((True, False), "full-transformed"),
        ((False, True), "partial"),
    ):
        for prec in PRECS:
            for variant in VARIANTS:
                xfail = transformed and variant == "v3" and prec in v3_transformed_xfail_precs
                marks = [pytest.mark.xfail(strict=True, reason=_V3_REHIT_UNDER_TRANSFORM)]
                out.append(
                    pytest.param(
                        prec,
                        variant,
                        transformed,
                        partial,
                        marks=marks if xfail else [],
                        id=f"{name}-{prec.name}-{variant}",
                    )
                )
    return out


@pytest.mark.parametrize("prec,variant,transformed,partial", _rehit_params([FLOAT32]))
def test_spawned_rays_do_not_rehit(prec, variant, transformed, partial):
    # Few rays aimed into the world bounds of a transformed sphere hit it (the bounds of a
    # rotated ellipsoid are much larger than it), hence more trials there.
    n_trials = 200 if transformed else 40
    trials, fails, truly = reintersect_failures(
        prec, variant, n_trials, 64, transformed=transformed, partial=partial, seed=21
    )
    assert trials > 5
    assert (fails, truly) == (0, 0)


@pytest.mark.slow
@pytest.mark.parametrize("prec,variant,transformed,partial", _rehit_params(PRECS))
def test_spawned_rays_do_not_rehit_campaign(prec, variant, transformed, partial):
    """pbrt-v4's counts: 1000 trials x 1000 spawned rays of each kind, pbrt-v4's
    randomTransform (S T R) for the transformed sphere."""
    trials, fails, truly = reintersect_failures(
        prec, variant, 1000, 1000, transformed=transformed, partial=partial, seed=22
    )
    assert (fails, truly) == (0, 0)


# --------------------------------------------------------------------------------------------
# The inverse matrix's own error: pinned counterexamples on R T S transforms (pbrt-v4 products)
# --------------------------------------------------------------------------------------------

# Factors of R T S (Rotate(theta, axis) * Translate(t) * Scale(s), composed with pbrt-v4's
# InnerProduct matrix products) and the primary ray, found by the campaign's former R T S
# generator (seed 22: trial 914 in float32, trial 64 in float64), stored as exact hex floats
# in rts_cases.json beside this file.
RTS_CASES = json.loads((Path(__file__).parent / "rts_cases.json").read_text())


def rts_case(prec, variant="v4"):
    """(object-to-world, intersect_sphere kwargs, primary hit) of the pinned R T S case."""
    c = RTS_CASES[prec.name]

    def vec(xs):
        return np.array([float.fromhex(x) for x in xs], dtype=prec.dtype)

    eye = np.eye(4, dtype=prec.dtype)
    otw = Transform(eye, eye, prec=prec)
    for f in (
        rotate(float.fromhex(c["theta"]), vec(c["axis"]), prec=prec),
        translate(vec(c["translate"]), prec=prec),
        scale(vec(c["scale"]), prec=prec),
    ):
        otw = compose(otw, f, variant="v4")
    kw = {"radius": prec.type(float.fromhex(c["radius"])), "object_from_world": otw.inverse()}
    h = intersect_sphere(vec(c["o"])[None], vec(c["d"])[None], prec.infinity, variant=variant, **kw)
    return otw, kw, h


def exact_affine_inverse(mq):
    """The exact inverse (rationals) of the affine map x -> A x + t given as 3 rows of 4."""
    a = [row[:3] for row in mq]
    det = (
        a[0][0] * (a[1][1] * a[2][2] - a[1][2] * a[2][1])
        - a[0][1] * (a[1][0] * a[2][2] - a[1][2] * a[2][0])
        + a[0][2] * (a[1][0] * a[2][1] - a[1][1] * a[2][0])
    )
    inv = [
        [
            (
                a[(j + 1) % 3][(i + 1) % 3] * a[(j + 2) % 3][(i + 2) % 3]
                - a[(j + 1) % 3][(i + 2) % 3] * a[(j + 2) % 3][(i + 1) % 3]
            )
            / det
            for j in range(3)
        ]
        for i in range(3)
    ]
    t = [row[3] for row in mq]
    return [inv[i] + [-(inv[i][0] * t[0] + inv[i][1] * t[1] + inv[i][2] * t[2])] for i in range(3)]


@pytest.mark.parametrize("prec", PRECS, ids=lambda p: p.name)
def test_rts_rehit_cause_is_the_inverse_matrix(prec):
    """Exact facts of the pinned R T S case, pbrt-v4 arithmetic throughout.

    pbrt's world-space bound holds for the sphere M2(S) of the stored object-to-world matrix
    M2, and the offset origin is exactly outside M2(S); but intersect_sphere tests against
    M1^-1(S), M1 the stored world-to-object matrix, and M1 M2 != I by far more than the
    object-space error box, so the same origin is exactly inside M1^-1(S).
    """
    otw, kw, h = rts_case(prec)
    assert h.hit[0]
    _check_dtypes(h, prec)
    r = q(kw["radius"])
    m1 = exact_matrix(kw["object_from_world"].m)
    m2 = exact_matrix(otw.m)
    # The object box meets S and the world box holds the images under M2 (pbrt's claim).
    assert p_error_violations(h, kw["radius"], otw) == ([], [])
    # The round trip M1 M2 moves the object hit by more than its error box (x component).
    po = [q(x) for x in h.p_object[0]]
    back = apply_point(m1, apply_point(m2, po))
    gap = [abs(back[k] - po[k]) for k in range(3)]
    assert gap[0] > 10 * q(h.p_error_object[0][0])
    # The origin offset along n is outside M2(S) and inside M1^-1(S), exactly.
    n = h.normal[:1]
    o_s, _, _ = spawn_ray(h.p[:1], h.p_error[:1], n, n)
    x = [q(c) for c in o_s[0]]
    m2_inv = exact_affine_inverse(m2)
    assert apply_point(m2_inv, apply_point(m2, po)) == po
    y2, y1 = apply_point(m2_inv, x), apply_point(m1, x)
    assert dot(y2, y2) > r * r
    assert dot(y1, y1) < r * r


_RTS_REHIT = pytest.mark.xfail(
    strict=True,
    reason="pbrt's offset bounds the hit point's error against the sphere of the stored "
    "object-to-world matrix, but the re-intersection uses the stored inverse, which for R T S "
    "transforms (a rotation after a non-uniform scale) is far from the exact inverse: the "
    "offset origin is exactly inside the sphere the intersector sees (docs/findings.md, "
    "'Ray/sphere: spawned rays re-hit randomly transformed spheres')",
)


@_RTS_REHIT
@pytest.mark.parametrize("prec", PRECS, ids=lambda p: p.name)
def test_rts_spawned_rays_do_not_rehit(prec):
    """pbrt-v4 (its products, its sphere, its SpawnRay/SpawnRayTo) on the pinned R T S case."""
    _, kw, h = rts_case(prec)
    assert h.hit[0]
    rng = np.random.default_rng(0)
    again = [
        intersect_sphere(ro, rd, rt, variant="v4", **kw).hit.sum()
        for ro, rd, rt in spawned_rays(h, rng, 64, prec, "v4")
    ]
    assert again == [0, 0]


@_RTS_REHIT
@pytest.mark.slow
def test_rts_spawned_rays_do_not_rehit_campaign():
    """pbrt-v4's counts on R T S transforms (v4 products and sphere, float64, seed 23, where
    three trials re-hit with every spawned ray; float32 and other seeds may pass)."""
    trials, fails, truly = reintersect_failures(
        FLOAT64, "v4", 1000, 1000, transformed=True, partial=False, seed=23, order="rts"
    )
    assert trials > 100
    assert (fails, truly) == (0, 0)
