"""Operand families for reference-level numeric properties (intervals, gamma, transforms)."""

from __future__ import annotations

import numpy as np

from robustray.floats import next_float_down, next_float_up
from robustray.precision import Precision

from ._common import TAU, bit_signs, cast, unit
from ._spec import Draw, Family, Parameter, parameters

__all__ = [
    "ERROR_KINDS",
    "ERROR_NONE",
    "ERROR_RELATIVE_4",
    "ERROR_ULPS_1023",
    "ERROR_ULPS_1024SQ",
    "FAMILIES",
    "HUGE",
    "MAGNITUDE_CLASSES",
    "NORMAL",
    "OP_ADD",
    "OP_MUL",
    "PICK_HIGH",
    "PICK_INSIDE",
    "PICK_KINDS",
    "PICK_LOW",
    "SUBNORMAL",
    "TINY",
    "ZERO",
]

# The codes of interval_operands' readable arrays (``magnitude_class``, ``error_kind``,
# ``pick_kind``) index these names.
MAGNITUDE_CLASSES = ("normal", "huge", "tiny", "subnormal", "zero")
NORMAL, HUGE, TINY, SUBNORMAL, ZERO = range(len(MAGNITUDE_CLASSES))
ERROR_KINDS = ("none", "ulps_1023", "ulps_1024sq", "relative_4")
ERROR_NONE, ERROR_ULPS_1023, ERROR_ULPS_1024SQ, ERROR_RELATIVE_4 = range(len(ERROR_KINDS))
PICK_KINDS = ("low", "high", "inside")
PICK_LOW, PICK_HIGH, PICK_INSIDE = range(len(PICK_KINDS))
# Decimal exponent ranges of the magnitude classes: pbrt's getFloat range, huge, tiny.
_RANGES = {
    "float32": {NORMAL: (-6.0, 6.0), HUGE: (20.0, 37.0), TINY: (-37.0, -30.0)},
    "float64": {NORMAL: (-6.0, 6.0), HUGE: (200.0, 306.0), TINY: (-307.0, -300.0)},
}
P_POINT = [
    Parameter("point_min", 1e-8, "smallest |coordinate|", 1e-30, 1e30),
    Parameter("point_max", 1e8, "largest |coordinate|", 1e-30, 1e30),
]
#: The operations of ``rounding_chains`` (its ``ops`` array).
OP_ADD, OP_MUL = 0, 1


def interval_draws(params):
    a = params["arity"]
    return (
        Draw("magnitude_class", "int", 0, len(MAGNITUDE_CLASSES) - 1, level="case", shape=(a,)),
        Draw("exponent", "uniform", 0.0, 1.0, level="case", shape=(a,)),
        Draw("sign", "int", 0, 1, level="case", shape=(a,)),
        Draw("error_kind", "int", 0, len(ERROR_KINDS) - 1, level="case", shape=(a,)),
        Draw("error_u", "uniform", 0.0, 1.0, level="case", shape=(a,)),
        Draw("pick_kind", "int", 0, len(PICK_KINDS) - 1, level="case", shape=(a,)),
        Draw("pick_u", "uniform", 0.0, 1.0, level="case", shape=(a,)),
    )


def _bump(v: np.ndarray, k: np.ndarray, prec: Precision) -> np.ndarray:
    """v moved k ulps away from zero through its bit pattern (pbrt's test helper)."""
    bits = v.view(prec.uint) + k.astype(prec.uint)
    return bits.view(prec.dtype)


def interval_build(draws, params, prec):
    """Interval operands like pbrt's getFloat / getPrecise, plus harder magnitude classes.

    value: sign * 10^U over the class's range (``mix="pbrt"``: always pbrt's [-6, 6]),
    subnormals k * (smallest subnormal), or +-0. error (pbrt's four kinds): none, |bump(v,
    U{0..1023} ulps) - v|, |bump(v, U{0..1024^2-1} ulps) - v|, or U[0, 4) |v| (straddling
    zero when it exceeds |v|). The interval is pbrt's FromValueAndError: [v, v] for zero
    error, else [NextFloatDown(v - err), NextFloatUp(v + err)] in the working dtype. pick is
    low (1/3), high (1/3) or a uniform lerp rounded to the working dtype and clamped into
    [low, high] (1/3): always exactly representable and inside. An infinite endpoint pick is
    replaced by the value (an infinite "precise" value means nothing to a containment check).
    """
    ranges = _RANGES[prec.name]
    cls = draws["magnitude_class"]
    if params["mix"] == "pbrt":
        cls = np.full_like(cls, NORMAL)
    huge, tiny = cls == HUGE, cls == TINY
    lo = np.select([huge, tiny], [ranges[HUGE][0], ranges[TINY][0]], ranges[NORMAL][0])
    hi = np.select([huge, tiny], [ranges[HUGE][1], ranges[TINY][1]], ranges[NORMAL][1])
    sign = 1.0 - 2.0 * draws["sign"]
    with np.errstate(all="ignore"):
        mag = cast(prec, 10.0 ** (lo + draws["exponent"] * (hi - lo)))
        sub_bits = prec.significand_bits - 1
        k = np.floor(2.0 ** (draws["exponent"] * sub_bits)).astype(np.int64)
        smallest = np.finfo(prec.dtype).smallest_subnormal
        sub = (k.astype(prec.dtype) * smallest).astype(prec.dtype)
        mag = np.where(cls == SUBNORMAL, sub, mag)
        mag = np.where(cls == ZERO, prec.type(0), mag).astype(prec.dtype)
        value = (mag * cast(prec, sign)).astype(prec.dtype)
        kind = draws["error_kind"]
        ulps = np.where(
            kind == ERROR_ULPS_1023,
            np.floor(draws["error_u"] * 1024),
            np.floor(draws["error_u"] * 1024**2),
        ).astype(np.int64)
        bumped = _bump(np.abs(value), ulps, prec)
        ulp_err = np.abs(bumped - np.abs(value))
        rel_err = cast(prec, 4.0 * draws["error_u"]) * np.abs(value)
        err = np.select(
            [kind == ERROR_ULPS_1023, kind == ERROR_ULPS_1024SQ, kind == ERROR_RELATIVE_4],
            [ulp_err, ulp_err, rel_err],
            prec.type(0),
        ).astype(prec.dtype)
        err = np.where(np.isfinite(err), err, prec.max_value).astype(prec.dtype)
        low = np.where(err == 0, value, next_float_down(value - err)).astype(prec.dtype)
        high = np.where(err == 0, value, next_float_up(value + err)).astype(prec.dtype)
        lerp = cast(
            prec,
            low.astype(np.float64)
            + draws["pick_u"] * (high.astype(np.float64) - low.astype(np.float64)),
        )
        lerp = np.where(np.isfinite(lerp), lerp, value)
        inside = np.minimum(np.maximum(lerp, low), high)
        pk = draws["pick_kind"]
        pick = np.select([pk == PICK_LOW, pk == PICK_HIGH], [low, high], inside).astype(prec.dtype)
        pick = np.where(np.isfinite(pick), pick, value).astype(prec.dtype)
    return {
        "arrays": {
            "value": value,
            "error": err,
            "low": low,
            "high": high,
            "pick": pick,
            "magnitude_class": cls,
            "error_kind": kind,
            "pick_kind": pk,
        },
    }


def chain_draws(params):
    n = params["length_max"]
    return (
        Draw("length", "int", 1, "length_max", level="case"),
        Draw(
            "exponent",
            "uniform",
            lambda p: -p["exponent_range"],
            "exponent_range",
            level="case",
            shape=(n + 1,),
        ),
        Draw("sign", "int", 0, 1, level="case", shape=(n + 1,)),
        Draw("op", "int", OP_ADD, OP_MUL, level="case", shape=(n,)),
    )


def chain_build(draws, params, prec):
    """Random chains r = x0 op1 x1 op2 ... of ``length`` roundings (OP_ADD: +, OP_MUL: *).

    Operands are 10^U[-e, e] in the working dtype, positive for ``signs="positive"`` (then
    every sum is of like-signed terms and |fl(r) - r| <= gamma(length) |r|, PBR 3e section
    3.9.1), or of random sign for ``signs="mixed"`` (where only the bound relative to the
    chain's sum of magnitudes holds). Entries past ``length`` are unused.
    """
    x = 10.0 ** draws["exponent"]
    if params["signs"] == "mixed":
        x = x * (1.0 - 2.0 * draws["sign"])
    return {
        "arrays": {
            "operands": cast(prec, x),
            "ops": draws["op"].astype(np.int8),
            "length": draws["length"].astype(np.int64),
        }
    }


def transform_draws(params):
    return (
        Draw("scale_exponent", "uniform", -4.0, 4.0, level="case", shape=(3,)),
        Draw("translate_exponent", "uniform", -8.0, 8.0, level="case", shape=(3,)),
        Draw("translate_signs", "int", 0, 7, level="case"),
        Draw("angle", "uniform", -10.0, 10.0, level="case"),
        Draw("axis_z", "uniform", -1.0, 1.0, level="case"),
        Draw("axis_phi", "uniform", 0.0, TAU, level="case"),
        Draw("point", "log", "point_min", "point_max", level="case", shape=(3,)),
        Draw("point_signs", "int", 0, 7, level="case"),
        Draw("vector", "log", "point_min", "point_max", level="case", shape=(3,)),
        Draw("vector_signs", "int", 0, 7, level="case"),
        Draw("error_exponent", "uniform", -8.0, -5.0, level="case", shape=(3,)),
    )


def _rotation(theta_deg: np.ndarray, axis: np.ndarray) -> np.ndarray:
    """pbrt's Rotate(theta, axis) matrix (Rodrigues), float64."""
    t = np.deg2rad(theta_deg)[:, None, None]
    a = axis / np.linalg.norm(axis, axis=-1, keepdims=True)
    k = np.zeros(a.shape[:1] + (3, 3))
    k[:, 0, 1], k[:, 0, 2], k[:, 1, 2] = -a[:, 2], a[:, 1], -a[:, 0]
    k[:, 1, 0], k[:, 2, 0], k[:, 2, 1] = a[:, 2], -a[:, 1], a[:, 0]
    return np.eye(3) + np.sin(t) * k + (1 - np.cos(t)) * (k @ k)


def transform_build(draws, params, prec):
    """pbrt-v4's randomTransform: Rotate(20 U(-10, 10) deg) * Translate(+-pExp(8)) * Scale(pExp(4)).

    The 4x4 matrix is composed in float64 and rounded once to the working dtype; properties
    take the rounded matrix as the exact transform. Points and vectors have coordinates
    log-uniform in [point_min, point_max] with random signs; point_error is an incoming
    error of |p| 10^U[-8, -5] per coordinate.
    """
    n = draws["angle"].shape[0]
    m = np.zeros((n, 4, 4))
    m[:, 3, 3] = 1.0
    s = 10.0 ** draws["scale_exponent"]
    t = bit_signs(draws["translate_signs"]) * 10.0 ** draws["translate_exponent"]
    r = _rotation(20.0 * draws["angle"], unit(draws["axis_z"], draws["axis_phi"]))
    m[:, :3, :3] = r * s[:, None, :]
    m[:, :3, 3] = np.einsum("nij,nj->ni", r, t)
    p = cast(prec, bit_signs(draws["point_signs"]) * draws["point"])
    perr = cast(prec, np.abs(p.astype(np.float64)) * 10.0 ** draws["error_exponent"])
    return {
        "arrays": {
            "matrix": cast(prec, m),
            "point": p,
            "point_error": perr,
            "vector": cast(prec, bit_signs(draws["vector_signs"]) * draws["vector"]),
        }
    }


def offset_draws(params):
    return (
        Draw("point", "log", "point_min", "point_max", level="case", shape=(3,)),
        Draw("point_signs", "int", 0, 7, level="case"),
        Draw("gamma_n", "int", 1, 10, level="case"),
        Draw("error_u", "uniform", 0.0, 1.0, level="case", shape=(3,)),
        Draw("normal_z", "uniform", -1.0, 1.0, level="case"),
        Draw("normal_phi", "uniform", 0.0, TAU, level="case"),
        Draw("axis_normal", "uniform", 0.0, 1.0, level="case"),
        Draw("axis", "int", 0, 5, level="case"),
        Draw("w_z", "uniform", -1.0, 1.0, level="case"),
        Draw("w_phi", "uniform", 0.0, TAU, level="case"),
    )


def offset_build(draws, params, prec):
    """Points with conservative error boxes, normals and directions for OffsetRayOrigin.

    p: coordinates log-uniform with random signs; p_error: gamma(n) |p| U per coordinate
    (n in 1..10, the size of pbrt's shape pError terms); normal: uniform, or axis-aligned
    (+-x, +-y, +-z) for an ``axis_fraction``; w: uniform. All in the working dtype.
    """
    p = cast(prec, bit_signs(draws["point_signs"]) * draws["point"])
    g = np.array([float(prec.gamma(k)) for k in range(11)])[draws["gamma_n"]]
    perr = cast(prec, np.abs(p.astype(np.float64)) * g[:, None] * draws["error_u"])
    nrm = unit(draws["normal_z"], draws["normal_phi"])
    ax = np.eye(3)[draws["axis"] % 3] * np.where(draws["axis"] < 3, 1.0, -1.0)[:, None]
    nrm = np.where((draws["axis_normal"] < params["axis_fraction"])[:, None], ax, nrm)
    return {
        "arrays": {
            "p": p,
            "p_error": perr,
            "n": cast(prec, nrm),
            "w": cast(prec, unit(draws["w_z"], draws["w_phi"])),
        }
    }


#: The families this module declares (collected by harness.families.FAMILIES).
FAMILIES = (
    Family(
        "interval_operands",
        "interval operands like pbrt's getFloat/getPrecise: mixed signs, "
        "straddling zero, huge, tiny, subnormal, endpoint-biased exact picks",
        "operand",
        parameters(
            Parameter("arity", 2, "operands per case", 1, 4),
            Parameter(
                "mix",
                "mixed",
                "'pbrt' (10^U[-6,6] only) or 'mixed' magnitude classes",
                choices=("pbrt", "mixed"),
            ),
        ),
        interval_draws,
        interval_build,
    ),
    Family(
        "rounding_chains",
        "random chains of n sums/products for gamma(n)",
        "operand",
        parameters(
            Parameter("length_max", 16, "longest chain (roundings)", 1, 256),
            Parameter("exponent_range", 1.0, "operands are 10^U[-e, e]", 0.0, 30.0),
            Parameter("signs", "positive", "operand signs", choices=("positive", "mixed")),
        ),
        chain_draws,
        chain_build,
    ),
    Family(
        "transforms",
        "pbrt-v4 randomTransform matrices with points and vectors log-uniform 1e-8..1e8",
        "operand",
        parameters(
            P_POINT,
        ),
        transform_draws,
        transform_build,
    ),
    Family(
        "offset_points",
        "points with pError boxes, normals (some axis-aligned) and directions for OffsetRayOrigin",
        "operand",
        parameters(
            P_POINT,
            Parameter("axis_fraction", 0.2, "axis-aligned normals", 0.0, 1.0),
        ),
        offset_draws,
        offset_build,
    ),
)
