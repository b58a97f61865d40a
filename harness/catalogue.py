"""The catalogue as data and as text: properties, case families and built-in targets.

``robustray list [properties|families|targets]`` prints :func:`catalogue_text`; the results
model (:func:`harness.results.describe_properties`) describes properties through
:func:`properties`, so the report and the listing say the same thing about each one.
"""

from __future__ import annotations

import ast
import importlib.util
from dataclasses import dataclass
from typing import Any

from harness.results import PropertyInfo

__all__ = [
    "SECTIONS",
    "FamilyInfo",
    "TargetEntry",
    "catalogue_text",
    "families",
    "properties",
    "targets",
]

#: What ``robustray list`` can print, in the order it prints them all.
SECTIONS = ("properties", "families", "targets")


def _info(p: Any) -> PropertyInfo:
    tol = getattr(p, "tolerances", None)
    return PropertyInfo(
        id=p.id,
        claim=p.claim,
        level=str(p.level),
        runner_level=bool(getattr(p, "runner_level", False)),
        metric_only=bool(getattr(p, "metric_only", False)),
        families=tuple(p.families),
        requires=tuple(sorted(p.requires)),
        precisions=tuple(p.precisions),
        tolerances=tol.to_json() if tol is not None else None,
        metrics=dict(p.metrics),
        case_group=getattr(p, "case_group", None),
    )


def properties(*, strict: bool = True) -> dict[str, PropertyInfo]:
    """Every registered property by id (sorted), after loading the built-in catalogue.

    With ``strict=False`` a catalogue module that fails to import is passed over and the
    properties registered without it are described (what a reader of stored results wants).
    """
    from harness.properties import REGISTRY, load_catalogue

    try:
        load_catalogue()
    except Exception:
        if strict:
            raise
    return {pid: _info(REGISTRY[pid]) for pid in sorted(REGISTRY)}


@dataclass(frozen=True)
class FamilyInfo:
    """A case family: its kind ("scene" or "operand"), description and parameters (each as
    ``name = default (range): meaning``)."""

    name: str
    kind: str
    description: str
    parameters: tuple[str, ...]


def families() -> list[FamilyInfo]:
    """The built-in case families (:data:`harness.families.FAMILIES`), sorted by name."""
    from harness.families import FAMILIES

    return [
        FamilyInfo(
            f.name, f.kind, f.description, tuple(p.describe() for p in f.parameters.values())
        )
        for f in sorted(FAMILIES.values(), key=lambda f: f.name)
    ]


@dataclass(frozen=True)
class TargetEntry:
    """A built-in target: its name, the ``module:factory`` it loads, and what it is (the first
    line of its module's docstring)."""

    name: str
    factory: str
    description: str


def _module_summary(module: str) -> str:
    # Read, not imported: a target module may load a native library when imported.
    spec = importlib.util.find_spec(module)
    if spec is None or spec.origin is None:
        return ""
    with open(spec.origin, encoding="utf-8") as f:
        doc = ast.get_docstring(ast.parse(f.read())) or ""
    return doc.strip().splitlines()[0].replace("``", "") if doc.strip() else ""


def targets() -> list[TargetEntry]:
    """The built-in targets (:data:`harness.targets.BUILTIN_TARGETS`), in their order there."""
    from harness.targets import BUILTIN_TARGETS

    return [
        TargetEntry(name, spec, _module_summary(spec.partition(":")[0]))
        for name, spec in BUILTIN_TARGETS.items()
    ]


def _level(p: PropertyInfo) -> str:
    if p.runner_level:
        return "reported by the runner"
    return f"{p.level}, measured only" if p.metric_only else p.level


def _tolerance(p: PropertyInfo) -> str:
    if p.tolerances:
        return ", ".join(f"{k}={v:g}" for k, v in p.tolerances.items())
    if p.runner_level:
        return "none (a crash or hang of the target's worker)"
    return "none: judged exactly against the oracle"


def _property_entries() -> list[list[str]]:
    return [
        [
            f"{p.id}  ({_level(p)})",
            f"  claim: {p.claim}",
            f"  tolerance: {_tolerance(p)}",
            f"  families: {', '.join(p.families) or '- (every case run on the target)'}",
            f"  requires: {', '.join(p.requires) or '-'}",
            f"  precisions: {', '.join(p.precisions)}",
            *_group_line(p),
        ]
        for p in properties().values()
    ]


def _group_line(p: PropertyInfo) -> list[str]:
    if p.case_group is None:
        return []
    return [f"  case group: {p.case_group} (its batches are the group's, checked in one job)"]


def _family_entries() -> list[list[str]]:
    return [
        [f"{f.name}  ({f.kind})", f"  {f.description}", *(f"    {p}" for p in f.parameters)]
        for f in families()
    ]


def _target_entries() -> list[list[str]]:
    entries = targets()
    width = max(len(t.name) for t in entries)
    return [[f"{t.name:<{width}}  {t.factory}", f"{'':<{width}}  {t.description}"] for t in entries]


_ENTRIES = {
    "properties": _property_entries,
    "families": _family_entries,
    "targets": _target_entries,
}


def catalogue_text(what: str | None = None) -> str:
    """The listing of one section of :data:`SECTIONS`, or of all three (``what`` None)."""
    from robustray.errors import InvalidArgument

    if what is not None and what not in SECTIONS:
        raise InvalidArgument(f"what={what!r} must be one of {', '.join(SECTIONS)}")
    parts = []
    for name in SECTIONS if what is None else (what,):
        entries = _ENTRIES[name]()
        parts.append("\n".join([f"{name} ({len(entries)}):", *(ln for e in entries for ln in e)]))
    return "\n\n".join(parts)
