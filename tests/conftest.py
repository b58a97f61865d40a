"""Test-suite settings: every hypothesis test is derandomized and uses no example database,
and malloc keeps freed memory as in every campaign process (:mod:`harness.allocator`).

A failing example saved in ``.hypothesis/`` by one run would otherwise be replayed by later
runs of the same checkout but not by CI's fresh clone, so the same commit could pass in one
place and fail in the other. Set HYPOTHESIS_PROFILE to explore instead (e.g. ``dev``).
"""

import os

from hypothesis import HealthCheck, settings

from harness.allocator import keep_freed_memory

# The settings every campaign process runs with (harness.allocator): the same speed here.
keep_freed_memory()

settings.register_profile(
    "robustray-tests",
    derandomize=True,
    database=None,
    deadline=None,
    print_blob=True,
    suppress_health_check=[HealthCheck.too_slow],
)

if "HYPOTHESIS_PROFILE" in os.environ:
    from harness.profiles import load_from_env

    load_from_env()
else:
    settings.load_profile("robustray-tests")
