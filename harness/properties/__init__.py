"""The property registry: the model (:mod:`.base`) and the catalogue modules beside it.

Catalogue modules (every module of this package except ``base``) register their properties
on import; :func:`load_catalogue` imports them all, so the runner and its workers see the
same registry.
"""

from __future__ import annotations

import importlib
import pkgutil

from .base import (
    MAX_FAILURES,
    REGISTRY,
    RUNNER_PROPERTIES,
    BatchOutcome,
    Metric,
    Property,
    TargetInfo,
    get_property,
    register,
    unregister,
)

__all__ = [
    "MAX_FAILURES",
    "REGISTRY",
    "RUNNER_PROPERTIES",
    "BatchOutcome",
    "Metric",
    "Property",
    "TargetInfo",
    "get_property",
    "load_catalogue",
    "register",
    "unregister",
]


def load_catalogue() -> dict[str, Property]:
    """Import every catalogue module of this package; return the registry."""
    for info in pkgutil.iter_modules(__path__):
        if info.name != "base" and not info.name.startswith("_"):
            importlib.import_module(f"{__name__}.{info.name}")
    return REGISTRY
