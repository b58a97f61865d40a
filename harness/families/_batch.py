"""Case batches: :class:`CaseBatch` (scenes and rays) and :class:`OperandBatch` (operands).

Both implement the batch protocol the campaign runner and the shrinker use
(docs/architecture.md, "Case batches"):

- ``n_cases``: how many cases the batch holds (S * R rays for a scene batch);
- ``take(indices)``: a batch of those cases only (flat indices ``s * R + r``; a scene batch
  becomes S' = len(indices) scenes of one ray each, geometry duplicated);
- ``to_json()`` / ``from_json()``: a JSON-safe dict in which every float is written exactly
  (``float.hex()``, with the decimal beside it for reading) and read back bit for bit;
- ``float_leaves()`` / ``with_leaves(leaves)``: the float inputs as a flat name -> array dict,
  and a new batch with some of them replaced (what a generic shrinker edits).

:func:`concat` joins one-family batches that differ only in their float inputs into one
(the shrinker judges a leaf's candidates together).
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from fractions import Fraction
from typing import Any

import numpy as np

from robustray.errors import InvalidArgument, describe
from robustray.precision import FLOAT32, FLOAT64, Precision

__all__ = [
    "STORED_DTYPES",
    "CaseBatch",
    "OperandBatch",
    "array_from_json",
    "array_to_json",
    "concat",
]

FORMAT_VERSION = 1
_PRECISIONS = {"float32": FLOAT32, "float64": FLOAT64}


def array_to_json(a: np.ndarray) -> dict[str, Any]:
    """An array as a JSON-safe dict; floats are exact (``float.hex``) with decimals beside."""
    a = np.asarray(a)
    out: dict[str, Any] = {"dtype": a.dtype.name, "shape": list(a.shape)}
    flat = a.reshape(-1)
    if a.dtype.kind == "f":
        # float32 -> Python float is exact, so float.hex() is exact for both widths.
        out["hex"] = [float(x).hex() for x in flat.tolist()]
        out["decimal"] = [repr(float(x)) for x in flat.tolist()]
    elif a.dtype.kind in "iub":
        out["values"] = [int(x) for x in flat.tolist()]
    else:
        raise InvalidArgument(f"array of dtype {a.dtype} cannot be stored in a batch")
    return out


#: The dtypes a stored array may have (what :func:`array_to_json` writes for the families).
STORED_DTYPES = (
    "float32",
    "float64",
    "bool",
    "int8",
    "int16",
    "int32",
    "int64",
    "uint8",
    "uint16",
    "uint32",
    "uint64",
)
# float.hex()'s form (and the specials): sign, integer digits, fraction digits, exponent.
_HEX = re.compile(r"^(-?)0x([0-9a-f]+)(?:\.([0-9a-f]*))?p([+-]?[0-9]+)$", re.IGNORECASE)
_SPECIAL = {"inf": math.inf, "-inf": -math.inf, "nan": math.nan, "-nan": math.nan}


def _float_error(text: object, dtype: np.dtype, where: str) -> InvalidArgument | None:
    """Why the stored hex float ``text`` is not exactly a value of ``dtype`` (None if it is).

    Stored floats are exact (docs/design.md section 2.6): a value that would round, overflow
    to inf or underflow to zero in its dtype was not written by robustray.
    """
    if not isinstance(text, str):
        return InvalidArgument(
            f"{where}={describe(text)} must be a hex float string like '0x1.8p+1'"
        )
    if text.lower() in _SPECIAL:
        return None
    m = _HEX.match(text)
    if m is None:
        return InvalidArgument(
            f"{where}={text!r} is not a hex float (float.hex() writes '0x1.8p+1')"
        )
    sign, whole, frac, exp = m.groups()
    frac = frac or ""
    exact = Fraction(int(whole + frac, 16)) * Fraction(2) ** (int(exp) - 4 * len(frac))
    try:
        x = float(exact)
    except OverflowError:
        x = math.inf
    with np.errstate(over="ignore"):
        rounded = float(dtype.type(x)) if math.isfinite(x) else x
    if rounded == exact:
        return None
    finfo = np.finfo(dtype)
    if not math.isfinite(rounded):
        why = f"overflows {dtype.name} (its largest value is {float(finfo.max).hex()})"
    elif rounded == 0:
        why = f"underflows {dtype.name} (its smallest is {float(finfo.smallest_subnormal).hex()})"
    else:
        near = (-rounded if sign else rounded).hex()
        why = f"is not a {dtype.name} value (it would round to {near})"
    return InvalidArgument(f"{where}={text!r} {why}; stored floats are exact")


def _floats_from_hex(stored: list[Any], dtype: np.dtype, where: str) -> np.ndarray:
    """The hex floats ``stored`` as an array of ``dtype``, each checked by :func:`_float_error`.

    The fast path is float.fromhex plus a round trip: a string that float.hex() writes back
    unchanged is an exact float64, and a cast that changes no value is exact in ``dtype``;
    anything else takes the exact reading, which says what is wrong.
    """
    values = np.empty(len(stored), np.float64)
    for i, h in enumerate(stored):
        try:
            x = float.fromhex(h)
            canonical = x.hex() == h or (x != x and h.lower() in _SPECIAL)
        except (TypeError, ValueError, OverflowError):
            canonical = False
        if not canonical:
            err = _float_error(h, dtype, f"{where}[{i}]")
            if err is not None:
                raise err
            x = float.fromhex(h)
        values[i] = x
    with np.errstate(over="ignore"):
        cast = values.astype(dtype)
    lost = (cast.astype(np.float64) != values) & ~np.isnan(values)
    if lost.any():
        i = int(np.flatnonzero(lost)[0])
        raise _float_error(stored[i], dtype, f"{where}[{i}]")  # type: ignore[misc]
    return cast


def array_from_json(d: Mapping[str, Any], where: str = "array") -> np.ndarray:
    """The inverse of :func:`array_to_json` (bit-exact for floats other than NaN payloads).

    Everything is checked, since a stored array may come from a file written elsewhere: the
    dtype is one of :data:`STORED_DTYPES`, the shape a list of sizes, there are as many
    values as the shape holds, integers fit the dtype, and every hex float is exactly a value
    of the dtype. InvalidArgument names the field (``where`` is the array's own name).
    """
    if not isinstance(d, Mapping):
        raise InvalidArgument(
            f"{where}={describe(d)} must be a stored array: an object with 'dtype', 'shape' "
            "and 'hex' (floats) or 'values' (integers, bools)"
        )
    name = d.get("dtype")
    if name not in STORED_DTYPES:
        raise InvalidArgument(
            f"{where}.dtype={describe(name)} is not a stored dtype; expected one of "
            f"{', '.join(STORED_DTYPES)}"
        )
    dtype = np.dtype(name)
    shape = d.get("shape")
    if not isinstance(shape, list) or not all(
        isinstance(n, int) and not isinstance(n, bool) and n >= 0 for n in shape
    ):
        raise InvalidArgument(f"{where}.shape={describe(shape)} must be a list of sizes >= 0")
    size = math.prod(shape)
    key = "hex" if dtype.kind == "f" else "values"
    stored = d.get(key)
    if not isinstance(stored, list) or len(stored) != size:
        got = f"{len(stored)} values" if isinstance(stored, list) else describe(stored)
        raise InvalidArgument(
            f"{where}.{key} holds {got}; shape {shape} and dtype {name} need a list of {size}"
        )
    if dtype.kind == "f":
        return _floats_from_hex(stored, dtype, f"{where}.hex").reshape(shape)
    info = None if dtype.kind == "b" else np.iinfo(dtype)  # type: ignore[type-var]
    lo, hi = (0, 1) if info is None else (int(info.min), int(info.max))
    for i, v in enumerate(stored):
        if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi:
            raise InvalidArgument(
                f"{where}.values[{i}]={describe(v)} must be an integer in [{lo}, {hi}] ({name})"
            )
    return (
        np.asarray(stored, dtype=np.int64 if dtype.kind == "b" else dtype)
        .astype(dtype)
        .reshape(shape)
    )


def _params_to_json(params: Mapping[str, Any]) -> dict[str, Any]:
    out = {}
    for k, v in params.items():
        if isinstance(v, float):
            out[k] = {"float": v.hex()}
        else:
            out[k] = v
    return out


def _params_from_json(d: Mapping[str, Any]) -> dict[str, Any]:
    out = {}
    for k, v in d.items():
        if isinstance(v, dict) and "float" in v:
            v = float(_floats_from_hex([v["float"]], np.dtype(np.float64), f"params.{k}.float")[0])
        out[k] = v
    return out


def _identity_to_json(batch: CaseBatch | OperandBatch) -> dict[str, Any]:
    """The record's header: format, type and what the batch is reproducible from."""
    return {
        "format_version": FORMAT_VERSION,
        "type": type(batch).__name__,
        "family": batch.family,
        "params": _params_to_json(batch.params),
        "seed": batch.seed,
        "batch_index": batch.batch_index,
        "prec": batch.prec.name,
    }


def _identity_from_json(
    d: Mapping[str, Any] | str, kind: str
) -> tuple[Mapping[str, Any], dict[str, Any]]:
    """The parsed record of a ``kind`` batch and its identity fields (constructor keywords);
    InvalidArgument names a field that is missing or of the wrong type."""
    if isinstance(d, str):
        d = json.loads(d)
    if not isinstance(d, Mapping):
        raise InvalidArgument(f"batch record={describe(d)} must be an object")
    if d.get("type") != kind:
        article = "an" if kind[0] in "AEIOU" else "a"
        raise InvalidArgument(f"type={d.get('type')!r}: expected {article} {kind!r} record")
    for key, want in (("family", str), ("params", Mapping), ("seed", int), ("batch_index", int)):
        value = d.get(key)
        if not isinstance(value, want) or isinstance(value, bool):
            raise InvalidArgument(f"{key}={describe(value)} must be a {want.__name__}")
    if d.get("prec") not in _PRECISIONS:
        raise InvalidArgument(f"prec={describe(d.get('prec'))} must be 'float32' or 'float64'")
    return d, {
        "family": d["family"],
        "params": _params_from_json(d["params"]),
        "seed": d["seed"],
        "batch_index": d["batch_index"],
        "prec": _PRECISIONS[d["prec"]],
    }


def _arrays_from_json(d: Mapping[str, Any], key: str) -> dict[str, np.ndarray]:
    """The stored arrays of the record's ``key`` ("arrays", "meta", "extras") by name."""
    group = d.get(key)
    if not isinstance(group, Mapping):
        raise InvalidArgument(f"{key}={describe(group)} must be an object of stored arrays")
    return {k: array_from_json(v, f"{key}.{k}") for k, v in group.items()}


def _levels_from_json(levels: object) -> dict[str, str]:
    """``meta_levels``: each meta or extras name -> "ray" or "scene"."""
    if not isinstance(levels, Mapping) or any(v not in ("ray", "scene") for v in levels.values()):
        raise InvalidArgument(
            f"meta_levels={describe(levels)} must map each meta/extras name to 'ray' or 'scene'"
        )
    return dict(levels)


def _checked_leaves(
    known: Mapping[str, np.ndarray], leaves: Mapping[str, np.ndarray]
) -> dict[str, np.ndarray]:
    """Copies of the replacement ``leaves``, each a known float leaf of the same shape and
    dtype (else an error naming the leaf)."""
    out = {}
    for k, v in leaves.items():
        if k not in known:
            raise InvalidArgument(
                f"leaf {k!r} is not a float leaf; expected one of {sorted(known)}"
            )
        v = np.asarray(v)
        if v.shape != known[k].shape or v.dtype != known[k].dtype:
            raise InvalidArgument(
                f"leaf {k}={describe(v)} must keep shape {known[k].shape} and dtype "
                f"{known[k].dtype}"
            )
        out[k] = v.copy()
    return out


def _check_prec(prec: object) -> Precision:
    if not isinstance(prec, Precision):
        raise InvalidArgument(f"prec={prec!r} must be robustray.FLOAT32 or FLOAT64")
    return prec


def _as_indices(indices: object, n: int) -> np.ndarray:
    idx = np.asarray(indices)
    if idx.ndim == 0:
        idx = idx.reshape(1)
    if idx.ndim != 1 or (idx.size and idx.dtype.kind not in "iu"):
        raise InvalidArgument(
            f"indices={describe(indices)} must be a 1-d sequence of integer case indices"
        )
    idx = idx.astype(np.int64)
    if idx.size and (idx.min() < 0 or idx.max() >= n):
        raise InvalidArgument(
            f"indices={describe(indices)} must lie in [0, {n}): the batch has {n} cases"
        )
    return idx


@dataclass(frozen=True, eq=False)
class CaseBatch:
    """S scenes of identical topology and R rays per scene (docs/architecture.md).

    Attributes
    ----------
    vertices : (S, V, 3) prec.dtype
    faces : (F, 3) int32, shared by the S scenes (F = 0 for sphere scenes).
    origins, directions : (S, R, 3) prec.dtype
    tmax : (S, R) prec.dtype
    must_hit : (S, R) bool
        The construction guarantees an exact crossing (interior, shared edge, surrounded
        vertex, closed mesh around the origin, sphere crossed at positive t). False means "not
        guaranteed", not "must miss".
    meta : dict name -> array
        Readable parameters (barycentrics, angle, distance, ...): float64, int or bool arrays
        of shape (S,) + trailing (scene level) or (S, R) + trailing (ray level); the level of
        each key is in ``meta_levels``.
    extras : dict name -> array
        Further geometric inputs in the working dtype that a property feeds to a kernel (the
        sphere ``radius`` (S,), spawned-ray ``w_out`` (S, R, 3), ...); levels as for meta.
        An extension of the architecture's field list: scenes that are not triangle meshes
        need it.
    """

    family: str
    params: dict[str, Any]
    seed: int
    batch_index: int
    prec: Precision
    vertices: np.ndarray
    faces: np.ndarray
    origins: np.ndarray
    directions: np.ndarray
    tmax: np.ndarray
    must_hit: np.ndarray
    meta: dict[str, np.ndarray] = field(default_factory=dict)
    extras: dict[str, np.ndarray] = field(default_factory=dict)
    meta_levels: dict[str, str] = field(default_factory=dict)

    def __post_init__(self) -> None:
        prec = _check_prec(self.prec)
        dt = prec.dtype
        s, r = self.tmax.shape if self.tmax.ndim == 2 else (None, None)
        checks = [
            ("vertices", self.vertices, dt, 3),
            ("origins", self.origins, dt, 3),
            ("directions", self.directions, dt, 3),
            ("tmax", self.tmax, dt, 2),
            ("must_hit", self.must_hit, np.dtype(bool), 2),
        ]
        for name, a, want, ndim in checks:
            if not isinstance(a, np.ndarray) or a.dtype != want or a.ndim != ndim:
                raise InvalidArgument(
                    f"{name}={describe(a)} must be a {ndim}-d {want} array (prec={prec.name})"
                )
        if self.vertices.shape[0] != s or self.vertices.shape[2] != 3:
            raise InvalidArgument(f"vertices={describe(self.vertices)} must be (S={s}, V, 3)")
        for name in ("origins", "directions"):
            if getattr(self, name).shape != (s, r, 3):
                raise InvalidArgument(
                    f"{name}={describe(getattr(self, name))} must be (S={s}, R={r}, 3)"
                )
        if self.must_hit.shape != (s, r):
            raise InvalidArgument(f"must_hit={describe(self.must_hit)} must be (S={s}, R={r})")
        f = self.faces
        if not isinstance(f, np.ndarray) or f.dtype != np.int32 or f.ndim != 2 or f.shape[1] != 3:
            raise InvalidArgument(f"faces={describe(f)} must be an (F, 3) int32 array")
        if f.size and (f.min() < 0 or f.max() >= self.vertices.shape[1]):
            raise InvalidArgument(f"faces index outside [0, V={self.vertices.shape[1]})")
        for group in (self.meta, self.extras):
            for k, a in group.items():
                level = self.meta_levels.get(k)
                if level is None:
                    level = "ray" if a.shape[:2] == (s, r) and a.ndim >= 2 else "scene"
                    self.meta_levels[k] = level
                lead = (s, r) if level == "ray" else (s,)
                if a.shape[: len(lead)] != lead:
                    raise InvalidArgument(f"meta/extras {k}={describe(a)} must start with {lead}")
        for k, a in self.extras.items():
            if a.dtype != dt:
                raise InvalidArgument(f"extras {k}={describe(a)} must have dtype {prec.name}")

    @classmethod
    def one_scene(
        cls,
        family: str,
        prec: Precision,
        vertices: np.ndarray,
        faces: np.ndarray,
        rays: tuple[np.ndarray, np.ndarray, np.ndarray],
        must_hit: np.ndarray,
    ) -> CaseBatch:
        """A hand-built batch of one scene (seed 0, batch 0, no parameters) filed under
        ``family``: ``vertices`` (V, 3), ``faces`` (F, 3) and ``rays`` = (origins (R, 3),
        directions (R, 3), tmax (R,)) with ``must_hit`` (R,), all of one scene (copied, with the
        scene axis added)."""
        origins, directions, tmax = rays
        return cls(
            family=family,
            params={},
            seed=0,
            batch_index=0,
            prec=prec,
            vertices=np.array(vertices)[None],
            faces=np.array(faces),
            origins=np.array(origins)[None],
            directions=np.array(directions)[None],
            tmax=np.array(tmax)[None],
            must_hit=np.array(must_hit, dtype=bool)[None],
        )

    @property
    def n_scenes(self) -> int:
        return int(self.tmax.shape[0])

    @property
    def rays_per_scene(self) -> int:
        return int(self.tmax.shape[1])

    @property
    def n_cases(self) -> int:
        """S * R: one case per ray."""
        return self.n_scenes * self.rays_per_scene

    def take(self, indices: object) -> CaseBatch:
        """The cases at flat indices ``s * R + r``: S' = len(indices) scenes of one ray each."""
        idx = _as_indices(indices, self.n_cases)
        s, r = np.divmod(idx, self.rays_per_scene)

        def pick(a: np.ndarray, level: str) -> np.ndarray:
            return a[s, r][:, None] if level == "ray" else a[s]

        return replace(
            self,
            vertices=self.vertices[s],
            origins=self.origins[s, r][:, None],
            directions=self.directions[s, r][:, None],
            tmax=self.tmax[s, r][:, None],
            must_hit=self.must_hit[s, r][:, None],
            meta={k: pick(a, self.meta_levels[k]) for k, a in self.meta.items()},
            extras={k: pick(a, self.meta_levels[k]) for k, a in self.extras.items()},
            meta_levels=dict(self.meta_levels),
        )

    def flat(self) -> dict[str, np.ndarray]:
        """The rays as (N, ...) arrays with N = S * R (vertices repeated per ray)."""
        n = self.n_cases
        rr = self.rays_per_scene
        return {
            "vertices": np.repeat(self.vertices, rr, axis=0),
            "origins": self.origins.reshape(n, 3),
            "directions": self.directions.reshape(n, 3),
            "tmax": self.tmax.reshape(n),
            "must_hit": self.must_hit.reshape(n),
        }

    def float_leaves(self) -> dict[str, np.ndarray]:
        """Every float input (geometry, rays, extras) by name; meta is derived, not an input."""
        leaves = {
            "vertices": self.vertices,
            "origins": self.origins,
            "directions": self.directions,
            "tmax": self.tmax,
        }
        leaves.update({f"extras.{k}": a for k, a in self.extras.items()})
        return leaves

    def with_leaves(self, leaves: Mapping[str, np.ndarray]) -> CaseBatch:
        """A new batch with the given float leaves replaced (same shapes and dtype).

        ``must_hit`` is cleared on every ray, since edited inputs no longer carry the
        construction's guarantee; properties re-decide with the oracle.
        """
        changes: dict[str, Any] = {}
        extras = dict(self.extras)
        for k, v in _checked_leaves(self.float_leaves(), leaves).items():
            if k.startswith("extras."):
                extras[k.removeprefix("extras.")] = v
            else:
                changes[k] = v
        return replace(
            self,
            **changes,
            extras=extras,
            must_hit=np.zeros_like(self.must_hit),
            meta=dict(self.meta),
            meta_levels=dict(self.meta_levels),
        )

    def to_json(self) -> dict[str, Any]:
        """A JSON-safe dict with exact floats; ``from_json`` restores it bit for bit."""
        return {
            **_identity_to_json(self),
            "arrays": {
                k: array_to_json(getattr(self, k))
                for k in ("vertices", "faces", "origins", "directions", "tmax", "must_hit")
            },
            "meta": {k: array_to_json(a) for k, a in self.meta.items()},
            "extras": {k: array_to_json(a) for k, a in self.extras.items()},
            "meta_levels": dict(self.meta_levels),
        }

    @classmethod
    def from_json(cls, d: Mapping[str, Any] | str) -> CaseBatch:
        d, identity = _identity_from_json(d, "CaseBatch")
        arrays = _arrays_from_json(d, "arrays")
        fields: dict[str, Any] = {**identity, **arrays}
        return cls(
            meta=_arrays_from_json(d, "meta"),
            extras=_arrays_from_json(d, "extras"),
            meta_levels=_levels_from_json(d.get("meta_levels")),
            **fields,
        )


@dataclass(frozen=True, eq=False)
class OperandBatch:
    """N cases of named operand arrays for reference-level numeric properties.

    ``arrays`` maps a name to an (N, ...) array: float arrays in the working dtype are
    inputs (interval ``low``/``high``/``pick``, transform ``matrix`` and ``point``, ...);
    float64 arrays of readable parameters and int/bool arrays are also allowed and are listed
    in ``readable`` so that the shrinker leaves them alone.
    """

    family: str
    params: dict[str, Any]
    seed: int
    batch_index: int
    prec: Precision
    arrays: dict[str, np.ndarray]
    readable: frozenset[str] = frozenset()

    def __post_init__(self) -> None:
        _check_prec(self.prec)
        sizes = {k: a.shape[0] if a.ndim else None for k, a in self.arrays.items()}
        if not self.arrays or len(set(sizes.values())) != 1 or None in sizes.values():
            raise InvalidArgument(f"every operand array must be (N, ...) with one N; got {sizes}")
        for k, a in self.arrays.items():
            if a.dtype.kind == "f" and k not in self.readable and a.dtype != self.prec.dtype:
                raise InvalidArgument(f"operand {k}={describe(a)} must have dtype {self.prec.name}")

    @property
    def n_cases(self) -> int:
        return int(next(iter(self.arrays.values())).shape[0])

    def take(self, indices: object) -> OperandBatch:
        idx = _as_indices(indices, self.n_cases)
        return replace(self, arrays={k: a[idx] for k, a in self.arrays.items()})

    def float_leaves(self) -> dict[str, np.ndarray]:
        return {
            k: a for k, a in self.arrays.items() if a.dtype.kind == "f" and k not in self.readable
        }

    def with_leaves(self, leaves: Mapping[str, np.ndarray]) -> OperandBatch:
        arrays = {**self.arrays, **_checked_leaves(self.float_leaves(), leaves)}
        return replace(self, arrays=arrays)

    def to_json(self) -> dict[str, Any]:
        return {
            **_identity_to_json(self),
            "arrays": {k: array_to_json(a) for k, a in self.arrays.items()},
            "readable": sorted(self.readable),
        }

    @classmethod
    def from_json(cls, d: Mapping[str, Any] | str) -> OperandBatch:
        d, identity = _identity_from_json(d, "OperandBatch")
        return cls(
            **identity,
            arrays=_arrays_from_json(d, "arrays"),
            readable=frozenset(d.get("readable", ())),
        )


def _stacked(groups: list[Mapping[str, np.ndarray]]) -> dict[str, np.ndarray]:
    return {k: np.concatenate([g[k] for g in groups]) for k in groups[0]}


def concat(batches: list[Any]) -> CaseBatch | OperandBatch | None:
    """The cases of ``batches`` in order, as one batch; None when they are not all
    :class:`CaseBatch` or all :class:`OperandBatch` of one family, precision and parameters
    with the same arrays (names, trailing shapes, dtypes, a scene batch's faces).

    Case ``i`` of the result is the same case as in its own batch: a scene batch's scenes and
    an operand batch's rows are stacked, and nothing in either is shared between cases but
    the faces, which must be equal.
    """
    if not batches:
        return None
    first = batches[0]
    same = (type(first) in (CaseBatch, OperandBatch)) and all(
        type(b) is type(first)
        and (b.family, b.prec, b.seed, b.batch_index)
        == (first.family, first.prec, first.seed, first.batch_index)
        and b.params == first.params
        for b in batches
    )
    if not same:
        return None
    if isinstance(first, OperandBatch):
        if any(b.readable != first.readable or not _alike(b.arrays, first.arrays) for b in batches):
            return None
        return replace(first, arrays=_stacked([b.arrays for b in batches]))
    if any(
        not np.array_equal(b.faces, first.faces)
        or b.meta_levels != first.meta_levels
        or b.rays_per_scene != first.rays_per_scene
        or not _alike(b.meta, first.meta)
        or not _alike(b.float_leaves(), first.float_leaves())  # the extras among them
        for b in batches
    ):
        return None
    return replace(
        first,
        vertices=np.concatenate([b.vertices for b in batches]),
        origins=np.concatenate([b.origins for b in batches]),
        directions=np.concatenate([b.directions for b in batches]),
        tmax=np.concatenate([b.tmax for b in batches]),
        must_hit=np.concatenate([b.must_hit for b in batches]),
        meta=_stacked([b.meta for b in batches]),
        extras=_stacked([b.extras for b in batches]),
        meta_levels=dict(first.meta_levels),
    )


def _alike(a: Mapping[str, np.ndarray], b: Mapping[str, np.ndarray]) -> bool:
    """The same names, dtypes and shapes after the first axis."""
    return a.keys() == b.keys() and all(
        a[k].dtype == b[k].dtype and a[k].shape[1:] == b[k].shape[1:] for k in a
    )
