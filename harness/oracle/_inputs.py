"""Argument checking and broadcasting shared by the oracle's public functions.

Every oracle function takes float32 or float64 arrays (one precision per call, no silent
promotion: robustray.validate), broadcasts them over N rays, and works internally on float64
copies. Converting float32 to float64 is exact, so the float64 copies denote the same rationals
as the inputs (docs/design.md section 3.1: every finite float is an exact dyadic rational).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from robustray import InvalidArgument, Precision, resolve_precision
from robustray.errors import describe

# The library's own argument checks, so that the oracle rejects bad input with the same
# messages as the kernels it judges.
from robustray.validate import as_float_array, as_vectors

__all__ = ["Prepared", "as_float_array", "prepare"]


class Prepared:
    """Broadcast float64 copies of the inputs of one call (attributes named like the args);
    an optional scalar the caller did not give is None."""

    def __init__(self, prec: Precision, n: int, arrays: dict[str, np.ndarray | None]):
        self.prec = prec
        self.n = n
        self.arrays = arrays

    def __getitem__(self, name: str) -> Any:
        # An (N, 3) or (N,) float64 array, or None: the caller knows which of its inputs are
        # optional.
        return self.arrays[name]


def prepare(
    prec: Precision | None,
    vectors: dict[str, object],
    scalars: dict[str, object] | None = None,
) -> Prepared:
    """Validate, broadcast and widen to float64.

    ``vectors`` are (N, 3) or (3,) arrays (a (3,) vector is shared by every ray); ``scalars``
    are (N,) or 0-d arrays or Python numbers (None values are skipped and stay None).
    """
    scalars = scalars or {}
    present = {k: v for k, v in {**vectors, **scalars}.items() if v is not None}
    prec = resolve_precision(prec, **present)
    vec = {k: as_vectors(v, k, prec) for k, v in vectors.items()}
    sca: dict[str, np.ndarray | None] = {}
    for k, v in scalars.items():
        if v is None:
            sca[k] = None
            continue
        a = as_float_array(v, k, prec)
        if a.ndim > 1:
            raise InvalidArgument(
                f"{k}={describe(v)} must be a scalar or have shape (N,): one value per ray"
            )
        sca[k] = a
    # The row broadcast is the oracle's own, not robustray.validate.broadcast_rows: which
    # input rows make one case is part of what the oracle judges the kernels on.
    sizes = {k: a.shape[0] for k, a in vec.items() if a.ndim == 2}
    sizes.update({k: a.shape[0] for k, a in sca.items() if a is not None and a.ndim == 1})
    distinct = {s for s in sizes.values() if s != 1}
    if len(distinct) > 1:
        detail = ", ".join(f"{k} has {s}" for k, s in sizes.items())
        raise InvalidArgument(
            f"row counts differ ({detail}); give every batched argument the same N rows "
            "or a single shared row"
        )
    n = distinct.pop() if distinct else 1
    out: dict[str, np.ndarray | None] = {}
    for k, a in vec.items():
        out[k] = np.ascontiguousarray(np.broadcast_to(a, (n, 3)), dtype=np.float64)
    for k, x in sca.items():
        out[k] = None if x is None else np.ascontiguousarray(np.broadcast_to(x, (n,)), np.float64)
    return Prepared(prec, n, out)
