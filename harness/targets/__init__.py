"""Intersector targets: the registry of built-ins and the loader (capability discovery and the
target record are :class:`~harness.targets.info.TargetInfo`).

A target spec (docs/design.md section 6) is ``SPEC[?key=value[&key=value...]]`` where SPEC is

- a built-in name, a key of :data:`BUILTIN_TARGETS` (checked first: a built-in name may hold
  a ``:``);
- ``package.module:attr`` (``attr`` may be dotted: ``module:Class.create``);
- ``path/to/file.py:attr``, loaded under a private module name; it may import its siblings,
  but never shadows an installed package (a ``pybullet.py`` doing ``import pybullet`` gets
  the library);
- ``c:path/to/lib.so``, a shared library exporting ``rr_build``, ``rr_intersect`` and
  ``rr_release`` (``robustray verify --c-lib PATH``).

The parameters after ``?`` are passed to the factory as keyword arguments
(:func:`split_spec`); the target's id is its canonical spec (:func:`canonical_spec`), so two
configurations of one adapter are two targets.

``attr`` is a factory ``factory(vertices (V, 3) float32, faces (F, 3) int32) -> intersector``.
A factory may also offer the optional batched protocol: a callable attribute
``factory.build_batch(vertices (S, V, 3) float32, faces (F, 3) int32)`` returning an object
whose ``intersect(origins (S, R, 3), directions (S, R, 3), tmax (S, R))`` answers (S, R)
arrays (docs/design.md section 6); :meth:`TargetInfo.build_batch` builds it, validated.
:func:`load_target` resolves it into a :class:`TargetInfo`, which builds validated
intersectors (:class:`~harness.targets.validation.CheckedIntersector`) and records what the
environment record needs: name, precision, capabilities, versions.

Anything that stops a target from importing or building, and any answer of the wrong form,
raises :class:`~harness.targets.errors.TargetUnusable` (exit code 3).
"""

from __future__ import annotations

import functools
import hashlib
import importlib
import importlib.abc
import importlib.machinery
import importlib.metadata
import importlib.util
import inspect
import json
import os
import sys
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import robustray
from robustray.errors import InvalidArgument, describe

from .contract import (
    DEFAULT_CONTRACT,
    Contract,
    contract_of,
    declared_terms,
    parse_contract_options,
)
from .errors import SceneRefused, TargetRaised, TargetUnusable
from .info import TargetInfo, declared_precision, typed_attribute

__all__ = [
    "BUILTIN_TARGETS",
    "SceneRefused",
    "Contract",
    "DEFAULT_CONTRACT",
    "ECOSYSTEM_TARGETS",
    "TargetInfo",
    "TargetRaised",
    "TargetUnusable",
    "canonical_spec",
    "contract_of",
    "declared_precision",
    "declared_terms",
    "load_target",
    "parse_contract_options",
    "parse_spec",
    "split_spec",
    "typed_attribute",
    "version_hook",
]

#: Built-in target name -> ``module:factory`` (imported only when the target is loaded).
BUILTIN_TARGETS: dict[str, str] = {
    "robustray": "harness.targets.robustray_target:factory",
    "mt32": "harness.targets.mt32:factory",
    "mt32-exact": "harness.targets.mt32_exact:factory",
    "mt64": "harness.targets.mt64:factory",
    "embree": "harness.targets.embree:robust_factory",
    "embree-fast": "harness.targets.embree:fast_factory",
    "exact": "harness.targets.exact_target:factory",
    # Third-party ray casters, each an optional extra (harness/targets/ecosystem.py).
    "open3d": "harness.targets.open3d:factory",
    "warp": "harness.targets.warp:factory",
    "mitsuba": "harness.targets.mitsuba:factory",
    "vtk:obb_tree": "harness.targets.vtk:obb_tree_factory",
    "vtk:cell_locator": "harness.targets.vtk:cell_locator_factory",
    "libigl": "harness.targets.libigl:factory",
    "libigl:ray_mesh_intersect": "harness.targets.libigl:ray_mesh_intersect_factory",
    "libigl:embree": "harness.targets.libigl:embree_factory",
    "pcu": "harness.targets.pcu:factory",
    "trimesh": "harness.targets.trimesh:factory",
    "trimesh:embree": "harness.targets.trimesh:embree_factory",
    "pyvista": "harness.targets.pyvista:factory",
}

#: Built-in targets that wrap a third-party library -> the extra that installs it
#: (``pip install 'robustray[EXTRA]'``; ``robustray[ecosystem]`` installs them all).
ECOSYSTEM_TARGETS: dict[str, str] = {
    "open3d": "open3d",
    "warp": "warp",
    "mitsuba": "mitsuba",
    "vtk:obb_tree": "vtk",
    "vtk:cell_locator": "vtk",
    "libigl": "libigl",
    "libigl:ray_mesh_intersect": "libigl",
    "libigl:embree": "libigl",
    "pcu": "pcu",
    "trimesh": "trimesh",
    "trimesh:embree": "trimesh",
    "pyvista": "pyvista",
}

_FORMS = "a built-in name ({}), package.module:factory, path/to/file.py:factory or c:path/to/lib.so"
# Attributes of a factory that a bound (parameterised) factory keeps.
_KEPT = ("contract", "name", "precision", "version_info")


def _param_value(text: str) -> Any:
    """A parameter's value: the JSON scalar ``text`` spells, else ``text`` itself."""
    try:
        value = json.loads(text)
    except ValueError:
        return text
    return value if value is None or isinstance(value, (bool, int, float, str)) else text


def _canonical_value(value: Any) -> str:
    """A value's text in a canonical spec; it reads back (:func:`_param_value`) as itself."""
    if isinstance(value, str):
        # A string that would read back as another JSON scalar is written quoted.
        return json.dumps(value) if _param_value(value) != value else value
    return json.dumps(value)


def split_spec(spec: str) -> tuple[str, dict[str, Any]]:
    """``SPEC?key=value&...`` -> (SPEC, {key: value}); values are JSON scalars when they
    parse as one (numbers, true/false/null, quoted strings), else strings."""
    if not isinstance(spec, str) or not spec:
        raise InvalidArgument(
            f"target={describe(spec)} must be a non-empty string: "
            + _FORMS.format(", ".join(BUILTIN_TARGETS))
        )
    base, sep, query = spec.partition("?")
    params: dict[str, Any] = {}
    if not sep:
        return base, params
    if not query:
        raise InvalidArgument(f"target={spec!r} ends with '?' but names no key=value parameter")
    for item in query.split("&"):
        key, eq, text = item.partition("=")
        if not eq or not key.isidentifier():
            raise InvalidArgument(
                f"target={spec!r}: parameter {item!r} must be key=value with an identifier "
                "key, e.g. SPEC?tol=1e-06&mode=fast"
            )
        if key in params:
            raise InvalidArgument(f"target={spec!r} gives parameter {key!r} twice")
        params[key] = _param_value(text)
    return base, params


def canonical_spec(spec: str) -> str:
    """The target's id: its spec with the parameters sorted by key and written in canonical
    JSON form (``vtk:cell_locator?tol=1e-06``); a spec without parameters is unchanged."""
    base, params = split_spec(spec)
    return _join(base, params)


def _join(base: str, params: Mapping[str, Any]) -> str:
    if not params:
        return base
    return base + "?" + "&".join(f"{k}={_canonical_value(params[k])}" for k in sorted(params))


def parse_spec(spec: str) -> tuple[str, str, str]:
    """Split a spec into (kind, location, attribute); location is a module, file or library.

    Parameters (``?key=value``) are not part of it: :func:`split_spec` reads them.
    """
    spec, _ = split_spec(spec)
    if spec in BUILTIN_TARGETS:
        module, _, attr = BUILTIN_TARGETS[spec].partition(":")
        return "builtin", module, attr
    if spec.startswith("c:"):
        return "c", spec[2:], ""
    location, sep, attr = spec.rpartition(":")
    if not sep or not location or not attr:
        raise InvalidArgument(
            f"target={spec!r} is not a built-in target nor of the form module:factory; "
            "a target is " + _FORMS.format(", ".join(BUILTIN_TARGETS))
        )
    if location.endswith(".py") or "/" in location or os.sep in location:
        return "file", location, attr
    return "module", location, attr


class _SiblingFinder(importlib.abc.MetaPathFinder):
    """Finds a target file's siblings while the file executes, after every other finder.

    Installed packages and the standard library come first, so a target file named like the
    library it wraps (``pybullet.py`` doing ``import pybullet``) imports the library, not
    itself; and the file's own name is never found here, so without the library installed
    that import fails instead of importing the file a second time.
    """

    def __init__(self, directory: str, own_name: str) -> None:
        self.directory = directory
        self.own_name = own_name

    def find_spec(self, fullname: str, path: Any = None, target: Any = None) -> Any:
        if path is not None or fullname == self.own_name:
            return None  # submodules are found through their package; the file is not its own
        return importlib.machinery.PathFinder.find_spec(fullname, [self.directory])


def _import_file(path: Path) -> Any:
    """Import ``path`` under a private module name; while it executes it may import its
    siblings (found after installed packages: :class:`_SiblingFinder`), and nothing of it is
    left on ``sys.path`` or ``sys.meta_path``."""
    if not path.is_file():
        raise TargetUnusable(f"target file {str(path)!r} does not exist")
    digest = hashlib.sha1(str(path).encode()).hexdigest()[:12]
    mod_name = f"_robustray_target_{path.stem.replace('-', '_')}_{digest}"
    if mod_name in sys.modules:
        return sys.modules[mod_name]
    mod_spec = importlib.util.spec_from_file_location(mod_name, path)
    if mod_spec is None or mod_spec.loader is None:
        raise TargetUnusable(f"target file {str(path)!r} cannot be loaded as a Python module")
    module = importlib.util.module_from_spec(mod_spec)
    # Registered before exec, as importlib does, so dataclasses and pickling inside it work.
    sys.modules[mod_name] = module
    finder = _SiblingFinder(str(path.parent), path.stem)
    sys.meta_path.append(finder)
    try:
        mod_spec.loader.exec_module(module)
    except BaseException:
        del sys.modules[mod_name]
        raise
    finally:
        sys.meta_path.remove(finder)
    return module


def _resolve(obj: Any, attr: str, where: str) -> Any:
    for part in attr.split("."):
        if not hasattr(obj, part):
            names = sorted(
                n for n in dir(obj) if not n.startswith("_") and callable(getattr(obj, n))
            )
            raise TargetUnusable(
                f"{where} has no attribute {attr!r}; callables it defines: "
                f"{', '.join(names) or '(none)'}"
            )
        obj = getattr(obj, part)
    return obj


def _package_version(module_name: str) -> dict[str, str]:
    """The version of the distribution(s) that provide the module's top-level package
    (``importlib.metadata.packages_distributions``: ``cv2`` is opencv-python), else the
    package's ``__version__``; {} when neither is known."""
    top = module_name.partition(".")[0]
    out = {}
    for dist in sorted(set(importlib.metadata.packages_distributions().get(top, ()))):
        try:
            out[dist] = importlib.metadata.version(dist)
        except importlib.metadata.PackageNotFoundError:
            continue
    if out:
        return out
    version = getattr(sys.modules.get(top), "__version__", None)
    return {} if version is None else {top: str(version)}


def version_hook(holder: object, spec: str, who: str) -> dict[str, str]:
    """What ``holder.version_info()`` returns, as strings ({} when it has no such hook).

    The hook is documented (docs/design.md section 6.2): a dict such as ``{"open3d":
    "0.20.0", "embree": "4.4"}``, whose entries override the versions found automatically.
    """
    hook = getattr(holder, "version_info", None)
    if not callable(hook):
        return {}
    try:
        data = hook()
    except Exception as exc:
        raise TargetUnusable(
            f"target {spec!r}: {who}'s version_info() raised {type(exc).__name__}: {exc}"
        ) from exc
    if not isinstance(data, Mapping):
        raise TargetUnusable(
            f"target {spec!r}: {who}'s version_info() returned {describe(data)}; expected a "
            'dict such as {"mylib": "1.2.3"}'
        )
    return {str(k): str(v) for k, v in data.items()}


def _file_digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _accepts(fn: Any, params: Mapping[str, Any]) -> bool | None:
    """Whether ``fn(vertices, faces, **params)`` binds; None when ``fn`` has no signature."""
    try:
        sig = inspect.signature(fn)
    except (TypeError, ValueError):
        return None
    try:
        sig.bind(None, None, **params)
    except TypeError:
        return False
    return True


def _bind(factory: Any, params: Mapping[str, Any], spec: str, kind: str) -> Any:
    """``factory`` with ``params`` bound as keyword arguments, keeping its attributes.

    ``build_batch`` is bound too when it accepts the parameters; otherwise it is left out and
    the target runs scene by scene, which is always the parameterised factory's answer.
    """
    if not params:
        return factory
    if kind == "c":
        raise InvalidArgument(
            f"target {spec!r}: a C library target takes no parameters "
            f"(got {', '.join(sorted(params))})"
        )
    ok = _accepts(factory, params)
    if ok is False:
        try:
            sig = inspect.signature(factory)
            names = [
                n
                for i, (n, p) in enumerate(sig.parameters.items())
                if i >= 2 and p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY)
            ]
        except (TypeError, ValueError):
            names = []
        unknown = [k for k in params if k not in names]
        raise InvalidArgument(
            f"target {spec!r}: unknown parameter {', '.join(map(repr, unknown)) or '?'}; "
            f"its factory accepts {', '.join(map(repr, names)) or 'no parameters'}"
        )
    bound = functools.partial(factory, **params)
    for attr in _KEPT:
        if hasattr(factory, attr):
            setattr(bound, attr, getattr(factory, attr))
    batch = getattr(factory, "build_batch", None)
    if callable(batch) and _accepts(batch, params):
        bound.build_batch = functools.partial(batch, **params)
    return bound


def _default_name(kind: str, base: str, location: str, attr: str) -> str:
    """A target's name when it declares none: the built-in name, the factory's attribute
    name, or the library's file name (never a directory path)."""
    if kind == "builtin":
        return base
    if kind == "c":
        return Path(location).name
    return attr


def load_target(
    spec: str, *, probe: bool = True, contract: Mapping[str, Any] | Contract | None = None
) -> TargetInfo:
    """Resolve a target spec into a :class:`TargetInfo`.

    Parameters
    ----------
    spec : str
        ``SPEC[?key=value&...]``: a built-in name, ``package.module:attr``,
        ``path/to/file.py:attr`` or ``c:PATH``, with parameters passed to the factory as
        keyword arguments (:func:`split_spec`).
    probe : bool
        Build the target on a one-triangle scene to discover its name, precision,
        capabilities and the intersector's own contract and version (default). Pass False to
        only import it (for example in a parent process that must not run foreign code);
        capabilities are then None.
    contract : mapping of contract terms, Contract or None
        Terms that override what the target declares (``--contract``; docs/design.md
        section 6.6).

    Raises
    ------
    InvalidArgument
        ``spec`` is not of one of the forms above, a parameter is not one the factory
        accepts, or a contract term or value is unknown.
    TargetUnusable
        The module, file or library does not import or load, the attribute is missing or
        not callable, the factory does not build the probe scene, or the probe's answers
        are not of the documented form.
    """
    from . import fpenv

    base, params = split_spec(spec)
    kind, location, attr = parse_spec(base)
    overrides = parse_contract_options(contract)
    version: dict[str, str] = {}
    module = None
    if kind == "c":
        from .cabi import c_factory

        path = Path(location).expanduser().resolve()
        with fpenv.guard(f"loading target {spec!r}"):
            factory = c_factory(path)
        base = f"c:{path}"
        version = {"library": str(path), "sha256": _file_digest(path)}
        # The C ABI is float32 in and out (docs/design.md section 6).
        declared = "float32"
    else:
        try:
            with fpenv.guard(f"loading target {spec!r}"):
                if kind == "file":
                    path = Path(location).expanduser().resolve()
                    module = _import_file(path)
                    base = f"{path}:{attr}"
                    version = {"file": str(path), "sha256": _file_digest(path)}
                    where = f"target file {str(path)!r}"
                else:
                    module = importlib.import_module(location)
                    where = f"module {location!r}"
        except TargetUnusable:
            raise
        except Exception as exc:
            raise TargetUnusable(
                f"target {spec!r} does not import: {type(exc).__name__}: {exc}"
            ) from exc
        factory = _resolve(module, attr, where)
        if not callable(factory):
            raise TargetUnusable(
                f"target {spec!r}: {attr!r} is {describe(factory)}, not a callable "
                "factory(vertices, faces)"
            )
        if kind == "module":
            version = _package_version(location)
        elif kind == "builtin":
            version = {"robustray": robustray.__version__}
        declared = declared_precision(factory, spec) or declared_precision(module, spec)
    for holder, who in ((factory, "the factory"), (module, "the module")):
        hooked = version_hook(holder, spec, who) if holder is not None else {}
        if hooked:
            version.update(hooked)
            break
    terms = declared_terms(factory, f"target {spec!r}: the factory's contract attribute")
    info = TargetInfo(
        spec=_join(base, params),
        kind=kind,
        name=typed_attribute(factory, "name", str) or _default_name(kind, base, location, attr),
        factory=_bind(factory, params, spec, kind),
        precision=declared,
        version=version,
        parameters=dict(params),
        declared=terms,
        overrides=overrides,
    )
    info.resolve_contract()
    return info.probe() if probe else info
