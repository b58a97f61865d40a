"""Planted targets the intersector properties must judge right, on both sides of a boundary.

- ``bad_targets.py:fattened`` grows every triangle by 1e-5 of its size: ``tri.clear_miss``
  must fail on the ``outside`` family (rays passing just outside an edge or a vertex) and
  shrink a counterexample that still passes outside the triangle, while every built-in
  target passes the same cases;
- ``bad_targets.py:misses_uncertified`` answers exactly but misses every ray the exact
  crossing predicate certifies no crossing for (folded fans and edges the ray only touches,
  open edges, faces seen edge-on): ``tri.watertight_vertex``, ``tri.watertight_edge`` and
  ``mesh.no_leak`` must not flag it, even on cases whose ``must_hit`` flag says "must hit",
  and must flag it the moment it misses a certified crossing.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from harness.families import CaseBatch, gen
from harness.oracle import crossing
from harness.oracle.crossing import EDGE, FOLDED, VERTEX
from harness.properties import get_property, load_catalogue
from harness.targets import load_target
from harness.verify import verify
from robustray import FLOAT32

BAD = Path(__file__).resolve().parents[1] / "unit" / "targets" / "bad_targets.py"
FATTENED = f"{BAD}:fattened"
UNCERTIFIED = f"{BAD}:misses_uncertified"

load_catalogue()


def test_fattened_triangles_fail_clear_miss_on_the_outside_family(tmp_path) -> None:
    res = verify(
        FATTENED,
        tmp_path / "fat",
        properties=("tri.clear_miss",),
        families=("outside",),
        cases=1000,
        workers=1,
        shrink_time=2.0,
        measure=False,
    )
    row = res.row("tri.clear_miss")
    assert row["status"] == "fail" and row["violations"] > 50, row
    cx = json.loads((res.root / row["counterexamples"][0]).read_text())
    assert cx["signature"] == {"sub_claim": "outside", "face": 0}
    assert cx["shrunk"] and cx["still_violates"]


@pytest.mark.parametrize("spec", ["robustray", "mt32", "mt64", "embree", "embree-fast"])
def test_builtin_targets_pass_clear_miss_on_the_outside_family(spec) -> None:
    batch = gen("outside", {}, 0, 0, 2000, FLOAT32)
    assert batch.meta["certified"].all()
    assert get_property("tri.clear_miss").check(batch, load_target(spec)).violations == 0


def test_fattened_triangles_pass_the_families_that_stay_clear_of_the_edges() -> None:
    """Without the outside family the defect is invisible: the reason the family exists."""
    batch = gen("random", {}, 0, 0, 2000, FLOAT32)
    assert get_property("tri.clear_miss").check(batch, load_target(FATTENED)).violations == 0


# ---- rays that must hit, and rays that only look as if they must ------------------------------


class _Miss:
    precision = "float32"

    def intersect(self, origins, directions, tmax):
        n = origins.shape[0]
        return {"t": np.full(n, np.inf, np.float32), "prim": np.full(n, -1, np.int64)}


def _misses_everything(vertices, faces):
    """A target factory that answers every ray with a miss."""
    return _Miss()


def _scene(vertices, faces, origin, direction) -> CaseBatch:
    """A one-ray scene whose must_hit flag claims a crossing, whatever the geometry says."""
    f32 = np.float32
    rays = (
        np.asarray(origin, f32)[None],
        np.asarray(direction, f32)[None],
        np.full(1, np.inf, f32),
    )
    return CaseBatch.one_scene(
        "vertex", FLOAT32, np.asarray(vertices, f32), np.asarray(faces, np.int32), rays, [True]
    )


def _folded_fan() -> CaseBatch:
    """Six faces around V = 0 whose ring zigzags inside one quadrant as seen along the ray
    (-z): the projection winds 0 around V, a fold the ray only touches."""
    angles = [0.1, 0.5, 0.2, 0.6, 0.3, 0.7]
    ring = [(np.cos(a), np.sin(a), 0.25 * (k % 2)) for k, a in enumerate(angles)]
    k = len(ring)
    faces = [(0, 1 + i, 1 + (i + 1) % k) for i in range(k)]
    return _scene([(0.0, 0.0, 0.0), *ring], faces, (0, 0, 1), (0, 0, -1))


def _folded_edge() -> CaseBatch:
    """Two faces on the shared edge x = 0 (z = 0), both apexes on the +x side: the ray down
    through the edge's midpoint touches the surface without crossing it."""
    verts = [(0, -1, 0), (0, 1, 0), (1, 0, 0.5), (1, 0, -0.5)]
    return _scene(verts, [(0, 1, 2), (1, 0, 3)], (0, 0, 1), (0, 0, -1))


@pytest.mark.parametrize(
    ("prop_id", "batch", "certificate"),
    [
        ("tri.watertight_vertex", _folded_fan(), VERTEX),
        ("tri.watertight_edge", _folded_edge(), EDGE),
    ],
    ids=["folded_fan", "folded_edge"],
)
def test_a_touching_ray_flagged_must_hit_is_not_a_violation(prop_id, batch, certificate) -> None:
    f = batch.flat()
    cr = crossing(f["vertices"], batch.faces, f["origins"], f["directions"], f["tmax"])
    assert not cr.has(certificate)[0] and cr.reason[0] == FOLDED
    prop = get_property(prop_id)
    target = load_target(UNCERTIFIED)
    out = prop.check(batch, target)
    assert out.violations == 0 and out.undecided == 0
    assert prop.failure_signature(batch, target) is None
    # nor is a target that misses everything: the fold may be missed by anyone
    assert prop.check(batch, _misses_everything).violations == 0


@pytest.mark.parametrize(
    ("prop_id", "family", "params"),
    [
        ("tri.watertight_vertex", "vertex", {}),
        ("tri.watertight_vertex", "far", {"base": "vertex"}),
        ("tri.watertight_edge", "edge", {}),
        ("tri.watertight_edge", "far", {"base": "edge"}),
        ("mesh.no_leak", "inside_mesh", {"rays_per_scene": 24}),
        ("mesh.no_leak", "inside_mesh", {"mesh": "uv", "rays_per_scene": 24}),
    ],
)
def test_a_target_missing_only_uncertified_rays_passes(prop_id, family, params) -> None:
    batch = gen(family, params, 0, 0, 48, FLOAT32)
    assert get_property(prop_id).check(batch, load_target(UNCERTIFIED)).violations == 0


@pytest.mark.parametrize(
    ("prop_id", "family"),
    [("tri.watertight_vertex", "vertex"), ("tri.watertight_edge", "edge")],
)
def test_missing_a_certified_crossing_is_a_violation(prop_id, family) -> None:
    """The same target with its answers dropped: every miss of a certified crossing counts,
    and its signature carries the certificate."""
    batch = gen(family, {}, 0, 0, 8, FLOAT32)
    prop = get_property(prop_id)
    out = prop.check(batch, _misses_everything)
    assert out.violations == batch.n_cases
    kind = "vertex" if family == "vertex" else "edge"
    assert prop.failure_signature(batch.take([0]), _misses_everything) == {
        "sub_claim": "missed",
        "kind": kind,
        "certificates": kind,
    }


def test_a_fold_reached_by_shrinking_is_refused() -> None:
    """A certified vertex miss has a signature; the same fan folded has none (the miss is
    allowed), so a shrinking step from the first to the second is refused."""
    prop = get_property("tri.watertight_vertex")
    good = gen("vertex", {}, 0, 0, 1, FLOAT32)
    assert prop.failure_signature(good, _misses_everything)["kind"] == "vertex"
    assert prop.failure_signature(_folded_fan(), _misses_everything) is None
