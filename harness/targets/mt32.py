"""Built-in target ``mt32``: float32 Moller-Trumbore with the usual epsilons.

As it is commonly written in renderers and tutorials: a determinant below ``DET_EPSILON`` in
magnitude is treated as parallel, and hits need ``t > T_EPSILON`` (to dodge self-hits). Both
epsilons are absolute, so they are too large for tiny scenes and too small for far ones: the
harness is expected to find exactly that.
"""

from __future__ import annotations

import numpy as np

from robustray.precision import FLOAT32

from .moller_trumbore import MollerTrumbore

__all__ = ["DET_EPSILON", "T_EPSILON", "factory", "name", "precision"]

DET_EPSILON = 1e-8
T_EPSILON = 1e-6

#: The target's name (the target protocol, docs/design.md section 6).
name = "mt32"
#: The precision the target declares (its answers are checked against it).
precision = "float32"


def factory(vertices: np.ndarray, faces: np.ndarray) -> MollerTrumbore:
    """An ``mt32`` intersector over one scene (vertices (V, 3) float32, faces (F, 3) int32)."""
    return MollerTrumbore(
        vertices, faces, prec=FLOAT32, det_epsilon=DET_EPSILON, t_epsilon=T_EPSILON, name=name
    )
