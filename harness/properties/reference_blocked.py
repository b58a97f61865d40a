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

__all__ = ["BlockedIndexing", "BlockedRoundtrip", "build_blocked"]


def _values(dt: np.dtype, count: int, seed: int, scale) -> np.ndarray:
    """Random element values of dtype ``dt``: floats are uniform draws in [-1, 1) times
    ``scale`` (finite: NaN would compare unequal to itself), integers uniform over the type.
    The round trips compare bits, so any spread of values serves; uniform draws cost a
    fraction of normal ones."""
    rng = np.random.default_rng(seed)
    if dt.kind == "f":
        return _floats(rng, count, scale).astype(dt)
    if dt.fields is not None:
        out = np.zeros(count, dtype=dt)
        out["t"] = _floats(rng, count, scale).astype(dt["t"])
        out["prim"] = rng.integers(-(2**31), 2**31 - 1, count, dtype=np.int32)
        out["flags"] = rng.integers(0, 255, count, dtype=np.uint8)
        return out
    info = np.iinfo(dt)
    return rng.integers(info.min, info.max, count, dtype=dt, endpoint=True)


def _floats(rng: np.random.Generator, count: int, scale) -> np.ndarray:
    with np.errstate(all="ignore"):
        return (rng.random(count) * 2.0 - 1.0) * float(scale)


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
        v, u = np.divmod(np.arange(u_res * v_res, dtype=np.int64), u_res)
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
