"""Built-in target ``robustray``: robustray's own mesh intersector (pbrt's watertight kernel).

A thin adapter over :class:`robustray.mesh.MeshIntersector` in float32, what pbrt renders
with; it answers t, b1, b2 in float32 and prim in int64 (NaN barycentrics on a miss).
``factory.build_batch`` implements the optional batched protocol (docs/design.md
section 6) with :class:`robustray.mesh.MeshBatchIntersector`, whose answers are the per-scene
ones bit for bit (tests/unit/targets/test_batched_protocol.py).
"""

from __future__ import annotations

import numpy as np

import robustray
from robustray.mesh import MeshBatchIntersector, MeshIntersector
from robustray.precision import FLOAT32

__all__ = ["build_batch", "factory", "name", "precision", "version_info"]

#: The target's name (the target protocol, docs/design.md section 6).
name = "robustray"
#: The precision the target declares (its answers are checked against it).
precision = "float32"


def version_info() -> dict[str, str]:
    """The robustray version whose kernel answers."""
    return {"robustray": robustray.__version__}


def factory(vertices: np.ndarray, faces: np.ndarray) -> MeshIntersector:
    """A ``robustray`` intersector over one scene (vertices (V, 3) float32, faces (F, 3))."""
    return MeshIntersector(vertices, faces, FLOAT32)


def build_batch(vertices: np.ndarray, faces: np.ndarray) -> MeshBatchIntersector:
    """S ``robustray`` scenes at once (vertices (S, V, 3) float32, shared faces (F, 3))."""
    return MeshBatchIntersector(vertices, faces, FLOAT32)


factory.build_batch = build_batch
