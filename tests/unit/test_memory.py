"""MemoryArena, ScratchBuffer and BlockedArray against pbrt-v3 src/core/memory.h and pbrt-v4
src/pbrt/util/memory.h, judged by the harness's checks (harness.oracle.memory).

The arena tests are the claims of the properties arena.*: no two live allocations overlap
(pbrt-v4's NoOverlap idea), every allocation is aligned as promised, memory is reused after
reset(), and the accounting is exact. An independent model of pbrt-v3's Alloc/Reset, written
here in terms of block numbers and offsets, pins the block-selection rules.
"""

from __future__ import annotations

import numpy as np
import pytest

from harness.oracle.memory import (
    check_accounting,
    check_alignment,
    check_blocked_layout,
    check_in_blocks,
    check_no_overlap,
    check_reuse,
)
from robustray.errors import InvalidArgument
from robustray.memory import (
    CACHE_LINE,
    MAX_ALIGN,
    BlockedArray,
    MemoryArena,
    ScratchBuffer,
    address_of,
)

# ---------------------------------------------------------------------------------------------
# MemoryArena


def _sizes(rng: np.random.Generator, kind: str, n: int) -> list[int]:
    # pbrt-v4 memory_test NoOverlap draws sizes this way: powers of two and uniform.
    if kind == "pow2":
        return [1 << int(k) for k in rng.integers(0, 12, n)]
    return [int(k) for k in rng.integers(0, 2048, n)]


@pytest.mark.parametrize("kind", ["pow2", "uniform"])
@pytest.mark.parametrize("block_size", [262144, 4096])
def test_arena_no_overlap_aligned_accounted(kind: str, block_size: int) -> None:
    rng = np.random.default_rng(8 + block_size)
    arena = MemoryArena(block_size)
    sizes = _sizes(rng, kind, 10000)
    views = [arena.alloc(n) for n in sizes]
    assert all(v is not None and v.dtype == np.uint8 for v in views)
    assert [v.nbytes for v in views] == sizes
    assert check_no_overlap(views) == []
    assert check_alignment(views, MAX_ALIGN) == []
    assert check_in_blocks(arena, views) == []
    assert check_accounting(arena) == []
    # Writing distinct bytes to every allocation and reading them back is the overlap check
    # done by the memory itself.
    for i, v in enumerate(views):
        v[...] = i & 0xFF
    assert all(np.all(v == (i & 0xFF)) for i, v in enumerate(views))


def test_no_overlap_check_can_fail() -> None:
    buf = np.zeros(256, np.uint8)
    parts = [buf[0:16], buf[32:64], buf[48:80], buf[100:100], buf[200:256], buf[10:12]]
    found = {v.indices for v in check_no_overlap(parts)}
    assert found == {(1, 2), (0, 5)}
    assert check_no_overlap([(0, 10), (10, 5), (15, 0), (15, 1)]) == []
    assert [v.indices for v in check_no_overlap([(0, 100), (10, 5), (20, 5)])] == [
        (0, 1),
        (0, 2),
    ]


def test_alignment_check_can_fail() -> None:
    arena = MemoryArena()
    a = arena.alloc(64)
    assert check_alignment([a[1:9]], 16)[0].indices == (0,)
    assert check_alignment([a, a[16:32], a[5:5]], 16) == []


@pytest.mark.parametrize("bad", [0, 3, 48, 16.0, True])
def test_alignment_check_names_a_bad_alignment(bad) -> None:
    with pytest.raises(InvalidArgument, match="alignment="):
        check_alignment([(0, 8)], bad)


class _ArenaModel:
    """pbrt-v3 MemoryArena in block numbers and offsets (independent of the implementation)."""

    def __init__(self, block_size: int) -> None:
        self.block_size = block_size
        self.sizes: list[int] = []  # block number -> capacity
        self.current: int | None = None
        self.pos = 0
        self.used: list[int] = []
        self.available: list[int] = []

    def alloc(self, n: int) -> tuple[int, int] | None:
        n = -(-n // 16) * 16
        cap = self.sizes[self.current] if self.current is not None else 0
        if self.pos + n > cap:
            if self.current is not None:
                self.used.append(self.current)
            fits = [b for b in self.available if self.sizes[b] >= n]
            if fits:
                self.current = fits[0]
                self.available.remove(fits[0])
            else:
                self.sizes.append(max(n, self.block_size))
                self.current = len(self.sizes) - 1
            self.pos = 0
        if self.current is None:
            return None
        out = (self.current, self.pos)
        self.pos += n
        return out

    def reset(self) -> None:
        self.pos = 0
        self.available = self.used + self.available
        self.used = []

    def total(self) -> int:
        return sum(self.sizes)


def test_arena_matches_pbrt_v3_model() -> None:
    rng = np.random.default_rng(3)
    arena, model = MemoryArena(1024), _ArenaModel(1024)
    block_no: dict[int, int] = {}
    for step in range(3000):
        if rng.random() < 0.01:
            arena.reset()
            model.reset()
            continue
        # Mostly small requests, sometimes above the block size.
        n = int(rng.integers(0, 600)) if rng.random() < 0.97 else int(rng.integers(1000, 3000))
        view = arena.alloc(n)
        expect = model.alloc(n)
        assert (view is None) == (expect is None)
        if view is None:
            continue
        cur = arena.current_block
        block_no.setdefault(cur.address, len(block_no))
        assert (block_no[cur.address], address_of(view) - cur.address) == expect or (
            n == 0 and block_no[cur.address] == expect[0]
        ), step
        assert arena.total_allocated() == model.total()
        assert arena.current_block_pos == model.pos
        assert [block_no[b.address] for b in arena.used_blocks] == model.used
        assert [block_no[b.address] for b in arena.available_blocks] == model.available
    assert check_accounting(arena) == []


def test_alloc_zero_on_fresh_arena_is_nullptr() -> None:
    arena = MemoryArena()
    assert arena.alloc(0) is None
    assert arena.alloc_array(0, np.float32) is None
    assert arena.total_allocated() == 0
    arena.alloc(1)
    empty = arena.alloc(0)
    assert empty is not None and empty.size == 0
    assert arena.current_block_pos == 16


def test_rounding_and_fresh_block_size() -> None:
    arena = MemoryArena(1000)
    views = [arena.alloc(n) for n in (1, 16, 17, 0, 33)]
    offsets = [address_of(v) - arena.current_block.address for v in views]
    assert offsets[:3] + offsets[4:] == [0, 16, 32, 64]
    assert arena.current_block_pos == 112
    big = arena.alloc(5000)
    assert arena.current_block.size == 5008 and big.nbytes == 5000
    assert len(arena.used_blocks) == 1 and arena.used_blocks[0].size == 1000
    assert arena.total_allocated() == 6008


def test_reset_reuses_memory() -> None:
    rng = np.random.default_rng(11)
    arena = MemoryArena(8192)
    requests = _sizes(rng, "uniform", 2000)
    first = [arena.alloc(n) for n in requests]
    capacity = arena.total_allocated()
    addresses = {b.address for b in arena.blocks()}
    assert check_reuse(arena, requests) == []
    assert {b.address for b in arena.blocks()} == addresses
    assert arena.total_allocated() == capacity
    # Everything was spliced onto the front of available; the current block stays current.
    assert arena.used_blocks or arena.available_blocks
    del first


def test_reset_same_addresses_within_one_block() -> None:
    arena = MemoryArena()
    requests = [24, 100, 7, 4096, 0, 1]
    a = [address_of(v) for v in (arena.alloc(n) for n in requests) if v.size]
    arena.reset()
    b = [address_of(v) for v in (arena.alloc(n) for n in requests) if v.size]
    assert a == b


def test_reset_splices_used_blocks_to_front() -> None:
    arena = MemoryArena(64)
    views = [arena.alloc(64) for _ in range(3)]
    first_three = [address_of(v) for v in views]
    arena.reset()
    arena.alloc(64)
    arena.alloc(64)
    arena.reset()
    # After the first reset: current = block 2, available = [0, 1]; two allocations used
    # block 2 then block 0, so used = [2] and current = 0; the second reset puts [2] in front.
    assert [b.address for b in arena.available_blocks] == [first_three[2], first_three[1]]
    assert arena.current_block.address == first_three[0]


def test_reuse_check_catches_oversized_first_fit() -> None:
    # The pbrt-v3 behaviour recorded in docs/findings.md: an oversized block is current after
    # reset, the small request takes it, and replaying the big one needs a new block.
    arena = MemoryArena(4096)
    requests = [100, 5000]
    for n in requests:
        arena.alloc(n)
    kinds = {v.kind for v in check_reuse(arena, requests)}
    assert kinds == {"not_reused", "capacity_grew"}
    assert arena.total_allocated() == 4096 + 2 * 5008
    # It settles: the third epoch reuses the second's blocks.
    assert check_reuse(arena, requests) == []


def test_alloc_array_typed_views() -> None:
    arena = MemoryArena(4096)
    node = np.dtype([("pmin", "<f4", 3), ("pmax", "<f4", 3), ("offset", "<i4"), ("n", "<u2")])
    for dtype in (np.float32, np.float64, np.int16, node):
        arr = arena.alloc_array(37, dtype)
        assert arr.dtype == np.dtype(dtype) and arr.shape == (37,)
        assert address_of(arr) % MAX_ALIGN == 0
        assert not np.any(arr.view(np.uint8))
        assert check_in_blocks(arena, [arr]) == []
    arena.reset()
    raw = arena.alloc_array(4, np.uint8, construct=False)
    raw[:] = 7
    arena.reset()
    # Without construction, a reset arena hands back the earlier allocation's bytes.
    assert np.all(arena.alloc_array(4, np.uint8, construct=False) == 7)
    arena.reset()
    assert np.all(arena.alloc_array(4, np.uint8) == 0)


def test_release_frees_everything() -> None:
    with MemoryArena(128) as arena:
        kept = arena.alloc(300)
        arena.alloc(10)
        assert arena.total_allocated() == 128 + 304
    assert arena.total_allocated() == 0 and arena.blocks() == []
    kept[:] = 1  # the view keeps its buffer alive: no dangling pointer in numpy
    assert kept.sum() == 300


@pytest.mark.parametrize(
    ("call", "match"),
    [
        (lambda a: a.alloc(-1), "n_bytes=-1 must be >= 0"),
        (lambda a: a.alloc(1.5), "n_bytes=1.5"),
        (lambda a: a.alloc(True), "n_bytes=True"),
        (lambda a: a.alloc_array(3, object), "Python objects"),
        (lambda a: a.alloc_array(3, "not a dtype"), "not a numpy dtype"),
        (lambda a: a.alloc_array(-2, np.float32), "count=-2"),
    ],
)
def test_arena_bad_arguments(call, match: str) -> None:
    with pytest.raises(InvalidArgument, match=match):
        call(MemoryArena())


def test_arena_bad_construction() -> None:
    with pytest.raises(InvalidArgument, match="alignment=24 must be a power of two"):
        MemoryArena(alignment=24)
    with pytest.raises(InvalidArgument, match="block_size=0 must be >= 1"):
        MemoryArena(0)
    with pytest.raises(InvalidArgument, match="exceeds the 64-byte block alignment"):
        MemoryArena(alignment=128)


def test_accounting_check_can_fail() -> None:
    arena = MemoryArena(1024)
    arena.alloc(10)
    arena.current_alloc_size += 16  # planted bookkeeping error
    kinds = {v.kind for v in check_accounting(arena)}
    assert "accounting" in kinds


# ---------------------------------------------------------------------------------------------
# ScratchBuffer (pbrt-v4)


def test_scratch_growth_rule_and_alignment() -> None:
    rng = np.random.default_rng(5)
    buf = ScratchBuffer()
    expect_size = 256
    views, aligns = [], []
    for _ in range(3000):
        size = int(rng.integers(0, 3000))
        align = 1 << int(rng.integers(0, 7))  # 1..64
        offset = -(-buf.offset // align) * align
        if offset + size > expect_size:
            expect_size = max(2 * size, expect_size + size)
        v = buf.alloc(size, align)
        assert buf.alloc_size == expect_size
        views.append(v)
        aligns.append(align)
    assert check_no_overlap(views) == []
    for v, a in zip(views, aligns, strict=True):
        assert check_alignment([v], a) == []
    assert check_in_blocks(buf, views) == []
    assert check_accounting(buf) == []
    largest = buf.current_block
    assert largest.size == max(b.size for b in buf.blocks())
    buf.reset()
    assert buf.blocks() == [largest] and buf.offset == 0
    assert buf.total_allocated() == largest.size
    again = buf.alloc(16)
    assert address_of(again) == largest.address


def test_scratch_alignment_above_cache_line_is_relative() -> None:
    buf = ScratchBuffer(4096)
    buf.alloc(1, 1)
    v = buf.alloc(8, 256)
    # pbrt rounds the offset, not the address: 256 relative to a 64-aligned base.
    assert address_of(v) - buf.current_block.address == 256
    assert address_of(v) % CACHE_LINE == 0


def test_scratch_typed_and_errors() -> None:
    buf = ScratchBuffer()
    buf.alloc(3, 1)
    arr = buf.alloc_array(5, np.float64)
    assert arr.dtype == np.float64 and address_of(arr) % 8 == 0 and not arr.any()
    with pytest.raises(InvalidArgument, match="align=3 must be a power of two"):
        buf.alloc(8, 3)
    with pytest.raises(InvalidArgument, match="size=-5"):
        buf.alloc(-5)


# ---------------------------------------------------------------------------------------------
# BlockedArray (pbrt-v3)


@pytest.mark.parametrize("log_block_size", [0, 1, 2, 3])
def test_blocked_every_size_up_to_40(log_block_size: int) -> None:
    for u_res in range(1, 41):
        for v_res in range(1, 41):
            data = np.arange(u_res * v_res, dtype=np.int32) * 3 + 1
            ba = BlockedArray(u_res, v_res, data, log_block_size=log_block_size)
            assert check_blocked_layout(ba, data) == [], (u_res, v_res)


@pytest.mark.parametrize("log_block_size", [0, 1, 3])
def test_blocked_linear_array_is_a_copy_that_agrees_with_element_access(log_block_size) -> None:
    # Exact multiples of the block included: there the padded grid is the whole array, and
    # a view of the storage would change with the next write.
    B = 1 << log_block_size
    for u_res, v_res in [(B, B), (2 * B, 3 * B), (1, 5 * B), (B + 1, 2), (7, 3)]:
        data = np.arange(u_res * v_res, dtype=np.float64) - 2.5
        ba = BlockedArray(u_res, v_res, data, log_block_size=log_block_size)
        v, u = np.divmod(np.arange(u_res * v_res), u_res)
        linear = ba.get_linear_array()
        assert np.array_equal(linear, ba[u, v]) and np.array_equal(linear, data)
        assert not np.shares_memory(linear, ba.storage)
        ba[u, v] = -data
        assert np.array_equal(linear, data)
        assert np.array_equal(ba.get_linear_array(), -data)


@pytest.mark.parametrize("log_block_size", [4, 5])
def test_blocked_large_blocks(log_block_size: int) -> None:
    for u_res, v_res in [(1, 1), (15, 17), (33, 2), (40, 40), (64, 3)]:
        data = np.random.default_rng(u_res).random(u_res * v_res).astype(np.float32)
        ba = BlockedArray(u_res, v_res, data, log_block_size=log_block_size)
        assert check_blocked_layout(ba, data) == []


def test_blocked_pbrt_default_layout() -> None:
    # 5 x 3 with 4 x 4 blocks: u_blocks = 2, storage 8 x 4; (u=4, v=2) is in block 1 at
    # B^2 * 1 + B * 2 + 0 = 24.
    ba = BlockedArray(5, 3, np.arange(15.0))
    assert ba.u_blocks == 2 and ba.storage.size == 32 and ba.block_size == 4
    assert ba.index(4, 2) == 24 and ba[4, 2] == 14.0
    assert ba.index(3, 1) == 7 and ba[3, 1] == 8.0
    assert ba.block(13) == 3 and ba.offset(13) == 1


@pytest.mark.parametrize("dtype", [np.float32, np.float64, np.int16, np.uint8])
def test_blocked_dtypes_and_vectorised_access(dtype) -> None:
    rng = np.random.default_rng(1)
    ba = BlockedArray(13, 7, dtype=dtype, log_block_size=2)
    assert ba.dtype == np.dtype(dtype) and not ba.storage.any()
    ref = np.zeros((7, 13), dtype=dtype)
    u = rng.integers(0, 13, 50)
    v = rng.integers(0, 7, 50)
    vals = rng.integers(0, 100, 50).astype(dtype)
    ba[u, v] = vals
    ref[v, u] = vals
    assert ba[u, v].dtype == np.dtype(dtype)
    assert np.array_equal(ba[u, v], ref[v, u])
    assert np.array_equal(ba.get_linear_array(), ref.reshape(-1))
    assert check_blocked_layout(ba, ref) == []
    ba[3, 4] = 9
    assert ba[3, 4] == 9


def test_blocked_structured_dtype_2d_data_and_arena() -> None:
    dt = np.dtype([("r", "<f4"), ("g", "<f4"), ("n", "<i2")])
    data = np.zeros((6, 9), dtype=dt)
    data["r"] = np.arange(54).reshape(6, 9)
    data["n"] = -np.arange(54).reshape(6, 9)
    arena = MemoryArena(1024)
    ba = BlockedArray(9, 6, data, arena=arena)
    assert check_blocked_layout(ba, data) == []
    assert check_in_blocks(arena, [ba.storage]) == []
    assert ba[8, 5]["n"] == -53
    plain = BlockedArray(9, 6, data)
    assert address_of(plain.storage) % CACHE_LINE == 0


def test_blocked_structured_elements_move_as_their_bytes() -> None:
    # Structured storage is gathered, scattered and copied as void items of its size: every
    # read and write must give what numpy's field-by-field structured moves give, a
    # structured value of other fields converting by position as assignment does.
    dt = np.dtype([("t", "<f4"), ("prim", "<i4"), ("flags", "u1")], align=True)
    data = np.zeros(7 * 5, dtype=dt)
    data["t"] = np.linspace(-1, 1, data.size)
    data["prim"] = np.arange(data.size) - 17
    data["flags"] = np.arange(data.size) % 251
    ba = BlockedArray(7, 5, data)
    u = np.tile(np.arange(7), 5)
    v = np.repeat(np.arange(5), 7)
    got = ba[u, v]
    assert got.dtype == dt and np.array_equal(got, data)
    assert ba.get_linear_array().dtype == dt
    assert np.array_equal(ba.get_linear_array(), data)
    assert ba[3, 2] == data[2 * 7 + 3] and isinstance(ba[3, 2], np.void)
    ba[u[::-1], v[::-1]] = data
    assert np.array_equal(ba.get_linear_array(), data[::-1])
    ba[np.array([0, 1]), np.array([0, 0])] = (2.5, 9, 3)  # one value broadcast
    assert ba[1, 0]["prim"] == 9 and ba[0, 0]["t"] == np.float32(2.5)
    other = np.dtype([("a", "<f8"), ("b", "<i8"), ("c", "<u2")])
    ba[np.array([4]), np.array([4])] = np.array([(0.25, -3, 7)], dtype=other)
    assert ba[4, 4].tolist() == (0.25, -3, 7)
    converted = BlockedArray(7, 5, data.astype(other), dtype=dt)
    assert np.array_equal(converted.get_linear_array(), data)


def test_blocked_layout_check_can_fail() -> None:
    data = np.arange(20.0)
    ba = BlockedArray(5, 4, data)
    ba.storage[[0, 1]] = ba.storage[[1, 0]]  # planted swap
    kinds = {v.kind for v in check_blocked_layout(ba, data)}
    assert kinds == {"element", "linear_round_trip"}


@pytest.mark.parametrize(
    ("key", "match"),
    [
        ((5, 0), "u=5 is out of range: expected 0 <= u < 5"),
        ((0, -1), "v=-1 is out of range"),
        ((np.array([0, 7]), np.array([0, 0])), "u=7 is out of range"),
        ((1.0, 0), "u=1.0"),
        ((1,), "must be a pair"),
    ],
)
def test_blocked_bad_index(key, match: str) -> None:
    ba = BlockedArray(5, 3, dtype=np.float32)
    with pytest.raises(InvalidArgument, match=match):
        ba[key]
    with pytest.raises(InvalidArgument, match=match):
        ba[key] = 1


def test_blocked_bad_construction() -> None:
    with pytest.raises(InvalidArgument, match="dtype=None needs data"):
        BlockedArray(2, 2)
    with pytest.raises(InvalidArgument, match=r"must have shape \(6,\) or \(3, 2\)"):
        BlockedArray(2, 3, np.zeros(5))
    with pytest.raises(InvalidArgument, match="u_res=0 must be >= 1"):
        BlockedArray(0, 3, dtype=np.float32)
    with pytest.raises(InvalidArgument, match="arena="):
        BlockedArray(2, 2, dtype=np.float32, arena="heap")


def test_in_blocks_check_can_fail() -> None:
    arena = MemoryArena(256)
    inside = arena.alloc(100)
    foreign = np.zeros(32, np.uint8)
    straddle = (arena.current_block.address + 200, 100)  # runs past the block's end
    found = check_in_blocks(arena, [inside, foreign, straddle])
    assert [v.indices for v in found] == [(1,), (2,)]
    assert [v.indices for v in check_in_blocks(MemoryArena(), [foreign])] == [(0,)]
