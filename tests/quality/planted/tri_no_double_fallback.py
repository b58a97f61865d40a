"""Planted bug: pbrt's double-precision recompute of zero edge functions removed (float32).

Replaces ``robustray.shapes.triangle._edge_fallback_double`` (looked up at call time by the
kernel) by the identity: a float32 edge function that rounds to zero then counts as "on the
edge" even when its exact value has a sign.
"""

import robustray.shapes.triangle as tri


def _no_fallback(e0, e1, e2, x0, y0, x1, y1, x2, y2, prec):
    return e0, e1, e2


tri._edge_fallback_double = _no_fallback
