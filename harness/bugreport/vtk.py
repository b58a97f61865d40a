"""Reproducers for the ``vtk:obb_tree`` and ``vtk:cell_locator`` targets (``IntersectWithLine``
on a segment; the calls of :mod:`harness.targets.vtk`)."""

from __future__ import annotations

from harness.bugreport import Writer

__all__ = ["writer"]

_CODE = """\
TOL = {tol!r}
points = vtkPoints()
points.SetData(numpy_support.numpy_to_vtk(V, deep=True))
offsets = np.arange(0, 3 * len(F) + 1, 3, dtype=np.int64)
cells = vtkCellArray()
cells.SetData(
    numpy_support.numpy_to_vtkIdTypeArray(offsets, deep=True),
    numpy_support.numpy_to_vtkIdTypeArray(F.astype(np.int64).ravel(), deep=True),
)
polydata = vtkPolyData()
polydata.SetPoints(points)
polydata.SetPolys(cells)
locator = {cls}()
locator.SetDataSet(polydata)
locator.BuildLocator()

# VTK intersects segments: p1 = o, p2 = o + L d, with L the power of two in (need, 2 need],
# need = 2 (|o - c| + r) / |d| for a sphere (c, r) around the finite vertices, so the segment
# reaches past every vertex; L d is exact, and t = t_seg L is t in units of |d|.
Vf = V.astype(np.float64)[np.isfinite(V).all(axis=1)]
lo, hi = Vf.min(axis=0), Vf.max(axis=0)
centre = (lo + hi) / 2
radius = float(np.max(np.linalg.norm(Vf - centre, axis=1)))
O64, D64 = O.astype(np.float64), D.astype(np.float64)
with np.errstate(all="ignore"):
    need = 2 * (np.linalg.norm(O64 - centre, axis=1) + radius) / np.linalg.norm(D64, axis=1)
    ok = np.isfinite(need) & (need > 0)
    L = np.where(ok, np.ldexp(1.0, np.frexp(np.where(ok, need, 1.0))[1]), 1.0)
    P2 = O64 + L[:, None] * D64
face, t = [], []
for i in range(len(O)):
    t_seg, sub_id, cell_id = reference(0.0), reference(0), reference(0)
    x, pcoords = [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]
    hit = locator.IntersectWithLine(
        O64[i].tolist(), P2[i].tolist(), TOL, t_seg, x, pcoords, sub_id, cell_id, vtkGenericCell()
    )
    t_hit = float(t_seg) * float(L[i])
    hit = bool(hit) and not t_hit > float(TMAX[i])
    face.append(int(cell_id) if hit else -1)
    t.append(t_hit if hit else math.inf)
VERSION = vtkVersion.GetVTKVersion()
"""

_IMPORTS = """\
from vtkmodules.util import numpy_support
from vtkmodules.vtkCommonCore import reference, vtkPoints, vtkVersion
from vtkmodules.vtkCommonDataModel import vtkCellArray, vtkGenericCell, vtkPolyData
"""


_LOCATORS = {
    "vtkOBBTree": "from vtkmodules.vtkFiltersGeneral import vtkOBBTree",
    "vtkCellLocator": "from vtkmodules.vtkCommonDataModel import vtkCellLocator",
}


def writer(base: str, tol: float = 0.0) -> Writer:
    """The reproducer of ``vtk:obb_tree`` or ``vtk:cell_locator`` with tolerance ``tol``."""
    cls = "vtkOBBTree" if base == "vtk:obb_tree" else "vtkCellLocator"
    return Writer(
        library="VTK",
        distributions=("vtk",),
        pip="pip install vtk numpy",
        api=f"`{cls}.IntersectWithLine` (first hit) with tol = {tol!r}",
        imports=_IMPORTS + _LOCATORS[cls],
        code=_CODE.format(tol=float(tol), cls=cls),
        conversions=(
            "VTK intersects segments: p1 = o and p2 = o + L d with L a power of two chosen "
            "so the segment reaches past every vertex; t = t_seg L.",
            "tmax: a hit beyond the ray's tmax is read as a miss (t > TMAX[i]), as "
            "robustray's adapter does.",
        ),
    )
