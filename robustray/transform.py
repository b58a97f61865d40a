"""Affine transforms with pbrt-v3's floating-point error bounds.

pbrt-v3 ``src/core/transform.h`` and ``transform.cpp``; PBR 3e section 2.7 (transforms) and
3.9.3 (their rounding error). A :class:`Transform` holds its matrix and inverse as (4, 4)
arrays in the working dtype; every application reproduces pbrt-v3's evaluation order, since the
order is what the bounds are derived for (mmp/pbrt-v3#181: the pairwise point sums that justify
gamma(3)).
"""

from __future__ import annotations

import numpy as np

from .eft import inner_product
from .errors import InvalidArgument, PrecisionMismatch, describe
from .precision import FLOAT64, Precision, resolve_precision
from .validate import as_float_array, as_vectors

__all__ = ["Transform", "compose", "look_at", "rotate", "scale", "translate"]

_COMPOSE_VARIANTS = ("v3", "v4")


def _vec3(value, name: str, prec: Precision | None) -> tuple[np.ndarray, Precision]:
    """A (3,) vector in the working dtype; a Python sequence needs an explicit ``prec``."""
    if isinstance(value, list | tuple):
        if prec is None:
            raise InvalidArgument(
                f"{name}={describe(value)} is a Python sequence, which carries no precision; "
                "pass prec=FLOAT32 or prec=FLOAT64, or a numpy array"
            )
        try:
            value = np.asarray(value, dtype=prec.dtype)
        except (TypeError, ValueError):
            raise InvalidArgument(f"{name}={describe(value)} must be three numbers") from None
    prec = resolve_precision(prec, **{name: value})
    a = as_vectors(value, name, prec)
    if a.shape != (3,):
        raise InvalidArgument(f"{name}={describe(value)} must have shape (3,)")
    return a, prec


def _matmul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """pbrt ``Matrix4x4::Mul``: r_ij = a_i0 b_0j + a_i1 b_1j + a_i2 b_2j + a_i3 b_3j, left to
    right in the working dtype (np.matmul may use another order or an FMA)."""
    return (a[:, 0:1] * b[0:1, :] + a[:, 1:2] * b[1:2, :] + a[:, 2:3] * b[2:3, :]) + a[:, 3:4] * b[
        3:4, :
    ]


def _matmul_v4(a: np.ndarray, b: np.ndarray, prec: Precision) -> np.ndarray:
    """pbrt-v4 ``SquareMatrix<4> operator*``: each entry is
    ``InnerProduct(a_i0, b_0j, a_i1, b_1j, a_i2, b_2j, a_i3, b_3j)`` (compensated, so within
    about one rounding of the exact sum; :func:`robustray.eft.inner_product`)."""
    terms = []
    for k in range(4):
        # (4, 4) operands: inner_product takes arrays of one shape, not numpy's outer products.
        terms += [
            np.broadcast_to(a[:, k : k + 1], (4, 4)),
            np.broadcast_to(b[k : k + 1, :], (4, 4)),
        ]
    return np.asarray(inner_product(*terms, prec=prec), dtype=prec.dtype)


def _invert(m: np.ndarray, prec: Precision) -> np.ndarray:
    """pbrt-v3 ``Inverse(Matrix4x4)``: Gauss-Jordan elimination with full pivoting, in Float.

    The reciprocal of the pivot is ``1. / pivot`` with a double literal in pbrt, so it is
    computed in double and rounded to Float (an explicit float64 step). The result is itself
    inexact: ``m @ inverse`` is the identity only up to rounding, and nothing bounds that
    error (pbrt carries no error for inverses either).
    """
    minv = m.copy()
    ipiv = [0, 0, 0, 0]
    indxr = [0, 0, 0, 0]
    indxc = [0, 0, 0, 0]
    zero = prec.type(0)
    for i in range(4):
        irow = icol = 0
        big = zero
        for j in range(4):
            if ipiv[j] == 1:
                continue
            for k in range(4):
                if ipiv[k] == 0:
                    if abs(minv[j, k]) >= big:
                        big = abs(minv[j, k])
                        irow, icol = j, k
                elif ipiv[k] > 1:
                    raise InvalidArgument(f"m={describe(m)} is singular: it has no inverse")
        ipiv[icol] += 1
        if irow != icol:
            minv[[irow, icol]] = minv[[icol, irow]]
        indxr[i], indxc[i] = irow, icol
        if minv[icol, icol] == 0:
            raise InvalidArgument(f"m={describe(m)} is singular: it has no inverse")
        pivinv = prec.type(FLOAT64.type(1) / FLOAT64.type(minv[icol, icol]))
        minv[icol, icol] = prec.type(1)
        minv[icol] = minv[icol] * pivinv
        for j in range(4):
            if j != icol:
                save = minv[j, icol]
                minv[j, icol] = zero
                minv[j] = minv[j] - minv[icol] * save
    for j in range(3, -1, -1):
        if indxr[j] != indxc[j]:
            minv[:, [indxr[j], indxc[j]]] = minv[:, [indxc[j], indxr[j]]]
    return minv


def _point_error_gamma(prec: Precision) -> np.floating:
    """The gamma(n) of pbrt-v3's transformed-point bound: gamma(3), for the pairwise sums
    ``(a + b) + (c + m_i3)`` (mmp/pbrt-v3#181). Resolved at call time, so that
    ``tests/quality`` can plant a smaller one."""
    return prec.gamma(3)


def _row_error(row, abs_sum, e, g, prec: Precision):
    """The error bound of one transformed component: ``g abs_sum`` (``abs_sum`` the sum of
    the absolute rounded terms), plus ``(1 + g) (|m_i0| e_x + |m_i1| e_y + |m_i2| e_z)`` for an
    incoming error ``e`` (pbrt-v3 ``transform.h``; ``(1 + g)`` covers the rounding of the
    propagated error's own terms)."""
    if e is None:
        return g * abs_sum
    in_err = (
        np.abs(row[..., 0]) * e[:, 0]
        + np.abs(row[..., 1]) * e[:, 1]
        + np.abs(row[..., 2]) * e[:, 2]
    )
    return (g + prec.type(1)) * in_err + g * abs_sum


class Transform:
    """A 4x4 transform and its inverse, held in the working dtype.

    Build one with :func:`translate`, :func:`scale`, :func:`rotate`, :func:`look_at`, or
    ``Transform(m)`` (the inverse is then computed by pbrt's Gauss-Jordan elimination in the
    working dtype, see :func:`_invert`; it is inexact) or ``Transform(m, m_inv)``. Compose with
    ``a @ b`` or ``a * b`` (apply b first), invert with :meth:`inverse`.

    Every ``apply`` method takes (N, 3) or (3,) arrays of the transform's dtype.

    A row-wise transform holds one matrix per row, ``m`` and ``m_inv`` of shape (N, 4, 4)
    (:attr:`rows`): row k of every argument goes through matrix k, entry by entry with the
    arithmetic of a single transform, so each row's result is bit for bit that of
    ``Transform(m[k], m_inv[k])`` (how a batch of differently placed shapes is intersected
    in one call); a (3,) argument is shared by every row. Row-wise transforms do not compose.
    """

    __slots__ = ("m", "m_inv", "prec")

    def __init__(self, m, m_inv=None, *, prec: Precision | None = None):
        prec = resolve_precision(prec, m=m, m_inv=m_inv)
        m = as_float_array(m, "m", prec, allow_scalar=False)
        if m.shape[-2:] != (4, 4) or m.ndim not in (2, 3) or (m.ndim == 3 and not m.shape[0]):
            raise InvalidArgument(f"m={describe(m)} must have shape (4, 4) or (N, 4, 4), N >= 1")
        if m_inv is None:
            with np.errstate(all="ignore"):
                m_inv = _invert(m, prec) if m.ndim == 2 else np.stack([_invert(x, prec) for x in m])
        m_inv = as_float_array(m_inv, "m_inv", prec, allow_scalar=False)
        if m_inv.shape != m.shape:
            raise InvalidArgument(f"m_inv={describe(m_inv)} must have the shape of m, {m.shape}")
        self.m = np.array(m, dtype=prec.dtype)
        self.m_inv = np.array(m_inv, dtype=prec.dtype)
        self.m.flags.writeable = False
        self.m_inv.flags.writeable = False
        self.prec = prec

    @property
    def rows(self) -> int | None:
        """N for a transform of one matrix per row ((N, 4, 4): row k of every input goes
        through matrix k, with the arithmetic of a single transform), None for one matrix."""
        return self.m.shape[0] if self.m.ndim == 3 else None

    def __repr__(self) -> str:
        return f"Transform(prec={self.prec!r}, m={self.m.tolist()})"

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Transform):
            return NotImplemented
        return self.prec is other.prec and bool(
            np.array_equal(self.m, other.m) and np.array_equal(self.m_inv, other.m_inv)
        )

    __hash__ = None  # type: ignore[assignment]  # mutable-looking numpy payload; compare with ==

    # -- algebra ---------------------------------------------------------------------------

    def __matmul__(self, other: Transform) -> Transform:
        """``self @ other``: apply ``other`` first (pbrt ``operator*``)."""
        if not isinstance(other, Transform):
            return NotImplemented
        return compose(self, other, variant="v3")

    __mul__ = __matmul__

    def inverse(self) -> Transform:
        """pbrt ``Inverse(Transform)``: swaps the stored matrix and inverse (no arithmetic)."""
        return Transform(self.m_inv, self.m, prec=self.prec)

    def is_identity(self) -> bool:
        """True when the matrix (every matrix of a row-wise transform) is exactly the
        identity."""
        return bool((self.m == np.eye(4, dtype=self.prec.dtype)).all())

    # -- helpers ---------------------------------------------------------------------------

    def _rows(self, value, name: str) -> tuple[np.ndarray, bool]:
        a = as_vectors(value, name, self.prec)
        n = self.rows
        if n is None:
            return np.atleast_2d(a), a.ndim == 1
        if a.ndim == 1:
            return np.broadcast_to(a, (n, 3)), False
        if a.shape[0] != n:
            raise InvalidArgument(
                f"{name}={describe(value)} has {a.shape[0]} rows but the transform has {n} "
                "matrices; pass one row per matrix"
            )
        return a, False

    @staticmethod
    def _out(a: np.ndarray, single: bool) -> np.ndarray:
        return a[0] if single else a

    # -- points ----------------------------------------------------------------------------

    def apply_point(self, p) -> np.ndarray:
        """pbrt-v3 ``Transform::operator()(Point3)``: left-to-right sums, then the divide.

        ``xp = m00 x + m01 y + m02 z + m03``; likewise yp, zp, wp. The point is returned as is
        when ``wp == 1`` and multiplied by ``1/wp`` otherwise.

        Error bound
        -----------
        None is returned. The left-to-right sum has up to four roundings on the first term
        (gamma(4)); use :meth:`apply_point_with_error` for the gamma(3) pairwise form.
        """
        q, single = self._rows(p, "p")
        m = self.m
        with np.errstate(all="ignore"):
            x, y, z = q[:, 0], q[:, 1], q[:, 2]
            cols = [
                m[..., i, 0] * x + m[..., i, 1] * y + m[..., i, 2] * z + m[..., i, 3]
                for i in range(4)
            ]
            out = self._divide(np.stack(cols[:3], axis=1), cols[3])
        return self._out(out, single)

    def _divide(self, xyz: np.ndarray, wp: np.ndarray) -> np.ndarray:
        # pbrt: "if (wp == 1) return p; else return p / wp", and Point3 / f = p * (1 / f).
        inv = self.prec.type(1) / wp
        return np.where((wp == 1)[:, None], xyz, xyz * inv[:, None])

    def apply_point_with_error(self, p, p_error=None) -> tuple[np.ndarray, np.ndarray]:
        """pbrt-v3 ``Transform(p, &pError)`` and ``Transform(p, pErrIn, &pErrOut)``.

        The point is ``(m_i0 x + m_i1 y) + (m_i2 z + m_i3)``, a pairwise sum, then the divide
        by wp as in :meth:`apply_point`.

        Returns
        -------
        p_out : (N, 3) or (3,)
        p_error_out : same shape, the componentwise error bound below.

        Error bound
        -----------
        Without incoming error:
        ``err_i = gamma(3) (|m_i0 x| + |m_i1 y| + |m_i2 z| + |m_i3|)``.
        With incoming error e (the exact input point lies in p +- e):
        ``err_i = (1 + gamma(3)) (|m_i0| e_x + |m_i1| e_y + |m_i2| e_z)
        + gamma(3) (|m_i0 x| + |m_i1 y| + |m_i2 z| + |m_i3|)``.
        The products inside the absolute values are the computed ones. The bound is for the
        exact product of the *stored* matrix with the point, and it ignores the homogeneous
        divide: it holds for affine transforms (last row 0 0 0 1, so wp == 1), which is what
        pbrt assumes. Round to nearest, finite inputs, no overflow or underflow. Source:
        PBR 3e section 3.9.3; pbrt-v3 ``transform.h`` after commit f2f5798 (mmp/pbrt-v3#181).
        """
        q, single = self._rows(p, "p")
        e = None
        if p_error is not None:
            e, _ = self._rows(p_error, "p_error")
        m, prec = self.m, self.prec
        g = _point_error_gamma(prec)
        with np.errstate(all="ignore"):
            x, y, z = q[:, 0], q[:, 1], q[:, 2]
            vals, errs = [], []
            for i in range(4):
                a, b, c = m[..., i, 0] * x, m[..., i, 1] * y, m[..., i, 2] * z
                vals.append((a + b) + (c + m[..., i, 3]))
                if i == 3:
                    break
                abs_sum = np.abs(a) + np.abs(b) + np.abs(c) + np.abs(m[..., i, 3])
                errs.append(_row_error(m[..., i, :], abs_sum, e, g, prec))
            out = self._divide(np.stack(vals[:3], axis=1), vals[3])
            err = np.stack(errs, axis=1)
        return self._out(out, single), self._out(err, single)

    # -- vectors and normals ---------------------------------------------------------------

    def apply_vector(self, v) -> np.ndarray:
        """pbrt-v3 ``Transform::operator()(Vector3)``: ``m_i0 x + m_i1 y + m_i2 z``, left to
        right; no translation, no divide.

        Error bound
        -----------
        None returned; see :meth:`apply_vector_with_error`.
        """
        q, single = self._rows(v, "v")
        return self._out(self._vector(q), single)

    def _vector(self, q: np.ndarray) -> np.ndarray:
        m = self.m
        with np.errstate(all="ignore"):
            x, y, z = q[:, 0], q[:, 1], q[:, 2]
            return np.stack(
                [m[..., i, 0] * x + m[..., i, 1] * y + m[..., i, 2] * z for i in range(3)], axis=1
            )

    def apply_vector_with_error(self, v, v_error=None) -> tuple[np.ndarray, np.ndarray]:
        """pbrt-v3 ``Transform(v, &vError)`` and ``Transform(v, vErrIn, &vErrOut)``.

        Error bound
        -----------
        Without incoming error: ``err_i = gamma(3) (|m_i0 x| + |m_i1 y| + |m_i2 z|)``.
        With incoming error e: ``(1 + gamma(3)) (|m_i0| e_x + |m_i1| e_y + |m_i2| e_z)
        + gamma(3) (|m_i0 x| + |m_i1 y| + |m_i2 z|)``. Left-to-right sums of
        three rounded products: three roundings on the first term, hence gamma(3). Same
        assumptions as :meth:`apply_point_with_error`. Source: PBR 3e section 3.9.3.
        """
        q, single = self._rows(v, "v")
        e = None
        if v_error is not None:
            e, _ = self._rows(v_error, "v_error")
        m, prec = self.m, self.prec
        g3 = prec.gamma(3)
        out = self._vector(q)
        with np.errstate(all="ignore"):
            x, y, z = q[:, 0], q[:, 1], q[:, 2]
            errs = []
            for i in range(3):
                abs_sum = (
                    np.abs(m[..., i, 0] * x) + np.abs(m[..., i, 1] * y) + np.abs(m[..., i, 2] * z)
                )
                errs.append(_row_error(m[..., i, :], abs_sum, e, g3, prec))
            err = np.stack(errs, axis=1)
        return self._out(out, single), self._out(err, single)

    def apply_normal(self, n) -> np.ndarray:
        """pbrt ``Transform::operator()(Normal3)``: the inverse transpose,
        ``n'_i = minv_0i x + minv_1i y + minv_2i z`` (left to right); not renormalised.

        Error bound
        -----------
        None: pbrt bounds no error for normals (neither v3 nor v4).
        """
        q, single = self._rows(n, "n")
        mi = self.m_inv
        with np.errstate(all="ignore"):
            x, y, z = q[:, 0], q[:, 1], q[:, 2]
            out = np.stack(
                [mi[..., 0, i] * x + mi[..., 1, i] * y + mi[..., 2, i] * z for i in range(3)],
                axis=1,
            )
        return self._out(out, single)

    # -- rays ------------------------------------------------------------------------------

    def _advance(self, o: np.ndarray, d: np.ndarray, o_err: np.ndarray):
        """pbrt: ``if (|d|^2 > 0) { dt = Dot(Abs(d), oError) / |d|^2; o += d * dt; }``."""
        len2 = d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1] + d[:, 2] * d[:, 2]
        dt = (
            np.abs(d[:, 0]) * o_err[:, 0]
            + np.abs(d[:, 1]) * o_err[:, 1]
            + np.abs(d[:, 2]) * o_err[:, 2]
        ) / len2
        move = len2 > 0
        dt = np.where(move, dt, self.prec.type(0))
        o = np.where(move[:, None], o + d * dt[:, None], o)
        return o, dt

    def apply_ray(self, origins, directions, tmax) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """pbrt-v3 ``Transform::operator()(Ray)``: origin moved to the edge of its error box.

        ``o' = T(o)`` with its gamma(3) error (:meth:`apply_point_with_error`),
        ``d' = T(d)`` (:meth:`apply_vector`); if ``|d'|^2 > 0``,
        ``dt = (|d'| . oError) / |d'|^2``, ``o' += d' dt`` and ``tmax -= dt``.

        Returns
        -------
        origins, directions : (N, 3) or (3,); tmax : (N,) or 0-d.

        Error bound
        -----------
        Advancing by dt moves the origin past the far side of its error box along d', so a
        hit at t > 0 from the new origin is a hit at t > 0 from any point of the box, and
        tmax is reduced by the same dt. The advance itself rounds (o + d dt), which pbrt does
        not account for. Source: PBR 3e section 3.9.5; pbrt-v3 ``Transform::operator()(Ray)``
        (v4's form, fixed in 6fe4ab74 for mmp/pbrt-v4#115, is the same arithmetic with
        interval midpoints).
        """
        o, single = self._rows(origins, "origins")
        d, _ = self._rows(directions, "directions")
        tm = as_float_array(tmax, "tmax", self.prec)
        o2, o_err = self.apply_point_with_error(o)
        d2 = self._vector(d)
        with np.errstate(all="ignore"):
            o2, dt = self._advance(o2, d2, o_err)
            tm2 = tm - (dt[0] if single else dt)
        return self._out(o2, single), self._out(d2, single), tm2

    def apply_ray_with_error(self, origins, directions, o_error=None, d_error=None):
        """pbrt-v3 ``Transform(Ray, &oError, &dError)`` (and the incoming-error form).

        The origin is advanced along the direction exactly as in :meth:`apply_ray`, but tmax
        is left unchanged (pbrt's ``tMax -= dt`` is commented out there; quadric shapes use
        this form, pbrt-v3 ``src/core/transform.h``). The returned
        origin error is the one of the transformed point *before* the advance, as in pbrt.

        Returns
        -------
        origins, directions, o_error_out, d_error_out

        Error bound
        -----------
        o_error_out and d_error_out are the bounds of :meth:`apply_point_with_error` and
        :meth:`apply_vector_with_error` (with or without the incoming errors). Source: PBR 3e
        section 3.9.5; pbrt-v3 ``transform.h``.
        """
        o, single = self._rows(origins, "origins")
        d, _ = self._rows(directions, "directions")
        o2, o_err = self.apply_point_with_error(o, o_error)
        d2, d_err = self.apply_vector_with_error(d, d_error)
        with np.errstate(all="ignore"):
            o2, _ = self._advance(o2, d2, o_err)
        return (
            self._out(o2, single),
            self._out(d2, single),
            self._out(o_err, single),
            self._out(d_err, single),
        )


def compose(a: Transform, b: Transform, *, variant: str = "v3") -> Transform:
    """pbrt ``a * b`` (apply ``b`` first): ``Transform(a.m b.m, b.mInv a.mInv)``.

    ``variant="v3"`` multiplies as pbrt-v3 ``Matrix4x4::Mul`` (plain sums, left to right;
    what ``a @ b`` does); ``variant="v4"`` as pbrt-v4 ``SquareMatrix<4> operator*``, whose
    entries are compensated ``InnerProduct`` sums. Neither pbrt checks or bounds how far the
    composed inverse is from the inverse of the composed matrix: both are rounded products, so
    ``m @ m_inv`` is the identity only up to rounding, and that gap is amplified by the
    conditioning of the factors (docs/findings.md, "Ray/sphere: spawned rays re-hit randomly
    transformed spheres").

    Parameters
    ----------
    a, b : Transform
        Of the same precision (else :class:`~robustray.errors.PrecisionMismatch`).
    variant : {"v3", "v4"}

    Returns
    -------
    Transform

    Error bound
    -----------
    v3: each entry is a left-to-right sum of four rounded products, within
    ``gamma(4) sum_k |a_ik b_kj|`` of the exact entry. v4: within
    ``u |sum_k a_ik b_kj| + gamma(4)^2 sum_k |a_ik b_kj|`` (the ``InnerProduct`` bound). Both
    are bounds on the stored matrices' entries; nothing bounds ``m @ m_inv - I``. Round to
    nearest, finite inputs, no overflow or underflow. Source: pbrt-v3 ``transform.cpp``
    ``Matrix4x4::Mul`` and ``Transform::operator*``; pbrt-v4 ``util/math.h``
    ``SquareMatrix<4> operator*``, ``util/transform.cpp`` ``Transform::operator*``; PBR 4e
    section B.2.9 (InnerProduct).
    """
    if not isinstance(a, Transform) or not isinstance(b, Transform):
        raise InvalidArgument(
            f"a={describe(a)} and b={describe(b)} must both be robustray Transforms"
        )
    if variant not in _COMPOSE_VARIANTS:
        raise InvalidArgument(f"variant={variant!r} must be one of {_COMPOSE_VARIANTS}")
    if b.prec is not a.prec:
        raise PrecisionMismatch(
            f"cannot compose a {a.prec.name} transform with a {b.prec.name} one"
        )
    if a.rows is not None or b.rows is not None:
        raise InvalidArgument(
            f"a has {a.rows} and b has {b.rows} matrices; compose takes single-matrix "
            "transforms (rows None)"
        )
    prec = a.prec
    with np.errstate(all="ignore"):
        if variant == "v3":
            m, m_inv = _matmul(a.m, b.m), _matmul(b.m_inv, a.m_inv)
        else:
            m, m_inv = _matmul_v4(a.m, b.m, prec), _matmul_v4(b.m_inv, a.m_inv, prec)
    return Transform(m, m_inv, prec=prec)


# ------------------------------------------------------------------------------------------
# Constructors (pbrt-v3 transform.cpp); each builds its inverse analytically, as pbrt does.
# ------------------------------------------------------------------------------------------


def translate(delta, *, prec: Precision | None = None) -> Transform:
    """pbrt ``Translate(delta)``; the inverse translates by ``-delta`` (exact)."""
    v, prec = _vec3(delta, "delta", prec)
    m = np.eye(4, dtype=prec.dtype)
    mi = np.eye(4, dtype=prec.dtype)
    m[:3, 3] = v
    mi[:3, 3] = -v
    return Transform(m, mi, prec=prec)


def scale(factors, *, prec: Precision | None = None) -> Transform:
    """pbrt ``Scale(x, y, z)``; the inverse is ``Scale(1/x, 1/y, 1/z)`` (rounded, so
    inexact unless the factors are powers of two)."""
    v, prec = _vec3(factors, "factors", prec)
    if (v == 0).any():
        raise InvalidArgument(f"factors={v.tolist()} must be non-zero: the scale must invert")
    with np.errstate(all="ignore"):
        inv = prec.type(1) / v
    return Transform(np.diag(np.append(v, prec.type(1))), np.diag(np.append(inv, prec.type(1))))


def _normalize(v: np.ndarray, prec: Precision) -> np.ndarray:
    # pbrt-v3 Normalize: v / Length(v), and Vector / f multiplies by (1 / f).
    length = np.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
    return v * (prec.type(1) / length)


def _cross(a: np.ndarray, b: np.ndarray, prec: Precision) -> np.ndarray:
    # pbrt-v3 Cross evaluates the components in double and rounds back to Float.
    a, b = a.astype(FLOAT64.dtype), b.astype(FLOAT64.dtype)
    c = np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])
    return c.astype(prec.dtype)


def rotate(theta_degrees, axis, *, prec: Precision | None = None) -> Transform:
    """pbrt-v3 ``Rotate(theta, axis)``: rotation by ``theta`` degrees about ``axis``.

    ``a = Normalize(axis)``, ``sin``/``cos`` of ``Radians(theta) = (Pi/180) theta`` in the
    working dtype (numpy's sin/cos, which may differ from the C library's in the last bit),
    the matrix entries in pbrt's order; the inverse is the transpose (exact, but only the
    inverse of the *rounded* rotation up to rounding, since that matrix is not exactly
    orthogonal).
    """
    a, prec = _vec3(axis, "axis", prec)
    if isinstance(theta_degrees, bool) or not isinstance(
        theta_degrees, int | float | np.floating | np.integer
    ):
        raise InvalidArgument(f"theta_degrees={describe(theta_degrees)} must be a number")
    theta = prec.type(theta_degrees)
    if not np.isfinite(theta):
        raise InvalidArgument(f"theta_degrees={describe(theta_degrees)} must be finite")
    with np.errstate(all="ignore"):
        a = _normalize(a, prec)
        if not np.isfinite(a).all():
            raise InvalidArgument(f"axis={describe(axis)} must be a finite non-zero vector")
        one = prec.type(1)
        rad = (prec.type(np.pi) / prec.type(180)) * theta
        s, c = np.sin(rad), np.cos(rad)
        x, y, z = a
        m = np.eye(4, dtype=prec.dtype)
        m[0, 0] = x * x + (one - x * x) * c
        m[0, 1] = x * y * (one - c) - z * s
        m[0, 2] = x * z * (one - c) + y * s
        m[1, 0] = x * y * (one - c) + z * s
        m[1, 1] = y * y + (one - y * y) * c
        m[1, 2] = y * z * (one - c) - x * s
        m[2, 0] = x * z * (one - c) - y * s
        m[2, 1] = y * z * (one - c) + x * s
        m[2, 2] = z * z + (one - z * z) * c
    return Transform(m, m.T.copy(), prec=prec)


def look_at(pos, look, up, *, prec: Precision | None = None) -> Transform:
    """pbrt-v3 ``LookAt(pos, look, up)``: world-to-camera.

    Builds cameraToWorld (columns right, newUp, dir, pos) and returns
    ``Transform(Inverse(cameraToWorld), cameraToWorld)``: the world-to-camera matrix is
    pbrt's Gauss-Jordan inverse, computed in the working dtype and inexact. pbrt logs an error
    and returns the identity when ``up`` is parallel to the view direction; here that raises
    :class:`~robustray.errors.InvalidArgument`.
    """
    p, prec = _vec3(pos, "pos", prec)
    q, _ = _vec3(look, "look", prec)
    u, _ = _vec3(up, "up", prec)
    with np.errstate(all="ignore"):
        direction = _normalize(q - p, prec)
        up_n = _normalize(u, prec)
        c = _cross(up_n, direction, prec)
        if not (np.sqrt(c[0] * c[0] + c[1] * c[1] + c[2] * c[2]) > 0):
            raise InvalidArgument(
                f"up={u.tolist()} and look - pos={(q - p).tolist()} must be non-zero and not "
                "parallel (pbrt's LookAt has no basis then)"
            )
        right = _normalize(c, prec)
        new_up = _cross(direction, right, prec)
        cam = np.zeros((4, 4), dtype=prec.dtype)
        cam[:3, 0] = right
        cam[:3, 1] = new_up
        cam[:3, 2] = direction
        cam[:3, 3] = p
        cam[3, 3] = prec.type(1)
        world_to_camera = _invert(cam, prec)
    return Transform(world_to_camera, cam, prec=prec)
