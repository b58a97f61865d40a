"""The ``vtk:obb_tree`` and ``vtk:cell_locator`` targets: each claim of harness/targets/vtk.py on
explicit rays."""

from __future__ import annotations

import ecosystem_helpers as eco
import numpy as np
import pytest

from harness.targets import Contract, load_target
from harness.targets.vtk import cell_locator_factory, obb_tree_factory
from robustray.errors import InvalidArgument

eco.require("vtkmodules")

FACTORIES = {"vtk:obb_tree": obb_tree_factory, "vtk:cell_locator": cell_locator_factory}
name, cast = eco.by_name(FACTORIES)


def test_the_tolerance_is_a_spec_parameter_and_part_of_the_id(name):
    info = load_target(f"{name}?tol=1e-6")
    assert info.spec == f"{name}?tol=1e-06" and info.label == f"{name}?tol=1e-06"
    assert info.version["tol"] == "1e-06"
    # Half a micrometre outside the edge x + y = 1: inside the widened triangle only.
    o, d, tmax = eco.rays([[0.5, 0.5 + 5e-7, 1]], [[0, 0, -1]], [10])
    assert info.build(*eco.one_triangle()).intersect(o, d, tmax)["prim"].tolist() == [0]
    assert eco.target(name).build(*eco.one_triangle()).intersect(o, d, tmax)["prim"].tolist() == [
        -1
    ]


def test_an_unknown_spec_parameter_names_the_accepted_one(name):
    with pytest.raises(InvalidArgument, match=r"unknown parameter 'tolerance'.*accepts 'tol'"):
        load_target(f"{name}?tolerance=1e-6")


@pytest.mark.parametrize("tol", [-1e-6, float("nan"), float("inf"), "small", True])
def test_a_bad_tolerance_names_the_parameter(name, tol):
    with pytest.raises(InvalidArgument, match=r"parameter tol="):
        FACTORIES[name](*eco.one_triangle(), tol=tol)


class TestSharedClaims(eco.SharedClaims):
    """Both locators: float64 t (t_seg times a power-of-two L: exact here) and barycentrics
    (the cell's parametric coordinates, in the order of its points), a closed interval at 0."""

    specs = ("vtk:obb_tree", "vtk:cell_locator")
    contract = Contract(t_min="closed", tmax="clipped", nonfinite="miss", precision="float64")
    capabilities = {"barycentrics"}  # no any-hit query in VTK's locators
    distribution = "vtk"
    t_dtype = b_dtype = np.float64
    atol = 1e-7
    exact_t = True
    closed_at_zero = True


def test_the_tolerance_is_zero_by_default(name):
    assert eco.target(name).version["tol"] == "0.0"


def test_tmax_clipped_on_the_exact_t(name):
    _, res = eco.tmax_sweep(cast, name, at=1, more=[3.0e38])
    assert res["prim"].tolist() == [0, -1, -1, -1, 0, 0]
    assert res["t"][0] == 1


def test_the_segment_does_not_depend_on_tmax(name):
    """The answer below tmax is the same for every tmax: the segment always spans the scene."""
    v, f = eco.stacked_pair()
    res = cast(name, (v, f), [[0.2, 0.3, 1]] * 3, eco.DOWN * 3, [1.5, 2.5, np.inf])
    assert res["prim"].tolist() == [1, 1, 1] and res["t"].tolist() == [1, 1, 1]


def test_nonfinite_rays_as_vtk_answers_them(name):
    res = cast(name, eco.one_triangle(), *eco.NONFINITE)
    # The segment o -> o + d with d = (0, 0, -inf): the OBB tree reports a hit at t = 0.
    infinite_end = [0] if name == "vtk:obb_tree" else [-1]
    assert res["prim"].tolist() == [-1] * 4 + infinite_end
    if name == "vtk:obb_tree":
        assert res["t"][4] == 0 and np.isnan(res["b1"][4])


@pytest.mark.parametrize(
    ("tol", "delta", "hit"),
    [(0.0, 1e-7, False), (1e-6, 1e-7, True), (1e-6, 1e-5, False), (1e-3, 1e-4, True)],
)
def test_tolerance_widens_the_triangle_by_about_tol(name, tol, delta, hit):
    """A ray just outside the hypotenuse x + y = 1, by delta along the normal of the edge."""
    p = 0.5 + delta / np.sqrt(2)
    res = cast(name, eco.one_triangle(), [[p, p, 1]], eco.DOWN, [10], tol=tol)
    assert res["prim"].tolist() == ([0] if hit else [-1])


def test_empty_scene_cell_locator_misses():
    assert cast("vtk:cell_locator", eco.empty_scene(), *eco.ABOVE)["prim"].tolist() == [-1]


@eco.kills_the_process(
    "VTK 9.7.2: vtkOBBTree over a polydata without cells logs 'Can't build OBB tree - no "
    "data available!' and IntersectWithLine then kills the process (SIGSEGV)"
)
def test_empty_scene_obb_tree_misses():
    eco.assert_child_survived(eco.empty_scene_in_a_child("vtk", "obb_tree_factory"))


def test_empty_batch(name):
    eco.assert_empty_batch(cast(name, eco.one_triangle(), *eco.EMPTY_BATCH))


def test_verify_smoke(tmp_path):
    eco.smoke("vtk:cell_locator", tmp_path, ("tri.interior_hit", "tri.tmax", "tri.nearest"))
