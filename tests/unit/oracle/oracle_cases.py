"""Seeded case generators and a Fraction reference for the oracle's tests.

The reference implementations here are deliberately naive: ``fractions.Fraction`` and
Cramer's rule (a formulation different from the oracle's triple products), one case at a time.
"""

from __future__ import annotations

from fractions import Fraction

import numpy as np

FAMILIES = ("random", "grazing", "edge", "vertex", "far", "wide", "axis")


def F(x) -> Fraction:
    return Fraction(float(x))


def sub(a, b):
    """a - b, componentwise (tuples of exact numbers)."""
    return tuple(x - y for x, y in zip(a, b, strict=True))


def cross(a, b):
    """The cross product a x b (tuples of exact numbers)."""
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def dot(a, b):
    """The dot product a . b (tuples of exact numbers)."""
    return sum(x * y for x, y in zip(a, b, strict=True))


def det3(c0, c1, c2):
    """Determinant of the 3x3 matrix with columns c0, c1, c2 (Fractions)."""
    return (
        c0[0] * (c1[1] * c2[2] - c2[1] * c1[2])
        - c1[0] * (c0[1] * c2[2] - c2[1] * c0[2])
        + c2[0] * (c0[1] * c1[2] - c1[1] * c0[2])
    )


def _no_crossing(kind, in_plane=False):
    """The reference answer of a case whose ray's line does not cross the plane in one point."""
    return {
        "kind": kind,
        "which": -1,
        "bary": (0, 0, 0),
        "t": None,
        "in_plane": in_plane,
        "in_range": False,
        "b": None,
    }


def ref_triangle(o, d, p0, p1, p2, tmax):
    """Reference classification of one case: dict with kind, which, bary, t, in_range..."""
    vals = [*o, *d, *p0, *p1, *p2]
    if not all(np.isfinite(vals)) or np.isnan(tmax) or tmax == -np.inf:
        return _no_crossing("nonfinite")
    o, d, p0, p1, p2 = ([F(x) for x in v] for v in (o, d, p0, p1, p2))
    u = [p1[i] - p0[i] for i in range(3)]
    v = [p2[i] - p0[i] for i in range(3)]
    n = [u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0]]
    rhs = [p0[i] - o[i] for i in range(3)]
    if all(c == 0 for c in n):
        return _no_crossing("degenerate")
    # o + t d = p0 + b1 u + b2 v  <=>  [d, -u, -v] (t, b1, b2) = p0 - o  (Cramer's rule)
    mu = [-x for x in u]
    mv = [-x for x in v]
    det = det3(d, mu, mv)
    if det == 0:
        in_plane = sum(n[i] * rhs[i] for i in range(3)) == 0
        return _no_crossing("parallel", in_plane)
    t = det3(rhs, mu, mv) / det
    b1 = det3(d, rhs, mv) / det
    b2 = det3(d, mu, rhs) / det
    b = (1 - b1 - b2, b1, b2)
    s = tuple((x > 0) - (x < 0) for x in b)
    if min(s) < 0:
        kind, which = "miss", -1
    elif s.count(0) == 0:
        kind, which = "interior", -1
    elif s.count(0) == 1:
        kind, which = "edge", s.index(0)
    else:
        kind, which = "vertex", s.index(1)
    in_range = t > 0 and (tmax == np.inf or t <= F(tmax))
    return {
        "kind": kind,
        "which": which,
        "bary": s,
        "t": t,
        "in_plane": False,
        "in_range": bool(in_range),
        "b": b,
    }


def _rand_bits(rng, shape, dtype):
    """Finite floats from random bit patterns (every exponent, subnormals included)."""
    if dtype == np.float32:
        bits = rng.integers(0, 2**32, size=shape, dtype=np.uint64).astype(np.uint32)
        x = bits.view(np.float32)
    else:
        bits = rng.integers(0, 2**63, size=shape, dtype=np.uint64)
        bits |= rng.integers(0, 2, size=shape, dtype=np.uint64) << np.uint64(63)
        x = bits.view(np.float64)
    bad = ~np.isfinite(x)
    x[bad] = 1.0
    return x


def triangle_cases(family: str, n: int, dtype, seed: int = 0):
    """(o, d, p0, p1, p2, tmax) arrays of one family, in ``dtype``."""
    rng = np.random.default_rng([seed, FAMILIES.index(family), np.dtype(dtype).itemsize])
    dt = np.dtype(dtype)
    tmax = rng.choice([np.inf, 0.5, 1.0, 2.0, 10.0], size=n).astype(dt)
    if family == "random":
        p = rng.standard_normal((3, n, 3)).astype(dt)
        o = (rng.standard_normal((n, 3)) * 3).astype(dt)
        d = (p.mean(axis=0) - o + rng.standard_normal((n, 3)) * 0.5).astype(dt)
        return o, d, p[0], p[1], p[2], tmax
    if family == "grazing":
        p = rng.standard_normal((3, n, 3))
        b = rng.dirichlet([1, 1, 1], size=n)
        target = np.einsum("in,nik->nk", b.T, p.transpose(1, 0, 2))
        nrm = np.cross(p[1] - p[0], p[2] - p[0])
        nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
        inplane = p[1] - p[0]
        inplane /= np.linalg.norm(inplane, axis=1, keepdims=True)
        ang = 10.0 ** rng.uniform(-12, -2, size=n)
        d = inplane * np.cos(ang)[:, None] + nrm * np.sin(ang)[:, None]
        o = target - d * rng.uniform(0.5, 4, size=(n, 1))
        return o.astype(dt), d.astype(dt), p[0].astype(dt), p[1].astype(dt), p[2].astype(dt), tmax
    if family in ("edge", "vertex", "far"):
        scale = 1 if family != "far" else 10 ** rng.integers(3, 7, size=(n, 1))
        span = 64
        p = rng.integers(-span, span, size=(3, n, 3)) * 2  # even: midpoints are integers
        i = rng.integers(0, 3, size=n)
        j = (i + 1) % 3
        k = (i + 2) % 3
        rows = np.arange(n)
        if family == "vertex":
            target = p[i, rows]
        else:
            target = (p[j, rows] + p[k, rows]) // 2
            if family == "far":
                # far: half edge points, half random points of the triangle's box
                mix = rng.random(n) < 0.5
                target = np.where(mix[:, None], target, p[0] + rng.integers(-4, 4, (n, 3)))
        o = target + rng.integers(-50, 50, size=(n, 3))
        d = target - o  # exact: the ray passes through target at t = 1
        d[(d == 0).all(axis=1), 2] = 1
        pts = [(x + 0) * scale for x in (p[0], p[1], p[2])]
        o = o * scale
        d = d * scale
        return (
            o.astype(dt),
            d.astype(dt),
            pts[0].astype(dt),
            pts[1].astype(dt),
            pts[2].astype(dt),
            tmax,
        )
    if family == "wide":
        arrs = [_rand_bits(rng, (n, 3), dt) for _ in range(5)]
        # mix in structured magnitudes so some rays hit
        scale = (2.0 ** rng.integers(-140, 120, size=(n, 1))).astype(dt)
        base = rng.standard_normal((5, n, 3)).astype(dt) * scale
        use = rng.random(n) < 0.5
        arrs = [np.where(use[:, None], a, b_) for a, b_ in zip(arrs, base, strict=True)]
        return (*arrs, tmax)
    if family == "axis":
        p = rng.integers(-3, 4, size=(3, n, 3)).astype(dt)
        flat = rng.integers(0, 3, size=n)
        p[:, np.arange(n), flat] = p[0, np.arange(n), flat]  # axis-aligned plane
        o = rng.integers(-4, 5, size=(n, 3)).astype(dt)
        axis = rng.integers(0, 3, size=n)
        d = np.zeros((n, 3), dtype=dt)
        d[np.arange(n), axis] = rng.choice([-1.0, 1.0, 0.5], size=n)
        neg0 = rng.random((n, 3)) < 0.5
        d = np.where((d == 0) & neg0, -0.0, d).astype(dt)
        return o, d, p[0], p[1], p[2], tmax
    raise ValueError(family)


#: Scale exponents of the "huge" and "tiny" adversarial variants, per working precision.
VARIANT_SCALE = {"float32": 60, "float64": 600}
VARIANT_SHRINK = {"float32": -100, "float64": -1040}


def adversarial_variant(batch, kind: str):
    """``batch`` with its float inputs mapped monotonically (intervals stay ordered, bounds
    non-negative): "plain" (unchanged), "lattice" (rounded to quarters: exact ties, exact
    zeros, degenerate and point cases), "huge" (scaled up by a large power of two, past the
    filters' safe ranges) or "tiny" (scaled down into the subnormals)."""
    if kind == "plain":
        return batch
    dt = batch.prec.dtype
    out = {}
    with np.errstate(all="ignore"):
        for k, a in batch.float_leaves().items():
            if kind == "lattice":
                out[k] = (np.round(a * dt.type(4)) / dt.type(4)).astype(dt)
            elif kind == "huge":
                out[k] = np.ldexp(a, VARIANT_SCALE[batch.prec.name]).astype(dt)
            else:
                out[k] = np.ldexp(a, VARIANT_SHRINK[batch.prec.name]).astype(dt)
    return batch.with_leaves(out)
