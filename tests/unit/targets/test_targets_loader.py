"""Loading targets by spec, capability discovery, and the validation of their answers."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap

import numpy as np
import pytest
from targets_helpers import BAD_TARGETS, REPO, bad, one_triangle, rays

from harness.targets import TargetInfo, TargetRaised, TargetUnusable, load_target, parse_spec
from harness.targets.validation import validate_intersect, validate_occluded
from robustray.errors import InvalidArgument

HIT_AND_MISS = rays([[0.25, 0.25, 1], [2, 2, 1]], [[0, 0, -1]] * 2, [10, 10])


# ---- spec parsing and loading -------------------------------------------------------------


@pytest.mark.parametrize(
    ("spec", "kind"),
    [
        ("mt32", "builtin"),
        ("c:build/librt.so", "c"),
        ("pkg.mod:factory", "module"),
        ("dir/file.py:factory", "file"),
        ("file.py:Class.create", "file"),
    ],
)
def test_parse_spec_kinds(spec, kind):
    assert parse_spec(spec)[0] == kind


@pytest.mark.parametrize("spec", ["nonsense", "", "mod:", ":attr"])
def test_bad_spec_names_the_forms(spec):
    with pytest.raises(InvalidArgument, match="built-in name .*mt32.*module:factory"):
        load_target(spec)


def test_module_spec_loads_and_records_versions():
    info = load_target("harness.targets.mt64:factory")
    assert info.kind == "module" and info.name == "mt64" and info.precision == "float64"
    assert info.capabilities == {"occluded", "barycentrics"}
    json.dumps(info.to_json())  # the environment record is JSON


def test_record_round_trips_through_json_without_its_factory():
    info = load_target("harness.targets.mt64:factory")
    back = TargetInfo.from_json(json.loads(json.dumps(info.to_json())))
    fields = ("spec", "name", "capabilities", "builtin", "precision", "kind", "version")
    assert {k: getattr(back, k) for k in fields} == {k: getattr(info, k) for k in fields}
    assert back.factory is None
    with pytest.raises(InvalidArgument, match="has no factory.*load_target"):
        back.build(*one_triangle())


def test_builtin_defaults_to_the_robustray_spec():
    assert TargetInfo("robustray", "robustray").builtin is True
    assert TargetInfo("mt32", "mt32").builtin is False
    assert TargetInfo("plugin-target", "p", builtin=True).builtin is True
    assert load_target("robustray").builtin and not load_target("mt32").builtin


def test_file_spec_loads_without_leaving_its_dir_on_sys_path():
    before = list(sys.path)
    info = load_target(f"{BAD_TARGETS}:minimal")
    assert sys.path == before
    assert info.kind == "file" and info.spec == f"{BAD_TARGETS}:minimal"
    assert info.version["sha256"] and info.version["file"] == str(BAD_TARGETS)


def test_relative_file_spec_is_normalised_to_an_absolute_path(monkeypatch):
    monkeypatch.chdir(REPO)
    info = load_target("tests/unit/targets/bad_targets.py:minimal", probe=False)
    assert info.spec == f"{BAD_TARGETS}:minimal"
    assert info.capabilities is None


def test_capabilities_are_discovered():
    info = load_target(bad("minimal"))
    assert info.capabilities == frozenset()
    assert info.precision is None and info.name == "minimal"  # the attribute, never a file path


def test_info_is_a_factory():
    info = load_target("mt32")
    assert info(*one_triangle()).intersect(*HIT_AND_MISS)["prim"].tolist() == [0, -1]


@pytest.mark.parametrize(
    ("spec", "message"),
    [
        ("no_such_module_xyz:factory", "does not import: ModuleNotFoundError"),
        ("harness.targets.mt32:nope", "has no attribute 'nope'; callables it defines: .*factory"),
        ("harness.targets.mt32:name", "'name' is 'mt32' .*not a callable factory"),
        ("/nonexistent/dir/t.py:factory", "does not exist"),
        (bad("raises_on_build"), "does not build: its factory raised RuntimeError .*planted"),
        (bad("no_intersect"), "has no intersect\\(origins, directions, tmax\\) method"),
        (bad("half_precision"), "precision='float16'; expected 'float32' or 'float64'"),
        (bad("raises_on_intersect") + "X", "has no attribute"),
    ],
)
def test_unusable_targets_say_why(spec, message):
    with pytest.raises(TargetUnusable, match=message):
        load_target(spec)


def test_a_file_that_fails_to_import_is_unusable_with_the_cause(tmp_path):
    broken = tmp_path / "broken.py"
    broken.write_text("import numpy as np\nraise ImportError('planted: needs libfoo')\n")
    with pytest.raises(TargetUnusable, match="does not import: ImportError: planted") as err:
        load_target(f"{broken}:factory")
    assert isinstance(err.value.__cause__, ImportError)
    assert str(tmp_path) not in sys.path


def test_a_file_may_import_its_siblings_while_it_loads(tmp_path):
    (tmp_path / "sibling_helper_xyz.py").write_text("from harness.targets.mt32 import factory\n")
    (tmp_path / "tgt.py").write_text("from sibling_helper_xyz import factory\n")
    assert load_target(f"{tmp_path / 'tgt.py'}:factory").name == "mt32"


# ---- output validation --------------------------------------------------------------------


@pytest.mark.parametrize(
    ("name", "message"),
    [
        (
            "wrong_shape",
            r"returned 't' of shape \(2, 1\) and dtype float64; expected \(2,\) "
            "float: one distance per ray",
        ),
        ("missing_prim", "lacks 'prim'"),
        ("float_prim", r"'prim' of shape \(2,\) and dtype float64; expected \(2,\) signed"),
        ("not_a_mapping", "expected a mapping with keys 't' and 'prim'"),
        ("half_miss", "t=inf with prim=0 at ray 1; a miss is t=\\+inf together with prim=-1"),
        (
            "prim_out_of_range",
            r"prim=1 at ray 0; expected -1 \(a miss\) or a face index in "
            r"\[0, 1\)",
        ),
        ("lone_b1", "returned 'b1' without 'b2'"),
        (
            "int_occluded",
            r"occluded\(\) returned shape \(2,\) and dtype int8; expected \(2,\) "
            "bool",
        ),
    ],
)
def test_form_errors_are_unusable_with_a_clear_message(name, message):
    with pytest.raises(TargetUnusable, match=message):
        load_target(bad(name))


@pytest.mark.parametrize(
    "name", ["nan_hit", "ignores_tmax", "behind_origin", "farthest_hit", "raises_on_intersect"]
)
def test_behaviour_defects_load_fine(name):
    """Wrong answers of the right form are for the properties, not the validation."""
    info = load_target(bad(name))
    assert info.capabilities == {"barycentrics"}


def _answers(name, origins, directions, tmax, faces=None):
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, -1], [1, 0, -1], [0, 1, -1]], np.float32)
    f = np.array([[0, 1, 2], [3, 4, 5]] if faces is None else faces, np.int32)
    scene = load_target(bad(name), probe=False).build(v, f)
    return scene.intersect(*rays(origins, directions, tmax))


def test_planted_behaviour_defects_pass_validation_and_show():
    down = [[0, 0, -1]]
    nan = _answers("nan_hit", [[np.nan, 0.2, 1]], down, [10])
    assert nan["prim"].tolist() == [0] and nan["t"].tolist() == [1]
    far = _answers("ignores_tmax", [[0.2, 0.2, 1]], down, [0.5])
    assert far["prim"].tolist() == [0]
    behind = _answers("behind_origin", [[0.2, 0.2, 1]], [[0, 0, 1]], [10])
    assert behind["prim"].tolist() == [0] and behind["t"].tolist() == [-1]
    farthest = _answers("farthest_hit", [[0.2, 0.2, 1]], down, [10])
    assert farthest["prim"].tolist() == [1] and farthest["t"].tolist() == [2]


def test_nan_t_on_a_hit_passes_validation():
    res = validate_intersect({"t": np.array([np.nan]), "prim": np.array([0])}, 1, 1)
    assert np.isnan(res["t"][0])


def test_validation_drops_extra_keys_and_accepts_lists():
    res = validate_intersect({"t": [1.0, np.inf], "prim": [0, -1], "normal": None}, 2, 1)
    assert set(res) == {"t", "prim"}


def test_validate_occluded_wants_a_bool_array():
    assert validate_occluded([True, False], 2).tolist() == [True, False]
    with pytest.raises(TargetUnusable, match=r"occluded\(\) returned None"):
        validate_occluded(None, 2)


def test_a_raise_on_one_batch_is_target_raised_not_unusable():
    scene = load_target(bad("raises_on_intersect")).build(*one_triangle())
    with pytest.raises(TargetRaised, match="raised ValueError in intersect.* 1 rays: planted"):
        scene.intersect(*rays([[0.2, 0.2, 1]], [[0, 0, -1]], [7]))


def test_targets_cannot_corrupt_the_callers_arrays():
    scene = load_target(bad("writes_inputs")).build(*one_triangle())
    o, d, t = HIT_AND_MISS
    keep = o.copy(), d.copy(), t.copy()
    scene.intersect(o, d, t)
    for a, b in zip((o, d, t), keep, strict=True):
        np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (
            (np.zeros((2, 3)), np.zeros((2, 3), np.float32), np.zeros(2, np.float32)),
            "origins has dtype float64; targets take float32",
        ),
        (
            (np.zeros((2, 3), np.float32), np.zeros((2, 2), np.float32), np.zeros(2, np.float32)),
            r"directions=array\(shape=\(2, 2\), dtype=float32\) must have shape \(N, 3\)",
        ),
        (
            (np.zeros((2, 3), np.float32), np.zeros((2, 3), np.float32), np.zeros(3, np.float32)),
            "origins has 2 rows, directions 2 and tmax 3",
        ),
        (
            ([[0, 0, 0]], np.zeros((1, 3), np.float32), np.zeros(1, np.float32)),
            "origins=.* must be a numpy float32 array",
        ),
    ],
)
def test_bad_rays_are_invalid_arguments(args, message):
    scene = load_target("mt32").build(*one_triangle())
    with pytest.raises(InvalidArgument, match=message):
        scene.intersect(*args)


def test_bad_scenes_are_invalid_arguments():
    info = load_target("mt32", probe=False)
    v, f = one_triangle()
    with pytest.raises(InvalidArgument, match="faces holds vertex index 3; expected .*\\[0, 3\\)"):
        info.build(v, f + 1)
    with pytest.raises(InvalidArgument, match="faces=.* must be a numpy int32 array"):
        info.build(v, f.astype(np.int64))
    with pytest.raises(InvalidArgument, match="targets take float32"):
        info.build(v.astype(np.float64), f)


def test_a_hanging_target_hangs_only_on_nan(tmp_path):
    """The planted hang is real (so api.no_hang has something to catch) and input-specific."""
    script = textwrap.dedent(
        f"""
        import sys, numpy as np
        from harness.targets import load_target
        scene = load_target({bad("hangs_on_nan")!r}).build(
            np.array([[0,0,0],[1,0,0],[0,1,0]], np.float32), np.array([[0,1,2]], np.int32))
        o = np.array([[0.2, 0.2, float(sys.argv[1])]], np.float32)
        scene.intersect(o, np.array([[0,0,-1]], np.float32), np.array([10], np.float32))
        """
    )
    run = [sys.executable, "-c", script]
    assert subprocess.run([*run, "1"], timeout=60, capture_output=True).returncode == 0
    with pytest.raises(subprocess.TimeoutExpired):
        subprocess.run([*run, "nan"], timeout=3, capture_output=True)
