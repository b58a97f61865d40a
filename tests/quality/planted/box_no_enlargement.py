"""Planted bug: pbrt's 1 + 2 gamma(3) far-distance factor dropped from the slab test.

Replaces ``robustray.shapes.box._enlargement`` (every variant resolves it at call time) by
the factor 1: the rounded far distance can then fall below the rounded near distance on a
ray that touches the box, and the hit is lost.
"""

import robustray.shapes.box as box


def _no_enlargement(prec):
    return prec.type(1)


box._enlargement = _no_enlargement
