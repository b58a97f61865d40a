"""Checks on what goes into and what comes out of an intersector target.

Two kinds of mistake are told apart (docs/design.md sections 6 and 7):

- the harness's own arguments (rays, scenes) of the wrong dtype or shape raise
  :class:`robustray.errors.InvalidArgument`, as everywhere else;
- a target that answers in the wrong *form* (not a mapping, missing keys, wrong shapes or
  dtypes, a miss not written as t = +inf together with prim = -1, a face index out of range)
  raises :class:`~harness.targets.errors.TargetUnusable` (exit code 3).

What a target answers in the right form is never judged here. A NaN t on a hit, a hit beyond
tmax or behind the origin, the farthest face instead of the nearest: those are property
violations for :mod:`harness.properties` to count, so they pass through untouched.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager
from contextvars import ContextVar
from typing import Any

import numpy as np

from robustray.errors import InvalidArgument, describe

from . import fpenv
from .errors import TargetRaised, TargetUnusable

__all__ = [
    "CheckedBatchIntersector",
    "CheckedIntersector",
    "check_rays",
    "check_scene",
    "recording_rays",
    "validate_intersect",
    "validate_intersect_batch",
    "validate_occluded",
    "validate_occluded_batch",
]

# How many offending rays a message lists before it summarises.
_SHOWN = 3
# Up to this many rays, _plain_answer checks values as Python scalars.
_SCALAR_ROWS = 8


def _float32_rows(value: object, name: str, width: int | None) -> np.ndarray:
    """``value`` as a fresh C-contiguous float32 array of shape (N, width) or (N,)."""
    if not isinstance(value, np.ndarray):
        raise InvalidArgument(
            f"{name}={describe(value)} must be a numpy float32 array; "
            f"pass np.asarray({name}, np.float32)"
        )
    if value.dtype != np.float32:
        raise InvalidArgument(
            f"{name} has dtype {value.dtype}; targets take float32 inputs (docs/design.md "
            f"section 6): convert with {name}.astype(np.float32)"
        )
    expected = "(N, 3)" if width else "(N,)"
    if (width is None and value.ndim != 1) or (
        width is not None and (value.ndim != 2 or value.shape[1] != width)
    ):
        raise InvalidArgument(f"{name}={describe(value)} must have shape {expected}")
    # A fresh copy: a target may write into its inputs (embreex's run() writes the hit
    # distances into the dists array it is given) and must never corrupt the harness's batch.
    return np.array(value, dtype=np.float32, order="C", copy=True)


def check_rays(
    origins: object, directions: object, tmax: object
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rays as fresh C-contiguous float32 arrays (N, 3), (N, 3), (N,), or InvalidArgument."""
    o = _float32_rows(origins, "origins", 3)
    d = _float32_rows(directions, "directions", 3)
    t = _float32_rows(tmax, "tmax", None)
    if not (o.shape[0] == d.shape[0] == t.shape[0]):
        raise InvalidArgument(
            f"origins has {o.shape[0]} rows, directions {d.shape[0]} and tmax {t.shape[0]}; "
            "give one origin, direction and tmax per ray"
        )
    return o, d, t


def check_scene(vertices: object, faces: object) -> tuple[np.ndarray, np.ndarray]:
    """A scene as fresh C-contiguous arrays: vertices (V, 3) float32, faces (F, 3) int32."""
    v = _float32_rows(vertices, "vertices", 3)
    if not isinstance(faces, np.ndarray) or faces.dtype != np.int32:
        raise InvalidArgument(
            f"faces={describe(faces)} must be a numpy int32 array of shape (F, 3); "
            "convert with faces.astype(np.int32)"
        )
    if faces.ndim != 2 or faces.shape[1] != 3:
        raise InvalidArgument(f"faces={describe(faces)} must have shape (F, 3): 3 vertex indices")
    if faces.size and (faces.min() < 0 or faces.max() >= v.shape[0]):
        bad = faces[(faces < 0) | (faces >= v.shape[0])]
        raise InvalidArgument(
            f"faces holds vertex index {int(bad[0])}; expected indices in [0, {v.shape[0]}) "
            f"for {v.shape[0]} vertices"
        )
    return v, np.array(faces, dtype=np.int32, order="C", copy=True)


def _where(mask: np.ndarray) -> str:
    idx = np.flatnonzero(mask)
    shown = ", ".join(str(int(i)) for i in idx[:_SHOWN])
    more = f" and {idx.size - _SHOWN} more" if idx.size > _SHOWN else ""
    return f"ray {shown}{more}" if idx.size == 1 else f"rays {shown}{more}"


def _array_of(result: Mapping, key: str, method: str, n: int, kind: str) -> np.ndarray:
    """``result[key]`` as an array of shape (n,) and dtype kind ``kind``, or TargetUnusable."""
    what = {"f": "float", "i": "signed integer", "b": "bool"}[kind]
    why = {
        "t": "one distance per ray, +inf for a miss",
        "prim": "one face index per ray, -1 for a miss",
        "b1": "the barycentric coordinate of each hit face's second vertex",
        "b2": "the barycentric coordinate of each hit face's third vertex",
    }[key]
    try:
        a = np.asarray(result[key])
    except Exception as exc:  # an unconvertible value is a form error, whatever it raised
        raise TargetUnusable(
            f"{method}() returned {key!r} that numpy cannot convert to an array "
            f"({type(exc).__name__}: {exc}); expected ({n},) {what}: {why}"
        ) from exc
    if a.shape != (n,) or a.dtype.kind != kind:
        raise TargetUnusable(
            f"{method}() returned {key!r} of shape {a.shape} and dtype {a.dtype}; "
            f"expected ({n},) {what}: {why}"
        )
    return a


def _plain_answer(result: object, n_rays: int, n_faces: int) -> dict[str, np.ndarray] | None:
    """The answer :func:`validate_intersect` returns, when ``result`` is plainly right; else None.

    The common case (a dict of ndarrays of the right shapes and kinds, every prim -1 or a
    face index, misses exactly where t = +inf) decided in a few array operations. Anything
    else returns None and goes through the full checks, which either accept it the same way
    or raise the error that names the problem. Per-scene calls of a one-ray scene make this
    overhead part of every case (measured: the full checks took as long as Embree itself).
    """
    if type(result) is not dict:
        return None
    t, prim = result.get("t"), result.get("prim")
    shape = (n_rays,)
    if (
        type(t) is not np.ndarray
        or type(prim) is not np.ndarray
        or t.shape != shape
        or prim.shape != shape
        or t.dtype.kind != "f"
        or prim.dtype.kind != "i"
    ):
        return None
    out = {"t": t, "prim": prim}
    b1, b2 = result.get("b1"), result.get("b2")
    if b1 is not None or b2 is not None:
        for b in (b1, b2):
            if type(b) is not np.ndarray or b.shape != shape or b.dtype.kind != "f":
                return None
        out["b1"], out["b2"] = b1, b2
    if n_rays <= _SCALAR_ROWS:
        # A few rays (one per scene is the common case): Python scalars beat array reductions.
        for p, x in zip(prim.tolist(), t.tolist(), strict=True):
            if p < -1 or p >= n_faces or (p == -1) != (x == math.inf):
                return None
        return out
    if prim.min() < -1 or prim.max() >= n_faces:
        return None
    if not np.array_equal(prim == -1, t == np.inf):
        return None
    return out


def validate_intersect(result: object, n_rays: int, n_faces: int) -> dict[str, np.ndarray]:
    """Check the form of ``intersect()``'s answer; return its "t", "prim" (and "b1", "b2").

    Raises TargetUnusable when ``result`` is not a mapping with "t" ((N,) float) and "prim"
    ((N,) signed integer); when b1/b2 are not both absent or both (N,) float; when a miss is
    not t = +inf together with prim = -1; when prim is neither -1 nor a face index in
    [0, n_faces). Any other hit (t NaN, -inf, negative, beyond tmax) is passed through: those
    are property violations, not form errors. Extra keys are dropped.
    """
    plain = _plain_answer(result, n_rays, n_faces)
    if plain is not None:
        return plain
    if not isinstance(result, Mapping):
        raise TargetUnusable(
            f"intersect() returned {describe(result)}; expected a mapping with keys 't' and "
            "'prim' (and optionally 'b1', 'b2')"
        )
    missing = [k for k in ("t", "prim") if k not in result]
    if missing:
        raise TargetUnusable(
            f"intersect() returned a mapping with keys {sorted(map(str, result))}; it lacks "
            f"{', '.join(repr(k) for k in missing)} (expected 't' and 'prim', optionally "
            "'b1' and 'b2')"
        )
    t = _array_of(result, "t", "intersect", n_rays, "f")
    prim = _array_of(result, "prim", "intersect", n_rays, "i")
    out = {"t": t, "prim": prim}
    has_b = [k in result and result[k] is not None for k in ("b1", "b2")]
    if any(has_b) and not all(has_b):
        given, absent = ("b1", "b2") if has_b[0] else ("b2", "b1")
        raise TargetUnusable(
            f"intersect() returned {given!r} without {absent!r}; give both barycentric "
            "coordinates or neither"
        )
    if all(has_b):
        out["b1"] = _array_of(result, "b1", "intersect", n_rays, "f")
        out["b2"] = _array_of(result, "b2", "intersect", n_rays, "f")

    bad_index = (prim < -1) | (prim >= n_faces)
    if bad_index.any():
        i = int(np.flatnonzero(bad_index)[0])
        raise TargetUnusable(
            f"intersect() returned prim={int(prim[i])} at {_where(bad_index)}; expected -1 "
            f"(a miss) or a face index in [0, {n_faces})"
        )
    miss = prim == -1
    inf_t = t == np.inf
    # A miss written only half-way: prim = -1 with a t other than +inf, or t = +inf with a
    # face index. Either way the two outputs disagree about whether the ray hit.
    half = miss != inf_t
    if half.any():
        i = int(np.flatnonzero(half)[0])
        raise TargetUnusable(
            f"intersect() returned t={float(t[i])!r} with prim={int(prim[i])} at "
            f"{_where(half)}; a miss is t=+inf together with prim=-1, a hit a face index "
            "with its distance"
        )
    return out


def validate_occluded(result: object, n_rays: int) -> np.ndarray:
    """Check the form of ``occluded()``'s answer: an (N,) bool array, or TargetUnusable."""
    if type(result) is np.ndarray and result.shape == (n_rays,) and result.dtype == np.bool_:
        return result  # the common case, without the conversions below
    a = np.asarray(result) if isinstance(result, np.ndarray | list | tuple) else None
    if a is None or a.shape != (n_rays,) or a.dtype != np.bool_:
        got = describe(result) if a is None else f"shape {a.shape} and dtype {a.dtype}"
        raise TargetUnusable(
            f"occluded() returned {got}; expected ({n_rays},) bool: True where something "
            "lies between the origin and tmax"
        )
    return a


#: The calls :func:`recording_rays` is collecting, or None (the default: nothing is kept).
_RAY_LOG: ContextVar[list[dict[str, Any]] | None] = ContextVar("robustray_ray_log", default=None)


@contextmanager
def recording_rays() -> Iterator[list[dict[str, Any]]]:
    """Collect every call into a target made inside the block, in call order.

    Each entry is ``{"method": "intersect" | "occluded", "origins", "directions", "tmax"}``
    holding copies of the arrays exactly as the target received them, after every transform
    the harness applies (a property's derived rays, the float32 copies, the batch layout),
    taken before the call, since a target may write into its inputs. A counterexample
    stores them so that a reader sees what the target was asked, not what the family drew.
    """
    log: list[dict[str, Any]] = []
    token = _RAY_LOG.set(log)
    try:
        yield log
    finally:
        _RAY_LOG.reset(token)


def _call_target(label: str, method: str, fn: Callable, rays: tuple, where: str, n_rays: int):
    """``fn(*rays)``; whatever it raises (but TargetUnusable) is re-raised as TargetRaised,
    chained, with a message naming the target and ``where`` it raised. A floating-point
    environment the call changed is restored (:func:`harness.targets.fpenv.check`)."""
    log = _RAY_LOG.get()
    if log is not None:
        o, d, t = (np.array(a, copy=True) for a in rays)
        log.append({"method": method, "origins": o, "directions": d, "tmax": t})
    try:
        return fn(*rays)
    except TargetUnusable:
        raise
    except Exception as exc:
        raise TargetRaised(
            f"target {label!r} raised {type(exc).__name__} in {where}: {exc}",
            method=method,
            n_rays=n_rays,
        ) from exc
    finally:
        # Before anything else runs: the answer's checks and the oracle (harness.targets.fpenv).
        fpenv.check(f"target {label!r}: {where}")


class _Checked:
    """What both checked intersectors hold: the target's object ``raw``, the scene's face
    count its answers are checked against, the label its errors name, and whether it has
    ``occluded``."""

    def __init__(self, raw: Any, n_faces: int, label: str) -> None:
        self.raw = raw
        self.n_faces = n_faces
        self.label = label
        self.has_occluded = callable(getattr(raw, "occluded", None))

    def _require_occluded(self, what: str, hint: str) -> None:
        if not self.has_occluded:
            raise InvalidArgument(
                f"target {self.label!r} has no {what} method; check {hint} before calling it"
            )


class CheckedIntersector(_Checked):
    """A target's intersector with its inputs copied and its outputs validated.

    ``intersect`` and ``occluded`` take float32 rays (copied, C-contiguous, so the target
    can neither see odd strides nor corrupt the caller's arrays), call the target, and check
    the form of the answer. An exception raised by the target is re-raised as
    :class:`TargetRaised` (chained), so callers tell "the target crashed on this batch"
    (``api.no_crash``) from "the target answers in the wrong form" (TargetUnusable).
    """

    def _call(self, method: str, fn: Callable, o, d, t) -> object:
        where = f"{method}() on a batch of {o.shape[0]} rays"
        return _call_target(self.label, method, fn, (o, d, t), where, o.shape[0])

    def intersect(self, origins, directions, tmax) -> dict[str, np.ndarray]:
        """Nearest hit per ray: {"t", "prim"[, "b1", "b2"]}, validated."""
        return self.intersect_checked_rays(*check_rays(origins, directions, tmax))

    def intersect_checked_rays(self, o, d, t) -> dict[str, np.ndarray]:
        """:meth:`intersect` on rays already in :func:`check_rays`'s form.

        ``o``, ``d`` (N, 3) and ``t`` (N,) must be C-contiguous float32 arrays that nothing
        else reads while the target may write into them (what check_rays returns, or a
        scene's slice of a fresh copy of a whole batch); skipping the per-call copies matters
        when every scene holds one ray.
        """
        res = self._call("intersect", self.raw.intersect, o, d, t)
        return validate_intersect(res, o.shape[0], self.n_faces)

    def occluded(self, origins, directions, tmax) -> np.ndarray:
        """Whether anything lies in (0, tmax] along each ray, validated."""
        self._require_occluded("occluded()", "TargetInfo.capabilities")
        return self.occluded_checked_rays(*check_rays(origins, directions, tmax))

    def occluded_checked_rays(self, o, d, t) -> np.ndarray:
        """:meth:`occluded` on rays in :func:`check_rays`'s form (see
        :meth:`intersect_checked_rays`)."""
        self._require_occluded("occluded()", "TargetInfo.capabilities")
        res = self._call("occluded", self.raw.occluded, o, d, t)
        return validate_occluded(res, o.shape[0])


# ---- the batched protocol (docs/architecture.md "Targets") --------------------------------


def _flat_batch(result: object, method: str, S: int, R: int, keys) -> object:
    """``result`` with each (S, R) array among ``keys`` flattened to (S * R,), or TargetUnusable.

    Only the shape is checked here (it is the one thing the per-ray checks cannot see);
    everything else is left to the per-ray validators on the flattened arrays. A result that
    is not a mapping is returned as it is, for them to reject.
    """
    if not isinstance(result, Mapping):
        return result
    flat = dict(result)
    for key in keys:
        if key not in result or result[key] is None:
            continue
        a = result[key]
        shape = getattr(a, "shape", None)
        if not isinstance(a, np.ndarray) or shape != (S, R):
            raise TargetUnusable(
                f"batched {method}() returned {key!r} of shape {shape} "
                f"({describe(a)}); expected ({S}, {R}): one value per ray of each scene"
            )
        flat[key] = a.reshape(S * R)
    return flat


def validate_intersect_batch(result: object, S: int, R: int, n_faces: int) -> dict[str, np.ndarray]:
    """:func:`validate_intersect` for a batched answer: (S, R) arrays, returned as (S * R,).

    The same checks as the per-scene path, on every ray of every scene (ray ``s * R + r`` in
    the messages is ray r of scene s), plus the (S, R) shape of every array.
    """
    flat = _flat_batch(result, "intersect", S, R, ("t", "prim", "b1", "b2"))
    try:
        return validate_intersect(flat, S * R, n_faces)
    except TargetUnusable as exc:
        raise TargetUnusable(
            f"batched answer (ray s * {R} + r is ray r of scene s): {exc}"
        ) from exc


def validate_occluded_batch(result: object, S: int, R: int) -> np.ndarray:
    """:func:`validate_occluded` for a batched answer: an (S, R) bool array, returned (S * R,)."""
    if not (isinstance(result, np.ndarray) and result.shape == (S, R)):
        raise TargetUnusable(
            f"batched occluded() returned {describe(result)}; expected ({S}, {R}) bool: "
            "True where something lies between the origin and tmax"
        )
    return validate_occluded(result.reshape(S * R), S * R)


class CheckedBatchIntersector(_Checked):
    """A target's batched intersector (S scenes at once), its outputs validated.

    The batched counterpart of :class:`CheckedIntersector`: ``raw`` answers
    ``intersect(origins (S, R, 3), directions (S, R, 3), tmax (S, R))`` with (S, R) arrays
    (and optionally ``occluded`` with an (S, R) bool array). The ``*_checked_rays`` methods
    take rays already copied and checked (float32, C-contiguous, of those shapes) and return
    the answers flattened to S * R rays, validated as strictly as the per-scene path; a raise
    inside the target becomes :class:`TargetRaised`.
    """

    def __init__(self, raw: Any, n_scenes: int, n_faces: int, label: str) -> None:
        super().__init__(raw, n_faces, label)
        self.n_scenes = n_scenes

    def _call(self, method: str, fn: Callable, o, d, t) -> object:
        where = f"batched {method}() on {o.shape[0]} scenes of {o.shape[1]} rays"
        return _call_target(self.label, method, fn, (o, d, t), where, o.shape[0] * o.shape[1])

    def intersect_checked_rays(self, o, d, t) -> dict[str, np.ndarray]:
        """``o``, ``d`` (S, R, 3), ``t`` (S, R) -> validated {"t", "prim"[, "b1", "b2"]},
        each (S * R,)."""
        res = self._call("intersect", self.raw.intersect, o, d, t)
        return validate_intersect_batch(res, o.shape[0], o.shape[1], self.n_faces)

    def occluded_checked_rays(self, o, d, t) -> np.ndarray:
        """``o``, ``d`` (S, R, 3), ``t`` (S, R) -> validated (S * R,) bool."""
        self._require_occluded("batched occluded()", "has_occluded")
        res = self._call("occluded", self.raw.occluded, o, d, t)
        return validate_occluded_batch(res, o.shape[0], o.shape[1])
