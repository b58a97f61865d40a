"""A target that changes the floating-point environment is caught, and judged correctly anyway.

The planted C target (fpenv_c/rr_sets_daz.c) is the example watertight intersector with one
defect: rr_intersect switches on flush-to-zero and denormals-are-zero and leaves them on. The
case below is an exact interior hit at t = 2^-140 on a triangle with float32-subnormal
coordinates: under DAZ the oracle's float64 filter reads those coordinates as 0 (the
float32 -> float64 conversion flushes them) and calls the triangle degenerate, so a miss
of it would pass unnoticed. The harness restores the environment after every target call
(harness.targets.fpenv), reports the change as api.fp_environment, and judges the miss as
the violation it is.
"""

from __future__ import annotations

import ctypes
import dataclasses
import json
import platform
from pathlib import Path

import numpy as np
import pytest

from harness import families
from harness.oracle import ray_triangle
from harness.properties import get_property, load_catalogue
from harness.targets import fpenv, load_target
from harness.verify import verify
from robustray.precision import FLOAT32

HERE = Path(__file__).resolve().parent
SOURCE = HERE / "fpenv_c" / "rr_sets_daz.c"

pytestmark = pytest.mark.skipif(
    platform.machine().lower() not in ("x86_64", "amd64"),
    reason="the planted target sets MXCSR bits, an x86-64 register",
)

_TINY = np.float32(2.0**-138)  # float32 subnormal (below 2^-126), a normal float64
_O = np.float32(2.0**-140)


def _case_arrays():
    v = np.array([[0, 0, 0], [_TINY, 0, 0], [0, _TINY, 0]], np.float32)
    o = np.array([[_O, _O, _O]], np.float32)
    d = np.array([[0, 0, -1]], np.float32)
    return v, o, d


def _case():
    """The interior-hit case as a one-ray 'random' batch."""
    b = families.gen("random", {}, 0, 0, 1, FLOAT32)
    v, o, d = _case_arrays()
    return dataclasses.replace(
        b,
        vertices=v[None],
        origins=o[None],
        directions=d[None],
        tmax=np.full((1, 1), np.inf, np.float32),
        must_hit=np.ones((1, 1), bool),
    )


@pytest.fixture(scope="module")
def daz_lib(c_build):
    load_catalogue()
    return c_build(SOURCE)


def _oracle_kind():
    v, o, d = _case_arrays()
    return ray_triangle(o, d, v[:1], v[1:2], v[2:], None, prec=FLOAT32).kind[0]


def test_the_case_is_interior_but_daz_makes_the_filter_call_it_degenerate(daz_lib):
    assert _oracle_kind() == "interior"
    ctypes.CDLL(str(daz_lib)).rr_test_set_daz()
    try:
        assert not fpenv.current().subnormals
        assert _oracle_kind() == "degenerate"  # what the harness must never compute under
    finally:
        what = fpenv.check("the test")
    assert what is not None and "FTZ/DAZ" in what and "DAZ on" in what
    assert fpenv.current() == fpenv.reference()
    assert _oracle_kind() == "interior"


def test_the_change_is_caught_restored_and_the_miss_judged(daz_lib):
    target = load_target(f"c:{daz_lib}")
    prop = get_property("tri.interior_hit")
    before = fpenv.changes()
    with fpenv.collect() as changed:
        outcome = prop.check(_case(), target)
    assert fpenv.changes() > before and changed.rows == {0}
    assert "intersect()" in changed.first and "DAZ on, FTZ on" in changed.first
    assert fpenv.current() == fpenv.reference()
    # The target misses an exact interior hit: a violation, judged in the right environment.
    assert (outcome.cases, outcome.violations, outcome.undecided) == (1, 1, 0)


def test_without_the_restore_the_oracle_would_be_fooled(daz_lib, monkeypatch):
    """The restore is what makes the verdict right: with it switched off the same check
    passes the missed hit (the oracle, under DAZ, sees a degenerate triangle)."""
    target = load_target(f"c:{daz_lib}")
    prop = get_property("tri.interior_hit")
    real_check = fpenv.check
    monkeypatch.setattr(fpenv, "check", lambda where: None)
    try:
        outcome = prop.check(_case(), target)
    finally:
        real_check("the test")
    assert outcome.violations == 0


def test_verify_reports_api_fp_environment(daz_lib, tmp_path):
    res = verify(
        f"c:{daz_lib}",
        tmp_path / "out",
        properties=("tri.interior_hit",),
        cases=200,
        workers=1,
        shrink_time=1.0,
        log=lambda _m: None,
        measure=False,
    )
    row = res.row("api.fp_environment")
    assert row["status"] == "fail" and row["violations"] == row["cases"] > 0
    assert "DAZ on, FTZ on" in row["reason"]
    (cx,) = row["counterexamples"]
    data = json.loads((res.root / cx).read_text())
    assert data["property"] == "api.fp_environment" and data["via_property"] == "tri.interior_hit"
    assert "FTZ/DAZ" in data["target_answer"]["changed"]
    assert res.exit_code == 2
    assert "api.fp_environment" in res.verdict_text()
    # The target's label, never the library's directory path.
    assert "librr_sets_daz" in res.verdict_text() and str(daz_lib.parent) not in res.report()
