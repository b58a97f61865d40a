"""A generic shrinker over the float leaves of a case's JSON form.

A case is a one-case batch; its ``to_json()`` holds the floats exactly (``float.hex()``
strings or JSON numbers). The shrinker replaces one float leaf at a time by a *simpler*
value and keeps the change only if the property still reports a violation on the rebuilt
case. Simpler is a strict order on floats, so the search terminates:

    0  <  finite with fewer significant bits  <  (same bits) exponent nearer 0  <  negative
    <  non-finite

Candidates for a leaf x come in three ladders, each ordered simplest first: the head (0,
+-1 and small integers 2..8, x with its sign dropped); x rounded to b significant bits for
b = 1, 2, ... (toward zero and to nearest); x scaled by a power of two so its exponent is
nearer 0 (exponent 0 first). The head is tried rung by rung. The other two ladders are
searched as Hypothesis searches an ordered range: their first rungs in order, then rungs at
doubling distances, then a bisection for the simplest rung that fails between one that holds
and one that fails. A leaf that cannot shrink costs about 35 checks instead of one per rung
(about 130 for a float64, over 1,000 for a float64 near the ends of its range); the price is
that a ladder whose failing rungs are scattered may keep a failing rung that is not its
simplest. Every candidate of a float32 value is a float32 value (truncation and power-of-two
scaling toward exponent 0 keep representability), so a family's ``from_json`` never has to
round. Leaves under a key named ``meta`` (readable parameters) or ``params`` (the family's
settings) are not inputs and are left alone.

Passes over all leaves repeat until none changes (a fixpoint) or the time or check budget
runs out; then the simplest failing case reached so far is the answer, and its statistics say
why the search stopped (``stopped``: ``"time"`` or ``"checks"``; None at a fixpoint). A trial
tree the search has judged before (the last pass re-tries every leaf after the last accepted
change against the same case) is answered from a memo keyed by the tree's JSON text, not
checked again (by a digest of the text, so the memo stays small for large scenes).

Modelled on Hypothesis's shrinker, whose passes likewise only ever accept strictly simpler
values (hypothesis ``internal/conjecture/shrinker.py``, "Designing Shrink Passes"), and
whose ``find_integer`` probes at doubling distances the same way.
"""

from __future__ import annotations

import copy
import hashlib
import json
import math
import time
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from typing import Any, NamedTuple, TypeVar

from .jsonio import is_hex_float

__all__ = ["SKIP_KEYS", "Ladders", "ShrinkStats", "complexity", "ladders", "shrink_json"]

_T = TypeVar("_T")

#: Case keys the shrinker leaves alone: meta holds readable parameters and params the
#: family settings; neither is an input.
SKIP_KEYS = frozenset({"meta", "params"})


@dataclass
class ShrinkStats:
    checks: int = 0
    accepted: int = 0
    passes: int = 0
    elapsed: float = 0.0
    memo_hits: int = 0  # trials answered from the memo instead of a check
    stopped: str | None = None  # "time" or "checks" when a budget ran out before a fixpoint

    @property
    def exhausted(self) -> bool:
        """True when a budget ran out before a fixpoint (the case is shrunk partially)."""
        return self.stopped is not None

    def to_json(self) -> dict[str, Any]:
        """The statistics as a counterexample records them."""
        return {
            "checks": self.checks,
            "accepted": self.accepted,
            "passes": self.passes,
            "memo_hits": self.memo_hits,
            "elapsed": round(self.elapsed, 3),
            "fixpoint": not self.exhausted,
            "stopped": self.stopped,
        }


def _significant_bits(x: float) -> int:
    m, _ = math.frexp(abs(x))
    n = int(m * (1 << 53))  # exact: 53-bit integer
    return 53 - ((n & -n).bit_length() - 1)


def _exponent(x: float) -> int:
    return math.frexp(x)[1] - 1  # floor(log2 |x|)


def complexity(x: float) -> tuple[int, int, int, int]:
    """The order the shrinker minimises (smaller is simpler)."""
    if x == 0:
        return (0, 0, 0, 0)
    if not math.isfinite(x):
        return (2, 0, 0, 0)
    return (1, _significant_bits(x), abs(_exponent(x)), int(x < 0))


def _round_bits(x: float, bits: int, nearest: bool) -> float:
    m, e = math.frexp(x)
    scale = float(1 << bits)
    r = round(m * scale) if nearest else math.trunc(m * scale)
    return math.ldexp(r / scale, e)


class Ladders(NamedTuple):
    """The simpler replacements for a leaf, each ladder simplest first (rungs may repeat a
    value or be no simpler than the leaf; the shrinker skips those).

    ``head``: 0, +-1 .. +-8 (the leaf's sign first), the leaf with its sign dropped.
    ``bits``: rung b - 1 holds the leaf rounded to b significant bits, toward zero and to
    nearest, for b = 1 .. (its bits - 1). ``scales``: the leaf times a power of two, its
    exponent moved to 0, then to each exponent between 0 and its own, nearest 0 first.
    """

    head: list[float]
    bits: list[tuple[float, float]]
    scales: list[float]


def ladders(x: float) -> Ladders:
    """The :class:`Ladders` of ``x`` (only the head for a non-finite ``x``)."""
    sign = -1.0 if math.copysign(1.0, x) < 0 else 1.0
    head = [0.0]
    for k in range(1, 9):
        head += [sign * k, -sign * k]
    if not math.isfinite(x):
        return Ladders(head, [], [])
    if x < 0:
        head.append(-x)
    bits = [
        (_round_bits(x, b, nearest=False), _round_bits(x, b, nearest=True))
        for b in range(1, _significant_bits(x))
    ]
    e = _exponent(x)
    step = -1 if e > 0 else 1
    scales = [math.ldexp(x, target - e) for target in range(0, e, -step)]
    return Ladders(head, bits, scales)


def _first_rung(rungs: int, attempt: Callable[[int], _T | None], linear: int) -> _T | None:
    """What ``attempt`` gives at the simplest rung of a ladder of ``rungs`` where it gives
    anything (None where it gives nothing): the first ``linear`` rungs in order, then rungs
    at doubling distances from them (the last rung always among them), then a bisection
    between the last rung probed that gave nothing and the first that gave something.

    A ladder whose rungs give something at one stretch and nothing around it is searched
    from its simple end, so a failure that needs the rounding to go up (a score that must
    not fall) is found as a failure near the leaf is."""
    for k in range(min(linear, rungs)):
        got = attempt(k)
        if got is not None:
            return got
    holds, step = linear - 1, 1
    while holds < rungs - 1:
        probe = min(holds + step, rungs - 1)
        got = attempt(probe)
        if got is not None:
            while probe - holds > 1:
                mid = (holds + probe) // 2
                nearer = attempt(mid)
                if nearer is None:
                    holds = mid
                else:
                    got, probe = nearer, mid
            return got
        holds, step = probe, 2 * step
    return None


class _Stopped(Exception):
    """A budget of :func:`shrink_json` ran out before the next check."""


def _leaves(node: Any, path: tuple = ()) -> Iterator[tuple[tuple, float, bool]]:
    """(path, value, is_hex) of every float leaf outside ``meta`` subtrees."""
    if isinstance(node, dict):
        for k, v in node.items():
            if k not in SKIP_KEYS:
                yield from _leaves(v, (*path, k))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            yield from _leaves(v, (*path, i))
    elif isinstance(node, float):
        yield path, node, False
    elif is_hex_float(node):
        x = float.fromhex(node) if "x" in node.lower() else float(node)
        yield path, x, True


def _replaced(node: Any, path: tuple, value: Any) -> Any:
    """A copy of ``node`` with the leaf at ``path`` set to ``value``.

    Only the containers on the path are copied; every other subtree is shared with ``node``.
    A deep copy per trial took a third of the shrinking time on one-case scene batches.
    """
    if not path:
        return value
    out = list(node) if isinstance(node, list) else dict(node)
    out[path[0]] = _replaced(node[path[0]], path[1:], value)
    return out


def shrink_json(
    case: dict[str, Any],
    still_fails: Callable[[dict[str, Any]], bool],
    *,
    time_limit: float = 10.0,
    max_checks: int = 20_000,
) -> tuple[dict[str, Any], ShrinkStats]:
    """Shrink ``case`` (a JSON tree) while ``still_fails`` holds.

    ``still_fails(tree)`` must return True only if the rebuilt case still violates the
    property (and False, not raise, when the tree cannot be rebuilt), and must not modify
    ``tree``: trials share their unchanged subtrees with the current best. The input is not
    modified; the result always satisfies ``still_fails`` if the input did. ``time_limit``
    may be 0 (no trial at all: the input comes back, marked as stopped by time).
    """
    stats = ShrinkStats()
    start = time.monotonic()
    best = copy.deepcopy(case)
    # Verdicts by the trial's JSON text: sorting keys makes equal trees equal text, and the
    # exact leaves (hex strings, JSON numbers) round-trip, so equal text is an equal case.
    seen: dict[bytes, bool] = {}

    def trial_fails(trial: dict[str, Any]) -> bool:
        text = hashlib.blake2b(json.dumps(trial, sort_keys=True).encode()).digest()
        if text in seen:
            stats.memo_hits += 1
            return seen[text]
        if time.monotonic() - start >= time_limit or stats.checks >= max_checks:
            stats.stopped = "time" if time.monotonic() - start >= time_limit else "checks"
            raise _Stopped
        stats.checks += 1
        fails = seen[text] = still_fails(trial)
        return fails

    def shrink_leaf(path: tuple, x: float, is_hex: bool) -> dict[str, Any] | None:
        """The trial that replaces the leaf by its simplest failing candidate, or None."""
        current = complexity(x)
        tried: set[float] = set()

        def first_failing(values: Iterable[float]) -> dict[str, Any] | None:
            for c in values:
                if c in tried or complexity(c) >= current:
                    continue
                tried.add(c)
                trial = _replaced(best, path, float.hex(c) if is_hex else c)
                if trial_fails(trial):
                    return trial
            return None

        steps = ladders(x)
        trial = first_failing(steps.head)
        if trial is None:
            trial = _first_rung(len(steps.bits), lambda k: first_failing(steps.bits[k]), 3)
        if trial is None:
            trial = _first_rung(
                len(steps.scales), lambda k: first_failing(steps.scales[k : k + 1]), 1
            )
        return trial

    changed = True
    try:
        while changed:
            changed = False
            stats.passes += 1
            for path, x, is_hex in list(_leaves(best)):
                trial = shrink_leaf(path, x, is_hex)
                if trial is not None:
                    best = trial
                    stats.accepted += 1
                    changed = True
    except _Stopped:
        pass
    stats.elapsed = time.monotonic() - start
    return best, stats
