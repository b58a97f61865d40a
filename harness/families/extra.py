"""Memory operand families: allocator request sequences and BlockedArray layouts.

- ``arena_sequences``: random allocation request sequences for pbrt-v3's MemoryArena and
  pbrt-v4's ScratchBuffer, like pbrt-v4's ``NoOverlap`` test (sizes ``2^U{0..11}`` or
  ``U{0..2047}`` bytes), with resets at random points and raw, working-dtype and structured
  typed allocations; the properties ``arena.*`` replay them.
- ``blocked_arrays``: BlockedArray resolutions (including non-multiples of the block),
  several log block sizes, element dtypes (working float, int, structured) and storage
  (fresh aligned buffer, MemoryArena, ScratchBuffer); ``blocked.*`` build them.

A memory case is integers but for one float input in the working dtype (``tag`` of
``arena_sequences``, ``value_scale`` of ``blocked_arrays``): the generic shrinker, which edits
float leaves only, can simplify those and leaves the requests and layouts as generated.
"""

from __future__ import annotations

import numpy as np

from robustray.precision import Precision

from ._common import cast
from ._spec import Draw, Family, Parameter, parameters

__all__ = [
    "ALLOCATORS",
    "FAMILIES",
    "KIND_INT",
    "KIND_RAW",
    "KIND_STRUCT",
    "KIND_WORKING",
    "STORAGE_ALIGNED",
    "STORAGE_ARENA",
    "STORAGE_SCRATCH",
    "arena_build",
    "arena_draws",
    "blocked_build",
    "blocked_draws",
    "structured_dtype",
]

#: Allocation kinds of ``arena_sequences`` and element kinds of ``blocked_arrays``.
KIND_RAW, KIND_WORKING, KIND_STRUCT, KIND_INT = 0, 1, 2, 3
#: The ``allocator`` of an ``arena_sequences`` case indexes these (0 MemoryArena, 1 ScratchBuffer).
ALLOCATORS = ("arena", "scratch")
#: Where a ``blocked_arrays`` case stores its blocks: a fresh AllocAligned buffer, a
#: MemoryArena or a ScratchBuffer.
STORAGE_ALIGNED, STORAGE_ARENA, STORAGE_SCRATCH = 0, 1, 2

# Requests per case; resets are placed among them.
_STEPS = 48


def structured_dtype(prec: Precision) -> np.dtype:
    """A BVH-node-like record: a working-precision float, an int32 and a uint8, C-aligned.

    ``align=True`` pads it the way a C compiler would (itemsize 12 in float32, 16 in
    float64), so its alignment (4 or 8) is what pbrt's ``alignof(T)`` would be.
    """
    return np.dtype([("t", prec.dtype), ("prim", np.int32), ("flags", np.uint8)], align=True)


# ---- arena_sequences ------------------------------------------------------------------------


def arena_draws(params):
    """The draws of an ``arena_sequences`` case: block size, request sizes, kinds, resets."""
    return (
        Draw("block_log", "int", "block_log_min", "block_log_max", level="case"),
        Draw("size_mode", "int", 0, 1, level="case"),
        Draw("size_log", "int", 0, 11, level="case", shape=(_STEPS,)),
        Draw("size_uniform", "int", 0, 2047, level="case", shape=(_STEPS,)),
        Draw("reset_u", "uniform", 0.0, 1.0, level="case", shape=(_STEPS,)),
        Draw("kind", "int", KIND_RAW, KIND_STRUCT, level="case", shape=(_STEPS,)),
        Draw("allocator_u", "uniform", 0.0, 1.0, level="case"),
        Draw("align_log", "int", 0, 6, level="case", shape=(_STEPS,)),
        Draw("tag", "uniform", -1e3, 1e3, level="case", shape=(_STEPS,)),
    )


def _pow2(x: np.ndarray) -> np.ndarray:
    """``(2 ** x).astype(np.int64)`` for int exponents 0 <= x < 63, as an int64 shift."""
    return np.left_shift(np.int64(1), x.astype(np.int64))


def arena_build(draws, params, prec):
    """Request sequences: ``bytes[k]`` (``2^size_log`` or ``size_uniform`` by ``size_mode``,
    pbrt-v4 NoOverlap's two distributions), ``reset[k]`` (reset the arena *before* request k,
    probability ``reset_fraction``), ``kind[k]`` (raw bytes, ``bytes // itemsize`` working
    floats, or structured records), ``align[k]`` (ScratchBuffer's requested alignment,
    2^0..2^6), ``allocator`` (0 MemoryArena, 1 ScratchBuffer), ``block_size``
    (``2^block_log``: the arena's blockSize, the scratch buffer's initial size) and ``tag[k]``
    (a working-precision value written into allocation k, to detect clobbering)."""
    sizes = np.where(
        draws["size_mode"][:, None] == 0, _pow2(draws["size_log"]), draws["size_uniform"]
    ).astype(np.int64)
    choice = params["allocator"]
    if choice == "mixed":
        scratch, arena = ALLOCATORS.index("scratch"), ALLOCATORS.index("arena")
        alloc = np.where(draws["allocator_u"] < 0.5, scratch, arena).astype(np.int64)
    else:
        alloc = np.full(sizes.shape[0], ALLOCATORS.index(choice), dtype=np.int64)
    reset = draws["reset_u"] < params["reset_fraction"]
    reset[:, 0] = False
    return {
        "arrays": {
            "bytes": sizes,
            "reset": reset,
            "kind": draws["kind"].astype(np.int64),
            "align": _pow2(draws["align_log"]),
            "allocator": alloc,
            "block_size": _pow2(draws["block_log"]),
            "tag": cast(prec, draws["tag"]),
        },
    }


# ---- blocked_arrays -------------------------------------------------------------------------


def blocked_draws(params):
    """The draws of a ``blocked_arrays`` case: resolution, block size, element, storage, data."""
    return (
        Draw("u_res", "int", 1, "res_max", level="case"),
        Draw("v_res", "int", 1, "res_max", level="case"),
        Draw("log_block_size", "int", 0, "log_block_max", level="case"),
        Draw("element", "int", KIND_RAW, KIND_INT, level="case"),
        Draw("storage", "int", STORAGE_ALIGNED, STORAGE_SCRATCH, level="case"),
        Draw("data_seed", "int", 0, 2**31 - 1, level="case"),
        Draw("multiple_u", "uniform", 0.0, 1.0, level="case"),
        Draw("value_exponent", "uniform", -30.0, 30.0, level="case"),
    )


def blocked_build(draws, params, prec):
    """BlockedArray cases: resolutions U{1..res_max} (a fraction ``multiple_fraction``
    rounded up to a multiple of the block, the rest left as drawn, mostly non-multiples),
    ``log_block_size`` U{0..log_block_max}, element kind (raw uint8, working float,
    structured, int64), storage (STORAGE_ALIGNED, STORAGE_ARENA, STORAGE_SCRATCH), the seed
    of the element values and ``value_scale`` (10^U[-30, 30] in the working dtype: float
    elements are uniform draws in [-1, 1) times it)."""
    u = draws["u_res"].astype(np.int64)
    v = draws["v_res"].astype(np.int64)
    b = (2 ** draws["log_block_size"]).astype(np.int64)
    mult = draws["multiple_u"] < params["multiple_fraction"]
    u = np.where(mult, -(-u // b) * b, u)
    v = np.where(mult, -(-v // b) * b, v)
    return {
        "arrays": {
            "u_res": u,
            "v_res": v,
            "log_block_size": draws["log_block_size"].astype(np.int64),
            "element": draws["element"].astype(np.int64),
            "storage": draws["storage"].astype(np.int64),
            "data_seed": draws["data_seed"].astype(np.int64),
            "value_scale": cast(prec, 10.0 ** draws["value_exponent"]),
        },
    }


#: The families this module declares (collected by harness.families.FAMILIES).
FAMILIES = (
    Family(
        "arena_sequences",
        "MemoryArena / ScratchBuffer request sequences (2^U{0..11} or U{0..2047} bytes, raw, "
        "working-float and structured allocations, resets at random points)",
        "operand",
        parameters(
            Parameter("block_log_min", 10, "smallest log2 block size (bytes)", 4, 20),
            Parameter("block_log_max", 13, "largest log2 block size (bytes)", 4, 20),
            Parameter("reset_fraction", 0.06, "probability of a reset before a request", 0.0, 1.0),
            Parameter(
                "allocator",
                "mixed",
                "which allocator replays the sequence",
                choices=("arena", "scratch", "mixed"),
            ),
        ),
        arena_draws,
        arena_build,
    ),
    Family(
        "blocked_arrays",
        "BlockedArray resolutions (mostly non-multiples of the block), log block sizes "
        "0..5, float/int/structured elements, storage from AllocAligned or an arena",
        "operand",
        parameters(
            Parameter("res_max", 70, "largest u and v resolution", 1, 4096),
            Parameter("log_block_max", 5, "largest log2 block side", 0, 10),
            Parameter(
                "multiple_fraction",
                0.2,
                "resolutions rounded up to a multiple of the block",
                0.0,
                1.0,
            ),
        ),
        blocked_draws,
        blocked_build,
    ),
)
