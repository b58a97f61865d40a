"""The pytest plugin, run by pytest's own pytester in subprocesses (a fresh pytest each time).

No ``-p`` option is passed: the plugin is found through its pytest11 entry point, as in a
user's environment. Targets are files written into the pytester directory
(:func:`verify_helpers.write_target`): a correct one and one planted bad (drops the hits with
barycentric b1 < 0.25); the property is the helper plugin's ``vh.must_hit``.
"""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path

import pytest
from verify_helpers import PLUGIN, PROP, write_target

from harness.campaign.registry import import_plugins
from harness.properties import REGISTRY

pytest_plugins = ["pytester"]

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"

INNER = f"""
import json
import pytest

PLUGIN = {PLUGIN!r}
PROP = {PROP!r}


def test_fixture_good(robustray_verify):
    result = robustray_verify("good.py:factory", [PROP], plugins=[PLUGIN])
    assert result.passed and result.summary["verdict"] == "pass"


def test_fixture_bad(robustray_verify):
    robustray_verify("bad.py:factory", [PROP], plugins=[PLUGIN])


def test_fixture_check_false(robustray_verify):
    result = robustray_verify("bad.py:factory", PROP, plugins=PLUGIN, check=False)
    assert not result.passed and result.exit_code == 2
    assert result.counterexamples and all(p.is_file() for p in result.counterexamples)


@pytest.mark.robustray(target="bad.py:factory", properties=[PROP], plugins=[PLUGIN])
def test_marker_bad(robustray_result):
    open("marker_bad_body_ran", "w").close()


@pytest.mark.robustray("good.py:factory", properties=PROP, plugins=PLUGIN, cases=999)
def test_marker_good(robustray_result):
    (row,) = [r for r in robustray_result.summary["properties"] if r["id"] == PROP]
    # --robustray-cases overrides the marker's cases; --robustray-seed sets the seed.
    json.dump({{"cases": row["cases"], "seed": robustray_result.summary["seed"]}},
              open("marker_good.json", "w"))


@pytest.mark.robustray(properties=[PROP])
def test_marker_without_target(robustray_result):
    pass
"""


@pytest.fixture
def project(pytester):
    write_target(pytester.path, 0.0, "good.py")
    write_target(pytester.path, 0.25, "bad.py")
    pytester.makepyfile(test_inner=INNER)
    return pytester


def _failure_section(output: str, name: str) -> str:
    parts = re.split(r"^_{3,} (\S+) _{3,}$", output, flags=re.M)
    sections = dict(zip(parts[1::2], parts[2::2], strict=True))
    return sections[name]


# About 50 s: a whole pytest session running verify on two targets; the fixture, marker and
# options are covered by the quicker tests beside it.
@pytest.mark.slow
def test_fixture_and_marker_pass_good_and_fail_bad_readably(project):
    res = project.runpytest_subprocess(
        "--robustray-cases",
        "123",
        "--robustray-seed",
        "5",
        "--robustray-workers",
        "1",
        "-p",
        "no:cacheprovider",
    )
    res.assert_outcomes(passed=3, failed=2, errors=1)
    out = res.stdout.str()
    assert re.search(r"FAILED test_inner.py::test_fixture_bad\b", out)
    assert re.search(r"FAILED test_inner.py::test_marker_bad\b", out)
    assert re.search(r"ERROR test_inner.py::test_marker_without_target\b", out)
    assert "needs target=..." in out

    for name in ("test_fixture_bad", "test_marker_bad"):
        text = _failure_section(out, name)
        # The target by its label, never its file path; the runner's rows (api.no_crash,
        # api.no_hang, api.no_raise, api.builds, api.fp_environment) beside the property.
        assert "robustray: target 'factory': 1 of 6 properties failed" in text
        assert "(seed 5, 123 cases/property" in text
        # violations, then 0 convention events and 0 undecided
        row = re.search(rf"^\s+{re.escape(PROP)}\s+fail\s+123\s+(\d+)\s+0\s+0\s*$", text, re.M)
        assert row is not None, text
        assert int(row.group(1)) > 0
        # A readable message, not a traceback into the harness.
        assert "Traceback" not in text and "harness/pytest_plugin.py" not in text
        paths = re.findall(r"^\s+(?:first|worst): (/\S+\.json)$", text, re.M)
        assert paths and "robustray replay FILE" in text
        for p in paths:
            data = json.loads(Path(p).read_text())
            assert data["property"] == PROP and data["target"] == "bad.py:factory"
            assert data["replay"].startswith("robustray replay ")

    # The marker's failure is the test's failure (call phase): the body never ran.
    assert not (project.path / "marker_bad_body_ran").exists()
    good = json.loads((project.path / "marker_good.json").read_text())
    assert good == {"cases": 123, "seed": 5}


PROFILE_TEST = """
from hypothesis import settings

def test_profile():
    with open("profile.txt", "w") as f:
        f.write(settings.get_current_profile_name())
"""


@pytest.mark.parametrize(
    ("args", "expected"),
    [
        ((), "default"),  # installed everywhere: it leaves hypothesis alone unless asked
        (("--robustray-profile", "ci"), "ci"),
        (("--robustray-profile", "deep"), "campaign"),
        (("--robustray-profile", "deep", "--hypothesis-profile", "dev"), "dev"),
    ],
)
def test_profile_option_loads_the_hypothesis_profile(pytester, monkeypatch, args, expected):
    # Hypothesis loads its own "ci" profile when it sees a CI variable (CI=true in our CI):
    # the subprocess must not see them, or "default" would read "ci".
    from hypothesis._settings import _CI_VARS

    for key in _CI_VARS:
        monkeypatch.delenv(key, raising=False)
    pytester.makeconftest("import harness.profiles  # registers dev, ci, campaign\n")
    pytester.makepyfile(test_p=PROFILE_TEST)
    res = pytester.runpytest_subprocess(*args, "-p", "no:cacheprovider")
    res.assert_outcomes(passed=1)
    assert (pytester.path / "profile.txt").read_text() == expected


def test_options_are_listed_and_validated(pytester):
    res = pytester.runpytest_subprocess("--help")
    out = res.stdout.str()
    for opt in (
        "--robustray-profile",
        "--robustray-cases",
        "--robustray-seed",
        "--robustray-workers",
        "--robustray-out",
    ):
        assert opt in out
    res = pytester.runpytest_subprocess("--robustray-cases", "0")
    assert res.ret != 0
    assert "--robustray-cases=0 must be at least 1" in res.stderr.str()
    res = pytester.runpytest_subprocess("--robustray-profile", "nightly")
    assert res.ret != 0 and "invalid choice" in res.stderr.str()


def test_out_option_keeps_results_for_ci_artifacts(project, tmp_path):
    keep = tmp_path / "artifacts"
    res = project.runpytest_subprocess(
        "--robustray-out",
        str(keep),
        "--robustray-cases",
        "50",
        "--robustray-workers",
        "1",
        "-p",
        "no:cacheprovider",
        "-k",
        "test_fixture_bad",
    )
    res.assert_outcomes(failed=1)
    (run,) = list(keep.glob("*/run1"))
    assert "test_fixture_bad" in run.parent.name
    summary = json.loads((run / "summary.json").read_text())
    assert summary["verdict"] == "fail" and summary["cases_per_property"] == 50
    assert list((run / "counterexamples").glob("*.json"))


@pytest.mark.slow
def test_the_example_file_runs(pytester):
    """examples/test_my_intersector.py against the real property catalogue (slow: ~30 s)."""
    import_plugins(())
    needed = {"tri.interior_hit", "tri.tmax", "ray.nonfinite", "tri.watertight_vertex"}
    missing = needed - set(REGISTRY)
    if missing:
        pytest.skip(f"the property catalogue does not define {sorted(missing)} yet")
    for name in ("test_my_intersector.py", "python_intersector.py"):
        shutil.copy(EXAMPLES / name, pytester.path / name)
    res = pytester.runpytest_subprocess(
        "test_my_intersector.py",
        "--robustray-cases",
        "100",
        "--robustray-profile",
        "ci",
        "-p",
        "no:cacheprovider",
    )
    res.assert_outcomes(passed=2, xfailed=1)


def test_a_name_shared_by_two_tables_of_settings_means_the_same_setting():
    """Run profiles, hypothesis profiles and campaign presets are three tables; where a name
    stands in two of them, it names the same setting (the run profile composes it)."""
    from harness.campaign import PRESETS
    from harness.profiles import HYPOTHESIS_PROFILES
    from harness.pytest_plugin import DEFAULT_RUN_PROFILE, RUN_PROFILES

    assert not set(HYPOTHESIS_PROFILES) & set(PRESETS)
    assert DEFAULT_RUN_PROFILE in RUN_PROFILES
    for name, prof in RUN_PROFILES.items():
        assert prof.preset in PRESETS and prof.hypothesis in HYPOTHESIS_PROFILES, name
        if name in HYPOTHESIS_PROFILES:
            assert prof.hypothesis == name
        if name in PRESETS:
            assert prof.preset == name
