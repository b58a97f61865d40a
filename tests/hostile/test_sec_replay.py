"""``robustray replay FILE`` treats the file as data: it loads no target the file names but a
built-in one unless the command line says so, never imports the file's plugins, and checks the
whole file (schema, shapes, dtypes, exact floats) before it uses any of it."""

from __future__ import annotations

import copy
import json
import re
import shutil
from pathlib import Path

import pytest
from click.testing import CliRunner

from harness.cli import main
from harness.exitcodes import ERR, VIOLATIONS
from harness.replay import validate_counterexample

HERE = Path(__file__).resolve().parent
BASE = json.loads((HERE / "sec_files" / "edge_mt32.json").read_text())


@pytest.fixture
def mark(tmp_path, monkeypatch):
    """The path a marker target or plugin writes when it is imported (a fresh copy of each per
    test, so an import in an earlier test cannot hide one here)."""
    path = tmp_path / "imported"
    monkeypatch.setenv("ROBUSTRAY_SEC_MARK", str(path))
    for name in ("sec_marker_target.py", "sec_marker_plugin.py"):
        shutil.copy(HERE / name, tmp_path / name)
    return path


def _write(tmp_path: Path, data: object, name: str = "cx.json") -> Path:
    path = tmp_path / name
    path.write_text(json.dumps(data) if not isinstance(data, str) else data)
    return path


def _replay(*args: str):
    return CliRunner().invoke(main, ["replay", *map(str, args), "--timeout", "60"])


@pytest.mark.parametrize(
    "target, kind",
    [
        ("{dir}/sec_marker_target.py:factory", "a Python file"),
        ("os:system", "a Python module"),
        ("c:{dir}/libevil.so", "a shared library"),
        ("some_plugin_target", "a target registered by a plugin"),
    ],
)
def test_a_file_naming_a_target_loads_nothing_and_says_how_to_allow_it(
    tmp_path, mark, target, kind
):
    # Before: replay loaded whatever "target" named, in a worker, without asking.
    spec = target.format(dir=tmp_path)
    cx = _write(tmp_path, {**BASE, "target": spec})
    res = _replay(cx)
    assert res.exit_code == ERR, res.output
    assert f"names target {spec!r}: {kind}" in res.output
    assert "--target" in res.output and "--trust-file" in res.output
    assert not mark.exists()


def test_the_files_plugins_are_never_imported(tmp_path, mark):
    # Before: replay imported the file's "plugins" in its own process, then in the worker.
    cx = _write(tmp_path, {**BASE, "plugins": [str(tmp_path / "sec_marker_plugin.py")]})
    for extra in ((), ("--trust-file",)):
        res = _replay(cx, *extra)
        assert res.exit_code == VIOLATIONS, res.output  # mt32 still misses the edge
        assert "which replay never imports from a file" in res.output
        assert not mark.exists()


def test_trust_file_loads_the_files_target_and_target_replaces_it(tmp_path, mark):
    cx = _write(tmp_path, {**BASE, "target": f"{tmp_path}/sec_marker_target.py:factory"})
    res = _replay(cx, "--target", "robustray")
    assert "robustray (--target; the file names" in res.output
    assert not mark.exists()
    res = _replay(cx, "--trust-file")
    assert res.exit_code == VIOLATIONS, res.output
    assert "loaded on --trust-file" in res.output
    assert mark.read_text() == "imported the target\n"


def test_a_built_in_target_replays_without_asking(tmp_path):
    res = _replay(_write(tmp_path, BASE))
    assert res.exit_code == VIOLATIONS, res.output
    assert "still violates tri.watertight_edge" in res.output


def _edited(path: str, value: object) -> dict:
    data = copy.deepcopy(BASE)
    *parents, last = path.split(".")
    node = data
    for p in parents:
        node = node[int(p)] if isinstance(node, list) else node[p]
    if value is KeyError:
        del node[last]
    elif isinstance(node, list):
        node[int(last)] = value
    else:
        node[last] = value
    return data


BAD_FILES = [
    # (what, file content, what the message must say)
    ("not JSON", "{", "is not valid JSON"),
    ("a JSON list", [BASE], "at the top level: a list of 1 items is not of type 'object'"),
    ("no case", _edited("case", KeyError), "'case' is a required property"),
    ("case of another type", _edited("case", "edge"), "at case: 'edge' is not of type 'object'"),
    ("an unknown key", {**BASE, "run_this": "os.system"}, "'run_this' was unexpected"),
    (
        "an unknown dtype",
        _edited("case.arrays.origins.dtype", "complex64"),
        "at case.arrays.origins",
    ),
    (
        "an int array without values (KeyError: 'values' before)",
        _edited("case.arrays.faces.values", KeyError),
        "at case.arrays.faces",
    ),
    (
        "too few values for the shape",
        _edited("case.arrays.tmax.hex", []),
        "case: arrays.tmax.hex holds 0 values; shape \\[1, 1\\] and dtype float32 need a list of 1",
    ),
    (
        "a hex float overflowing float32 (inf before)",
        _edited("case.arrays.origins.hex.0", "0x1.0p+200"),
        "arrays.origins.hex\\[0\\]='0x1.0p\\+200' overflows float32",
    ),
    (
        "a hex float underflowing float32 (0 before)",
        _edited("case.arrays.directions.hex.1", "0x1.0p-200"),
        "arrays.directions.hex\\[1\\]='0x1.0p-200' underflows float32",
    ),
    (
        "a hex float that float32 would round",
        _edited("case.arrays.vertices.hex.0", "0x1.0000000001p+0"),
        "arrays.vertices.hex\\[0\\]='0x1.0000000001p\\+0' is not a float32 value",
    ),
    (
        "a hex float overflowing float64 (OverflowError before)",
        _edited("original_case.meta.theta.hex.0", "0x1.0p+5000"),
        "original_case: meta.theta.hex\\[0\\]='0x1.0p\\+5000' overflows float64",
    ),
    (
        "a shape that does not fit the case",
        _edited("case.arrays.origins.shape", [3, 1]),
        "case: origins=array\\(shape=\\(3, 1\\), dtype=float32\\) must be a 3-d float32 array",
    ),
    ("an unknown property", _edited("property", "tri.nope"), "unknown property|tri.nope"),
    ("an unknown family", _edited("family", "nope"), "family 'nope'|nope"),
    ("a negative seed", _edited("seed", -1), "at seed: -1 is less than the minimum"),
]


@pytest.mark.parametrize("what, data, message", BAD_FILES, ids=[b[0] for b in BAD_FILES])
def test_a_bad_file_is_a_clear_error_naming_the_file_and_the_field(tmp_path, what, data, message):
    cx = _write(tmp_path, data)
    res = _replay(cx)
    assert res.exit_code == ERR, res.output
    assert res.output.startswith(f"robustray replay: {cx}"), res.output
    assert "Traceback" not in res.output
    assert re.search(message, res.output), res.output


def test_every_counterexample_the_repository_stores_matches_the_schema():
    # The schema is strict (no unknown keys): a field the runner starts writing must be
    # described there, or replay would refuse the files it writes itself.
    root = Path(__file__).resolve().parents[2]
    files = sorted(root.glob("tests/golden/expected/**/counterexamples/*.json"))
    files += sorted(root.glob("docs/findings/survey/**/*.json"))
    assert files
    for path in files:
        validate_counterexample(json.loads(path.read_text()), str(path))
