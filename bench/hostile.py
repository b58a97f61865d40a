"""The hostile user's tally: bad inputs, hostile targets, interruptions and corrupted states.

Run: python bench/hostile.py [--part inputs|targets|interruptions|states ...] [--json FILE]

Each part tries one kind of attack many ways and counts how many were handled as documented
(docs/design.md sections 7 and 9). Nothing is asserted: the script prints each attack, what
happened and whether that is what a user should get, then the count per part. The tests under
tests/hostile/ keep the individual cases; this is the measurement over all of them.

- ``inputs``: command lines and library calls with a bad value. Handled: a command exits 1
  (usage error) or 3 (an unusable target) with a message that names the argument or the
  value and no traceback; a library call raises :class:`robustray.InvalidArgument` (or
  :class:`robustray.PrecisionMismatch`) whose message names the argument.
- ``targets``: misbehaving targets (tests/hostile/*.py, tests/unit/targets/bad_targets.py,
  the broken C libraries of tests/unit/targets/bad_c/) run through ``robustray verify``.
  Handled: the documented exit code and verdict row for that misbehaviour, the run finishing
  within its limits, and no process of the target's left behind.
- ``interruptions``: a fixed campaign killed (SIGKILL of its whole session, SIGTERM, SIGINT)
  at different moments, then resumed. Handled: the resumed directory's summary and records
  equal an uninterrupted run's.
- ``states``: a finished results directory damaged one way (torn or corrupt lines, a missing
  or corrupt summary, a stale lock, leftover temporary files, a missing counterexample...),
  then resumed, reported and compared. Handled: the same records as before, or a clear error
  naming the file and what to do.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from harness.bench import load_average  # noqa: E402

HOSTILE = ROOT / "tests" / "hostile"
BAD = ROOT / "tests" / "unit" / "targets" / "bad_targets.py"
BAD_C = ROOT / "tests" / "unit" / "targets" / "bad_c"
CLI = [sys.executable, "-c", "from harness.cli import main; main()"]


@dataclass
class Attempt:
    """One attack and what came of it."""

    part: str
    label: str
    handled: bool
    detail: str
    seconds: float = 0.0


@dataclass
class Tally:
    attempts: list[Attempt] = field(default_factory=list)

    def add(self, attempt: Attempt) -> None:
        self.attempts.append(attempt)
        mark = "ok  " if attempt.handled else "FAIL"
        print(f"{mark} {attempt.part:13s} {attempt.label}: {attempt.detail}", flush=True)

    def counts(self) -> dict[str, tuple[int, int]]:
        out: dict[str, tuple[int, int]] = {}
        for a in self.attempts:
            ok, n = out.get(a.part, (0, 0))
            out[a.part] = (ok + a.handled, n + 1)
        return out


def _cli(args: list[str], cwd: Path, timeout: float = 600.0) -> tuple[int, str, float]:
    """Run ``robustray ARGS`` in a fresh process; exit code, stdout + stderr, seconds."""
    start = time.monotonic()
    proc = subprocess.run(
        [*CLI, *args], cwd=cwd, capture_output=True, text=True, timeout=timeout, check=False
    )
    return proc.returncode, proc.stdout + proc.stderr, time.monotonic() - start


# --- bad inputs ----------------------------------------------------------------------------


def _in_process(args: list[str], cwd: Path) -> tuple[int, str, float]:
    """``robustray ARGS`` through click's test runner in this process (a bad input fails
    before any work, and a fresh interpreter per input would be most of the time); exit
    code, output, seconds. An exception that escapes the command is shown as the traceback
    a user would see."""
    import traceback

    from click.testing import CliRunner

    from harness.cli import main as cli_main

    start = time.monotonic()
    with contextlib.chdir(cwd):
        result = CliRunner().invoke(cli_main, args)
    text = result.output
    if result.exception is not None and not isinstance(result.exception, SystemExit):
        exc = result.exception
        text += "Traceback (most recent call last):\n" + "".join(
            traceback.format_exception(type(exc), exc, exc.__traceback__)
        )
    return result.exit_code, text, time.monotonic() - start


def _bad_files(work: Path) -> dict[str, Path]:
    """Files and folders the bad inputs point at."""
    files = {
        "text": work / "notes.txt",
        "json_list": work / "list.json",
        "json_empty": work / "empty.json",
        "json_partial": work / "partial.json",
        "binary": work / "garbage.bin",
        "dir": work / "a_dir",
        "empty_results": work / "empty_results",
        "corrupt_summary": work / "corrupt_summary",
    }
    files["text"].write_text("not a counterexample\n")
    files["json_list"].write_text("[1, 2, 3]\n")
    files["json_empty"].write_text("")
    files["json_partial"].write_text('{"property": "tri.tmax", "family": "random"}\n')
    files["binary"].write_bytes(bytes(range(256)) * 4)
    for d in ("dir", "empty_results", "corrupt_summary"):
        files[d].mkdir()
    (files["corrupt_summary"] / "summary.json").write_text("{not json")
    (files["corrupt_summary"] / "results.jsonl").write_text("")
    return files


def _counterexample_variants(cx: dict, work: Path) -> dict[str, Path]:
    """A genuine counterexample file damaged one field at a time."""
    out: dict[str, Path] = {}

    def variant(name: str, edit: Callable[[dict], None]) -> None:
        data = json.loads(json.dumps(cx))
        edit(data)
        path = work / f"cx_{name}.json"
        path.write_text(json.dumps(data))
        out[name] = path

    arrays = cx["case"]["arrays"]
    key = next(iter(arrays))

    def set_array(field_name: str, value) -> Callable[[dict], None]:
        def edit(d: dict) -> None:
            d["case"]["arrays"][key][field_name] = value

        return edit

    def hex_all(value: str) -> Callable[[dict], None]:
        def edit(d: dict) -> None:
            a = d["case"]["arrays"][key]
            a["hex"] = [value for _ in a["hex"]]

        return edit

    variant("no_property", lambda d: d.pop("property"))
    variant("unknown_property", lambda d: d.update(property="tri.no_such_claim"))
    variant("unknown_family", lambda d: d.update(family="no_such_family"))
    variant("bad_precision", lambda d: d.update(precision="float16"))
    variant("no_values", lambda d: d["case"]["arrays"][key].pop("hex"))
    variant("unknown_dtype", set_array("dtype", "complex256"))
    variant("bad_shape", set_array("shape", [-3, 2]))
    variant("hex_overflow", hex_all("0x1.0p+2000"))
    variant("hex_underflow", hex_all("0x1.0p-2000"))
    variant("hex_garbage", hex_all("0xZZ"))
    variant("case_not_object", lambda d: d.update(case=[1, 2]))
    variant("plugins_named", lambda d: d.update(plugins=["os"]))
    variant("target_os_system", lambda d: d.update(target="os:system"))
    return out


def _inputs(tally: Tally, work: Path) -> None:
    files = _bad_files(work)
    cxs = sorted((ROOT / "docs" / "findings" / "verify").rglob("tri.watertight_edge__*.json"))
    genuine = json.loads(cxs[0].read_text()) if cxs else None
    variants = _counterexample_variants(genuine, work) if genuine else {}
    a_file = str(files["text"])
    out = str(work / "out")
    camp = ["campaign", "--property", "tri.tmax", "--cases", "50", "--out", out]
    base = [*camp, "--target", "robustray"]
    ver = ["verify", "robustray", "--property", "tri.tmax", "--cases", "50", "--out", out]
    # (label, argv, words one of which the message must contain)
    cases: list[tuple[str, list[str], tuple[str, ...]]] = [
        ("campaign --cases 0", [*base, "--cases", "0"], ("--cases",)),
        ("campaign --cases -5", [*base, "--cases", "-5"], ("--cases",)),
        ("campaign --cases abc", [*base, "--cases", "abc"], ("--cases",)),
        ("campaign --cases 1e3", [*base, "--cases", "1e3"], ("--cases",)),
        ("campaign --seed -1", [*base, "--seed", "-1"], ("--seed",)),
        ("campaign --workers 0", [*base, "--workers", "0"], ("--workers",)),
        ("campaign --batch-size 0", [*base, "--batch-size", "0"], ("--batch-size",)),
        ("campaign --time-budget -1", [*base, "--time-budget", "-1"], ("--time-budget",)),
        ("campaign --time-budget abc", [*base, "--time-budget", "abc"], ("--time-budget",)),
        ("campaign --time-budget nan", [*base, "--time-budget", "nan"], ("--time-budget",)),
        ("campaign --batch-timeout 0", [*base, "--batch-timeout", "0"], ("--batch-timeout",)),
        ("campaign --batch-timeout inf", [*base, "--batch-timeout", "inf"], ("--batch-timeout",)),
        ("campaign --shrink-time -1", [*base, "--shrink-time", "-1"], ("--shrink-time",)),
        ("campaign --shrink-budget -1", [*base, "--shrink-budget", "-1"], ("--shrink-budget",)),
        ("campaign --preset nope", [*base, "--preset", "nope"], ("--preset",)),
        ("campaign --property nope", [*base, "--property", "no.such"], ("no.such",)),
        ("campaign --family nope", [*base, "--family", "no_such_family"], ("no_such_family",)),
        (
            "campaign --exclude-property nope",
            [*base, "--exclude-property", "no.such"],
            ("no.such",),
        ),
        ("campaign --contract no '='", [*base, "--contract", "t_min"], ("t_min", "--contract")),
        ("campaign --contract bad value", [*base, "--contract", "t_min=banana"], ("banana",)),
        ("campaign --contract unknown key", [*base, "--contract", "colour=red"], ("colour",)),
        ("campaign --contract tmax=maybe", [*base, "--contract", "tmax=maybe"], ("maybe",)),
        ("campaign --target unknown", [*camp, "--target", "no_such_target"], ("no_such_target",)),
        (
            "campaign --target missing file",
            [*camp, "--target", str(work / "missing.py") + ":f"],
            ("missing.py",),
        ),
        (
            "campaign --target file without attr",
            [*camp, "--target", f"{BAD}:no_such_attr"],
            ("no_such_attr",),
        ),
        ("campaign --target bad param", [*camp, "--target", "robustray?colour=red"], ("colour",)),
        (
            "campaign --target vtk tol=abc",
            [*camp, "--target", "vtk:cell_locator?tol=abc"],
            ("tol", "abc"),
        ),
        (
            "campaign --target warp device=nope",
            [*camp, "--target", "warp?device=nope"],
            ("device", "nope"),
        ),
        ("campaign --target empty", [*camp, "--target", ""], ("--target", "target")),
        ("campaign --out a file", [*base[:-2], "--out", a_file], ("notes.txt", "--out")),
        (
            "campaign --plugin missing file",
            [*base, "--plugin", str(work / "nope.py")],
            ("nope.py",),
        ),
        (
            "campaign --plugin unknown module",
            [*base, "--plugin", "no_such_module_xyz"],
            ("no_such_module_xyz",),
        ),
        ("campaign --executor nope", [*base, "--executor", "nope"], ("--executor",)),
        (
            "campaign --scheduler without dask",
            [*base, "--scheduler", "tcp://127.0.0.1:1"],
            ("--scheduler", "--executor"),
        ),
        (
            "campaign --family not for property",
            [*base, "--family", "arena_sequences"],
            ("arena_sequences",),
        ),
        ("verify without target", ["verify", "--out", out], ("TARGET", "target")),
        ("verify unknown target", ["verify", "no_such_target", "--out", out], ("no_such_target",)),
        ("verify --cases 0", [*ver, "--cases", "0"], ("--cases",)),
        ("verify --suite nope", [*ver, "--suite", "nope"], ("--suite",)),
        ("verify --tolerate no '='", [*ver, "--tolerate", "tri.tmax"], ("--tolerate", "tri.tmax")),
        ("verify --tolerate rate 2", [*ver, "--tolerate", "tri.tmax=2"], ("tri.tmax",)),
        ("verify --tolerate rate abc", [*ver, "--tolerate", "tri.tmax=abc"], ("abc",)),
        ("verify --tolerate unknown", [*ver, "--tolerate", "no.such=0.1"], ("no.such",)),
        ("verify --tolerate-rate 1.5", [*ver, "--tolerate-rate", "1.5"], ("--tolerate-rate",)),
        ("verify --tolerate-rate -0.1", [*ver, "--tolerate-rate", "-0.1"], ("--tolerate-rate",)),
        (
            "verify --max-self-hit-rate 2",
            [*ver, "--max-self-hit-rate", "2"],
            ("--max-self-hit-rate",),
        ),
        ("verify --property nope", [*ver, "--property", "no.such"], ("no.such",)),
        ("verify --html a folder", [*ver, "--html", str(files["dir"])], ("a_dir", "--html")),
        (
            "verify --c-lib missing",
            ["verify", "--c-lib", str(work / "nope.so"), "--out", out],
            ("nope.so",),
        ),
        (
            "verify --c-lib a text file",
            ["verify", "--c-lib", a_file, "--out", out],
            ("notes.txt",),
        ),
        (
            "verify target and --c-lib",
            ["verify", "robustray", "--c-lib", a_file, "--out", out],
            ("--c-lib",),
        ),
        ("replay missing file", ["replay", str(work / "nope.json")], ("nope.json",)),
        ("replay a folder", ["replay", str(files["dir"])], ("a_dir",)),
        ("replay a text file", ["replay", a_file], ("notes.txt",)),
        ("replay an empty file", ["replay", str(files["json_empty"])], ("empty.json",)),
        ("replay a JSON list", ["replay", str(files["json_list"])], ("list.json",)),
        ("replay binary garbage", ["replay", str(files["binary"])], ("garbage.bin",)),
        ("replay a partial file", ["replay", str(files["json_partial"])], ("partial.json",)),
        *[
            (f"replay counterexample: {name}", ["replay", str(path)], (path.name,))
            for name, path in variants.items()
            if name != "plugins_named"
        ],
        (
            "replay --timeout 0",
            ["replay", str(cxs[0]) if cxs else a_file, "--timeout", "0"],
            ("--timeout",),
        ),
        (
            "replay --target unknown",
            ["replay", str(cxs[0]) if cxs else a_file, "--target", "no_such_target"],
            ("no_such_target",),
        ),
        ("report missing folder", ["report", str(work / "nope")], ("nope",)),
        ("report a file", ["report", a_file], ("notes.txt",)),
        ("report an empty folder", ["report", str(files["empty_results"])], ("empty_results",)),
        (
            "report a corrupt summary",
            ["report", str(files["corrupt_summary"])],
            ("summary.json",),
        ),
        (
            "report -o into a missing folder",
            ["report", str(files["corrupt_summary"]), "-o", str(work / "no" / "r.html")],
            ("summary.json", "r.html"),
        ),
        ("compare one folder", ["compare", str(files["dir"])], ("NEW", "Missing argument")),
        (
            "compare missing folders",
            ["compare", str(work / "x"), str(work / "y")],
            ("x",),
        ),
        (
            "compare empty folders",
            ["compare", str(files["empty_results"]), str(files["dir"])],
            ("empty_results", "a_dir"),
        ),
        ("compare a file", ["compare", a_file, a_file], ("notes.txt",)),
        (
            "survey --targets unknown",
            ["survey", "--targets", "no_such_target"],
            ("no_such_target",),
        ),
        ("survey --cases 0", ["survey", "--cases", "0"], ("--cases",)),
        ("survey --sweep nope", ["survey", "--sweep", "nope"], ("--sweep",)),
        ("survey --sweep-cases 0", ["survey", "--sweep-cases", "0"], ("--sweep-cases",)),
        ("bug-report missing file", ["bug-report", str(work / "nope.json")], ("nope.json",)),
        ("bug-report a text file", ["bug-report", a_file], ("notes.txt",)),
        (
            "bug-report --out a file",
            ["bug-report", str(cxs[0]) if cxs else a_file, "--out", a_file],
            ("notes.txt", "--out"),
        ),
        ("sweep --param nope", ["sweep", "--param", "nope"], ("--param",)),
        ("sweep --from abc", ["sweep", "--param", "distance", "--from", "abc"], ("--from",)),
        ("sweep --steps 0", ["sweep", "--param", "distance", "--steps", "0"], ("--steps",)),
        ("sweep --bisect -1", ["sweep", "--param", "distance", "--bisect", "-1"], ("--bisect",)),
        (
            "sweep --from 0 (log grid)",
            ["sweep", "--param", "distance", "--from", "0", "--to", "1"],
            ("--from", "0"),
        ),
        ("list nope", ["list", "nope"], ("nope",)),
        ("bench nope", ["bench", "nope"], ("nope",)),
        ("unknown command", ["frobnicate"], ("frobnicate",)),
    ]
    # A file naming plugins is replayed without them (replay never imports what a file
    # names), saying so: the documented answer, with the replay's own exit code.
    special = (
        [
            (
                "replay counterexample: plugins_named (not imported, said)",
                ["replay", str(variants["plugins_named"])],
                ("never imports",),
                (2,),
            )
        ]
        if "plugins_named" in variants
        else []
    )
    for label, argv, words, *allowed in [*cases, *special]:
        code, text, secs = _in_process(argv, work)
        codes = allowed[0] if allowed else (1, 3)
        clear = code in codes and "Traceback" not in text and any(w in text for w in words)
        lines = [ln for ln in text.strip().splitlines() if ln.strip()]
        said = next((ln for ln in lines if any(w in ln for w in words)), lines[-1] if lines else "")
        tally.add(Attempt("inputs", label, clear, f"exit {code}: {said[:150]}", secs))
        shutil.rmtree(out, ignore_errors=True)
    _library_inputs(tally)


def _library_inputs(tally: Tally) -> None:
    import numpy as np

    import robustray as rr

    o = np.zeros((1, 3), np.float32)
    d = np.array([[0, 0, 1]], np.float32)
    t = np.array([np.inf], np.float32)
    p0, p1, p2 = (np.array(v, np.float32) for v in ([0, 0, 1], [1, 0, 1], [0, 1, 1]))
    calls: list[tuple[str, Callable[[], object], str]] = [
        (
            "intersect_triangle: tmax of 2 rows for 1 ray",
            lambda: rr.intersect_triangle(o, d, np.array([1, 2], np.float32), p0, p1, p2),
            "tmax",
        ),
        (
            "intersect_triangle: directions of 2 columns",
            lambda: rr.intersect_triangle(o, d[:, :2], t, p0, p1, p2),
            "directions",
        ),
        (
            "intersect_triangle: mixed precisions",
            lambda: rr.intersect_triangle(o.astype(np.float64), d, t, p0, p1, p2),
            "float",
        ),
        (
            "intersect_triangle: integer origins",
            lambda: rr.intersect_triangle(o.astype(np.int32), d, t, p0, p1, p2),
            "origins",
        ),
        (
            "intersect_triangle: edge_form='v5'",
            lambda: rr.intersect_triangle(o, d, t, p0, p1, p2, edge_form="v5"),
            "edge_form",
        ),
        (
            "intersect_triangle: t_bound='nope'",
            lambda: rr.intersect_triangle(o, d, t, p0, p1, p2, t_bound="nope"),
            "t_bound",
        ),
        (
            "intersect_box: pmin of 2 components",
            lambda: rr.intersect_box(o, d, t, np.zeros(2, np.float32), np.ones(3, np.float32)),
            "pmin",
        ),
        (
            "intersect_box: variant='nope'",
            lambda: rr.intersect_box(
                o, d, t, np.zeros(3, np.float32), np.ones(3, np.float32), variant="nope"
            ),
            "variant",
        ),
        (
            "intersect_sphere: radius -1",
            lambda: rr.intersect_sphere(o, d, t, np.float32(-1)),
            "radius",
        ),
        (
            "offset_ray_origin: p_error of 2 rows",
            lambda: rr.offset_ray_origin(o, np.zeros((2, 3), np.float32), d, d),
            "p_error",
        ),
        ("MemoryArena: block_size 0", lambda: rr.MemoryArena(0), "block_size"),
        ("MemoryArena: alignment 3", lambda: rr.MemoryArena(alignment=3), "alignment"),
        ("MemoryArena: alloc(-1)", lambda: rr.MemoryArena().alloc(-1), "-1"),
        ("BlockedArray: u_res -2", lambda: rr.BlockedArray(-2, 2, dtype=np.float32), "u_res"),
        (
            "BlockedArray: data of the wrong size",
            lambda: rr.BlockedArray(2, 2, np.zeros(3, np.float32)),
            "data",
        ),
        (
            "BlockedArray: log_block_size -1",
            lambda: rr.BlockedArray(2, 2, dtype=np.float32, log_block_size=-1),
            "log_block_size",
        ),
        (
            "BVH: faces out of range",
            lambda: rr.BVH(np.zeros((3, 3), np.float32), np.array([[0, 1, 7]])),
            "faces",
        ),
        (
            "BVH: max_prims_in_node 0",
            lambda: rr.BVH(
                np.zeros((3, 3), np.float32), np.array([[0, 1, 2]]), max_prims_in_node=0
            ),
            "max_prims_in_node",
        ),
        (
            "MeshIntersector: accel='nope'",
            lambda: rr.MeshIntersector(
                np.zeros((3, 3), np.float32), np.array([[0, 1, 2]]), accel="nope"
            ),
            "accel",
        ),
        ("EFloat: negative error", lambda: rr.EFloat(1.0, -1.0, prec=rr.FLOAT64), "err"),
        ("rotate: zero axis", lambda: rr.rotate(30.0, [0, 0, 0], prec=rr.FLOAT64), "axis"),
        (
            "look_at: up parallel to view",
            lambda: rr.look_at([0, 0, 0], [0, 0, 1], [0, 0, 1], prec=rr.FLOAT64),
            "up",
        ),
        ("scale: 2 factors", lambda: rr.scale([1.0, 2.0], prec=rr.FLOAT64), "factors"),
        ("resolve_precision: 'float16'", lambda: rr.resolve_precision("float16"), "float16"),
        ("ulp_distance: strings", lambda: rr.ulp_distance("a", "b"), "a"),
    ]
    # Documented special inputs: accepted, with the documented result (pbrt's semantics).
    documented: list[tuple[str, Callable[[], bool], str]] = [
        (
            "intersect_sphere: phi_max 400 is clamped to 360 (pbrt)",
            lambda: bool(
                np.array_equal(
                    rr.intersect_sphere(o, d, t, np.float32(2), phi_max=400).t,
                    rr.intersect_sphere(o, d, t, np.float32(2), phi_max=360).t,
                )
            ),
            "same t as phi_max=360",
        ),
        (
            "Interval(2, 1) is stored as [1, 2] (pbrt-v4 std::min/std::max)",
            lambda: (lambda iv: float(iv.low) == 1.0 and float(iv.high) == 2.0)(
                rr.Interval(2.0, 1.0, prec=rr.FLOAT64)
            ),
            "[1, 2]",
        ),
        (
            "intersect_triangle: a NaN ray is a hit at t = NaN (pbrt quirk, documented)",
            lambda: (lambda h: bool(h.hit[0]) and bool(np.isnan(h.t[0])))(
                rr.intersect_triangle(np.full((1, 3), np.nan, np.float32), d, t, p0, p1, p2)
            ),
            "hit with t = NaN",
        ),
    ]
    for label, check, what in documented:
        try:
            ok = check()
        except Exception as exc:
            tally.add(Attempt("inputs", "library " + label, False, f"{type(exc).__name__}: {exc}"))
        else:
            tally.add(Attempt("inputs", "library " + label, ok, what if ok else "not " + what))
    for label, call, word in calls:
        try:
            call()
        except (rr.InvalidArgument, rr.PrecisionMismatch) as exc:
            msg = str(exc)
            tally.add(Attempt("inputs", "library " + label, word in msg, msg[:150]))
        except Exception as exc:
            tally.add(
                Attempt("inputs", "library " + label, False, f"{type(exc).__name__}: {exc}"[:150])
            )
        else:
            tally.add(Attempt("inputs", "library " + label, False, "accepted silently"))


# --- hostile targets -----------------------------------------------------------------------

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


def _alive(pids: list[int], wait: float = 10.0) -> list[int]:
    """The pids still running after ``wait`` seconds (a zombie has ended: only its entry is
    left, and a container's init may never reap it)."""

    def running(pid: int) -> bool:
        try:
            stat = Path(f"/proc/{pid}/stat").read_text()
        except OSError:
            return False
        return stat.rsplit(")", 1)[1].split()[0] != "Z"

    end = time.monotonic() + wait
    left = [p for p in pids if running(p)]
    while left and time.monotonic() < end:
        time.sleep(0.1)
        left = [p for p in left if running(p)]
    return left


def _targets(tally: Tally, work: Path) -> None:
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
            left = _alive(noted)
            if left:
                problems.append(f"children left alive: {left}")
                for pid in left:
                    with contextlib.suppress(ProcessLookupError):
                        os.kill(pid, signal.SIGKILL)
        verdict = next((ln for ln in text.splitlines() if ln.startswith("verdict:")), "")
        detail = "; ".join(problems) or f"exit {proc.returncode}, {verdict or 'no verdict line'}"
        tally.add(Attempt("targets", case.label, not problems, detail, secs))


# --- interruptions and corrupted states ----------------------------------------------------

#: The campaign every interruption and damaged state is measured on: failing and passing
#: properties of the built-in target, several batches per task, shrinking on.
CAMPAIGN = [
    "campaign",
    "--target",
    "robustray",
    "--property",
    "tri.watertight_edge",
    "--property",
    "tri.tmax",
    "--property",
    "tri.p_error",
    "--cases",
    "6000",
    "--batch-size",
    "500",
    "--workers",
    "2",
    "--seed",
    "3",
    "--shrink-budget",
    "3",
]


def _records(out: Path) -> dict[str, tuple]:
    """Each stored batch's key -> what it found (times left out)."""
    recs = {}
    path = out / "results.jsonl"
    for line in path.read_text().splitlines() if path.exists() else []:
        rec = json.loads(line)
        o = rec.get("outcome") or {}
        recs[rec["key"]] = (
            rec.get("kind"),
            o.get("cases"),
            o.get("violations"),
            tuple(o.get("failures") or ()),
            o.get("undecided"),
        )
    return recs


def _rows(out: Path) -> list[tuple]:
    """The summary's rows without their times and shrunk floats."""
    path = out / "summary.json"
    if not path.exists():
        return []
    rows = json.loads(path.read_text())["properties"]
    return sorted(
        (
            r["id"],
            r["target"],
            r["status"],
            r["cases"],
            r["violations"],
            r["undecided"],
            len(r["counterexamples"]),
        )
        for r in rows
    )


def _same(ref: Path, out: Path, *, once: bool = True) -> list[str]:
    problems = []
    a, b = _records(ref), _records(out)
    if a != b:
        missing = sorted(set(a) - set(b))[:3]
        extra = sorted(set(b) - set(a))[:3]
        changed = sorted(k for k in set(a) & set(b) if a[k] != b[k])[:3]
        problems.append(f"records differ (missing {missing}, extra {extra}, changed {changed})")
    lines = (out / "results.jsonl").read_text().splitlines()
    if once and len(lines) != len({json.loads(x)["key"] for x in lines}):
        problems.append("a batch is stored twice")
    if _rows(ref) != _rows(out):
        problems.append("summary rows differ")
    if not (out / "report.html").exists():
        problems.append("no report")
    leftovers = [p.name for p in out.rglob(".*.tmp-*")]
    if leftovers:
        problems.append(f"temporary files left: {leftovers[:3]}")
    return problems


def _start(out: Path) -> subprocess.Popen:
    return subprocess.Popen(
        [*CLI, *CAMPAIGN, "--out", str(out)],
        cwd=out.parent,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        start_new_session=True,
    )


def _group(pid: int) -> list[int]:
    """The pids of process group ``pid`` (the runner's session: it and its workers)."""
    ps = subprocess.run(
        ["ps", "-o", "pid=", "-g", str(pid)], capture_output=True, text=True, check=False
    )
    return [int(x) for x in ps.stdout.split()]


def _interrupt(
    out: Path, when: Callable[[Path, list[str]], bool], sig: int, whole_group: bool = True
) -> tuple[bool, list[int]]:
    """Start the campaign, send ``sig`` when ``when(out, stderr lines)`` holds; whether the
    signal landed before the run ended, and the pids of its group at that moment."""
    proc = _start(out)
    lines: list[str] = []
    os.set_blocking(proc.stderr.fileno(), False)
    landed, group = False, []
    while proc.poll() is None:
        chunk = proc.stderr.read()  # bytes, or None when nothing is waiting
        if chunk:
            lines.extend(chunk.decode(errors="replace").splitlines())
        if when(out, lines):
            group = _group(proc.pid)
            if whole_group:
                os.killpg(proc.pid, sig)
            else:
                os.kill(proc.pid, sig)
            landed = True
            break
        time.sleep(0.02)
    # Keep draining stderr while the run winds down (a full pipe would stall its exit).
    end = time.monotonic() + 60
    while proc.poll() is None and time.monotonic() < end:
        proc.stderr.read()
        time.sleep(0.05)
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(30)
    return landed, group


def _after_records(k: int) -> Callable[[Path, list[str]], bool]:
    def when(out: Path, lines: list[str]) -> bool:
        path = out / "results.jsonl"
        return path.exists() and path.read_bytes().count(b"\n") >= k

    return when


def _after_line(word: str) -> Callable[[Path, list[str]], bool]:
    return lambda out, lines: any(word in ln for ln in lines)


def _resume(out: Path) -> int:
    proc = subprocess.run(
        [*CLI, *CAMPAIGN, "--out", str(out)],
        cwd=out.parent,
        capture_output=True,
        text=True,
        timeout=900,
        check=False,
    )
    return proc.returncode


def _reference(work: Path) -> tuple[Path, int]:
    ref = work / "reference"
    code = _resume(ref)
    return ref, code


def _interruptions(tally: Tally, work: Path) -> None:
    ref, ref_code = _reference(work)
    total = len(_records(ref))
    print(f"reference: exit {ref_code}, {total} batches", flush=True)
    kill, term, intr = signal.SIGKILL, signal.SIGTERM, signal.SIGINT
    plan: list[tuple[str, list[tuple[Callable, int, bool]]]] = [
        ("SIGKILL before the first batch", [(lambda o, ls: True, kill, True)]),
        ("SIGKILL after 1 batch", [(_after_records(1), kill, True)]),
        ("SIGKILL after 3 batches", [(_after_records(3), kill, True)]),
        ("SIGKILL after a third of the batches", [(_after_records(total // 3), kill, True)]),
        ("SIGKILL after two thirds", [(_after_records(2 * total // 3), kill, True)]),
        ("SIGKILL while shrinking", [(_after_line("shrink"), kill, True)]),
        ("SIGKILL while measuring the throughput", [(_after_line("throughput"), kill, True)]),
        ("SIGKILL of the runner alone (workers orphaned)", [(_after_records(3), kill, False)]),
        (
            "SIGKILL twice, then resume",
            [(_after_records(2), kill, True), (_after_records(total // 2), kill, True)],
        ),
        ("SIGTERM after 3 batches", [(_after_records(3), term, False)]),
        ("SIGTERM while shrinking", [(_after_line("shrink"), term, False)]),
        ("SIGINT (Ctrl-C) after 3 batches", [(_after_records(3), intr, True)]),
        ("SIGINT while shrinking", [(_after_line("shrink"), intr, True)]),
        (
            "SIGKILL after half, SIGINT after more",
            [
                (_after_records(total // 2), kill, True),
                (_after_records(3 * total // 4), intr, True),
            ],
        ),
        (
            "SIGKILL when the summary is written",
            [(lambda o, ls: (o / "summary.json").exists(), kill, True)],
        ),
    ]
    for n, (label, steps) in enumerate(plan):
        out = work / f"int{n}"
        start = time.monotonic()
        problems, landed = [], []
        for when, sig, group in steps:
            ok, pids = _interrupt(out, when, sig, group)
            landed.append(ok)
            if pids:
                left = _alive(pids)
                if left:
                    problems.append(f"processes alive 10 s after the signal: {left}")
                    for pid in left:
                        with contextlib.suppress(ProcessLookupError):
                            os.kill(pid, signal.SIGKILL)
        code = _resume(out)
        if code != ref_code:
            problems.append(f"resume exit {code}, reference {ref_code}")
        problems += _same(ref, out)
        where = "landed" if all(landed) else "the run ended before the signal"
        detail = "; ".join(problems) or f"identical to the uninterrupted run ({where})"
        tally.add(Attempt("interruptions", label, not problems, detail, time.monotonic() - start))


def _damage(work: Path, ref: Path, name: str, edit: Callable[[Path], None]) -> Path:
    out = work / f"state-{name}"
    shutil.copytree(ref, out)
    edit(out)
    return out


def _torn_last(out: Path) -> None:
    path = out / "results.jsonl"
    data = path.read_bytes()
    path.write_bytes(data[: len(data) - 40])


def _corrupt_middle(out: Path) -> None:
    path = out / "results.jsonl"
    lines = path.read_text().splitlines(keepends=True)
    lines[len(lines) // 2] = '{"key": "tri.tmax|robustray|ra\n'
    path.write_text("".join(lines))


def _duplicate_lines(out: Path) -> None:
    path = out / "results.jsonl"
    lines = path.read_text().splitlines(keepends=True)
    path.write_text("".join(lines + lines[:5]))


def _remove(rel: str) -> Callable[[Path], None]:
    def edit(out: Path) -> None:
        target = out / rel
        if target.is_dir():
            shutil.rmtree(target)
        else:
            target.unlink()

    return edit


def _write(rel: str, text: str) -> Callable[[Path], None]:
    return lambda out: (out / rel).write_text(text)


def _remove_a_counterexample(out: Path) -> None:
    first = sorted((out / "counterexamples").glob("*.json"))[0]
    first.unlink()


def _other_spec(out: Path) -> None:
    path = out / "campaign.json"
    spec = json.loads(path.read_text())
    spec["spec"]["cases"] = 12345
    path.write_text(json.dumps(spec))


def _leftover_tmp(out: Path) -> None:
    # What a run killed inside an atomic write leaves (harness.campaign.jsonio's names).
    (out / ".summary.json.tmp-4242").write_text("{half a summ")
    (out / "counterexamples" / ".x.json.tmp-4242").write_text("{")


def _states(tally: Tally, work: Path) -> None:
    ref, ref_code = _reference(work)
    damages: list[tuple[str, Callable[[Path], None], str]] = [
        ("torn last line of results.jsonl", _torn_last, "same"),
        ("corrupt line in the middle of results.jsonl", _corrupt_middle, "error:results.jsonl"),
        ("every line of results.jsonl twice", _duplicate_lines, "same"),
        ("results.jsonl emptied", _write("results.jsonl", ""), "same"),
        ("summary.json removed", _remove("summary.json"), "same"),
        ("summary.json corrupt", _write("summary.json", "{not json"), "same"),
        ("campaign.json removed", _remove("campaign.json"), "error:campaign.json"),
        ("campaign.json corrupt", _write("campaign.json", "[1, 2"), "error:campaign.json"),
        ("campaign.json of another campaign", _other_spec, "error:campaign.json"),
        ("leftover temporary files", _leftover_tmp, "same"),
        ("a counterexample removed", _remove_a_counterexample, "same"),
        ("throughput.json corrupt", _write("throughput.json", "{"), "same"),
        ("inflight/ removed", _remove("inflight"), "same"),
    ]
    for label, edit, expect in damages:
        out = _damage(work, ref, label.split()[0] + str(len(tally.attempts)), edit)
        start = time.monotonic()
        proc = subprocess.run(
            [*CLI, *CAMPAIGN, "--out", str(out)],
            cwd=work,
            capture_output=True,
            text=True,
            timeout=900,
            check=False,
        )
        text = proc.stdout + proc.stderr
        problems = []
        if "Traceback" in text:
            problems.append("a traceback")
        if expect == "same":
            if proc.returncode != ref_code:
                problems.append(f"resume exit {proc.returncode}, reference {ref_code}")
            # A directory whose lines were doubled by hand keeps them: the reader counts
            # each batch once, which the summary comparison checks.
            problems += _same(ref, out, once=edit is not _duplicate_lines)
        else:
            name = expect.split(":", 1)[1]
            if proc.returncode != 1 or name not in text:
                problems.append(f"exit {proc.returncode} without a message naming {name}")
        # report and compare read the same directory by the same rule.
        for verb in (["report", str(out)], ["compare", str(ref), str(out)]):
            r = subprocess.run(
                [*CLI, *verb], cwd=work, capture_output=True, text=True, timeout=300, check=False
            )
            if "Traceback" in r.stdout + r.stderr:
                problems.append(f"{verb[0]}: a traceback")
            if expect != "same" and name == "results.jsonl" and r.returncode == 0:
                problems.append(f"{verb[0]} accepted the corrupt line")
        last = next((ln for ln in reversed(text.strip().splitlines()) if ln.strip()), "")
        detail = "; ".join(problems) or (
            "resumed to the same records" if expect == "same" else f"clear error: {last[:140]}"
        )
        tally.add(Attempt("states", label, not problems, detail, time.monotonic() - start))


# --- main ----------------------------------------------------------------------------------

PARTS: dict[str, Callable[[Tally, Path], None]] = {
    "inputs": _inputs,
    "targets": _targets,
    "interruptions": _interruptions,
    "states": _states,
}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--part", action="append", choices=sorted(PARTS), dest="parts")
    ap.add_argument("--json", default=None, help="also write every attempt here")
    args = ap.parse_args()
    tally = Tally()
    print(f"load before: {load_average()}", flush=True)
    for part in args.parts or list(PARTS):
        with tempfile.TemporaryDirectory(prefix=f"rr-hostile-{part}-") as work:
            PARTS[part](tally, Path(work))
    print(f"load after: {load_average()}")
    for part, (ok, n) in tally.counts().items():
        print(f"{part}: {ok} of {n} handled")
    if args.json:
        Path(args.json).write_text(json.dumps([asdict(a) for a in tally.attempts], indent=1))


if __name__ == "__main__":
    main()
