"""The ecosystem built-ins as a set: names, extras, declared contracts, and the message a
missing library gives. These tests import no third-party library, so they always run."""

from __future__ import annotations

import importlib
import json
import tomllib

import pytest
from ecosystem_helpers import run_isolated
from targets_helpers import REPO

from harness.targets import BUILTIN_TARGETS, ECOSYSTEM_TARGETS, Contract

# The Python modules each extra provides (hidden from the child process below).
LIBRARIES = ["open3d", "warp", "mitsuba", "vtkmodules", "igl", "point_cloud_utils", "trimesh"]
LIBRARIES += ["pyvista", "rtree"]


def factory_of(name: str):
    module, _, attr = BUILTIN_TARGETS[name].partition(":")
    return getattr(importlib.import_module(module), attr)


def test_the_documented_names():
    assert set(ECOSYSTEM_TARGETS) == {
        "open3d",
        "warp",
        "mitsuba",
        "vtk:obb_tree",
        "vtk:cell_locator",
        "libigl",
        "libigl:ray_mesh_intersect",
        "libigl:embree",
        "pcu",
        "trimesh",
        "trimesh:embree",
        "pyvista",
    }
    assert set(ECOSYSTEM_TARGETS) <= set(BUILTIN_TARGETS)


def test_every_extra_is_in_pyproject_and_in_the_ecosystem_extra():
    extras = tomllib.loads((REPO / "pyproject.toml").read_text())["project"][
        "optional-dependencies"
    ]
    names = set(ECOSYSTEM_TARGETS.values())
    assert names <= set(extras)
    (everything,) = extras["ecosystem"]
    assert everything == f"robustray[{','.join(sorted(names, key=list(extras).index))}]"
    assert any(req.startswith("rtree") for req in extras["trimesh"])


@pytest.mark.parametrize("name", sorted(ECOSYSTEM_TARGETS))
def test_factory_declares_name_contract_precision_and_version_hook(name):
    factory = factory_of(name)
    assert factory.name == name
    # A Contract checks its terms when it is made: a declared one is a valid one.
    assert isinstance(factory.contract, Contract)
    assert factory.precision == factory.contract.precision
    assert callable(factory.version_info)


def test_a_missing_library_is_unusable_naming_the_extra():
    """In a child process where none of the libraries imports: every target fails to load
    with TargetUnusable naming `pip install 'robustray[EXTRA]'`, never an ImportError."""
    code = f"""
import json, sys
for lib in {LIBRARIES!r}:
    sys.modules[lib] = None  # import raises ImportError
from harness.targets import ECOSYSTEM_TARGETS, TargetUnusable, load_target
out = {{}}
for name in ECOSYSTEM_TARGETS:
    try:
        load_target(name)
        out[name] = "loaded"
    except TargetUnusable as exc:
        out[name] = str(exc)
print(json.dumps(out))
"""
    proc = run_isolated(code)
    assert proc.returncode == 0, proc.stderr[-2000:]
    messages = json.loads(proc.stdout.strip().splitlines()[-1])
    for name, extra in ECOSYSTEM_TARGETS.items():
        assert f"pip install 'robustray[{extra}]'" in messages[name], (name, messages[name])
        assert "importing it failed: ModuleNotFoundError" in messages[name]
    assert "libusb-1.0-0" in messages["open3d"]


def test_lazy_library_imports_once_and_reports_every_failure(monkeypatch):
    """A loaded library is imported once and the same module returned; a failed import is
    not remembered, so each call raises TargetUnusable again (and a later install works)."""
    from harness.targets import TargetUnusable
    from harness.targets import ecosystem as eco

    calls = []
    real = importlib.import_module

    def counting(name, *args):
        calls.append(name)
        return real(name, *args)

    monkeypatch.setattr(importlib, "import_module", counting)
    load_json = eco.lazy_library("json", target="t", extra="x")
    assert load_json() is json and load_json() is json
    assert calls == ["json"]

    missing = eco.lazy_library("no_such_module_for_robustray", target="t", extra="x")
    for _ in range(2):
        with pytest.raises(TargetUnusable, match=r"pip install 'robustray\[x\]'"):
            missing()
    assert calls.count("no_such_module_for_robustray") == 2
