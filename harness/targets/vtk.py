"""Built-in targets ``vtk:obb_tree`` and ``vtk:cell_locator``: VTK's ``IntersectWithLine``.

Install: ``pip install 'robustray[vtk]'``. Parameter ``tol`` (default 0): the absolute
tolerance, in world units, passed to ``IntersectWithLine``; e.g. ``vtk:cell_locator?tol=1e-06``.
VTK's first-hit ``IntersectWithLine(p1, p2, tol, t, x, pcoords, subId, cellId, cell)`` has no
default of its own, and VTK 9.7 changed what the locators do with it (they used to ignore it:
VTK 9.7 release notes, "cell locators tolerance"), so the target id carries it and the version
record carries VTK's version. Semantics, each checked by
tests/unit/targets/ecosystem/test_vtk.py on VTK 9.7.2:

- Engine: ``vtkOBBTree`` (an oriented-bounding-box tree) or ``vtkCellLocator`` (a uniform
  octant grid of cells), and at the leaves ``vtkTriangle::IntersectWithLine`` (plane
  intersection, inside test, then edge distances within ``tol``), all in double. Points are
  stored as the float32 values given. One segment per call: a Python loop over the rays.
- Segments, not rays. VTK intersects the segment p1 -> p2 and reports a parameter t_seg in
  [0, 1]. The adapter passes p1 = o and p2 = o + L d with ``L`` the power of two in
  (need, 2 need], need = 2 (|o - c| + r) / |d| and (c, r) a bounding sphere of the scene's
  finite vertices: the segment reaches past every finite vertex, whatever tmax is. As L is a
  power of two, L d is exact, and p2 = o + L d is exact in double unless a coordinate of o
  and of L d differ by more than 2^29 in magnitude (then p2 is rounded once, relative
  2^-53, and the segment VTK tests deviates from the ray by at most that much). t = t_seg L,
  exact, in units of |d|, returned in float64.
- tmax: **clipped** by the adapter on that t (:func:`~.ecosystem.clip_to_tmax`): exact.
- t interval at 0: **closed** (an origin on a triangle is a hit at t = 0; VTK's segment is
  closed at both ends).
- prim: ``cellId``. Barycentrics: ``pcoords[0], pcoords[1]`` of ``vtkTriangle``, the weights of
  the cell's second and third point: robustray's b1, b2, in float64.
- Non-finite rays: where need is not a positive finite number (a NaN or infinite coordinate,
  a zero direction) L = 1: VTK gets the segment o -> o + d, with a non-finite end or of zero
  length, as it is; contract ``nonfinite = "miss"``. Measured: NaN rays and a zero direction
  off the triangle miss; ``vtkOBBTree`` reports the direction (0, 0, -inf) from above the
  triangle as a hit at t = 0 with NaN pcoords (``vtkCellLocator`` misses it).
- A face with a non-finite vertex is passed to VTK as it is; the segment need not reach the
  part of such a face that lies outside the finite vertices' bounding sphere.
- An empty scene is passed to VTK as it is: VTK 9.7.2's ``vtkOBBTree`` logs "Can't build OBB
  tree - no data available!" and its ``IntersectWithLine`` then kills the process (SIGSEGV),
  which the campaign's worker isolation records as ``api.no_crash``; ``vtkCellLocator`` logs
  "No cells to subdivide" and answers miss.
- No ``occluded`` method: VTK's locators offer no any-hit query.
"""

from __future__ import annotations

import functools

import numpy as np

from . import ecosystem as eco
from .contract import Contract

__all__ = ["CONTRACT", "VTKIntersector", "cell_locator_factory", "obb_tree_factory", "version_info"]

#: The target's contract (docs/design.md section 6.6).
CONTRACT = Contract(t_min="closed", tmax="clipped", nonfinite="miss", precision="float64")


@functools.cache
def _vtk() -> dict:
    """The VTK classes the adapter uses (its modules only: ``import vtk`` loads all of VTK)."""
    mods = {
        name: eco.import_library(f"vtkmodules.{name}", target="vtk", extra="vtk")
        for name in ("vtkCommonCore", "vtkCommonDataModel", "vtkFiltersGeneral")
    }
    numpy_support = eco.import_library("vtkmodules.util.numpy_support", target="vtk", extra="vtk")
    return {
        "reference": mods["vtkCommonCore"].reference,
        "vtkPoints": mods["vtkCommonCore"].vtkPoints,
        "vtkPolyData": mods["vtkCommonDataModel"].vtkPolyData,
        "vtkCellArray": mods["vtkCommonDataModel"].vtkCellArray,
        "vtkGenericCell": mods["vtkCommonDataModel"].vtkGenericCell,
        "obb_tree": mods["vtkFiltersGeneral"].vtkOBBTree,
        "cell_locator": mods["vtkCommonDataModel"].vtkCellLocator,
        "numpy_support": numpy_support,
    }


def version_info() -> dict[str, str]:
    """The installed VTK version."""
    return eco.distribution_versions("vtk")


def _polydata(vtk: dict, vertices: np.ndarray, faces: np.ndarray):
    ns = vtk["numpy_support"]
    v, f = eco.scene_arrays(vertices, faces, np.float32, np.int64)
    points = vtk["vtkPoints"]()
    points.SetData(ns.numpy_to_vtk(v, deep=True))
    cells = vtk["vtkCellArray"]()
    offsets = np.arange(0, 3 * faces.shape[0] + 1, 3, dtype=np.int64)
    cells.SetData(
        ns.numpy_to_vtkIdTypeArray(offsets, deep=True),
        ns.numpy_to_vtkIdTypeArray(f.ravel(), deep=True),
    )
    polydata = vtk["vtkPolyData"]()
    polydata.SetPoints(points)
    polydata.SetPolys(cells)
    return polydata


def _bounding_sphere(vertices: np.ndarray) -> tuple[np.ndarray, float]:
    """Centre and radius (float64) of a sphere holding every finite vertex."""
    v = np.asarray(vertices, np.float64)
    v = v[np.isfinite(v).all(axis=1)]
    if v.shape[0] == 0:
        return np.zeros(3), 0.0
    lo, hi = v.min(axis=0), v.max(axis=0)
    centre = (lo + hi) / 2
    return centre, float(np.max(np.linalg.norm(v - centre, axis=1)))


class VTKIntersector(eco.Intersector):
    """One VTK locator (OBB tree or cell locator) over the scene's polydata."""

    contract = CONTRACT

    def __init__(self, vertices: np.ndarray, faces: np.ndarray, locator: str, tol: float) -> None:
        self.name = f"vtk:{locator}"
        self.tol = eco.check_tolerance(self.name, "tol", tol)
        vtk = self._vtk = _vtk()
        self._polydata = _polydata(vtk, vertices, faces)
        self._locator = vtk[locator]()
        self._locator.SetDataSet(self._polydata)
        self._locator.BuildLocator()
        self._centre, self._radius = _bounding_sphere(vertices)

    def version_info(self) -> dict[str, str]:
        """The wrapped library\'s versions and this intersector\'s settings."""
        return {**version_info(), "tol": repr(self.tol)}

    def _segment_lengths(self, o: np.ndarray, d: np.ndarray) -> np.ndarray:
        """L per ray: the power of two in (need, 2 need], need = 2 (|o - c| + r) / |d|, or 1
        where need is not a positive finite number (module docs)."""
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            need = 2 * (np.linalg.norm(o - self._centre, axis=1) + self._radius)
            need = need / np.linalg.norm(d, axis=1)
            ok = np.isfinite(need) & (need > 0)
            _, exponent = np.frexp(np.where(ok, need, 1.0))
            return np.where(ok, np.ldexp(1.0, exponent), 1.0)

    def intersect(self, origins, directions, tmax) -> dict[str, np.ndarray]:
        """First hit of each segment o -> o + L d, t = t_seg L, clipped at tmax."""
        o, d = eco.float64_rays(origins, directions)
        L = self._segment_lengths(o, d)
        with np.errstate(invalid="ignore", over="ignore"):
            p2 = o + L[:, None] * d
        out = eco.miss_answer(tmax.shape[0], np.float64, barycentrics=True)
        vtk = self._vtk
        t_seg, sub_id, cell_id = vtk["reference"](0.0), vtk["reference"](0), vtk["reference"](0)
        x, pcoords, cell = [0.0, 0.0, 0.0], [0.0, 0.0, 0.0], vtk["vtkGenericCell"]()
        intersect = self._locator.IntersectWithLine
        for i, (p1_i, p2_i) in enumerate(zip(o.tolist(), p2.tolist(), strict=True)):
            if intersect(p1_i, p2_i, self.tol, t_seg, x, pcoords, sub_id, cell_id, cell):
                out["t"][i] = float(t_seg) * L[i]
                out["prim"][i] = int(cell_id)
                out["b1"][i], out["b2"][i] = pcoords[0], pcoords[1]
        return eco.clip_to_tmax(out, tmax)


def obb_tree_factory(vertices: np.ndarray, faces: np.ndarray, tol: float = 0.0) -> VTKIntersector:
    """The ``vtk:obb_tree`` target over one scene."""
    return VTKIntersector(vertices, faces, "obb_tree", tol)


def cell_locator_factory(
    vertices: np.ndarray, faces: np.ndarray, tol: float = 0.0
) -> VTKIntersector:
    """The ``vtk:cell_locator`` target over one scene."""
    return VTKIntersector(vertices, faces, "cell_locator", tol)


eco.declare(obb_tree_factory, "vtk:obb_tree", CONTRACT, version_info)
eco.declare(cell_locator_factory, "vtk:cell_locator", CONTRACT, version_info)
