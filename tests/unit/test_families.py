"""Case families: reproducibility, dtypes, exact constructions, JSON, take(), errors.

Exactness is checked with fractions.Fraction in this file (independently of the
generators' own integer and mpq arithmetic) and, for must_hit, against harness.oracle.
"""

from __future__ import annotations

import json
from fractions import Fraction

import numpy as np
import pytest

from harness.families import FAMILIES, CaseBatch, OperandBatch, batch_from_json, gen
from harness.families._special import (
    BAD_CASE_VERTICES,
    NEAR,
    PBRT_BAD_CASE,
    SLOT_DIRECTION,
    SLOT_ORIGIN,
    SLOT_TMAX,
    SLOT_ZERO_DIRECTION,
    SPECIALS,
)
from harness.families.meshes import AIM_VERTEX
from harness.oracle import ray_sphere, ray_triangle
from robustray.errors import InvalidArgument
from robustray.precision import FLOAT32, FLOAT64
from tests.exact import cross, dot, sub
from tests.golden.family_hashes import batch_arrays

PRECS = [FLOAT32, FLOAT64]
SCENE = sorted(n for n, f in FAMILIES.items() if f.kind == "scene")
OPERAND = sorted(n for n, f in FAMILIES.items() if f.kind == "operand")
N = 200


def F(x) -> Fraction:
    return Fraction(float(x))


def FV(v) -> list[Fraction]:
    return [F(x) for x in v]


def _same_bytes(a, b) -> bool:
    aa, bb = batch_arrays(a), batch_arrays(b)
    return aa.keys() == bb.keys() and all(
        aa[k].dtype == bb[k].dtype
        and aa[k].shape == bb[k].shape
        and aa[k].tobytes() == bb[k].tobytes()
        for k in aa
    )


# ---- reproducibility, dtypes, shapes ------------------------------------------------------------


@pytest.mark.parametrize("name", sorted(FAMILIES))
def test_reproducible_and_seed_dependent(name):
    a = gen(name, {}, 7, 3, N, FLOAT32)
    b = gen(name, {}, 7, 3, N, FLOAT32)
    assert _same_bytes(a, b)
    c = gen(name, {}, 7, 4, N, FLOAT32)
    d = gen(name, {}, 8, 3, N, FLOAT32)
    assert not _same_bytes(a, c) and not _same_bytes(a, d)


@pytest.mark.parametrize("prec", PRECS, ids=lambda p: p.name)
@pytest.mark.parametrize("name", SCENE)
def test_scene_dtypes_and_shapes(name, prec):
    b = gen(name, {}, 1, 0, N, prec)
    s, r = b.tmax.shape
    assert b.n_cases == s * r >= N and b.n_cases - N < r
    for arr in (b.vertices, b.origins, b.directions, b.tmax, *b.extras.values()):
        assert arr.dtype == prec.dtype
    assert b.faces.dtype == np.int32 and b.must_hit.dtype == bool
    assert b.origins.shape == b.directions.shape == (s, r, 3)


@pytest.mark.parametrize("prec", PRECS, ids=lambda p: p.name)
@pytest.mark.parametrize("name", OPERAND)
def test_operand_dtypes(name, prec):
    b = gen(name, {}, 1, 0, N, prec)
    assert b.n_cases == N
    floats = b.float_leaves()
    assert floats and all(a.dtype == prec.dtype for a in floats.values())


# ---- must_hit is true exactly (oracle) ----------------------------------------------------------

ONE_TRIANGLE = ["random", "grazing", "tiny", "sliver", "axis", "nonfinite", "degenerate", "spawned"]


@pytest.mark.parametrize("prec", PRECS, ids=lambda p: p.name)
@pytest.mark.parametrize("name", ONE_TRIANGLE)
def test_single_triangle_must_hit_matches_oracle(name, prec):
    """must_hit is exactly "the oracle says interior and 0 < t <= tmax"."""
    fl = gen(name, {}, 2, 0, 300, prec).flat()
    v = fl["vertices"]
    res = ray_triangle(fl["origins"], fl["directions"], v[:, 0], v[:, 1], v[:, 2], fl["tmax"])
    interior = (res.kind == "interior") & res.in_range
    np.testing.assert_array_equal(fl["must_hit"], interior)


@pytest.mark.parametrize("prec", PRECS, ids=lambda p: p.name)
@pytest.mark.parametrize("name", ["sphere_random", "sphere_far", "sphere_tangent"])
def test_sphere_must_hit_matches_oracle(name, prec):
    b = gen(name, {}, 2, 0, 300, prec)
    fl = b.flat()
    r = np.repeat(b.extras["radius"], b.rays_per_scene)
    res = ray_sphere(fl["origins"], fl["directions"], fl["vertices"][:, 0], r)
    np.testing.assert_array_equal(fl["must_hit"], (res.disc_sign > 0) & res.root_in_range.any(1))
    np.testing.assert_array_equal(b.meta["discriminant_sign"].reshape(-1), res.disc_sign)


# ---- exact constructions (Fraction) -------------------------------------------------------------


@pytest.mark.parametrize("prec", PRECS, ids=lambda p: p.name)
@pytest.mark.parametrize("params", [{}, {"base": "edge", "far_min": 5e7}], ids=["edge", "far"])
def test_edge_point_exactly_on_shared_edge_and_crossing(prec, params):
    name = "far" if params else "edge"
    b = gen(name, params, 3, 0, 60, prec)
    assert b.must_hit.all()
    for s in range(b.n_scenes):
        a, bb, c1, c2 = (FV(b.vertices[s, i]) for i in range(4))
        o, d = FV(b.origins[s, 0]), FV(b.directions[s, 0])
        p = [x + y for x, y in zip(o, d, strict=True)]  # the ray at t = 1
        e = sub(bb, a)
        assert cross(e, sub(p, a)) == [0, 0, 0]  # on the line AB
        lam = dot(sub(p, a), e) / dot(e, e)
        assert 0 < lam < 1  # strictly inside the segment
        v1 = dot(d, cross(e, sub(c1, a)))
        v2 = dot(d, cross(e, sub(c2, a)))
        assert v1 * v2 < 0  # apexes project to opposite sides along d
        assert list(b.faces[1]) == [1, 0, 2 + 1]


def _winding(points2d) -> int:
    """Exact winding number of a closed polygon around (0, 0) (signed crossings of +x axis)."""
    w = 0
    k = len(points2d)
    for i in range(k):
        (x0, y0), (x1, y1) = points2d[i], points2d[(i + 1) % k]
        orient = x0 * y1 - x1 * y0
        if y0 <= 0 < y1 and orient > 0:
            w += 1
        elif y1 <= 0 < y0 and orient < 0:
            w -= 1
    return w


@pytest.mark.parametrize("prec", PRECS, ids=lambda p: p.name)
@pytest.mark.parametrize("fan_size", [3, 6, 12])
def test_vertex_ray_exactly_through_surrounded_vertex(prec, fan_size):
    b = gen("vertex", {"fan_size": fan_size}, 4, 0, 40, prec)
    assert b.must_hit.mean() > 0.9
    for s in range(b.n_scenes):
        v = FV(b.vertices[s, 0])
        o, d = FV(b.origins[s, 0]), FV(b.directions[s, 0])
        assert [x + y for x, y in zip(o, d, strict=True)] == v
        ring = [sub(FV(b.vertices[s, 1 + i]), v) for i in range(fan_size)]
        orient = [dot(d, cross(ring[i], ring[(i + 1) % fan_size])) for i in range(fan_size)]
        helper = [1, 0, 0] if abs(d[0]) <= abs(d[1]) else [0, 1, 0]
        u1 = cross(d, helper)
        u2 = cross(d, u1)
        wind = _winding([(dot(p, u1), dot(p, u2)) for p in ring])
        surrounded = (all(x > 0 for x in orient) or all(x < 0 for x in orient)) and abs(wind) == 1
        assert bool(b.must_hit[s, 0]) == surrounded


@pytest.mark.parametrize("params", [{}, {"quadruple_max": 40, "scale_max": 1e6}])
@pytest.mark.parametrize("prec", PRECS, ids=lambda p: p.name)
def test_sphere_tangent_discriminant_exactly_zero(prec, params):
    # the generator proves the unshifted rays tangent by integer arithmetic (no predicate
    # call); Fractions check it, and the shifted rays' exact signs
    b = gen("sphere_tangent", params, 5, 0, 80, prec)
    signs = set()
    for s in range(b.n_scenes):
        c, r = FV(b.vertices[s, 0]), F(b.extras["radius"][s])
        o, d = FV(b.origins[s, 0]), FV(b.directions[s, 0])
        oc = sub(o, c)
        disc = dot(d, oc) ** 2 - dot(d, d) * (dot(oc, oc) - r * r)
        sign = (disc > 0) - (disc < 0)
        assert sign == b.meta["discriminant_sign"][s, 0]
        if not b.meta["near"][s]:
            assert disc == 0
        signs.add(sign)
    assert signs == {-1, 0, 1}


@pytest.mark.parametrize("prec", PRECS, ids=lambda p: p.name)
def test_grazing_reaches_1e12_and_always_crosses(prec):
    b = gen("grazing", {"theta_min": 1e-12, "theta_max": 2e-12}, 6, 0, 100, prec)
    assert b.must_hit.all()
    theta = b.meta["theta_actual"]
    assert theta.max() < 3e-12 and theta.min() > 0
    # the direction's normal component really is tiny: angle from exact components
    for s in range(0, b.n_scenes, 10):
        d = b.directions[s, 0].astype(np.float64)
        axis = int(b.meta["axis"][s])
        assert np.all(b.vertices[s, :, axis] == 0)  # exact plane x_axis = 0
        assert 0 < abs(d[axis]) / np.linalg.norm(d) < 3e-12


@pytest.mark.parametrize("prec", PRECS, ids=lambda p: p.name)
@pytest.mark.parametrize("base", ["random", "grazing", "edge", "vertex"])
def test_far_scenes_reach_1e8(prec, base):
    b = gen("far", {"base": base, "far_min": 9e7, "far_max": 1e8}, 7, 0, 100, prec)
    centre = np.abs(b.vertices.astype(np.float64)).max(axis=(1, 2))
    assert centre.min() > 5e7
    if base in ("edge", "vertex"):
        assert b.must_hit.all() if base == "edge" else b.must_hit.mean() > 0.9
    else:
        assert b.must_hit.mean() > 0.5


@pytest.mark.parametrize("prec", PRECS, ids=lambda p: p.name)
@pytest.mark.parametrize(("name", "n_bound"), [("box_face", 1), ("box_edge", 2), ("box_corner", 3)])
def test_box_rays_exactly_through_feature(prec, name, n_bound):
    b = gen(name, {"in_plane_fraction": 0.5}, 8, 0, 200, prec)
    lo, hi = b.vertices[:, 0], b.vertices[:, 7]
    assert np.all(lo < hi)
    zero_signs = set()
    for s in range(b.n_scenes):
        o, d = FV(b.origins[s, 0]), FV(b.directions[s, 0])
        p = [x + y for x, y in zip(o, d, strict=True)]
        at_bound = [p[k] in (F(lo[s, k]), F(hi[s, k])) for k in range(3)]
        inside = all(F(lo[s, k]) <= p[k] <= F(hi[s, k]) for k in range(3))
        assert inside and sum(at_bound) >= n_bound
        if b.meta["in_plane"][s]:
            k = int(b.meta["plane_axis"][s])
            assert b.directions[s, 0, k] == 0 and at_bound[k] and o[k] == p[k]
            zero_signs.add(bool(np.signbit(b.directions[s, 0, k])))
    assert zero_signs == {False, True}  # both +0 and -0 in-plane directions occur
    assert b.faces.shape == (12, 3) and b.must_hit.all()


@pytest.mark.parametrize("prec", PRECS, ids=lambda p: p.name)
def test_box_mesh_winds_outward(prec):
    b = gen("box_face", {}, 9, 0, 5, prec)
    v = b.vertices[0].astype(np.float64)
    centre = v.mean(0)
    for f in b.faces:
        n = np.cross(v[f[1]] - v[f[0]], v[f[2]] - v[f[0]])
        assert np.dot(n, v[f[0]] - centre) > 0


@pytest.mark.parametrize("prec", PRECS, ids=lambda p: p.name)
@pytest.mark.parametrize("mesh", ["icosphere", "uv"])
def test_inside_mesh_closed_and_exact_aims(prec, mesh):
    params = {"mesh": mesh, "radius_jitter": 0.3 if mesh == "icosphere" else 5.0}
    b = gen("inside_mesh", params, 10, 0, 64, prec)
    assert b.must_hit.all()
    if mesh == "uv":
        v = b.vertices.reshape(b.n_scenes, 16, 16, 3)
        assert np.array_equal(v[:, :, -1], v[:, :, 0])  # exact seam
        assert np.all(v[:, 0] == np.array([0, 0, 1], prec.dtype))  # exact poles
        assert np.all(v[:, -1] == np.array([0, 0, -1], prec.dtype))
    # every edge is shared by exactly two faces (closed, by index or by coordinates)
    keys = {}
    vv = b.vertices[0]
    for f in b.faces:
        for i in range(3):
            a, c = tuple(vv[f[i]]), tuple(vv[f[(i + 1) % 3]])
            if a != c:
                keys[frozenset((a, c))] = keys.get(frozenset((a, c)), 0) + 1
    assert set(keys.values()) == {2}
    exact = np.flatnonzero(b.meta["exact_aim"].reshape(-1))
    assert exact.size > 0
    fl = b.flat()
    for i in exact[:30]:
        o, d = FV(fl["origins"][i]), FV(fl["directions"][i])
        point = [x + y for x, y in zip(o, d, strict=True)]
        verts = {tuple(FV(x)) for x in fl["vertices"][i]}
        if b.meta["aim_kind"].reshape(-1)[i] == AIM_VERTEX:
            assert tuple(point) in verts
        else:
            assert any(
                [
                    (a + c) / 2
                    for a, c in zip(
                        FV(fl["vertices"][i][f[0]]), FV(fl["vertices"][i][f[1]]), strict=True
                    )
                ]
                == point
                for f in np.concatenate(
                    [b.faces[:, [0, 1]], b.faces[:, [1, 2]], b.faces[:, [2, 0]]]
                )
            )


@pytest.mark.parametrize("prec", PRECS, ids=lambda p: p.name)
def test_degenerate_kinds_are_exactly_degenerate(prec):
    b = gen("degenerate", {}, 11, 0, 100, prec)
    fl = b.flat()
    v = fl["vertices"]
    res = ray_triangle(fl["origins"], fl["directions"], v[:, 0], v[:, 1], v[:, 2], fl["tmax"])
    kind = b.meta["kind"]
    assert np.all(res.kind[kind != NEAR] == "degenerate")
    assert not np.any(res.kind[kind == NEAR] == "degenerate")
    bad = np.flatnonzero(kind == PBRT_BAD_CASE)
    assert bad.size and np.array_equal(b.vertices[bad[0]], BAD_CASE_VERTICES.astype(prec.dtype))
    assert not b.must_hit.any()


def test_tiny_and_sliver_reach_1e6():
    tiny = gen("tiny", {"relative_max": 2e-6}, 12, 0, 100, FLOAT64)
    assert tiny.meta["relative_size"].max() <= 2e-6
    assert tiny.must_hit.mean() > 0.5
    sl = gen("sliver", {"aspect_max": 2e-6}, 12, 0, 100, FLOAT64)
    assert sl.meta["aspect_actual"].max() < 3e-6 and sl.must_hit.mean() > 0.3


def test_axis_directions_have_signed_zeros():
    b = gen("axis", {}, 13, 0, 400, FLOAT32)
    d = b.directions.reshape(-1, 3)
    zeros = d == 0
    assert np.all(zeros.sum(1) >= 1)
    assert np.any(np.signbit(d[zeros])) and np.any(~np.signbit(d[zeros]))
    assert not b.must_hit[b.meta["parallel"]].any()


def test_nonfinite_injects_every_special():
    b = gen("nonfinite", {}, 14, 0, 400, FLOAT32)
    fl = b.flat()
    allv = np.concatenate([fl["origins"], fl["directions"], fl["tmax"][:, None]], 1)
    assert np.isnan(allv).any() and np.isposinf(allv).any() and np.isneginf(allv).any()
    zero_dir = np.all(fl["directions"] == 0, 1)
    assert zero_dir.any() and not fl["must_hit"][zero_dir].any()


@pytest.mark.parametrize("prec", PRECS, ids=lambda p: p.name)
def test_nonfinite_meta_says_where_and_which_special(prec):
    # meta slot / special name the one input that was replaced and its value; every other
    # input is the random family's ray built from the same draws
    from harness.families._spec import batch_rng, draw_numpy
    from harness.families._triangles import random_build

    fam = FAMILIES["nonfinite"]
    full = fam.resolve({"rays_per_scene": 3})
    draws = draw_numpy(fam.draws(full), full, batch_rng("nonfinite", full, 15, 1), 200, 3)
    b = fam.build_from_draws(draws, full, prec)
    clean = random_build(draws, full, prec)

    def inputs(o, d, t):
        return np.concatenate([o.reshape(-1, 3), d.reshape(-1, 3), t.reshape(-1, 1)], 1)

    got = inputs(b.origins, b.directions, b.tmax)
    want = inputs(clean["origins"], clean["directions"], clean["tmax"])
    value = {"nan": np.nan, "+inf": np.inf, "-inf": -np.inf}
    slot, special = b.meta["slot"].reshape(-1), b.meta["special"].reshape(-1)
    assert set(slot.tolist()) == set(range(SLOT_ZERO_DIRECTION + 1))
    assert set(special.tolist()) == set(range(len(SPECIALS))) and set(SPECIALS) == set(value)
    column = {SLOT_ORIGIN + k: k for k in range(3)} | {SLOT_DIRECTION + k: 3 + k for k in range(3)}
    column[SLOT_TMAX] = 6
    for i in range(slot.size):
        if slot[i] == SLOT_ZERO_DIRECTION:
            changed = [3, 4, 5]
            assert np.all(got[i, changed] == 0)
        else:
            changed = [column[slot[i]]]
            np.testing.assert_array_equal(got[i, changed], prec.type(value[SPECIALS[special[i]]]))
        kept = np.setdiff1d(np.arange(7), changed)
        np.testing.assert_array_equal(got[i, kept], want[i, kept])


# ---- operand families ---------------------------------------------------------------------------


@pytest.mark.parametrize("prec", PRECS, ids=lambda p: p.name)
def test_interval_picks_inside_and_adversarial(prec):
    b = gen("interval_operands", {}, 15, 0, 3000, prec)
    a = b.arrays
    low, high, pick, value = a["low"], a["high"], a["pick"], a["value"]
    assert np.all(low <= value) and np.all(value <= high)
    assert np.all((low <= pick) & (pick <= high)) and np.all(np.isfinite(pick))
    assert np.any(pick == low) and np.any(pick == high) and np.any((pick > low) & (pick < high))
    tiny = np.finfo(prec.dtype).tiny
    assert np.any((value != 0) & (np.abs(value) < tiny))  # subnormals
    assert np.any((low < 0) & (high > 0))  # straddling zero
    assert np.any(np.abs(value) > 1e20) and np.any(value < 0) and np.any(value > 0)


def test_interval_pbrt_mix_stays_in_getfloat_range():
    v = gen("interval_operands", {"mix": "pbrt"}, 16, 0, 2000, FLOAT32).arrays["value"]
    assert np.all((np.abs(v) >= 1e-6 * 0.99) & (np.abs(v) <= 1e6 * 1.01))


def test_rounding_chains_and_transforms_shapes():
    c = gen("rounding_chains", {"length_max": 8}, 17, 0, 100, FLOAT32).arrays
    assert c["operands"].shape == (100, 9) and c["ops"].shape == (100, 8)
    assert c["length"].min() >= 1 and c["length"].max() <= 8 and np.all(c["operands"] > 0)
    t = gen("transforms", {}, 17, 0, 100, FLOAT32).arrays
    assert t["matrix"].shape == (100, 4, 4) and np.all(t["matrix"][:, 3] == [0, 0, 0, 1])
    mags = np.abs(t["point"])
    assert mags.min() >= 1e-8 * 0.99 and mags.max() <= 1e8 * 1.01


# ---- JSON round trip and take() -----------------------------------------------------------------


@pytest.mark.parametrize("prec", PRECS, ids=lambda p: p.name)
@pytest.mark.parametrize(
    "name",
    [
        "nonfinite",
        "box_face",
        "inside_mesh",
        "sphere_tangent",
        "spawned",
        "interval_operands",
        "transforms",
    ],
)
def test_json_round_trip_is_bit_exact(name, prec):
    b = gen(name, {}, 18, 0, 40, prec)
    text = json.dumps(b.to_json())
    back = batch_from_json(text)
    assert type(back) is type(b) and _same_bytes(b, back)
    assert back.params == b.params and back.prec is prec and back.family == name


def test_take_selects_flat_cases_and_duplicates_geometry():
    b = gen("inside_mesh", {"rays_per_scene": 4}, 19, 0, 12, FLOAT32)
    assert (b.n_scenes, b.rays_per_scene) == (3, 4)
    t = b.take([5, 5, 11])
    assert (t.n_scenes, t.rays_per_scene, t.n_cases) == (3, 1, 3)
    fl = b.flat()
    for j, i in enumerate([5, 5, 11]):
        assert np.array_equal(t.origins[j, 0], fl["origins"][i])
        assert np.array_equal(t.vertices[j], b.vertices[i // 4])
        assert t.meta["aim_kind"][j, 0] == b.meta["aim_kind"].reshape(-1)[i]
    assert np.array_equal(t.faces, b.faces)
    sph = gen("sphere_far", {"rays_per_scene": 2}, 19, 0, 6, FLOAT32).take([3])
    assert sph.extras["radius"].shape == (1,)
    ops = gen("transforms", {}, 19, 0, 10, FLOAT32).take(np.array([9, 0]))
    assert ops.n_cases == 2 and ops.arrays["matrix"].shape == (2, 4, 4)
    with pytest.raises(InvalidArgument, match="indices"):
        b.take([12])


def test_with_leaves_replaces_and_clears_guarantee():
    b = gen("edge", {}, 20, 0, 3, FLOAT32)
    leaves = b.float_leaves()
    assert set(leaves) == {"vertices", "origins", "directions", "tmax"}
    nb = b.with_leaves({"origins": np.zeros_like(leaves["origins"])})
    assert np.all(nb.origins == 0) and not nb.must_hit.any()
    assert np.array_equal(nb.vertices, b.vertices)
    with pytest.raises(InvalidArgument, match="shape"):
        b.with_leaves({"tmax": np.zeros(3, np.float32)})
    ob = gen("interval_operands", {}, 20, 0, 3, FLOAT32)
    assert set(ob.float_leaves()) == {"value", "error", "low", "high", "pick"}
    assert isinstance(ob.with_leaves({"pick": ob.arrays["low"]}), OperandBatch)


# ---- errors -------------------------------------------------------------------------------------


def test_bad_arguments_name_themselves():
    with pytest.raises(InvalidArgument, match="family='nope'"):
        gen("nope", {}, 0, 0, 10, FLOAT32)
    with pytest.raises(InvalidArgument, match="theta_min"):
        gen("grazing", {"theta_min": -1.0}, 0, 0, 10, FLOAT32)
    with pytest.raises(InvalidArgument, match="no parameter"):
        gen("edge", {"bogus": 1}, 0, 0, 10, FLOAT32)
    with pytest.raises(InvalidArgument, match="prec"):
        gen("edge", {}, 0, 0, 10, np.float32)
    with pytest.raises(InvalidArgument, match="n_cases"):
        gen("edge", {}, 0, 0, 0, FLOAT32)
    with pytest.raises(InvalidArgument, match="base"):
        gen("far", {"base": "box_face"}, 0, 0, 10, FLOAT32)


def test_every_family_documents_its_parameters():
    for f in FAMILIES.values():
        assert f.description and f.kind in ("scene", "operand")
        for p in f.parameters.values():
            assert p.doc and p.describe()
            f.resolve({p.name: p.default})


# ---- exact tier of the must_hit predicates -------------------------------------------------------


def _tri_fraction(p0, p1, p2, o, d, tmax) -> bool:
    """Ray o + t d, 0 < t <= tmax, crosses the open triangle (Fractions, independent)."""
    if not all(np.isfinite([*p0, *p1, *p2, *o, *d, tmax])) and not (
        np.all(np.isfinite([*p0, *p1, *p2, *o, *d])) and tmax == np.inf
    ):
        return False
    if not tmax > 0:
        return False
    qo, qd = FV(o), FV(d)
    a, b, c = sub(FV(p0), qo), sub(FV(p1), qo), sub(FV(p2), qo)
    e = [dot(qd, cross(b, c)), dot(qd, cross(c, a)), dot(qd, cross(a, b))]
    vol = dot(a, cross(b, c))
    if not ((all(x > 0 for x in e) and vol > 0) or (all(x < 0 for x in e) and vol < 0)):
        return False
    return tmax == np.inf or vol / sum(e) <= F(tmax)


def _sphere_fraction(c, r, o, d) -> int:
    if not all(np.isfinite([*c, r, *o, *d])):
        return -1
    qd = FV(d)
    oc = sub(FV(o), FV(c))
    bq = dot(qd, oc)
    cq = dot(oc, oc) - F(r) ** 2
    disc = bq * bq - dot(qd, qd) * cq
    return -1 if disc < 0 else 0 if disc == 0 else (1 if bq < 0 or cq < 0 else -1)


def _lattice_rows(rng, n, k, lo=-2, hi=2):
    """(n, k) small integers scaled by a per-row power of two from subnormal to huge.

    Small lattices make exact zeros (degenerate triangles, rays through edges and
    vertices, tangent spheres) common, so the filter leaves many rows to the exact tier.
    """
    ints = rng.integers(lo, hi, (n, k), endpoint=True).astype(np.float64)
    exp = rng.choice([-1070, -600, -30, 0, 1, 40, 500, 960], n)
    return np.ldexp(ints, exp[:, None])


@pytest.mark.parametrize("seed", [0, 1])
def test_triangle_crossing_exact_tier_matches_fractions(seed):
    from harness.families._exact import triangle_crossing, triangle_crossing_ints

    rng = np.random.default_rng(seed)
    n = 1500
    pos = _lattice_rows(rng, n, 12)
    d = _lattice_rows(rng, n, 3)
    # some directions at another scale than the positions, some rows with extra bits
    d[: n // 4] = np.ldexp(d[: n // 4], 7)
    pos[n // 2 : n // 2 + 100] *= 1.0 + 2.0**-30
    # tmax: +inf, or small dyadics and their neighbours (t is often exactly 1, 1/2, 2)
    t_choices = np.array([np.inf, 0.5, 1.0, 2.0, 3.0, 0.25])
    tmax = rng.choice(t_choices, n)
    nb = rng.integers(-1, 1, n, endpoint=True)
    tmax = np.where(nb < 0, np.nextafter(tmax, 0), np.where(nb > 0, np.nextafter(tmax, 9), tmax))
    # rays through a vertex (boundary) or the interior point (p0 + p1 + 2 p2) / 4 (exact):
    # d = P - O, so t = 1 exactly and tmax = 1 against its lower neighbour decides t <= tmax
    through = slice(n - 300, n)
    p0, p1, p2, o = (pos[:, 3 * k : 3 * k + 3] for k in range(4))
    inner = (p0 + p1 + 2.0 * p2) / 4.0
    at = np.where(rng.integers(0, 4, (n, 1)) == 0, p0, inner)
    d[through] = at[through] - o[through]
    tmax[through] = rng.choice([1.0, np.nextafter(1.0, 0), np.inf], 300)
    # specials: NaN / inf components, zero directions, non-positive tmax
    d[:10] = 0.0
    p0[10:15, 1] = np.nan
    o[15:20, 2] = np.inf
    tmax[20:25] = rng.choice([0.0, -1.0, np.nan], 5)
    want = np.array([_tri_fraction(p0[i], p1[i], p2[i], o[i], d[i], tmax[i]) for i in range(n)])
    assert 0 < want.sum() < n
    assert np.array_equal(triangle_crossing(p0, p1, p2, o, d, tmax), want)
    ok = np.flatnonzero(np.isfinite(pos).all(1) & np.isfinite(d).all(1) & (tmax > 0))
    got = triangle_crossing_ints(p0[ok], p1[ok], p2[ok], o[ok], d[ok], tmax[ok])
    assert got.dtype == bool and np.array_equal(got, want[ok])


@pytest.mark.parametrize("seed", [0, 1])
def test_sphere_crossing_exact_tier_matches_fractions(seed):
    from harness.families._exact import sphere_crossing, sphere_crossing_ints

    rng = np.random.default_rng(seed)
    n = 1500
    x = _lattice_rows(rng, n, 10, -3, 3)
    c, r, o, d = x[:, :3], np.abs(x[:, 3]), x[:, 4:7], x[:, 7:10]
    d[: n // 4] = np.ldexp(d[: n // 4], -9)
    r[n // 2 : n // 2 + 100] *= 1.0 + 2.0**-40
    o[:5, 0] = np.nan
    r[5:10] = np.inf
    want = np.array([_sphere_fraction(c[i], r[i], o[i], d[i]) for i in range(n)], np.int8)
    assert set(want.tolist()) == {-1, 0, 1}
    got = sphere_crossing(c, r, o, d)
    assert got.dtype == np.int8 and np.array_equal(got, want)
    assert np.array_equal(sphere_crossing_ints(c, r, o, d), want)


@pytest.mark.parametrize("prec", PRECS)
def test_inside_mesh_shared_vertices_distance_equals_per_scene(prec):
    # without jitter the face distance is computed once for all scenes: same bits as per scene
    from harness.families.meshes import origin_triangle_distance

    b = gen("inside_mesh", {"rays_per_scene": 2}, 3, 0, 40, prec)
    v = b.vertices.astype(np.float64)
    assert np.all(v == v[:1])
    per_scene = np.min(origin_triangle_distance(*(v[:, b.faces[:, i]] for i in range(3))), 1)
    assert b.meta["closest_face"].tobytes() == per_scene.tobytes()


def test_exact_ints_represent_every_float_exactly():
    from harness.families._exact import exact_ints

    rng = np.random.default_rng(4)
    x = rng.standard_normal((400, 6)) * np.ldexp(1.0, rng.integers(-1074, 1000, (400, 6)))
    x[::7, 2] = 0.0
    x[::11] = 0.0
    x[3] = [5e-324, -5e-324, 1.7e308, 3.0, 2.0**-1074 * 12, 1.0]
    x[5, :3] = np.float32(rng.standard_normal(3))
    ints, emin, width = exact_ints(x)
    for i in range(x.shape[0]):
        scale = Fraction(2) ** int(emin[i])
        assert [Fraction(v) * scale for v in ints[i]] == [F(v) for v in x[i]]
        # width is the row's largest bit length: what the int64 fast paths rely on
        assert max(abs(int(v)).bit_length() for v in ints[i]) == width[i]


@pytest.mark.parametrize("bits", [14, 15, 19, 20, 26])
def test_exact_tier_int64_paths_at_their_width_limits(bits):
    # rows at and just past the widths below which the exact tier computes in int64
    # (triangle 19 bits, sphere 14): extreme coordinates of both signs, Fractions decide
    from harness.families._exact import sphere_crossing_ints, triangle_crossing_ints

    rng = np.random.default_rng(bits)
    n = 400
    top = 2**bits - 1
    x = rng.choice([-top, top, -(top // 2), top - 1, 0, 1], (n, 15)).astype(np.float64)
    x[: n // 2] = rng.integers(-top, top, (n // 2, 15), endpoint=True)
    p0, p1, p2, o, d = (x[:, 3 * k : 3 * k + 3] for k in range(5))
    tmax = rng.choice([np.inf, 1.0, 0.5, 3.0], n)
    want = np.array([_tri_fraction(p0[i], p1[i], p2[i], o[i], d[i], tmax[i]) for i in range(n)])
    assert np.array_equal(triangle_crossing_ints(p0, p1, p2, o, d, tmax), want)
    c, r, so, sd = x[:, :3], np.abs(x[:, 3]), x[:, 4:7], x[:, 7:10]
    swant = np.array([_sphere_fraction(c[i], r[i], so[i], sd[i]) for i in range(n)], np.int8)
    assert np.array_equal(sphere_crossing_ints(c, r, so, sd), swant)


# ---- chunked generation ------------------------------------------------------------------------


@pytest.mark.parametrize("prec", PRECS, ids=lambda p: p.name)
@pytest.mark.parametrize("name", sorted(FAMILIES))
def test_chunked_build_is_byte_identical_to_one_build(name, prec, monkeypatch):
    # Family.generate builds slices of CHUNK_CASES cases (harness.families._spec); every
    # family must give the same bytes as one build over all the draws. Small chunks of an
    # uneven size make several slices and a short last one.
    from harness.families import _spec

    fam = FAMILIES[name]
    full = fam.resolve({})
    r = fam.rays_per_scene(full)
    monkeypatch.setattr(_spec, "CHUNK_CASES", 37 * r)
    chunked = gen(name, {}, 5, 2, 250 * r, prec)
    s = -(-250 * r // r)
    draws = _spec.draw_numpy(fam.draws(full), full, _spec.batch_rng(name, full, 5, 2), s, r)
    whole = fam.build_from_draws(draws, {}, prec, seed=5, batch_index=2)
    assert _same_bytes(chunked, whole)


@pytest.mark.parametrize("dtype", [np.float32, np.float64, np.int64])
def test_sum3_and_norm3_have_the_bits_of_numpy_reductions(dtype):
    # the generators replace np.sum / np.linalg.norm over a size-3 axis by these row helpers
    from harness.families._rows import norm3, sum3

    rng = np.random.default_rng(11)
    if dtype is np.int64:
        x = rng.integers(-(2**40), 2**40, (3000, 3))
    else:
        x = (rng.standard_normal((3000, 3)) * 10.0 ** rng.uniform(-30, 30, (3000, 3))).astype(dtype)
        x[:600] = rng.choice([0.0, -0.0, 1.0, -1.0, np.inf, -np.inf, np.nan], (600, 3))
    rows = [np.ascontiguousarray(x[:, k]) for k in range(3)]
    with np.errstate(all="ignore"):
        assert sum3(*rows).tobytes() == np.sum(x, axis=-1).tobytes()
        if dtype is not np.int64:
            assert norm3(*rows).tobytes() == np.linalg.norm(x, axis=-1).tobytes()


def test_mean3_has_the_bits_of_np_mean():
    from harness.families._common import mean3

    rng = np.random.default_rng(12)
    p = rng.standard_normal((3000, 3, 3)) * 10.0 ** rng.uniform(-300, 300, (3000, 3, 3))
    p[:600] = rng.choice([0.0, -0.0, 1.0, np.inf, -np.inf, np.nan], (600, 3, 3))
    with np.errstate(all="ignore"):
        assert mean3(p).tobytes() == p.mean(axis=1).tobytes()


def test_mod_tau_has_the_bits_of_np_mod():
    import math

    from harness.families._common import TAU, mod_tau

    rng = np.random.default_rng(13)
    edges = [0.0, -0.0, TAU, -TAU, 2 * TAU, math.pi, -math.pi, 3 * math.pi, 5e-324, 1e300]
    x = np.concatenate([rng.uniform(-8, 14, 20000), rng.uniform(-1e-12, 1e-12, 2000), edges])
    x = np.concatenate([x, -x, np.nextafter(x, np.inf), np.nextafter(x, -np.inf), [np.nan, np.inf]])
    with np.errstate(all="ignore"):
        assert mod_tau(x).tobytes() == np.mod(x, TAU).tobytes()


@pytest.mark.parametrize("n_bound", [1, 2, 3])
def test_nth_bound_axis_is_the_stable_argsort_pick(n_bound):
    from harness.families._boxes import nth_bound_axis

    first, j = np.meshgrid(np.arange(3), np.arange(n_bound), indexing="ij")
    first, j = first.ravel(), j.ravel()
    bound = np.zeros((first.size, 3), bool)
    for i in range(n_bound):
        bound[np.arange(first.size), (first + i) % 3] = True
    want = np.argsort(~bound, axis=-1, kind="stable")[np.arange(first.size), j]
    got = nth_bound_axis(first, j, n_bound)
    assert got.dtype == np.int64 and np.array_equal(got, want)


@pytest.mark.parametrize("prec", PRECS, ids=lambda p: p.name)
def test_axis_parallel_rays_must_hit_matches_oracle(prec):
    # ray 0 of a parallel scene is decided by the in-plane argument, the others by the
    # predicate; the oracle decides them all
    fl = gen("axis", {"parallel_fraction": 1.0, "rays_per_scene": 3}, 4, 1, 300, prec).flat()
    v = fl["vertices"]
    res = ray_triangle(fl["origins"], fl["directions"], v[:, 0], v[:, 1], v[:, 2], fl["tmax"])
    np.testing.assert_array_equal(fl["must_hit"], (res.kind == "interior") & res.in_range)


def test_one_scene_adds_the_scene_axis_and_copies_its_inputs():
    vertices = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], np.float32)
    faces = np.array([[0, 1, 2]], np.int32)
    rays = (
        np.array([[0.25, 0.25, 1.0], [2.0, 2.0, 1.0]], np.float32),
        np.array([[0, 0, -1], [0, 0, -1]], np.float32),
        np.array([10, 10], np.float32),
    )
    b = CaseBatch.one_scene("random", FLOAT32, vertices, faces, rays, [True, False])
    assert (b.n_scenes, b.rays_per_scene, b.n_cases) == (1, 2, 2)
    assert b.vertices.shape == (1, 3, 3) and b.origins.shape == (1, 2, 3)
    assert b.must_hit.tolist() == [[True, False]] and b.must_hit.dtype == np.bool_
    assert b.vertices.dtype == np.float32 and b.tmax.dtype == np.float32
    vertices[0, 0] = 7.0
    assert b.vertices[0, 0, 0] == 0.0
