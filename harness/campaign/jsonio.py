"""JSON helpers: strict JSON out (no NaN literals), hex floats, durable and atomic writes."""

from __future__ import annotations

import contextlib
import json
import math
import os
import re
from pathlib import Path
from typing import Any

from .errors import ResultsNotWritable

__all__ = [
    "atomic_write_json",
    "decimal_view",
    "dumps",
    "fsync_dir",
    "is_hex_float",
    "strict",
]

# What float.hex() writes (and the specials), e.g. "-0x1.8000000000000p+1", "0x0.0p+0".
_HEX_FLOAT = re.compile(r"^-?(0x[0-9a-f]+(\.[0-9a-f]*)?p[+-]\d+|inf|nan)$", re.IGNORECASE)


def is_hex_float(text: object) -> bool:
    """Whether ``text`` is a float written by ``float.hex()`` (or inf / nan)."""
    return isinstance(text, str) and _HEX_FLOAT.match(text) is not None


def strict(value: Any) -> Any:
    """``value`` with non-finite floats written as strings "inf", "-inf", "nan"."""
    if isinstance(value, float) and not math.isfinite(value):
        return "nan" if math.isnan(value) else ("inf" if value > 0 else "-inf")
    if isinstance(value, dict):
        return {str(k): strict(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [strict(v) for v in value]
    return value


def decimal_view(value: Any) -> Any:
    """``value`` with every hex-float string replaced by its decimal (for reading)."""
    if is_hex_float(value):
        x = float.fromhex(value) if "x" in value.lower() else float(value)
        return strict(x)
    if isinstance(value, dict):
        return {k: decimal_view(v) for k, v in value.items()}
    if isinstance(value, list):
        return [decimal_view(v) for v in value]
    return value


def dumps(value: Any, **kw: Any) -> str:
    """Strict JSON text (never the non-standard NaN / Infinity literals)."""
    return json.dumps(strict(value), allow_nan=False, **kw)


def fsync_dir(path: Path) -> None:
    """Make a rename or a new file in ``path`` durable."""
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def atomic_write_json(path: Path, value: Any) -> None:
    """Write ``value`` to ``path`` so readers see the old file or the new one, never a torn one.

    Written to a temporary file beside it, fsynced, renamed over ``path``, directory fsynced.
    A write that fails (a full disk, a read-only directory) removes the temporary file and
    raises :class:`~.errors.ResultsNotWritable` naming ``path``.
    """
    text = dumps(value, indent=1, sort_keys=False) + "\n"
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    try:
        with open(tmp, "w", encoding="utf-8") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
        fsync_dir(path.parent)
    except OSError as exc:
        with contextlib.suppress(OSError):
            tmp.unlink(missing_ok=True)
        raise ResultsNotWritable.of(path, exc) from exc
