"""``robustray bench``: runs on a tiny budget and reports positive rates (no timing asserted)."""

import json
import re
import subprocess
import sys

import pytest
from click.testing import CliRunner

from harness import bench as bench_lib
from harness.commands import bench as bench_mod


def run(*args, timeout=300):
    return subprocess.run(
        [sys.executable, "-m", "harness.cli", "bench", *args],
        capture_output=True,
        text=True,
        timeout=timeout,
    )


def _rate(text: str) -> float:
    return float(text.replace(",", ""))


def test_campaign_one_property_tiny_budget(tmp_path):
    out = tmp_path / "b"
    res = run(
        "campaign",
        "--property",
        "tri.tmax",
        "--cases",
        "200",
        "--runs",
        "2",
        "--workers",
        "1",
        "--out",
        str(out),
    )
    assert res.returncode == 0, res.stderr
    row = next(line for line in res.stdout.splitlines() if line.startswith("tri.tmax "))
    # property  status  cases  check s  check cases/s  wall s  wall cases/s
    _, status, cases, check_s, check_rate, wall_s, wall_rate = row.split()
    assert status == "pass"
    assert int(cases) == 200
    assert float(check_s) > 0 and float(wall_s) > 0
    assert _rate(check_rate) > 0 and _rate(wall_rate) > 0
    m = re.search(r"standard-batch throughput: ([\d,]+) rays/s", res.stdout)
    assert m and _rate(m.group(1)) > 0
    assert "total wall time" in res.stdout and "load average" in res.stdout
    # The stored figures agree with the runner's own records: both runs, 200 cases each,
    # the same count the summary reports.
    data = json.loads((out / "bench.json").read_text())
    (prop,) = data["properties"]
    assert prop["cases"] == [200, 200] and len(prop["wall_seconds"]) == 2
    for r in range(2):
        summary = json.loads((out / f"run{r}" / "tri.tmax" / "summary.json").read_text())
        (srow,) = [x for x in summary["properties"] if x["id"] == "tri.tmax"]
        assert srow["cases"] == 200
        # The seeded throughput kept the runner from measuring it again.
        tp = json.loads((out / f"run{r}" / "tri.tmax" / "throughput.json").read_text())
        assert tp["targets"]["robustray"] == data["throughput"]


def test_campaign_bad_arguments_exit_1():
    res = run("campaign", "--property", "tri.no_such_property", "--cases", "10")
    assert res.returncode == 1
    assert "tri.no_such_property" in res.stderr
    res = run("campaign", "--cases", "0")
    assert res.returncode == 1 and "--cases" in res.stderr


def test_applicable_properties_of_robustray():
    props = bench_lib.applicable_properties("robustray")
    # Runner-level properties are reported, never scheduled; reference-level ones apply to
    # the built-in target.
    assert "api.no_crash" not in props and "api.no_hang" not in props
    assert "tri.watertight_edge" in props and "gamma.bound" in props


def test_throughput_of_unusable_target_exits_3(tmp_path):
    bad = tmp_path / "bad_target.py"
    bad.write_text("raise RuntimeError('cannot build')\n")
    res = run("throughput", f"{bad}:factory", "--repeats", "1")
    assert res.returncode == 3
    assert "measurement failed" in res.stderr


def test_script_verbs_run_the_checkout_script():
    res = run("families", "--help", timeout=120)
    assert res.returncode == 0, res.stderr
    assert "usage" in res.stdout.lower()


def test_script_verb_without_checkout_says_so(monkeypatch):
    monkeypatch.setattr(bench_mod, "bench_dir", lambda: None)
    res = CliRunner().invoke(bench_mod.bench, ["kernels"])
    assert res.exit_code == 1
    assert "bench/kernels.py is not available" in res.output
    assert "source checkout" in res.output


def test_timing_medians():
    t = bench_lib.PropertyTiming(
        "p",
        "robustray",
        cases=[100, 100, 100],
        check_seconds=[1.0, 4.0, 2.0],
        wall_seconds=[5.0, 1.0, 10.0],
    )
    assert t.check_rate == 50.0 and t.wall_rate == 20.0
    table = bench_lib.format_timings([t])
    assert "50" in table.splitlines()[2] and "20" in table.splitlines()[2]


def test_numba_comparison_script_checks_both_kernels_agree_or_says_numba_is_missing(tmp_path):
    """bench/numba_dd.py compares the oracle's numpy DD filter with a numba kernel of the same
    operations; it times them only after checking they agree bit for bit (exit 2 if not)."""
    import importlib.util
    from pathlib import Path

    script = Path(__file__).resolve().parents[2] / "bench" / "numba_dd.py"
    out = tmp_path / "nb.json"
    res = subprocess.run(
        [sys.executable, str(script), "--n", "64", "300", "--runs", "1", "--json", str(out)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    if importlib.util.find_spec("numba") is None:
        assert res.returncode == 1 and "numba is not installed" in res.stderr, res.stderr
        return
    assert res.returncode == 0, res.stderr
    rows = json.loads(out.read_text())["rows"]
    assert [r["n"] for r in rows] == [64, 300] and all(r["ratio"] > 0 for r in rows)


@pytest.mark.parametrize(
    ("prop", "extra"),
    [("float.next_up_down", []), ("tri.clear_miss", ["--target", "robustray"])],
    ids=["reference", "intersector"],
)
def test_ab_script_times_both_trees_in_alternating_rounds(prop, extra):
    """bench/ab.py exports a revision and times the same check in it and in this tree, round
    by round (here HEAD against this tree: both import and check, rates positive), an
    intersector-level property on the target named by --target."""
    from pathlib import Path

    root = Path(__file__).resolve().parents[2]
    res = subprocess.run(
        [
            sys.executable,
            str(root / "bench" / "ab.py"),
            "HEAD",
            "--property",
            prop,
            "--cases",
            "200",
            "--rounds",
            "2",
            *extra,
        ],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=root,
    )
    assert res.returncode == 0, res.stderr
    rounds = re.findall(r"round \d+: this tree ([\d,]+), HEAD ([\d,]+) cases/s", res.stdout)
    assert len(rounds) == 2 and all(_rate(a) > 0 and _rate(b) > 0 for a, b in rounds)
    spread = re.search(
        r"ratio this tree / HEAD: median (\d+\.\d+) over 2 \(rounds (\d+\.\d+) to "
        r"(\d+\.\d+), ([012]) within 0.05 of the median\)",
        res.stdout,
    )
    assert spread, res.stdout
    median, low, high = (float(spread[k]) for k in (1, 2, 3))
    assert low <= median <= high


def test_shrink_script_shrinks_each_counterexample_joined_and_alone(tmp_path):
    """bench/shrink.py shrinks stored counterexamples again both ways (here the golden
    campaign's, every fourth): both runs of a case that reaches its fixpoint end at the same
    simplicity, since joining changes how candidates are judged, not which step is taken."""
    from pathlib import Path

    root = Path(__file__).resolve().parents[2]
    out = tmp_path / "shrink.json"
    res = subprocess.run(
        [
            sys.executable,
            str(root / "bench" / "shrink.py"),
            str(root / "tests" / "golden" / "expected" / "campaign"),
            "--every",
            "4",
            "--shrink-time",
            "30",
            "--out",
            str(out),
        ],
        capture_output=True,
        text=True,
        timeout=600,
        cwd=root,
    )
    assert res.returncode == 0, res.stderr
    rows = json.loads(out.read_text())
    assert len(rows) == 3
    for row in rows:
        joined, alone = row["joined"], row["alone"]
        assert joined["fixpoint"] and alone["fixpoint"]
        assert (joined["bits"], joined["nonzero"]) == (alone["bits"], alone["nonzero"])
        assert joined["checks"] > 0 and alone["checks"] > 0
    assert re.search(r"wall ratio alone / joined: \d+\.\d+ over 3 cases", res.stdout)


def test_properties_script_counts_memory_requests():
    """bench/properties.py states the memory properties' rate in requests: an allocation
    per ``arena_sequences`` request, and ``requests_per_element`` (offsets, reads, writes)
    per element of a ``blocked_arrays`` case; other properties count none."""
    import importlib.util
    from pathlib import Path

    from harness.families import gen
    from harness.properties import load_catalogue
    from robustray.precision import FLOAT32

    root = Path(__file__).resolve().parents[2]
    spec = importlib.util.spec_from_file_location(
        "bench_properties", root / "bench" / "properties.py"
    )
    assert spec is not None and spec.loader is not None
    script = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = script  # its dataclasses look their module up there
    try:
        spec.loader.exec_module(script)
    finally:
        del sys.modules[spec.name]
    reg = load_catalogue()
    blocked = gen("blocked_arrays", {}, 0, 0, 40, FLOAT32)
    elements = int((blocked.arrays["u_res"].astype(int) * blocked.arrays["v_res"]).sum())
    assert elements > 40
    assert script._requests(reg["blocked.indexing"], blocked) == elements
    assert script._requests(reg["blocked.roundtrip"], blocked) == 3 * elements
    arena = gen("arena_sequences", {}, 0, 0, 40, FLOAT32)
    assert script._requests(reg["arena.reuse"], arena) == arena.arrays["bytes"].size > 40
    operands = gen("interval_operands", {}, 0, 0, 40, FLOAT32)
    assert script._requests(reg["interval.enclosure"], operands) == 0


def test_campaign_script_splits_worker_time_by_memory_group(tmp_path):
    """bench/campaign.py's deep summary: per-property cases and check seconds from a
    campaign's results.jsonl, the worker time of arena.*, blocked.* and the rest adding up
    to the total."""
    from pathlib import Path

    props = ["arena.reuse", "blocked.indexing", "float.next_up_down"]
    args = [f"--property={p}" for p in props]
    res = subprocess.run(
        [sys.executable, "-m", "harness.cli", "campaign", *args, "--cases", "100"]
        + ["--workers", "1", "--out", str(tmp_path / "c")],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert res.returncode == 0, res.stderr
    sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "bench"))
    try:
        import campaign as script
    finally:
        sys.path.pop(0)
    rows, groups, total = script.worker_time(tmp_path / "c")
    assert sorted(rows) == props
    assert all(r["cases"] == 100 and r["check_seconds"] > 0 for r in rows.values())
    assert sorted(groups) == ["arena.*", "blocked.*", "the other properties"]
    assert groups["arena.*"] == rows["arena.reuse"]["check_seconds"]
    assert abs(sum(groups.values()) - total) < 1e-9
