"""The harness's floating-point environment, kept out of a target's reach.

A target, a C library especially, may switch on flush-to-zero (FTZ) or denormals-are-zero
(DAZ), change the rounding mode or unmask a floating-point exception, and leave it so when it
returns. Every verdict of the harness would then be computed in that environment: the
oracle's float64 filter reads a subnormal float32 input as zero under DAZ (the conversion
instruction flushes it), so a triangle with subnormal coordinates becomes "degenerate" and a
missed hit on it passes unnoticed. So the environment is checked after every call into a
target (loading, building, ``intersect``, ``occluded``), and restored before the harness
computes anything more (docs/design.md section 6.5):

- the rounding mode (C99 ``fegetround``), and where the layout of ``fenv_t`` is known
  (glibc on x86-64: the x87 control word and MXCSR's control bits; glibc on AArch64: FPCR),
  the control state itself, read with ``fegetenv`` from the C library's libm through ctypes;
- an arithmetic probe: the smallest subnormal times one must stay non-zero (FTZ or DAZ make
  it 0), and 1 + 1.5 * 2^-53 and -1 - 1.5 * 2^-53 must round to nearest.

A change is restored with ``fesetenv`` to the environment captured when this module was
imported (before any target is loaded) and counted (:func:`changes`); the runner reports it
as an ``api.fp_environment`` violation of the cases whose calls changed it (:func:`collect`).
Where ``fegetenv`` is not available, a change found by the probe cannot be undone: the
harness then refuses to go on with that target (TargetUnusable).

References: ISO C99 section 7.6 (<fenv.h>); Intel 64 and IA-32 Architectures Software
Developer's Manual, vol. 1, section 10.2.3 (MXCSR: FTZ bit 15, DAZ bit 6, RC bits 13-14,
exception masks bits 7-12); Arm Architecture Reference Manual, FPCR (FZ bit 24, RMode bits
22-23).
"""

from __future__ import annotations

import contextlib
import ctypes
import ctypes.util
import platform
import sys
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field

from .errors import TargetUnusable

__all__ = [
    "Collector",
    "State",
    "changes",
    "check",
    "collect",
    "current",
    "guard",
    "last_change",
    "mark",
    "reference",
]

# fenv_t is 32 bytes on glibc x86-64 and 8 on AArch64; 64 leaves room on every platform.
_ENV_BYTES = 64
_TINY = 5e-324  # the smallest float64 subnormal
_ONE = 1.0
_HALF_ULP_AND_A_HALF = 1.5 * 2.0**-53  # 1 + this rounds up to 1 + 2^-52 only to nearest


def _libm() -> ctypes.CDLL | None:
    name = ctypes.util.find_library("m")
    try:
        lib = ctypes.CDLL(name) if name else ctypes.CDLL(None)
        lib.fegetenv.argtypes = lib.fesetenv.argtypes = [ctypes.c_void_p]
        lib.fegetround.restype = ctypes.c_int
    except (OSError, AttributeError):
        return None
    return lib


_LIBM = _libm()
_LAYOUT = (
    (sys.platform.startswith("linux"), platform.machine().lower())
    if _LIBM is not None
    else (False, "")
)


def _raw() -> bytes | None:
    if _LIBM is None:
        return None
    buf = ctypes.create_string_buffer(_ENV_BYTES)
    if _LIBM.fegetenv(buf) != 0:
        return None
    return buf.raw


def _control(raw: bytes | None) -> dict[str, int]:
    """The control state in ``raw`` where ``fenv_t``'s layout is known (status flags, which
    ordinary arithmetic sets, are left out)."""
    if raw is None:
        return {}
    linux, machine = _LAYOUT
    if linux and machine in ("x86_64", "amd64"):
        # glibc's x86-64 fenv_t: x87 control word at byte 0, MXCSR at byte 28.
        return {
            "x87_control": int.from_bytes(raw[0:2], "little"),
            "mxcsr": int.from_bytes(raw[28:32], "little") & ~0x3F,
        }
    if linux and machine in ("aarch64", "arm64"):
        return {"fpcr": int.from_bytes(raw[0:4], "little")}
    return {}


def _probe() -> tuple[bool, bool]:
    """(subnormals survive, rounding is to nearest), by arithmetic in this thread."""
    subnormal = _TINY * _ONE != 0.0
    up = (_ONE + _HALF_ULP_AND_A_HALF) - _ONE
    down = (-_ONE - _HALF_ULP_AND_A_HALF) + _ONE
    return subnormal, up == 2.0**-52 and down == -(2.0**-52)


@dataclass(frozen=True)
class State:
    """The parts of the floating-point environment the harness depends on."""

    rounding: int | None
    control: dict[str, int] = field(default_factory=dict)
    subnormals: bool = True
    nearest: bool = True

    def differences(self, ref: State) -> list[str]:
        """What differs from ``ref``, in words."""
        out = []
        if not self.subnormals:
            out.append("subnormals are flushed to zero (FTZ/DAZ)")
        if not self.nearest:
            out.append("arithmetic does not round to nearest")
        if self.rounding != ref.rounding:
            out.append(f"fegetround() is {self.rounding}, was {ref.rounding}")
        for key, value in self.control.items():
            was = ref.control.get(key)
            if value != was:
                out.append(f"{key} is {value:#06x}, was {was:#06x}{_bits(key, value, was)}")
        return out


def _bits(key: str, value: int, was: int | None) -> str:
    """Names of the control bits that changed (MXCSR and FPCR)."""
    if was is None:
        return ""
    names = {
        "mxcsr": {15: "FTZ", 6: "DAZ", 13: "RC0", 14: "RC1", 7: "IM", 8: "DM", 9: "ZM"},
        "fpcr": {24: "FZ", 22: "RMode0", 23: "RMode1", 19: "FZ16"},
    }.get(key, {})
    flipped = value ^ was
    parts = [
        f"{name} {'on' if value >> bit & 1 else 'off'}"
        for bit, name in sorted(names.items())
        if flipped >> bit & 1
    ]
    return f" ({', '.join(parts)})" if parts else ""


def current() -> State:
    """The environment now."""
    subnormals, nearest = _probe()
    rounding = _LIBM.fegetround() if _LIBM is not None else None
    return State(rounding, _control(_raw()), subnormals, nearest)


_REFERENCE_RAW = _raw()
_REFERENCE = current()


def reference() -> State:
    """The environment the harness computes in (captured when this module was imported)."""
    return _REFERENCE


@dataclass
class Collector:
    """The rows (flat case indices of one batch) whose answering calls changed the
    environment, and the first description of a change."""

    rows: set[int] = field(default_factory=set)
    first: str | None = None


_count = 0
_last: str | None = None
_collectors: list[Collector] = []


def changes() -> int:
    """How many calls changed the environment in this process so far."""
    return _count


def last_change() -> str | None:
    """The description of the latest change (None before any)."""
    return _last


def check(where: str) -> str | None:
    """Compare the environment with :func:`reference`; restore it when it changed.

    Returns None when nothing changed, else what changed (``where`` names the call).
    """
    global _count, _last
    now = current()
    if now == _REFERENCE:
        return None
    what = f"{where} changed the floating-point environment: " + "; ".join(
        now.differences(_REFERENCE) or ["its control state differs"]
    )
    if _REFERENCE_RAW is None or _LIBM.fesetenv(ctypes.create_string_buffer(_REFERENCE_RAW)):
        raise TargetUnusable(f"{what}; the harness cannot restore it on this platform")
    if current() != _REFERENCE:
        raise TargetUnusable(f"{what}; restoring it failed")
    _count += 1
    _last = what
    for col in _collectors:
        col.first = col.first or what
    return what


@contextlib.contextmanager
def guard(where: str) -> Iterator[None]:
    """Run the block, then :func:`check` (also when the block raises)."""
    try:
        yield
    finally:
        check(where)


def mark(rows: Iterable[int]) -> None:
    """Record ``rows`` as answered by a call that changed the environment."""
    for col in _collectors:
        col.rows.update(int(r) for r in rows)


@contextlib.contextmanager
def collect() -> Iterator[Collector]:
    """Collect the rows :func:`mark` records while the block runs (one property check)."""
    col = Collector()
    _collectors.append(col)
    try:
        yield col
    finally:
        _collectors.remove(col)
