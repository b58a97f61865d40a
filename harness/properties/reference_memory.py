"""Reference-level memory properties: pbrt's MemoryArena / ScratchBuffer and BlockedArray.

Properties (docs/design.md section 5): ``arena.no_overlap``,
``arena.aligned``, ``arena.reuse``, ``arena.accounting``, ``blocked.indexing``,
``blocked.roundtrip``. Each replays the cases of an operand family of
:mod:`harness.families.extra` (``arena_sequences``, ``blocked_arrays``) on
:mod:`robustray.memory` and decides its claim with :mod:`harness.oracle.memory`'s checks, which
compare real addresses and exact integer offsets (nothing here is rounded). The working
precision enters as the float field of the structured element type and the float allocations
(both precisions run, as for every reference property).

pbrt-v3 has no test of MemoryArena or BlockedArray (none in its ``src/tests/``); the
sequences follow pbrt-v4's ``NoOverlap`` test of its ScratchBuffer-like allocators (request
sizes ``2^U{0..11}`` or ``U{0..2047}``).

Memory cases hold integers only, so the generic shrinker has nothing to shrink: a
counterexample is the generated sequence itself, replayed exactly by ``describe_case``.
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np

import harness.oracle.memory as omem
import robustray.memory as rmem
from harness.families.extra import KIND_INT, KIND_RAW, KIND_STRUCT, KIND_WORKING, structured_dtype

from .base import Metric
from .reference import Evaluation, ReferenceProperty, register_reference

__all__ = [
    "ArenaAccounting",
    "ArenaAligned",
    "ArenaNoOverlap",
    "ArenaReuse",
    "BlockedIndexing",
    "BlockedRoundtrip",
    "build_blocked",
    "replay_sequence",
]


def _element_dtype(kind: int, prec) -> np.dtype:
    """The dtype of a family's element kind (raw requests and raw elements are bytes)."""
    if kind == KIND_WORKING:
        return np.dtype(prec.dtype)
    if kind == KIND_STRUCT:
        return structured_dtype(prec)
    if kind == KIND_INT:
        return np.dtype(np.int64)
    return np.dtype(np.uint8)


class _ReplayedProperty(ReferenceProperty):
    """A memory property: each case is replayed on its own and judged.

    :meth:`replay` rebuilds case ``i`` of a batch; :meth:`judge` returns the violations it
    finds there (the first one's message is the case's oracle answer) and the metric values
    it measures (one per metric of :attr:`metrics`, per case). The answer shown for a case is
    its family arrays :attr:`answer_keys`.
    """

    cost = 4.0
    answer_keys: ClassVar[tuple[str, ...]]
    score_description = None  # an allocator invariant holds, or it does not

    def replay(self, arrays: dict[str, np.ndarray], i: int, prec) -> Any:
        """Case ``i`` of the batch's ``arrays`` rebuilt and run."""
        raise NotImplementedError(f"{type(self).__name__} must implement replay()")

    def judge(self, replayed: Any) -> tuple[list[omem.Violation], dict[str, float]]:
        """The violations found in one replayed case and the metric values measured there."""
        raise NotImplementedError(f"{type(self).__name__} must implement judge()")

    def evaluate(self, batch: Any) -> Evaluation:
        n = batch.n_cases
        violated = np.zeros(n, dtype=bool)
        first = np.full(n, "", dtype=object)
        kinds = np.full(n, None, dtype=object)
        values: dict[str, list[float]] = {k: [] for k in self.metrics}
        for i in range(n):
            found, measured = self.judge(self.replay(batch.arrays, i, batch.prec))
            if found:
                violated[i] = True
                first[i] = found[0].message
                kinds[i] = "+".join(sorted({v.kind for v in found}))
            for k, v in measured.items():
                values[k].append(v)
        return Evaluation(
            violated=violated,
            metrics={k: Metric.of(np.asarray(v, dtype=np.float64)) for k, v in values.items()},
            oracle={"first_violation": first},
            answer={k: batch.arrays[k] for k in self.answer_keys},
            # the kinds of violation found (overlap, alignment, clobbered, accounting, ...)
            signature={"violation_kinds": kinds},
        )


def replay_sequence(arrays: dict[str, np.ndarray], i: int, prec) -> dict[str, Any]:
    """Replay case ``i`` of an ``arena_sequences`` batch; return what the properties check.

    Keys: ``allocator`` (the MemoryArena or ScratchBuffer after the last request),
    ``epochs`` (one list per reset-delimited epoch of ``(view, requested_alignment,
    dtype_alignment, (address, nbytes))``: the span is read once, when the allocation is
    made, and the checks take spans), ``requests`` (bytes per epoch), ``accounting`` (violations of
    :func:`robustray.memory.check_accounting` at the end of every epoch, with the epoch
    index), ``out_of_blocks`` (allocations outside the live blocks at the end of their epoch),
    ``dtype_bad`` (typed views that came back with the wrong dtype or length) and ``clobbered``
    (allocations whose contents changed before the end of their epoch: each is filled with
    its case's ``tag`` (floats, the structured ``t`` field) or the byte ``step % 251 + 1``
    (raw) when made, and read back when its epoch closes).
    """
    block = int(arrays["block_size"][i])
    scratch = int(arrays["allocator"][i]) == 1
    alloc = rmem.ScratchBuffer(block) if scratch else rmem.MemoryArena(block)
    epochs: list[list[tuple[np.ndarray, int, int, tuple[int, int]]]] = [[]]
    requests: list[list[int]] = [[]]
    accounting: list[tuple[int, omem.Violation]] = []
    out_of_blocks: list[tuple[int, omem.Violation]] = []
    dtype_bad: list[int] = []
    clobbered: list[omem.Violation] = []
    fills: list[tuple[int, np.ndarray, Any]] = []

    def fill(step: int, view: np.ndarray) -> None:
        tag = arrays["tag"][i, step]
        value: Any
        if view.dtype.fields is not None:
            view["t"], value = tag, tag
        elif view.dtype.kind == "f":
            view[...], value = tag, tag
        else:
            value = np.uint8(step % 251 + 1)
            view[...] = value
        fills.append((step, view, value))

    def close_epoch() -> None:
        k = len(epochs) - 1
        for step, view, value in fills:
            held = view["t"] if view.dtype.fields is not None else view
            if view.size and not (held == value).all():
                clobbered.append(
                    omem.Violation(
                        "clobbered",
                        (step,),
                        f"allocation {step} no longer holds what was written into it",
                    )
                )
        fills.clear()
        accounting.extend((k, v) for v in omem.check_accounting(alloc))
        spans = [e[3] for e in epochs[-1]]
        if spans:
            out_of_blocks.extend((k, v) for v in omem.check_in_blocks(alloc, spans))

    for step, (n, reset, kind, align) in enumerate(
        zip(
            arrays["bytes"][i].tolist(),
            arrays["reset"][i].tolist(),
            arrays["kind"][i].tolist(),
            arrays["align"][i].tolist(),
            strict=True,
        )
    ):
        if reset:
            close_epoch()
            alloc.reset()
            epochs.append([])
            requests.append([])
        dt = _element_dtype(kind, prec)
        if kind == KIND_RAW:
            view = alloc.alloc(n, align) if scratch else alloc.alloc(n)
            want_align = align if scratch else alloc.alignment
        else:
            count = n // dt.itemsize
            view = alloc.alloc_array(count, dt)
            want_align = dt.alignment if scratch else alloc.alignment
            if view is not None and (view.dtype != dt or view.shape != (count,)):
                dtype_bad.append(step)
        if view is None:  # MemoryArena.alloc(0) on a fresh arena: pbrt's nullptr
            continue
        epochs[-1].append((view, want_align, dt.alignment, rmem.span_of(view)))
        requests[-1].append(int(view.nbytes))
        fill(step, view)
    close_epoch()
    return {
        "allocator": alloc,
        "scratch": scratch,
        "epochs": epochs,
        "requests": requests,
        "accounting": accounting,
        "out_of_blocks": out_of_blocks,
        "dtype_bad": dtype_bad,
        "clobbered": clobbered,
    }


class _ArenaProperty(_ReplayedProperty):
    families = ("arena_sequences",)
    answer_keys = ("allocator", "block_size", "bytes", "reset", "kind", "align")

    def replay(self, arrays: dict[str, np.ndarray], i: int, prec) -> dict[str, Any]:
        return replay_sequence(arrays, i, prec)


class ArenaNoOverlap(_ArenaProperty):
    base_id = "arena.no_overlap"
    claim = (
        "Allocations made since the last reset (MemoryArena and ScratchBuffer) never share a "
        "byte, each lies wholly inside one of the allocator's live blocks, and each still "
        "holds what was written into it when the epoch ends."
    )
    metrics = {
        "live_allocations": "non-empty allocations per epoch checked against each other",
        "blocks": "blocks the allocator owns at the end",
    }

    def judge(self, rep):
        found = []
        sizes = []
        for views in rep["epochs"]:
            found += omem.check_no_overlap([sp for _, _, _, sp in views])
            sizes.append(sum(1 for _, _, _, (_, nbytes) in views if nbytes))
        found += [v for _, v in rep["out_of_blocks"]] + rep["clobbered"]
        return found, {
            "live_allocations": float(max(sizes)),
            "blocks": float(len(rep["allocator"].blocks())),
        }


class ArenaAligned(_ArenaProperty):
    base_id = "arena.aligned"
    claim = (
        "Every non-empty allocation is aligned to what the allocator promises: MemoryArena to "
        "its alignment (alignof(max_align_t) = 16) for raw and typed requests, ScratchBuffer "
        "to the requested alignment (<= 64, its buffer's) or alignof(T); typed views have "
        "the requested dtype and length."
    )
    metrics = {
        "address_mod_64": "address mod 64 of every allocation (its alignment in practice)",
    }

    def judge(self, rep):
        found = []
        mods = []
        for views in rep["epochs"]:
            for want in sorted({a for _, a, _, _ in views}):
                group = [sp for _, a, _, sp in views if a == want]
                found += omem.check_alignment(group, want)
            mods += [address % 64 for _, _, _, (address, nbytes) in views if nbytes]
        found += [
            omem.Violation(
                "dtype", (s,), f"typed request {s} came back with the wrong dtype or length"
            )
            for s in rep["dtype_bad"]
        ]
        return found, {"address_mod_64": float(max(mods, default=0))}


class ArenaReuse(_ArenaProperty):
    base_id = "arena.reuse"
    claim = (
        "After reset(), a MemoryArena whose blocks all hold block_size bytes replays any "
        "request sequence it served in an earlier epoch from the blocks it owns: no new block, "
        "no growth of total_allocated() (pbrt-v3's first-fit over reused blocks)."
    )
    metrics = {
        "excluded.oversized": "1 for an arena with a block above block_size (a request "
        "larger than block_size: the documented first-fit reuse gap, docs/findings.md)",
        "excluded.scratch": "1 for a ScratchBuffer case (it makes no reuse claim per epoch)",
        "epochs_replayed": "epochs replayed per case",
    }

    def judge(self, rep):
        arena = rep["allocator"]
        if rep["scratch"]:
            return [], {"excluded.scratch": 1.0, "excluded.oversized": 0.0, "epochs_replayed": 0.0}
        if any(b.size != arena.block_size for b in arena.blocks()):
            return [], {"excluded.scratch": 0.0, "excluded.oversized": 1.0, "epochs_replayed": 0.0}
        found = []
        served = [r for r in rep["requests"] if r]
        # Every epoch was served by this arena: replaying it after a reset must reuse.
        for reqs in served:
            found += omem.check_reuse(arena, reqs)
        return found, {
            "excluded.scratch": 0.0,
            "excluded.oversized": 0.0,
            "epochs_replayed": float(len(served)),
        }


class ArenaAccounting(_ArenaProperty):
    base_id = "arena.accounting"
    claim = (
        "At the end of every epoch, total_allocated() equals the bytes of the buffers the "
        "allocator owns, blocks are 64-byte aligned and disjoint, MemoryArena blocks hold at "
        "least block_size bytes, and the position lies within the current block."
    )
    metrics = {
        "total_allocated_over_requested": "total_allocated() / bytes requested in the "
        "largest epoch (the arena's overhead)",
    }

    def judge(self, rep):
        found = [v for _, v in rep["accounting"]]
        most = max((sum(r) for r in rep["requests"]), default=0)
        total = rep["allocator"].total_allocated()
        return found, {"total_allocated_over_requested": total / most if most else 0.0}


# ---------------------------------------------------------------------------------------------
# blocked.*


_INDEXING = frozenset({"offset_formula", "offset_collision", "offset_range", "block_contiguity"})


def _values(dt: np.dtype, count: int, seed: int, scale) -> np.ndarray:
    """Random element values of dtype ``dt``: floats are standard normal draws times
    ``scale`` (finite: NaN would compare unequal to itself), integers uniform over the type."""
    rng = np.random.default_rng(seed)
    with np.errstate(all="ignore"):
        floats = rng.standard_normal(count) * float(scale)
    if dt.kind == "f":
        return floats.astype(dt)
    if dt.fields is not None:
        out = np.zeros(count, dtype=dt)
        out["t"] = floats.astype(dt["t"])
        out["prim"] = rng.integers(-(2**31), 2**31 - 1, count, dtype=np.int32)
        out["flags"] = rng.integers(0, 255, count, dtype=np.uint8)
        return out
    info = np.iinfo(dt)
    return rng.integers(info.min, info.max, count, dtype=dt, endpoint=True)


def build_blocked(arrays: dict[str, np.ndarray], i: int, prec):
    """Case ``i`` of a ``blocked_arrays`` batch: (BlockedArray, row-major data, storage kind)."""
    u, v = int(arrays["u_res"][i]), int(arrays["v_res"][i])
    dt = _element_dtype(int(arrays["element"][i]), prec)
    data = _values(dt, u * v, int(arrays["data_seed"][i]), arrays["value_scale"][i])
    storage = int(arrays["storage"][i])
    arena = (None, rmem.MemoryArena(4096), rmem.ScratchBuffer(256))[storage]
    ba = rmem.BlockedArray(u, v, data, log_block_size=int(arrays["log_block_size"][i]), arena=arena)
    return ba, data, storage


class _BlockedProperty(_ReplayedProperty):
    families = ("blocked_arrays",)
    answer_keys = (
        "u_res",
        "v_res",
        "log_block_size",
        "element",
        "storage",
        "data_seed",
        "value_scale",
    )
    metrics = {"storage_over_elements": "storage slots / u_res v_res (the block padding)"}

    def replay(self, arrays: dict[str, np.ndarray], i: int, prec) -> tuple:
        return build_blocked(arrays, i, prec)

    def judge(self, replayed: tuple) -> tuple[list[omem.Violation], dict[str, float]]:
        ba, data, _ = replayed
        found = self.judge_array(ba, data)
        return found, {"storage_over_elements": ba.storage.size / (ba.u_size() * ba.v_size())}

    def judge_array(self, ba, data) -> list[omem.Violation]:
        """The violations of the blocked array ``ba`` built from ``data``."""
        raise NotImplementedError(f"{type(self).__name__} must implement judge_array()")


class BlockedIndexing(_BlockedProperty):
    base_id = "blocked.indexing"
    claim = (
        "BlockedArray maps (u, v) to pbrt-v3's offset B^2 (u_blocks bv + bu) + B ov + ou: "
        "distinct offsets inside the storage, each B x B block in B^2 consecutive slots, for "
        "any resolution (multiple of the block or not) and log block size."
    )

    def judge_array(self, ba, data):
        return [v for v in omem.check_blocked_layout(ba, data) if v.kind in _INDEXING]


class BlockedRoundtrip(_BlockedProperty):
    base_id = "blocked.roundtrip"
    claim = (
        "A BlockedArray built from row-major data returns data[v, u] at (u, v) and "
        "get_linear_array() returns the data, bit for bit, for float, integer and structured "
        "elements stored in AllocAligned memory, a MemoryArena or a ScratchBuffer; so does an "
        "element written through ba[u, v] = x."
    )

    def judge_array(self, ba, data):
        found = [v for v in omem.check_blocked_layout(ba, data) if v.kind not in _INDEXING]
        # Write the reversed data through __setitem__ (indices in descending linear order,
        # so the writes do not follow the storage order) and read every element back.
        u_res = ba.u_size()
        lin = np.arange(data.size)[::-1]
        vv, uu = np.divmod(lin, u_res)
        new = data[::-1].copy()
        ba[uu, vv] = new[lin]
        if not np.array_equal(ba.get_linear_array(), new) or not np.array_equal(
            ba[uu, vv], new[lin]
        ):
            found.append(
                omem.Violation(
                    "write_round_trip",
                    (),
                    "after ba[u, v] = x the array does not read back the written data",
                )
            )
        return found


register_reference(
    ArenaNoOverlap, ArenaAligned, ArenaReuse, ArenaAccounting, BlockedIndexing, BlockedRoundtrip
)
