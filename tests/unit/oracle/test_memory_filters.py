"""harness.oracle.memory's batch checks against its per-case checks.

The batch checks are the filter of the ``arena.*`` and ``blocked.*`` properties: a case they
clear is never judged case by case, so each must flag every group the per-case check would
fault (and, where the docstring says so, exactly those). The spans here are small integers
drawn so that ties, touching and nested spans, zero sizes and shared block addresses are
common; the range certificate is tested at its limit.
"""

from __future__ import annotations

import numpy as np
import pytest

import harness.oracle.memory as om


def _groups(rng: np.random.Generator, n_groups: int, per: int, span: int):
    group = np.repeat(np.arange(n_groups), rng.integers(0, per, n_groups))
    start = rng.integers(0, span, group.size).astype(np.int64)
    size = rng.integers(0, span // 4, group.size).astype(np.int64)
    size[rng.random(group.size) < 0.2] = 0
    return group.astype(np.int64), start, size


@pytest.mark.parametrize("seed", range(6))
def test_batch_overlaps_flags_exactly_the_groups_check_no_overlap_faults(seed):
    rng = np.random.default_rng(seed)
    group, start, size = _groups(rng, 300, 8, 64 if seed % 2 else 4096)
    flagged = om.group_any(group, om.batch_overlaps(group, start, size), 300)
    for g in range(300):
        k = group == g
        spans = list(zip(start[k].tolist(), size[k].tolist(), strict=True))
        assert flagged[g] == bool(om.check_no_overlap(spans)), spans


def test_batch_overlaps_touching_nested_and_equal_spans():
    # group 0: touching (no overlap); 1: nested; 2: equal starts; 3: zero-size inside another
    group = np.array([0, 0, 1, 1, 2, 2, 3, 3], dtype=np.int64)
    start = np.array([0, 16, 0, 4, 8, 8, 0, 5], dtype=np.int64)
    size = np.array([16, 16, 32, 4, 1, 1, 10, 0], dtype=np.int64)
    assert om.group_any(group, om.batch_overlaps(group, start, size), 4).tolist() == [
        False,
        True,
        True,
        False,
    ]


@pytest.mark.parametrize("seed", range(6))
def test_batch_outside_blocks_is_check_in_blocks(seed):
    rng = np.random.default_rng(100 + seed)
    n_groups = 200
    group, start, size = _groups(rng, n_groups, 10, 512)
    block_group = np.repeat(np.arange(n_groups), rng.integers(0, 4, n_groups)).astype(np.int64)
    base = rng.integers(0, 512, block_group.size).astype(np.int64)
    base[rng.random(base.size) < 0.3] = 64  # shared block addresses
    cap = rng.integers(1, 200, block_group.size).astype(np.int64)
    out = om.batch_outside_blocks(group, start, size, block_group, base, cap)
    for g in range(n_groups):
        k, kb = group == g, block_group == g
        state = om.AllocatorState(
            False,
            "state",
            0,
            0,
            64,
            None,
            0,
            0,
            tuple(zip(base[kb].tolist(), cap[kb].tolist(), strict=True)),
        )
        spans = list(zip(start[k].tolist(), size[k].tolist(), strict=True))
        want = [v.indices[0] for v in om.check_in_blocks(state, spans)]
        assert np.flatnonzero(out[k]).tolist() == want


def _state(rng: np.random.Generator, scratch: bool) -> om.AllocatorState:
    n = int(rng.integers(0, 4))
    blocks = []
    for _ in range(n):
        addr = int(rng.choice([64, 128, 130, 256, 512]))
        size = int(rng.choice([64, 100, 128, 256]))
        nbytes = size if rng.random() < 0.8 else size + 1
        data = addr if rng.random() < 0.9 else addr + 1
        blocks.append((addr, size, nbytes, data))
    total = sum(b[2] for b in blocks) + (0 if rng.random() < 0.8 else 1)
    current = None if (scratch or not blocks or rng.random() < 0.2) else blocks[0][1]
    alloc_size = (current or 0) if rng.random() < 0.8 else int(rng.integers(0, 300))
    position = int(rng.integers(-2, alloc_size + 3))
    live = tuple((a, s) for a, s, _, _ in blocks)
    return om.AllocatorState(
        scratch, "state", total, 100, 64, current, alloc_size, position, live, tuple(blocks)
    )


@pytest.mark.parametrize("seed", range(4))
def test_batch_accounting_is_check_accounting(seed):
    rng = np.random.default_rng(200 + seed)
    states = [_state(rng, bool(rng.random() < 0.4)) for _ in range(400)]
    bad = om.batch_accounting(states)
    assert bad is not None
    assert bad.tolist() == [bool(om.check_accounting(st)) for st in states]
    assert 0 < bad.sum() < len(states)  # both outcomes are exercised


def test_range_certificate_at_its_limit():
    limit = om.EXACT_LIMIT
    assert om.in_exact_range(np.array([0, limit - 1], dtype=np.int64))
    assert not om.in_exact_range(np.array([limit], dtype=np.int64))
    assert not om.in_exact_range(np.array([-1], dtype=np.int64))
    assert om.in_exact_range(np.zeros(0, dtype=np.int64))
    base = om.AllocatorState(False, "s", 64, 64, 64, 64, 64, 0, ((64, 64),), ((64, 64, 64, 64),))
    assert om.batch_accounting([base]).tolist() == [False]
    huge = om.AllocatorState(
        False, "s", 64, 64, 64, 64, 64, 0, ((limit, 64),), ((limit, 64, 64, limit),)
    )
    assert om.batch_accounting([huge]) is None
    beyond = om.AllocatorState(False, "s", 1 << 64, 64, 64, 64, 64, 0, (), ())
    assert om.batch_accounting([beyond]) is None  # a Python int past int64


def _offsets(u_res: int, v_res: int, log: int) -> np.ndarray:
    B = 1 << log
    v, u = np.divmod(np.arange(u_res * v_res, dtype=np.int64), u_res)
    u_blocks = (u_res + B - 1) // B
    return B * B * (u_blocks * (v >> log) + (u >> log)) + B * (v % B) + (u % B)


def test_batch_blocked_offsets_clears_exactly_the_sound_layouts():
    rng = np.random.default_rng(300)
    cases = []
    for _ in range(300):
        u_res, v_res, log = int(rng.integers(1, 20)), int(rng.integers(1, 20)), int(rng.integers(6))
        B = 1 << log
        storage = (-(-u_res // B) * B) * (-(-v_res // B) * B)
        offs = _offsets(u_res, v_res, log)
        r = rng.random()
        if r < 0.15 and offs.size > 1:
            offs[[0, -1]] = offs[[-1, 0]]  # a swap: wrong formula, still a permutation
        elif r < 0.3:
            storage = int(offs.max())  # the last offset falls outside the storage
        elif r < 0.4:
            offs = offs.copy()
            offs[-1] = -1
        elif r < 0.5:
            offs = offs.copy()
            offs[rng.integers(offs.size)] += rng.choice([-1, 1])  # one interior slot off
        cases.append((u_res, v_res, log, storage, offs))
    cols = [np.array([c[k] for c in cases], dtype=np.int64) for k in range(4)]
    bad = om.batch_blocked_offsets(*cols, [c[4] for c in cases])
    data = [np.zeros(c[0] * c[1]) for c in cases]
    want = [
        bool(om.blocked_layout_violations(*c[:4], d, offsets=c[4]))
        for c, d in zip(cases, data, strict=True)
    ]
    assert bad.tolist() == want
    assert 0 < sum(want) < len(cases)


def test_batch_blocked_offsets_clears_empty_arrays_and_leaves_other_types_to_the_exact_tier():
    cols = [np.array(c, dtype=np.int64) for c in ([0, 3, 3], [4, 2, 2], [1, 1, 1], [0, 8, 8])]
    good = _offsets(3, 2, 1)
    bad = om.batch_blocked_offsets(*cols, [np.zeros(0, np.int64), good, good.astype(np.int32)])
    assert bad.tolist() == [False, False, True]


def test_batch_blocked_offsets_outside_its_range_answers_none():
    one = np.array([1], dtype=np.int64)
    assert om.batch_blocked_offsets(one << 21, one, one, one, [np.zeros(1 << 21)]) is None
    assert om.batch_blocked_offsets(one, one, one * 21, one, [np.zeros(1)]) is None


def test_batch_equal_is_numpy_equality():
    st = np.dtype([("t", np.float32), ("prim", np.int32)], align=True)
    a = np.array([(1.0, 2), (np.nan, 3)], dtype=st)
    pairs = [
        (np.array([0.0, 1.0]), np.array([-0.0, 1.0])),  # -0 == 0
        (np.array([np.nan]), np.array([np.nan])),  # a NaN equals nothing
        (np.arange(3), np.arange(3)),
        (np.arange(3), np.arange(4)),  # shapes differ
        (np.zeros(0), np.zeros(0)),
        (a[:1].copy(), a[:1].copy()),
        (a.copy(), a.copy()),  # NaN in a field
        (np.arange(3, dtype=np.uint8), np.array([0, 1, 3], dtype=np.uint8)),
    ]
    got = om.batch_equal([p[0] for p in pairs], [p[1] for p in pairs])
    assert got.tolist() == [p[0].shape == p[1].shape and bool(np.all(p[0] == p[1])) for p in pairs]


def _address_samples():
    base = np.zeros(4096, dtype=np.uint8)
    frozen = base[8:72]
    frozen.flags.writeable = False

    class Sub(np.ndarray):
        pass

    st = np.dtype([("t", np.float64), ("prim", np.int32), ("flags", np.uint8)], align=True)
    return [
        base,
        base[1:2],
        base[4095:4095],  # numpy gives an empty slice its base's pointer
        base[64:192].view(np.float32),
        base[64:128].view(st),
        base[7::5],
        base.reshape(64, 64)[3:, 5:9],
        frozen,
        base[64:128].view(Sub),
        np.zeros(0),
        np.zeros((3, 0, 2), dtype=st),
    ]


def test_address_is_numpys_data_pointer():
    """The harness's own address read (the object's data field where CPython's layout was
    verified) agrees with __array_interface__ on every kind of array, and on the fallback."""
    assert om._DATA_OFFSET is not None  # CPython with numpy's layout: the fast read is in use
    for arr in _address_samples():
        assert om.address(arr) == arr.__array_interface__["data"][0], arr


def test_address_without_the_field_read_uses_the_buffer_protocol(monkeypatch):
    monkeypatch.setattr(om, "_DATA_OFFSET", None)
    for arr in _address_samples():
        assert om.address(arr) == arr.__array_interface__["data"][0], arr
