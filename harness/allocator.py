"""The C allocator's settings for the harness's processes: freed memory is kept for reuse.

The checks allocate and free numpy temporaries of a hundred KiB to a few MiB thousands of
times a second. glibc's malloc serves a request above its mmap threshold with fresh pages
from the kernel, and hands the free top of its heap back to the kernel above its trim
threshold; either way the next array of that size starts on pages the kernel must fault in
one by one. The threshold starts at 128 KiB and glibc raises it as large chunks are freed,
but the heap's top is still trimmed and regrown, so a worker spends a large share of its
time in page faults. Fixing the mmap threshold at glibc's largest value (32 MiB on 64-bit
systems) and the trim threshold at 256 MiB keeps those pages in the process.

Measured (docs/benchmarks.md, "The deep preset on every applicable property"): a deep
campaign's processes took 34 million minor page faults and 135 s of system time with glibc's
defaults, 213,000 and 3 s with these settings, at the same peak resident set. The price is
memory a worker may keep after a peak, at most the trim threshold above what it holds.

Elsewhere (no glibc: macOS, Windows, musl's ``mallopt`` does nothing) the settings are not
applied and :func:`keep_freed_memory` says so. Results never depend on them: they change
where freed bytes go, not what any computation returns.
"""

from __future__ import annotations

import ctypes
import functools

__all__ = ["MMAP_THRESHOLD", "TRIM_THRESHOLD", "keep_freed_memory"]

#: Requests below this many bytes come from malloc's heap, never a fresh mapping
#: (``M_MMAP_THRESHOLD``; glibc refuses more than 32 MiB on 64-bit systems).
MMAP_THRESHOLD = 32 << 20
#: Free bytes at the heap's top that malloc keeps instead of returning (``M_TRIM_THRESHOLD``).
TRIM_THRESHOLD = 256 << 20

# glibc's <malloc.h> parameter numbers.
_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3


@functools.cache
def keep_freed_memory() -> dict[str, int] | None:
    """Apply :data:`MMAP_THRESHOLD` and :data:`TRIM_THRESHOLD` to this process's malloc, once.

    Returns the settings applied, or None where they could not be (no glibc ``mallopt``, or
    it refused them). Called at the start of every campaign worker and of the ``robustray``
    command; a process it forks inherits the settings, one it starts afresh does not.
    """
    try:
        libc = ctypes.CDLL(None)  # the symbols this process has loaded, the C library's among them
        mallopt = libc.mallopt
        libc.gnu_get_libc_version  # noqa: B018 (defined by glibc alone)
    except (OSError, TypeError, AttributeError):
        return None
    mallopt.argtypes = (ctypes.c_int, ctypes.c_int)
    mallopt.restype = ctypes.c_int
    if not (
        mallopt(_M_MMAP_THRESHOLD, MMAP_THRESHOLD) and mallopt(_M_TRIM_THRESHOLD, TRIM_THRESHOLD)
    ):
        return None
    return {"mmap_threshold": MMAP_THRESHOLD, "trim_threshold": TRIM_THRESHOLD}
