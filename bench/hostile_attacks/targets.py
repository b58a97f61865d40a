"""The ``targets`` part: misbehaving targets run through ``robustray verify``.

The targets are those of tests/hostile/*.py, tests/unit/targets/bad_targets.py and the broken
C libraries of tests/unit/targets/bad_c/. Handled: the documented exit code and verdict row for
that misbehaviour, the run finishing within its limits, and no process of the target's left
behind.
"""

from __future__ import annotations

import dataclasses
import json
import os
import shutil
import subprocess
import time
from dataclasses import dataclass, field
from pathlib import Path

from harness.exitcodes import OK, TARGET_UNUSABLE, VIOLATIONS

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


TMAX = ("tri.tmax",)


def violates(label: str, spec: str, row: str, properties=TMAX, **kw) -> Hostile:
    """verify must exit 2 (violations) with the row ``row`` failing."""
    return Hostile(label, spec, properties, VIOLATIONS, fail=(row,), **kw)


def unusable(label: str, spec: str, says: str, properties=TMAX) -> Hostile:
    """verify must exit 3 (target unusable) with ``says`` in its output."""
    return Hostile(label, spec, properties, TARGET_UNUSABLE, says=says)


def passes(label: str, spec: str, properties=TMAX, **kw) -> Hostile:
    """verify must exit 0 with every one of ``properties`` passing."""
    return Hostile(label, spec, properties, OK, hold=properties, **kw)


def _hostile_targets(work: Path) -> list[Hostile]:
    h = HOSTILE
    flag = {"ROBUSTRAY_HOSTILE_FLAG": str(work / "crash-once.flag")}
    miss = ("tri.clear_miss",)
    out = [
        violates("segfaults on the probe", f"{h}/dies_on_probe.py:crashes", "api.no_crash"),
        violates("hangs on the probe", f"{h}/dies_on_probe.py:hangs", "api.no_hang"),
        violates(
            "segfaults once, on no ray in particular",
            f"{h}/crashes_once.py:factory",
            "api.no_crash",
            env=flag,
        ),
        passes("starts a sleeping child", f"{h}/forks_child.py:factory", children=True),
        violates(
            "hangs and starts a child",
            f"{h}/forks_child.py:hangs_and_forks",
            "api.no_hang",
            children=True,
            families=("random",),
            cases=2,
        ),
        passes(
            "hangs on the throughput scene",
            f"{h}/hangs_on_big_scenes.py:factory",
            families=("random",),
        ),
        passes("prints on every call", f"{h}/prints_a_lot.py:factory"),
        violates(
            "raises on one ray",
            f"{h}/raises_on_a_ray.py:raises_on_one_ray",
            "api.no_raise",
            miss,
            families=("poisoned",),
            plugin=HOSTILE / "raise_plugin.py",
        ),
        violates(
            "raises on calls of more than two rays",
            f"{h}/raises_on_a_ray.py:raises_on_pairs",
            "api.no_raise",
            ("api.deterministic",),
        ),
        violates(
            "refuses small scenes",
            f"{h}/raises_on_a_ray.py:refuses_small_scenes",
            "api.builds",
            miss,
            families=("random",),
        ),
        violates(
            "raises on non-finite rays",
            f"{h}/raises_on_a_ray.py:raises_on_nonfinite",
            "api.no_raise",
            miss,
            families=("nonfinite",),
        ),
        # Declared (nonfinite = "may_raise"): the raise is excused, api.no_raise passes too.
        Hostile(
            "raises on non-finite rays, declared",
            f"{h}/raises_on_a_ray.py:may_raise_on_nonfinite",
            miss,
            OK,
            hold=(*miss, "api.no_raise"),
            families=("nonfinite",),
        ),
        unusable("raises when it builds", f"{BAD}:raises_on_build", "does not build"),
        unusable("has no intersect()", f"{BAD}:no_intersect", "has no intersect"),
        unusable("returns t of the wrong shape", f"{BAD}:wrong_shape", "shape"),
        unusable("returns no prim", f"{BAD}:missing_prim", "lacks 'prim'"),
        unusable("returns float prims", f"{BAD}:float_prim", "'prim'"),
        unusable("returns a tuple", f"{BAD}:not_a_mapping", "mapping"),
        unusable("writes misses as prim 0", f"{BAD}:half_miss", "prim=-1"),
        unusable("counts faces from 1", f"{BAD}:prim_out_of_range", "prim"),
        unusable("returns b1 without b2", f"{BAD}:lone_b1", "'b1'"),
        unusable(
            "answers occluded() with int8",
            f"{BAD}:int_occluded",
            "occluded",
            ("api.occluded_consistent",),
        ),
        unusable("declares float16", f"{BAD}:half_precision", "float16"),
        passes("scribbles over its inputs", f"{BAD}:writes_inputs", ("tri.tmax", *miss)),
        violates(
            "raises on tmax 7",
            f"{BAD}:raises_on_intersect",
            "api.no_raise",
            miss,
            hold=miss,
            families=("planted",),
            plugin=PLANTED,
            cases=40,
        ),
        violates("hits at NaN", f"{BAD}:nan_hit", "ray.nonfinite", ("ray.nonfinite",)),
        violates("ignores tmax", f"{BAD}:ignores_tmax", "tri.tmax"),
        violates(
            "hits behind the origin",
            f"{BAD}:behind_origin",
            "tri.behind_origin",
            ("tri.behind_origin",),
        ),
        violates(
            "returns the farthest hit",
            f"{BAD}:farthest_hit",
            "tri.nearest",
            ("tri.nearest",),
            families=("box_face",),
        ),
        violates("fattens every triangle", f"{BAD}:fattened", "tri.clear_miss", miss),
        passes(
            "misses only uncertified rays",
            f"{BAD}:misses_uncertified",
            ("tri.watertight_edge",),
        ),
        violates("hangs on NaN", f"{BAD}:hangs_on_nan", "api.no_hang", ("ray.nonfinite",), cases=4),
    ]
    cc = shutil.which("cc")
    if cc:
        flags = ["-O2", "-fPIC", "-shared", "-ffp-contract=off"]
        fpenv_c = ROOT / "tests" / "unit" / "targets" / "fpenv_c"
        # Each library's case, its spec filled in once the library is built.
        for src, case in [
            (BAD_C / "rr_build_fails.c", unusable("C: rr_build fails", "", "build")),
            (BAD_C / "rr_missing_symbols.c", unusable("C: symbols missing", "", "rr_")),
            (BAD_C / "rr_no_bary.c", passes("C: no barycentrics", "")),
            (
                BAD_C / "rr_segv13.c",
                violates(
                    "C: segfaults on origin 13",
                    "",
                    "api.no_crash",
                    miss,
                    families=("planted",),
                    plugin=PLANTED,
                    cases=40,
                ),
            ),
            (fpenv_c / "rr_sets_daz.c", violates("C: sets DAZ/FTZ", "", "api.fp_environment")),
        ]:
            lib = work / f"lib{src.stem}.so"
            subprocess.run(
                [cc, *flags, "-o", str(lib), str(src), "-lm"], check=True, capture_output=True
            )
            out.append(dataclasses.replace(case, spec=f"c:{lib}"))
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
