"""The family machinery: parameters, declarative draws, seeding, and the Family record.

A family is split into two halves so that the seeded numpy generator and the hypothesis
strategy share the same readable parameters (docs/design.md section 4):

1. ``draws``: a tuple of :class:`Draw` specs (a name, a distribution over a range, a level
   "scene", "ray" or "case", a trailing shape). :func:`draw_numpy` samples them for a whole
   batch from a PCG64 generator; :func:`draw_strategy` turns them into a hypothesis strategy
   for one case, so a failure shrinks on barycentrics, angles and distances, not on raw bits.
2. ``build(draws, params, prec)``: a deterministic, vectorised construction from the draws to
   a :class:`CaseBatch` or :class:`OperandBatch`.
"""

from __future__ import annotations

import functools
import hashlib
import json
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from robustray.errors import InvalidArgument, describe
from robustray.precision import Precision

from ._batch import CaseBatch, OperandBatch

__all__ = [
    "RAYS_PARAM",
    "Draw",
    "Family",
    "Parameter",
    "batch_rng",
    "draw_numpy",
    "draw_strategy",
    "parameters",
]


#: The parameter giving a scene family's rays per scene (R); a family without it has R = 1.
RAYS_PARAM = "rays_per_scene"


@dataclass(frozen=True)
class Parameter:
    """A family parameter: default, documented range (or choices) and meaning."""

    name: str
    default: Any
    doc: str
    lo: float | None = None
    hi: float | None = None
    choices: tuple[Any, ...] | None = None

    def check(self, family: str, value: Any) -> Any:
        where = f"{family} parameter {self.name}={describe(value)}"
        if self.choices is not None:
            if value not in self.choices:
                raise InvalidArgument(f"{where} must be one of {list(self.choices)}")
            return value
        if isinstance(self.default, bool):
            if not isinstance(value, bool):
                raise InvalidArgument(f"{where} must be a bool")
            return value
        if isinstance(self.default, int):
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
                raise InvalidArgument(f"{where} must be an int in [{self.lo}, {self.hi}]")
            value = int(value)
        else:
            if isinstance(value, bool) or not isinstance(value, (int, float, np.number)):
                raise InvalidArgument(f"{where} must be a number in [{self.lo}, {self.hi}]")
            value = float(value)
            if not math.isfinite(value):
                raise InvalidArgument(f"{where} must be finite")
        if (self.lo is not None and value < self.lo) or (self.hi is not None and value > self.hi):
            raise InvalidArgument(f"{where} must lie in [{self.lo}, {self.hi}]")
        return value

    def describe(self) -> str:
        rng = (
            f"one of {list(self.choices)}"
            if self.choices is not None
            else f"in [{self.lo}, {self.hi}]"
        )
        return f"{self.name} = {self.default!r} ({rng}): {self.doc}"


def parameters(
    *groups: Parameter | list[Parameter] | tuple[Parameter, ...],
) -> dict[str, Parameter]:
    """A family's parameters by name, from single parameters and shared groups of them.

    A name may come twice (two shared groups both hold it) only with the same meaning.
    """
    out: dict[str, Parameter] = {}
    for g in groups:
        for p in g if isinstance(g, list | tuple) else [g]:
            if p.name in out and out[p.name] != p:
                raise AssertionError(f"parameter {p.name} defined twice with different meanings")
            out[p.name] = p
    return out


Bound = float | str | Callable[[Mapping[str, Any]], float]


def _resolve(bound: Bound, params: Mapping[str, Any]) -> float:
    if callable(bound):
        return float(bound(params))
    if isinstance(bound, str):
        return float(params[bound])
    return float(bound)


@dataclass(frozen=True)
class Draw:
    """One readable random parameter of a family.

    kind "uniform": U[lo, hi]; "log": 10^U[log10 lo, log10 hi] (0 < lo <= hi); "int": an
    integer in [lo, hi]. Bounds may name a parameter or be a function of the parameters.
    level "scene" draws one value per scene, "ray" one per ray, "case" one per operand case.
    shape is a trailing shape; an entry may name an int parameter.
    """

    name: str
    kind: str
    lo: Bound
    hi: Bound
    level: str = "ray"
    shape: tuple[int | str, ...] = ()

    def bounds(self, params: Mapping[str, Any]) -> tuple[float, float]:
        lo, hi = _resolve(self.lo, params), _resolve(self.hi, params)
        if self.kind == "log" and not 0 < lo <= hi:
            raise InvalidArgument(f"draw {self.name}: log-uniform range [{lo}, {hi}] is invalid")
        if lo > hi:
            raise InvalidArgument(f"draw {self.name}: empty range [{lo}, {hi}]")
        return lo, hi

    def trailing(self, params: Mapping[str, Any]) -> tuple[int, ...]:
        return tuple(int(params[s]) if isinstance(s, str) else int(s) for s in self.shape)


def batch_rng(
    family: str, params: Mapping[str, Any], seed: int, batch_index: int
) -> np.random.Generator:
    """A PCG64 generator seeded by a stable hash of (family, params, seed, batch_index).

    The hash is BLAKE2b of a canonical JSON text (sorted keys, floats as hex), so it does not
    depend on the Python process (``hash()`` is salted) or the platform.
    """
    canon = json.dumps(
        {
            "family": family,
            "params": {k: (v.hex() if isinstance(v, float) else v) for k, v in params.items()},
            "seed": int(seed),
            "batch_index": int(batch_index),
        },
        sort_keys=True,
    )
    digest = hashlib.blake2b(canon.encode(), digest_size=16).digest()
    return np.random.Generator(np.random.PCG64(int.from_bytes(digest, "little")))


def draw_numpy(
    draws: tuple[Draw, ...],
    params: Mapping[str, Any],
    rng: np.random.Generator,
    n_scenes: int,
    rays_per_scene: int,
) -> dict[str, np.ndarray]:
    """Sample every draw for a batch: scene level (S, ...), ray level (S, R, ...)."""
    out: dict[str, np.ndarray] = {}
    for d in draws:
        lead = (n_scenes,) if d.level in ("scene", "case") else (n_scenes, rays_per_scene)
        size = lead + d.trailing(params)
        lo, hi = d.bounds(params)
        if d.kind == "uniform":
            out[d.name] = rng.uniform(lo, hi, size)
        elif d.kind == "log":
            out[d.name] = 10.0 ** rng.uniform(math.log10(lo), math.log10(hi), size)
        elif d.kind == "int":
            out[d.name] = rng.integers(int(lo), int(hi), size, endpoint=True)
        else:
            raise InvalidArgument(f"draw {d.name}: unknown kind {d.kind!r}")
    return out


def _from_log10(e: float, lo: float, hi: float) -> float:
    # A log-uniform draw's value, clamped into [lo, hi] against the rounding of 10**e.
    return min(max(10.0**e, lo), hi)


def _as_shaped(v: list[Any], shape: tuple[int, ...], dtype: type) -> np.ndarray:
    return np.asarray(v, dtype=dtype).reshape(shape)


def draw_strategy(draws: tuple[Draw, ...], params: Mapping[str, Any]):
    """A hypothesis strategy for one case's draws (S = R = 1, or N = 1 for operands).

    Log-uniform draws are drawn as their base-10 exponent, so they shrink toward the
    readable end of the range rather than toward the smallest float.
    """
    from hypothesis import strategies as st

    parts = {}
    for d in draws:
        lo, hi = d.bounds(params)
        if d.kind == "uniform":
            elem = st.floats(lo, hi, allow_nan=False, allow_infinity=False)
        elif d.kind == "log":
            elem = st.floats(math.log10(lo), math.log10(hi), allow_nan=False).map(
                functools.partial(_from_log10, lo=lo, hi=hi)
            )
        else:
            elem = st.integers(int(lo), int(hi))
        trailing = d.trailing(params)
        count = math.prod(trailing)
        lead = (1,) if d.level in ("scene", "case") else (1, 1)
        dtype = np.int64 if d.kind == "int" else np.float64
        parts[d.name] = st.lists(elem, min_size=count, max_size=count).map(
            functools.partial(_as_shaped, shape=lead + trailing, dtype=dtype)
        )
    return st.fixed_dictionaries(parts)


Builder = Callable[[dict[str, np.ndarray], dict[str, Any], Precision], Any]

#: Cases per build call in :meth:`Family.generate` (see :func:`build_in_chunks`).
CHUNK_CASES = 16384


def build_in_chunks(
    build: Builder,
    draws: dict[str, np.ndarray],
    params: dict[str, Any],
    prec: Precision,
    n_lead: int,
    per_lead: int,
    chunk_cases: int | None = None,
):
    """``build(draws, params, prec)``, run on consecutive slices of the leading axis.

    Every draw has the scene (or operand case) as its leading axis, and every builder
    computes each output row from that row's draws only (elementwise IEEE operations and
    per-row reductions, which give the same bits whatever the batch size), so building
    slices of ``chunk_cases`` cases and concatenating the parts is the same batch, byte for
    byte (tests/unit/test_families.py checks it for every family). The draws are still
    sampled for the whole batch at once, so the random stream is unchanged. The point is
    speed: a slice's temporaries stay in the CPU caches and are recycled by the allocator
    instead of being fresh pages (measured 2x on ``random`` at 10^6 cases, bench/families.py).
    ``faces`` is shared by all scenes and taken from the first slice.
    """
    step = max(1, (CHUNK_CASES if chunk_cases is None else chunk_cases) // max(1, per_lead))
    if n_lead <= step:
        return build(draws, params, prec)
    # Each slice is copied into the whole batch's arrays as soon as it is built, while it is
    # still in the caches; its memory is then recycled for the next slice, rather than every
    # slice staying alive (fresh pages) until one concatenation at the end.
    out = None
    for a in range(0, n_lead, step):
        piece = build({k: v[a : a + step] for k, v in draws.items()}, params, prec)
        if out is None:
            out = _alloc(piece, n_lead)
        _put(out, piece, a, min(step, n_lead - a))
    return out


def _alloc(first, n_lead: int):
    """Empty arrays for the whole batch, shaped like the first slice's (``faces`` itself)."""
    if isinstance(first, dict):
        return {k: first[k] if k == "faces" else _alloc(v, n_lead) for k, v in first.items()}
    return np.empty((n_lead, *first.shape[1:]), first.dtype)


def _put(out, piece, a: int, rows: int) -> None:
    """Copy a slice's arrays into rows a .. a + rows of the batch (what concatenation gives).

    Every slice must have the first slice's keys, and every array must lead with its rows and
    match the first slice's dtype and trailing shape (the builders' contract); anything else
    would not concatenate to the same bytes (or leave rows unset), so it is an error.
    """
    if piece.keys() != out.keys():
        raise AssertionError(f"slice keys {sorted(piece)}, expected {sorted(out)}")
    for k, v in piece.items():
        if k == "faces":
            continue
        if isinstance(v, dict):
            _put(out[k], v, a, rows)
            continue
        dst = out[k]
        want = (rows, *dst.shape[1:])
        if v.dtype != dst.dtype or v.shape != want:
            raise AssertionError(f"slice {k}: {v.dtype}{v.shape}, expected {dst.dtype}{want}")
        dst[a : a + rows] = v


@dataclass(frozen=True)
class Family:
    """A case family: readable draws, a deterministic build, and its documented parameters.

    ``generate(params, seed, batch_index, n_cases, prec)`` returns a batch reproducible from
    its arguments. For scene families ``n_cases`` is rounded up to a whole number of scenes
    (a multiple of ``rays_per_scene``). ``strategy(params, prec)`` is the hypothesis strategy
    for a single-case batch over the same draws.
    """

    name: str
    description: str
    kind: str  # "scene" | "operand"
    parameters: dict[str, Parameter]
    draws: Callable[[Mapping[str, Any]], tuple[Draw, ...]]
    build: Builder
    tags: tuple[str, ...] = field(default=())
    # Relative build cost of one case (1 for a one-triangle scene), from the parameters:
    # generate() builds CHUNK_CASES / weight cases at a time, so that a slice's temporaries
    # still fit the caches when a case carries more geometry (a fan of k triangles).
    chunk_weight: Callable[[Mapping[str, Any]], float] | None = None

    def resolve(self, params: Mapping[str, Any] | None) -> dict[str, Any]:
        """The full parameter dict: defaults, overridden and checked."""
        params = dict(params or {})
        unknown = set(params) - set(self.parameters)
        if unknown:
            raise InvalidArgument(
                f"family {self.name!r} has no parameter(s) {sorted(unknown)}; "
                f"it has {sorted(self.parameters)}"
            )
        out = {}
        for name, p in self.parameters.items():
            out[name] = p.check(self.name, params.get(name, p.default))
        return out

    @property
    def rays_param(self) -> str | None:
        """:data:`RAYS_PARAM` where the family declares it, else None (R = 1)."""
        return RAYS_PARAM if RAYS_PARAM in self.parameters else None

    def rays_per_scene(self, params: Mapping[str, Any]) -> int:
        return int(params[self.rays_param]) if self.rays_param else 1

    def generate(
        self,
        params: Mapping[str, Any] | None,
        seed: int,
        batch_index: int,
        n_cases: int,
        prec: Precision,
    ):
        if not isinstance(prec, Precision):
            raise InvalidArgument(f"prec={prec!r} must be robustray.FLOAT32 or FLOAT64")
        for name, v in (("seed", seed), ("batch_index", batch_index), ("n_cases", n_cases)):
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 0:
                raise InvalidArgument(f"{name}={describe(v)} must be a non-negative int")
        if n_cases < 1:
            raise InvalidArgument(f"n_cases={n_cases} must be at least 1")
        full = self.resolve(params)
        rng = batch_rng(self.name, full, int(seed), int(batch_index))
        r = self.rays_per_scene(full)
        s = -(-int(n_cases) // r)
        draws = draw_numpy(self.draws(full), full, rng, s, r)
        chunk = None
        if self.chunk_weight is not None:
            chunk = max(1, int(CHUNK_CASES / self.chunk_weight(full)))
        parts = build_in_chunks(self.build, draws, full, prec, s, r, chunk)
        return self._finish(parts, full, int(seed), int(batch_index), prec)

    def build_from_draws(self, draws, params, prec, seed=0, batch_index=0):
        """The batch built from explicit draws (what :meth:`strategy` uses)."""
        full = self.resolve(params)
        return self._finish(self.build(draws, full, prec), full, seed, batch_index, prec)

    def _finish(self, parts, params, seed, batch_index, prec):
        batch = CaseBatch if self.kind == "scene" else OperandBatch
        return batch(
            family=self.name, params=params, seed=seed, batch_index=batch_index, prec=prec, **parts
        )

    def strategy(self, params: Mapping[str, Any] | None = None, prec: Precision | None = None):
        """A hypothesis strategy of single-case batches of this family."""
        from robustray.precision import FLOAT32

        prec = FLOAT32 if prec is None else prec
        full = self.resolve(params)
        draws = self.draws(full)
        return draw_strategy(draws, full).map(
            lambda d: self._finish(self.build(d, full, prec), full, 0, 0, prec)
        )
