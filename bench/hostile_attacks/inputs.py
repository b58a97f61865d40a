"""The ``inputs`` part: command lines and library calls with a bad value.

Handled: a command exits 1 (usage error) or 3 (an unusable target) with a message that names
the argument or the value and no traceback; a library call raises
:class:`robustray.InvalidArgument` (or :class:`robustray.PrecisionMismatch`) whose message
names the argument.
"""

from __future__ import annotations

import contextlib
import json
import shutil
import time
from collections.abc import Callable
from pathlib import Path

from .tally import BAD, ROOT, Attempt, Tally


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


def run(tally: Tally, work: Path) -> None:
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
