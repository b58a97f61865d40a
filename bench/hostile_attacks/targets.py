"""The ``targets`` part: misbehaving targets run through ``robustray verify``.

The targets are those of tests/hostile/*.py, tests/unit/targets/bad_targets.py and the broken
C libraries of tests/unit/targets/bad_c/. Handled: the documented exit code and verdict row for
that misbehaviour, the run finishing within its limits, and no process of the target's left
behind.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import time
from dataclasses import dataclass, field
from pathlib import Path

from .tally import BAD, BAD_C, CLI, HOSTILE, ROOT, Attempt, Tally, kill_survivors

PLANTED = ROOT / "tests" / "unit" / "verify_support" / "planted_family.py"


@dataclass
class Hostile:
    """A misbehaving target and what ``verify`` must make of it.

    ``exit`` is the exit code; ``fail`` the rows that must fail and ``hold`` those that must
    pass; ``says`` a phrase the output must hold; ``families`` and ``plugin`` pick the cases
    that trigger it; ``children`` that the target notes the processes it starts (each must be
    gone when verify returns)."""

    label: str
    spec: str
    properties: tuple[str, ...]
    exit: int
    fail: tuple[str, ...] = ()
    hold: tuple[str, ...] = ()
    says: str = ""
    families: tuple[str, ...] = ()
    plugin: Path | None = None
    children: bool = False
    env: dict[str, str] = field(default_factory=dict)
    cases: int = 200


def _hostile_targets(work: Path) -> list[Hostile]:
    h = HOSTILE
    flag = work / "crash-once.flag"
    out = [
        Hostile(
            "segfaults on the probe",
            f"{h}/dies_on_probe.py:crashes",
            ("tri.tmax",),
            2,
            fail=("api.no_crash",),
        ),
        Hostile(
            "hangs on the probe",
            f"{h}/dies_on_probe.py:hangs",
            ("tri.tmax",),
            2,
            fail=("api.no_hang",),
        ),
        Hostile(
            "segfaults once, on no ray in particular",
            f"{h}/crashes_once.py:factory",
            ("tri.tmax",),
            2,
            fail=("api.no_crash",),
            env={"ROBUSTRAY_HOSTILE_FLAG": str(flag)},
        ),
        Hostile(
            "starts a sleeping child",
            f"{h}/forks_child.py:factory",
            ("tri.tmax",),
            0,
            hold=("tri.tmax",),
            children=True,
        ),
        Hostile(
            "hangs and starts a child",
            f"{h}/forks_child.py:hangs_and_forks",
            ("tri.tmax",),
            2,
            fail=("api.no_hang",),
            children=True,
            families=("random",),
            cases=2,
        ),
        Hostile(
            "hangs on the throughput scene",
            f"{h}/hangs_on_big_scenes.py:factory",
            ("tri.tmax",),
            0,
            hold=("tri.tmax",),
            families=("random",),
        ),
        Hostile(
            "prints on every call",
            f"{h}/prints_a_lot.py:factory",
            ("tri.tmax",),
            0,
            hold=("tri.tmax",),
        ),
        Hostile(
            "raises on one ray",
            f"{h}/raises_on_a_ray.py:raises_on_one_ray",
            ("tri.clear_miss",),
            2,
            fail=("api.no_raise",),
            families=("poisoned",),
            plugin=HOSTILE / "raise_plugin.py",
        ),
        Hostile(
            "raises on calls of more than two rays",
            f"{h}/raises_on_a_ray.py:raises_on_pairs",
            ("api.deterministic",),
            2,
            fail=("api.no_raise",),
        ),
        Hostile(
            "refuses small scenes",
            f"{h}/raises_on_a_ray.py:refuses_small_scenes",
            ("tri.clear_miss",),
            2,
            fail=("api.builds",),
            families=("random",),
        ),
        Hostile(
            "raises on non-finite rays",
            f"{h}/raises_on_a_ray.py:raises_on_nonfinite",
            ("tri.clear_miss",),
            2,
            fail=("api.no_raise",),
            families=("nonfinite",),
        ),
        Hostile(
            "raises on non-finite rays, declared",
            f"{h}/raises_on_a_ray.py:may_raise_on_nonfinite",
            ("tri.clear_miss",),
            0,
            hold=("tri.clear_miss", "api.no_raise"),
            families=("nonfinite",),
        ),
        Hostile(
            "raises when it builds",
            f"{BAD}:raises_on_build",
            ("tri.tmax",),
            3,
            says="does not build",
        ),
        Hostile(
            "has no intersect()", f"{BAD}:no_intersect", ("tri.tmax",), 3, says="has no intersect"
        ),
        Hostile(
            "returns t of the wrong shape", f"{BAD}:wrong_shape", ("tri.tmax",), 3, says="shape"
        ),
        Hostile("returns no prim", f"{BAD}:missing_prim", ("tri.tmax",), 3, says="lacks 'prim'"),
        Hostile("returns float prims", f"{BAD}:float_prim", ("tri.tmax",), 3, says="'prim'"),
        Hostile("returns a tuple", f"{BAD}:not_a_mapping", ("tri.tmax",), 3, says="mapping"),
        Hostile("writes misses as prim 0", f"{BAD}:half_miss", ("tri.tmax",), 3, says="prim=-1"),
        Hostile("counts faces from 1", f"{BAD}:prim_out_of_range", ("tri.tmax",), 3, says="prim"),
        Hostile("returns b1 without b2", f"{BAD}:lone_b1", ("tri.tmax",), 3, says="'b1'"),
        Hostile(
            "answers occluded() with int8",
            f"{BAD}:int_occluded",
            ("api.occluded_consistent",),
            3,
            says="occluded",
        ),
        Hostile("declares float16", f"{BAD}:half_precision", ("tri.tmax",), 3, says="float16"),
        Hostile(
            "scribbles over its inputs",
            f"{BAD}:writes_inputs",
            ("tri.tmax", "tri.clear_miss"),
            0,
            hold=("tri.tmax", "tri.clear_miss"),
        ),
        Hostile(
            "raises on tmax 7",
            f"{BAD}:raises_on_intersect",
            ("tri.clear_miss",),
            2,
            fail=("api.no_raise",),
            hold=("tri.clear_miss",),
            families=("planted",),
            plugin=PLANTED,
            cases=40,
        ),
        Hostile("hits at NaN", f"{BAD}:nan_hit", ("ray.nonfinite",), 2, fail=("ray.nonfinite",)),
        Hostile("ignores tmax", f"{BAD}:ignores_tmax", ("tri.tmax",), 2, fail=("tri.tmax",)),
        Hostile(
            "hits behind the origin",
            f"{BAD}:behind_origin",
            ("tri.behind_origin",),
            2,
            fail=("tri.behind_origin",),
        ),
        Hostile(
            "returns the farthest hit",
            f"{BAD}:farthest_hit",
            ("tri.nearest",),
            2,
            fail=("tri.nearest",),
            families=("box_face",),
        ),
        Hostile(
            "fattens every triangle",
            f"{BAD}:fattened",
            ("tri.clear_miss",),
            2,
            fail=("tri.clear_miss",),
        ),
        Hostile(
            "misses only uncertified rays",
            f"{BAD}:misses_uncertified",
            ("tri.watertight_edge",),
            0,
            hold=("tri.watertight_edge",),
        ),
        Hostile(
            "hangs on NaN",
            f"{BAD}:hangs_on_nan",
            ("ray.nonfinite",),
            2,
            fail=("api.no_hang",),
            cases=4,
        ),
    ]
    cc = shutil.which("cc")
    if cc:
        flags = ["-O2", "-fPIC", "-shared", "-ffp-contract=off"]
        for src, label, props, code, kw in [
            (BAD_C / "rr_build_fails.c", "C: rr_build fails", ("tri.tmax",), 3, {"says": "build"}),
            (
                BAD_C / "rr_missing_symbols.c",
                "C: symbols missing",
                ("tri.tmax",),
                3,
                {"says": "rr_"},
            ),
            (
                BAD_C / "rr_no_bary.c",
                "C: no barycentrics",
                ("tri.tmax",),
                0,
                {"hold": ("tri.tmax",)},
            ),
            (
                BAD_C / "rr_segv13.c",
                "C: segfaults on origin 13",
                ("tri.clear_miss",),
                2,
                {
                    "fail": ("api.no_crash",),
                    "families": ("planted",),
                    "plugin": PLANTED,
                    "cases": 40,
                },
            ),
            (
                ROOT / "tests" / "unit" / "targets" / "fpenv_c" / "rr_sets_daz.c",
                "C: sets DAZ/FTZ",
                ("tri.tmax",),
                2,
                {"fail": ("api.fp_environment",)},
            ),
        ]:
            lib = work / f"lib{src.stem}.so"
            subprocess.run(
                [cc, *flags, "-o", str(lib), str(src), "-lm"], check=True, capture_output=True
            )
            out.append(Hostile(label, f"c:{lib}", props, code, **kw))
    return out


def run(tally: Tally, work: Path) -> None:
    for n, case in enumerate(_hostile_targets(work)):
        out = work / f"run{n}"
        pids = work / f"pids{n}"
        if "ROBUSTRAY_HOSTILE_FLAG" in case.env:
            Path(case.env["ROBUSTRAY_HOSTILE_FLAG"]).write_text("armed\n")
        args = [
            "verify",
            case.spec,
            "--cases",
            str(case.cases),
            "--batch-timeout",
            "5",
            "--workers",
            "2",
            "--out",
            str(out),
        ]
        for p in case.properties:
            args += ["--property", p]
        for f in case.families:
            args += ["--family", f]
        if case.plugin:
            args += ["--plugin", str(case.plugin)]
        env = {**os.environ, **case.env, "ROBUSTRAY_HOSTILE_PIDS": str(pids)}
        start = time.monotonic()
        try:
            proc = subprocess.run(
                [*CLI, *args],
                cwd=work,
                capture_output=True,
                text=True,
                timeout=600,
                env=env,
                check=False,
            )
        except subprocess.TimeoutExpired:
            tally.add(Attempt("targets", case.label, False, "verify did not end within 600 s"))
            continue
        secs = time.monotonic() - start
        text = proc.stdout + proc.stderr
        problems = []
        if proc.returncode != case.exit:
            problems.append(f"exit {proc.returncode}, expected {case.exit}")
        if "Traceback" in text:
            problems.append("a traceback")
        if case.says and case.says not in text:
            problems.append(f"no {case.says!r} in the output")
        rows = {}
        summary = out / "summary.json"
        if summary.exists():
            rows = {
                r["id"]: r["status"]
                for r in json.loads(summary.read_text())["properties"]
                if r["target"] != "robustray" or case.spec == "robustray"
            }
        for p in case.fail:
            if rows.get(p) != "fail":
                problems.append(f"{p} is {rows.get(p)}, expected fail")
        for p in case.hold:
            if rows.get(p) != "pass":
                problems.append(f"{p} is {rows.get(p)}, expected pass")
        if case.children:
            noted = [int(x) for x in pids.read_text().split()] if pids.exists() else []
            if not noted:
                problems.append("the target noted no child")
            left = kill_survivors(noted)
            if left:
                problems.append(f"children left alive: {left}")
        verdict = next((ln for ln in text.splitlines() if ln.startswith("verdict:")), "")
        detail = "; ".join(problems) or f"exit {proc.returncode}, {verdict or 'no verdict line'}"
        tally.add(Attempt("targets", case.label, not problems, detail, secs))
