"""Exact must-hit certificates: does a ray cross a surface, so that a watertight intersector
has to report a hit?

A ray that meets a triangle at a point of its open interior must be reported by every
intersector. A ray through an edge or a vertex need not hit any one triangle (a triangle may
own its boundary or not), but when the triangles around that point cover a neighbourhood of
it in the projection along the ray, every ray close to the given one meets one of their
interiors: an intersector that decides shared edges consistently (pbrt's watertight test,
Woop, Benthin and Wald, JCGT 2(1), 2013) cannot miss them all. A ray that only touches the
surface (a fold, a boundary, a face seen edge-on) may be missed. :func:`crossing` decides,
exactly, which of four certificates holds for each ray of a small scene:

``INTERIOR``
    The ray meets the open interior of a non-degenerate face at exact ``0 < t <= tmax``
    (:func:`~harness.oracle.triangle.ray_triangle`'s ``"interior"`` kind with ``in_range``).
``EDGE``
    The ray's line meets the relative interior of an edge (two distinct vertex positions) at
    exact ``0 < t <= tmax``, and two faces on that edge have their third vertices strictly on
    opposite sides of the plane through the edge and ``d``: ``d . ((b - a) x (c - a))`` has
    opposite nonzero signs for their apexes ``c`` (so both faces are non-degenerate and
    neither contains ``d``). Their projections along ``d`` are then two triangles on opposite
    sides of the projected edge, which together cover a neighbourhood of the crossing point.
``VERTEX``
    The ray passes exactly through a vertex position ``V`` at exact ``0 < t <= tmax``, and
    the faces having a corner at ``V`` form a closed, consistently oriented fan (every spoke
    ``V -> W`` of one face is ``W -> V`` of exactly one other face), all are non-degenerate,
    all normals have the same strict sign of ``d . n``, and the projected fan winds exactly
    +-1 around the ray. The projection then covers a neighbourhood of ``V`` exactly once.
    A fan that winds 0 is a fold the ray only touches; windings of 2 or more (a fan that
    wraps twice) are refused as well.
``INSIDE_MESH``
    ``tmax`` is +inf, the faces form a closed mesh (every undirected edge between distinct
    vertex positions belongs to exactly two face sides, and no face repeats a position),
    consistently oriented (the two uses of an edge run in opposite directions), the origin
    lies on no non-degenerate face, and its exact winding number is nonzero. Every ray from
    the origin then meets a non-degenerate face that is not parallel to it at some t > 0:
    the winding number is constant near the origin and 0 far away, and if the ray met only
    faces parallel to it (or none), a small generic sideways shift of the ray would meet no
    face at all while starting at a point of nonzero winding, a contradiction. With
    ``parity=True`` a closed mesh that is not consistently oriented is certified by an odd
    number of crossings instead (a mod-2 cycle: the same argument with parity in place of
    the winding number).

Vertex positions, not indices, define the topology: vertices with equal coordinates are the
same point (a uv sphere's seam and poles are exact copies), and a face is incident to an edge
or a vertex through its positions.

Exactness
---------
Every decision is a sign of a polynomial in the input coordinates, evaluated by the float64
filter of :mod:`harness.oracle.filters` (a rigorous running error bound; a sign is used only
where ``|v| > e (1 + 2^-45)`` or the bound is 0) and otherwise with exact integers (one
power-of-two scale per row, :func:`~harness.oracle.exact.scaled_ints`; the polynomials are
homogeneous, so the scale changes no sign). The comparison ``t <= tmax`` is made in exact
rationals. The winding numbers use a symbolic perturbation in the sense of Edelsbrunner and
Mucke, "Simulation of Simplicity", ACM TOG 9(1), 1990: the direction
``r = R + eps e_x + eps^2 e_y + eps^3 e_z`` for a fixed integer vector ``R`` and an
infinitesimal ``eps > 0``, so that ``r . x`` has the sign ``lexsign(x)`` of the first nonzero
entry of ``(R . x, x_x, x_y, x_z)`` (``R`` makes the first entry nonzero for nearly every
``x``, so the filter rarely meets the exact zeros it cannot certify):

- the mesh winding number counts the crossings of the ray ``o + t r``. With
  ``A_i = p_i - o``, ``c_i = A_(i+1) x A_(i+2)`` and ``n = (p1 - p0) x (p2 - p0)``, the ray
  crosses a face at an interior point at t > 0 iff ``A_0 . c_0`` and every ``lexsign(c_i)``
  have the sign ``lexsign(n)``, and the crossing counts ``lexsign(n)``. ``c_i = 0`` implies
  ``A_0 . c_0 = 0`` (the origin is on the line of an edge, hence in the face's plane), so
  the perturbed ray meets no edge and no vertex and lies in no face's plane: it is generic,
  and the count is the winding number.
- the fan winding number is the signed number of projected faces that contain the direction
  ``r`` seen from the vertex: with ``a = A - V`` and ``b = B - V`` for a face ``(V, A, B)``
  and ``sigma = sign(d . (a x b))``, the face covers ``r`` iff ``d . (a x r)`` and
  ``d . (r x b)`` both have the sign ``sigma``, i.e. ``lexsign(d x a) = sigma`` and
  ``lexsign(d x b) = -sigma`` (``d . (a x r) = r . (d x a)``); it counts ``sigma``. When the
  projected link (the segments ``A' B'``) is a cycle that avoids ``V'``, this is the degree
  of the projection near ``V'``, i.e. the link's winding number, independent of ``r``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from gmpy2 import mpq

from robustray import FLOAT64, InvalidArgument, Precision
from robustray.eft import two_prod, two_sum
from robustray.errors import describe

from . import filters as fl
from . import triangle as tri
from ._inputs import as_float_array, prepare
from ._result import FilterStatsMixin
from .exact import scaled_ints, sign_of

__all__ = [
    "KINDS",
    "NO_WINDING",
    "REASONS",
    "CrossingResult",
    "crossing",
    # kind codes
    "NONE",
    "INTERIOR",
    "EDGE",
    "VERTEX",
    "INSIDE_MESH",
    # reason codes
    "OK",
    "NONFINITE",
    "ZERO_DIRECTION",
    "DEGENERATE_FACE",
    "OPEN_EDGE",
    "FAN_NOT_CLOSED",
    "FLIPPED_FACE",
    "PARALLEL_FACE",
    "FOLDED",
    "MIXED_ORIENTATION",
    "WINDING_NOT_UNIT",
    "AT_ORIGIN",
    "BEYOND_TMAX",
    "BEHIND_ORIGIN",
    "IN_PLANE",
    "MISS",
    "MESH_NOT_CLOSED",
    "MESH_NOT_ORIENTED",
    "ORIGIN_ON_SURFACE",
    "OUTSIDE",
    "TMAX_FINITE",
]

#: Names of the ``kind`` codes of :class:`CrossingResult` (``KINDS[kind]``).
KINDS = ("none", "interior", "edge", "vertex", "inside_mesh")
#: The ``kind`` codes, named as in :data:`KINDS`.
NONE, INTERIOR, EDGE, VERTEX, INSIDE_MESH = range(5)

#: Names of the ``reason`` and ``mesh_reason`` codes (``REASONS[code]``). A row's ``reason``
#: is the smallest code among the features its ray's line touches, so the order is a
#: priority: structural reasons at a touched point in range first, then where the point lies
#: on the line, then rays that touch nothing.
REASONS = (
    "ok",  # a certificate holds
    "nonfinite",  # a NaN or infinite input (tmax = +inf allowed)
    "zero_direction",  # d = 0
    "degenerate_face",  # a face at the touched edge or vertex has zero area
    "open_edge",  # the touched edge belongs to one face only (a boundary)
    "fan_not_closed",  # a spoke of the touched vertex's fan is not shared by exactly 2 faces
    "flipped_face",  # a spoke is used twice in the same direction (a face wound backwards)
    "parallel_face",  # a face at the touched point contains d (seen edge-on)
    "folded",  # edge: both apexes on one side; vertex: the fan winds 0 (the ray touches)
    "mixed_orientation",  # fan winding +-1 but the signs of d . n differ (a fold inside)
    "winding_not_unit",  # the fan winds 2 or more times around the ray
    "at_origin",  # the touched point is at exact t = 0 (the origin is on the surface)
    "beyond_tmax",  # the touched point is at exact t > tmax
    "behind_origin",  # the touched point is at exact t < 0
    "in_plane",  # the ray lies in the plane of a non-degenerate face and crosses none
    "miss",  # the ray's line meets no non-degenerate face that is not parallel to it
    "mesh_not_closed",  # an edge is not shared by exactly two faces, or a face repeats a point
    "mesh_not_oriented",  # closed, but some edge is used twice in one direction
    "origin_on_surface",  # the origin lies on a non-degenerate face
    "outside",  # winding number 0 (even parity with ``parity=True``)
    "tmax_finite",  # inside a closed mesh, but tmax is finite
)
#: The ``reason`` codes, named as in :data:`REASONS`.
(
    OK,
    NONFINITE,
    ZERO_DIRECTION,
    DEGENERATE_FACE,
    OPEN_EDGE,
    FAN_NOT_CLOSED,
    FLIPPED_FACE,
    PARALLEL_FACE,
    FOLDED,
    MIXED_ORIENTATION,
    WINDING_NOT_UNIT,
    AT_ORIGIN,
    BEYOND_TMAX,
    BEHIND_ORIGIN,
    IN_PLANE,
    MISS,
    MESH_NOT_CLOSED,
    MESH_NOT_ORIENTED,
    ORIGIN_ON_SURFACE,
    OUTSIDE,
    TMAX_FINITE,
) = range(len(REASONS))

#: ``winding`` / ``mesh_winding`` where no winding number is defined.
NO_WINDING = int(np.iinfo(np.int32).min)

#: The unperturbed part R of the symbolic directions r = R + eps e_x + eps^2 e_y + eps^3 e_z
#: (module docstring). Any vector gives exact answers; three unrelated primes make exact
#: zeros of R . x (which send a case to the exact tier) rare for lattice and axis-aligned
#: geometry, where (1, 0, 0) would meet them constantly.
_R0 = np.array([1009.0, 1451.0, 1901.0])

# Ray/face pairs per chunk: bounds the temporaries of the filters (about 40 float64 arrays).
_CHUNK_PAIRS = 1 << 16


@dataclass(eq=False)
class CrossingResult(FilterStatsMixin):
    """Per-ray must-hit certificates (see :func:`crossing`).

    Attributes
    ----------
    must_hit : (N,) bool
        Some certificate holds: every watertight intersector must report a hit.
    kind : (N,) int8
        Index into :data:`KINDS`: the first certificate that holds in the order interior,
        edge, vertex, inside_mesh; ``NONE`` (0) when none holds.
    certificates : (N,) uint8
        Bit ``1 << (k - 1)`` is set for every kind ``k`` that holds (:meth:`has`).
    reason : (N,) int8
        Index into :data:`REASONS` for the local certificates (interior, edge, vertex):
        ``OK`` when one holds, else the highest-priority reason among the points the ray's
        line touches.
    mesh_reason : (N,) int8
        Index into :data:`REASONS` for the closed-mesh certificate: ``OK`` when it holds.
    winding : (N,) int32
        For the vertex on the ray's line with the lowest reason code (a certified vertex if
        there is one; ties go to the lowest vertex index): the winding number around the
        ray of the fan's projected link (the segments A' B' of its faces (V, A, B)), where
        that link is a cycle (each W is as often an A as a B) that avoids the projected
        vertex, even if some face is degenerate; :data:`NO_WINDING` otherwise, and where the
        ray's line passes through no vertex.
    mesh_winding : (N,) int32
        Exact winding number of the origin for a closed, consistently oriented mesh that the
        origin is not on; :data:`NO_WINDING` otherwise.
    mesh_parity : (N,) int8
        Parity (0 or 1) of the number of crossings of a generic ray from the origin, for a
        closed mesh that the origin is not on (and, without ``parity``, consistently
        oriented); -1 otherwise.
    face : (N,) int64
        Lowest face index behind ``kind`` (the face hit in its interior, a face of the
        certified edge or fan); -1 for ``NONE`` and ``INSIDE_MESH``.
    filter_decided : (N,) bool
        Rows whose every sign was decided by the float64 filters (no exact arithmetic).
    undecided : (N,) bool
        All False: every sign is decided exactly.
    nonfinite : (N,) bool
        Rows with a NaN or infinite input (tmax = +inf is finite for this purpose).
    evaluations : dict
        Per predicate (``"on_line"``, ``"ray_triangle"``, ``"faces"``, ``"range"``,
        ``"mesh"``): ``(evaluated, exact)``, the number of evaluations and how many of them
        the filter sent to the exact tier (all of them with ``force_exact``).
    """

    must_hit: np.ndarray
    kind: np.ndarray
    certificates: np.ndarray
    reason: np.ndarray
    mesh_reason: np.ndarray
    winding: np.ndarray
    mesh_winding: np.ndarray
    mesh_parity: np.ndarray
    face: np.ndarray
    filter_decided: np.ndarray
    undecided: np.ndarray
    nonfinite: np.ndarray
    forced_exact: bool
    precision: Precision
    evaluations: dict[str, Any] = field(default_factory=dict)

    @property
    def kind_name(self) -> np.ndarray:
        """(N,) array of kind names (``KINDS[kind]``)."""
        return np.asarray(KINDS, dtype=object)[self.kind].astype(str)

    @property
    def reason_name(self) -> np.ndarray:
        """(N,) array of ``REASONS[reason]``."""
        return np.asarray(REASONS, dtype=object)[self.reason].astype(str)

    @property
    def mesh_reason_name(self) -> np.ndarray:
        """(N,) array of ``REASONS[mesh_reason]``."""
        return np.asarray(REASONS, dtype=object)[self.mesh_reason].astype(str)

    def has(self, kind: int) -> np.ndarray:
        """(N,) bool: the certificate ``kind`` (``INTERIOR`` ... ``INSIDE_MESH``) holds."""
        if kind not in (INTERIOR, EDGE, VERTEX, INSIDE_MESH):
            raise InvalidArgument(
                f"kind={kind!r} must be one of INTERIOR, EDGE, VERTEX, INSIDE_MESH (1..4)"
            )
        return (self.certificates & np.uint8(1 << (kind - 1))) != 0


def crossing(
    vertices,
    faces,
    origins,
    directions,
    tmax=None,
    *,
    prec: Precision | None = None,
    force_exact: bool = False,
    parity: bool = False,
) -> CrossingResult:
    """Exact must-hit certificates for N rays against small triangle scenes.

    Parameters
    ----------
    vertices : (V, 3) or (N, V, 3) float32 or float64
        One scene shared by every ray, or one scene per ray (same topology).
    faces : (F, 3) integer array
        Vertex indices of each triangle, shared by every scene.
    origins, directions : (N, 3) or (3,)
        The rays ``o + t d``.
    tmax : (N,) or scalar, optional
        Upper end of the ray; None means +inf. NaN and -inf make the row ``"nonfinite"``.
    prec : Precision, optional
        Inferred from the arrays when None; mixing float32 and float64 raises
        :class:`~robustray.PrecisionMismatch`.
    force_exact : bool
        Skip every float filter (for tests and the benchmark).
    parity : bool
        Also certify rays from inside a closed mesh that is not consistently oriented, by an
        odd number of crossings (pbrt's Triangle.Watertight uv sphere is such a mesh).

    Returns
    -------
    CrossingResult
        ``must_hit``, the certificate ``kind`` and the ``reason`` / ``mesh_reason`` codes
        (see the module docstring for the certificates, :data:`REASONS` for the codes).

    Error bound
    -----------
    None on the answer: every sign is exact. The float64 filters evaluate each polynomial with
    the running bound of :mod:`harness.oracle.filters` (``fl(x op y)`` is within ``u |v|`` of
    ``x^ op y^``, u = 2^-53, plus the propagated input errors; products add
    ``(|x^| + ex) ey + |y^| ex``), and use a sign only where ``|v| > e (1 + 2^-45)`` or
    ``e = 0``. The polynomials have degree at most 4 (``c_i . n``, the on-surface test), so
    :func:`~harness.oracle.filters.safe_rows` (nonzero inputs in [2^-150, 2^200]) keeps every
    intermediate and error term in the normal range. A vertex exactly on the ray's line is an
    exact zero that no bound certifies: there TwoSum and TwoProd (robustray.eft) prove the
    float64 evaluation of ``(V - o) x d`` and ``(V - o) . d`` exact when every rounding error
    is zero. Other rows and every undecided sign are evaluated with exact integers, and
    ``t <= tmax`` with exact rationals (``gmpy2.mpq``).
    Sources: Shewchuk (1997) stage-A filters and CGAL's filtered predicates; Edelsbrunner and
    Mucke (1990) for the symbolic perturbation of the winding numbers.
    """
    if not isinstance(parity, bool):
        raise InvalidArgument(f"parity={describe(parity)} must be True or False")
    prep = prepare(prec, {"origins": origins, "directions": directions}, {"tmax": tmax})
    verts_in = as_float_array(vertices, "vertices", prep.prec, allow_scalar=False)
    if verts_in.ndim not in (2, 3) or verts_in.shape[-1] != 3:
        raise InvalidArgument(f"vertices={describe(vertices)} must have shape (V, 3) or (N, V, 3)")
    f = np.asarray(faces)
    if f.ndim != 2 or f.shape[1] != 3 or (f.size and f.dtype.kind not in "iu"):
        raise InvalidArgument(f"faces={describe(faces)} must be an (F, 3) integer array")
    nv = verts_in.shape[-2]
    if f.size and (f.min() < 0 or f.max() >= nv):
        raise InvalidArgument(
            f"faces index vertices {int(f.min())}..{int(f.max())}, but there are {nv} vertices"
        )
    f = f.astype(np.int64)
    n = prep.n
    if verts_in.ndim == 3 and verts_in.shape[0] not in (1, n):
        if n == 1 and prep["origins"].shape[0] == 1:
            n = verts_in.shape[0]
        else:
            raise InvalidArgument(
                f"vertices={describe(vertices)} has {verts_in.shape[0]} scenes for {n} rays; "
                "give one scene per ray or a single (V, 3) scene"
            )
    O = np.broadcast_to(prep["origins"], (n, 3))
    D = np.broadcast_to(prep["directions"], (n, 3))
    T = prep["tmax"] if prep["tmax"] is not None else np.full(n, np.inf)
    T = np.broadcast_to(T, (n,))
    X = verts_in.astype(np.float64)
    shared = X.ndim == 2 or X.shape[0] == 1
    if X.ndim == 2:
        X = X[None]

    out = _Output(n)
    step = max(1, _CHUNK_PAIRS // max(1, f.shape[0], nv))
    for start in range(0, n, step):
        rows = slice(start, min(n, start + step))
        m = rows.stop - rows.start
        Xc = np.broadcast_to(X, (m, *X.shape[1:])) if shared else X[rows]
        _chunk(out, rows, Xc, f, O[rows], D[rows], T[rows], prep.prec, force_exact, parity)
    return out.result(force_exact, prep.prec)


# ---- bookkeeping ----------------------------------------------------------------------------


class _Output:
    """The result arrays, filled chunk by chunk."""

    def __init__(self, n: int):
        self.must_hit = np.zeros(n, bool)
        self.kind = np.zeros(n, np.int8)
        self.certificates = np.zeros(n, np.uint8)
        self.reason = np.zeros(n, np.int8)
        self.mesh_reason = np.zeros(n, np.int8)
        self.winding = np.full(n, NO_WINDING, np.int32)
        self.mesh_winding = np.full(n, NO_WINDING, np.int32)
        self.mesh_parity = np.full(n, -1, np.int8)
        self.face = np.full(n, -1, np.int64)
        self.filter_decided = np.zeros(n, bool)
        self.nonfinite = np.zeros(n, bool)
        self.evaluations = {
            k: [0, 0] for k in ("on_line", "ray_triangle", "faces", "range", "mesh")
        }

    def count(self, name: str, decided: np.ndarray) -> None:
        self.evaluations[name][0] += int(decided.size)
        self.evaluations[name][1] += int(decided.size - np.count_nonzero(decided))

    def result(self, force_exact: bool, prec: Precision) -> CrossingResult:
        return CrossingResult(
            must_hit=self.must_hit,
            kind=self.kind,
            certificates=self.certificates,
            reason=self.reason,
            mesh_reason=self.mesh_reason,
            winding=self.winding,
            mesh_winding=self.mesh_winding,
            mesh_parity=self.mesh_parity,
            face=self.face,
            filter_decided=self.filter_decided,
            undecided=np.zeros(self.must_hit.size, bool),
            nonfinite=self.nonfinite,
            forced_exact=force_exact,
            precision=prec,
            evaluations={k: tuple(v) for k, v in self.evaluations.items()},
        )


# ---- polynomials, written once for the filter and the exact tier ----------------------------


class _Bounded:
    """A filter value ``(v, e)`` of :mod:`harness.oracle.filters` with operators, so that one
    expression serves the filter (these) and the exact tier (Python ints in object arrays)."""

    __slots__ = ("x",)

    def __init__(self, x):
        self.x = x

    def __add__(self, other):
        return _Bounded(fl.add(self.x, other.x))

    def __sub__(self, other):
        return _Bounded(fl.sub(self.x, other.x))

    def __mul__(self, other):
        return _Bounded(fl.mul(self.x, other.x))


def _sub3(a, b):
    return [a[0] - b[0], a[1] - b[1], a[2] - b[2]]


def _cross(a, b):
    return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]


def _dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _perturbed(x, r0):
    """The coefficients of ``r . x`` for the symbolic direction ``r = r0 + eps e_x + eps^2 e_y
    + eps^3 e_z``: its sign is that of the first nonzero one (:func:`_signs` lists)."""
    return [_dot(r0, x), x[0], x[1], x[2]]


def _face_terms(c, spokes: bool):
    """Columns d, V, A, B (12) of a face (V, A, B), then R (3, with ``spokes``):
    n = (A - V) x (B - V), the sign of d . n and, with ``spokes``, the signs of r . (d x (A - V))
    and r . (d x (B - V)) for the symbolic direction r around R (:func:`_perturbed`)."""
    d, v, a, b = c[0:3], c[3:6], c[6:9], c[9:12]
    va, vb = _sub3(a, v), _sub3(b, v)
    nrm = _cross(va, vb)
    out = {"n0": nrm[0], "n1": nrm[1], "n2": nrm[2], "det": _dot(d, nrm)}
    if spokes:
        r0 = c[12:15]
        out["sa"] = _perturbed(_cross(d, va), r0)
        out["sb"] = _perturbed(_cross(d, vb), r0)
    return out


def _fan_terms(c):
    return _face_terms(c, True)


def _side_terms(c):
    return _face_terms(c, False)


def _face_need(dec, s):
    nonzero = None
    zero = None
    for k in ("n0", "n1", "n2"):
        nz, z = dec[k] & (s[k] != 0), dec[k] & (s[k] == 0)
        nonzero = nz if nonzero is None else nonzero | nz
        zero = z if zero is None else zero & z
    ok = nonzero & dec["det"]
    for k in ("sa", "sb"):
        if k in dec:
            ok &= dec[k]
    return ok | zero


def _range_terms(c):
    """Columns o, d, p0, p1, p2 (15): signs of n . (p0 - o) (t's numerator) and d . n."""
    o, d = c[0:3], c[3:6]
    p = [c[6:9], c[9:12], c[12:15]]
    nrm = _cross(_sub3(p[1], p[0]), _sub3(p[2], p[0]))
    return {"num": _dot(nrm, _sub3(p[0], o)), "det": _dot(d, nrm)}


def _mesh_terms(c):
    """Columns o, p0, p1, p2, R (15): the face quantities of the symbolic ray from o in the
    direction r around R (module docstring) and ``c_i . n`` for the origin-on-face test."""
    o, r0 = c[0:3], c[12:15]
    p = [c[3:6], c[6:9], c[9:12]]
    A = [_sub3(q, o) for q in p]
    cs = [_cross(A[1], A[2]), _cross(A[2], A[0]), _cross(A[0], A[1])]
    nrm = _cross(_sub3(p[1], p[0]), _sub3(p[2], p[0]))
    out = {"n": _perturbed(nrm, r0), "vol": _dot(A[0], cs[0])}
    for i in range(3):
        out[f"c{i}"] = _perturbed(cs[i], r0)
        out[f"q{i}"] = _dot(cs[i], nrm)
    return out


def _mesh_need(dec, s):
    cs = dec["c0"] & dec["c1"] & dec["c2"]
    qs = dec["q0"] & dec["q1"] & dec["q2"]
    vol = dec["vol"] & np.where(s["vol"] != 0, cs, qs)
    return dec["n"] & ((s["n"] == 0) | vol)


def _all_decided(dec, s):
    ok = None
    for v in dec.values():
        ok = v if ok is None else ok & v
    return ok


def _lexsign_filter(vec):
    """(decided, sign) of the first nonzero entry of a list of filter values.

    Decided where the entries before the first certainly nonzero one are certainly zero (a
    zero is certain only with a zero error bound, i.e. computed exactly).
    """
    decided = np.zeros(vec[0].x[0].shape, bool)
    sign = np.zeros(decided.shape, np.int8)
    zeros = np.ones(decided.shape, bool)  # every entry so far certainly zero
    for x in vec:
        dec, nz = fl.decided(x.x), x.x[0] != 0
        first = zeros & dec & nz
        decided |= first
        sign = np.where(first, fl.sign(x.x), sign)
        zeros &= dec & ~nz
    return decided | zeros, sign


def _lexsign_exact(vec):
    sign = np.zeros(np.shape(vec[0]), np.int8)
    for x in reversed(vec):
        s = sign_of(x)
        sign = np.where(s != 0, s, sign)
    return sign.astype(np.int8)


def _signs(terms, need, rows: np.ndarray, is32: bool, force_exact: bool):
    """Exact signs of the outputs of ``terms`` for each row of ``rows`` (M, K) float64.

    An output that is a 3-list gets its lexicographic sign (first nonzero component). The
    filter decides the rows where ``need(decided, signs)`` holds; the others, and rows outside
    the filter's safe range, are evaluated with exact integers. Returns (signs dict, decided
    by the filter (M,) bool).
    """
    m = rows.shape[0]
    signs: dict[str, np.ndarray] = {}
    by_filter = np.zeros(m, bool)
    if m and not force_exact:
        cand = np.flatnonzero(fl.safe_rows(rows, float32=is32))
        if cand.size:
            r = rows[cand] if cand.size < m else rows
            with np.errstate(all="ignore"):
                cols = [
                    _Bounded(fl.exact(np.ascontiguousarray(r[:, k]))) for k in range(r.shape[1])
                ]
                res = terms(cols)
                dec, sg = {}, {}
                for name, val in res.items():
                    if isinstance(val, list):
                        dec[name], sg[name] = _lexsign_filter(val)
                    else:
                        dec[name], sg[name] = fl.decided(val.x), fl.sign(val.x)
            ok = need(dec, sg)
            got = cand[ok]
            by_filter[got] = True
            for name, v in sg.items():
                signs[name] = np.zeros(m, np.int8)
                signs[name][got] = v[ok]
    rest = np.flatnonzero(~by_filter)
    if rest.size:
        I = scaled_ints(rows[rest])
        res = terms([I[:, k] for k in range(I.shape[1])])
        for name, val in res.items():
            if name not in signs:
                signs[name] = np.zeros(m, np.int8)
            signs[name][rest] = _lexsign_exact(val) if isinstance(val, list) else sign_of(val)
    if not m:
        for name in terms([np.zeros(0, object)] * rows.shape[1]):
            signs[name] = np.zeros(0, np.int8)
    return signs, by_filter


# ---- the predicates ---------------------------------------------------------------------------


def _on_line(O, D, W, T, is32: bool, force_exact: bool):
    """For points W and rays (O, D, T), rows (M, 3): whether W lies on the line o + t d, and
    for those, the sign of t and whether t <= tmax (exact rationals).

    The running-bound filter proves "off the line" (a component of (W - o) x d certainly
    nonzero), but never "on the line": an exact zero computed with roundings has a positive
    bound. The rows it leaves are tried with error-free transformations (robustray.eft:
    TwoSum, Knuth; TwoProd, Dekker): where the rounding errors of a = W - o, of each product
    a_i d_j and of each difference in a x d and in a . d are all exactly 0, the float64
    values are the exact ones, so a x d = 0 and the sign of t = (a . d) / (d . d) are exact
    (in the filter's safe range no product's error term underflows: the inputs are multiples
    of 2^-202 and at most 2^200). The comparison t <= tmax of such rows with a finite tmax,
    and every other row, are decided with exact integers: t is a ratio of degree-2
    polynomials (the row's scale cancels). Returns (on_line, t_sign, t_le_tmax, decided
    without exact arithmetic).
    """
    m = O.shape[0]
    rows = np.concatenate([O, D, W], axis=1)
    on = np.zeros(m, bool)
    t_sign = np.zeros(m, np.int8)
    le = np.zeros(m, bool)
    by_filter = np.zeros(m, bool)
    if m and not force_exact:
        cand = np.flatnonzero(fl.safe_rows(rows, float32=is32))
        if cand.size:
            r = rows[cand]
            with np.errstate(all="ignore"):
                ob, db, wb = (
                    [_Bounded(fl.exact(np.ascontiguousarray(r[:, 3 * g + k]))) for k in range(3)]
                    for g in range(3)
                )
                off = np.zeros(cand.size, bool)
                for x in _cross(_sub3(wb, ob), db):
                    off |= fl.decided(x.x) & (x.x[0] != 0)
            by_filter[cand[off]] = True
            left = cand[~off]
            if left.size:
                ok, is_on, ts = _on_line_error_free(rows[left])
                ok &= ~(is_on & (ts > 0) & np.isfinite(T[left]))
                got = left[ok]
                by_filter[got] = True
                on[got], t_sign[got], le[got] = is_on[ok], ts[ok], is_on[ok] & (ts[ok] > 0)
    rest = np.flatnonzero(~by_filter)
    if rest.size:
        I = scaled_ints(rows[rest])
        o, d, w = ([I[:, 3 * g + k] for k in range(3)] for g in range(3))
        a = _sub3(w, o)
        c = _cross(a, d)
        is_on = (sign_of(c[0]) == 0) & (sign_of(c[1]) == 0) & (sign_of(c[2]) == 0)
        idx = np.flatnonzero(is_on)
        if idx.size:
            num = _dot([x[idx] for x in a], [x[idx] for x in d])
            den = _dot([x[idx] for x in d], [x[idx] for x in d])
            ts = sign_of(num)
            tm = T[rest[idx]]
            ok = ~np.isfinite(tm)
            for k in np.flatnonzero(np.isfinite(tm) & (ts > 0)).tolist():
                ok[k] = mpq(int(num[k]), int(den[k])) <= mpq(float(tm[k]))
            on[rest[idx]] = True
            t_sign[rest[idx]] = ts
            le[rest[idx]] = ok
    return on, t_sign, le, by_filter


def _on_line_error_free(rows: np.ndarray):
    """(exact, on_line, t_sign) from float64 rows o, d, w (M, 9): ``exact`` where every
    rounding error of (w - o) x d and (w - o) . d is zero (see :func:`_on_line`)."""
    with np.errstate(all="ignore"):
        o, d, w = (rows[:, 3 * g : 3 * g + 3].T for g in range(3))
        a, err = two_sum(w, -o, prec=FLOAT64)
        exact = (err == 0).all(axis=0)

        def product(x, y):
            p, e = two_prod(x, y, prec=FLOAT64)
            return p, e == 0

        def total(x, y):
            s, e = two_sum(x, y, prec=FLOAT64)
            return s, e == 0

        on = np.ones(exact.shape, bool)
        for i, j in ((1, 2), (2, 0), (0, 1)):
            (p, ep), (q, eq) = product(a[i], d[j]), product(a[j], d[i])
            c, ec = total(p, -q)
            exact &= ep & eq & ec
            on &= c == 0
        terms = [product(a[k], d[k]) for k in range(3)]
        s01, e01 = total(terms[0][0], terms[1][0])
        dot, e012 = total(s01, terms[2][0])
        exact &= terms[0][1] & terms[1][1] & terms[2][1] & e01 & e012
    return exact, on, np.sign(dot).astype(np.int8)


def _canonical_ids(X: np.ndarray) -> np.ndarray:
    """(M, V) int64: for each vertex, the lowest index of a vertex with equal coordinates.

    Equal means equal as rationals (+0 and -0 are one point): a stable lexicographic sort per
    row puts equal points next to each other, in index order.
    """
    m, nv = X.shape[:2]
    if nv == 0:
        return np.zeros((m, 0), np.int64)
    order = np.lexsort((X[..., 2], X[..., 1], X[..., 0]), axis=-1)
    s = np.take_along_axis(X, order[..., None], axis=1)
    new = np.ones((m, nv), bool)
    new[:, 1:] = np.any(s[:, 1:] != s[:, :-1], axis=2)
    start = np.maximum.accumulate(np.where(new, np.arange(nv), 0), axis=1)
    canon = np.empty_like(order)
    np.put_along_axis(canon, order, np.take_along_axis(order, start, axis=1), axis=1)
    return canon


def _topology(cf: np.ndarray, nv: int) -> np.ndarray:
    """Per row of canonical faces (M, F, 3): 0 closed and consistently oriented, 1 closed
    (every undirected edge used exactly twice) but not oriented, 2 not closed."""
    m, nf = cf.shape[:2]
    if nf == 0 or m == 0:
        return np.zeros(m, np.int8)
    a, b = cf, np.roll(cf, -1, axis=2)  # edge k runs from corner k to corner k + 1
    loops = (a == b).any(axis=(1, 2))
    fwd = np.sort((a * nv + b).reshape(m, -1), axis=1)
    rev = np.sort((b * nv + a).reshape(m, -1), axis=1)
    dup = (fwd[:, 1:] == fwd[:, :-1]).any(axis=1)
    oriented = ~loops & ~dup & (fwd == rev).all(axis=1)
    und = np.sort((np.minimum(a, b) * nv + np.maximum(a, b)).reshape(m, -1), axis=1)
    if und.shape[1] % 2:  # 3F edge uses cannot pair up
        return np.where(oriented, 0, 2).astype(np.int8)
    # sorted, every key appears exactly twice: equal in pairs, different across pairs
    paired = (und[:, 0::2] == und[:, 1::2]).all(axis=1)
    paired &= (und[:, 1:-1:2] != und[:, 2::2]).all(axis=1)
    closed = ~loops & paired
    return np.where(oriented, 0, np.where(closed, 1, 2)).astype(np.int8)


def _any_by(index: np.ndarray, flag: np.ndarray, size: int) -> np.ndarray:
    return np.bincount(index, weights=flag.astype(np.float64), minlength=size) > 0


def _sum_by(index: np.ndarray, values: np.ndarray, size: int) -> np.ndarray:
    return np.rint(np.bincount(index, weights=values.astype(np.float64), minlength=size)).astype(
        np.int64
    )


def _range_reason(t_sign: np.ndarray) -> np.ndarray:
    """The reason for a touched point with exact t of sign ``t_sign`` that is not in range."""
    return np.where(t_sign == 0, AT_ORIGIN, np.where(t_sign < 0, BEHIND_ORIGIN, BEYOND_TMAX))


def _chunk(out: _Output, rows: slice, X, faces, O, D, T, prec, force_exact, parity) -> None:
    """Fill ``out[rows]`` for the rays (O, D, T) against their scenes X (M, V, 3)."""
    m, nv = X.shape[:2]
    nf = faces.shape[0]
    is32 = prec.name == "float32"
    dt = prec.dtype
    used = np.unique(faces)
    finite = np.isfinite(O).all(axis=1) & np.isfinite(D).all(axis=1)
    finite &= ~np.isnan(T) & (T != -np.inf)
    if used.size:
        finite &= np.isfinite(X[:, used]).all(axis=(1, 2))
    zero_dir = finite & (D == 0).all(axis=1)
    valid = finite & ~zero_dir
    exact_rows = np.zeros(m, np.int64)  # evaluations of each row sent to the exact tier

    def tally(name, pair_rows, decided):
        out.count(name, decided)
        exact_rows[:] += np.bincount(pair_rows[~decided], minlength=m)

    with np.errstate(invalid="ignore"):
        canon = _canonical_ids(np.where(np.isfinite(X), X, 0.0))
    cf = canon[:, faces]  # (M, F, 3)

    def corners(r, fc):
        """The three corners of faces ``fc`` in the scenes of rows ``r``."""
        return [X[r, faces[fc, k]] for k in range(3)]

    reason = np.full(m, MISS, np.int8)
    winding = np.full(m, NO_WINDING, np.int32)
    face = np.full(m, -1, np.int64)
    interior_ok = np.zeros(m, bool)
    edge_ok = np.zeros(m, bool)
    vertex_ok = np.zeros(m, bool)

    # -- vertices on the ray's line ----------------------------------------------------------
    vr = np.flatnonzero(valid)
    pr, pw = np.repeat(vr, used.size), np.tile(used, vr.size)
    on, t_sign, t_le, dec = _on_line(O[pr], D[pr], X[pr, pw], T[pr], is32, force_exact)
    tally("on_line", pr, dec)
    vkey, first = np.unique(pr[on] * nv + canon[pr[on], pw[on]], return_index=True)
    vc_row, vc_g = vkey // nv, vkey % nv
    vc_t, vc_in = t_sign[on][first], (t_sign[on][first] > 0) & t_le[on][first]
    nvc = vkey.size
    incident = np.zeros((m, nf), bool)
    if nvc:
        match = cf[vc_row] == vc_g[:, None, None]  # (nvc, F, 3)
        ci, fj = np.nonzero(match.any(axis=2))
        corner = np.argmax(match[ci, fj], axis=1)
        repeated = match[ci, fj].sum(axis=1) > 1
        ri = vc_row[ci]
        incident[ri, fj] = True
        k1, k2 = (corner + 1) % 3, (corner + 2) % 3
        fan = [X[ri, faces[fj, k]] for k in (corner, k1, k2)]  # (V, A, B) of each face
        cols = np.concatenate([D[ri], *fan, np.broadcast_to(_R0, (ri.size, 3))], axis=1)
        s, dec = _signs(_fan_terms, _face_need, cols, is32, force_exact)
        tally("faces", ri, dec)
        deg = repeated | ((s["n0"] == 0) & (s["n1"] == 0) & (s["n2"] == 0))
        sig = np.where(deg, 0, s["det"])
        # spokes: each W must be the A of exactly one face and the B of exactly one other
        a_id, b_id = cf[ri, fj, k1], cf[ri, fj, k2]
        keys, inv = np.unique(np.concatenate([ci * nv + a_id, ci * nv + b_id]), return_inverse=True)
        n_a = np.bincount(inv[: ci.size], minlength=keys.size)
        n_b = np.bincount(inv[ci.size :], minlength=keys.size)
        owner = keys // nv
        not_closed = _any_by(owner, n_a + n_b != 2, nvc)
        flipped = _any_by(owner, (n_a + n_b == 2) & (n_a != 1), nvc)
        any_deg = _any_by(ci, deg, nvc)
        parallel = _any_by(ci, ~deg & (sig == 0), nvc)
        pos, neg = _any_by(ci, sig > 0, nvc), _any_by(ci, sig < 0, nvc)
        covers = (sig != 0) & (s["sa"] == sig) & (s["sb"] == -sig)
        w = _sum_by(ci, np.where(covers, sig, 0), nvc)
        # The projected link (the segments A' B') is a cycle when every W is as often an A as
        # a B, and it avoids V' when each face has sigma != 0 or, seen edge-on, has A' and B'
        # on the same side of V' (parallel vectors d x a, d x b of equal lexicographic sign):
        # then w is its winding number around V', whatever the faces' other defects.
        cycle = ~_any_by(owner, n_a != n_b, nvc)
        avoids = (sig != 0) | ((s["sa"] != 0) & (s["sa"] == s["sb"]))
        defined = cycle & ~_any_by(ci, ~avoids, nvc)
        structural = np.select(
            [any_deg, not_closed, flipped, parallel, w == 0, pos & neg, np.abs(w) != 1],
            [DEGENERATE_FACE, FAN_NOT_CLOSED, FLIPPED_FACE, PARALLEL_FACE, FOLDED]
            + [MIXED_ORIENTATION, WINDING_NOT_UNIT],
            OK,
        )
        vc_reason = np.where(vc_in, structural, _range_reason(vc_t)).astype(np.int8)
        vc_wind = np.where(defined, w, NO_WINDING)
        np.minimum.at(reason, vc_row, vc_reason)
        # the winding of the vertex behind each row's reason (lowest reason, then lowest id)
        order = np.lexsort((vc_reason, vc_row))
        firsts = order[np.r_[True, vc_row[order][1:] != vc_row[order][:-1]]]
        winding[vc_row[firsts]] = vc_wind[firsts]
        ok_c = vc_reason == OK
        vertex_ok[vc_row[ok_c]] = True
        fan_face = np.full(nvc, np.iinfo(np.int64).max)
        np.minimum.at(fan_face, ci, fj)
        vface = np.full(m, np.iinfo(np.int64).max)
        np.minimum.at(vface, vc_row[ok_c], fan_face[ok_c])

    # -- the other faces: ray_triangle ---------------------------------------------------------
    rt_r, rt_f = np.nonzero(valid[:, None] & ~incident)
    range_pairs = []  # (rows, faces) of touched points out of range: where on the line?
    if rt_r.size:
        c0, c1, c2 = corners(rt_r, rt_f)
        res = tri.ray_triangle(
            O[rt_r].astype(dt),
            D[rt_r].astype(dt),
            c0.astype(dt),
            c1.astype(dt),
            c2.astype(dt),
            T[rt_r].astype(dt),
            prec=prec,
            force_exact=force_exact,
        )
        tally("ray_triangle", rt_r, res.filter_decided)
        code, which, inr = res.code, res.which.astype(np.int64), res.in_range
        hit = code == tri.INTERIOR
        ih = np.flatnonzero(hit & inr)
        interior_ok[rt_r[ih]] = True
        iface = np.full(m, np.iinfo(np.int64).max)
        np.minimum.at(iface, rt_r[ih], rt_f[ih])
        in_plane = np.zeros(m, bool)
        in_plane[rt_r[res.in_plane]] = True
        reason = np.where(in_plane & (reason == MISS), IN_PLANE, reason).astype(np.int8)
        io = np.flatnonzero(hit & ~inr)
        range_pairs.append((rt_r[io], rt_f[io]))

        # -- edges through whose relative interior the line passes ------------------------------
        ep = np.flatnonzero(code == tri.EDGE)
        if ep.size:
            er, ef, ew = rt_r[ep], rt_f[ep], which[ep]
            u, v = cf[er, ef, (ew + 1) % 3], cf[er, ef, (ew + 2) % 3]
            ekey = np.minimum(u, v) * nv + np.maximum(u, v)
            ukey, first, e_inv = np.unique(
                er * nv * nv + ekey, return_index=True, return_inverse=True
            )
            nec = ukey.size
            ec_row, ec_key = ukey // (nv * nv), ukey % (nv * nv)
            ec_in = np.zeros(nec, bool)
            ec_in[e_inv] = inr[ep]
            lo = [cf[..., (i + 1) % 3] for i in range(3)]
            hi = [cf[..., (i + 2) % 3] for i in range(3)]
            ek = np.stack(
                [
                    np.where(
                        lo[i] != hi[i], np.minimum(lo[i], hi[i]) * nv + np.maximum(lo[i], hi[i]), -1
                    )
                    for i in range(3)
                ],
                axis=2,
            )  # (M, F, 3): the key of the edge opposite each corner
            ci, fj, ei = np.nonzero(ek[ec_row] == ec_key[:, None, None])
            ri = ec_row[ci]
            c0, c1 = (ei + 1) % 3, (ei + 2) % 3
            cols = np.concatenate(
                [D[ri], X[ri, faces[fj, c0]], X[ri, faces[fj, c1]], X[ri, faces[fj, ei]]], axis=1
            )
            s, dec = _signs(_side_terms, _face_need, cols, is32, force_exact)
            tally("faces", ri, dec)
            deg = (s["n0"] == 0) & (s["n1"] == 0) & (s["n2"] == 0)
            forward = cf[ri, fj, c0] == ec_key[ci] // nv  # the face runs lo -> hi
            side = np.where(deg, 0, np.where(forward, s["det"], -s["det"]))
            pos, neg = _any_by(ci, side > 0, nec), _any_by(ci, side < 0, nec)
            ok = pos & neg
            structural = np.select(
                [
                    ok,
                    _any_by(ci, deg, nec),
                    np.bincount(ci, minlength=nec) == 1,
                    _any_by(ci, side == 0, nec),
                ],
                [OK, DEGENERATE_FACE, OPEN_EDGE, PARALLEL_FACE],
                FOLDED,
            )
            ec_reason = np.where(ec_in, structural, MISS).astype(np.int8)
            np.minimum.at(reason, ec_row, ec_reason)
            ok_c = ec_in & ok
            edge_ok[ec_row[ok_c]] = True
            eface = np.full(nec, np.iinfo(np.int64).max)
            np.minimum.at(eface, ci, fj)
            efrow = np.full(m, np.iinfo(np.int64).max)
            np.minimum.at(efrow, ec_row[ok_c], eface[ok_c])
            out_c = np.flatnonzero(~ec_in)
            range_pairs.append((er[first[out_c]], ef[first[out_c]]))

        # -- where the touched points that are out of range lie -----------------------------
        # (rows with a certificate keep OK, so their misses need no reason)
        rr = np.concatenate([p[0] for p in range_pairs])
        rf = np.concatenate([p[1] for p in range_pairs])
        keep = ~(interior_ok | edge_ok | vertex_ok)[rr]
        rr, rf = rr[keep], rf[keep]
        if rr.size:
            cols = np.concatenate([O[rr], D[rr], *corners(rr, rf)], axis=1)
            s, dec = _signs(_range_terms, _all_decided, cols, is32, force_exact)
            tally("range", rr, dec)
            np.minimum.at(reason, rr, _range_reason(s["num"] * s["det"]).astype(np.int8))

    # -- the closed-mesh certificate -------------------------------------------------------------
    # rows without coinciding vertices share the topology of the index faces
    distinct = (canon == np.arange(nv)).all(axis=1)
    status = np.empty(m, np.int8)
    status[distinct] = _topology(faces[None], nv)[0]
    status[~distinct] = _topology(cf[~distinct], nv)
    mesh_rows = valid & ((status == 0) | (parity & (status == 1)))
    mr, mf = np.nonzero(mesh_rows[:, None] & np.ones((1, nf), bool))
    wind = np.zeros(m, np.int64)
    count = np.zeros(m, np.int64)
    on_surface = np.zeros(m, bool)
    if mr.size:
        cols = np.concatenate([O[mr], *corners(mr, mf), np.broadcast_to(_R0, (mr.size, 3))], axis=1)
        s, dec = _signs(_mesh_terms, _mesh_need, cols, is32, force_exact)
        tally("mesh", mr, dec)
        ln = s["n"]
        cross_ = (ln != 0) & (s["vol"] == ln) & (s["c0"] == ln) & (s["c1"] == ln) & (s["c2"] == ln)
        wind = _sum_by(mr, np.where(cross_, ln, 0), m)
        count = _sum_by(mr, cross_, m)
        touch = (ln != 0) & (s["vol"] == 0) & (s["q0"] >= 0) & (s["q1"] >= 0) & (s["q2"] >= 0)
        on_surface = _any_by(mr, touch, m)
    inside = np.where(status == 0, wind != 0, count % 2 == 1)
    mesh_reason = np.select(
        [
            ~finite,
            zero_dir,
            status == 2,
            (status == 1) & (not parity),
            on_surface,
            ~inside,
            np.isfinite(T),
        ],
        [NONFINITE, ZERO_DIRECTION, MESH_NOT_CLOSED, MESH_NOT_ORIENTED, ORIGIN_ON_SURFACE]
        + [OUTSIDE, TMAX_FINITE],
        OK,
    ).astype(np.int8)
    mesh_ok = mesh_reason == OK

    # -- per row ---------------------------------------------------------------------------------
    reason[interior_ok | edge_ok | vertex_ok] = OK
    reason[~finite] = NONFINITE
    reason[zero_dir] = ZERO_DIRECTION
    kind = np.select(
        [interior_ok, edge_ok, vertex_ok, mesh_ok], [INTERIOR, EDGE, VERTEX, INSIDE_MESH], NONE
    ).astype(np.int8)
    bits = (
        interior_ok.astype(np.uint8)
        | (edge_ok.astype(np.uint8) << 1)
        | (vertex_ok.astype(np.uint8) << 2)
        | (mesh_ok.astype(np.uint8) << 3)
    )
    if rt_r.size:
        face = np.where(kind == INTERIOR, iface, face)
        if ep.size:
            face = np.where(kind == EDGE, efrow, face)
    if nvc:
        face = np.where(kind == VERTEX, vface, face)
    face = np.where(kind == NONE, -1, np.where(kind == INSIDE_MESH, -1, face))

    out.must_hit[rows] = kind != NONE
    out.kind[rows] = kind
    out.certificates[rows] = bits
    out.reason[rows] = reason
    out.mesh_reason[rows] = mesh_reason
    out.winding[rows] = winding
    # (no winding number exists for an origin on the surface)
    counted = mesh_rows & ~on_surface
    out.mesh_winding[rows] = np.where(counted & (status == 0), wind, NO_WINDING)
    out.mesh_parity[rows] = np.where(counted, count % 2, -1)
    out.face[rows] = face
    out.filter_decided[rows] = (exact_rows == 0) & (~force_exact | ~finite)
    out.nonfinite[rows] = ~finite
