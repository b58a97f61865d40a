"""The memory properties' batch filter changes nothing, on sound and on broken allocators.

``arena.*`` and ``blocked.*`` clear most cases with batch-wide integer checks
(:mod:`harness.oracle.memory`'s ``batch_*``) and judge the rest case by case. On robustray's
own classes every case is cleared, so the per-case tier would never be exercised; here each
property runs on adversarial integer inputs (exact zeros, ties at the block size, requests
just past it, a reset before every request, the largest alignment, resolutions of one
element and exact multiples of the block) and with planted defects in robustray's memory
classes (monkeypatched: overlapping, misaligned, clobbering, unaccounted, unreused, wrongly
indexed, wrongly written), once through the filter and once with the exact tier forced: the
outcomes (counts, every violating index, every metric but ``oracle.filter_failed``) and the
violation kinds must be identical. Two replays place blocks at different addresses, and the
first violation reported among several can follow the address order, so the messages are
compared on one set of replays judged by both tiers (:meth:`decide`).
"""

from __future__ import annotations

import contextlib
import dataclasses

import numpy as np
import pytest

import harness.properties.outcome as property_outcome
import robustray.memory as rm
from harness.families import gen
from harness.oracle import force_exact
from harness.properties import load_catalogue
from robustray.precision import FLOAT32, FLOAT64

_REGISTRY = load_catalogue()
_ARENA = ("arena.no_overlap", "arena.aligned", "arena.reuse", "arena.accounting")
_BLOCKED = ("blocked.indexing", "blocked.roundtrip")


def _arena_variant(batch, kind: str):
    a = {k: np.array(v, copy=True) for k, v in batch.arrays.items()}
    block = a["block_size"][:, None]
    if kind == "zeros":
        a["bytes"][:] = 0
    elif kind == "block_ties":
        a["bytes"] = np.broadcast_to(block, a["bytes"].shape).copy()
    elif kind == "past_block":
        a["bytes"] = np.broadcast_to(block + 1, a["bytes"].shape).copy()
    elif kind == "reset_every":
        a["reset"][:, 1:] = True
        a["bytes"][:, ::3] = 0
    elif kind == "align_max":
        a["align"][:] = 64
        a["bytes"][:, 1::2] = 1
    return dataclasses.replace(batch, arrays=a)


def _blocked_variant(batch, kind: str):
    a = {k: np.array(v, copy=True) for k, v in batch.arrays.items()}
    b = np.left_shift(1, a["log_block_size"])
    if kind == "one_element":
        a["u_res"][:] = 1
        a["v_res"][:] = 1
    elif kind == "multiples":
        a["u_res"] = b * (1 + a["u_res"] % 3)
        a["v_res"] = b * (1 + a["v_res"] % 2)
    elif kind == "unit_blocks":
        a["log_block_size"][:] = 0
    elif kind == "zero_values":
        a["value_scale"][:] = 0
    return dataclasses.replace(batch, arrays=a)


def _result(prop, batch):
    """The outcome (filter failures left out), the violation kinds and the verdicts; and the
    number of cases the filter did not clear."""
    ev = prop.evaluate(batch)
    out = property_outcome.BatchOutcome.from_mask(ev.violated, ev.undecided, ev.metrics).to_json()
    out["metrics"] = {
        k: v for k, v in out["metrics"].items() if not k.startswith("oracle.filter_failed")
    }
    sent = int(ev.metrics["oracle.filter_failed"].sum)
    return (out, ev.signature["violation_kinds"].tolist(), ev.violated.tolist()), sent


def _evaluation(ev):
    metrics = {k: m.to_json() for k, m in ev.metrics.items() if k != "oracle.filter_failed"}
    return (
        ev.violated.tolist(),
        ev.oracle["first_violation"].tolist(),
        ev.signature["violation_kinds"].tolist(),
        metrics,
    )


def _same_both_ways(prop, batch):
    """Run ``batch`` through the filter and with the exact tier forced: separately (the
    outcomes must agree) and on one set of replays (the messages too, addresses and all).
    Returns the filtered result, its first messages and the cases it sent to the exact
    tier."""
    filtered, sent = _result(prop, batch)
    with force_exact():
        exact, forced_sent = _result(prop, batch)
    assert filtered == exact
    assert forced_sent == batch.n_cases
    replays = [
        prop.replay(batch.arrays, i, batch.prec, vectorised=True) for i in range(batch.n_cases)
    ]
    one = _evaluation(prop.decide(batch, replays, forced=False))
    assert one == _evaluation(prop.decide(batch, replays, forced=True))
    return filtered, one[1], sent


@pytest.fixture
def every_failure(monkeypatch):
    monkeypatch.setattr(property_outcome, "MAX_FAILURES", 1 << 30)


_ARENA_KINDS = ("zeros", "block_ties", "past_block", "reset_every", "align_max")
_BLOCKED_KINDS = ("one_element", "multiples", "unit_blocks", "zero_values")


@pytest.mark.parametrize("prec", [FLOAT32, FLOAT64], ids=["float32", "float64"])
@pytest.mark.parametrize("pid", _ARENA + _BLOCKED)
def test_adversarial_inputs_agree(pid, prec, every_failure):
    prop = _REGISTRY[pid]
    fam = prop.families[0]
    kinds, variant = (
        (_ARENA_KINDS, _arena_variant)
        if fam == "arena_sequences"
        else (_BLOCKED_KINDS, _blocked_variant)
    )
    base = gen(fam, {}, 5, 0, 24, prec)  # arena_sequences: MemoryArena and ScratchBuffer
    for kind in kinds:
        batch = variant(base, kind)
        (out, kinds_found, _), _, sent = _same_both_ways(prop, batch)
        assert out["violations"] == 0, (pid, kind, kinds_found)
        # Sound classes: the filter clears every case by itself.
        assert sent == 0, (pid, kind)


# ---------------------------------------------------------------------------------------------
# Planted defects: the per-case tier gets real work, and must agree with the forced run.


def _reset_keeping_current_available(self):
    self.current_block_pos = 0
    cur = [self.current_block] if self.current_block is not None else []
    self.available_blocks[:0] = self.used_blocks + cur
    self.used_blocks = []


def _reset_dropping_used(self):
    self.current_block_pos = 0
    self.used_blocks = []


def _typed_zeroing_the_block(raw, count, dtype, construct):
    # Value-initialises the whole buffer the allocation lies in: clobbers earlier ones.
    raw.base[...] = 0
    return raw[: count * dtype.itemsize].view(dtype)


def _scratch_alloc_unaligned(self, size, align=rm.MAX_ALIGN):
    if self.offset + size > self.alloc_size:
        self._realloc(size)
    pos = self.offset
    self.offset += size + 1
    return self.current_block.data[pos : pos + size]


def _scratch_total_off_by_one(self):
    return self.alloc_size + sum(b.size for b in self.small_buffers) + 1


def _offsets_swapped(self, u, v):
    log, B = self.log_block_size, self.block_size
    return (B * B) * (self.u_blocks * (v >> log) + (u >> log)) + B * (u & (B - 1)) + (v & (B - 1))


_LINEAR = rm.BlockedArray.get_linear_array


def _linear_reversed(self):
    return _LINEAR(self)[::-1]


def _setitem_dropping_last(self, key, value):
    offs = np.asarray(self._key(key))
    vals = np.broadcast_to(np.asarray(value), offs.shape)
    self.storage[offs.ravel()[:-1]] = vals.ravel()[:-1]


_DEFECTS = {
    "round_up": ("MemoryArena", "round_up", lambda self, n: n),
    "reset_current": ("MemoryArena", "reset", _reset_keeping_current_available),
    "reset_drop": ("MemoryArena", "reset", _reset_dropping_used),
    "total": ("MemoryArena", "total_allocated", lambda self: 0),
    "typed_zeroing": (None, "_typed", _typed_zeroing_the_block),
    "scratch_unaligned": ("ScratchBuffer", "alloc", _scratch_alloc_unaligned),
    "scratch_total": ("ScratchBuffer", "total_allocated", _scratch_total_off_by_one),
    "offsets": ("BlockedArray", "_offsets", _offsets_swapped),
    "linear": ("BlockedArray", "get_linear_array", _linear_reversed),
    "setitem": ("BlockedArray", "__setitem__", _setitem_dropping_last),
}
#: Which property each defect must make fail (it may make others fail too).
_CAUGHT_BY = {
    "round_up": "arena.aligned",
    "reset_current": "arena.no_overlap",
    "reset_drop": "arena.reuse",
    "total": "arena.accounting",
    "typed_zeroing": "arena.no_overlap",
    "scratch_unaligned": "arena.aligned",
    "scratch_total": "arena.accounting",
    "offsets": "blocked.indexing",
    "linear": "blocked.roundtrip",
    "setitem": "blocked.roundtrip",
}


@pytest.mark.parametrize("defect", sorted(_DEFECTS))
def test_planted_defects_agree(defect, monkeypatch, every_failure):
    owner, name, broken = _DEFECTS[defect]
    monkeypatch.setattr(getattr(rm, owner) if owner else rm, name, broken)
    blocked = owner == "BlockedArray"
    caught = 0
    for pid in _BLOCKED if blocked else _ARENA:
        prop = _REGISTRY[pid]
        for prec in (FLOAT32, FLOAT64):
            batch = gen(prop.families[0], {}, 7, 0, 24, prec)
            (out, _, violated), first, sent = _same_both_ways(prop, batch)
            assert [bool(m) for m in first] == violated
            # Every violating case reached the exact tier (the filter clears none of them).
            assert sent >= out["violations"]
            if pid == _CAUGHT_BY[defect]:
                caught += out["violations"]
    assert caught > 0, f"{defect} was not caught by {_CAUGHT_BY[defect]}"


# ---------------------------------------------------------------------------------------------
# A case group checked together: one replay of each case judged by every property of the
# group gives what each property's own check gives.


def _outcomes(props, batch, *, together: bool):
    if together:
        found = type(props[0]).check_group(props, batch, None)
    else:
        found = [p.check(batch, None) for p in props]
    return [o.to_json() for o in found]


@pytest.mark.parametrize("forced", [False, True], ids=["filtered", "forced"])
@pytest.mark.parametrize("defect", [None, *sorted(_DEFECTS)])
def test_a_group_checked_together_gives_each_property_its_own_outcome(
    defect, forced, monkeypatch, every_failure
):
    if defect is not None:
        owner, name, broken = _DEFECTS[defect]
        monkeypatch.setattr(getattr(rm, owner) if owner else rm, name, broken)
    group = _BLOCKED if defect in (None, "offsets", "linear", "setitem") else _ARENA
    groups = [_ARENA, _BLOCKED] if defect is None else [group]
    violations = 0
    for ids in groups:
        # The mutating property (arena.reuse, blocked.roundtrip) is not always last here.
        props = [_REGISTRY[pid] for pid in reversed(ids)]
        assert len({p.case_group for p in props}) == 1
        for prec in (FLOAT32, FLOAT64):
            batch = gen(props[0].families[0], {}, 7, 0, 24, prec)
            with force_exact() if forced else contextlib.nullcontext():
                alone = _outcomes(props, batch, together=False)
                together = _outcomes(props, batch, together=True)
            assert together == alone
            violations += sum(o["violations"] for o in alone)
    # The planted defect reached the group (the comparison above saw violations).
    assert (violations > 0) == (defect is not None)


def test_a_group_with_two_mutating_properties_is_refused():
    reuse = _REGISTRY["arena.reuse"]
    batch = gen("arena_sequences", {}, 7, 0, 4, FLOAT32)
    with pytest.raises(ValueError, match="more than one property that changes its replays"):
        type(reuse).check_group([reuse, reuse], batch, None)


@pytest.mark.parametrize("defect", ["reset_current", "offsets"])
def test_violates_answers_as_check_does_case_by_case(defect, monkeypatch):
    # Property.judge and violates (what the shrinker and users ask) are the property API's,
    # not the memory properties' per-replay exact tier (judge_replay).
    owner, name, broken = _DEFECTS[defect]
    monkeypatch.setattr(getattr(rm, owner) if owner else rm, name, broken)
    ids = _BLOCKED if owner == "BlockedArray" else _ARENA
    found = 0
    for pid in ids:
        prop = _REGISTRY[pid]
        batch = gen(prop.families[0], {}, 7, 0, 12, FLOAT32)
        checked = [prop.check(batch.take([i]), None).violations > 0 for i in range(12)]
        assert [prop.violates(batch.take([i]), None) for i in range(12)] == checked
        found += sum(checked)
    assert found > 0


def test_a_group_runs_with_the_collector_off_and_restores_it(monkeypatch):
    # The replays' objects form no cycle, so the cyclic collector is paused while a group is
    # checked; it must come back as it was, after an error too.
    import gc

    import harness.properties.replayed as replayed

    seen = []
    real = replayed.ReplayedProperty._decide_chunk

    def spy(self, *args, **kwargs):
        seen.append(gc.isenabled())
        return real(self, *args, **kwargs)

    monkeypatch.setattr(replayed.ReplayedProperty, "_decide_chunk", spy)
    props = [_REGISTRY[pid] for pid in _ARENA]
    batch = gen("arena_sequences", {}, 7, 0, 8, FLOAT32)
    assert gc.isenabled()
    type(props[0]).check_group(props, batch, None)
    assert seen and not any(seen) and gc.isenabled()
    gc.disable()
    try:
        with replayed.collector_paused():
            pass
        assert not gc.isenabled()
    finally:
        gc.enable()
    with pytest.raises(RuntimeError), replayed.collector_paused():
        raise RuntimeError("inside")
    assert gc.isenabled()
