"""harness.oracle.crossing against an independent Fraction reference.

The reference (``ref_crossing``) decides one case at a time with ``fractions.Fraction`` and
formulations different from the oracle's: Cramer's rule for the line/plane point of each
face, the apex-side determinant from its definition for edges, an explicit rational frame
perpendicular to the ray and Sunday's crossing-number rule for the fan winding, and, for
closed meshes, ray casting along random integer directions (retried until no crossing lies
on an edge or in a face's plane) in place of the symbolic direction.
"""

from __future__ import annotations

import math
from collections import Counter
from fractions import Fraction

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from oracle_cases import cross, dot, sub

from harness.families import gen
from harness.oracle import crossing
from harness.oracle.crossing import (
    AT_ORIGIN,
    BEHIND_ORIGIN,
    BEYOND_TMAX,
    DEGENERATE_FACE,
    EDGE,
    FAN_NOT_CLOSED,
    FLIPPED_FACE,
    FOLDED,
    IN_PLANE,
    INSIDE_MESH,
    INTERIOR,
    KINDS,
    MESH_NOT_CLOSED,
    MESH_NOT_ORIENTED,
    MISS,
    MIXED_ORIENTATION,
    NO_WINDING,
    NONE,
    NONFINITE,
    OK,
    OPEN_EDGE,
    ORIGIN_ON_SURFACE,
    OUTSIDE,
    PARALLEL_FACE,
    REASONS,
    TMAX_FINITE,
    VERTEX,
    WINDING_NOT_UNIT,
    ZERO_DIRECTION,
)
from robustray import FLOAT32, FLOAT64, InvalidArgument, PrecisionMismatch

DTYPES = [np.float32, np.float64]

# ---- the reference ----------------------------------------------------------------------------


def det3(c0, c1, c2):
    """Determinant of the matrix with columns c0, c1, c2 (cofactor expansion)."""
    return (
        c0[0] * (c1[1] * c2[2] - c2[1] * c1[2])
        - c1[0] * (c0[1] * c2[2] - c2[1] * c0[2])
        + c2[0] * (c0[1] * c1[2] - c1[1] * c0[2])
    )


def sgn(x) -> int:
    return (x > 0) - (x < 0)


def line_plane(o, d, p):
    """(t, (b0, b1, b2)) of the point where o + t d meets the plane of p, by Cramer's rule on
    o + t d = p0 + b1 (p1 - p0) + b2 (p2 - p0); None if d is parallel to the plane."""
    u, v = sub(p[1], p[0]), sub(p[2], p[0])
    mu, mv = tuple(-x for x in u), tuple(-x for x in v)
    rhs = sub(p[0], o)
    den = det3(d, mu, mv)
    if den == 0:
        return None
    t = det3(rhs, mu, mv) / den
    b1 = det3(d, rhs, mv) / den
    b2 = det3(d, mu, rhs) / den
    return t, (1 - b1 - b2, b1, b2)


def in_closed_face(x, p):
    """x (in the plane of the non-degenerate face p) lies in the closed triangle: solve the
    2x2 normal equations for x - p0 = b1 e1 + b2 e2."""
    e1, e2, r = sub(p[1], p[0]), sub(p[2], p[0]), sub(x, p[0])
    a11, a12, a22 = dot(e1, e1), dot(e1, e2), dot(e2, e2)
    r1, r2 = dot(e1, r), dot(e2, r)
    g = a11 * a22 - a12 * a12
    b1 = (r1 * a22 - r2 * a12) / g
    b2 = (a11 * r2 - a12 * r1) / g
    return b1 >= 0 and b2 >= 0 and 1 - b1 - b2 >= 0


def sunday_winding(segments):
    """Winding number of closed 2-D chains (lists of directed segments) around (0, 0)."""
    wn = 0
    for (x1, y1), (x2, y2) in segments:
        left = x1 * y2 - x2 * y1
        if y1 <= 0:
            if y2 > 0 and left > 0:
                wn += 1
        elif y2 <= 0 and left < 0:
            wn -= 1
    return wn


def through_origin(segment):
    """The closed 2-D segment contains (0, 0)."""
    (x1, y1), (x2, y2) = segment
    if (x1, y1) == (0, 0) or (x2, y2) == (0, 0):
        return True
    return x1 * y2 - x2 * y1 == 0 and x1 * x2 + y1 * y2 < 0


def range_reason(t, tmax):
    if t == 0:
        return AT_ORIGIN
    if t < 0:
        return BEHIND_ORIGIN
    return BEYOND_TMAX


def in_range(t, tmax):
    return t > 0 and (math.isinf(tmax) or t <= Fraction(tmax))


def ref_crossing(verts, faces, o, d, tmax, parity=False, seed=0):
    """The answer for one ray: kind, certificates, reason, mesh_reason, windings, face."""
    nf = len(faces)
    used = sorted({int(i) for f in faces for i in f})
    vals = [float(x) for x in (*o, *d)] + [float(x) for i in used for x in verts[i]]
    out = {"winding": NO_WINDING, "mesh_winding": NO_WINDING, "mesh_parity": -1, "face": -1}
    if not all(math.isfinite(x) for x in vals) or math.isnan(tmax) or tmax == -math.inf:
        return {**out, "kind": NONE, "certs": 0, "reason": NONFINITE, "mesh_reason": NONFINITE}
    Q = [tuple(Fraction(float(x)) for x in v) for v in verts]
    o = tuple(Fraction(float(x)) for x in o)
    d = tuple(Fraction(float(x)) for x in d)
    if all(x == 0 for x in d):
        r = ZERO_DIRECTION
        return {**out, "kind": NONE, "certs": 0, "reason": r, "mesh_reason": r}
    pts = [[Q[int(i)] for i in f] for f in faces]
    normals = [cross(sub(p[1], p[0]), sub(p[2], p[0])) for p in pts]
    degenerate = [all(c == 0 for c in n) for n in normals]
    sigma = [0 if degenerate[j] else sgn(dot(d, normals[j])) for j in range(nf)]
    lowest = {}  # position -> lowest vertex index there
    for i in used:
        lowest.setdefault(Q[i], i)

    reasons = []  # the reason of every touched feature
    vertex_cands = []  # (reason, lowest vertex index, winding) per vertex on the line
    cert = {INTERIOR: [], EDGE: [], VERTEX: []}  # certified features' face lists

    # vertices on the ray's line
    for pos, low in sorted(lowest.items(), key=lambda kv: kv[1]):
        if any(c != 0 for c in cross(sub(pos, o), d)):
            continue
        t = dot(sub(pos, o), d) / dot(d, d)
        fan = [(j, pts[j].index(pos)) for j in range(nf) if pos in pts[j]]
        deg = any(degenerate[j] or pts[j].count(pos) > 1 for j, _ in fan)
        n_a, n_b = Counter(), Counter()
        for j, k in fan:
            n_a[pts[j][(k + 1) % 3]] += 1
            n_b[pts[j][(k + 2) % 3]] += 1
        spokes = set(n_a) | set(n_b)
        not_closed = any(n_a[w] + n_b[w] != 2 for w in spokes)
        flipped = any(n_a[w] + n_b[w] == 2 and n_a[w] != 1 for w in spokes)
        parallel = any(not degenerate[j] and sigma[j] == 0 for j, _ in fan)
        # the link A' B' projected on a rational frame perpendicular to d (u = d x e_i,
        # w = d x u), as 2-D segments around the projected vertex (the origin)
        i = min(range(3), key=lambda i: abs(d[i]))
        u = cross(d, tuple(Fraction(int(c == i)) for c in range(3)))
        w = cross(d, u)

        def proj(x, u=u, w=w, pos=pos):
            r = sub(x, pos)
            return dot(r, u), dot(r, w)

        link = [(proj(pts[j][(k + 1) % 3]), proj(pts[j][(k + 2) % 3])) for j, k in fan]
        wind = NO_WINDING
        if all(n_a[w] == n_b[w] for w in spokes) and not any(map(through_origin, link)):
            wind = sunday_winding(link)
        if deg:
            structural = DEGENERATE_FACE
        elif not_closed:
            structural = FAN_NOT_CLOSED
        elif flipped:
            structural = FLIPPED_FACE
        elif parallel:
            structural = PARALLEL_FACE
        elif wind == 0:
            structural = FOLDED
        elif len({sigma[j] for j, _ in fan}) > 1:
            structural = MIXED_ORIENTATION
        elif abs(wind) != 1:
            structural = WINDING_NOT_UNIT
        else:
            structural = OK
        reason = structural if in_range(t, tmax) else range_reason(t, tmax)
        reasons.append(reason)
        vertex_cands.append((reason, low, wind))
        if reason == OK:
            cert[VERTEX].append(min(j for j, _ in fan))

    # faces: interior points, and the edges that line/plane points lie on
    in_plane = False
    edges = {}  # frozenset of the two positions -> t
    for j in range(nf):
        if degenerate[j]:
            continue
        hit = line_plane(o, d, pts[j])
        if hit is None:
            in_plane |= dot(normals[j], sub(o, pts[j][0])) == 0
            continue
        t, b = hit
        if min(b) < 0:
            continue
        zeros = [i for i in range(3) if b[i] == 0]
        if not zeros:
            if in_range(t, tmax):
                cert[INTERIOR].append(j)
            else:
                reasons.append(range_reason(t, tmax))
        elif len(zeros) == 1:
            i = zeros[0]
            edges[frozenset((pts[j][(i + 1) % 3], pts[j][(i + 2) % 3]))] = t
    for key, t in edges.items():
        a, b = sorted(key)
        sides, count, deg, members = [], 0, False, []
        for j in range(nf):
            for k in range(3):
                ends = (pts[j][k], pts[j][(k + 1) % 3])
                if ends[0] != ends[1] and set(ends) == {a, b}:
                    count += 1
                    members.append(j)
                    deg |= degenerate[j]
                    apex = pts[j][(k + 2) % 3]
                    sides.append(sgn(dot(d, cross(sub(b, a), sub(apex, a)))))
        if 1 in sides and -1 in sides:
            structural = OK
        elif deg:
            structural = DEGENERATE_FACE
        elif count == 1:
            structural = OPEN_EDGE
        elif 0 in sides:
            structural = PARALLEL_FACE
        else:
            structural = FOLDED
        reason = structural if in_range(t, tmax) else range_reason(t, tmax)
        reasons.append(reason)
        if reason == OK:
            cert[EDGE].append(min(members))

    # the closed mesh
    loops = any(len(set(p)) < 3 for p in pts)
    directed = Counter((p[k], p[(k + 1) % 3]) for p in pts for k in range(3))
    undirected = Counter(frozenset(e) for e in directed.elements())
    oriented = not loops and all(directed[(b, a)] == 1 for (a, b), c in directed.items() if c == 1)
    oriented &= all(c == 1 for c in directed.values())
    closed = not loops and all(c == 2 for c in undirected.values())
    if not closed:
        mesh_reason = MESH_NOT_CLOSED
    elif not oriented and not parity:
        mesh_reason = MESH_NOT_ORIENTED
    elif any(
        not degenerate[j] and dot(normals[j], sub(o, pts[j][0])) == 0 and in_closed_face(o, pts[j])
        for j in range(nf)
    ):
        mesh_reason = ORIGIN_ON_SURFACE
    else:
        wind, count = ray_cast(o, pts, normals, degenerate, seed)
        if oriented:
            out["mesh_winding"] = wind
        out["mesh_parity"] = count % 2
        if not (wind != 0 if oriented else count % 2 == 1):
            mesh_reason = OUTSIDE
        elif not math.isinf(tmax):
            mesh_reason = TMAX_FINITE
        else:
            mesh_reason = OK

    certs = sum(1 << (k - 1) for k in (INTERIOR, EDGE, VERTEX) if cert[k])
    certs |= (mesh_reason == OK) << (INSIDE_MESH - 1)
    kind = next((k for k in (INTERIOR, EDGE, VERTEX, INSIDE_MESH) if certs >> (k - 1) & 1), NONE)
    if certs & 7:
        reason = OK
    elif reasons:
        reason = min(reasons)
    else:
        reason = IN_PLANE if in_plane else MISS
    if vertex_cands:
        out["winding"] = min(vertex_cands, key=lambda c: (c[0], c[1]))[2]
    if kind in cert:
        out["face"] = min(cert[kind])
    return {**out, "kind": kind, "certs": certs, "reason": reason, "mesh_reason": mesh_reason}


def ray_cast(o, pts, normals, degenerate, seed):
    """(winding, crossings) of a generic ray from o: random integer directions, retried
    until the ray crosses faces only at interior points and lies in no face's plane."""
    rng = np.random.default_rng(seed)
    for _ in range(1000):
        r = tuple(Fraction(int(x)) for x in rng.integers(-(10**6), 10**6, 3))
        wind = count = 0
        generic = any(r)
        for p, n, deg in zip(pts, normals, degenerate, strict=True):
            if deg or not generic:
                continue
            hit = line_plane(o, r, p)
            if hit is None:
                generic = dot(n, sub(o, p[0])) != 0
                continue
            t, b = hit
            if t <= 0 or min(b) < 0:
                continue
            if min(b) == 0:
                generic = False
                continue
            wind += sgn(dot(r, n))
            count += 1
        if generic:
            return wind, count
    raise AssertionError("no generic direction found in 1000 tries")


# ---- constructed scenes on integer lattices ------------------------------------------------


def _frame(d):
    """Integer vectors u, w with u, w and d mutually perpendicular (d nonzero)."""
    e = np.zeros(3, np.int64)
    e[int(np.argmin(np.abs(d)))] = 1
    u = np.cross(d, e)
    return u, np.cross(d, u)


def _direction(rng):
    d = rng.integers(-3, 4, 3)
    if not d.any():
        d[rng.integers(3)] = 1
    return d


def _ray_through(rng, p, d, scale):
    """A ray through the lattice point p (in lattice units of ``scale``): (o, d, tmax)."""
    mode = rng.choice(["through", "through", "through", "reverse", "near", "at", "behind"])
    s = int(rng.integers(1, 4))
    if mode == "near":
        o = p - s * d * scale + rng.integers(-1, 2, 3)
    elif mode == "at":
        o, s = p.copy(), 0
    elif mode == "behind":
        o, s = p + s * d * scale, -s
    elif mode == "reverse":
        o, d = p + s * d * scale, -d
    else:
        o = p - s * d * scale
    t = Fraction(s)
    tmax = rng.choice(["inf", "inf", "t", "below", "above", "zero"])
    tm = {"inf": math.inf, "t": t, "below": t / 2, "above": 2 * t, "zero": 0}[tmax]
    if tmax == "below" and t <= 0:
        tm = math.inf
    return o, d * scale, float(tm)


def fan_case(rng):
    """A fan of k triangles around V: winding 1, -1, 2 or 0 (folded), flipped, degenerate or
    open variants, with a ray through (or next to) V."""
    d = _direction(rng)
    u, w = _frame(d)
    k = int(rng.integers(3, 9))
    variant = rng.choice(
        ["unit", "unit", "negative", "double", "fold", "flip", "degenerate", "open", "bump"]
    )
    if variant == "double":
        k = max(k, 5)
    turns = 2 if variant == "double" else 1
    phase = rng.uniform(0, 2 * math.pi)
    if variant == "fold":
        phi = phase + rng.uniform(0.5, 2.5) * np.sin(2 * math.pi * np.arange(k) / k)
    else:
        jitter = rng.uniform(-0.3, 0.3, k)
        phi = phase + 2 * math.pi * turns * (np.arange(k) + jitter) / k
    radius = rng.uniform(2, 6, k)
    a, b = np.rint(radius * np.cos(phi)), np.rint(radius * np.sin(phi))
    h = rng.integers(-3, 4, k) * (2 if variant == "bump" else 1)
    scale = 4
    v = rng.integers(-5, 6, 3) * scale
    ring = v + scale * (a[:, None] * u + b[:, None] * w + h[:, None] * d).astype(np.int64)
    if variant == "degenerate":
        j = int(rng.integers(k))
        how = rng.integers(3)
        ring[j] = v if how == 0 else ring[(j + 1) % k] if how == 1 else 2 * ring[(j + 1) % k] - v
    verts = np.concatenate([v[None], ring])
    faces = [(0, 1 + i, 1 + (i + 1) % k) for i in range(k)]
    if variant == "negative":
        faces = [(f[0], f[2], f[1]) for f in faces]
    if variant == "flip":
        j = int(rng.integers(k))
        faces[j] = (faces[j][0], faces[j][2], faces[j][1])
    if variant == "open":
        faces.pop(int(rng.integers(k)))
    o, dd, tmax = _ray_through(rng, v, d, 1)
    return verts, np.array(faces), o, dd, tmax


def edge_case(rng):
    """Two (or three) triangles on the edge AB, with folded, flipped, degenerate, edge-on and
    open variants, and a ray through an interior point of AB, an endpoint, or a face interior
    next to the edge."""
    scale = 8
    m = rng.integers(-2, 3, 3)
    if not m.any():
        m[0] = 1
    a = rng.integers(-4, 5, 3) * scale
    b = a + 4 * m * scale
    d = _direction(rng)
    if not np.cross(d, m).any():
        d[int(np.argmin(np.abs(m)))] += 1
    c1 = a + rng.integers(-6, 7, 3) * scale
    c2 = a + rng.integers(-6, 7, 3) * scale
    variant = rng.choice(
        ["cross", "cross", "fold", "flip", "degenerate", "open", "edge_on", "three", "cross"]
    )
    vol = lambda c: int(np.dot(d, np.cross(b - a, c - a)))  # noqa: E731
    if variant in ("cross", "flip", "three") and vol(c1) * vol(c2) > 0:
        c2 = 2 * a - c2 + (b - a)  # reflected through the edge's midpoint: the other side
    if variant == "fold" and vol(c1) * vol(c2) < 0:
        c2 = 2 * a - c2 + (b - a)
    if variant == "degenerate":
        c2 = a + int(rng.integers(-2, 4)) * m * scale
    if variant == "edge_on":
        c2 = a + int(rng.integers(1, 4)) * d * scale + m * scale
    verts = np.stack([a, b, c1, c2])
    faces = [(0, 1, 2), (1, 0, 3)]
    if variant == "flip":
        faces[1] = (0, 1, 3)
    if variant == "open":
        faces.pop()
    if variant == "three":
        verts = np.concatenate([verts, (a + rng.integers(-6, 7, 3) * scale)[None]])
        faces.append((0, 1, 4))
    target = rng.choice(["inside", "inside", "endpoint", "face"])
    if target == "endpoint":
        p = a if rng.integers(2) else b
    elif target == "face":
        p = a + int(rng.integers(1, 4)) * m * scale + (c1 - a) // scale
    else:
        p = a + int(rng.integers(1, 4)) * m * scale
    o, dd, tmax = _ray_through(rng, p, d, 1)
    return verts, np.array(faces), o, dd, tmax


def _cube():
    v = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]) * 4
    quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    faces = []
    for q in quads:
        faces += [(q[0], q[1], q[2]), (q[0], q[2], q[3])]
    return v, faces


def _octahedron():
    v = np.array([[4, 0, 0], [-4, 0, 0], [0, 4, 0], [0, -4, 0], [0, 0, 4], [0, 0, -4]])
    faces = []
    for x in (0, 1):
        for y in (2, 3):
            for z in (4, 5):
                f = (x, y, z)
                n = np.cross(v[y] - v[x], v[z] - v[x])
                faces.append(f if np.dot(n, v[x]) > 0 else (x, z, y))
    return v, faces


def _tetrahedron():
    v = np.array([[0, 0, 0], [8, 0, 0], [0, 8, 0], [0, 0, 8]]) - 2
    return v, [(0, 2, 1), (0, 1, 3), (0, 3, 2), (1, 2, 3)]


def mesh_case(rng):
    """A closed mesh (tetrahedron, octahedron, cube, or two nested cubes) with jittered
    vertices, inward-facing, flipped, missing or split (seam) variants, and origins inside,
    outside, on a vertex, an edge or a face; rays random or through a vertex or an edge."""
    base = rng.choice(["tetra", "octa", "cube", "nested"])
    if base == "nested":
        v, f = _cube()
        v = np.concatenate([v * 2, v])
        f = f + [(a + 8, b + 8, c + 8) for a, b, c in f]
    else:
        v, f = {"tetra": _tetrahedron, "octa": _octahedron, "cube": _cube}[base]()
    v = v * 2 + rng.integers(-1, 2, v.shape) * (rng.random() < 0.5)
    f = [tuple(x) for x in f]
    variant = rng.choice(["closed", "closed", "inward", "flip", "open", "seam"])
    if variant == "inward":
        f = [(a, c, b) for a, b, c in f]
    if variant == "flip":
        j = int(rng.integers(len(f)))
        f[j] = (f[j][0], f[j][2], f[j][1])
    if variant == "open":
        f.pop(int(rng.integers(len(f))))
    if variant == "seam":
        i = int(rng.integers(len(v)))
        v = np.concatenate([v, v[i : i + 1]])
        f = [tuple(len(v) - 1 if (x == i and rng.random() < 0.5) else x for x in t) for t in f]
    scale = 6  # origins on vertices, edge midpoints and face centroids stay integers
    v = v * scale
    where = rng.choice(["random", "random", "centre", "vertex", "edge", "face"])
    t0 = f[int(rng.integers(len(f)))]
    if where == "vertex":
        o = v[t0[0]].copy()
    elif where == "edge":
        o = (v[t0[0]] + v[t0[1]]) // 2
    elif where == "face":
        o = (v[t0[0]] + v[t0[1]] + v[t0[2]]) // 3
    elif where == "centre":
        o = np.zeros(3, np.int64) + rng.integers(-1, 2, 3)
    else:
        o = rng.integers(-60, 61, 3)
    aim = rng.choice(["random", "random", "vertex", "edge"])
    t1 = f[int(rng.integers(len(f)))]
    if aim == "vertex":
        d = v[t1[0]] - o
    elif aim == "edge":
        d = (v[t1[0]] + v[t1[1]]) // 2 - o
    else:
        d = rng.integers(-5, 6, 3)
    if not d.any():
        d = np.array([1, 2, 3])
    tmax = math.inf if rng.random() < 0.8 else float(rng.integers(0, 4))
    return v, np.array(f), o, d, tmax


def mixed_case(rng):
    """A fan or an edge pair plus a random triangle the ray may cross elsewhere."""
    verts, faces, o, d, tmax = (fan_case if rng.random() < 0.5 else edge_case)(rng)
    extra = o + d * int(rng.integers(-2, 5)) + rng.integers(-20, 21, (3, 3))
    n = len(verts)
    return np.concatenate([verts, extra]), np.concatenate([faces, [[n, n + 1, n + 2]]]), o, d, tmax


GENERATORS = {"fan": fan_case, "edge": edge_case, "mesh": mesh_case, "mixed": mixed_case}


def _finish(rng, case, dtype, noise: bool):
    """Scale a lattice case by powers of two (and translate it), cast it to ``dtype``; with
    ``noise``, perturb every coordinate by a relative 1e-3 so that nothing is exactly
    degenerate and the filters decide."""
    verts, faces, o, d, tmax = case
    e = int(rng.integers(-30, 31))
    shift = rng.integers(-(2**10), 2**10, 3) * (rng.random() < 0.3)
    scale, dscale = 2.0**e, 2.0 ** int(rng.integers(-20, 21))
    if dtype == np.float64 and rng.random() < 0.1:
        scale = 2.0 ** int(rng.choice([-700, 600]))  # outside the filter's safe range
    if dtype == np.float32 and rng.random() < 0.05:
        scale = 2.0**-140  # float32 subnormals
    v = (np.asarray(verts, np.float64) + shift) * scale
    oo = (np.asarray(o, np.float64) + shift) * scale
    dd = np.asarray(d, np.float64) * scale * dscale
    if noise:
        v = v * (1 + rng.uniform(-1e-3, 1e-3, v.shape))
        oo = oo * (1 + rng.uniform(-1e-3, 1e-3, 3))
        dd = dd * (1 + rng.uniform(-1e-3, 1e-3, 3))
    tm = tmax / dscale if math.isfinite(tmax) else tmax
    return v.astype(dtype), np.asarray(faces, np.int64), oo.astype(dtype), dd.astype(dtype), tm


def cases(generator: str, n: int, dtype, seed: int, noise_fraction: float = 0.2):
    rng = np.random.default_rng([seed, len(generator), np.dtype(dtype).itemsize])
    build = GENERATORS[generator]
    return [_finish(rng, build(rng), dtype, rng.random() < noise_fraction) for _ in range(n)]


FIELDS = ("kind", "certs", "reason", "mesh_reason", "winding", "mesh_winding", "mesh_parity")


def _got(res, i):
    return {
        "kind": int(res.kind[i]),
        "certs": int(res.certificates[i]),
        "reason": int(res.reason[i]),
        "mesh_reason": int(res.mesh_reason[i]),
        "winding": int(res.winding[i]),
        "mesh_winding": int(res.mesh_winding[i]),
        "mesh_parity": int(res.mesh_parity[i]),
        "face": int(res.face[i]),
    }


def _run_grouped(case_list, parity=False, force_exact=False):
    """crossing() on every case, batched by topology (one (N, V, 3) call per distinct
    faces array), returning per-case answer dicts."""
    groups: dict[bytes, list[int]] = {}
    for i, c in enumerate(case_list):
        groups.setdefault(c[1].tobytes() + bytes([len(c[0])]), []).append(i)
    answers = [None] * len(case_list)
    for idx in groups.values():
        sel = [case_list[i] for i in idx]
        dt = sel[0][0].dtype
        res = crossing(
            np.stack([c[0] for c in sel]),
            sel[0][1],
            np.stack([c[2] for c in sel]),
            np.stack([c[3] for c in sel]),
            np.array([c[4] for c in sel], dt),
            parity=parity,
            force_exact=force_exact,
        )
        for k, i in enumerate(idx):
            answers[i] = _got(res, k)
        assert res.must_hit.dtype == bool and res.kind.dtype == np.int8
        assert res.winding.dtype == np.int32 and res.certificates.dtype == np.uint8
        assert (res.must_hit == (res.kind != NONE)).all()
        assert not res.undecided.any()
    return answers


def _disagreements(case_list, answers, parity=False):
    bad = []
    for i, (c, got) in enumerate(zip(case_list, answers, strict=True)):
        want = ref_crossing(c[0], c[1], c[2], c[3], float(c[4]), parity=parity, seed=i)
        if got != want:
            bad.append((i, {k: (got[k], want[k]) for k in want if got[k] != want[k]}))
    return bad


# ---- tests ---------------------------------------------------------------------------------

# 4 generators x 2 dtypes x 600 = 4,800 cases against the reference (and each again through
# the exact tier alone), plus the parity mode on 600 meshes per dtype.
N_PER = 600


@pytest.mark.parametrize("dtype", DTYPES)
@pytest.mark.parametrize("generator", sorted(GENERATORS))
def test_matches_fraction_reference(generator, dtype):
    case_list = cases(generator, N_PER, dtype, seed=1)
    answers = _run_grouped(case_list)
    bad = _disagreements(case_list, answers)
    assert not bad, bad[:5]
    # the constructions reach what they were built for (not a vacuous comparison)
    seen = Counter(REASONS[a["reason"]] for a in answers)
    kinds = Counter(KINDS[a["kind"]] for a in answers)
    assert kinds["none"] > N_PER // 20 and sum(kinds.values()) - kinds["none"] > N_PER // 20
    expected = {
        "fan": ["folded", "flipped_face", "degenerate_face", "fan_not_closed", "winding_not_unit"],
        "edge": ["folded", "degenerate_face", "open_edge", "parallel_face"],
        "mesh": [],
        "mixed": ["folded"],
    }[generator]
    for name in expected:
        assert seen[name] > 0, (name, seen)
    if generator == "mesh":
        mesh = Counter(REASONS[a["mesh_reason"]] for a in answers)
        for name in ("ok", "outside", "origin_on_surface", "mesh_not_closed", "mesh_not_oriented"):
            assert mesh[name] > 0, (name, mesh)


@pytest.mark.parametrize("dtype", DTYPES)
@pytest.mark.parametrize("generator", sorted(GENERATORS))
def test_filter_never_changes_an_answer(generator, dtype):
    case_list = cases(generator, N_PER, dtype, seed=1)
    assert _run_grouped(case_list) == _run_grouped(case_list, force_exact=True)


@pytest.mark.parametrize("dtype", DTYPES)
def test_parity_mode_matches_reference(dtype):
    case_list = cases("mesh", N_PER, dtype, seed=2)
    answers = _run_grouped(case_list, parity=True)
    assert not _disagreements(case_list, answers, parity=True)
    parities = Counter(a["mesh_parity"] for a in answers)
    assert parities[0] and parities[1]


def test_filter_decides_generic_cases():
    # jittered scenes have no exact degeneracy: the filters decide (almost) everything
    case_list = [c for c in cases("mesh", 200, np.float64, seed=3, noise_fraction=1.0)]
    v = np.stack([c[0] for c in case_list if len(c[1]) == 12 and len(c[0]) == 8])
    first = next(c for c in case_list if len(c[1]) == 12 and len(c[0]) == 8)
    o = np.stack([c[2] for c in case_list if len(c[1]) == 12 and len(c[0]) == 8])
    d = np.stack([c[3] for c in case_list if len(c[1]) == 12 and len(c[0]) == 8])
    res = crossing(v, first[1], o, d)
    st_ = res.stats()
    assert st_["cases"] == len(o) and st_["filter_failure_rate"] < 0.1
    forced = crossing(v, first[1], o, d, force_exact=True)
    assert forced.stats()["filter_failure_rate"] is None and not forced.filter_decided.any()
    assert all(e == n for n, e in forced.evaluations.values())


@settings(max_examples=150, deadline=None)
@given(
    generator=st.sampled_from(sorted(GENERATORS)),
    seed=st.integers(0, 2**32 - 1),
    dtype=st.sampled_from(DTYPES),
    data=st.data(),
)
def test_face_order_and_rotation_do_not_matter(generator, seed, dtype, data):
    verts, faces, o, d, tmax = cases(generator, 1, dtype, seed)[0]
    perm = data.draw(st.permutations(range(len(faces))))
    rot = data.draw(st.lists(st.integers(0, 2), min_size=len(faces), max_size=len(faces)))
    shuffled = np.array([np.roll(faces[j], -r) for j, r in zip(perm, rot, strict=True)])
    a = _got(crossing(verts, faces, o, d, np.array(tmax, dtype)), 0)
    b = _got(crossing(verts, shuffled, o, d, np.array(tmax, dtype)), 0)
    a.pop("face"), b.pop("face")
    assert a == b


# ---- the constructed cases, one by one -----------------------------------------------------


def _fan(ring, v=(0, 0, 0), reverse=False, flip=None, drop=None):
    verts = np.array([v, *ring], np.float64)
    k = len(ring)
    faces = [(0, 1 + i, 1 + (i + 1) % k) for i in range(k)]
    if reverse:
        faces = [(a, c, b) for a, b, c in faces]
    if flip is not None:
        a, b, c = faces[flip]
        faces[flip] = (a, c, b)
    if drop is not None:
        faces.pop(drop)
    return verts, np.array(faces)


SQUARE = [(2, 0, 1), (0, 2, -1), (-2, 0, 1), (0, -2, -1)]  # a saddle-free ring around z
DOWN = np.array([0.0, 0.0, -1.0])
UP = -DOWN


def _one(verts, faces, o, d, tmax=None, dtype=np.float64, **kw):
    tm = None if tmax is None else np.array(tmax, dtype)
    res = crossing(verts.astype(dtype), faces, np.array(o, dtype), np.array(d, dtype), tm, **kw)
    got = _got(res, 0)
    want = ref_crossing(
        verts.astype(dtype), faces, o, d, math.inf if tmax is None else float(tmax), **kw
    )
    assert {k: got[k] for k in want} == want
    return got


@pytest.mark.parametrize("dtype", DTYPES)
def test_vertex_fans_by_winding(dtype):
    # seen along d = +z the ring runs counter-clockwise: d . n > 0 for every face, winding +1
    o = (0, 0, -3)
    unit = _one(*_fan(SQUARE), o, UP, dtype=dtype)
    assert (unit["kind"], unit["winding"]) == (VERTEX, 1)
    assert _one(*_fan(SQUARE), (0, 0, 3), DOWN, dtype=dtype)["winding"] == -1
    neg = _one(*_fan(SQUARE, reverse=True), o, UP, dtype=dtype)
    assert (neg["kind"], neg["winding"]) == (VERTEX, -1)
    # the same ring visited twice (angles over two turns): a double cover, refused
    twice = [(2, 0, 1), (0, 2, -1), (-2, 0, 1), (0, -2, -1)]
    ring2 = [twice[0], twice[1], twice[2], twice[3], (3, 1, 0), (-1, 3, 2), (-3, -1, 0)]
    ring2 += [(1, -3, 0)]
    double = _one(*_fan(ring2), o, UP, dtype=dtype)
    assert (double["kind"], double["reason"], double["winding"]) == (NONE, WINDING_NOT_UNIT, 2)
    # folded: the ring goes out and back on one side of the ray (winding 0)
    fold = [(2, 1, 0), (1, 2, 1), (-1, 2, 0), (1, 3, 2)]
    folded = _one(*_fan(fold), o, UP, dtype=dtype)
    assert (folded["kind"], folded["reason"], folded["winding"]) == (NONE, FOLDED, 0)


@pytest.mark.parametrize("dtype", DTYPES)
def test_flipped_degenerate_and_open_fans(dtype):
    o = (0, 0, 3)
    assert _one(*_fan(SQUARE, flip=2), o, DOWN, dtype=dtype)["reason"] == FLIPPED_FACE
    assert _one(*_fan(SQUARE, drop=1), o, DOWN, dtype=dtype)["reason"] == FAN_NOT_CLOSED
    collinear = [SQUARE[0], (4, 0, 2), SQUARE[2], SQUARE[3]]  # face 0 has V, W0, W1 collinear
    assert _one(*_fan(collinear), o, DOWN, dtype=dtype)["reason"] == DEGENERATE_FACE
    # a face seen edge-on: V, W0 and W1 span a plane containing d (no spoke along d, which
    # would put W0 on the ray's line)
    edge_on = [(2, 0, 1), (-2, 0, 3), (0, -2, -1)]
    assert _one(*_fan(edge_on), o, DOWN, dtype=dtype)["reason"] == PARALLEL_FACE
    # winding 1 with a fold inside: one face's d . n has the other sign
    mixed = [(2, 0, 0), (-1, 1, 0), (1, 1, 0), (-2, 0, 0), (0, -2, 0)]
    got = _one(*_fan(mixed), (0, 0, -3), UP, dtype=dtype)
    assert (got["reason"], got["winding"]) == (MIXED_ORIENTATION, 1)


@pytest.mark.parametrize("dtype", DTYPES)
def test_fan_t_exactly_zero_and_tmax(dtype):
    verts, faces = _fan(SQUARE)
    assert _one(verts, faces, (0, 0, 3), DOWN, 3, dtype)["kind"] == VERTEX  # t = tmax
    assert _one(verts, faces, (0, 0, 3), DOWN, 2.5, dtype)["reason"] == BEYOND_TMAX
    assert _one(verts, faces, (0, 0, 0), DOWN, None, dtype)["reason"] == AT_ORIGIN
    assert _one(verts, faces, (0, 0, -3), DOWN, None, dtype)["reason"] == BEHIND_ORIGIN
    assert _one(verts, faces, (0, 0, 3), DOWN, 0, dtype)["reason"] == BEYOND_TMAX


EDGE_VERTS = np.array([(-2, 0, 0), (2, 0, 0), (0, 2, 1), (0, -2, 1)], np.float64)


@pytest.mark.parametrize("dtype", DTYPES)
def test_shared_edges(dtype):
    faces = np.array([(0, 1, 2), (1, 0, 3)])
    o = (0.5, 0, 4)
    assert _one(EDGE_VERTS, faces, o, DOWN, dtype=dtype)["kind"] == EDGE
    # the apexes on one side: a fold
    fold = EDGE_VERTS.copy()
    fold[3] = (0, 3, -1)
    assert _one(fold, faces, o, DOWN, dtype=dtype)["reason"] == FOLDED
    # flipping a face changes no geometry: still a crossing
    flipped = np.array([(0, 1, 2), (0, 1, 3)])
    assert _one(EDGE_VERTS, flipped, o, DOWN, dtype=dtype)["kind"] == EDGE
    # the neighbour's apex on the edge's line (zero area), or repeated
    for apex in ((5, 0, 0), (2, 0, 0)):
        deg = EDGE_VERTS.copy()
        deg[3] = apex
        assert _one(deg, faces, o, DOWN, dtype=dtype)["reason"] == DEGENERATE_FACE
    assert _one(EDGE_VERTS, faces[:1], o, DOWN, dtype=dtype)["reason"] == OPEN_EDGE
    # through the endpoint: two faces do not close the fan around that vertex
    assert _one(EDGE_VERTS, faces, (2, 0, 4), DOWN, dtype=dtype)["reason"] == FAN_NOT_CLOSED
    # a face interior just next to the edge
    near = _one(EDGE_VERTS, faces, (0.5, 2.0**-10, 4), DOWN, dtype=dtype)
    assert (near["kind"], near["face"]) == (INTERIOR, 0)
    assert _one(EDGE_VERTS, faces, o, DOWN, 4, dtype)["kind"] == EDGE  # t = tmax
    assert _one(EDGE_VERTS, faces, o, DOWN, 3.5, dtype)["reason"] == BEYOND_TMAX
    assert _one(EDGE_VERTS, faces, (0.5, 0, 0), DOWN, None, dtype)["reason"] == AT_ORIGIN


def _cube_mesh(flip=None, drop=None):
    v, f = _cube()
    f = [tuple(x) for x in f]
    if flip is not None:
        f[flip] = (f[flip][0], f[flip][2], f[flip][1])
    if drop is not None:
        f.pop(drop)
    return v.astype(np.float64), np.array(f)


@pytest.mark.parametrize("dtype", DTYPES)
def test_closed_meshes(dtype):
    v, f = _cube_mesh()
    d = (1, 2, 3)
    inside = _one(v, f, (1, 1, 1), d, dtype=dtype)
    assert (inside["mesh_reason"], inside["mesh_winding"]) == (OK, 1)
    assert inside["certs"] >> (INSIDE_MESH - 1) & 1
    # exactly through a cube corner from the centre: the local certificate and the mesh's
    through = _one(v, f, (0, 0, 0), (4, 4, 4), dtype=dtype)
    assert (through["kind"], through["mesh_reason"]) == (VERTEX, OK)
    inward = _one(v[:, ::-1].copy(), f, (1, 1, 1), d, dtype=dtype)  # mirrored: winding -1
    assert (inward["mesh_reason"], inward["mesh_winding"]) == (OK, -1)
    assert _one(v, f, (9, 1, 1), d, dtype=dtype)["mesh_reason"] == OUTSIDE
    assert _one(v, f, (4, 1, 1), d, dtype=dtype)["mesh_reason"] == ORIGIN_ON_SURFACE
    assert _one(v, f, (4, 4, 1), d, dtype=dtype)["mesh_reason"] == ORIGIN_ON_SURFACE
    assert _one(v, f, (1, 1, 1), d, 100, dtype)["mesh_reason"] == TMAX_FINITE
    assert _one(*_cube_mesh(drop=3), (1, 1, 1), d, dtype=dtype)["mesh_reason"] == MESH_NOT_CLOSED
    flipped = _one(*_cube_mesh(flip=3), (1, 1, 1), d, dtype=dtype)
    assert flipped["mesh_reason"] == MESH_NOT_ORIENTED
    parity = _one(*_cube_mesh(flip=3), (1, 1, 1), d, dtype=dtype, parity=True)
    assert (parity["mesh_reason"], parity["mesh_parity"]) == (OK, 1)


@pytest.mark.parametrize("dtype", DTYPES)
def test_seam_copies_are_one_point(dtype):
    v, f = _cube_mesh()
    v = np.concatenate([v, v[7:8]])  # vertex 8 is a copy of vertex 7
    f = np.where((f == 7) & (np.arange(len(f))[:, None] % 2 == 0), 8, f)
    got = _one(v, f, (1, 1, 1), (1, 2, 3), dtype=dtype)
    assert got["mesh_reason"] == OK
    assert _one(v, f, (0, 0, 0), (4, 4, 4), dtype=dtype)["kind"] == VERTEX


def test_nonfinite_and_zero_direction():
    v, f = _fan(SQUARE)
    res = crossing(
        v,
        f,
        np.array([[0, 0, 3], [0, 0, np.nan], [0, 0, 3], [0, 0, 3]], np.float64),
        np.array([[0, 0, -1], [0, 0, -1], [0, 0, 0], [0, 0, -1]], np.float64),
        np.array([np.inf, np.inf, np.inf, np.nan]),
    )
    assert res.reason.tolist() == [OK, NONFINITE, ZERO_DIRECTION, NONFINITE]
    assert res.nonfinite.tolist() == [False, True, False, True]
    assert res.kind_name.tolist() == ["vertex", "none", "none", "none"]
    assert res.reason_name[2] == "zero_direction"


def test_in_plane_and_miss():
    v, f = EDGE_VERTS, np.array([(0, 1, 2)])
    # in the plane of face 0 without crossing it, then far away
    res = crossing(v, f, np.array([[-5.0, -1, -0.5], [50, 50, 50]]), np.array([[1.0, 0, 0]] * 2))
    assert res.reason.tolist() == [IN_PLANE, MISS]


def test_shared_scene_and_per_ray_scenes_agree():
    case_list = cases("fan", 50, np.float64, seed=5)
    same = [c for c in case_list if c[1].shape == case_list[0][1].shape]
    verts = same[0][0]
    o = np.stack([c[2] for c in same])
    d = np.stack([c[3] for c in same])
    shared = crossing(verts, same[0][1], o, d)
    per_ray = crossing(np.broadcast_to(verts, (len(same), *verts.shape)), same[0][1], o, d)
    for name in ("kind", "reason", "mesh_reason", "winding", "face"):
        np.testing.assert_array_equal(getattr(shared, name), getattr(per_ray, name))


def test_bad_input():
    v, f = _fan(SQUARE)
    o, d = np.zeros(3), DOWN
    with pytest.raises(InvalidArgument, match="faces"):
        crossing(v, np.array([[0, 1, 9]]), o, d)
    with pytest.raises(InvalidArgument, match="faces"):
        crossing(v, np.array([[0.0, 1, 2]]), o, d)
    with pytest.raises(InvalidArgument, match="vertices"):
        crossing(v[:, :2], f, o, d)
    with pytest.raises(InvalidArgument, match="scenes"):
        crossing(np.stack([v] * 3), f, np.zeros((2, 3)), np.stack([d] * 2))
    with pytest.raises(PrecisionMismatch):
        crossing(v.astype(np.float32), f, o, d)
    with pytest.raises(InvalidArgument, match="parity"):
        crossing(v, f, o, d, parity=1)
    res = crossing(v, f, o, d)
    with pytest.raises(InvalidArgument, match="kind"):
        res.has(0)
    assert res.precision.dtype == np.float64


def test_vertex_far_along_the_ray_needs_exact_integers():
    # V - o = 0.5 - (2^60 + 2^8) needs 61 bits: the error-free float path sees a rounding
    # error and hands the row to the exact integers, which still find V on the line
    verts, faces = _fan(SQUARE, v=(0, 0, 0.5))
    verts[1:, 2] += 0.5
    o = (0.0, 0.0, 2.0**60 + 2.0**8)
    got = _one(verts, faces, o, DOWN)
    assert (got["kind"], got["winding"]) == (VERTEX, -1)
    res = crossing(verts, faces, np.array(o), DOWN)
    assert res.evaluations["on_line"][1] == 1 and not res.filter_decided[0]
    lattice = crossing(verts, faces, np.array([0.0, 0, 3.5]), DOWN)
    assert lattice.kind[0] == VERTEX and lattice.filter_decided[0]


# Single-triangle families decide must_hit with harness.families._exact (an interior crossing
# at 0 < t <= tmax); the others by construction (lattice edge and fan points, rays from inside
# closed meshes). The predicate must agree with both on every case.
FAMILY_CASES = [
    ("random", 1000),
    ("grazing", 1000),
    ("sliver", 1000),
    ("tiny", 1000),
    ("degenerate", 1000),
    ("nonfinite", 1000),
    ("axis", 1000),
    ("edge", 1000),
    ("vertex", 1000),
    ("inside_mesh", 400),
    ("heightfield", 200),
]


@pytest.mark.parametrize("prec", ["float32", "float64"])
@pytest.mark.parametrize(("family", "n"), FAMILY_CASES)
def test_agrees_with_the_families_must_hit(family, n, prec):
    batch = gen(family, {}, 7, 0, n, FLOAT32 if prec == "float32" else FLOAT64)
    f = batch.flat()
    res = crossing(f["vertices"], batch.faces, f["origins"], f["directions"], f["tmax"])
    np.testing.assert_array_equal(res.must_hit, f["must_hit"])
    if len(batch.faces) == 1:  # one triangle: only its interior can be a certificate
        assert set(np.unique(res.kind)) <= {NONE, INTERIOR}
