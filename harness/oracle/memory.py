"""Invariant checks of pbrt's memory classes: the exact answers for ``arena.*`` and
``blocked.*``.

The properties of :mod:`harness.properties.reference_memory` (docs/design.md section 5)
judge :mod:`robustray.memory`'s ``MemoryArena``, ``ScratchBuffer`` and ``BlockedArray``
against these: real addresses and byte counts compared as Python integers, and
``BlockedArray``'s storage offsets against pbrt's formula recomputed independently, so
nothing is rounded and the library under test does not grade itself. The claims are
pbrt-v3's ``MemoryArena`` and ``BlockedArray`` (``src/core/memory.h``) and pbrt-v4's
``ScratchBuffer`` (``util/memory.h``), PBR 3e section A.4.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from robustray.errors import InvalidArgument, describe
from robustray.memory import (
    CACHE_LINE,
    BlockedArray,
    MemoryArena,
    ScratchBuffer,
    address_of,
    span_of,
)

__all__ = [
    "Violation",
    "check_accounting",
    "check_alignment",
    "check_blocked_layout",
    "check_in_blocks",
    "check_no_overlap",
    "check_reuse",
]


# An allocation as the checks take it: a view into an arena block, or (address, nbytes).
_Allocation = np.ndarray | tuple[int, int]


@dataclass(frozen=True)
class Violation:
    """One broken claim: ``kind`` names the claim, ``indices`` the allocations involved."""

    kind: str
    indices: tuple[int, ...]
    message: str


def _spans(allocations: list[_Allocation]) -> tuple[np.ndarray, np.ndarray]:
    starts, sizes = [], []
    for a in allocations:
        if isinstance(a, np.ndarray):
            s, n = span_of(a)
        else:
            s, n = a
        starts.append(s)
        sizes.append(n)
    return np.array(starts, dtype=np.int64), np.array(sizes, dtype=np.int64)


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
    arena: MemoryArena | ScratchBuffer, allocations: list[_Allocation]
) -> list[Violation]:
    """Non-empty allocations not wholly inside one of the arena's live blocks."""
    starts, sizes = _spans(allocations)
    blocks = sorted(arena.live_blocks(), key=lambda b: b.address)
    base = np.array([b.address for b in blocks], dtype=np.int64)
    cap = np.array([b.size for b in blocks], dtype=np.int64)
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
                f"block of {arena!r}",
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
    before = list(arena.blocks())
    capacity = arena.total_allocated()
    arena.reset()
    out = []
    for i, n in enumerate(requests):
        view = arena.alloc(n)
        if view is None or n == 0:
            continue
        s = address_of(view)
        if not any(b.contains(s, n) for b in before):
            out.append(Violation("not_reused", (i,), f"request {i} ({n} bytes) got a new block"))
    if arena.total_allocated() != capacity:
        out.append(
            Violation(
                "capacity_grew",
                (),
                f"total_allocated() grew from {capacity} to {arena.total_allocated()} bytes",
            )
        )
    return out


def check_accounting(arena: MemoryArena | ScratchBuffer) -> list[Violation]:
    """The arena's books against its actual buffers.

    ``total_allocated()`` must equal the sum of the byte capacities of the numpy buffers it
    owns; every block must be 64-byte aligned (AllocAligned); blocks must not overlap; a v3
    arena's blocks hold at least ``block_size`` bytes and its position lies within the
    current block.
    """
    out = []
    blocks = arena.blocks()
    actual = sum(int(b.data.nbytes) for b in blocks)
    if arena.total_allocated() != actual:
        out.append(
            Violation(
                "accounting",
                (),
                f"total_allocated()={arena.total_allocated()} but the blocks hold {actual} bytes",
            )
        )
    align = arena.align if isinstance(arena, ScratchBuffer) else CACHE_LINE
    for k, b in enumerate(blocks):
        if b.address % align or address_of(b.data) != b.address:
            out.append(Violation("block_alignment", (k,), f"{b!r} is not {align}-byte aligned"))
        if isinstance(arena, MemoryArena) and b.size < arena.block_size:
            out.append(
                Violation(
                    "block_size", (k,), f"{b!r} is smaller than block_size={arena.block_size}"
                )
            )
    for v in check_no_overlap([(b.address, b.size) for b in blocks]):
        out.append(Violation("block_overlap", v.indices, v.message))
    if isinstance(arena, MemoryArena):
        if arena.current_block is not None and arena.current_alloc_size != arena.current_block.size:
            out.append(
                Violation(
                    "accounting",
                    (),
                    f"current_alloc_size={arena.current_alloc_size} differs from the current "
                    f"block's size {arena.current_block.size}",
                )
            )
        if not 0 <= arena.current_block_pos <= max(arena.current_alloc_size, 0):
            out.append(
                Violation(
                    "position",
                    (),
                    f"current_block_pos={arena.current_block_pos} is outside "
                    f"[0, {arena.current_alloc_size}]",
                )
            )
    elif not 0 <= arena.offset <= arena.alloc_size:
        out.append(
            Violation("position", (), f"offset={arena.offset} is outside [0, {arena.alloc_size}]")
        )
    return out


def check_blocked_layout(ba: BlockedArray, data: np.ndarray) -> list[Violation]:
    """A BlockedArray against the row-major array it was built from.

    Checks, for every (u, v): element access equals ``data[v, u]``; the storage offset is
    pbrt's formula computed independently (int64 arrays: every term is below the storage
    size, far below 2^62, so the arithmetic is exact); offsets are distinct and lie in the
    storage; each B x B block occupies B^2 consecutive slots; and ``get_linear_array``
    round-trips.
    """
    out = []
    u_res, v_res = ba.u_size(), ba.v_size()
    grid = np.asarray(data).reshape(v_res, u_res)
    v, u = np.divmod(np.arange(u_res * v_res, dtype=np.int64), u_res)
    offs = np.asarray(ba.index(u, v))
    B, log = ba.block_size, ba.log_block_size
    u_blocks = ((u_res + B - 1) // B * B) // B
    expected = B * B * (u_blocks * (v >> log) + (u >> log)) + B * (v % B) + (u % B)
    wrong = np.flatnonzero(offs != expected)
    for i in wrong[:5]:
        out.append(
            Violation(
                "offset_formula",
                (int(i),),
                f"(u, v)=({u[i]}, {v[i]}) maps to {offs[i]}, pbrt's formula gives {expected[i]}",
            )
        )
    in_range = not offs.size or (offs.min() >= 0 and offs.max() < ba.storage.size)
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
    got = ba[u, v]
    diff = np.flatnonzero(got != grid[v, u])
    for i in diff[:5]:
        out.append(
            Violation(
                "element",
                (int(i),),
                f"ba[{u[i]}, {v[i]}] = {got[i]!r} but the row-major data holds "
                f"{grid[v[i], u[i]]!r}",
            )
        )
    lin = ba.get_linear_array()
    if lin.shape != (u_res * v_res,) or np.any(lin != grid.reshape(-1)):
        out.append(Violation("linear_round_trip", (), "get_linear_array() differs from the data"))
    return out
