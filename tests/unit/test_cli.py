"""The CLI group: version, help and the exit-code contract (docs/design.md section 7)."""

import subprocess
import sys

import robustray


def run(*args):
    return subprocess.run(
        [sys.executable, "-m", "harness.cli", *args], capture_output=True, text=True, timeout=120
    )


def test_version_and_help():
    out = run("--version")
    assert out.returncode == 0 and robustray.__version__ in out.stdout
    out = run("--help")
    assert out.returncode == 0 and "Exit codes" in out.stdout


def test_usage_errors_exit_1_not_2():
    # 2 means "violations found"; click's own usage-error code must not leak through.
    out = run("no-such-verb")
    assert out.returncode == 1 and "No such command" in out.stderr
    out = run("campaign", "--preset", "nope")
    assert out.returncode == 1 and "--preset" in out.stderr


def test_time_limits_must_be_finite():
    # click's FloatRange lets inf and nan through; a time limit of either has no meaning, and
    # an inf batch timeout used to make a campaign.json its own resume refused.
    for flag in ("--batch-timeout", "--time-budget", "--shrink-time", "--shrink-budget"):
        for value in ("inf", "nan"):
            out = run("campaign", flag, value, "--out", "unused-results")
            assert out.returncode == 1, (flag, value, out.stderr)
            assert flag in out.stderr and "not a finite number of seconds" in out.stderr


def test_an_operand_family_for_an_intersector_property_is_refused_up_front(tmp_path):
    # Before: the campaign ran, the row was "error" and the printed text did not say why.
    out = tmp_path / "x"
    res = run(
        "campaign", "--property", "tri.tmax", "--family", "arena_sequences", "--out", str(out)
    )
    assert res.returncode == 1
    assert "family='arena_sequences' makes operand cases, but tri.tmax checks an intersector" in (
        res.stderr
    )
    assert not out.exists()
