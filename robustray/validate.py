"""The argument checks every public kernel shares: an error names the argument, its value and
what was expected.

Public so that code judging the kernels (the harness's oracle, target adapters) rejects bad
input with the very same messages and the same precision rules: one precision per call, no
silent promotion or demotion (docs/design.md section 2).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .errors import InvalidArgument, PrecisionMismatch, describe
from .precision import Precision, precision_of, resolve_precision

__all__ = [
    "as_float_array",
    "as_vectors",
    "broadcast_rows",
    "check_mesh",
    "float_operands",
    "ray_arguments",
    "scalar_as_array",
    "target_rays",
    "widen_to",
]


def as_float_array(
    value: object,
    name: str,
    prec: Precision,
    *,
    allow_scalar: bool = True,
) -> np.ndarray:
    """``value`` as an array of ``prec``'s dtype, or a clear error.

    numpy arrays and numpy float scalars must already have the working dtype (no silent
    promotion or demotion). Python ints and floats are accepted where ``allow_scalar`` and
    are converted to the working dtype (round to nearest), since they carry no dtype of their
    own.
    """
    if isinstance(value, bool):
        raise InvalidArgument(f"{name}={value!r} is a bool; expected a {prec.name} value")
    # np.float64 subclasses Python float, so numpy types are tested first (a float64 scalar
    # must not be converted silently to float32).
    if isinstance(value, (int, float)) and not isinstance(value, np.generic):
        if not allow_scalar:
            raise InvalidArgument(
                f"{name}={describe(value)} must be a {prec.name} numpy array; "
                f"pass np.asarray({name}, np.{prec.name})"
            )
        return np.asarray(value, dtype=prec.dtype)
    if isinstance(value, np.ndarray | np.generic):
        if value.dtype.kind not in "f":
            raise PrecisionMismatch(
                f"{name}={describe(value)} has dtype {value.dtype}; robustray kernels work in "
                f"float32 or float64: pass {name}.astype(np.{prec.name})"
            )
        got = precision_of(value, name)
        if got is not prec:
            raise PrecisionMismatch(
                f"{name} has dtype {got.name} but the working precision is {prec.name}; "
                f"convert it with {name}.astype(np.{prec.name}) (no silent promotion)"
            )
        return np.asarray(value)
    raise InvalidArgument(
        f"{name}={describe(value)} must be a numpy array of {prec.name}; "
        f"pass np.asarray({name}, np.{prec.name})"
    )


def scalar_as_array(x: object) -> object:
    """A numpy scalar as a 0-d array, anything else unchanged: ``np.float64`` subclasses
    Python ``float``, and validation would take it for a dtype-less Python number."""
    return np.asarray(x) if isinstance(x, np.generic) else x


def float_operands(
    prec: Precision | None, **args: object
) -> tuple[Precision, Sequence[np.ndarray], bool]:
    """The named operands in the working precision (given, or inferred from them), broadcast
    to one shape, and whether every one was 0-d; a clear error names any that do not fit."""
    # A numpy scalar as a 0-d array, so that validation sees its dtype.
    args = {k: scalar_as_array(v) for k, v in args.items()}
    prec = resolve_precision(prec, **args)
    arrays: Sequence[np.ndarray] = [as_float_array(v, name, prec) for name, v in args.items()]
    scalar = all(a.ndim == 0 for a in arrays)
    # The documented shapes are one shape for every array, or scalars: numpy's own rules
    # would also stretch a (1,) or (2, 1) array, and silently answer for more cases than given.
    shapes = {a.shape for a in arrays if a.ndim}
    if len(shapes) > 1:
        given = ", ".join(f"{n} {a.shape}" for n, a in zip(args, arrays, strict=True))
        raise InvalidArgument(
            f"arguments do not broadcast ({given}); give arrays of one shape or scalars"
        )
    return prec, np.broadcast_arrays(*arrays), scalar


def as_vectors(value: object, name: str, prec: Precision) -> np.ndarray:
    """``value`` as an (N, 3) or (3,) array of the working dtype."""
    a = as_float_array(value, name, prec, allow_scalar=False)
    if a.ndim not in (1, 2) or a.shape[-1] != 3:
        raise InvalidArgument(
            f"{name}={describe(value)} must have shape (N, 3) or (3,): one 3-vector per row"
        )
    return a


def ray_arguments(origins, directions, tmax, prec: Precision):
    """A shape kernel's rays: origins and directions (N, 3) or (3,) (one shared by every ray),
    tmax a scalar or (N,), all of the working dtype."""
    o = as_vectors(origins, "origins", prec)
    d = as_vectors(directions, "directions", prec)
    tm = as_float_array(tmax, "tmax", prec)
    if tm.ndim > 1:
        raise InvalidArgument(f"tmax={describe(tmax)} must be a scalar or have shape (N,)")
    return o, d, tm


def widen_to(value: object, name: str, prec: Precision, who: str) -> np.ndarray:
    """``value`` as an array of ``prec``'s dtype for an intersector (``who``, for the message):
    float32 arrays are widened exactly, float64 ones refused in FLOAT32 (that would round
    them), anything else must already be of the working dtype."""
    if isinstance(value, np.ndarray) and value.dtype == np.float32:
        # float32 -> float64 is exact, so FLOAT64 runs see the very same geometry.
        return value.astype(prec.dtype)
    if isinstance(value, np.ndarray) and value.dtype == np.float64:
        if prec.dtype == np.float32:
            raise PrecisionMismatch(
                f"{name} is float64 but {who} works in float32; pass "
                f"{name}.astype(np.float32) or prec=FLOAT64"
            )
        return value
    return as_float_array(value, name, prec, allow_scalar=False)


def target_rays(origins, directions, tmax, prec: Precision, who: str):
    """The rays of the target protocol's ``intersect``/``occluded`` (docs/design.md section
    6): origins and directions (N, 3), tmax (N,), widened for ``who`` as :func:`widen_to`."""
    o = as_vectors(widen_to(origins, "origins", prec, who), "origins", prec)
    d = as_vectors(widen_to(directions, "directions", prec, who), "directions", prec)
    tm = widen_to(tmax, "tmax", prec, who)
    o, d = np.atleast_2d(o), np.atleast_2d(d)
    if o.shape != d.shape or tm.shape != (o.shape[0],):
        raise InvalidArgument(
            f"origins {o.shape}, directions {d.shape} and tmax {tm.shape} must be "
            "(N, 3), (N, 3) and (N,)"
        )
    return o, d, tm


def broadcast_rows(**arrays: np.ndarray) -> tuple[int, dict[str, np.ndarray]]:
    """Broadcast per-row arrays ((N, ...) or unbatched) to a common N.

    Returns N and the arrays reshaped so their first axis is N. An array without the row axis
    (a (3,) vector or a 0-d scalar) is shared by every row; every array with the row axis must
    have the same N (the documented shapes: a (1, 3) array is one ray, not one for all).
    """
    sizes = {}
    for name, a in arrays.items():
        if a is None:
            continue
        batched = a.ndim == 2 or (a.ndim == 1 and name.endswith("!1d"))
        if batched:
            sizes[name] = a.shape[0]
    distinct = set(sizes.values())
    if len(distinct) > 1:
        detail = ", ".join(f"{k.removesuffix('!1d')} has {v}" for k, v in sizes.items())
        raise InvalidArgument(
            f"row counts differ ({detail}); give every batched argument N rows, or a (3,) "
            "vector / scalar shared by every row"
        )
    n = distinct.pop() if distinct else 1
    out = {}
    for name, a in arrays.items():
        key = name.removesuffix("!1d")
        if a is None:
            out[key] = None
        elif name.endswith("!1d"):
            out[key] = np.broadcast_to(a, (n,))
        else:
            out[key] = np.broadcast_to(a, (n, 3))
    return n, out


def check_mesh(v: np.ndarray, vertices: object, faces: object) -> np.ndarray:
    """Check a triangle mesh: ``v`` the (V, 3) vertex array already in the working dtype
    (``vertices`` as the caller passed it, for the message), ``faces`` (F, 3) integer indices
    into it. Returns the faces as an array."""
    if v.ndim != 2 or v.shape[1] != 3:
        raise InvalidArgument(f"vertices={describe(vertices)} must have shape (V, 3)")
    fc = np.asarray(faces)
    if fc.ndim != 2 or fc.shape[1] != 3 or fc.dtype.kind not in "iu":
        raise InvalidArgument(
            f"faces={describe(faces)} must be an (F, 3) integer array of vertex indices"
        )
    if fc.size and (fc.min() < 0 or fc.max() >= v.shape[0]):
        raise InvalidArgument(
            f"faces index vertices {int(fc.min())}..{int(fc.max())} but there are "
            f"{v.shape[0]} vertices"
        )
    return fc
