"""Badly behaved targets, one planted defect each, loadable by spec string.

Load them as ``tests/unit/targets/bad_targets.py:NAME`` (or via an absolute path). Two kinds:

- *form* defects, which the loader and the output validation must reject as TargetUnusable
  (raises on build, wrong shape, missing key, wrong dtype, half-written miss, face index out
  of range, lone b1, occluded not bool, unknown precision, no intersect method);
- *behaviour* defects, answers of the right form that are wrong (NaN rays reported as hits,
  tmax ignored, hits behind the origin, the farthest hit instead of the nearest, a raise or a
  hang on some input), which only the properties can catch and which validation must let
  through.

Every behavioural target is a correct float64 Moller-Trumbore except for its planted defect,
so a property that flags it flags the defect. The segfaulting target is C:
``bad_c/rr_segv13.c``.
"""

from __future__ import annotations

import time

import numpy as np

from harness.targets.moller_trumbore import MollerTrumbore, mt_candidates, nearest_hits
from robustray.precision import FLOAT64


def _mt(vertices, faces, name):
    return MollerTrumbore(vertices, faces, prec=FLOAT64, det_epsilon=0.0, t_epsilon=0.0, name=name)


class _Wrapper:
    """A correct target whose answer ``_spoil`` may alter."""

    precision = "float64"

    def __init__(self, vertices, faces):
        self.inner = _mt(vertices, faces, type(self).__name__)
        self.name = type(self).__name__
        self.n_faces = faces.shape[0]

    def _spoil(self, res, origins, directions, tmax):
        return res

    def intersect(self, origins, directions, tmax):
        res = self.inner.intersect(origins, directions, tmax)
        return self._spoil(res, origins, directions, tmax)


# ---- form defects -------------------------------------------------------------------------


def raises_on_build(vertices, faces):
    raise RuntimeError("planted: this target cannot build any scene")


def no_intersect(vertices, faces):
    return object()


class WrongShape(_Wrapper):
    def _spoil(self, res, *rays):
        return {**res, "t": res["t"][:, None]}


class MissingPrim(_Wrapper):
    def _spoil(self, res, *rays):
        return {"t": res["t"]}


class FloatPrim(_Wrapper):
    def _spoil(self, res, *rays):
        return {**res, "prim": res["prim"].astype(np.float64)}


class NotAMapping(_Wrapper):
    def _spoil(self, res, *rays):
        return res["t"], res["prim"]


class HalfMiss(_Wrapper):
    """Misses written as t = +inf with prim = 0."""

    def _spoil(self, res, *rays):
        return {**res, "prim": np.where(res["prim"] < 0, 0, res["prim"])}


class PrimOutOfRange(_Wrapper):
    """Hits reported one past the face index (1-based indices)."""

    def _spoil(self, res, *rays):
        return {**res, "prim": np.where(res["prim"] >= 0, res["prim"] + 1, -1)}


class LoneB1(_Wrapper):
    def _spoil(self, res, *rays):
        return {"t": res["t"], "prim": res["prim"], "b1": res["b1"]}


class IntOccluded(_Wrapper):
    def occluded(self, origins, directions, tmax):
        return self.inner.occluded(origins, directions, tmax).astype(np.int8)


class HalfPrecision(_Wrapper):
    precision = "float16"


class Minimal:
    """A correct target with only t and prim and no occluded(): no optional capability."""

    def __init__(self, vertices, faces):
        self.inner = _mt(vertices, faces, "minimal")

    def intersect(self, origins, directions, tmax):
        res = self.inner.intersect(origins, directions, tmax)
        return {"t": res["t"], "prim": res["prim"]}


class WritesInputs(_Wrapper):
    """Correct answers, but scribbles over its input arrays afterwards (as embreex does)."""

    def _spoil(self, res, origins, directions, tmax):
        origins[...] = np.nan
        directions[...] = np.nan
        tmax[...] = -1
        return res


# ---- behaviour defects --------------------------------------------------------------------


class RaisesOnIntersect(_Wrapper):
    """Raises on any batch holding a ray with tmax exactly 7."""

    def _spoil(self, res, origins, directions, tmax):
        if (tmax == np.float32(7)).any():
            raise ValueError("planted: tmax == 7 is not supported")
        return res


class NanHit(_Wrapper):
    """Reports every ray with a NaN component as hitting face 0 at t = 1."""

    def _spoil(self, res, origins, directions, tmax):
        nan = np.isnan(origins).any(axis=1) | np.isnan(directions).any(axis=1)
        if self.n_faces == 0:
            return res
        return {
            **res,
            "t": np.where(nan, 1.0, res["t"]),
            "prim": np.where(nan, 0, res["prim"]),
        }


def _float64_candidates(inner, origins, directions, tmax):
    """Every face's Moller-Trumbore t, b1, b2 and inside flag in float64 (no epsilons), and
    tmax in float64: what a planted nearest-hit rule chooses from."""
    o, d, tm = (a.astype(np.float64) for a in (origins, directions, tmax))
    return (*mt_candidates(inner._tri, o, d, FLOAT64, 0.0), tm)


class IgnoresTmax(_Wrapper):
    """Intersects as if every tmax were +inf."""

    def intersect(self, origins, directions, tmax):
        return self.inner.intersect(origins, directions, np.full_like(tmax, np.inf))


class BehindOrigin(_Wrapper):
    """Accepts hits at any t <= tmax, negative included (nearest by |t|)."""

    def intersect(self, origins, directions, tmax):
        t, b1, b2, inside, tm = _float64_candidates(self.inner, origins, directions, tmax)
        with np.errstate(invalid="ignore"):
            valid = inside & (t <= tm[:, None]) & (t != 0)
        res = nearest_hits(np.abs(t), b1, b2, valid, FLOAT64)
        rows = np.arange(t.shape[0])
        hit = res["prim"] >= 0
        signed = t[rows, np.where(hit, res["prim"], 0)] if t.shape[1] else res["t"]
        return {**res, "t": np.where(hit, signed, np.inf)}


class FarthestHit(_Wrapper):
    """Returns the farthest face hit in (0, tmax] instead of the nearest."""

    def intersect(self, origins, directions, tmax):
        t, b1, b2, inside, tm = _float64_candidates(self.inner, origins, directions, tmax)
        with np.errstate(invalid="ignore"):
            valid = inside & (t > 0) & (t <= tm[:, None])
        # Nearest of -t is the farthest of t; flip the sign of the answer back.
        res = nearest_hits(-t, b1, b2, valid, FLOAT64)
        return {**res, "t": np.where(res["prim"] >= 0, -res["t"], np.inf)}


class Fattened(_Wrapper):
    """Grows every triangle by 1e-5 of its size: each edge moves outward by 1e-5 L (L the
    longest edge), i.e. the barycentric of the vertex opposite edge i may be as low as
    -1e-5 L / h_i, h_i that vertex's altitude (the epsilon some intersectors put on their
    edge tests, here measured in distance)."""

    GROWTH = 1e-5

    def __init__(self, vertices, faces):
        super().__init__(vertices, faces)
        p = self.inner._tri.astype(np.float64)  # (F, 3, 3)
        edges = np.roll(p, -1, axis=1) - np.roll(p, 1, axis=1)  # edge i is opposite vertex i
        lengths = np.linalg.norm(edges, axis=-1)
        area2 = np.linalg.norm(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), axis=-1)
        with np.errstate(all="ignore"):
            altitude = area2[:, None] / lengths
            self.eps = self.GROWTH * lengths.max(axis=1, keepdims=True) / altitude  # (F, 3)

    def intersect(self, origins, directions, tmax):
        t, b1, b2, _, tm = _float64_candidates(self.inner, origins, directions, tmax)
        b0 = 1.0 - b1 - b2
        e = self.eps[None]
        with np.errstate(invalid="ignore"):
            fat = (b0 >= -e[..., 0]) & (b1 >= -e[..., 1]) & (b2 >= -e[..., 2])
            valid = fat & (t > 0) & (t <= tm[:, None])
        return nearest_hits(t, b1, b2, valid, FLOAT64)


class MissesUncertified:
    """Exact answers (the built-in ``exact`` target), except that every ray the exact
    crossing predicate (harness.oracle.crossing) certifies no crossing for is a miss: it
    misses folded fans and edges the ray only touches, boundary edges, faces seen edge-on,
    and hits every certified interior, edge, vertex and closed-mesh crossing. No
    watertightness property may flag it."""

    precision = "float64"

    def __init__(self, vertices, faces):
        from harness.targets.exact_target import factory

        self.inner = factory(vertices, faces)
        self.vertices, self.faces = vertices, faces
        self.name = "misses_uncertified"

    def intersect(self, origins, directions, tmax):
        from harness.oracle import crossing

        res = self.inner.intersect(origins, directions, tmax)
        cert = crossing(self.vertices, self.faces, origins, directions, tmax).must_hit
        out = dict(res)
        out["prim"] = np.where(cert, res["prim"], -1)
        out["t"] = np.where(cert, res["t"], np.inf)
        for k in ("b1", "b2"):
            if k in res:
                out[k] = np.where(cert, res[k], 0.0)
        return out


class HangsOnNan(_Wrapper):
    """Never returns from a batch holding a NaN coordinate (sleeps, so it is killable)."""

    def _spoil(self, res, origins, directions, tmax):
        while np.isnan(origins).any() or np.isnan(directions).any():
            time.sleep(0.05)
        return res


# Factories by the names tests and specs use (classes are factories: cls(vertices, faces)).
wrong_shape = WrongShape
missing_prim = MissingPrim
float_prim = FloatPrim
not_a_mapping = NotAMapping
half_miss = HalfMiss
prim_out_of_range = PrimOutOfRange
lone_b1 = LoneB1
int_occluded = IntOccluded
half_precision = HalfPrecision
minimal = Minimal
fattened = Fattened
misses_uncertified = MissesUncertified
writes_inputs = WritesInputs
raises_on_intersect = RaisesOnIntersect
nan_hit = NanHit
ignores_tmax = IgnoresTmax
behind_origin = BehindOrigin
farthest_hit = FarthestHit
hangs_on_nan = HangsOnNan
