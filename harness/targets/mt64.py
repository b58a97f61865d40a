"""Built-in target ``mt64``: Moller-Trumbore in float64 on the float32 inputs.

The inputs are widened exactly to float64 and every operation runs in float64; only an
exactly zero determinant is rejected and a hit needs ``t > 0``. It answers t in float64. It
shows how far 29 extra bits go (far, but not to watertightness).
"""

from __future__ import annotations

import numpy as np

from robustray.precision import FLOAT64

from .moller_trumbore import MollerTrumbore

__all__ = ["factory", "name", "precision"]

#: The target's name (the target protocol, docs/design.md section 6).
name = "mt64"
#: The precision the target declares (its answers are checked against it).
precision = "float64"


def factory(vertices: np.ndarray, faces: np.ndarray) -> MollerTrumbore:
    """An ``mt64`` intersector over one scene."""
    return MollerTrumbore(vertices, faces, prec=FLOAT64, det_epsilon=0.0, t_epsilon=0.0, name=name)
