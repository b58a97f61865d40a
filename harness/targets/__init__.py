"""Intersector targets: the registry of built-ins and the loader (capability discovery and the
target record are :class:`~harness.targets.info.TargetInfo`).

A target spec (docs/design.md section 6) is one of

- a built-in name, a key of :data:`BUILTIN_TARGETS`;
- ``package.module:attr`` (``attr`` may be dotted: ``module:Class.create``);
- ``path/to/file.py:attr``, loaded as a module without leaving its directory on ``sys.path``;
- ``c:path/to/lib.so``, a shared library exporting ``rr_build``, ``rr_intersect`` and
  ``rr_release`` (``robustray verify --c-lib PATH``).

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

import hashlib
import importlib
import importlib.metadata
import importlib.util
import os
import sys
from pathlib import Path
from typing import Any

import robustray
from robustray.errors import InvalidArgument, describe

from .errors import TargetRaised, TargetUnusable
from .info import TargetInfo, declared_precision, typed_attribute

__all__ = [
    "BUILTIN_TARGETS",
    "TargetInfo",
    "TargetRaised",
    "TargetUnusable",
    "declared_precision",
    "load_target",
    "parse_spec",
    "typed_attribute",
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
}

_FORMS = "a built-in name ({}), package.module:factory, path/to/file.py:factory or c:path/to/lib.so"


def parse_spec(spec: str) -> tuple[str, str, str]:
    """Split a spec into (kind, location, attribute); location is a module, file or library."""
    if not isinstance(spec, str) or not spec:
        raise InvalidArgument(
            f"target={describe(spec)} must be a non-empty string: "
            + _FORMS.format(", ".join(BUILTIN_TARGETS))
        )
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


def _import_file(path: Path) -> Any:
    """Import ``path`` as a module; its directory is on sys.path only while it executes."""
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
    directory = str(path.parent)
    sys.path.insert(0, directory)  # lets the file import its siblings while it loads
    try:
        mod_spec.loader.exec_module(module)
    except BaseException:
        del sys.modules[mod_name]
        raise
    finally:
        sys.path.remove(directory)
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
    top = module_name.partition(".")[0]
    mod = sys.modules.get(top)
    version = getattr(mod, "__version__", None)
    if version is None:
        try:
            version = importlib.metadata.version(top)
        except importlib.metadata.PackageNotFoundError:
            return {}
    return {top: str(version)}


def _file_digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def load_target(spec: str, *, probe: bool = True) -> TargetInfo:
    """Resolve a target spec into a :class:`TargetInfo`.

    Parameters
    ----------
    spec : str
        A built-in name, ``package.module:attr``, ``path/to/file.py:attr`` or ``c:PATH``.
    probe : bool
        Build the target on a one-triangle scene to discover its name, precision and
        capabilities (default). Pass False to only import it (for example in a parent
        process that must not run foreign code); capabilities are then None.

    Raises
    ------
    InvalidArgument
        ``spec`` is not of one of the forms above.
    TargetUnusable
        The module, file or library does not import or load, the attribute is missing or
        not callable, the factory does not build the probe scene, or the probe's answers
        are not of the documented form.
    """
    kind, location, attr = parse_spec(spec)
    version: dict[str, str] = {}
    if kind == "c":
        from .cabi import c_factory

        path = Path(location).expanduser().resolve()
        factory = c_factory(path)
        spec = f"c:{path}"
        version = {"library": str(path), "sha256": _file_digest(path)}
        # The C ABI is float32 in and out (docs/design.md section 6).
        declared = "float32"
    else:
        try:
            if kind == "file":
                path = Path(location).expanduser().resolve()
                module = _import_file(path)
                spec = f"{path}:{attr}"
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
        for holder in (factory, module):
            extra = getattr(holder, "version_info", None)
            if callable(extra):
                version.update({str(k): str(v) for k, v in extra().items()})
                break
        declared = declared_precision(factory, spec) or declared_precision(module, spec)
    info = TargetInfo(
        spec=spec,
        kind=kind,
        name=typed_attribute(factory, "name", str) or spec,
        factory=factory,
        precision=declared,
        version=version,
    )
    return info.probe() if probe else info
