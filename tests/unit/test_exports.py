"""Every module's exports are exactly what it defines and documents.

After Hypothesis's ``_check_exports`` (``hypothesis/strategies/__init__.py``), which asserts
that a package's ``__all__`` equals the public names it binds. One mechanism covers every
module of ``robustray``, ``harness`` and ``reports``:

- a public module (no component of its dotted name starts with an underscore) lists in
  ``__all__`` exactly the public names its own code defines, and any name it passes on from
  another module's ``__all__``; a public package also lists every public name it takes from
  its own modules (what it imports from elsewhere, it uses). A private module lists what its
  siblings take from it, every name of it defined there or passed on;
- every export of a public module is documented: a docstring for a function or class and for
  each public method of a class, a ``#:`` comment above a constant, or a mention in the module
  docstring;
  robustray's numeric kernels also state an "Error bound" (docs/design.md section 2);
- no module imports another module's underscore names or reaches into them through a module
  alias: private modules (``shapes/_watertight``, ``families/_spec``...) share their parts
  under plain names.
"""

from __future__ import annotations

import ast
import importlib
import inspect
import pkgutil
import types
from functools import cache
from pathlib import Path

import pytest

import harness
import reports
import robustray

ROOTS = [robustray, harness, reports]
MODULES = [
    name
    for root in ROOTS
    for name in [root.__name__]
    + sorted(m.name for m in pkgutil.walk_packages(root.__path__, f"{root.__name__}."))
]
PACKAGES = [
    name for name in MODULES if Path(importlib.import_module(name).__file__).name == "__init__.py"
]
# A public module: no component of its dotted name starts with an underscore.
PUBLIC = [name for name in MODULES if not any(p.startswith("_") for p in name.split("."))]
# The numeric kernels: each public function states its error bound.
KERNEL_MODULES = [
    "robustray.efloat",
    "robustray.eft",
    "robustray.interval",
    "robustray.mesh",
    "robustray.offset",
    "robustray.shapes.box",
    "robustray.shapes.sphere",
    "robustray.shapes.triangle",
]
# Names a module binds for a host to find by name rather than through __all__: pytest finds a
# plugin's hooks by their ``pytest_`` prefix.
HOOK_PREFIXES = ("pytest_",)


@cache
def _source(name: str) -> str:
    return Path(importlib.import_module(name).__file__).read_text()


def _tree(name: str) -> ast.Module:
    return ast.parse(_source(name))


def _bound_names(target: ast.expr) -> set[str]:
    if isinstance(target, ast.Name):
        return {target.id}
    if isinstance(target, ast.Tuple | ast.List):
        return set().union(*(_bound_names(t) for t in target.elts))
    return set()


def _top_level(name: str) -> dict[str, ast.stmt]:
    """The names a module's own top-level code binds (not its imports), with their statement."""
    out: dict[str, ast.stmt] = {}
    for node in _tree(name).body:
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef):
            out[node.name] = node
        elif isinstance(node, ast.Assign):
            for t in node.targets:
                out |= dict.fromkeys(_bound_names(t), node)
        elif isinstance(node, ast.AnnAssign):
            out |= dict.fromkeys(_bound_names(node.target), node)
    return out


def _defined(name: str) -> set[str]:
    """The public names a module's own top-level code binds."""
    return {n for n in _top_level(name) if not n.startswith(("_", *HOOK_PREFIXES))}


def _resolve(module: str, node: ast.ImportFrom) -> str:
    """The absolute module name a ``from ... import`` in ``module`` reads."""
    if node.level == 0:
        return node.module or ""
    package = module if module in PACKAGES else module.rsplit(".", 1)[0]
    base = package.rsplit(".", node.level - 1)[0] if node.level > 1 else package
    return f"{base}.{node.module}" if node.module else base


def test_the_module_list_is_complete():
    # Every module and package of the three trees is covered (and the kernel list is real).
    files = [f for root in ROOTS for f in Path(root.__file__).parent.rglob("*.py")]
    assert len(MODULES) == len(files)
    assert set(KERNEL_MODULES) <= set(PUBLIC)
    assert {"robustray", "robustray.shapes", "harness.families", "harness.oracle"} <= set(PACKAGES)


def _imported(name: str) -> dict[str, str]:
    """The names a module's top-level ``from ... import`` statements bind, with the absolute
    name of the module each is read from (a star import binds its source's ``__all__``)."""
    out = {}
    for node in _tree(name).body:
        if isinstance(node, ast.ImportFrom) and node.module != "__future__":
            source = _resolve(name, node)
            for alias in node.names:
                if alias.name == "*":
                    out |= dict.fromkeys(importlib.import_module(source).__all__, source)
                else:
                    out[alias.asname or alias.name] = source
    return out


def _own(name: str, source: str) -> bool:
    """Whether ``source`` is a submodule of the package ``name`` (a re-export, not a
    dependency)."""
    return source.startswith(f"{name}.")


@pytest.mark.parametrize("name", MODULES)
def test_all_is_what_the_module_defines_or_reexports(name):
    module = importlib.import_module(name)
    assert hasattr(module, "__all__"), f"{name} has no __all__"
    exported = module.__all__
    assert len(set(exported)) == len(exported), f"{name}.__all__ lists a name twice"
    public = _defined(name) | {n for n in exported if n.startswith("__") and hasattr(module, n)}
    imported = _imported(name)
    # A module may pass on a name of another module's __all__ (checked below).
    public |= {n for n in exported if n in imported}
    if name in PACKAGES:
        # Hypothesis's check: the public names the package binds, here those it defines and
        # those it takes from its own modules (what it imports from elsewhere, it uses).
        public |= {
            n
            for n, source in imported.items()
            if _own(name, source)
            and not n.startswith("_")
            and not isinstance(getattr(module, n), types.ModuleType)
        }
    assert set(exported) <= public, f"{name}: in __all__ but not defined: {set(exported) - public}"
    if name in PUBLIC:
        # A private module's __all__ is what its siblings take from it; a public one's is
        # its whole public surface.
        assert set(exported) == public, f"{name}: not in __all__: {sorted(public - set(exported))}"
    for n in set(exported) - _defined(name):
        if n in imported:
            source = importlib.import_module(imported[n])
            assert n in source.__all__, f"{name} passes on {n}, not in {imported[n]}.__all__"


@pytest.mark.parametrize("name", MODULES)
def test_what_a_module_takes_from_a_private_module_is_in_its_all(name):
    # A private module's __all__ is its siblings' interface: each name taken from it is listed.
    missing = []
    for node in ast.walk(_tree(name)):
        if not isinstance(node, ast.ImportFrom) or node.module == "__future__":
            continue
        source = _resolve(name, node)
        if source not in MODULES or source in PUBLIC:
            continue
        exported = importlib.import_module(source).__all__
        missing += [
            f"{a.name} (from {source})"
            for a in node.names
            if a.name != "*"
            and a.name not in exported
            and f"{source}.{a.name}" not in MODULES  # a submodule, not a name
        ]
    assert not missing, f"{name} takes names its private source does not list: {missing}"


@pytest.mark.parametrize("name", PACKAGES)
def test_a_package_reexports_only_its_modules_exports(name):
    package = importlib.import_module(name)
    for node in _tree(name).body:
        if not isinstance(node, ast.ImportFrom) or node.module == "__future__":
            continue
        source = importlib.import_module(_resolve(name, node))
        for alias in node.names:
            if alias.name == "*":
                continue  # binds exactly the source's __all__
            got = alias.asname or alias.name
            if isinstance(getattr(package, got), types.ModuleType):
                continue  # a submodule, imported so that the package can collect from it
            assert alias.name in source.__all__, f"{name} re-exports {alias.name}, unlisted"
            assert getattr(package, got) is getattr(source, alias.name)


def _undocumented(obj) -> list[str]:
    missing = [] if inspect.getdoc(obj) else [obj.__qualname__]
    if inspect.isclass(obj):
        for attr, raw in vars(obj).items():
            if attr.startswith("_"):
                continue
            if isinstance(raw, classmethod | staticmethod):
                raw = raw.__func__
            # An override is documented by the method it overrides (inspect.getdoc looks it up).
            if (inspect.isfunction(raw) or isinstance(raw, property)) and not inspect.getdoc(
                getattr(obj, attr)
            ):
                missing.append(f"{obj.__qualname__}.{attr}")
    return missing


def _commented(name: str, node: ast.stmt) -> bool:
    """A ``#:`` comment in the run of comment lines just above the assignment."""
    lines = _source(name).splitlines()
    k = node.lineno - 2
    while k >= 0 and lines[k].lstrip().startswith("#"):
        if lines[k].lstrip().startswith("#:"):
            return True
        k -= 1
    return False


@pytest.mark.parametrize("name", PUBLIC)
def test_every_export_is_documented(name):
    module = importlib.import_module(name)
    doc = inspect.getdoc(module)
    assert doc, f"{name} has no docstring"
    defined = _top_level(name)
    missing = []
    for attr in module.__all__:
        obj, node = getattr(module, attr), defined.get(attr)
        if node is None:
            continue  # passed on from another module, documented there
        if inspect.isclass(obj):
            missing += _undocumented(obj)
        elif isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef):
            # The def's own docstring, also under a decorator (lru_cache, a click group).
            if not ast.get_docstring(node):
                missing.append(attr)
        elif not (_commented(name, node) or attr in doc):
            missing.append(attr)  # a constant: a #: comment or the module docstring names it
    assert not missing, f"{name}: undocumented {missing}"


@pytest.mark.parametrize("name", KERNEL_MODULES)
def test_every_kernel_states_its_error_bound(name):
    module = importlib.import_module(name)
    kernels = [
        getattr(module, a)
        for a in module.__all__
        if inspect.isfunction(getattr(module, a)) and getattr(module, a).__module__ == name
    ]
    assert kernels
    missing = [f.__name__ for f in kernels if "Error bound\n    -----------" not in f.__doc__]
    assert not missing, f"{name}: no 'Error bound' section in {missing}"


@pytest.mark.parametrize("name", MODULES)
def test_no_module_reaches_into_another_modules_underscore_names(name):
    tree = _tree(name)
    found = []
    module_aliases = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module != "__future__":
            source = _resolve(name, node)
            for alias in node.names:
                bound = alias.asname or alias.name
                try:
                    importlib.import_module(f"{source}.{alias.name}")
                except ImportError:
                    if alias.name.startswith("_"):
                        found.append(f"from {source} import {alias.name}")
                else:
                    module_aliases.add(bound)  # a module: private ones share plain names
        elif isinstance(node, ast.Import):
            for alias in node.names:
                module_aliases.add(alias.asname or alias.name.split(".")[0])
    for node in ast.walk(tree):
        if (
            isinstance(node, ast.Attribute)
            and isinstance(node.value, ast.Name)
            and node.value.id in module_aliases
            and node.attr.startswith("_")
            and not node.attr.startswith("__")
        ):
            found.append(f"{node.value.id}.{node.attr} (line {node.lineno})")
    assert not found, f"{name} uses another module's private names: {found}"
