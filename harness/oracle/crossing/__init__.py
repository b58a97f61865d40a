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

Layout
------
The public names live here and in :mod:`._codes` (the kind and reason codes and
:class:`CrossingResult`); :mod:`._signs` holds the polynomials of every certificate, written
once for the float64 filter and the exact tier, and the decision of their signs;
:mod:`._certify` assembles the certificates of a chunk of rays from those signs.
"""

from __future__ import annotations

import numpy as np

from robustray import InvalidArgument, Precision
from robustray.errors import describe

from .._inputs import as_float_array, prepare
from . import _certify, _codes
from ._codes import *  # noqa: F403  (the codes and CrossingResult are this package's API)
from ._codes import CrossingResult

__all__ = ["crossing", *_codes.__all__]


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

    out = _certify.Output(n)
    step = max(1, _certify.CHUNK_PAIRS // max(1, f.shape[0], nv))
    for start in range(0, n, step):
        rows = slice(start, min(n, start + step))
        m = rows.stop - rows.start
        Xc = np.broadcast_to(X, (m, *X.shape[1:])) if shared else X[rows]
        _certify.certify_chunk(
            out, rows, Xc, f, O[rows], D[rows], T[rows], prep.prec, force_exact, parity
        )
    return out.result(force_exact, prep.prec)
