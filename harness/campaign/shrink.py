"""A generic shrinker over the float leaves of a case's JSON form.

A case is a one-case batch; its ``to_json()`` holds the floats exactly (``float.hex()``
strings or JSON numbers). The shrinker replaces one float leaf at a time by a *simpler*
value and keeps the change only if the property still reports a violation on the rebuilt
case. Simpler is a strict order on floats, so the search terminates:

    0  <  finite with fewer significant bits  <  (same bits) exponent nearer 0  <  negative
    <  non-finite

Candidates for a leaf x, simplest first: 0; +-1 and small integers 2..8; x with its sign
dropped; x rounded to fewer significant bits (toward zero and to nearest); x scaled by a
power of two so its exponent is nearer 0; the power of two below |x|. Every candidate of a
float32 value is a float32 value (truncation and power-of-two scaling toward exponent 0 keep
representability), so a family's ``from_json`` never has to round. Leaves under a key named
``meta`` (readable parameters) or ``params`` (the family's settings) are not inputs and are
left alone.

Passes over all leaves repeat until none changes (a fixpoint) or the time or check budget
runs out; then the simplest failing case reached so far is the answer, and its statistics say
why the search stopped (``stopped``: ``"time"`` or ``"checks"``; None at a fixpoint). A trial
tree the search has judged before (the last pass re-tries every leaf after the last accepted
change against the same case) is answered from a memo keyed by the tree's JSON text, not
checked again (by a digest of the text, so the memo stays small for large scenes).

A leaf that cannot shrink has every candidate refused: about 130 for a float64, over 1,000
for a float64 near the ends of its range. A caller that can judge many trials in one check
(``judge_many``) has them judged in chunks of growing size, simplest first; the simplest that
fails is then confirmed alone before it is accepted, so every accepted step fails under
``still_fails`` itself, and the steps are those of the one-by-one search wherever the two
judges agree. A campaign's checks cost about the same for one case as for dozens
(numpy's fixed cost per call dominates), so a chunk costs about what one trial did.

Modelled on Hypothesis's shrinker, whose passes likewise only ever accept strictly simpler
values (hypothesis ``internal/conjecture/shrinker.py``, "Designing Shrink Passes").
"""

from __future__ import annotations

import copy
import hashlib
import json
import math
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Any

from .jsonio import is_hex_float

__all__ = ["SKIP_KEYS", "ShrinkStats", "candidates", "complexity", "leaves", "shrink_json"]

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


def candidates(x: float) -> Iterator[float]:
    """Simpler replacements for ``x``, simplest first (may repeat; callers dedupe)."""
    yield 0.0
    sign = -1.0 if math.copysign(1.0, x) < 0 else 1.0
    for k in range(1, 9):
        yield sign * k
        yield -sign * k
    if not math.isfinite(x):
        return
    if x < 0:
        yield -x
    bits = _significant_bits(x)
    for b in range(1, bits):
        yield _round_bits(x, b, nearest=False)
        yield _round_bits(x, b, nearest=True)
    e = _exponent(x)
    step = -1 if e > 0 else 1
    for target in range(0, e, -step):
        yield math.ldexp(x, target - e)
    yield math.copysign(math.ldexp(1.0, e), x)


def leaves(node: Any, path: tuple = ()) -> Iterator[tuple[tuple, float, bool]]:
    """(path, value, is_hex) of every float leaf the shrinker edits (outside the
    :data:`SKIP_KEYS` subtrees)."""
    if isinstance(node, dict):
        for k, v in node.items():
            if k not in SKIP_KEYS:
                yield from leaves(v, (*path, k))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            yield from leaves(v, (*path, i))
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


class _Stopped(Exception):
    """A budget of :func:`shrink_json` ran out before the next check."""


def _digest(tree: dict[str, Any]) -> bytes:
    """The memo's key of a trial: a digest of its JSON text with sorted keys."""
    return hashlib.blake2b(json.dumps(tree, sort_keys=True).encode()).digest()


#: Trials judged together: the first chunk of a leaf's candidates, and the largest.
_FIRST_CHUNK, _LARGEST_CHUNK = 4, 256


def shrink_json(
    case: dict[str, Any],
    still_fails: Callable[[dict[str, Any]], bool],
    *,
    judge_many: Callable[[list[dict[str, Any]]], list[bool]] | None = None,
    time_limit: float = 10.0,
    max_checks: int = 20_000,
) -> tuple[dict[str, Any], ShrinkStats]:
    """Shrink ``case`` (a JSON tree) while ``still_fails`` holds.

    ``still_fails(tree)`` must return True only if the rebuilt case still violates the
    property (and False, not raise, when the tree cannot be rebuilt), and must not modify
    ``tree``: trials share their unchanged subtrees with the current best. ``judge_many``,
    when given, says of several trees at once what ``still_fails`` would say of each (a
    list of bools, one per tree, in order). The input is not modified; the result always
    satisfies ``still_fails`` if the input did. ``time_limit`` may be 0 (no trial at all: the
    input comes back, marked as stopped by time). ``checks`` counts every tree judged, alone
    or in a chunk.
    """
    stats = ShrinkStats()
    start = time.monotonic()
    best = copy.deepcopy(case)
    # Verdicts by the trial's JSON text: sorting keys makes equal trees equal text, and the
    # exact leaves (hex strings, JSON numbers) round-trip, so equal text is an equal case.
    seen: dict[bytes, bool] = {}
    # The trees whose verdict is still_fails' own (judged alone), not judge_many's.
    alone: set[bytes] = set()

    def room() -> int:
        """How many more trees may be checked; _Stopped when a budget has run out."""
        if time.monotonic() - start >= time_limit:
            stats.stopped = "time"
            raise _Stopped
        if stats.checks >= max_checks:
            stats.stopped = "checks"
            raise _Stopped
        return max_checks - stats.checks

    def judged(trials: list[dict[str, Any]], keys: list[bytes]) -> list[bool]:
        """The verdicts of ``trials`` (memo first), the unknown ones in one call."""
        unknown = [i for i, k in enumerate(keys) if k not in seen]
        stats.memo_hits += len(trials) - len(unknown)
        if unknown:
            room()
            if judge_many is None or len(unknown) == 1:
                verdicts = [still_fails(trials[i]) for i in unknown]
                alone.update(keys[i] for i in unknown)
            else:
                verdicts = judge_many([trials[i] for i in unknown])
            stats.checks += len(unknown)
            for i, v in zip(unknown, verdicts, strict=True):
                seen[keys[i]] = bool(v)
        return [seen[k] for k in keys]

    def fails_alone(trial: dict[str, Any], key: bytes) -> bool:
        """``still_fails(trial)`` of a trial judge_many says fails (the memo's verdict where
        it is still_fails' own already)."""
        if key not in alone:
            room()
            stats.checks += 1
            seen[key] = still_fails(trial)
            alone.add(key)
        return seen[key]

    def shrink_leaf(path: tuple, x: float, is_hex: bool) -> dict[str, Any] | None:
        """The trial with the leaf at its simplest failing candidate, or None."""
        current = complexity(x)
        simpler = [c for c in dict.fromkeys(candidates(x)) if complexity(c) < current]
        size = 1 if judge_many is None else _FIRST_CHUNK
        at = 0
        while at < len(simpler):
            n = min(size, room())
            chunk = simpler[at : at + n]
            at += len(chunk)
            size = min(4 * size, _LARGEST_CHUNK)
            trials = [_replaced(best, path, float.hex(c) if is_hex else c) for c in chunk]
            keys = [_digest(t) for t in trials]
            for trial, key, fails in zip(trials, keys, judged(trials, keys), strict=True):
                if fails and fails_alone(trial, key):
                    return trial
        return None

    changed = True
    try:
        while changed:
            changed = False
            stats.passes += 1
            for path, x, is_hex in list(leaves(best)):
                trial = shrink_leaf(path, x, is_hex)
                if trial is not None:
                    best = trial
                    stats.accepted += 1
                    changed = True
    except _Stopped:
        pass
    stats.elapsed = time.monotonic() - start
    return best, stats
