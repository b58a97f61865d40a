"""harness.allocator: malloc keeps freed pages, so numpy's temporaries stop faulting them in.

The effect is shown with the kernel's count of minor page faults (not a timing): a loop that
allocates, touches and frees arrays of a few hundred KiB faults its pages in afresh on every
pass with glibc's defaults, and almost never once the settings are applied.
"""

from __future__ import annotations

import platform
import subprocess
import sys

import pytest

from harness.allocator import MMAP_THRESHOLD, TRIM_THRESHOLD, keep_freed_memory
from harness.campaign.environment import environment

GLIBC = platform.system() == "Linux" and platform.libc_ver()[0] == "glibc"

_FAULTS = """
import resource, sys
import numpy as np
if sys.argv[1] == "tuned":
    from harness.allocator import keep_freed_memory
    assert keep_freed_memory() is not None
x = np.random.default_rng(0).random(20_000)
before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
for _ in range(500):
    a = x * 2.0          # 160 KB temporaries, the size of a batch's float64 column
    b = np.frexp(a)[0]
    c = (b * 3.0).astype(np.int64)
    del a, b, c
print(resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before)
"""


def _faults(mode: str) -> int:
    out = subprocess.run(
        [sys.executable, "-c", _FAULTS, mode], capture_output=True, text=True, check=True
    )
    return int(out.stdout)


@pytest.mark.skipif(not GLIBC, reason="mallopt's thresholds are glibc's")
def test_settings_are_applied_and_recorded():
    applied = keep_freed_memory()
    assert applied == {"mmap_threshold": MMAP_THRESHOLD, "trim_threshold": TRIM_THRESHOLD}
    assert keep_freed_memory() is applied  # once per process
    assert environment()["allocator"] == applied


@pytest.mark.skipif(not GLIBC, reason="mallopt's thresholds are glibc's")
def test_freed_pages_are_reused_instead_of_faulted_in_again():
    default, tuned = _faults("default"), _faults("tuned")
    # 500 passes of three 160 KB arrays are ~58,000 pages: glibc's defaults fault most of
    # them in again; the settings reuse the first pass's pages.
    assert default > 10_000
    assert tuned < default / 20
