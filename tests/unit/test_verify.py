"""``robustray verify`` end to end: the runner, the verdicts, the files, the exit codes.

The badly behaved targets of tests/unit/targets/ are each reported under the property their
defect violates, with a shrunk counterexample on disk, and the run always finishes. Budgets
are tiny; the figures at real budgets are in README.md ("Findings").
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from click.testing import CliRunner

from harness.cli import main
from harness.results import PropertyRow
from harness.verify import verdicts, verify, verify_properties

HERE = Path(__file__).parent
BAD = HERE / "targets" / "bad_targets.py"
PLUGIN = str(HERE / "verify_support" / "planted_family.py")


def bad(name: str) -> str:
    return f"{BAD}:{name}"


def run(tmp_path, target, props, **kw):
    kw.setdefault("cases", 200)
    kw.setdefault("workers", 2)
    kw.setdefault("shrink_time", 1.0)
    kw.setdefault("measure", False)  # the verdicts are tested here, not the throughput
    return verify(target, tmp_path / "out", properties=tuple(props), log=lambda _m: None, **kw)


def counterexample(res, prop_id) -> dict:
    row = res.row(prop_id)
    assert row["counterexamples"], f"{prop_id} has no counterexample"
    return json.loads((res.root / row["counterexamples"][0]).read_text())


def test_verify_suite_is_every_intersector_property():
    ids = verify_properties("verify")
    assert "tri.watertight_edge" in ids and "spawn.self_hit_rate" in ids
    assert "api.no_crash" not in ids  # reported by the runner, not scheduled
    assert verify_properties("all") is None


@pytest.mark.parametrize(
    ("target", "prop_id", "family"),
    [
        ("nan_hit", "ray.nonfinite", "nonfinite"),
        ("ignores_tmax", "tri.tmax", "random"),
        ("behind_origin", "tri.behind_origin", "random"),
        ("farthest_hit", "tri.nearest", "box_face"),
    ],
)
def test_bad_target_fails_its_property_with_a_shrunk_counterexample(
    tmp_path, target, prop_id, family
):
    res = run(tmp_path, bad(target), [prop_id, "tri.clear_miss"], families=(family,))
    assert res.exit_code == 2
    assert res.row(prop_id)["status"] == "fail"
    # Every defect is planted in an otherwise correct float64 Moller-Trumbore.
    assert res.row("tri.clear_miss")["status"] == "pass"
    cx = counterexample(res, prop_id)
    assert cx["property"] == prop_id and cx["still_violates"] is True
    assert cx["oracle_answer"]["violated"] is True
    assert len(cx["case"]["arrays"]["tmax"]["hex"]) == 1  # one ray
    for name in ("api.no_crash", "api.no_hang"):
        assert res.row(name)["status"] == "pass"
    written = json.loads((res.root / "verify.json").read_text())
    assert written["exit_code"] == 2
    assert (res.root / "summary.json").exists()


def test_a_target_that_raises_is_reported_with_the_exception(tmp_path):
    res = run(
        tmp_path,
        bad("raises_on_intersect"),
        ["tri.clear_miss"],
        cases=40,
        plugins=(PLUGIN,),
        families=("planted",),
    )
    assert res.exit_code == 2
    # The raise is api.no_raise's, narrowed to the one ray with tmax 7; tri.clear_miss does
    # not count that ray.
    row = res.row("api.no_raise")
    assert row["status"] == "fail" and row["violations"] >= 1
    assert res.row("tri.clear_miss")["violations"] == 0
    cx = counterexample(res, "api.no_raise")
    assert cx["via_property"] == "tri.clear_miss"
    assert "tmax == 7" in cx["target_answer"]["detail"]
    assert cx["case"]["arrays"]["tmax"]["hex"] == [float(7).hex()]


def test_a_target_that_hangs_on_nan_is_an_api_no_hang_failure(tmp_path):
    res = run(
        tmp_path, bad("hangs_on_nan"), ["ray.nonfinite"], cases=4, batch_size=4, batch_timeout=1.0
    )
    assert res.exit_code == 2
    hang = res.row("api.no_hang")
    assert hang["status"] == "fail" and hang["counterexamples"]
    cx = json.loads((res.root / hang["counterexamples"][0]).read_text())
    arrays = cx["case"]["arrays"]
    values = arrays["origins"]["hex"] + arrays["directions"]["hex"]
    assert "nan" in values  # narrowed to a ray holding the NaN


def test_a_c_target_that_segfaults_is_an_api_no_crash_failure(tmp_path):
    cc = shutil.which("cc")
    if cc is None:
        pytest.skip("no C compiler 'cc' on PATH")
    lib = tmp_path / "librr_segv13.so"
    subprocess.run(
        [
            cc,
            "-O2",
            "-fPIC",
            "-shared",
            "-ffp-contract=off",
            "-o",
            str(lib),
            str(HERE / "targets" / "bad_c" / "rr_segv13.c"),
            "-lm",
        ],
        check=True,
    )
    res = run(
        tmp_path, f"c:{lib}", ["tri.clear_miss"], cases=40, plugins=(PLUGIN,), families=("planted",)
    )
    assert res.exit_code == 2
    crash = res.row("api.no_crash")
    assert crash["status"] == "fail" and crash["counterexamples"]
    cx = json.loads((res.root / crash["counterexamples"][0]).read_text())
    assert float(13).hex() in cx["case"]["arrays"]["origins"]["hex"]
    assert res.row("tri.clear_miss")["status"] == "pass"  # the other rays were still judged


def test_a_target_of_the_wrong_shape_is_unusable(tmp_path):
    res = run(tmp_path, bad("wrong_shape"), ["tri.clear_miss"], cases=20)
    assert res.exit_code == 3
    assert res.campaign.unusable


def test_cli_verify_prints_the_table_and_exits_0_on_a_clean_target(tmp_path):
    out = tmp_path / "res"
    r = CliRunner().invoke(
        main,
        [
            "verify",
            "mt64",
            "--cases",
            "60",
            "--workers",
            "1",
            "--shrink-time",
            "1",
            "--property",
            "tri.watertight_edge",
            "--property",
            "tri.clear_miss",
            "--out",
            str(out),
        ],
    )
    assert r.exit_code == 0, r.output
    assert "tri.watertight_edge" in r.output and "verdict: pass" in r.output
    assert json.loads((out / "verify.json").read_text())["exit_code"] == 0


def test_cli_verify_html_is_the_report(tmp_path):
    out, page = tmp_path / "res", tmp_path / "page.html"
    args = ["verify", "mt64", "--cases", "20", "--workers", "1", "--property", "tri.clear_miss"]
    r = CliRunner().invoke(main, [*args, "--out", str(out), "--html", str(page)])
    assert r.exit_code == 0, r.output
    assert f"report: {page}" in r.output
    # The report of the results directory, copied: the same bytes, with its JSON twin beside
    # the one in the directory.
    assert page.read_bytes() == (out / "report.html").read_bytes()
    assert "tri.clear_miss" in page.read_text() and (out / "report.json").exists()


def test_cli_verify_needs_exactly_one_target(tmp_path):
    r = CliRunner().invoke(main, ["verify", "--cases", "5"])
    assert r.exit_code == 1
    assert "exactly one of TARGET or --c-lib" in r.output


def test_tolerated_rate_and_self_hit_threshold():
    summary = {
        "properties": [
            {
                "id": "tri.watertight_vertex",
                "target": "t",
                "status": "fail",
                "cases": 100000,
                "violations": 2,
                "undecided": 0,
            },
            {
                "id": "spawn.self_hit_rate",
                "target": "t",
                "status": "pass",
                "cases": 10,
                "violations": 5,
                "undecided": 0,
                "metrics": {"self_hit_rate_reflected": {"mean": 0.5}},
            },
        ]
    }
    stored = [PropertyRow.from_json(r) for r in summary["properties"]]
    rows = verdicts(stored)
    assert [r["status"] for r in rows] == ["fail", "pass"]
    rows = verdicts(stored, tolerate_rate=2e-5, max_self_hit_rate=0.1)
    assert [r["status"] for r in rows] == ["pass (tolerated)", "fail"]
    assert rows[0]["rate"] == 2e-5


if __name__ == "__main__":  # pragma: no cover
    sys.exit(pytest.main([__file__, "-q"]))
