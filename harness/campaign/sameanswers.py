"""Which built-in targets answer a target's counterexamples bit for bit the same way.

A failing case of a third-party target that a built-in target (Embree through embreex, the
float32 Moller-Trumbore, robustray's pbrt kernel) answers identically is most likely that
library's behaviour: a wrapper of Embree fails where Embree fails. After a campaign has
stored its counterexamples, each one's case is run again, in a worker, on the target with
every call into it recorded (the scene, the rays exactly as the target received them, its
answer), and every recorded call is repeated on each installed built-in target. Answers are
compared bit for bit: t (as float64, NaN equal to NaN, -0 unlike +0), prim (so hit or miss
too), an occluded flag, or that the call raised. Barycentrics are not compared.

The result goes to ``same_answers.json`` in the results directory::

    {"format_version": 1, "builtins": ["embree", "embree-fast", "mt32", "robustray"],
     "unavailable": {"<built-in>": "why it did not load"},
     "counterexamples": {"counterexamples/<file>.json":
         {"property": ..., "target": ..., "same_as": {"<built-in>": true | false | null}}}}

null where the built-in target could not run the case. summary.json sums it per row
(``same_answers``), the closing table and the report say "same answers as embree-fast on all
N counterexamples", and :mod:`harness.known_findings` labels a row by behaviour from it.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from harness.targets.contract import contract_of
from harness.targets.errors import TargetRaised, TargetUnusable

__all__ = ["BUILTINS", "Recorder", "compare_case", "replay_calls"]

#: The built-in targets counterexamples are compared against.
BUILTINS = ("embree", "embree-fast", "mt32", "robustray")


class _RecordingIntersector:
    """A checked intersector whose every call is recorded (inputs copied before the call)."""

    def __init__(self, inner: Any, vertices: np.ndarray, faces: np.ndarray, calls: list):
        self._inner = inner
        self._scene = (np.array(vertices, np.float32), np.array(faces, np.int32))
        self._calls = calls
        self.raw = inner.raw
        self.has_occluded = inner.has_occluded

    def _record(self, method: str, fn: Callable, o, d, t):
        rays = tuple(np.array(a, np.float32, order="C", copy=True) for a in (o, d, t))
        try:
            answer = fn(o, d, t)
        except TargetRaised:
            self._calls.append((method, *self._scene, *rays, None))
            raise
        self._calls.append((method, *self._scene, *rays, answer))
        return answer

    def intersect(self, o, d, t):
        return self._record("intersect", self._inner.intersect, o, d, t)

    def intersect_checked_rays(self, o, d, t):
        return self._record("intersect", self._inner.intersect_checked_rays, o, d, t)

    def occluded(self, o, d, t):
        return self._record("occluded", self._inner.occluded, o, d, t)

    def occluded_checked_rays(self, o, d, t):
        return self._record("occluded", self._inner.occluded_checked_rays, o, d, t)


class Recorder:
    """Stands for a loaded target in a property check and records every call into it.

    It builds scene by scene (no batched path: the protocol requires both paths to answer
    alike) and keeps the target's contract, so the check asks exactly what it asks the
    target itself.
    """

    def __init__(self, target: Any) -> None:
        self._target = target
        self.calls: list[tuple] = []
        self.contract = contract_of(target)
        self.name = getattr(target, "name", "target")
        self.capabilities = getattr(target, "capabilities", None)

    def build(self, vertices: np.ndarray, faces: np.ndarray) -> _RecordingIntersector:
        """The target's intersector for one scene, with its calls recorded."""
        return _RecordingIntersector(
            self._target.build(vertices, faces), vertices, faces, self.calls
        )


def _same_t(a: np.ndarray, b: np.ndarray) -> bool:
    x, y = np.asarray(a, np.float64), np.asarray(b, np.float64)
    if x.shape != y.shape:
        return False
    eq = ((x == y) & (np.signbit(x) == np.signbit(y))) | (np.isnan(x) & np.isnan(y))
    return bool(eq.all())


def _same(method: str, a: Any, b: Any) -> bool:
    if a is None or b is None:
        return a is None and b is None  # both raised
    if method == "occluded":
        return bool(np.array_equal(np.asarray(a, bool), np.asarray(b, bool)))
    return _same_t(a["t"], b["t"]) and bool(
        np.array_equal(np.asarray(a["prim"], np.int64), np.asarray(b["prim"], np.int64))
    )


def replay_calls(calls: list[tuple], other: Any) -> bool:
    """Whether ``other`` (a loaded target) answers every recorded call as recorded."""
    built: dict[tuple[bytes, bytes], Any] = {}
    for method, v, f, o, d, t, answer in calls:
        key = (v.tobytes(), f.tobytes())
        if key not in built:
            built[key] = other.build(v, f)
        sc = built[key]
        if method == "occluded" and not sc.has_occluded:
            return False
        try:
            got = getattr(sc, method)(o, d, t)
        except TargetRaised:
            got = None
        if not _same(method, answer, got):
            return False
    return True


def compare_case(
    prop: Any, case: Any, target: Any, others: dict[str, Any]
) -> dict[str, bool | None]:
    """Per built-in target in ``others`` (name -> loaded target, None when unavailable):
    whether it answers every call ``prop``'s check of ``case`` makes into ``target`` bit for
    bit the same way; None when it is unavailable or could not build the case's scenes."""
    recorder = Recorder(target)
    prop.check(case, recorder)
    out: dict[str, bool | None] = {}
    for name, other in others.items():
        if other is None or not recorder.calls:
            out[name] = None
            continue
        try:
            out[name] = replay_calls(recorder.calls, other)
        except TargetUnusable:
            out[name] = None
    return out
