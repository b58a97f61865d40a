"""The property registry: the model (:mod:`.base`, :mod:`.outcome`, :mod:`.metric`) and the
catalogue modules beside it.

The catalogue modules (:data:`CATALOGUE`) register their properties on import;
:func:`load_catalogue` imports them all, in that order, so the runner and its workers see the
same registry in the same order. The other modules are what the catalogue is built on:

- :mod:`.base`: the model (Property) and the registry, with :mod:`.outcome` (BatchOutcome,
  Worst, Unanswered, failure signatures) and :mod:`.metric` (Metric);
- :mod:`.reference`: the base of the reference-level properties and their exact readings,
  with :mod:`.enclosure` (the enclosure checks of the EFloat and Interval properties);
- :mod:`.intersector`: the base of the intersector-level properties, with :mod:`.scenes`
  (batches flattened, targets run, the oracle asked per face) and :mod:`.tolerances`.
"""

from __future__ import annotations

import importlib

from harness.targets import TargetInfo

from . import base, metric, outcome
from .base import *  # noqa: F403 (the model's public names, listed once in each __all__)
from .base import REGISTRY, Property
from .metric import *  # noqa: F403
from .outcome import *  # noqa: F403

__all__ = [
    *base.__all__,
    *outcome.__all__,
    *metric.__all__,
    "CATALOGUE",
    "TargetInfo",
    "load_catalogue",
]


#: The modules that register properties on import, in registration order.
CATALOGUE = (
    "intersector_hits",
    "intersector_t",
    "intersector_api",
    "reference_numeric",
    "reference_arena",
    "reference_blocked",
    "reference_box",
    "reference_triangle",
    "reference_edge_sign",
    "reference_offset",
    "reference_sphere",
    "reference_transform",
)


def load_catalogue() -> dict[str, Property]:
    """Import every catalogue module of this package; return the registry."""
    for name in CATALOGUE:
        importlib.import_module(f"{__name__}.{name}")
    return REGISTRY
