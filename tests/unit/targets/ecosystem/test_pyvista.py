"""The ``pyvista`` target: each claim of harness/targets/pyvista.py on explicit rays."""

from __future__ import annotations

import ecosystem_helpers as eco
import numpy as np
import pytest

from harness.targets import Contract
from harness.targets.pyvista import factory
from robustray.errors import InvalidArgument

eco.require("pyvista")
eco.require("trimesh")


def cast(scene, o, d, tmax, **params):
    return eco.build_cast(factory, scene, o, d, tmax, **params)


def test_a_malformed_retry_names_the_parameter():
    with pytest.raises(InvalidArgument, match=r"parameter retry=1 must be true or false"):
        factory(*eco.one_triangle(), retry=1)


class TestSharedClaims(eco.SharedClaims):
    """PyVista's answers, with and without ``retry``: t from the hit point in float64 (exact
    here), no barycentrics, the cell index as prim, a closed interval at 0."""

    specs = ("pyvista", "pyvista?retry=true")
    contract = Contract(t_min="closed", tmax="clipped", nonfinite="miss", precision="float32")
    distribution = "pyvista"
    t_dtype, b_dtype = np.float64, None
    exact_t = True
    closed_at_zero = True


def test_the_version_names_trimeshs_engine_and_retry():
    info = eco.target("pyvista")
    assert info.version["trimesh_engine"] == "trimesh.ray.ray_pyembree"  # embreex imports
    assert info.version["retry"] == "False"


def test_a_face_with_a_nan_vertex_renumbers_the_others():
    """trimesh's process=True drops face 0 (NaN vertex): face 1's hit is reported as cell 0."""
    v, f = eco.stacked_pair()
    v = v[[3, 4, 5, 0, 1, 2]]  # face 0 at z = 0 now, face 1 at z = -1
    v[0, 0] = np.nan
    res = cast((v, f), [[0.2, 0.3, 1]], eco.DOWN, [10])
    assert res["prim"].tolist() == [0] and res["t"].tolist() == [2]


def test_tmax_clipped_on_the_computed_t():
    _, res = eco.tmax_sweep(cast, at=1)
    assert res["prim"].tolist() == [0, -1, -1, -1, 0]


def test_grazing_hit_dropped_unless_retried_with_vtk():
    v = np.array([[-1, -1, 0], [3, -1, 0], [-1, 3, 0]], np.float32)
    f = np.array([[0, 1, 2]], np.int32)
    o, d = [[0, 0.3, 5e-6]], [[1, 0, -5e-6]]
    assert cast((v, f), o, d, [10])["prim"].tolist() == [-1]
    retried = cast((v, f), o, d, [10], retry=True)
    assert retried["prim"].tolist() == [0]
    np.testing.assert_allclose(retried["t"], [1], rtol=1e-6)


def test_nonfinite_rays_miss():
    res = cast(eco.one_triangle(), *eco.NONFINITE)
    assert res["prim"].tolist() == [-1] * 5


def test_empty_batch():
    eco.assert_empty_batch(cast(eco.one_triangle(), *eco.EMPTY_BATCH))


@eco.defect(
    ValueError,
    "PyVista 0.49.3: multi_ray_trace on a mesh without faces raises "
    "NotAllTrianglesError ('Input mesh for multi_ray_trace must be all triangles')",
)
def test_empty_scene_misses():
    assert cast(eco.empty_scene(), *eco.ABOVE)["prim"].tolist() == [-1]


def test_verify_smoke(tmp_path):
    eco.smoke("pyvista", tmp_path, ("tri.interior_hit", "tri.nearest"))
