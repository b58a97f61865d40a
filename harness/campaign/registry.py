"""Where the runner finds families and targets: plugin registrations, then the built-ins.

Plugins are modules named in :attr:`CampaignSpec.plugins` (``--plugin`` on the command line);
the runner imports them in the main process and in every worker, so what they register with
:func:`register_family`, :func:`register_target` and :func:`harness.properties.register` is
visible everywhere. Names not registered by a plugin go to the built-ins:
``harness.families`` (``gen`` and ``CaseBatch.from_json``) and
``harness.targets.load_target``.
"""

from __future__ import annotations

import hashlib
import importlib
import importlib.util
import os
import sys
from collections.abc import Callable, Iterable, Mapping
from typing import Any

from harness.properties import TargetInfo, load_catalogue
from harness.targets.contract import contract_of
from robustray.errors import InvalidArgument, describe
from robustray.precision import FLOAT32, FLOAT64, Precision

from .protocols import Batch, FamilySource, Generator

__all__ = [
    "case_granularity",
    "check_family_kinds",
    "get_family",
    "import_plugins",
    "load_target",
    "precision_named",
    "register_family",
    "register_target",
    "target_info",
]

_FAMILIES: dict[str, FamilySource] = {}
_TARGETS: dict[str, Callable[[], Any]] = {}


def register_family(
    name: str,
    gen: Generator,
    from_json: Callable[[Mapping[str, Any]], Batch],
    strategy: Callable[[Mapping[str, Any], Precision], Any] | None = None,
) -> FamilySource:
    """Register a plugin family (it shadows a built-in family of the same name)."""
    if not isinstance(name, str) or not name:
        raise InvalidArgument(f"name={describe(name)} must be a non-empty family name")
    src = FamilySource(name, gen, from_json, strategy)
    _FAMILIES[name] = src
    return src


def register_target(spec: str, loader: Callable[[], Any]) -> None:
    """Register a plugin target: ``loader()`` returns the target object for ``spec``."""
    if not isinstance(spec, str) or not spec:
        raise InvalidArgument(f"spec={describe(spec)} must be a non-empty target spec")
    _TARGETS[spec] = loader


def check_family_kinds(props: Iterable[Any], families: Iterable[str] | None) -> None:
    """Refuse, before anything is written, a ``--family`` whose cases a chosen property
    cannot take: an intersector property checks scenes (triangles and rays), and an operand
    family holds numbers for a reference kernel. Plugin families are not catalogued here."""
    from harness.families import FAMILIES

    for fam in families or ():
        entry = FAMILIES.get(fam)
        if entry is None or entry.kind != "operand":
            continue
        scene_level = [p.id for p in props if p.level == "intersector"]
        if scene_level:
            raise InvalidArgument(
                f"family={fam!r} makes operand cases, but {', '.join(scene_level)} "
                f"{'checks' if len(scene_level) == 1 else 'check'} an intersector on scenes; "
                "give a scene family (see "
                "`robustray list families`) or leave --family out for their own"
            )


def get_family(name: str) -> FamilySource:
    """The source of family ``name``: a plugin's, else ``harness.families``."""
    if name in _FAMILIES:
        return _FAMILIES[name]
    try:
        families = importlib.import_module("harness.families")
    except ImportError as exc:
        raise InvalidArgument(
            f"family={name!r} is not registered by a plugin and harness.families cannot be "
            f"imported ({exc})"
        ) from exc
    known = getattr(families, "FAMILIES", None)
    if known is not None and name not in known:
        raise InvalidArgument(
            f"family={name!r} is unknown; known families: {', '.join(sorted(known))}"
        )
    from_json = getattr(families, "batch_from_json", None) or families.CaseBatch.from_json
    return FamilySource(name, families.gen, from_json)


def case_granularity(name: str, params: dict[str, Any]) -> int:
    """How many cases one scene of family ``name`` holds (its rays per scene), else 1.

    Scene batches hold whole scenes of R rays, so the runner sizes every batch as a multiple
    of R: a family then generates exactly the cases a batch asks for.
    """
    if name in _FAMILIES:
        return 1
    families = importlib.import_module("harness.families")
    fam = getattr(families, "FAMILIES", {}).get(name)
    if fam is None or not hasattr(fam, "rays_per_scene"):
        return 1
    return max(1, int(fam.rays_per_scene(fam.resolve(params))))


def load_target(spec: str, contract: Mapping[str, str] | None = None, *, probe: bool = True) -> Any:
    """The target object for ``spec``: a plugin's, else ``harness.targets.load_target``;
    ``contract`` terms override what it declares (docs/design.md section 6.6);
    ``probe=False`` leaves a built-in loader's probe to the caller."""
    if spec not in _TARGETS:
        from harness.targets import load_target as builtin_load

        return builtin_load(spec, probe=probe, contract=contract)
    target = _TARGETS[spec]()
    if contract:
        if isinstance(target, TargetInfo):
            target.overrides = dict(contract)
            target.resolve_contract()
        else:
            merged = contract_of(target).override(contract, f"target {spec!r}: --contract")
            try:
                target.contract = merged
            except AttributeError as exc:
                raise InvalidArgument(
                    f"target {spec!r} (a plugin's) takes no contract terms: its object "
                    f"{describe(target)} does not accept a contract attribute"
                ) from exc
    return target


def target_info(spec: str, target: Any) -> TargetInfo:
    """What properties may ask of a loaded target: the :class:`TargetInfo` itself when the
    target is one, else one built from its attributes (read if present).

    ``name`` (default: the spec), ``capabilities`` (an iterable of strings, default empty),
    ``builtin`` (default: the spec is ``"robustray"``), ``precision`` (default, or None:
    float32, the width of the target ABI), ``contract`` (default: the default contract).
    """
    if isinstance(target, TargetInfo):
        return target
    caps = getattr(target, "capabilities", ()) or ()
    return TargetInfo(
        spec=spec,
        name=str(getattr(target, "name", None) or spec),
        capabilities=frozenset(str(c) for c in caps),
        builtin=bool(getattr(target, "builtin", spec == "robustray")),
        precision=str(getattr(target, "precision", None) or "float32"),
        contract=contract_of(target),
    )


def precision_named(name: str) -> Precision:
    """FLOAT32 or FLOAT64 by name."""
    for p in (FLOAT32, FLOAT64):
        if p.name == name:
            return p
    raise InvalidArgument(f"precision={name!r} must be 'float32' or 'float64'")


def import_plugins(plugins: Iterable[str]) -> None:
    """Load the property catalogue, then import each plugin (which registers on import).

    A plugin is a module name (``pkg.mod``) or a path to a ``.py`` file. A file is imported
    once per process under a name derived from its absolute path, so importing the same
    plugins again (the main process, then a worker) never registers twice.
    """
    load_catalogue()
    for plugin in plugins:
        try:
            if plugin.endswith(".py"):
                _import_file(plugin)
            else:
                importlib.import_module(plugin)
        except (ImportError, OSError) as exc:
            raise InvalidArgument(f"plugin={plugin!r} cannot be imported: {exc}") from exc


def _import_file(path: str) -> None:
    full = os.path.abspath(path)
    digest = hashlib.sha256(full.encode()).hexdigest()[:12]
    name = f"_robustray_plugin_{digest}"
    if name in sys.modules:
        return
    spec = importlib.util.spec_from_file_location(name, full)
    if spec is None or spec.loader is None:
        raise ImportError(f"{full} is not a Python file")
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    try:
        spec.loader.exec_module(module)
    except BaseException:
        del sys.modules[name]
        raise
