"""The vocabulary of :func:`harness.oracle.crossing`'s answers: the certificate kinds, the
reason codes and :class:`CrossingResult`."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from robustray import InvalidArgument, Precision

from .._result import FilterStatsMixin

__all__ = [
    "KINDS",
    "NO_WINDING",
    "REASONS",
    "CrossingResult",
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


@dataclass(eq=False)
class CrossingResult(FilterStatsMixin):
    """Per-ray must-hit certificates (see :func:`harness.oracle.crossing.crossing`).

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

    @property
    def certificate_names(self) -> np.ndarray:
        """(N,) array: the names of the certificates that hold, in :data:`KINDS` order,
        joined by "+" (e.g. ``"interior+inside_mesh"``); ``"none"`` where none holds."""
        names = [
            "+".join(KINDS[k] for k in range(1, len(KINDS)) if b & (1 << (k - 1))) or KINDS[NONE]
            for b in range(1 << (len(KINDS) - 1))
        ]
        return np.asarray(names, dtype=object)[self.certificates].astype(str)

    def has(self, kind: int) -> np.ndarray:
        """(N,) bool: the certificate ``kind`` (``INTERIOR`` ... ``INSIDE_MESH``) holds."""
        if kind not in (INTERIOR, EDGE, VERTEX, INSIDE_MESH):
            raise InvalidArgument(
                f"kind={kind!r} must be one of INTERIOR, EDGE, VERTEX, INSIDE_MESH (1..4)"
            )
        return (self.certificates & np.uint8(1 << (kind - 1))) != 0
