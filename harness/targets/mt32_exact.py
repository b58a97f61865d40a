"""Built-in target ``mt32-exact``: float32 Moller-Trumbore without epsilons.

Only an exactly zero determinant is rejected and a hit needs ``t > 0``: the method with no
tuning constants, so its failures are the rounding errors of the method itself.
"""

from __future__ import annotations

import numpy as np

from robustray.precision import FLOAT32

from .moller_trumbore import MollerTrumbore

__all__ = ["factory", "name", "precision"]

#: The target's name (the target protocol, docs/design.md section 6).
name = "mt32-exact"
#: The precision the target declares (its answers are checked against it).
precision = "float32"


def factory(vertices: np.ndarray, faces: np.ndarray) -> MollerTrumbore:
    """An ``mt32-exact`` intersector over one scene."""
    return MollerTrumbore(vertices, faces, prec=FLOAT32, det_epsilon=0.0, t_epsilon=0.0, name=name)
