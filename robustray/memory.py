"""pbrt's memory classes on numpy storage: MemoryArena, ScratchBuffer, BlockedArray.

pbrt-v3 ``src/core/memory.h`` and pbrt-v4 ``src/pbrt/util/memory.h`` are the specification.
Every class hands out numpy views into blocks it owns, so the addresses pbrt would return are
observable (:func:`address_of`), and the properties ``arena.*`` and ``blocked.*``
(docs/design.md section 5) check them with the harness's exact invariant checks
(:mod:`harness.oracle.memory`).

Lifetime. pbrt frees nothing but whole blocks; a pointer kept across ``Reset()`` dangles and
aliases later allocations. Here a view keeps its block's buffer alive (numpy reference
counting), so a stale view never crashes: it *aliases* whatever the arena hands out next from
the same bytes, which is exactly pbrt's reuse, made visible.

The arena's use in pbrt is the BVH: pbrt-v3's ``BVHAccel`` allocates its build nodes from a
``MemoryArena`` and the whole tree is freed at once (PBR 3e section 4.3.1);
:mod:`robustray.bvh` uses :class:`MemoryArena` that way.
"""

from __future__ import annotations

import ctypes
from typing import Any, TypeVar

import numpy as np
import numpy.typing as npt

from .errors import InvalidArgument, describe

__all__ = [
    "CACHE_LINE",
    "MAX_ALIGN",
    "Block",
    "BlockedArray",
    "MemoryArena",
    "ScratchBuffer",
    "address_of",
    "alloc_aligned",
    "span_of",
]

# An index or an array of indices (BlockedArray's block and offset maps work on either).
_IntOrArray = TypeVar("_IntOrArray", int, np.ndarray)

#: pbrt's ``PBRT_L1_CACHE_LINE_SIZE`` (pbrt.h): AllocAligned's alignment, 64 bytes.
CACHE_LINE = 64
#: ``alignof(std::max_align_t)`` on x86-64 gcc/clang: the v3 arena's rounding unit.
MAX_ALIGN = 16


def _check_count(value: object, name: str, *, minimum: int = 0) -> int:
    """``value`` as a Python int >= ``minimum``, or InvalidArgument naming it."""
    # A plain int in range is the common case of every allocation: answered first.
    if type(value) is int and value >= minimum:
        return value
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise InvalidArgument(
            f"{name}={describe(value)} must be an int (a count of bytes or elements)"
        )
    if value < minimum:
        raise InvalidArgument(f"{name}={int(value)} must be >= {minimum}")
    return int(value)


def _check_power_of_two(value: object, name: str) -> int:
    if type(value) is int and value > 0 and not value & (value - 1):
        return value
    n = _check_count(value, name, minimum=1)
    if n & (n - 1):
        raise InvalidArgument(f"{name}={n} must be a power of two (pbrt masks with a - 1)")
    return n


def address_of(arr: np.ndarray) -> int:
    """The address of ``arr``'s first byte (what pbrt's ``Alloc`` would have returned)."""
    return int(arr.__array_interface__["data"][0])


def span_of(arr: np.ndarray) -> tuple[int, int]:
    """``(address, nbytes)`` of a contiguous allocation view."""
    return address_of(arr), int(arr.nbytes)


def alloc_aligned(n_bytes: int, alignment: int = CACHE_LINE) -> np.ndarray:
    """pbrt-v3 ``AllocAligned``: ``n_bytes`` of uninitialised memory aligned to ``alignment``.

    numpy cannot ask the allocator for an alignment, so the buffer is over-allocated by
    ``alignment - 1`` bytes and the returned uint8 view starts at the first aligned byte.
    The view keeps the whole buffer alive (its ``base``).
    """
    n_bytes = _check_count(n_bytes, "n_bytes")
    alignment = _check_power_of_two(alignment, "alignment")
    return _aligned_buffer(n_bytes, alignment)[0]


_NO_BYTES = ctypes.c_char * 0


def _aligned_buffer(n_bytes: int, alignment: int) -> tuple[np.ndarray, int]:
    """:func:`alloc_aligned`'s view on checked arguments, with its address (read once)."""
    raw = np.empty(n_bytes + alignment - 1, dtype=np.uint8)
    # A fresh array exports a writable contiguous buffer: a zero-length ctypes array over it
    # reads its first byte's address (the same pointer as address_of's) three times faster.
    base = ctypes.addressof(_NO_BYTES.from_buffer(raw))  # type: ignore[arg-type]
    start = (-base) % alignment
    return raw[start : start + n_bytes], base + start


class Block:
    """One block owned by an arena: an aligned uint8 buffer of ``size`` bytes.

    ``size`` is the capacity pbrt records in its (size, pointer) pairs; ``address`` is the
    pointer.
    """

    __slots__ = ("address", "data", "size")

    def __init__(self, size: int, alignment: int = CACHE_LINE) -> None:
        size = _check_count(size, "n_bytes")
        self.data, self.address = _aligned_buffer(size, _check_power_of_two(alignment, "alignment"))
        self.size = size

    def contains(self, address: int, n_bytes: int) -> bool:
        """Whether ``[address, address + n_bytes)`` lies inside this block."""
        return self.address <= address and address + n_bytes <= self.address + self.size

    def __repr__(self) -> str:
        return f"Block(size={self.size}, address=0x{self.address:x})"


def _typed(raw: np.ndarray, count: int, dtype: np.dtype, construct: bool) -> np.ndarray:
    # ``raw`` is the allocation of exactly count * itemsize bytes (alloc returns that many).
    if construct:
        # pbrt's Alloc<T>(n, runConstructor=true) value-initialises each T in place; for the
        # trivially constructible types numpy can hold that is all-zero bytes.
        raw.fill(0)
    # The same view as raw.view(dtype) at half its cost: view() checks a structured dtype's
    # safety in Python, which a fresh contiguous byte buffer cannot fail. An item of zero
    # bytes, which frombuffer cannot count, goes to view(), which refuses it as it did.
    return np.frombuffer(raw, dtype) if dtype.itemsize else raw.view(dtype)


def _check_dtype(dtype: npt.DTypeLike, limit: int, who: str) -> np.dtype:
    try:
        dt = np.dtype(dtype)
    except TypeError as exc:
        raise InvalidArgument(f"dtype={describe(dtype)} is not a numpy dtype: {exc}") from None
    if dt.hasobject:
        raise InvalidArgument(
            f"dtype={dt} holds Python objects; {who} hands out raw bytes, so only plain "
            "numeric and structured dtypes can live in it"
        )
    if dt.alignment > limit:
        raise InvalidArgument(
            f"dtype={dt} needs {dt.alignment}-byte alignment but {who} only guarantees {limit}"
        )
    return dt


class MemoryArena:
    """pbrt-v3's ``MemoryArena`` (``src/core/memory.h``).

    Allocations come from the current block by bumping a position; requests are rounded up
    to ``alignment`` (``alignof(std::max_align_t)`` = 16). When a request does not fit, the
    current block goes to ``used_blocks`` (its tail is wasted), and the first block of
    ``available_blocks`` large enough is taken, else a fresh 64-byte aligned block of
    ``max(n_bytes, block_size)`` bytes is allocated. :meth:`reset` splices every used block
    onto the *front* of ``available_blocks`` without freeing anything; :meth:`release` is the
    destructor (frees every block).

    Parameters
    ----------
    block_size : int, default 262144
        pbrt's ``blockSize`` (256 KiB).
    alignment : int, default 16
        The rounding unit, a power of two (pbrt: ``alignof(std::max_align_t)``).

    Notes
    -----
    ``alloc(0)`` on a fresh arena returns ``None``, pbrt's ``nullptr``: ``0 + 0 > 0`` is false,
    so no block is made and ``currentBlock + 0`` is null. On an arena with a current block it
    returns an empty view at the current position.

    Not thread-safe, as in pbrt, whose threads each allocate from an arena of their own (so
    none takes a lock).
    """

    def __init__(self, block_size: int = 262144, *, alignment: int = MAX_ALIGN) -> None:
        self.block_size = _check_count(block_size, "block_size", minimum=1)
        self.alignment = _check_power_of_two(alignment, "alignment")
        if self.alignment > CACHE_LINE:
            raise InvalidArgument(
                f"alignment={self.alignment} exceeds the {CACHE_LINE}-byte block alignment, "
                "so allocations could not all be aligned to it"
            )
        self.current_block: Block | None = None
        self.current_block_pos = 0
        self.current_alloc_size = 0
        self.used_blocks: list[Block] = []
        self.available_blocks: list[Block] = []

    def round_up(self, n_bytes: int) -> int:
        """pbrt's ``(nBytes + align - 1) & ~(align - 1)``."""
        a = self.alignment
        return (n_bytes + a - 1) & ~(a - 1)

    def alloc(self, n_bytes: int) -> np.ndarray | None:
        """``MemoryArena::Alloc(nBytes)``: an uninitialised uint8 view of ``n_bytes`` bytes.

        The view is ``n_bytes`` long; the arena advances by ``round_up(n_bytes)``. Returns
        ``None`` for ``alloc(0)`` on a fresh arena (pbrt returns nullptr). Otherwise
        ``alloc(0)`` gives an empty view; pbrt's pointer would be the current position, but
        numpy reports an empty slice's address as its block's start, so zero-byte
        allocations carry no address (:mod:`harness.oracle.memory` skips them).
        """
        n_bytes = _check_count(n_bytes, "n_bytes")
        rounded = self.round_up(n_bytes)
        if self.current_block_pos + rounded > self.current_alloc_size:
            if self.current_block is not None:
                self.used_blocks.append(self.current_block)
                self.current_block = None
            for i, block in enumerate(self.available_blocks):
                if block.size >= rounded:
                    self.current_block = self.available_blocks.pop(i)
                    break
            if self.current_block is None:
                self.current_block = Block(max(rounded, self.block_size))
            self.current_alloc_size = self.current_block.size
            self.current_block_pos = 0
        if self.current_block is None:
            return None
        pos = self.current_block_pos
        self.current_block_pos += rounded
        return self.current_block.data[pos : pos + n_bytes]

    def alloc_array(
        self, count: int, dtype: npt.DTypeLike, *, construct: bool = True
    ) -> np.ndarray | None:
        """``MemoryArena::Alloc<T>(count, runConstructor)`` as a typed numpy view.

        ``construct=True`` zero-fills (value-initialisation of a trivial T); ``False`` leaves
        whatever bytes the block held, which after :meth:`reset` are earlier allocations'.
        Structured dtypes are allowed if their alignment is at most the arena's.
        """
        count = _check_count(count, "count")
        dt = _check_dtype(dtype, self.alignment, "MemoryArena")
        raw = self.alloc(count * dt.itemsize)
        if raw is None:
            return None
        return _typed(raw, count, dt, construct)

    def reset(self) -> None:
        """``Reset()``: position 0 and used blocks onto the front of ``available_blocks``.

        The current block stays current; nothing is freed or destroyed.
        """
        self.current_block_pos = 0
        self.available_blocks[:0] = self.used_blocks
        self.used_blocks = []

    def total_allocated(self) -> int:
        """``TotalAllocated()``: capacity of the current, used and available blocks, in bytes."""
        return (
            self.current_alloc_size
            + sum(b.size for b in self.used_blocks)
            + sum(b.size for b in self.available_blocks)
        )

    def blocks(self) -> list[Block]:
        """Every block the arena owns: current, then used, then available."""
        cur = [self.current_block] if self.current_block is not None else []
        return cur + self.used_blocks + self.available_blocks

    def live_blocks(self) -> list[Block]:
        """Blocks that may hold allocations made since the last reset (current and used)."""
        cur = [self.current_block] if self.current_block is not None else []
        return cur + self.used_blocks

    def release(self) -> None:
        """The destructor: drop every block (views still held keep their bytes alive)."""
        self.current_block = None
        self.current_block_pos = 0
        self.current_alloc_size = 0
        self.used_blocks = []
        self.available_blocks = []

    def __enter__(self) -> MemoryArena:
        return self

    def __exit__(self, *exc: object) -> None:
        self.release()

    def __repr__(self) -> str:
        return (
            f"MemoryArena(block_size={self.block_size}, pos={self.current_block_pos}/"
            f"{self.current_alloc_size}, used={len(self.used_blocks)}, "
            f"available={len(self.available_blocks)})"
        )


class ScratchBuffer:
    """pbrt-v4's ``ScratchBuffer`` (``src/pbrt/util/memory.h``).

    One current buffer, aligned to ``align`` (the cache line, 64). ``alloc(size, align)``
    rounds the offset up to a multiple of ``align`` *relative to the buffer start* (so
    alignments up to 64 hold absolutely, larger ones only relatively, as in pbrt), and when
    the request does not fit calls ``realloc``: the buffer goes to ``small_buffers`` (it stays
    allocated, earlier views stay valid) and a new one of
    ``max(2 * size, alloc_size + size)`` bytes becomes current. :meth:`reset` frees the small
    buffers and keeps the current, largest one.

    Parameters
    ----------
    size : int, default 256
        The initial buffer size (pbrt's default; call sites use 65536 or 1 MiB).
    align : int, default 64
        ``PBRT_L1_CACHE_LINE_SIZE`` (128 in a GPU build).
    """

    def __init__(self, size: int = 256, *, align: int = CACHE_LINE) -> None:
        self.align = _check_power_of_two(align, "align")
        self.alloc_size = _check_count(size, "size")
        self.current_block = Block(self.alloc_size, self.align)
        self.offset = 0
        self.small_buffers: list[Block] = []

    def alloc(self, size: int, align: int = MAX_ALIGN) -> np.ndarray:
        """``ScratchBuffer::Alloc(size, align)``: an uninitialised uint8 view of ``size`` bytes."""
        size = _check_count(size, "size")
        align = _check_power_of_two(align, "align")
        if self.offset % align != 0:
            self.offset += align - self.offset % align
        if self.offset + size > self.alloc_size:
            self._realloc(size)
        pos = self.offset
        self.offset += size
        return self.current_block.data[pos : pos + size]

    def alloc_array(
        self, count: int, dtype: npt.DTypeLike, *, construct: bool = True
    ) -> np.ndarray:
        """``Alloc<T[]>(count)``: aligned to ``alignof(T)``, default-constructed (zeroed)."""
        count = _check_count(count, "count")
        dt = _check_dtype(dtype, self.align, "ScratchBuffer")
        raw = self.alloc(count * dt.itemsize, max(dt.alignment, 1))
        return _typed(raw, count, dt, construct)

    def _realloc(self, min_size: int) -> None:
        # pbrt-v4 commit ba2dff68: keep the old buffer (pointers into it stay valid) and grow
        # geometrically so that a thread's buffer settles at one size after warm-up.
        self.small_buffers.append(self.current_block)
        self.alloc_size = max(2 * min_size, self.alloc_size + min_size)
        self.current_block = Block(self.alloc_size, self.align)
        self.offset = 0

    def reset(self) -> None:
        """``Reset()``: free every small buffer, keep the current one, offset 0."""
        self.small_buffers = []
        self.offset = 0

    def total_allocated(self) -> int:
        """Capacity held, in bytes (robustray's addition: pbrt-v4 has no TotalAllocated)."""
        return self.alloc_size + sum(b.size for b in self.small_buffers)

    def blocks(self) -> list[Block]:
        """The current buffer, then the small buffers."""
        return [self.current_block, *self.small_buffers]

    live_blocks = blocks

    def __repr__(self) -> str:
        return (
            f"ScratchBuffer(alloc_size={self.alloc_size}, offset={self.offset}, "
            f"small_buffers={len(self.small_buffers)})"
        )


class BlockedArray:
    """pbrt-v3's ``BlockedArray<T, logBlockSize>`` (``src/core/memory.h``).

    A ``u_res`` x ``v_res`` array stored in square blocks of B = 2^log_block_size elements a
    side. Blocks are laid out row-major and so is each block:
    ``offset = B^2 (u_blocks bv + bu) + B ov + ou`` with ``bu = u >> log``,
    ``ou = u & (B - 1)`` (likewise v) and ``u_blocks = round_up(u_res) >> log``. Storage holds
    ``round_up(u_res) * round_up(v_res)`` elements, zero-initialised (pbrt default-constructs
    every one of them).

    Parameters
    ----------
    u_res, v_res : int
        Resolution (>= 1).
    data : array_like, optional
        Initial values, row-major: element (u, v) is ``data[v * u_res + u]``; a 2-D array of
        shape (v_res, u_res) is accepted too.
    dtype : dtype, optional
        Element type (any numpy dtype without Python objects, structured included); defaults
        to ``data``'s. Required without ``data``: no implicit float type.
    log_block_size : int, default 2
        pbrt's default (``pbrt.h``): 4 x 4 blocks.
    arena : MemoryArena or ScratchBuffer, optional
        Allocate the storage from it (aligned as that arena promises) instead of a fresh
        64-byte aligned buffer (pbrt's AllocAligned).

    Notes
    -----
    Departure from pbrt: indices are bounds-checked. pbrt has no check, and an out-of-range
    u < round_up(u_res) silently lands in padding while a larger one lands in another block's
    elements; here :class:`~robustray.errors.InvalidArgument` names the bad index.
    """

    def __init__(
        self,
        u_res: int,
        v_res: int,
        data: object = None,
        *,
        dtype: npt.DTypeLike | None = None,
        log_block_size: int = 2,
        arena: MemoryArena | ScratchBuffer | None = None,
    ) -> None:
        self._u_res = _check_count(u_res, "u_res", minimum=1)
        self._v_res = _check_count(v_res, "v_res", minimum=1)
        self.log_block_size = _check_count(log_block_size, "log_block_size")
        if self.log_block_size > 15:
            raise InvalidArgument(
                f"log_block_size={self.log_block_size} is too large (blocks of 2^30 elements)"
            )
        values = None
        if data is not None:
            values = np.asarray(data)
            if values.shape not in ((self._u_res * self._v_res,), (self._v_res, self._u_res)):
                raise InvalidArgument(
                    f"data={describe(data)} must have shape ({self._u_res * self._v_res},) or "
                    f"({self._v_res}, {self._u_res}): row-major, element (u, v) at "
                    "v * u_res + u"
                )
        if dtype is None:
            if values is None:
                raise InvalidArgument(
                    "dtype=None needs data to infer it from; pass dtype= (for example "
                    "np.float32) when constructing an empty BlockedArray"
                )
            dtype = values.dtype
        if isinstance(arena, MemoryArena):
            limit = arena.alignment
        elif isinstance(arena, ScratchBuffer):
            limit = arena.align
        else:
            limit = CACHE_LINE
        dt = _check_dtype(dtype, limit, "BlockedArray")
        n_alloc = self.round_up(self._u_res) * self.round_up(self._v_res)
        self.u_blocks = self.round_up(self._u_res) >> self.log_block_size
        # pbrt's offset B^2 (u_blocks bv + bu) + B ov + ou is a term in u alone,
        # B^2 bu + ou, plus a term in v alone, B^2 u_blocks bv + B ov: tabulated once here,
        # an offset costs two lookups and an addition (:meth:`_offsets`).
        B = self.block_size
        u, v = np.arange(self._u_res, dtype=np.int64), np.arange(self._v_res, dtype=np.int64)
        self._u_term = (B * B) * self.block(u) + self.offset(u)
        self._v_term = (B * B * self.u_blocks) * self.block(v) + B * self.offset(v)
        if arena is None:
            raw = alloc_aligned(n_alloc * dt.itemsize)
            self.storage = _typed(raw, n_alloc, dt, construct=True)
        elif isinstance(arena, (MemoryArena, ScratchBuffer)):
            storage = arena.alloc_array(n_alloc, dt)
            # n_alloc >= 1, so the arena always returns a view (never pbrt's nullptr).
            assert storage is not None
            self.storage = storage
        else:
            raise InvalidArgument(
                f"arena={describe(arena)} must be a MemoryArena, a ScratchBuffer or None"
            )
        # Structured elements are moved as opaque items of their size (numpy copies,
        # gathers and scatters a void item several times faster than a structured one, which
        # it moves field by field); the bytes moved are the same.
        self._item = np.dtype((np.void, dt.itemsize)) if dt.names is not None else None
        if values is not None:
            if self._item is not None:
                # A structured dtype of other fields converts by position, as assignment does.
                values = values.astype(dt, copy=False).view(self._item)
            padded = np.zeros(
                (self.round_up(self._v_res), self.round_up(self._u_res)),
                dtype=dt if self._item is None else self._item,
            )
            padded[: self._v_res, : self._u_res] = values.reshape(self._v_res, self._u_res)
            self._blocks()[...] = self._as_blocks(padded)

    @property
    def block_size(self) -> int:
        """B = 2^log_block_size (pbrt's ``BlockSize()``)."""
        return 1 << self.log_block_size

    def round_up(self, x: int) -> int:
        """pbrt's ``RoundUp(x) = (x + B - 1) & ~(B - 1)``."""
        B = self.block_size
        return (x + B - 1) & ~(B - 1)

    def block(self, a: _IntOrArray) -> _IntOrArray:
        """pbrt's ``Block(a) = a >> logBlockSize`` (ints or integer arrays)."""
        return a >> self.log_block_size

    def offset(self, a: _IntOrArray) -> _IntOrArray:
        """pbrt's ``Offset(a) = a & (B - 1)`` (ints or integer arrays)."""
        return a & (self.block_size - 1)

    def u_size(self) -> int:
        """``uSize()``: the u resolution."""
        return self._u_res

    def v_size(self) -> int:
        """``vSize()``: the v resolution."""
        return self._v_res

    @property
    def dtype(self) -> np.dtype:
        """The element dtype."""
        return self.storage.dtype

    def _items(self) -> np.ndarray:
        """The storage as moved: itself, or its void items for a structured dtype."""
        return self.storage if self._item is None else self.storage.view(self._item)

    def _blocks(self) -> np.ndarray:
        """The storage (:meth:`_items`) as a (v_blocks, u_blocks, B, B) view: element
        [bv, bu, ov, ou] at ``B^2 (u_blocks bv + bu) + B ov + ou``, the offset formula read as
        a C-order index."""
        B = self.block_size
        return self._items().reshape(-1, self.u_blocks, B, B)

    def _as_blocks(self, grid: np.ndarray) -> np.ndarray:
        """A (round_up(v_res), round_up(u_res)) row-major grid in :meth:`_blocks`' shape:
        ``grid[B bv + ov, B bu + ou]`` at [bv, bu, ov, ou] (a transposed view, no copy)."""
        B = self.block_size
        return grid.reshape(-1, B, self.u_blocks, B).transpose(0, 2, 1, 3)

    def _offsets(self, u: np.ndarray, v: np.ndarray) -> np.ndarray:
        # In-range indices (checked by the caller) read the tables of __init__.
        return self._u_term[u] + self._v_term[v]

    def _check_index(self, value: object, name: str, res: int) -> np.ndarray:
        a = np.asarray(value)
        if a.dtype == np.bool_ or a.dtype.kind not in "iu":
            raise InvalidArgument(f"{name}={describe(value)} must be an int or an integer array")
        a = a.astype(np.int64, copy=False)
        # One reduction tests both ends: a negative index, read as uint64, is >= 2^63 > res.
        if a.size and int(a.view(np.uint64).max()) >= res:
            first = int(a[(a < 0) | (a >= res)].flat[0])
            raise InvalidArgument(
                f"{name}={first} is out of range: expected 0 <= {name} < {res} "
                "(pbrt has no bounds check; robustray does)"
            )
        return a

    def index(self, u: object, v: object) -> np.ndarray | int:
        """Storage offsets of (u, v): ``B^2 (u_blocks bv + bu) + B ov + ou``, vectorised."""
        ua = self._check_index(u, "u", self._u_res)
        va = self._check_index(v, "v", self._v_res)
        if ua.shape != va.shape:
            ua, va = np.broadcast_arrays(ua, va)
        out = self._offsets(ua, va)
        return int(out) if out.ndim == 0 else out

    def _key(self, key: object) -> np.ndarray | int:
        if not isinstance(key, tuple) or len(key) != 2:
            raise InvalidArgument(
                f"index {describe(key)} must be a pair (u, v) of ints or integer arrays"
            )
        return self.index(*key)

    def __getitem__(self, key: object) -> Any:
        # An element (a numpy scalar) for a (u, v) pair of ints, an array for arrays of them.
        offsets = self._key(key)
        if self._item is None or isinstance(offsets, int):
            return self.storage[offsets]
        return self._items()[offsets].view(self.storage.dtype)

    def __setitem__(self, key: object, value: object) -> None:
        offsets = self._key(key)
        if self._item is None or isinstance(offsets, int):
            self.storage[offsets] = value
        else:
            # Converted as assignment converts (by position), then moved as void items.
            self._items()[offsets] = np.asarray(value, dtype=self.storage.dtype).view(self._item)

    def get_linear_array(self) -> np.ndarray:
        """``GetLinearArray``: a new row-major 1-D copy, element (u, v) at ``v * u_res + u``.

        pbrt reads every element through the offset formula; here the blocks are copied,
        transposed, into a fresh padded grid (:meth:`_blocks`, the same formula as an index),
        and its top-left ``v_res`` x ``u_res`` corner is returned (copied out unless it is the
        whole grid: never a view of the storage).
        """
        blocks = self._blocks()
        vb, ub, B, _ = blocks.shape
        padded = np.empty((vb, B, ub, B), dtype=blocks.dtype)
        padded[...] = blocks.transpose(0, 2, 1, 3)
        grid = padded.reshape(vb * B, ub * B).view(self.storage.dtype)
        return grid[: self._v_res, : self._u_res].reshape(-1)

    def __repr__(self) -> str:
        return (
            f"BlockedArray(u_res={self._u_res}, v_res={self._v_res}, dtype={self.dtype}, "
            f"log_block_size={self.log_block_size})"
        )
