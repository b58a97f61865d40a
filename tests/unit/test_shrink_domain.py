"""The shrinker keeps a case's non-degeneracy (harness.families.domain)."""

import numpy as np

from harness.families import gen
from harness.families.domain import admits, features
from robustray import FLOAT32


def one(family):
    return gen(family, {}, 0, 0, 1, FLOAT32).take([0])


def test_features_of_ordinary_cases():
    f = features(one("random"))
    assert f["finite"] and f["nonzero_directions"] and f["nondegenerate_faces"]
    assert features(one("box_face"))["proper_box"]


def test_a_degeneracy_the_original_lacked_is_refused():
    case = one("random")
    keep = features(case)
    leaves = case.float_leaves()
    flat = leaves["vertices"].copy()
    flat[0, 1] = flat[0, 0]  # repeat a vertex: zero area
    assert not admits(case.with_leaves({"vertices": flat}), keep)
    zero = np.zeros_like(leaves["directions"])
    assert not admits(case.with_leaves({"directions": zero}), keep)
    assert admits(case, keep)


def test_degenerate_family_may_stay_degenerate():
    case = one("degenerate")
    keep = features(case)
    assert not keep.get("nondegenerate_faces", True)
    assert admits(case, keep)


def test_interval_picks_stay_inside_their_intervals():
    """Found in a quick preset: shrinking interval.enclosure one leaf at a time reached
    low = high = 0 with the exact pick 1 (outside), which any result 'violates'."""
    case = gen("interval_operands", {"arity": 4}, 0, 0, 1, FLOAT32).take([0])
    keep = features(case)
    assert keep["value_in_interval"] and keep["pick_in_interval"]
    leaves = case.float_leaves()
    lo, hi, pick = (leaves[k].copy() for k in ("low", "high", "pick"))
    lo[0, 2] = hi[0, 2] = np.float32(0)
    pick[0, 2] = np.float32(1)
    bad = case.with_leaves({"low": lo, "high": hi, "pick": pick})
    assert not features(bad)["pick_in_interval"]
    assert not admits(bad, keep)
    assert admits(case, keep)


def test_box_corners_stay_an_axis_aligned_box():
    """A quick preset once stored a tri.nearest 'box_face' case whose corners had shrunk to
    mostly zeros (10 of its 12 faces degenerate): the box must stay a box."""
    case = one("box_face")
    keep = features(case)
    assert keep["axis_aligned_box"] and keep["proper_box"]
    v = case.float_leaves()["vertices"].copy()
    v[0, 3, 1] = v[0, 0, 1]  # corner 3 takes corner 0's y: still pmin < pmax, not a box
    moved = case.with_leaves({"vertices": v})
    assert features(moved)["proper_box"] and not features(moved)["axis_aligned_box"]
    assert not admits(moved, keep)
