"""``robustray bug-report``: the generated script reproduces, with the library's API alone, the
answer robustray's adapter recorded; the report states the exact answer and its reasoning.

Each ecosystem target gets a planted one-ray counterexample file, built the way a campaign
stores one: the rays as the target received them and the adapter's answer, recorded through
robustray's checked target. The cases are ones the library answers differently from the exact
answer: libigl's absolute determinant epsilon on a small triangle, the
grazing ray that trimesh and PyVista drop after Embree hit it, Warp's hit for an infinite
direction, Embree-robust's rounded t accepted at a tmax 1 ulp below the exact t (Open3D,
point-cloud-utils, igl.embree), VTK's tolerance accepting a ray outside the triangle; for
Mitsuba, an ordinary hit whose t its Embree rounds (t is compared bit for bit). The test
does not require the library to fail: it requires the script to print exactly what the
adapter answered.
"""

from __future__ import annotations

import ast
import json
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from harness.bugreport import WRITER_MODULES, load_stored, render, write_report
from harness.cli import main
from harness.families import array_to_json
from harness.properties import get_property, load_catalogue
from harness.targets import ECOSYSTEM_TARGETS, load_target
from harness.targets.errors import TargetUnusable
from robustray.errors import InvalidArgument

load_catalogue()
ROOT = Path(__file__).resolve().parents[3]

UNIT = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], np.float32)
TINY = UNIT * np.float32(2.0**-14)
ONE_FACE = np.array([[0, 1, 2]], np.int32)


def _ray(o, d, tmax=2.0):
    return (
        np.array([o], np.float32),
        np.array([d], np.float32),
        np.array([tmax], np.float32),
    )


F32 = float.fromhex
# Embree 4.4 robust mode (Open3D's build) reports this ray's t one float32 step below the
# exact t and accepts it at tmax = that t, where the exact answer is a miss.
SHORT_T = _ray(
    (0.25, 0.25, F32("0x1.c790dap+0")), (0, 0, -F32("0x1.35ded6p+0")), F32("0x1.785ddp+0")
)
# The same for the Embree build inside point-cloud-utils and libigl's bindings.
SHORT_T_IGL = _ray(
    (0.25, 0.25, F32("0x1.7025fcp+1")), (0, 0, -F32("0x1.0c8bbep-1")), F32("0x1.5ef304p+2")
)
GRAZING = _ray((-0.75, 0.25, 2.0**-18), (1.0, 0.0, -(2.0**-18)))
OUTSIDE = _ray((0.5 + 2.0**-24, 0.5 + 2.0**-24, 1.0), (0, 0, -1.0))

#: target -> (modules it needs, property, vertices, rays)
PLANTED = {
    "libigl": (("igl",), "tri.interior_hit", TINY, _ray((2.0**-16, 2.0**-16, 1.0), (0, 0, -1))),
    "libigl:ray_mesh_intersect": (
        ("igl",),
        "tri.interior_hit",
        TINY,
        _ray((2.0**-16, 2.0**-16, 1.0), (0, 0, -1)),
    ),
    "libigl:embree": (("igl", "igl.embree"), "tri.tmax", UNIT, SHORT_T_IGL),
    "pcu": (("point_cloud_utils",), "tri.tmax", UNIT, SHORT_T_IGL),
    "open3d": (("open3d",), "tri.tmax", UNIT, SHORT_T),
    "warp": (("warp",), "ray.nonfinite", UNIT, _ray((0.25, 0.25, 1.0), (0, 0, -np.inf))),
    "mitsuba": (("mitsuba",), "tri.t_accuracy", UNIT, (*SHORT_T[:2], SHORT_T[2] * 2)),
    "vtk:cell_locator?tol=1e-06": (("vtkmodules",), "tri.clear_miss", UNIT, OUTSIDE),
    "vtk:obb_tree?tol=1e-06": (("vtkmodules",), "tri.clear_miss", UNIT, OUTSIDE),
    "trimesh": (("trimesh", "rtree"), "tri.interior_hit", UNIT, GRAZING),
    "trimesh:embree": (("trimesh", "embreex"), "tri.interior_hit", UNIT, GRAZING),
    "pyvista": (("pyvista", "trimesh", "embreex"), "tri.interior_hit", UNIT, GRAZING),
}


def _require(modules):
    """Import each module or skip with the reason; under CI (which installs the ecosystem
    extra) a missing library fails instead."""
    for module in modules:
        if os.environ.get("CI"):
            __import__(module)
        pytest.importorskip(module, reason=f"the library module {module!r} is not installed")


def _hex(x: float) -> str:
    return float(x).hex() if np.isfinite(x) else str(float(x))


def plant(tmp_path, spec, prop_id, vertices, rays, name="case.json"):
    """A counterexample file as a campaign stores it, with the adapter's recorded answer."""
    try:
        target = load_target(spec)
    except TargetUnusable as exc:
        pytest.skip(f"target {spec!r} does not load here: {exc}")
    o, d, t = rays
    answer = target.build(vertices, ONE_FACE).intersect(o, d, t)
    body = {
        "property": prop_id,
        "claim": get_property(prop_id).claim,
        "role": "first",
        "target": spec,
        "family": "planted",
        "seed": 0,
        "batch": 0,
        "index": 0,
        "shrunk": False,
        "case": {
            "arrays": {
                "vertices": array_to_json(vertices[None]),
                "faces": array_to_json(ONE_FACE),
            }
        },
        "target_rays": [
            {
                "method": "intersect",
                "origins": array_to_json(o),
                "directions": array_to_json(d),
                "tmax": array_to_json(t),
            }
        ],
        "target_answer": {"t": _hex(answer["t"][0]), "prim": int(answer["prim"][0])},
    }
    path = tmp_path / name
    path.write_text(json.dumps(body))
    return path, answer


_LINE = re.compile(r"^ray (\d+): .*?: face=(-?\d+) t=(\S+) \| exact: (.*)$")


def run_script(script, cwd):
    """Run the script in a fresh interpreter that cannot import robustray from the tree."""
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    proc = subprocess.run(
        [sys.executable, str(script)],
        cwd=cwd,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    rows = [m.groups() for m in map(_LINE.match, proc.stdout.splitlines()) if m]
    assert rows, proc.stdout
    return proc.stdout, rows


def test_every_ecosystem_target_has_a_writer():
    assert set(WRITER_MODULES) == set(ECOSYSTEM_TARGETS)
    bases = {spec.partition("?")[0] for spec in PLANTED}
    assert bases == set(ECOSYSTEM_TARGETS)


@pytest.mark.parametrize("spec", sorted(PLANTED))
def test_script_prints_what_the_adapter_recorded(tmp_path, spec):
    modules, prop_id, vertices, rays = PLANTED[spec]
    _require(modules)
    path, answer = plant(tmp_path, spec, prop_id, vertices, rays)
    py, md = write_report(path, tmp_path / "out")
    source = py.read_text()
    # Standalone: no robustray import, and every input written as a float.fromhex literal.
    imported = {
        (n.module if isinstance(n, ast.ImportFrom) else a.name).split(".")[0]
        for n in ast.walk(ast.parse(source))
        if isinstance(n, ast.Import | ast.ImportFrom)
        for a in n.names
    }
    assert not imported & {"robustray", "harness"}, imported
    for x in (*vertices.reshape(-1), *(a.reshape(-1) for a in rays)):
        for v in np.atleast_1d(x):
            if np.isfinite(v):
                assert f'"{float(v).hex()}"' in source
    out, rows = run_script(py, tmp_path)
    assert len(rows) == 1, out
    _, face, t, exact = rows[0]
    assert int(face) == int(answer["prim"][0]), out
    got = float.fromhex(t) if t not in ("inf", "nan", "-inf") else float(t)
    want = float(answer["t"][0])
    # Bit for bit: NaN for NaN, the sign of zero included.
    assert (np.isnan(got) and np.isnan(want)) or (
        got == want and np.signbit(got) == np.signbit(want)
    ), (out, want)
    text = md.read_text()
    assert prop_id in text and "**Why the exact answer is right.**" in text
    assert "robustray verify" in text or "robustray campaign" in text


def test_exact_answer_and_reasoning_in_the_report(tmp_path):
    """The exact answer is the oracle's and the reasoning its certificate (libigl's tiny
    triangle: an interior crossing at exact t = 1)."""
    _require(("igl",))
    modules, prop_id, vertices, rays = PLANTED["libigl"]
    path, answer = plant(tmp_path, "libigl", prop_id, vertices, rays)
    _, src, text = render(path)
    assert '(0, (0,), "1", float.fromhex("0x1.0000000000000p+0"))' in src
    assert "open interior of face 0 at exact t = 1" in text
    assert int(answer["prim"][0]) == -1  # libigl's determinant epsilon: the miss reproduced
    assert "answers\na miss" in text or "answers a miss" in text.replace("\n", " ")


def test_vertex_fan_reasoning(tmp_path):
    """A ray through a closed fan's vertex: the paragraph names the vertex, the faces and the
    winding."""
    _require(("igl",))
    ring = [(np.cos(a), np.sin(a), 0.0) for a in np.linspace(0, 2 * np.pi, 7)[:-1]]
    vertices = np.array([(0, 0, 0), *ring], np.float32)
    faces = np.array([(0, k, k % 6 + 1) for k in range(1, 7)], np.int32)
    global ONE_FACE
    saved, ONE_FACE = ONE_FACE, faces
    try:
        path, _ = plant(
            tmp_path, "libigl", "tri.watertight_vertex", vertices, _ray((0, 0, 1), (0, 0, -1))
        )
    finally:
        ONE_FACE = saved
    _, _, text = render(path)
    assert "passes exactly through vertex 0 at exact t = 1" in text
    assert "faces 0, 1, 2, 3, 4, 5" in text and "winds once" in text


def test_refuses_other_targets_and_files_without_intersect_calls(tmp_path):
    body = {"target": "mt32", "case": {"arrays": {}}}
    (tmp_path / "a.json").write_text(json.dumps(body))
    with pytest.raises(InvalidArgument, match="'mt32' is not an ecosystem built-in"):
        load_stored(tmp_path / "a.json")
    vertices = array_to_json(UNIT[None])
    body = {
        "target": "libigl",
        "case": {"arrays": {"vertices": vertices, "faces": array_to_json(ONE_FACE)}},
        "target_rays": [],
    }
    (tmp_path / "b.json").write_text(json.dumps(body))
    with pytest.raises(InvalidArgument, match="records no call of a ray into the target"):
        load_stored(tmp_path / "b.json")
    # A runner row that names no running property: its calls cannot be re-derived.
    body.update(property="api.no_crash", target_answer={"outcome": "crash", "exitcode": -11})
    (tmp_path / "d.json").write_text(json.dumps(body))
    with pytest.raises(InvalidArgument, match="names no property that was running"):
        load_stored(tmp_path / "d.json")
    (tmp_path / "c.json").write_text("[1, 2")
    with pytest.raises(InvalidArgument, match="not a readable JSON file"):
        load_stored(tmp_path / "c.json")


def test_cli(tmp_path):
    _require(("igl",))
    modules, prop_id, vertices, rays = PLANTED["libigl"]
    path, _ = plant(tmp_path, "libigl", prop_id, vertices, rays)
    res = CliRunner().invoke(main, ["bug-report", str(path), "--out", str(tmp_path / "o")])
    assert res.exit_code == 0, res.output
    assert "script: " in res.output and (tmp_path / "o" / "bugreport_case.md").is_file()
    (tmp_path / "bad.json").write_text(json.dumps({"target": "embree", "case": {}}))
    res = CliRunner().invoke(main, ["bug-report", str(tmp_path / "bad.json")])
    assert res.exit_code == 1
    assert "not an ecosystem built-in" in res.output


@pytest.mark.parametrize("spec", sorted(PLANTED))
def test_script_is_valid_python_without_the_library(tmp_path, spec):
    """Writing needs no library: the script is generated (and compiles) for every target."""
    _, prop_id, vertices, (o, d, t) = PLANTED[spec]
    body = {
        "property": prop_id,
        "target": spec,
        "family": "planted",
        "case": {
            "arrays": {"vertices": array_to_json(vertices[None]), "faces": array_to_json(ONE_FACE)}
        },
        "target_rays": [
            {
                "method": "intersect",
                "origins": array_to_json(o),
                "directions": array_to_json(d),
                "tmax": array_to_json(t),
            }
        ],
        "target_answer": {"t": "inf", "prim": -1},
    }
    path = tmp_path / "case.json"
    path.write_text(json.dumps(body))
    _, src, text = render(path)
    compile(src, "reproducer.py", "exec")
    assert "answers\na miss" in text or "answers a miss" in text.replace("\n", " ")


@pytest.mark.slow
def test_stored_campaign_counterexample_reproduces(tmp_path):
    """A counterexample as a campaign stores it (libigl on the tiny-triangle family; about
    45 s): both forms, shrunk and original, reproduce the recorded answer."""
    _require(("igl",))
    from harness.campaign.runner import run_campaign
    from harness.campaign.spec import CampaignSpec

    spec = CampaignSpec(
        targets=("libigl",),
        properties=("tri.interior_hit",),
        families=("tiny",),
        cases=40,
        batch_size=40,
        workers=1,
        shrink_time=5.0,
    )
    result = run_campaign(spec, tmp_path / "run", log=lambda msg: None, measure=False)
    (row,) = [r for r in result.summary["properties"] if r["id"] == "tri.interior_hit"]
    assert row["status"] == "fail", row
    path = tmp_path / "run" / row["counterexamples"][0]
    data = json.loads(path.read_text())
    for original in (False, True):
        py, md = write_report(path, tmp_path / "out", original=original)
        out, rows = run_script(py, tmp_path)
        recorded = data["original"]["target_answer"] if original else data["target_answer"]
        ((_, face, t, _),) = rows
        assert int(face) == recorded["prim"] and t == recorded["t"], (out, recorded)
        text = md.read_text()
        assert "robustray campaign --target 'libigl' --property tri.interior_hit" in text
        assert "libigl 2." in text  # the version recorded in campaign.json


def test_several_calls_are_cast_in_one_batch_and_said_so(tmp_path):
    """Rays of several intersect calls become one batch, the occlusion queries follow them,
    and the report says both."""
    o, d, t = OUTSIDE
    call = {
        "origins": array_to_json(o),
        "directions": array_to_json(d),
        "tmax": array_to_json(t),
    }
    body = {
        "property": "api.occluded_consistent",
        "target": "open3d",
        "family": "planted",
        "case": {
            "arrays": {"vertices": array_to_json(UNIT[None]), "faces": array_to_json(ONE_FACE)}
        },
        "target_rays": [
            {"method": "intersect", **call},
            {"method": "occluded", **call},
            {"method": "intersect", **call},
        ],
        "target_answer": {"hit": [False], "occluded": [True]},
    }
    path = tmp_path / "case.json"
    path.write_text(json.dumps(body))
    stored = load_stored(path)
    assert stored.origins.shape == (2, 3) and stored.recorded is None
    assert [c.tmax.size for c in stored.occluded] == [1]
    _, src, text = render(path)
    compile(src, "reproducer.py", "exec")
    flat = text.replace("\n", " ")
    assert "in 2 intersect calls" in flat and "1 occlusion query" in flat
    assert src.count("# ray ") == 2 and "test_occlusions" in src
    assert "OCC_EXACT = [False]" in src and "SAME = [0]" in src  # the ray outside the face


_OCC_LINE = re.compile(r"^occluded ray (\d+): .*?: occluded=(True|False)(.*) \| exact: (hit|miss)")


@pytest.mark.parametrize("spec", ["open3d", "warp", "mitsuba"])
def test_occlusion_queries_are_replayed(tmp_path, spec):
    """api.occluded_consistent asks intersect and occluded: the script makes both calls, and
    prints the library's occlusion answer as the adapter recorded it."""
    modules = PLANTED[spec][0]
    _require(modules)
    o, d, t = _ray((0.25, 0.25, 1.0), (0, 0, -1.0))
    target = load_target(spec)
    scene = target.build(UNIT, ONE_FACE)
    occluded = bool(scene.occluded(o, d, t)[0])
    path, _ = plant(tmp_path, spec, "api.occluded_consistent", UNIT, (o, d, t))
    data = json.loads(path.read_text())
    data["target_rays"].append({**data["target_rays"][0], "method": "occluded"})
    path.write_text(json.dumps(data))
    py, md = write_report(path, tmp_path / "out")
    out, rows = run_script(py, tmp_path)
    occ = [m.groups() for m in map(_OCC_LINE.match, out.splitlines()) if m]
    assert occ == [("0", str(occluded), "; its intersect (ray 0): hit", "hit")], out
    assert "occlusion query" in md.read_text().replace("\n", " ")


def _crash_file(tmp_path: Path, prop_id: str, target: str) -> Path:
    """A runner-row counterexample as the campaign stores one (no calls recorded), made from
    a stored verify counterexample of tri.interior_hit: its case and its recorded rays."""
    src = ROOT / "docs" / "findings" / "verify" / "mt32"
    (path,) = sorted(src.glob("tri.interior_hit__*__axis__*.json"))[:1]
    data = json.loads(path.read_text())
    body = {
        **{k: data[k] for k in ("family", "params", "precision", "seed", "batch", "index")},
        "property": prop_id,
        "via_property": "tri.interior_hit",
        "claim": get_property(prop_id).claim,
        "role": "crash",
        "target": target,
        "case": data["case"],
        "original_case": data["case"],
        "shrunk": False,
        "still_violates": True,
        "target_answer": {"outcome": "crash", "detail": "SIGSEGV", "exitcode": -11},
    }
    out = tmp_path / f"{prop_id}__tri.interior_hit__case.json"
    out.write_text(json.dumps(body))
    return out, data["target_rays"]


def test_crash_counterexample_gets_the_calls_its_property_makes(tmp_path):
    """A worker death records no call: the script makes the calls tri.interior_hit makes of
    the exact target on the case, which are the rays mt32 received for it (the first call
    depends on the case alone), and the report says where they come from."""
    path, recorded = _crash_file(tmp_path, "api.no_crash", "open3d")
    stored = load_stored(path)
    assert stored.derived_via == "tri.interior_hit"
    first = recorded[0]
    for k in ("origins", "directions", "tmax"):
        want = np.array([float.fromhex(h) for h in first[k]["hex"]], np.float32)
        assert getattr(stored.calls[0], k).reshape(-1).tobytes() == want.tobytes(), k
    _, src, text = render(path)
    compile(src, "reproducer.py", "exec")
    flat = text.replace("\n", " ")
    assert "records no call into Open3D" in flat and "`tri.interior_hit`" in flat
    assert "answers nothing: the worker process died" in flat
    assert "--property tri.interior_hit --family axis" in flat


def test_crash_counterexample_script_runs(tmp_path):
    _require(("open3d",))
    path, _ = _crash_file(tmp_path, "api.no_crash", "open3d")
    py, _ = write_report(path, tmp_path / "out")
    out, rows = run_script(py, tmp_path)
    assert len(rows) == load_stored(path).tmax.size, out


SURVEY = ROOT / "docs" / "findings" / "survey"
STORED = sorted(
    p
    for p in SURVEY.glob("*/*.json")
    if p.parent.name.replace("_", ":", 1) in ECOSYSTEM_TARGETS or p.parent.name in ECOSYSTEM_TARGETS
)
#: target -> the modules its reproducer imports
MODULES = {spec.partition("?")[0]: mods for spec, (mods, *_) in PLANTED.items()}


@pytest.mark.slow
@pytest.mark.parametrize("path", STORED, ids=lambda p: f"{p.parent.name}/{p.stem[:40]}")
def test_stored_survey_counterexamples_reproduce(tmp_path, path):
    """Every counterexample the survey stored for an ecosystem target (docs/findings/survey):
    its script prints the answer the campaign recorded, bit for bit."""
    data = json.loads(path.read_text())
    _require(MODULES[data["target"].partition("?")[0]])
    stored = load_stored(path)
    py, _ = write_report(path, tmp_path)
    out, rows = run_script(py, tmp_path)
    assert len(rows) == stored.tmax.size, out
    if stored.recorded is not None:
        ((_, face, t, _),) = rows
        assert int(face) == stored.recorded["prim"], out
        assert t == data["target_answer"]["t"], (out, data["target_answer"])
