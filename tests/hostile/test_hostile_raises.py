"""A target that raises is reported by api.no_raise, one that refuses a scene by api.builds,
each narrowed to its ray with a stored counterexample; the property whose check ran the case
does not count it (before: the raise was a violation of that property, for every ray of the
raising scene, and its counterexamples replayed as "now holds"). A raise on a non-finite ray
is allowed by ``nonfinite: may_raise``."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from harness.exitcodes import OK, VIOLATIONS
from harness.families import gen
from harness.properties import BatchOutcome, Unanswered, load_catalogue
from harness.properties.scenes import Flat, SceneRunner, nonfinite_rays
from harness.replay import load_counterexample, replay
from harness.targets import load_target
from harness.verify import verify
from robustray.precision import FLOAT32

HERE = Path(__file__).resolve().parent
TARGETS = HERE / "raises_on_a_ray.py"
PLUGIN = str(HERE / "raise_plugin.py")
POISON = np.float32(0.3125)

load_catalogue()


def _target(name: str) -> str:
    return f"{TARGETS}:{name}"


def _rows(res) -> dict[str, dict]:
    return {r["id"]: r for r in res.summary["properties"]}


def _run(tmp_path, name, props, **kw):
    kw.setdefault("cases", 40)
    kw.setdefault("batch_size", 20)
    return verify(
        _target(name),
        tmp_path / "run",
        properties=tuple(props),
        workers=1,
        shrink_time=1.0,
        log=lambda m: None,
        measure=False,
        **kw,
    )


# ---- the scene runner -----------------------------------------------------------------------


def test_a_raise_is_narrowed_to_the_rays_that_cause_it():
    batch = gen("random", {"rays_per_scene": 16}, 3, 0, 64, FLOAT32)
    batch.origins[0, 3, 0] = batch.origins[2, 11, 0] = POISON
    runner = SceneRunner(batch, load_target(_target("raises_on_one_ray")))
    ans = runner.intersect(batch.origins, batch.directions, batch.tmax)
    assert np.flatnonzero(ans.raised).tolist() == [3, 2 * 16 + 11]
    assert "origin x == 0.3125" in ans.error
    # Every other ray keeps the answer mt32 gives it (the target is mt32 elsewhere).
    ref = SceneRunner(batch, load_target("mt32")).intersect(
        batch.origins, batch.directions, batch.tmax
    )
    keep = ~ans.raised
    assert np.array_equal(ans.t[keep], ref.t[keep]) and np.array_equal(
        ans.prim[keep], ref.prim[keep]
    )
    assert not ans.hit[ans.raised].any()


def test_a_raise_no_single_ray_reproduces_marks_the_whole_call():
    batch = gen("random", {"rays_per_scene": 4}, 1, 0, 8, FLOAT32)
    ans = SceneRunner(batch, load_target(_target("raises_on_pairs"))).intersect(
        batch.origins, batch.directions, batch.tmax
    )
    assert ans.raised.all()  # every part answered alone: the raise is real, no ray to blame


@pytest.mark.parametrize("name", ["raises_on_nonfinite", "may_raise_on_nonfinite"])
def test_a_raise_on_nonfinite_rays_is_excused_only_by_the_contract(name):
    batch = gen("nonfinite", {}, 1, 0, 64, FLOAT32)
    flat = Flat.of(batch)
    special = nonfinite_rays(flat.O, flat.D, flat.T)
    assert 0 < special.sum() < flat.N
    ans = SceneRunner(batch, load_target(_target(name))).intersect(
        batch.origins, batch.directions, batch.tmax
    )
    if name == "may_raise_on_nonfinite":
        assert not ans.raised.any() and np.array_equal(ans.excused, special)
    else:
        assert np.array_equal(ans.raised, special) and ans.excused is None


def test_refused_scenes_leave_the_other_scenes_built():
    batch = gen("random", {}, 1, 0, 40, FLOAT32)
    runner = SceneRunner(batch, load_target(_target("refuses_small_scenes")))
    ans = runner.intersect(batch.origins, batch.directions, batch.tmax)
    v = batch.vertices.astype(np.float64)
    f = batch.faces[0]
    doubled = np.linalg.norm(np.cross(v[:, f[1]] - v[:, f[0]], v[:, f[2]] - v[:, f[0]]), axis=1)
    assert np.array_equal(ans.refused, doubled < 1.0) and 0 < ans.refused.sum() < 40
    assert not ans.raised.any() and "too small to build" in ans.refuse_error


# ---- the batch outcome ----------------------------------------------------------------------


def test_unanswered_cases_round_trip_merge_and_remap():
    a = BatchOutcome(cases=3, unanswered={"raise": Unanswered(1, [2], "boom")})
    b = BatchOutcome(
        cases=2, violations=1, failures=[0], unanswered={"build": Unanswered(2, [0, 1], "no")}
    )
    assert BatchOutcome.from_json(a.to_json()) == a
    assert "unanswered" not in BatchOutcome(cases=1).to_json()  # old records stay as they were
    ab, ba = a.merge(b), b.merge(a)
    assert ab == ba and ab.n_unanswered == 3 and ab.cases == 5
    moved = a.remap([10, 11, 12])
    assert moved.unanswered["raise"].failures == [12]
    c = BatchOutcome(unanswered={"raise": Unanswered(1, [5], "later")})
    assert a.merge(c).unanswered["raise"].error == c.merge(a).unanswered["raise"].error == "boom"
    with pytest.raises(Exception, match="unanswered kinds"):
        BatchOutcome(unanswered={"oops": Unanswered(1, [0], None)})


# ---- campaigns --------------------------------------------------------------------------------


def test_a_target_raising_on_one_ray_fails_api_no_raise_alone(tmp_path):
    res = _run(
        tmp_path,
        "raises_on_one_ray",
        ["tri.clear_miss", "api.deterministic"],
        families=("poisoned",),
        plugins=(PLUGIN,),
    )
    rows = _rows(res)
    assert res.exit_code == VIOLATIONS
    assert rows["api.no_crash"]["status"] == "pass"
    raise_row = rows["api.no_raise"]
    # One poisoned ray per batch, two batches per property, two properties.
    assert (raise_row["status"], raise_row["violations"]) == ("fail", 4)
    for prop in ("tri.clear_miss", "api.deterministic"):
        # Before: the raising ray was a violation of the property that ran it.
        assert rows[prop]["status"] == "pass" and rows[prop]["violations"] == 0
        assert rows[prop]["cases"] == 40 - 2  # the unanswered rays are not evaluated
    assert rows["api.builds"]["status"] == "pass"
    files = raise_row["counterexamples"]
    assert len(files) == 2  # one per task
    cx = json.loads((res.root / files[0]).read_text())
    assert cx["property"] == "api.no_raise" and cx["via_property"] in (
        "tri.clear_miss",
        "api.deterministic",
    )
    assert cx["index"] == 0 and cx["target_answer"]["outcome"] == "raise"
    assert "origin x == 0.3125" in cx["target_answer"]["detail"]
    assert cx["case"]["arrays"]["origins"]["hex"][0] == float(POISON).hex()
    # The stored case replays as the same raise (before: "now holds").
    outcome = replay(
        load_counterexample(res.root / files[0], trust_file=True, plugins=(PLUGIN,)), timeout=30
    )
    assert outcome.exit_code == VIOLATIONS, outcome
    assert "still violates api.no_raise" in outcome.out[-1]
    # On another target the case is judged by the property that ran it.
    again = replay(
        load_counterexample(res.root / files[0], target="mt32", plugins=(PLUGIN,)), timeout=30
    )
    assert again.exit_code == OK, again
    assert again.out[0].startswith("the target no longer raises")


def test_a_refused_scene_is_api_builds_not_a_violation(tmp_path):
    res = _run(tmp_path, "refuses_small_scenes", ["tri.clear_miss"], families=("random",))
    rows = _rows(res)
    builds = rows["api.builds"]
    assert builds["status"] == "fail" and 0 < builds["violations"] < 40
    row = rows["tri.clear_miss"]
    assert row["violations"] == 0 and row["cases"] + builds["violations"] == 40
    assert rows["api.no_raise"]["status"] == "pass"
    cx = json.loads((res.root / builds["counterexamples"][0]).read_text())
    assert cx["via_property"] == "tri.clear_miss" and cx["target_answer"]["outcome"] == "build"
    assert "too small to build" in cx["target_answer"]["detail"]


def test_nonfinite_may_raise_is_no_api_no_raise_event(tmp_path):
    # tri.clear_miss on non-finite rays: mt32 misses them; the raising target raises on them.
    plain = _run(tmp_path / "a", "raises_on_nonfinite", ["tri.clear_miss"], families=("nonfinite",))
    assert _rows(plain)["api.no_raise"]["status"] == "fail"
    allowed = _run(
        tmp_path / "b", "may_raise_on_nonfinite", ["tri.clear_miss"], families=("nonfinite",)
    )
    rows = _rows(allowed)
    assert rows["api.no_raise"]["status"] == "pass" and rows["api.no_raise"]["violations"] == 0
    assert rows["tri.clear_miss"]["cases"] == 40 and rows["tri.clear_miss"]["violations"] == 0
    assert allowed.exit_code == OK
