"""Toy families, targets and properties for the campaign runner's tests (a runner plugin).

Loaded with ``import_plugins([TOYS])`` in the tests and in every worker (by file path), never
imported as a normal module, so registration happens once per process.

- family ``toy.unit``: x ~ U(0, 1) in the working precision; ``params["poison"]`` is a list of
  ``[batch, index, value]`` that overwrite chosen cases (planted failures and crashes).
- targets ``toy:ok`` (evaluate(x) = x, capabilities {"occluded"}), ``toy:builtin`` (the same,
  flagged built-in), ``toy:segv`` / ``toy:abort`` / ``toy:exit`` / ``toy:hang`` (misbehave on
  any x >= 1000, like foreign code on a poisonous ray), ``toy:raise`` (always raises),
  ``toy:unusable`` (raises TargetUnusable on load), ``toy:loadcrash`` (segfaults on load).
- properties ``toy.small`` (evaluate(x) < 10; metric "value"; the score of a violation and
  the hunting score are the value), ``toy.flat`` (the same, every violation scoring 1),
  ``toy.needs_occ`` (requires "occluded"), ``toy.ref`` (reference level), ``toy.rate``
  (metric only: counts x > 0.5 as events), ``toy.undecided`` (its oracle cannot decide
  x > 0.9: an inconclusive property), ``toy.slow_shrink`` (reference level: x in (0.5, 0.9)
  violates it, and every one-case check, the shrinker's, takes :data:`SLOW_CHECK` seconds),
  ``toy.slow_batch`` (evaluate(x) < 0.9, every check taking :data:`SLOW_BATCH` seconds),
  ``toy.pair_low`` / ``toy.pair_high`` (evaluate(x) < 10 / < 1000, the case group
  ``toy.pair``, on batches with planted values; checked together they log each call to the
  file :data:`GROUP_LOG` names, and raise on a batch holding a value in (500, 1000)).
"""

from __future__ import annotations

import ctypes
import os
import time
from dataclasses import dataclass

import numpy as np
from hypothesis import strategies as st

from harness.campaign import TargetUnusable, register_family, register_target
from harness.properties import BatchOutcome, Metric, Property, register
from robustray.precision import FLOAT32, FLOAT64

_PRECS = {"float32": FLOAT32, "float64": FLOAT64}


@dataclass
class ToyBatch:
    x: np.ndarray
    family: str = "toy.unit"

    @property
    def n_cases(self) -> int:
        return int(self.x.size)

    def take(self, indices):
        return ToyBatch(self.x[np.asarray(indices, dtype=np.int64)], self.family)

    def to_json(self):
        return {
            "family": self.family,
            "dtype": self.x.dtype.name,
            "x": [float.hex(float(v)) for v in self.x],
            "meta": {"note": 0.5},
        }

    @classmethod
    def from_json(cls, data):
        dtype = np.dtype(data["dtype"])
        vals = [float.fromhex(v) for v in data["x"]]
        x = np.array(vals, dtype=dtype)
        if not np.array_equal(x.astype(np.float64), np.array(vals), equal_nan=True):
            raise ValueError("value not representable in the batch dtype")
        return cls(x, data["family"])


def gen(family, params, seed, batch_index, n_cases, prec):
    rng = np.random.default_rng(seed)
    x = rng.uniform(0.0, 1.0, n_cases).astype(prec.dtype)
    for b, i, v in params.get("poison", []):
        if b == batch_index and i < n_cases:
            x[i] = prec.type(v)
    return ToyBatch(x, family)


register_family("toy.unit", gen, ToyBatch.from_json)


class Toy:
    capabilities = ("occluded",)
    builtin = False
    name = "toy"

    def __init__(self, misbehave=None):
        self.misbehave = misbehave

    def evaluate(self, x):
        if self.misbehave is not None and bool((x >= 1000).any()):
            if self.misbehave == "segv":
                ctypes.string_at(0)
            elif self.misbehave == "abort":
                os.abort()
            elif self.misbehave == "exit":
                os._exit(7)
            elif self.misbehave == "hang":
                time.sleep(3600)
        if self.misbehave == "raise":
            raise RuntimeError("toy target refuses")
        return x.copy()


class ToyBuiltin(Toy):
    builtin = True
    capabilities = ()


def _unusable():
    raise TargetUnusable("toy:unusable: expected a factory, got the number 42")


def _loadcrash():
    ctypes.string_at(0)


register_target("toy:ok", Toy)
register_target("toy:builtin", ToyBuiltin)
for _kind in ("segv", "abort", "exit", "hang", "raise"):
    register_target(f"toy:{_kind}", lambda k=_kind: Toy(k))
register_target("toy:unusable", _unusable)
register_target("toy:loadcrash", _loadcrash)


def _hexes(x):
    return [float.hex(float(v)) for v in np.asarray(x).ravel()]


class _Toy(Property):
    """What the toy properties share: the toy family, the intersector level (a toy of the
    reference level says so) and no case detail to describe (a toy with some overrides)."""

    families = ("toy.unit",)
    level = "intersector"

    def describe_case(self, case, target):
        return {}, {}


@register
class Small(_Toy):
    id = "toy.small"
    claim = "The toy target's value of every case is below 10."
    metrics = {"value": "the target's value"}
    precisions = ("float32", "float64")
    score_description = "the target's value"

    def scores(self, v):
        return v

    def check(self, batch, target):
        v = target.evaluate(batch.x)
        return BatchOutcome.from_mask(
            v >= 10, metrics={"value": Metric.of(v)}, score=self.scores(v)
        )

    def describe_case(self, case, target):
        return {"bound": float.hex(10.0)}, {"value": _hexes(target.evaluate(case.x))}

    def hunt_strategy(self, prec):
        return st.floats(0, 20, width=prec.bits).map(
            lambda v: ToyBatch(np.array([v], dtype=prec.dtype))
        )

    def score(self, case, target):
        return float(target.evaluate(case.x)[0])


@register
class NeedsOcc(_Toy):
    id = "toy.needs_occ"
    claim = "Toy: needs an occluded() query."
    requires = frozenset({"occluded"})

    def check(self, batch, target):
        return BatchOutcome.from_mask(np.zeros(batch.n_cases, dtype=bool))


@register
class Ref(_Toy):
    id = "toy.ref"
    claim = "Toy: a reference-level claim about robustray's own routine."
    level = "reference"

    def check(self, batch, target):
        return BatchOutcome.from_mask(batch.x < 0)


@register
class Rate(_Toy):
    id = "toy.rate"
    claim = "Toy: measures how often x exceeds one half (a metric, not a claim)."
    metric_only = True

    def check(self, batch, target):
        events = batch.x > 0.5
        return BatchOutcome.from_mask(
            events, metrics={"rate": Metric.of(events.astype(np.float64))}
        )


@register
class Poisoned(Small):
    """toy.small on batches with planted values: batch 1 case 7 and batch 2 case 3."""

    id = "toy.poisoned"
    claim = "The toy target's value is below 10, on batches with planted large values."
    precisions = ("float32",)
    family_params = {"toy.unit": {"poison": [[1, 7, 1234.567], [2, 3, 4321.0]]}}


@register
class Flat(Small):
    """toy.poisoned whose violations all score 1: the worst is the first."""

    id = "toy.flat"
    claim = "The toy target's value is below 10 (every violation scores 1)."
    precisions = ("float32",)
    family_params = Poisoned.family_params
    score_description = "1 for every violation"

    def scores(self, v):
        return np.ones(v.shape)


@register
class AllPoisoned(Small):
    """toy.small on a batch 0 whose eight cases are all planted large values."""

    id = "toy.allpoison"
    claim = "The toy target's value is below 10, on a batch of planted large values."
    precisions = ("float32",)
    family_params = {"toy.unit": {"poison": [[0, i, 2000.0] for i in range(8)]}}


#: Seconds of one one-case check of toy.slow_shrink: a shrink to its fixpoint takes about 25.
SLOW_CHECK = 0.05


@register
class SlowShrink(_Toy):
    """A claim whose counterexamples shrink slowly: the shrinker judges one-case batches."""

    id = "toy.slow_shrink"
    claim = "Toy: x is at most one half or at least 0.9 (slow to shrink)."
    level = "reference"
    precisions = ("float32", "float64")

    def check(self, batch, target):
        if batch.n_cases == 1:
            time.sleep(SLOW_CHECK)
        return BatchOutcome.from_mask((batch.x > 0.5) & (batch.x < 0.9))

    def describe_case(self, case, target):
        return {"excluded": [float.hex(0.5), float.hex(0.9)]}, {"x": _hexes(case.x)}


#: Seconds of every check of toy.slow_batch: long enough to kill a worker in the middle of one.
SLOW_BATCH = 0.25


@register
class SlowBatch(_Toy):
    """A claim slow to check on every batch, so that a worker can be killed during one."""

    id = "toy.slow_batch"
    claim = "Toy: the value of every case is below 0.9 (checked slowly)."
    precisions = ("float32", "float64")

    def check(self, batch, target):
        time.sleep(SLOW_BATCH)
        v = target.evaluate(batch.x)
        return BatchOutcome.from_mask(v >= 0.9, metrics={"value": Metric.of(v)})

    def describe_case(self, case, target):
        return {}, {"value": _hexes(target.evaluate(case.x))}


@register
class Undecided(_Toy):
    """A claim whose toy oracle cannot decide the cases with x > 0.9 (and finds no
    violation): what a property with undecided cases looks like to the runner."""

    id = "toy.undecided"
    claim = "Toy: x < 10, decided only for x <= 0.9."
    precisions = ("float32",)

    def check(self, batch, target):
        x = target.evaluate(batch.x)
        return BatchOutcome.from_mask(x >= 10, undecided=(x > 0.9) & (x < 10))


#: Environment variable naming a file that toy.pair_*'s check_group appends one line to per
#: call (the runner's tests read it to see which jobs ran together).
GROUP_LOG = "ROBUSTRAY_TOY_GROUP_LOG"


class _Pair(Small):
    """toy.small in the case group ``toy.pair``: checked together, the group's check_group
    evaluates the target once for both properties; it raises on a batch holding a value
    between 500 and 1000 (so the runner must run each property alone), which each check
    alone judges as toy.small does."""

    case_group = "toy.pair"
    precisions = ("float32",)
    family_params = {"toy.unit": {"poison": [[1, 2, 700.0], [2, 5, 2000.0]]}}

    @classmethod
    def check_group(cls, props, batch, target):
        if ((batch.x > 500) & (batch.x < 1000)).any():
            raise RuntimeError("toy.pair: a value in (500, 1000) fails the group's check")
        log = os.environ.get(GROUP_LOG)
        if log:
            with open(log, "a") as f:
                f.write(" ".join(p.id for p in props) + "\n")
        v = target.evaluate(batch.x)
        return [p.outcome(v) for p in props]

    def check(self, batch, target):
        return self.outcome(target.evaluate(batch.x))

    def outcome(self, v):
        return BatchOutcome.from_mask(
            v >= self.bound, metrics={"value": Metric.of(v)}, score=self.scores(v)
        )


@register
class PairLow(_Pair):
    id = "toy.pair_low"
    claim = "The toy target's value is below 10 (case group toy.pair)."
    bound = 10.0


@register
class PairHigh(_Pair):
    id = "toy.pair_high"
    claim = "The toy target's value is below 1000 (case group toy.pair)."
    bound = 1000.0
