"""Reference-level BlockedArray properties: pbrt-v3's blocked 2D array.

Properties (docs/design.md section 5): ``blocked.indexing``, ``blocked.roundtrip``, one case
group (:class:`.replayed.ReplayedProperty`). Each builds the arrays of the ``blocked_arrays``
family (:mod:`harness.families.extra`) as :class:`robustray.memory.BlockedArray` and reads
them back. pbrt-v3 has no test of BlockedArray (none in its ``src/tests/``).
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np

import harness.oracle.memory as omem
import robustray.memory as rmem

from .reference import register_reference
from .replayed import ReplayedProperty, element_dtype

__all__ = ["BlockedIndexing", "BlockedRoundtrip", "build_blocked", "splitmix64"]


def _values(dt: np.dtype, count: int, seed: int, scale) -> np.ndarray:
    """Element values of dtype ``dt`` from the case's ``seed``: floats uniform in [-1, 1)
    times ``scale`` (finite: NaN would compare unequal to itself), integers uniform over the
    type. The round trips compare bits, so any spread of values serves, and the stream is
    :func:`splitmix64`'s: a generator object per case would cost more than the case's
    checks."""
    if dt.fields is None:
        return _from_bits(dt, splitmix64(seed, count), scale)
    bits = splitmix64(seed, count * len(dt.names))
    out = np.zeros(count, dtype=dt)
    for k, name in enumerate(dt.names):
        out[name] = _from_bits(dt[name], bits[k * count : (k + 1) * count], scale)
    return out


def _from_bits(dt: np.dtype, bits: np.ndarray, scale) -> np.ndarray:
    """``bits`` (uint64) as values of ``dt``: a float's top 53 bits as a uniform draw in
    [0, 1), mapped to [-1, 1) and scaled; an integer's low bits (uniform over the type)."""
    if dt.kind == "f":
        with np.errstate(all="ignore"):
            # (bits >> 11) 2^-53 is uniform in [0, 1); twice it, minus one, in [-1, 1).
            unit = (bits >> np.uint64(11)).astype(np.float64)
            unit *= 2.0**-52 * float(scale)
            unit -= float(scale)
            return unit.astype(dt)
    return bits.astype(dt)  # truncation keeps the low bits, uniform over the type


#: SplitMix64's increment (the golden ratio in 64 bits) and its mixing constants
#: (Steele, Lea and Flood, "Fast splittable pseudorandom number generators", OOPSLA 2014).
_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_MIX1, _MIX2 = np.uint64(0xBF58476D1CE4E5B9), np.uint64(0x94D049BB133111EB)


def splitmix64(seed: int, count: int) -> np.ndarray:
    """(count,) uint64: the first ``count`` outputs of SplitMix64 started at state ``seed``
    (its k-th output mixes ``seed + k * golden``), computed for all k at once."""
    # uint64 array arithmetic wraps modulo 2^64 (SplitMix64 relies on it) without a warning.
    z = np.arange(1, count + 1, dtype=np.uint64)
    z *= _GOLDEN
    z += np.uint64(seed)
    t = z >> np.uint64(30)
    z ^= t
    z *= _MIX1
    np.right_shift(z, np.uint64(27), out=t)
    z ^= t
    z *= _MIX2
    np.right_shift(z, np.uint64(31), out=t)
    z ^= t
    return z


def build_blocked(arrays: dict[str, np.ndarray], i: int, prec):
    """Case ``i`` of a ``blocked_arrays`` batch: (BlockedArray, row-major data, storage kind)."""
    u, v = int(arrays["u_res"][i]), int(arrays["v_res"][i])
    dt = element_dtype(int(arrays["element"][i]), prec)
    data = _values(dt, u * v, int(arrays["data_seed"][i]), arrays["value_scale"][i])
    storage = int(arrays["storage"][i])
    arena = (None, rmem.MemoryArena(4096), rmem.ScratchBuffer(256))[storage]
    ba = rmem.BlockedArray(u, v, data, log_block_size=int(arrays["log_block_size"][i]), arena=arena)
    return ba, data, storage


class _BlockedProperty(ReplayedProperty):
    """A ``blocked_arrays`` property: each case's BlockedArray is built, asked what the
    property judges (:meth:`ask`), and its answers judged by
    :func:`harness.oracle.memory.blocked_layout_violations` (the exact tier) or cleared
    batch-wide (:meth:`clear`)."""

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
    #: The violation kinds the property owns (the others belong to its sibling).
    kinds: ClassVar[frozenset[str]]
    #: Element requests :meth:`ask` makes of the BlockedArray per element (an offset, a
    #: read or a write of one (u, v)), the unit in which bench/properties.py states the
    #: rate; whole-array copies (``get_linear_array``) are not counted.
    requests_per_element: ClassVar[int]

    case_group = "blocked"

    @classmethod
    def replay_shared(cls, props, arrays, i, prec, *, vectorised):
        """The case's BlockedArray built once and asked what each of ``props`` asks."""
        ba, data, _ = build_blocked(arrays, i, prec)
        u_res, v_res = ba.u_size(), ba.v_size()
        rep = {
            "u_res": u_res,
            "v_res": v_res,
            "log_block_size": ba.log_block_size,
            "storage_size": int(ba.storage.size),
            "data": data,
        }
        v = np.repeat(np.arange(v_res, dtype=np.int64), u_res)
        u = np.tile(np.arange(u_res, dtype=np.int64), v_res)
        for p in props:
            rep.update(p.ask(ba, data, u, v))
        return rep

    def ask(self, ba, data, u: np.ndarray, v: np.ndarray) -> dict[str, Any]:
        """The BlockedArray's answers the property judges, for every (u, v) in row-major
        order."""
        raise NotImplementedError(f"{type(self).__name__} must implement ask()")

    def judge_replay(self, rep: dict) -> tuple[list[omem.Violation], dict[str, float]]:
        found = omem.blocked_layout_violations(
            rep["u_res"],
            rep["v_res"],
            rep["log_block_size"],
            rep["storage_size"],
            rep["data"],
            offsets=rep.get("offsets"),
            elements=rep.get("elements"),
            linear=rep.get("linear"),
        )
        found = [v for v in found if v.kind in self.kinds] + self.judge_writes(rep)
        return found, {"storage_over_elements": self._padding(rep)}

    def judge_writes(self, rep: dict) -> list[omem.Violation]:
        """Violations of the property's own further claims (none by default)."""
        return []

    @staticmethod
    def _padding(rep: dict) -> float:
        return rep["storage_size"] / (rep["u_res"] * rep["v_res"])

    def _values(self, replays: list[dict]) -> dict[str, np.ndarray]:
        return {"storage_over_elements": np.array([self._padding(r) for r in replays])}


class BlockedIndexing(_BlockedProperty):
    base_id = "blocked.indexing"
    claim = (
        "BlockedArray maps (u, v) to pbrt-v3's offset B^2 (u_blocks bv + bu) + B ov + ou: "
        "distinct offsets inside the storage, each B x B block in B^2 consecutive slots, for "
        "any resolution (multiple of the block or not) and log block size."
    )
    kinds = frozenset({"offset_formula", "offset_collision", "offset_range", "block_contiguity"})
    requests_per_element = 1  # ba.index(u, v)

    def ask(self, ba, data, u, v):
        return {"offsets": np.asarray(ba.index(u, v))}

    def clear(self, replays):
        def column(key):
            return np.array([r[key] for r in replays], dtype=np.int64)

        bad = omem.batch_blocked_offsets(
            column("u_res"),
            column("v_res"),
            column("log_block_size"),
            column("storage_size"),
            [r["offsets"] for r in replays],
        )
        if bad is None:
            bad = np.ones(len(replays), dtype=bool)
        return ~bad, self._values(replays)


class BlockedRoundtrip(_BlockedProperty):
    base_id = "blocked.roundtrip"
    claim = (
        "A BlockedArray built from row-major data returns data[v, u] at (u, v) and "
        "get_linear_array() returns the data, bit for bit, for float, integer and structured "
        "elements stored in AllocAligned memory, a MemoryArena or a ScratchBuffer; so does an "
        "element written through ba[u, v] = x."
    )
    kinds = frozenset({"element", "linear_round_trip"})
    requests_per_element = 3  # ba[u, v], ba[u, v] = x, ba[u, v] again
    mutates = True  # its writes through ba[u, v] = x

    def ask(self, ba, data, u, v):
        out = {"elements": ba[u, v], "linear": ba.get_linear_array()}
        # Write the reversed data through __setitem__ (indices in descending linear order,
        # so the writes do not follow the storage order) and read every element back.
        new = data[::-1].copy()
        out["written"] = new
        u_desc, v_desc, new_desc = u[::-1], v[::-1], new[::-1]
        ba[u_desc, v_desc] = new_desc
        out["written_linear"] = ba.get_linear_array()
        out["written_elements"] = ba[u_desc, v_desc]
        out["written_expected"] = new_desc
        return out

    def judge_writes(self, rep):
        if not np.array_equal(rep["written_linear"], rep["written"]) or not np.array_equal(
            rep["written_elements"], rep["written_expected"]
        ):
            return [
                omem.Violation(
                    "write_round_trip",
                    (),
                    "after ba[u, v] = x the array does not read back the written data",
                )
            ]
        return []

    def clear(self, replays):
        data = [r["data"].reshape(-1) for r in replays]
        ok = omem.batch_equal([r["elements"] for r in replays], data)
        ok &= omem.batch_equal([r["linear"] for r in replays], data)
        ok &= omem.batch_equal(
            [r["written_linear"] for r in replays], [r["written"] for r in replays]
        )
        ok &= omem.batch_equal(
            [r["written_elements"] for r in replays], [r["written_expected"] for r in replays]
        )
        return ok, self._values(replays)


register_reference(BlockedIndexing, BlockedRoundtrip)
