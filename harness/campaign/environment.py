"""The environment a campaign ran in, recorded in campaign.json (docs/design.md section 7)."""

from __future__ import annotations

import importlib.metadata
import os
import platform
import sys
from typing import Any

from harness.allocator import keep_freed_memory

__all__ = ["environment"]

_PACKAGES = (
    "numpy",
    "mpmath",
    "hypothesis",
    "gmpy2",
    "embreex",
    "click",
    "tqdm",
    "jinja2",
    "matplotlib",
    "jsonschema",
)


def _cpu_model() -> str:
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass  # not Linux: fall back to what the platform module knows
    return platform.processor() or platform.machine()


def _embree_version() -> str | None:
    """Embree's own version through embreex, if embreex imports (it may not: optional)."""
    try:
        from embreex import rtcore

        # embreex exposes no version attribute; a device's repr is "Embree version:  4.4.0".
        text = repr(rtcore.EmbreeDevice())
    except Exception:  # any failure means "not available"; never fail the campaign for it
        return None
    _, sep, version = text.partition("version:")
    return version.strip() if sep else None


def environment() -> dict[str, Any]:
    """Versions of Python and the packages that shape results, the CPU and the platform, and
    the C allocator's settings (:mod:`harness.allocator`, applied here if not yet)."""
    versions: dict[str, str | None] = {}
    for name in _PACKAGES:
        try:
            versions[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            versions[name] = None
    try:
        robustray_version = importlib.metadata.version("robustray")
    except importlib.metadata.PackageNotFoundError:
        robustray_version = None
    return {
        "python": sys.version.split()[0],
        "python_implementation": platform.python_implementation(),
        "robustray": robustray_version,
        "packages": versions,
        "embree": _embree_version(),
        "cpu": _cpu_model(),
        "cpu_count": os.cpu_count(),
        "platform": platform.platform(),
        "machine": platform.machine(),
        # The malloc settings the campaign's processes run with (None: not applied here).
        "allocator": keep_freed_memory(),
    }
