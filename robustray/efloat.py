"""pbrt-v3 ``EFloat`` (``src/core/efloat.h``) and ``Quadratic(EFloat...)``, vectorised.

An :class:`EFloat` holds ``v`` (the value computed in plain round-to-nearest arithmetic) and a
conservative enclosure ``[low, high]``; all three are numpy arrays (or numpy scalars) of one
dtype. pbrt-v3's EFloat is **always binary32**, even in a ``PBRT_FLOAT_AS_DOUBLE`` build
(its fields are ``float`` in pbrt-v3's ``src/core/efloat.h``); robustray also offers float64
EFloats with the same semantics, but FLOAT32 is the faithful one. The semantics follow
``src/core/efloat.h`` exactly, including C++ ``std::min``/``std::max`` NaN behaviour.
The debug-only ``vPrecise`` shadow is not reproduced: the harness checks enclosures with exact
rationals instead.
"""

from __future__ import annotations

import numpy as np

from ._enclosure import Enclosure, next_down, next_up, std_max, std_min
from .errors import InvalidArgument, PrecisionMismatch, describe
from .precision import Precision
from .validate import as_float_array, float_operands, scalar_as_array

__all__ = ["EFloat", "quadratic", "sqrt"]


class EFloat(Enclosure):
    """pbrt-v3 ``EFloat(v, err=0)``: value v and enclosure [low, high].

    If err == 0, low = high = v; otherwise low = dn(v - err), high = up(v + err) (pbrt notes
    this is over-conservative when v +- err is exact). A non-EFloat operand of ``+ - * /`` is
    promoted to an exact EFloat (pbrt's implicit ``EFloat(float)``) and the full interval
    operation runs, so ``2 * e`` widens one ulp each side. ``float(e)`` and :attr:`v` are the
    computed value, not the midpoint.

    Error bound
    -----------
    Each operation encloses {x op y : x in [lowA, highA], y in [lowB, highB]} for finite
    endpoints without overflow: endpoint operations are correctly rounded, and one ulp
    outward (dn/up) covers the half-ulp rounding error. Source: pbrt-v3 ``efloat.h``, PBR 3e
    section 3.9.4.
    """

    __slots__ = ("high", "low", "prec", "v")

    def __init__(self, v: object, err: object = 0, prec: Precision | None = None):
        prec, (v, err), _ = float_operands(prec, v=v, err=err)
        # pbrt-v3 only CHECKs low <= high in debug builds; a negative err would silently make
        # an empty enclosure here.
        if np.any(err < 0):
            raise InvalidArgument(
                f"err={describe(err)} must be >= 0: it is the half-width of the enclosure "
                "around v; pass abs(err)"
            )
        with np.errstate(all="ignore"):
            point = err == 0
            lo = np.where(point, v, next_down(v - err))
            hi = np.where(point, v, next_up(v + err))
        self.prec = prec
        self.v, self.low, self.high = v.copy()[()], lo[()], hi[()]

    @classmethod
    def _raw(cls, v, low, high, prec: Precision) -> EFloat:
        e = object.__new__(cls)
        e.prec = prec
        e.v = v[()] if isinstance(v, np.ndarray) else v
        e.low = low[()] if isinstance(low, np.ndarray) else low
        e.high = high[()] if isinstance(high, np.ndarray) else high
        return e

    def get_absolute_error(self):
        """pbrt-v3 ``GetAbsoluteError()`` = up(max(|high - v|, |v - low|)) (post-2019 form,
        commit 62b9764, pbrt-v3#167; it was high - low before)."""
        with np.errstate(all="ignore"):
            return next_up(std_max(np.abs(self.high - self.v), np.abs(self.v - self.low)))

    def element(self, index) -> EFloat:
        """The EFloat(s) at ``index`` of the field arrays."""
        return EFloat._raw(
            np.asarray(self.v)[index],
            np.asarray(self.low)[index],
            np.asarray(self.high)[index],
            self.prec,
        )

    def __float__(self) -> float:
        return float(self.v)

    # -- arithmetic ---------------------------------------------------------------------

    def _coerce(self, other: object, name: str = "other") -> EFloat:
        if isinstance(other, EFloat):
            if other.prec is not self.prec:
                raise PrecisionMismatch(
                    f"{name} is a {other.prec.name} EFloat but self is {self.prec.name}; "
                    "convert one of them (no silent promotion)"
                )
            return other
        f = as_float_array(scalar_as_array(other), name, self.prec)
        return EFloat._raw(f, f, f, self.prec)

    def __add__(self, other) -> EFloat:
        o = self._coerce(other)
        with np.errstate(all="ignore"):
            return EFloat._raw(
                self.v + o.v, next_down(self.low + o.low), next_up(self.high + o.high), self.prec
            )

    def __radd__(self, other) -> EFloat:
        return self._coerce(other) + self

    def __sub__(self, other) -> EFloat:
        o = self._coerce(other)
        with np.errstate(all="ignore"):
            return EFloat._raw(
                self.v - o.v, next_down(self.low - o.high), next_up(self.high - o.low), self.prec
            )

    def __rsub__(self, other) -> EFloat:
        return self._coerce(other) - self

    def __mul__(self, other) -> EFloat:
        o = self._coerce(other)
        with np.errstate(all="ignore"):
            p = [self.low * o.low, self.high * o.low, self.low * o.high, self.high * o.high]
            lo = next_down(std_min(std_min(p[0], p[1]), std_min(p[2], p[3])))
            hi = next_up(std_max(std_max(p[0], p[1]), std_max(p[2], p[3])))
            return EFloat._raw(self.v * o.v, lo, hi, self.prec)

    def __rmul__(self, other) -> EFloat:
        return self._coerce(other) * self

    def __truediv__(self, other) -> EFloat:
        o = self._coerce(other)
        inf = self.prec.type(np.inf)
        with np.errstate(all="ignore"):
            q = [self.low / o.low, self.high / o.low, self.low / o.high, self.high / o.high]
            lo = next_down(std_min(std_min(q[0], q[1]), std_min(q[2], q[3])))
            hi = next_up(std_max(std_max(q[0], q[1]), std_max(q[2], q[3])))
            # Strict straddle test: a divisor that only touches 0 gives IEEE inf endpoints.
            straddle = (o.low < 0) & (o.high > 0)
            lo = np.where(straddle, -inf, lo)
            hi = np.where(straddle, inf, hi)
            return EFloat._raw(self.v / o.v, lo, hi, self.prec)

    def __rtruediv__(self, other) -> EFloat:
        return self._coerce(other) / self

    def __neg__(self) -> EFloat:
        return EFloat._raw(-self.v, -self.high, -self.low, self.prec)

    def __pos__(self) -> EFloat:
        return self

    def __abs__(self) -> EFloat:
        # pbrt-v3 abs: unchanged if low >= 0; negated if high <= 0; else v = |v|,
        # [0, max(-low, high)] with no nudge.
        lo, hi, v = self.low, self.high, self.v
        nonneg = lo >= 0
        nonpos = hi <= 0
        zero = self.prec.type(0)
        new_v = np.where(nonneg, v, np.where(nonpos, -v, np.abs(v)))
        new_lo = np.where(nonneg, lo, np.where(nonpos, -hi, zero))
        new_hi = np.where(nonneg, hi, np.where(nonpos, -lo, std_max(-lo, hi)))
        return EFloat._raw(new_v, new_lo, new_hi, self.prec)

    def sqrt(self) -> EFloat:
        """pbrt-v3 ``sqrt(EFloat)``: [dn(sqrt(low)), up(sqrt(high))]; low is NaN if low < 0.

        Error bound
        -----------
        Encloses {sqrt(x) : x in [low, high]} for 0 <= low (sqrt is correctly rounded, then
        nudged one ulp). Source: pbrt-v3 ``efloat.h``.
        """
        with np.errstate(all="ignore"):
            return EFloat._raw(
                np.sqrt(self.v),
                next_down(np.sqrt(self.low)),
                next_up(np.sqrt(self.high)),
                self.prec,
            )

    def __eq__(self, other):  # pbrt operator==: compares v only
        return self.v == self._coerce(other).v

    def __bool__(self) -> bool:
        raise TypeError("an EFloat array has no truth value; compare .v or the bounds")

    def __repr__(self) -> str:
        return f"EFloat(v={self.v!r}, low={self.low!r}, high={self.high!r})"


def sqrt(e: EFloat) -> EFloat:
    """pbrt-v3 ``sqrt(EFloat)`` (see :meth:`EFloat.sqrt`).

    Error bound
    -----------
    As :meth:`EFloat.sqrt`.
    """
    if not isinstance(e, EFloat):
        raise InvalidArgument(f"e={describe(e)} must be an EFloat")
    return e.sqrt()


def _efloat(x: object, name: str) -> EFloat:
    if not isinstance(x, EFloat):
        raise InvalidArgument(f"{name}={describe(x)} must be a robustray.efloat.EFloat")
    return x


def quadratic(A: EFloat, B: EFloat, C: EFloat):
    """pbrt-v3 ``Quadratic(EFloat A, B, C, *t0, *t1)``, vectorised.

    1. discrim = B.v^2 - 4 A.v C.v in **float64** from the *values* only (pbrt's explicit
       ``double`` step; the input intervals are ignored, pbrt-v3#44); ok = not (discrim < 0).
    2. r = sqrt(discrim) in float64; rootDiscrim = EFloat(Float(r), Float(eps * r)) with eps
       the working MachineEpsilon: only the rounding from double is accounted for.
    3. q = -0.5 * (B - rootDiscrim) where B.v < 0, else -0.5 * (B + rootDiscrim), as EFloat
       operations with -0.5 promoted to an exact EFloat.
    4. t0 = q / A, t1 = C / q, swapped where t0.v > t1.v.

    Returns
    -------
    ok : bool array (numpy bool for scalars); t0, t1 : EFloat, meaningful only where ok.

    Error bound
    -----------
    For exact (point) float32 coefficients the roots are enclosed: B.v^2 and 4 A.v C.v are
    exact in double, so the double discriminant carries one rounding of relative size 2^-53,
    far below the float32 ulps added later. For coefficients with error the enclosure does not
    hold (input error ignored: pbrt-v3#44, measured in docs/findings.md, "Numeric core"). For
    float64 EFloats (robustray's extension; pbrt's is always float32) the "double" step is the
    working precision itself and its rounding error is not accounted for. Source: pbrt-v3
    ``efloat.h``, PBR 3e section 3.9.4.
    """
    A, B, C = _efloat(A, "A"), _efloat(B, "B"), _efloat(C, "C")
    prec = A.prec
    for name, x in (("B", B), ("C", C)):
        if x.prec is not prec:
            raise PrecisionMismatch(f"{name} is {x.prec.name} but A is {prec.name}")
    with np.errstate(all="ignore"):
        # The one documented float64 step (pbrt's double discriminant); cast back below.
        a64 = np.asarray(A.v, dtype=np.float64)
        b64 = np.asarray(B.v, dtype=np.float64)
        c64 = np.asarray(C.v, dtype=np.float64)
        discrim = b64 * b64 - np.float64(4.0) * a64 * c64
        ok = ~(discrim < 0)
        root = np.sqrt(discrim)
        eps64 = np.float64(prec.machine_epsilon)
        err = (eps64 * root).astype(prec.dtype)
        root_discrim = EFloat(root.astype(prec.dtype), err, prec)
        half = EFloat(prec.type(-0.5), prec=prec)
        qm = half * (B - root_discrim)
        qp = half * (B + root_discrim)
        neg = np.asarray(B.v) < 0
        q = EFloat._raw(
            np.where(neg, qm.v, qp.v),
            np.where(neg, qm.low, qp.low),
            np.where(neg, qm.high, qp.high),
            prec,
        )
        t0 = q / A
        t1 = C / q
        swap = np.asarray(t0.v) > np.asarray(t1.v)

        def pick(x, y):
            return EFloat._raw(
                np.where(swap, y.v, x.v),
                np.where(swap, y.low, x.low),
                np.where(swap, y.high, x.high),
                prec,
            )

        n0, n1 = pick(t0, t1), pick(t1, t0)
    return ok[()], n0, n1
