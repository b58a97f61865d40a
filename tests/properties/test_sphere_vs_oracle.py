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
  points) are not reported as hitting the sphere again (pbrt's Reintersect tests).
- The grazing loss of the conservative discriminant is measured, and every loss is checked to
  be explained by an enclosure that straddles 0 (the exact discriminant is positive and lies in
  v4's discriminant interval).
"""

from __future__ import annotations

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


def random_transform(rng, prec):
    """pbrt-v4 ``randomTransform``: Scale(pExp(4) x 3) then Translate(+-pExp(8) x 3) then
    Rotate(20 U(-10, 10) degrees, uniform axis); returned as object-to-world."""
    s = p_exp(rng, 4, 3)
    t = p_exp(rng, 8, 3) * np.where(rng.random(3) < 0.5, -1.0, 1.0)
    axis = uniform_sphere(rng, 1)[0]
    theta = float(20 * rng.uniform(-10, 10))
    dt = prec.type
    return (
        rotate(theta, axis.astype(dt), prec=prec)
        @ translate(t.astype(dt), prec=prec)
        @ scale(s.astype(dt), prec=prec)
    )


def reintersect_primaries(rng, prec, n_trials, *, transformed: bool, partial: bool):
    """pbrt's TestReintersectConvex setup: one sphere (radius pExp(4)) per trial, origin
    (pExp(8), pExp(8), pExp(8)), target uniform in the world bound, d normalised half the
    time. Yields (kwargs for intersect_sphere, o, d) per trial."""
    dt = prec.type
    for _ in range(n_trials):
        r = p_exp(rng, 4)
        kw = {"radius": dt(r)}
        if partial:
            kw["z_min"] = dt(-r if rng.random() < 0.5 else rng.uniform(-r, r))
            kw["z_max"] = dt(r if rng.random() < 0.5 else rng.uniform(-r, r))
            kw["phi_max"] = 360.0 if rng.random() < 0.5 else float(rng.random() * 360)
        corner = rng.uniform(-r, r, 3)
        if transformed:
            otw = random_transform(rng, prec)
            kw["object_from_world"] = otw.inverse()
            target = otw.m.astype(np.float64)[:3, :3] @ corner + otw.m.astype(np.float64)[:3, 3]
        else:
            target = corner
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
        out.append((wto, intersect_sphere(o[i], d[i], tmax[i], radius[i], object_from_world=wto,
                                          variant=variant)))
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
        v = t_violations(h, exact_quadratics(o[i:i + 1], d[i:i + 1], radius[i], wto))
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
    "prec", [FLOAT32, pytest.param(FLOAT64, marks=pytest.mark.xfail(strict=True, reason=POLE))],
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


def reintersect_failures(prec, variant, n_trials, n_dirs, *, transformed, partial, seed):
    """Count spawned rays reported as re-hitting (SpawnRay outward, SpawnRayTo far points),
    and of those, how many the exact oracle says truly cross the sphere (origin inside)."""
    rng = np.random.default_rng(seed)
    dt = prec.type
    trials = fails = truly = 0
    for kw, o, d in reintersect_primaries(rng, prec, n_trials, transformed=transformed,
                                          partial=partial):
        h = intersect_sphere(o, d, prec.infinity, variant=variant, **kw)
        if not h.hit[0]:
            continue
        trials += 1
        p, e, n = h.p, h.p_error, h.normal
        w = faceforward(uniform_sphere(rng, n_dirs).astype(dt), n)
        so, sd, st = spawn_ray(np.repeat(p, n_dirs, 0), np.repeat(e, n_dirs, 0),
                               np.repeat(n, n_dirs, 0), w)
        p2 = p_exp(rng, 8, (n_dirs, 3)).astype(dt)
        w2 = faceforward(p2 - p, n)
        to, td, tt = spawn_ray_to(np.repeat(p, n_dirs, 0), np.repeat(e, n_dirs, 0),
                                  np.repeat(n, n_dirs, 0), p + w2)
        if variant == "v4":
            tt = np.ones_like(tt)  # pbrt-v4's test uses tMax = 1
        for ro, rd, rt in ((so, sd, st), (to, td, tt)):
            again = intersect_sphere(ro, rd, rt, variant=variant, **kw)
            bad = np.flatnonzero(again.hit)
            fails += bad.size
            if bad.size:
                wto = kw.get("object_from_world")
                quads = exact_quadratics(ro[bad], rd[bad], kw["radius"], wto)
                truly += sum(1 for qd in quads if qd[2] > 0)
    return trials, fails, truly


@pytest.mark.parametrize("variant", VARIANTS)
@pytest.mark.parametrize("prec", PRECS, ids=lambda p: p.name)
@pytest.mark.parametrize(
    "transformed,partial", [(False, False), (True, False), (False, True)],
    ids=["full", "full-transformed", "partial"],
)
def test_spawned_rays_do_not_rehit(prec, variant, transformed, partial):
    trials, fails, truly = reintersect_failures(
        prec, variant, 40, 64, transformed=transformed, partial=partial, seed=21
    )
    assert trials > 5
    assert (fails, truly) == (0, 0)


_REHIT_UNDER_TRANSFORM = pytest.mark.xfail(
    strict=True,
    reason="at pbrt-v4's counts (1000 trials x 2000 spawned rays) a few randomly transformed "
    "spheres re-hit with every spawned ray (v3 and v4, float32 and float64; exact "
    "quadratics confirm the re-hits); cause not isolated: docs/findings.md, 'Ray/sphere: "
    "spawned rays re-hit randomly transformed spheres'",
)


@pytest.mark.slow
@pytest.mark.parametrize("variant", VARIANTS)
@pytest.mark.parametrize("prec", PRECS, ids=lambda p: p.name)
@pytest.mark.parametrize("transformed,partial", [
    (False, False),
    pytest.param(True, False, marks=_REHIT_UNDER_TRANSFORM),
    (False, True),
])
def test_spawned_rays_do_not_rehit_campaign(prec, variant, transformed, partial):
    """pbrt-v4's counts: 1000 trials x 1000 spawned rays of each kind."""
    trials, fails, truly = reintersect_failures(
        prec, variant, 1000, 1000, transformed=transformed, partial=partial, seed=22
    )
    assert (fails, truly) == (0, 0)
