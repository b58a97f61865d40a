"""Invariant checks of pbrt's memory classes: the exact answers for ``arena.*`` and
``blocked.*``.

The properties of :mod:`harness.properties.reference_arena` and
:mod:`harness.properties.reference_blocked` (docs/design.md section 5)
judge :mod:`robustray.memory`'s ``MemoryArena``, ``ScratchBuffer`` and ``BlockedArray``
against these: real addresses and byte counts compared as Python integers, and
``BlockedArray``'s storage offsets against pbrt's formula recomputed independently, so
nothing is rounded and the library under test does not grade itself. The claims are
pbrt-v3's ``MemoryArena`` and ``BlockedArray`` (``src/core/memory.h``) and pbrt-v4's
``ScratchBuffer`` (``util/memory.h``), PBR 3e section A.4.

Two tiers answer the same questions. The per-case checks (``check_*``) take one epoch's
allocations and one allocator's state and list every violation with its message: the exact
tier. The batch checks (``batch_*``) take the allocations of a whole batch as flat int64
arrays, grouped by epoch, and say per group whether a violation is possible: the filter, which
clears the cases it can and sends the rest to the per-case checks for their messages. Both are
exact integer arithmetic; the filter's one assumption, that no sum of an address and a size
overflows int64, is certified by :func:`in_exact_range` (every operand below ``2^61``, so
every sum is below ``2^62``; addresses of user memory are below ``2^57`` on every 64-bit
platform numpy supports), and a batch outside it goes wholly to the exact tier.
"""

from __future__ import annotations

import ctypes
import platform
from dataclasses import dataclass

import numpy as np

from robustray.errors import InvalidArgument, describe
from robustray.memory import CACHE_LINE, BlockedArray, MemoryArena, ScratchBuffer

__all__ = [
    "EXACT_LIMIT",
    "AllocatorState",
    "ReuseReplay",
    "Violation",
    "address",
    "batch_accounting",
    "batch_blocked_offsets",
    "batch_equal",
    "batch_outside_blocks",
    "batch_overlaps",
    "blocked_layout_violations",
    "check_accounting",
    "check_alignment",
    "check_blocked_layout",
    "check_in_blocks",
    "check_no_overlap",
    "check_reuse",
    "group_any",
    "in_exact_range",
    "replay_reuse",
    "reuse_violations",
    "snapshot",
]


# An allocation as the checks take it: a view into an arena block, or (address, nbytes).
_Allocation = np.ndarray | tuple[int, int]


@dataclass(frozen=True)
class Violation:
    """One broken claim: ``kind`` names the claim, ``indices`` the allocations involved."""

    kind: str
    indices: tuple[int, ...]
    message: str


#: Every operand of the batch checks lies in [0, EXACT_LIMIT): a sum of two is below 2^62.
EXACT_LIMIT = 1 << 61

# A zero-length ctypes array type: from_buffer() on it takes any writable C-contiguous buffer,
# empty ones included, without copying, and addressof() is the buffer's first byte.
_NO_BYTES = ctypes.c_char * 0


def _interface_address(arr: np.ndarray) -> int:
    return int(arr.__array_interface__["data"][0])


def _buffer_address(arr: np.ndarray) -> int:
    try:
        return ctypes.addressof(_NO_BYTES.from_buffer(arr))  # type: ignore[arg-type]
    except (TypeError, ValueError, BufferError):
        return _interface_address(arr)


_read_pointer = ctypes.c_void_p.from_address


def _data_field_offset() -> int | None:
    """Where numpy keeps an array's data pointer inside the array object, or None.

    In CPython ``id(arr)`` is the object's address, and numpy's ``PyArrayObject`` holds its
    data pointer right after the object header (``PyArrayObject_fields.data``, the field the
    ``PyArray_DATA`` macro reads). The offset is used only if the pointer read there agrees
    with ``__array_interface__`` on sample arrays of every kind the checks meet (a fresh
    buffer, an offset slice, an empty one, a float and a structured view, a strided and a
    read-only one); elsewhere (another interpreter, another layout) there is none.
    """
    if platform.python_implementation() != "CPython":
        return None
    offset = object.__basicsize__  # the object header: reference count and type
    base = np.zeros(256, dtype=np.uint8)
    frozen = base[16:48]
    frozen.flags.writeable = False
    samples: list[np.ndarray] = [
        base,
        base[3:40],
        base[100:100],
        base[64:128].view(np.float32),
        base[64:112].view(np.dtype([("t", np.float32), ("prim", np.int32)], align=True)),
        base[1::3],
        frozen,
    ]
    if any(_read_pointer(id(a) + offset).value != _interface_address(a) for a in samples):
        return None
    return offset


_DATA_OFFSET = _data_field_offset()


def address(arr: np.ndarray) -> int:
    """The address of ``arr``'s first byte, read by the harness itself.

    numpy's data pointer (``PyArray_DATA``, what ``__array_interface__["data"][0]``
    reports) read from the array object's own fields where this interpreter allows it
    (checked once at import, see :func:`_data_field_offset`): several times cheaper than the
    buffer protocol, which is used otherwise (``__array_interface__`` for arrays that export
    no writable contiguous buffer). Only plain ndarrays are read that way: the fields are
    numpy's own.
    """
    if _DATA_OFFSET is not None and type(arr) is np.ndarray:
        return _read_pointer(id(arr) + _DATA_OFFSET).value or 0
    return _buffer_address(arr)


def _spans(allocations: list[_Allocation]) -> tuple[np.ndarray, np.ndarray]:
    starts, sizes = [], []
    for a in allocations:
        if isinstance(a, np.ndarray):
            s, n = address(a), int(a.nbytes)
        else:
            s, n = a
        starts.append(s)
        sizes.append(n)
    return np.array(starts, dtype=np.int64), np.array(sizes, dtype=np.int64)


@dataclass(frozen=True)
class AllocatorState:
    """What the checks read from a MemoryArena or ScratchBuffer at one moment.

    Taken by :func:`snapshot` at the end of an epoch, so that the checks of that epoch can be
    made later, batch-wide or case by case, on the allocator as it was then. ``blocks`` holds
    ``(address, size, data_nbytes, data_address)`` per block of ``blocks()`` (empty unless
    the snapshot was taken with ``books=True``), ``live`` ``(address, size)`` per live block;
    ``current_size`` is the MemoryArena's current block's size (None: no current block),
    ``alloc_size`` and ``position`` its ``current_alloc_size`` and ``current_block_pos``, or
    the ScratchBuffer's ``alloc_size`` and ``offset``; ``block_align`` is the alignment its
    blocks must have (the ScratchBuffer's ``align``, the cache line for a MemoryArena).
    """

    scratch: bool
    text: str
    total_allocated: int
    block_size: int
    block_align: int
    current_size: int | None
    alloc_size: int
    position: int
    live: tuple[tuple[int, int], ...]
    blocks: tuple[tuple[int, int, int, int], ...] = ()


def snapshot(arena: MemoryArena | ScratchBuffer, *, books: bool = True) -> AllocatorState:
    """The state of ``arena`` now: its live blocks, its scalars and (``books``) every block."""
    blocks: tuple[tuple[int, int, int, int], ...] = ()
    if books:
        blocks = tuple(
            (b.address, b.size, int(b.data.nbytes), address(b.data)) for b in arena.blocks()
        )
    live = tuple((b.address, b.size) for b in arena.live_blocks())
    if isinstance(arena, ScratchBuffer):
        return AllocatorState(
            True,
            repr(arena),
            arena.total_allocated(),
            0,
            arena.align,
            None,
            arena.alloc_size,
            arena.offset,
            live,
            blocks,
        )
    cur = arena.current_block
    return AllocatorState(
        False,
        repr(arena),
        arena.total_allocated(),
        arena.block_size,
        CACHE_LINE,
        None if cur is None else cur.size,
        arena.current_alloc_size,
        arena.current_block_pos,
        live,
        blocks,
    )


def _state(arena: MemoryArena | ScratchBuffer | AllocatorState) -> AllocatorState:
    return arena if isinstance(arena, AllocatorState) else snapshot(arena)


def check_no_overlap(allocations: list[_Allocation]) -> list[Violation]:
    """Live allocations (views or ``(address, nbytes)`` pairs) that overlap another one.

    Sort by start address and sweep: an allocation overlaps an earlier one iff it starts
    before the largest end seen so far. Empty allocations occupy no bytes and never overlap
    (pbrt's ``Alloc(0)`` returns the next allocation's address).
    """
    starts, sizes = _spans(allocations)
    keep = np.flatnonzero(sizes > 0)
    if keep.size < 2:
        return []
    order = keep[np.argsort(starts[keep], kind="stable")]
    s, e = starts[order], starts[order] + sizes[order]
    run_end = np.maximum.accumulate(e)
    # Index (into order) of the allocation that reached run_end, for the report.
    owner = np.maximum.accumulate(np.where(e == run_end, np.arange(e.size), 0))
    bad = np.flatnonzero(s[1:] < run_end[:-1]) + 1
    out = []
    for k in bad:
        i, j = int(order[owner[k - 1]]), int(order[k])
        out.append(
            Violation(
                "overlap",
                (i, j),
                f"allocation {j} at 0x{int(starts[j]):x}+{int(sizes[j])} overlaps allocation "
                f"{i} at 0x{int(starts[i]):x}+{int(sizes[i])}",
            )
        )
    return out


def check_alignment(allocations: list[_Allocation], alignment: int) -> list[Violation]:
    """Non-empty allocations whose address is not a multiple of ``alignment``."""
    if isinstance(alignment, bool) or not isinstance(alignment, int | np.integer) or alignment < 1:
        raise InvalidArgument(f"alignment={describe(alignment)} must be an int >= 1")
    if alignment & (alignment - 1):
        raise InvalidArgument(f"alignment={alignment} must be a power of two")
    starts, sizes = _spans(allocations)
    bad = np.flatnonzero((starts % alignment != 0) & (sizes > 0))
    return [
        Violation(
            "alignment",
            (int(i),),
            f"allocation {int(i)} at 0x{int(starts[i]):x} is not {alignment}-byte aligned",
        )
        for i in bad
    ]


def check_in_blocks(
    arena: MemoryArena | ScratchBuffer | AllocatorState, allocations: list[_Allocation]
) -> list[Violation]:
    """Non-empty allocations not wholly inside one of the arena's live blocks (``arena`` may
    be a :func:`snapshot` of it)."""
    state = arena if isinstance(arena, AllocatorState) else snapshot(arena, books=False)
    starts, sizes = _spans(allocations)
    blocks = sorted(state.live, key=lambda b: b[0])
    base = np.array([b[0] for b in blocks], dtype=np.int64)
    cap = np.array([b[1] for b in blocks], dtype=np.int64)
    # Blocks do not overlap (check_accounting), so the only candidate block for an
    # allocation is the last one starting at or before it.
    k = np.searchsorted(base, starts, side="right") - 1
    if base.size:
        kk = np.maximum(k, 0)
        inside = (k >= 0) & (starts + sizes <= base[kk] + cap[kk])
    else:
        inside = np.zeros(starts.shape, dtype=bool)
    out = []
    for i in np.flatnonzero(~inside & (sizes > 0)).tolist():
        out.append(
            Violation(
                "outside_blocks",
                (i,),
                f"allocation {i} at 0x{int(starts[i]):x}+{int(sizes[i])} lies in no live "
                f"block of {state.text}",
            )
        )
    return out


@dataclass(frozen=True)
class ReuseReplay:
    """One replay of :func:`replay_reuse`: the ``(address, size)`` of every block the arena
    owned before its reset, ``total_allocated()`` before (``capacity``) and after the replay,
    and ``(index, n_bytes, address)`` per non-empty request served."""

    before: tuple[tuple[int, int], ...]
    capacity: int
    after: int
    served: tuple[tuple[int, int, int], ...]


def replay_reuse(arena: MemoryArena, requests: list[int]) -> ReuseReplay:
    """Reset ``arena`` and replay ``requests`` (byte counts) on it; record what it did.

    Mutates ``arena``. :func:`reuse_violations` judges the record.
    """
    before = tuple((b.address, b.size) for b in arena.blocks())
    capacity = arena.total_allocated()
    arena.reset()
    served = []
    for i, n in enumerate(requests):
        view = arena.alloc(n)
        if view is None or n == 0:
            continue
        served.append((i, n, address(view)))
    return ReuseReplay(before, capacity, arena.total_allocated(), tuple(served))


def reuse_violations(replay: ReuseReplay) -> list[Violation]:
    """The violations of the reuse claim in one :func:`replay_reuse` record (see
    :func:`check_reuse`): a request served outside every block owned before the reset, a
    capacity that grew."""
    out = []
    for i, n, s in replay.served:
        if not any(base <= s and s + n <= base + size for base, size in replay.before):
            out.append(Violation("not_reused", (i,), f"request {i} ({n} bytes) got a new block"))
    if replay.after != replay.capacity:
        out.append(
            Violation(
                "capacity_grew",
                (),
                f"total_allocated() grew from {replay.capacity} to {replay.after} bytes",
            )
        )
    return out


def check_reuse(arena: MemoryArena, requests: list[int]) -> list[Violation]:
    """Reset ``arena`` and replay ``requests`` (byte counts): no new block may be allocated.

    The claim of the property ``arena.reuse``: if the arena served ``requests`` in some
    earlier epoch (between resets) and every block it owns holds exactly ``block_size``
    bytes (true when no rounded request ever exceeded ``block_size``), then after
    ``reset()`` the same sequence is served from the blocks it already owns: every
    allocation lies in one of them and the capacity does not grow. Both epochs pack the
    sequence greedily from position 0 into equal blocks, so they need the same number of
    blocks. Mutates ``arena``. With larger blocks the claim fails: first-fit can hand an
    oversized block to a small request and the big one then allocates afresh
    (docs/findings.md, memory section).
    """
    return reuse_violations(replay_reuse(arena, requests))


def check_accounting(arena: MemoryArena | ScratchBuffer | AllocatorState) -> list[Violation]:
    """The arena's books against its actual buffers (``arena`` may be a :func:`snapshot`).

    ``total_allocated()`` must equal the sum of the byte capacities of the numpy buffers it
    owns; every block must be 64-byte aligned (AllocAligned); blocks must not overlap; a v3
    arena's blocks hold at least ``block_size`` bytes and its position lies within the
    current block.
    """
    state = _state(arena)
    out = []
    actual = sum(nbytes for _, _, nbytes, _ in state.blocks)
    if state.total_allocated != actual:
        out.append(
            Violation(
                "accounting",
                (),
                f"total_allocated()={state.total_allocated} but the blocks hold {actual} bytes",
            )
        )
    align = state.block_align
    for k, (addr, size, _, data_addr) in enumerate(state.blocks):
        block = f"Block(size={size}, address=0x{addr:x})"
        if addr % align or data_addr != addr:
            out.append(Violation("block_alignment", (k,), f"{block} is not {align}-byte aligned"))
        if not state.scratch and size < state.block_size:
            out.append(
                Violation(
                    "block_size", (k,), f"{block} is smaller than block_size={state.block_size}"
                )
            )
    for v in check_no_overlap([(addr, size) for addr, size, _, _ in state.blocks]):
        out.append(Violation("block_overlap", v.indices, v.message))
    if not state.scratch:
        if state.current_size is not None and state.alloc_size != state.current_size:
            out.append(
                Violation(
                    "accounting",
                    (),
                    f"current_alloc_size={state.alloc_size} differs from the current "
                    f"block's size {state.current_size}",
                )
            )
        if not 0 <= state.position <= max(state.alloc_size, 0):
            out.append(
                Violation(
                    "position",
                    (),
                    f"current_block_pos={state.position} is outside [0, {state.alloc_size}]",
                )
            )
    elif not 0 <= state.position <= state.alloc_size:
        out.append(
            Violation("position", (), f"offset={state.position} is outside [0, {state.alloc_size}]")
        )
    return out


# ---------------------------------------------------------------------------------------------
# The batch checks: the filter in front of the per-case checks.


def in_exact_range(*arrays: np.ndarray) -> bool:
    """Whether every entry of the int64 ``arrays`` lies in ``[0, EXACT_LIMIT)``: then no sum
    of two of them (an allocation's end, a block's end) overflows int64."""
    return all(not a.size or (int(a.min()) >= 0 and int(a.max()) < EXACT_LIMIT) for a in arrays)


def group_any(group: np.ndarray, flags: np.ndarray, n_groups: int) -> np.ndarray:
    """(n_groups,) bool: whether any entry of each group (``group``: (N,) int64 in
    ``[0, n_groups)``) is flagged."""
    out = np.zeros(n_groups, dtype=bool)
    out[group[flags]] = True
    return out


def batch_overlaps(group: np.ndarray, start: np.ndarray, size: np.ndarray) -> np.ndarray:
    """(N,) bool over the spans ``[start, start + size)`` of several groups (epochs): a
    flagged span overlaps its predecessor when the group's non-empty spans are sorted by start.

    A group holds an overlap :func:`check_no_overlap` reports iff one of its spans is flagged:
    with positive sizes sorted by start, if no neighbour pair overlaps then every end is at
    most the next start, so the ends increase and the running maximum end that the sweep of
    :func:`check_no_overlap` compares against is the predecessor's end; and a neighbour
    overlap is an overlap. Exact in int64 under :func:`in_exact_range`.
    """
    idx = np.flatnonzero(size > 0)
    order = idx[np.lexsort((start[idx], group[idx]))]
    g, s = group[order], start[order]
    e = s + size[order]
    hit = (g[1:] == g[:-1]) & (s[1:] < e[:-1])
    out = np.zeros(group.shape, dtype=bool)
    out[order[1:][hit]] = True
    return out


def batch_outside_blocks(
    group: np.ndarray,
    start: np.ndarray,
    size: np.ndarray,
    block_group: np.ndarray,
    block_base: np.ndarray,
    block_size: np.ndarray,
) -> np.ndarray:
    """(N,) bool: non-empty spans that :func:`check_in_blocks` reports, batch-wide.

    Spans and blocks carry the index of their group (epoch); a span is judged against the
    blocks of its own group with :func:`check_in_blocks`' rule: its candidate is the last
    block (address order, ties in the order given) starting at or before it, and it must end
    within it. One stable sort of the blocks and spans together by (group, address, block
    before span) puts each span's candidate at the last block ahead of it, found by a
    running maximum of block positions. Exact in int64 under :func:`in_exact_range`.
    """
    nb = block_group.size
    keys_group = np.concatenate([block_group, group])
    keys_addr = np.concatenate([block_base, start])
    is_span = np.concatenate([np.zeros(nb, dtype=np.int8), np.ones(group.size, dtype=np.int8)])
    order = np.lexsort((is_span, keys_addr, keys_group))
    last = np.maximum.accumulate(np.where(order < nb, np.arange(order.size), -1))
    spans = order >= nb
    a = order[spans] - nb
    pos = last[spans]
    cand = order[np.maximum(pos, 0)]
    cand = np.where(pos >= 0, cand, 0)
    inside = np.zeros(a.size, dtype=bool)
    if nb:
        inside = (
            (pos >= 0)
            & (block_group[cand] == group[a])
            & (start[a] + size[a] <= block_base[cand] + block_size[cand])
        )
    out = np.zeros(group.shape, dtype=bool)
    out[a] = ~inside & (size[a] > 0)
    return out


def batch_accounting(states: list[AllocatorState]) -> np.ndarray | None:
    """(len(states),) bool: the snapshots (taken with ``books=True``) in which
    :func:`check_accounting` finds a violation, or None when the int64 arithmetic could not
    be exact (then the per-case check must answer).

    The sums are a block's end (:func:`batch_overlaps`, under :func:`in_exact_range`) and
    the bytes each snapshot's blocks hold (every block's ``data_nbytes`` times the number of
    blocks stays below ``2^62``); everything else is a comparison or a remainder.
    """
    n = len(states)
    try:
        owner = np.fromiter((k for k, st in enumerate(states) for _ in st.blocks), np.int64)
        blocks = np.array([b for st in states for b in st.blocks], dtype=np.int64)
        scalars = np.array(
            [
                (
                    st.total_allocated,
                    st.block_size,
                    st.block_align,
                    st.current_size is not None,
                    st.current_size or 0,
                    st.alloc_size,
                    st.position,
                    st.scratch,
                )
                for st in states
            ],
            dtype=np.int64,
        ).reshape(n, 8)
    except OverflowError:  # a Python int beyond int64
        return None
    addr, size, nbytes, data_addr = blocks.reshape(-1, 4).T
    total, block_size, align, has_current, current, alloc_size, position, scratch = scalars.T
    scratch, has_current = scratch.astype(bool), has_current.astype(bool)
    if not in_exact_range(addr, size, nbytes) or (
        nbytes.size and int(nbytes.max()) * nbytes.size >= 2 * EXACT_LIMIT
    ):
        return None
    held = np.zeros(n, dtype=np.int64)
    np.add.at(held, owner, nbytes)
    bad = total != held
    per_block = (addr % align[owner] != 0) | (data_addr != addr)
    per_block |= ~scratch[owner] & (size < block_size[owner])
    per_block |= batch_overlaps(owner, addr, size)
    bad |= group_any(owner, per_block, n)
    arena = ~scratch
    bad |= arena & has_current & (alloc_size != current)
    bad |= (position < 0) | (position > np.where(arena, np.maximum(alloc_size, 0), alloc_size))
    return bad


def check_blocked_layout(ba: BlockedArray, data: np.ndarray) -> list[Violation]:
    """A BlockedArray against the row-major array it was built from.

    Checks, for every (u, v): element access equals ``data[v, u]``; the storage offset is
    pbrt's formula computed independently; offsets are distinct and lie in the storage; each
    B x B block occupies B^2 consecutive slots; and ``get_linear_array`` round-trips. The
    BlockedArray is asked once (:meth:`~robustray.memory.BlockedArray.index`, element
    access, ``get_linear_array``) and :func:`blocked_layout_violations` judges its answers.
    """
    u_res, v_res = ba.u_size(), ba.v_size()
    v, u = np.divmod(np.arange(u_res * v_res, dtype=np.int64), u_res)
    return blocked_layout_violations(
        u_res,
        v_res,
        ba.log_block_size,
        ba.storage.size,
        data,
        offsets=np.asarray(ba.index(u, v)),
        elements=ba[u, v],
        linear=ba.get_linear_array(),
    )


#: Rows reported per check of a blocked array's answers: the first ones (the rest say the same).
_ROWS_SHOWN = 5


def _first_rows(check: str, rows: np.ndarray, message) -> list[Violation]:
    """A :class:`Violation` of ``check`` for each of the first :data:`_ROWS_SHOWN` ``rows``
    (row-major (u, v) indices), ``message(i)`` its text."""
    return [Violation(check, (int(i),), message(i)) for i in rows[:_ROWS_SHOWN]]


def blocked_layout_violations(
    u_res: int,
    v_res: int,
    log_block_size: int,
    storage_size: int,
    data: np.ndarray,
    *,
    offsets: np.ndarray | None = None,
    elements: np.ndarray | None = None,
    linear: np.ndarray | None = None,
) -> list[Violation]:
    """The violations in a BlockedArray's answers (see :func:`check_blocked_layout`).

    ``offsets`` are its storage offsets of every (u, v) in row-major order (``index(u, v)``),
    ``elements`` its elements there (``ba[u, v]``), ``linear`` its ``get_linear_array()``;
    the checks of an answer left None are skipped. The formula is computed in int64 arrays:
    every term is below the storage size, far below 2^62, so the arithmetic is exact.
    """
    out = []
    grid = np.asarray(data).reshape(v_res, u_res)
    v, u = np.divmod(np.arange(u_res * v_res, dtype=np.int64), u_res)
    B, log = 1 << log_block_size, log_block_size
    if offsets is not None:
        offs = offsets
        u_blocks = ((u_res + B - 1) // B * B) // B
        expected = B * B * (u_blocks * (v >> log) + (u >> log)) + B * (v % B) + (u % B)
        out += _first_rows(
            "offset_formula",
            np.flatnonzero(offs != expected),
            lambda i: (
                f"(u, v)=({u[i]}, {v[i]}) maps to {offs[i]}, pbrt's formula gives {expected[i]}"
            ),
        )
        in_range = not offs.size or (offs.min() >= 0 and offs.max() < storage_size)
        # Distinct offsets: a count per storage slot when they all lie in it, else a sort.
        counts_max = np.bincount(offs, minlength=1).max() if in_range else None
        if (counts_max is not None and counts_max > 1) or (
            counts_max is None and np.unique(offs).size != offs.size
        ):
            out.append(Violation("offset_collision", (), "two (u, v) share a storage slot"))
        if not in_range:
            out.append(Violation("offset_range", (), "an offset lies outside the storage"))
        # Elements of one block are B^2 consecutive slots starting at B^2 * block number.
        block_no = u_blocks * (v >> log) + (u >> log)
        if np.any(offs // (B * B) != block_no):
            out.append(Violation("block_contiguity", (), "a block's elements are not contiguous"))
    if elements is not None:
        got = elements
        out += _first_rows(
            "element",
            np.flatnonzero(got != grid[v, u]),
            lambda i: (
                f"ba[{u[i]}, {v[i]}] = {got[i]!r} but the row-major data holds {grid[v[i], u[i]]!r}"
            ),
        )
    if linear is not None:
        lin = linear
        if lin.shape != (u_res * v_res,) or np.any(lin != grid.reshape(-1)):
            out.append(
                Violation("linear_round_trip", (), "get_linear_array() differs from the data")
            )
    return out


#: Resolutions and log block sizes up to these keep every offset of the batch filter below
#: 2^44 (int64 arithmetic exact): offsets < (u_res + B) (v_res + B) <= 2^22 2^22.
_BLOCKED_RES_LIMIT = 1 << 21
_BLOCKED_LOG_LIMIT = 20


def batch_blocked_offsets(
    u_res: np.ndarray,
    v_res: np.ndarray,
    log_block_size: np.ndarray,
    storage_size: np.ndarray,
    offsets: list[np.ndarray],
) -> np.ndarray | None:
    """(N,) bool: the BlockedArrays (one per entry of the arrays; ``offsets`` their
    ``index(u, v)`` in row-major order) that :func:`blocked_layout_violations` may fault
    on their offsets; None outside the exact range (then it must answer for every case).

    An array is cleared when every offset equals pbrt's formula and lies in
    ``[0, storage_size)``. That implies the other two checks: the formula
    ``B^2 (u_blocks bv + bu) + B ov + ou`` with ``ou, ov < B`` and ``bu < u_blocks`` is the
    mixed-radix numeral of (bv, bu, ov, ou), so distinct (u, v) get distinct offsets, and its
    quotient by ``B^2`` is the block number (``B ov + ou < B^2``).
    """
    n = u_res.size
    if n and (
        int(u_res.max()) >= _BLOCKED_RES_LIMIT
        or int(v_res.max()) >= _BLOCKED_RES_LIMIT
        or int(log_block_size.max()) > _BLOCKED_LOG_LIMIT
        or int(min(u_res.min(), v_res.min(), log_block_size.min())) < 0
    ):
        return None
    # The formula splits into a row term R(v) = B^2 u_blocks (v >> log) + B (v & (B-1)) and a
    # column term C(u) = B^2 (u >> log) + (u & (B-1)), so a case's expected offsets are the
    # outer sum R[:, None] + C[None, :], built from two short vectors per case. Both terms
    # increase with their index (B (v & (B-1)) < B^2 <= B^2 u_blocks, and u & (B-1) < B^2),
    # so the largest expected offset is R(v_res - 1) + C(u_res - 1), and the smallest 0.
    bad = np.zeros(n, dtype=bool)
    ramp = np.arange(int(max(u_res.max(), v_res.max())) if n else 0, dtype=np.int64)
    rows = zip(
        u_res.tolist(),
        v_res.tolist(),
        log_block_size.tolist(),
        storage_size.tolist(),
        offsets,
        strict=True,
    )
    for i, (ur, vr, log, size, offs) in enumerate(rows):
        if offs.shape != (ur * vr,):
            return None
        if offs.dtype != np.int64:
            bad[i] = True  # another type's comparison with int64 is the exact tier's to judge
            continue
        if not ur * vr:
            continue
        B = 1 << log
        u_blocks = (ur + B - 1) >> log
        v, u = ramp[:vr], ramp[:ur]
        r = (B * B * u_blocks) * (v >> log) + B * (v & (B - 1))
        c = (B * B) * (u >> log) + (u & (B - 1))
        bad[i] = int(r[-1]) + int(c[-1]) >= size or not np.array_equal(
            offs.reshape(vr, ur), r[:, None] + c
        )
    return bad


def batch_equal(got: list[np.ndarray], want: list[np.ndarray]) -> np.ndarray:
    """(N,) bool: whether ``got[i]`` has ``want[i]``'s shape and equals it element by element
    (numpy ``==``, as :func:`blocked_layout_violations` compares: a NaN equals nothing).

    Each dtype is compared in one concatenated array; a structured one field by field (the
    fields' concatenations: numpy's ``==`` on structured arrays is the conjunction of its
    fields' ``==``, and concatenating whole structured arrays costs several times comparing
    them).
    """
    n = len(got)
    out = np.array(
        [g.shape == w.shape and g.dtype == w.dtype for g, w in zip(got, want, strict=True)],
        dtype=bool,
    )
    groups: dict[np.dtype, list[int]] = {}
    for i in np.flatnonzero(out).tolist():
        if got[i].size:
            groups.setdefault(got[i].dtype, []).append(i)
    for dt, idx in groups.items():
        counts = [got[i].size for i in idx]
        starts = np.concatenate([[0], np.cumsum(counts[:-1])]).astype(np.intp)
        first, *others = [None] if dt.names is None else list(dt.names)
        same = _field_equal(got, want, idx, first)
        for f in others:
            same &= _field_equal(got, want, idx, f)
        out[idx] = np.logical_and.reduceat(same, starts)
    return out[:n]


def _field_equal(
    got: list[np.ndarray], want: list[np.ndarray], idx: list[int], name: str | None
) -> np.ndarray:
    """(n,) bool over the elements of ``got[i]`` for ``i`` in ``idx``, concatenated: numpy
    ``==`` of each element (its field ``name``, unless None) with its ``want`` twin, all of
    a subarray field."""

    def flat(a: np.ndarray) -> np.ndarray:
        return a.reshape(-1) if name is None else a[name].reshape(-1)

    eq = np.concatenate([flat(got[i]) for i in idx]) == np.concatenate([flat(want[i]) for i in idx])
    return eq.reshape(eq.shape[0], -1).all(axis=1) if eq.ndim > 1 else eq
