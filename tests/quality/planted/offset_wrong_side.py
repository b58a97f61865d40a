"""Planted bug: OffsetRayOrigin pushes the origin along -n relative to w (the wrong side).

Replaces ``robustray.offset._offset`` (looked up at call time by offset_ray_origin and the
spawn functions) by pbrt's offset toward -w.
"""

import robustray.offset as off

_pbrt_offset = off._offset


def _offset_wrong_side(p, p_error, n, w, prec):
    return _pbrt_offset(p, p_error, n, -w, prec)


off._offset = _offset_wrong_side
