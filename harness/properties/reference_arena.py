"""Reference-level arena properties: pbrt-v3's MemoryArena and pbrt-v4's ScratchBuffer.

Properties (docs/design.md section 5): ``arena.no_overlap``, ``arena.aligned``,
``arena.reuse``, ``arena.accounting``, one case group (:class:`.replayed.ReplayedProperty`).
Each replays the request sequences of the ``arena_sequences`` family
(:mod:`harness.families.extra`) on :mod:`robustray.memory`.

pbrt-v3 has no test of MemoryArena (none in its ``src/tests/``); the sequences follow
pbrt-v4's ``NoOverlap`` test of its ScratchBuffer-like allocators (request sizes
``2^U{0..11}`` or ``U{0..2047}``).
"""

from __future__ import annotations

import itertools
from typing import Any, ClassVar

import numpy as np

import harness.oracle.memory as omem
import robustray.memory as rmem
from harness.families.extra import KIND_RAW, KIND_STRUCT, KIND_WORKING

from .reference import register_reference
from .replayed import ReplayedProperty, element_dtype

__all__ = ["ArenaAccounting", "ArenaAligned", "ArenaNoOverlap", "ArenaReuse", "replay_sequence"]


def _case_group(replays: list[dict[str, Any]], key: str) -> np.ndarray:
    """The case index of every entry of each replay's list ``key``, concatenated."""
    return np.repeat(np.arange(len(replays)), [len(r[key]) for r in replays])


def _clobbered(fills: list[tuple[int, np.ndarray, Any]]) -> list[int]:
    """Steps of the filled allocations that no longer hold their fill value, view by view.

    Each non-empty view's held values (the structured ``t`` field, or the whole view) must
    all equal its fill value (numpy ``==``: a NaN never holds).
    """
    bad = []
    for step, view, value in fills:
        held = view["t"] if view.dtype.fields is not None else view
        if view.size and not (held == value).all():
            bad.append(step)
    return bad


def _clobbered_batch(replays: list[dict[str, Any]]) -> None:
    """Set every replay's ``clobbered`` from the copies its epochs took (``held``, keyed by
    the dtype of what was filled: raw bytes, or working floats, views or structured ``t``
    fields alike).

    :func:`_clobbered`'s comparison made once per element dtype over the whole batch: the
    copies of every epoch of every case are concatenated, compared with their fill values
    repeated over each view, and reduced per view with ``logical_and.reduceat``. A copy is
    taken when its epoch closes, so it holds what :func:`_clobbered` would have read then.
    """
    for r in replays:
        r["clobbered"] = []
    by_dtype: dict[np.dtype, list[tuple[int, tuple]]] = {}
    for i, r in enumerate(replays):
        for dt, h in r["held"].items():
            by_dtype.setdefault(dt, []).append((i, h))
    for entries in by_dtype.values():
        held = np.concatenate([blob for _, h in entries for blob in h[0]])
        filled = [f for _, h in entries for f in h[1]]
        counts = np.array([size for _, size, _ in filled], dtype=np.intp)
        values = np.array([value for _, _, value in filled], dtype=held.dtype)
        starts = np.zeros(counts.size, dtype=np.intp)
        np.cumsum(counts[:-1], out=starts[1:])
        holds = np.logical_and.reduceat(held == np.repeat(values, counts), starts)
        case = np.repeat([i for i, _ in entries], [len(h[1]) for _, h in entries])
        for k in np.flatnonzero(~holds).tolist():
            replays[int(case[k])]["clobbered"].append(filled[k][0])
    for r in replays:
        r["clobbered"].sort()


def replay_sequence(
    arrays: dict[str, np.ndarray],
    i: int,
    prec,
    *,
    addresses: bool = True,
    fill: bool = True,
    live: bool = True,
    books: bool = True,
    vectorised: bool = False,
) -> dict[str, Any]:
    """Replay case ``i`` of an ``arena_sequences`` batch; return what the properties check.

    Keys: ``allocator`` (the MemoryArena or ScratchBuffer after the last request),
    ``scratch``, ``allocations`` (per allocation made, in order: ``(epoch, step, address,
    nbytes, requested_alignment)``, the span read once, when the allocation is made, the
    address -1 without ``addresses``; epochs are delimited by resets), ``views`` (the
    allocations' views, same order), ``requests`` (bytes per epoch), ``states``
    (:func:`harness.oracle.memory.snapshot` of the allocator at the end of every epoch: its
    live blocks with ``live``, its books with ``books``), ``dtype_bad`` (typed views that
    came back with the wrong dtype or length) and ``clobbered`` (with ``fill``: allocations
    whose contents changed before the end of their epoch; each is filled with its case's
    ``tag`` (floats, the structured ``t`` field) or the byte ``step % 251 + 1`` (raw) when
    made, and read back when its epoch closes, see :func:`_clobbered`). With ``fill`` and
    ``vectorised``, each epoch's close copies its views instead (``held``) and
    ``clobbered`` is left None for :func:`_clobbered_batch`.
    """
    block = int(arrays["block_size"][i])
    scratch = int(arrays["allocator"][i]) == 1
    alloc = rmem.ScratchBuffer(block) if scratch else rmem.MemoryArena(block)
    dtypes = [element_dtype(kind, prec) for kind in (KIND_RAW, KIND_WORKING, KIND_STRUCT)]
    # Python numbers fill as the scalars they came from would (each tag is exact in the
    # working dtype) at a fraction of the cost of indexing a numpy array per step.
    tags = arrays["tag"][i].tolist()
    allocations: list[tuple[int, int, int, int, int]] = []
    views: list[np.ndarray] = []
    requests: list[list[int]] = [[]]
    states: list[omem.AllocatorState] = []
    dtype_bad: list[int] = []
    clobbered: list[int] = []
    fills: list[tuple[int, np.ndarray, Any]] = []
    # vectorised: per dtype of what is filled (the view, or its structured t field), the
    # copies taken at each epoch's close and ``(step, size, fill value)`` per non-empty
    # filled view; the open epoch's views wait in ``pending``.
    held: dict[np.dtype, tuple[list[np.ndarray], list[tuple[int, int, Any]]]] = {}
    pending: dict[np.dtype, list[np.ndarray]] = {}
    address = omem.address
    epoch = 0

    def close_epoch() -> None:
        if fill and vectorised:
            for dt, vs in pending.items():
                held[dt][0].append(np.concatenate(vs))
            pending.clear()
        elif fill:
            clobbered.extend(_clobbered(fills))
            fills.clear()
        if live or books:
            states.append(omem.snapshot(alloc, books=books))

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
            epoch += 1
            requests.append([])
        if kind == KIND_RAW:
            view = alloc.alloc(n, align) if scratch else alloc.alloc(n)
            want_align = align if scratch else alloc.alignment
        else:
            dt = dtypes[kind]
            count = n // dt.itemsize
            view = alloc.alloc_array(count, dt)
            want_align = dt.alignment if scratch else alloc.alignment
            if view is not None and (view.dtype != dt or view.shape != (count,)):
                dtype_bad.append(step)
        if view is None:  # MemoryArena.alloc(0) on a fresh arena: pbrt's nullptr
            continue
        nbytes = view.nbytes
        allocations.append((epoch, step, address(view) if addresses else -1, nbytes, want_align))
        views.append(view)
        requests[-1].append(nbytes)
        if fill:
            # What is filled and read back: the structured t field, or the whole view.
            target = view["t"] if view.dtype.fields is not None else view
            tdt = target.dtype
            value = tags[step] if tdt.kind == "f" else step % 251 + 1
            target.fill(value)
            if not vectorised:
                fills.append((step, view, value))
            elif view.size:
                if tdt in pending:
                    pending[tdt].append(target)
                else:
                    pending[tdt] = [target]
                    held.setdefault(tdt, ([], []))
                held[tdt][1].append((step, view.size, value))
    close_epoch()
    rep = {
        "allocator": alloc,
        "scratch": scratch,
        "allocations": allocations,
        "views": views,
        "requests": requests,
        "states": states,
        "dtype_bad": dtype_bad,
        "clobbered": clobbered,
    }
    if fill and vectorised:
        rep["held"] = held
        rep["clobbered"] = None  # set batch-wide by _clobbered_batch
    return rep


def _epochs(rep: dict[str, Any]) -> list[list[tuple[int, int, int]]]:
    """The replay's allocations per epoch: ``(address, nbytes, requested_alignment)``."""
    out: list[list[tuple[int, int, int]]] = [[] for _ in rep["requests"]]
    for epoch, _, addr, nbytes, want in rep["allocations"]:
        out[epoch].append((addr, nbytes, want))
    return out


class _Flat:
    """A batch's replayed allocations as flat int64 arrays: ``case``, ``epoch`` (a group
    index over the whole batch: epoch k of case i is ``epoch_base[i] + k``), ``address``,
    ``nbytes``, ``align`` (requested), and ``n_epochs`` (groups in all)."""

    def __init__(self, replays: list[dict[str, Any]]) -> None:
        per_case = np.array([len(r["requests"]) for r in replays], dtype=np.int64)
        self.epoch_base = np.concatenate([[0], np.cumsum(per_case)[:-1]]).astype(np.int64)
        self.n_epochs = int(per_case.sum())
        self.epoch_case = np.repeat(np.arange(len(replays)), per_case)
        self.case = _case_group(replays, "allocations")
        # One flat iterator of Python ints: np.fromiter reads it several times faster than
        # np.array reads a list of tuples.
        items = itertools.chain.from_iterable(a for r in replays for a in r["allocations"])
        rows = np.fromiter(items, dtype=np.int64, count=5 * self.case.size).reshape(-1, 5)
        self.epoch = self.epoch_base[self.case] + rows[:, 0]
        self.address, self.nbytes, self.align = rows[:, 2], rows[:, 3], rows[:, 4]

    def exact(self) -> bool:
        """Whether the int64 checks on these spans are exact (:func:`omem.in_exact_range`)."""
        return omem.in_exact_range(self.address, self.nbytes, self.align)


def _per_case_max(case: np.ndarray, values: np.ndarray, n: int) -> np.ndarray:
    """(n,) float64: the largest of ``values`` per case, 0 where a case has none."""
    out = np.zeros(n, dtype=np.int64)
    np.maximum.at(out, case, values)
    return out.astype(np.float64)


class _ArenaProperty(ReplayedProperty):
    families = ("arena_sequences",)
    answer_keys = ("allocator", "block_size", "bytes", "reset", "kind", "align")
    #: What the property's replays record (see :func:`replay_sequence`).
    records: ClassVar[dict[str, bool]] = {
        "addresses": False,
        "fill": False,
        "live": False,
        "books": False,
    }

    case_group = "arena"

    @classmethod
    def replay_shared(cls, props, arrays, i, prec, *, vectorised):
        """:func:`replay_sequence` recording what any of ``props`` records."""
        records = {k: any(p.records[k] for p in props) for k in props[0].records}
        return replay_sequence(arrays, i, prec, vectorised=vectorised, **records)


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
    records = {"addresses": True, "fill": True, "live": True, "books": False}

    def judge_replay(self, rep):
        found = []
        sizes = []
        epochs = _epochs(rep)
        for spans in epochs:
            found += omem.check_no_overlap([(a, nb) for a, nb, _ in spans])
            sizes.append(sum(1 for _, nbytes, _ in spans if nbytes))
        for state, spans in zip(rep["states"], epochs, strict=True):
            if spans:
                found += omem.check_in_blocks(state, [(a, nb) for a, nb, _ in spans])
        found += [
            omem.Violation(
                "clobbered", (step,), f"allocation {step} no longer holds what was written into it"
            )
            for step in rep["clobbered"]
        ]
        return found, {
            "live_allocations": float(max(sizes)),
            "blocks": float(len(rep["allocator"].blocks())),
        }

    def clear(self, replays):
        n = len(replays)
        _clobbered_batch(replays)
        flat = _Flat(replays)
        # The live blocks of every epoch, with the epoch's group index.
        live_epoch = np.fromiter(
            (
                flat.epoch_base[i] + e
                for i, r in enumerate(replays)
                for e, st in enumerate(r["states"])
                for _ in st.live
            ),
            dtype=np.int64,
        )
        blocks = np.array(
            [b for r in replays for st in r["states"] for b in st.live], dtype=np.int64
        ).reshape(-1, 2)
        if not (flat.exact() and omem.in_exact_range(blocks)):
            return np.zeros(n, dtype=bool), {k: np.zeros(n) for k in self.metrics}
        bad = omem.batch_overlaps(flat.epoch, flat.address, flat.nbytes)
        bad |= omem.batch_outside_blocks(
            flat.epoch, flat.address, flat.nbytes, live_epoch, blocks[:, 0], blocks[:, 1]
        )
        cleared = ~omem.group_any(flat.case, bad, n)
        cleared &= np.array([not r["clobbered"] for r in replays], dtype=bool)
        counts = np.bincount(flat.epoch[flat.nbytes > 0], minlength=flat.n_epochs)
        live_allocations = np.zeros(n, dtype=np.int64)
        np.maximum.at(live_allocations, flat.epoch_case, counts)
        return cleared, {
            "live_allocations": live_allocations.astype(np.float64),
            "blocks": np.array([len(r["allocator"].blocks()) for r in replays], dtype=np.float64),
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
    records = {"addresses": True, "fill": False, "live": False, "books": False}

    def judge_replay(self, rep):
        found = []
        mods = []
        for spans in _epochs(rep):
            for want in sorted({a for _, _, a in spans}):
                group = [(addr, nb) for addr, nb, a in spans if a == want]
                found += omem.check_alignment(group, want)
            mods += [addr % 64 for addr, nbytes, _ in spans if nbytes]
        found += [
            omem.Violation(
                "dtype", (s,), f"typed request {s} came back with the wrong dtype or length"
            )
            for s in rep["dtype_bad"]
        ]
        return found, {"address_mod_64": float(max(mods, default=0))}

    def clear(self, replays):
        n = len(replays)
        flat = _Flat(replays)
        # The remainder below is check_alignment's for alignments that are powers of two
        # >= 1 (the allocators refuse any other); check_alignment refuses the rest.
        powers = (flat.align > 0) & (flat.align & (flat.align - 1) == 0)
        if not (flat.exact() and powers.all()):
            return np.zeros(n, dtype=bool), {k: np.zeros(n) for k in self.metrics}
        nonempty = flat.nbytes > 0
        bad = nonempty & (flat.address % flat.align != 0)
        cleared = ~omem.group_any(flat.case, bad, n)
        cleared &= np.array([not r["dtype_bad"] for r in replays], dtype=bool)
        mods = flat.address[nonempty] % 64
        return cleared, {"address_mod_64": _per_case_max(flat.case[nonempty], mods, n)}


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

    mutates = True

    def extend(self, rep):
        """After the sequence's replay, (an arena with every block of ``block_size`` bytes)
        each epoch it served replayed again after a reset (:func:`omem.replay_reuse`):
        ``reuse`` holds those records, None for an excluded case, with ``excluded``."""
        arena = rep["allocator"]
        rep["reuse"] = None
        if rep["scratch"]:
            rep["excluded"] = "scratch"
        elif any(b.size != arena.block_size for b in arena.blocks()):
            rep["excluded"] = "oversized"
        else:
            rep["excluded"] = None
            # Every epoch was served by this arena: replaying it after a reset must reuse.
            rep["reuse"] = [omem.replay_reuse(arena, reqs) for reqs in rep["requests"] if reqs]

    @staticmethod
    def _measured(rep) -> dict[str, float]:
        return {
            "excluded.scratch": float(rep["excluded"] == "scratch"),
            "excluded.oversized": float(rep["excluded"] == "oversized"),
            "epochs_replayed": float(len(rep["reuse"] or ())),
        }

    def judge_replay(self, rep):
        found = [v for replay in rep["reuse"] or () for v in omem.reuse_violations(replay)]
        return found, self._measured(rep)

    def clear(self, replays):
        n = len(replays)
        records = [(i, rr) for i, r in enumerate(replays) for rr in r["reuse"] or ()]
        group = np.fromiter((g for g, (_, rr) in enumerate(records) for _ in rr.served), np.int64)
        served = np.array([s for _, rr in records for s in rr.served], dtype=np.int64)
        before_group = np.fromiter(
            (g for g, (_, rr) in enumerate(records) for _ in rr.before), np.int64
        )
        before = np.array([b for _, rr in records for b in rr.before], dtype=np.int64)
        served, before = served.reshape(-1, 3), before.reshape(-1, 2)
        values = {k: np.array([self._measured(r)[k] for r in replays]) for k in self.metrics}
        if not omem.in_exact_range(served, before):
            return np.zeros(n, dtype=bool), values
        # A request inside the candidate block (check_in_blocks' rule) is certainly inside
        # a block owned before the reset; one outside it goes to the exact tier, which
        # tries every block.
        out = omem.batch_outside_blocks(
            group, served[:, 2], served[:, 1], before_group, before[:, 0], before[:, 1]
        )
        bad = omem.group_any(group, out, len(records))
        bad |= np.array([rr.after != rr.capacity for _, rr in records], dtype=bool)
        case = np.array([i for i, _ in records], dtype=np.int64)
        cleared = ~omem.group_any(case, bad, n)
        return cleared, values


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
    records = {"addresses": False, "fill": False, "live": False, "books": True}

    @staticmethod
    def _overhead(rep) -> float:
        most = max((sum(r) for r in rep["requests"]), default=0)
        total = rep["allocator"].total_allocated()
        return total / most if most else 0.0

    def judge_replay(self, rep):
        found = [v for state in rep["states"] for v in omem.check_accounting(state)]
        return found, {"total_allocated_over_requested": self._overhead(rep)}

    def clear(self, replays):
        n = len(replays)
        values = {"total_allocated_over_requested": np.array([self._overhead(r) for r in replays])}
        bad = omem.batch_accounting([st for r in replays for st in r["states"]])
        if bad is None:
            return np.zeros(n, dtype=bool), values
        owner = _case_group(replays, "states")
        return ~omem.group_any(owner, bad, n), values


register_reference(ArenaNoOverlap, ArenaAligned, ArenaReuse, ArenaAccounting)
