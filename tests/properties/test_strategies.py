"""The public strategies produce valid, exactly representable, readable cases."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from harness import profiles
from harness import strategies as rs
from harness.families import FAMILIES, CaseBatch, OperandBatch, gen
from harness.oracle import ray_triangle
from robustray.errors import InvalidArgument
from robustray.precision import FLOAT32, FLOAT64

FAST = settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
PRECS = [FLOAT32, FLOAT64]


@pytest.mark.parametrize("name", sorted(FAMILIES))
@pytest.mark.parametrize("prec", PRECS, ids=lambda p: p.name)
def test_family_strategy_gives_one_valid_case_over_the_same_readable_parameters(name, prec):
    reference = gen(name, {}, 0, 0, 4, prec)

    @FAST
    @given(rs.family_cases(name, None, prec))
    def check(batch):
        assert type(batch) is type(reference) and batch.n_cases == 1
        if isinstance(batch, CaseBatch):
            assert batch.rays_per_scene == 1 and batch.vertices.dtype == prec.dtype
            assert batch.meta.keys() == reference.meta.keys()
            assert batch.extras.keys() == reference.extras.keys()
            assert np.array_equal(batch.faces, reference.faces)
        else:
            assert isinstance(batch, OperandBatch)
            assert batch.arrays.keys() == reference.arrays.keys()
        for a in batch.float_leaves().values():
            assert a.dtype == prec.dtype

    check()


@FAST
@given(rs.edge_rays(FLOAT32), rs.vertex_rays(FLOAT32, fan_size=5))
def test_edge_and_vertex_cases_hit_an_edge_and_a_vertex_exactly(edge, vertex):
    assert edge.must_hit.all()
    for batch, kind in ((edge, "edge"), (vertex, "vertex")):
        fl = batch.flat()
        tri = batch.vertices[0][batch.faces[0]]
        res = ray_triangle(fl["origins"], fl["directions"], tri[0], tri[1], tri[2])
        assert res.kind[0] == kind and res.in_range[0]


@FAST
@given(rs.grazing_rays(FLOAT32, theta_min=1e-12, theta_max=1e-6))
def test_grazing_cases_are_guaranteed_crossings(batch):
    assert batch.must_hit.all() and batch.meta["theta_actual"][0, 0] < 2e-6


@FAST
@given(rs.rays(FLOAT32), rs.triangles(FLOAT32), rs.boxes(FLOAT64), rs.spheres(FLOAT32))
def test_raw_geometry_is_exact_and_well_formed(ray, tri, box, sphere):
    o, d = ray
    assert o.dtype == d.dtype == tri.dtype == np.float32 and box.dtype == np.float64
    assert np.any(d != 0) and np.all(np.isfinite(tri))
    assert np.all(box[0] <= box[1])
    centre, radius = sphere
    assert radius > 0 and centre.dtype == np.float32 and isinstance(radius, np.float32)


@FAST
@given(rs.interval_values(FLOAT32), rs.interval_values(FLOAT64, mix="pbrt"))
def test_interval_values_pick_inside(a, b):
    for low, high, pick in (a, b):
        assert low <= pick <= high and np.isfinite(pick)
    assert a[0].dtype == np.float32 and b[0].dtype == np.float64


@FAST
@given(st.data())
def test_floats_respect_magnitude_bounds(data):
    x = data.draw(rs.floats(FLOAT32, 1e-3, 1e3))
    assert x == 0 or 1e-3 <= abs(float(x)) <= 1e3
    assert x.dtype == np.float32


def test_strategy_arguments_are_checked():
    with pytest.raises(InvalidArgument, match="min_magnitude"):
        rs.floats(FLOAT32, 0.0, 1.0)
    with pytest.raises(InvalidArgument, match="prec"):
        rs.rays("float32")
    with pytest.raises(InvalidArgument, match="family"):
        rs.family_cases("nope")


def test_profiles_are_registered_with_their_contracts():
    profiles.register()
    ci = settings.get_profile("ci")
    assert ci.derandomize and ci.database is None and ci.deadline is None
    assert settings.get_profile("campaign").max_examples >= 10_000
    assert settings.get_profile("dev").max_examples == 100
    with pytest.raises(InvalidArgument, match="profile"):
        profiles.load("nope")
