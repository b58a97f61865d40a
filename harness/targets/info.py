"""What is known about a target, and how to build it: :class:`TargetInfo`.

One record serves the loader (:func:`harness.targets.load_target` fills it and probes the
target), the campaign runner (workers send it as JSON, :meth:`TargetInfo.to_json`, and the
runner decides from it which properties apply, :meth:`harness.properties.Property.skip_reason`)
and the environment record. A record read back from JSON has no factory: it describes a
target, it cannot build one.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from robustray.errors import InvalidArgument, describe

from . import fpenv
from .contract import DEFAULT_CONTRACT, Contract, declared_terms
from .errors import SceneRefused, TargetRaised, TargetUnusable
from .validation import CheckedBatchIntersector, CheckedIntersector, check_scene

__all__ = [
    "PROBE_DIRECTIONS",
    "PROBE_FACES",
    "PROBE_ORIGINS",
    "PROBE_TMAX",
    "PROBE_VERTICES",
    "TargetInfo",
    "declared_precision",
    "typed_attribute",
]

_PRECISIONS = ("float32", "float64")

# The probe scene used to discover capabilities: one triangle, a ray through its middle and
# one beside it. Its answers are checked for form only; whether they are right is a matter
# for the properties. The campaign runner stores it as the counterexample of a target that
# dies on it.
#: The probe scene's vertices: one triangle.
PROBE_VERTICES = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], np.float32)
#: The probe scene's one face.
PROBE_FACES = np.array([[0, 1, 2]], np.int32)
#: The probe rays' origins: above the triangle's middle, and beside it.
PROBE_ORIGINS = np.array([[0.25, 0.25, 1.0], [2.0, 2.0, 1.0]], np.float32)
#: The probe rays' directions: straight down.
PROBE_DIRECTIONS = np.array([[0, 0, -1], [0, 0, -1]], np.float32)
#: The probe rays' tmax.
PROBE_TMAX = np.array([10, 10], np.float32)


@dataclass
class TargetInfo:
    """A target: what is known about it and, once loaded, how to build it.

    Attributes
    ----------
    spec : str
        The target spec; for a loaded target the normalised one (file paths made absolute)
        that reloads it in a worker.
    name : str
        The intersector's (or factory's) ``name`` attribute, else the spec.
    capabilities : frozenset of str or None
        What the target offers beyond ``intersect``: ``"occluded"`` (the intersector has an
        ``occluded`` method) and ``"barycentrics"`` (``intersect`` returns b1 and b2); None
        until probed (and then read as offering nothing extra).
    builtin : bool
        True for robustray's own target, the only one reference-level properties apply to.
        Default: whether ``spec`` is ``"robustray"``.
    precision : str or None
        ``"float32"``, ``"float64"`` or None when the target does not say.
    kind : str or None
        How it was loaded: ``"builtin"``, ``"module"``, ``"file"`` or ``"c"``; None for a
        record that was not loaded here (e.g. read back with :meth:`from_json`).
    factory : callable or None
        The raw factory (None when not loaded here). Prefer :meth:`build`, which validates.
    version : dict of str
        Provenance: the versions of the library under test (a module target's top-level
        distribution, or what a ``version_info()`` hook of the factory, its module or the
        intersector returns), a file's or library's path and SHA-256, ...
    parameters : dict
        The spec's parameters (``SPEC?key=value``), bound to the factory as keyword
        arguments; part of the id (:attr:`spec`).
    contract : Contract
        The effective contract (docs/design.md section 6.6): the default, overridden field by
        field by :attr:`declared` (the factory's ``contract`` attribute), the intersector's
        own (read on the probe scene) and :attr:`overrides` (command line or API).
    declared, overrides : dict of str
        The factory's declared terms and those given on the command line or API.
    """

    spec: str
    name: str
    capabilities: frozenset[str] | None = None
    builtin: bool = None  # type: ignore[assignment]  # None: resolved from spec below
    precision: str | None = None
    kind: str | None = None
    factory: Callable[[np.ndarray, np.ndarray], Any] | None = field(default=None, repr=False)
    version: dict[str, str] = field(default_factory=dict)
    parameters: dict[str, Any] = field(default_factory=dict)
    contract: Contract = DEFAULT_CONTRACT
    declared: dict[str, str] = field(default_factory=dict)
    overrides: dict[str, str] = field(default_factory=dict)
    _probed_terms: dict[str, str] = field(default_factory=dict, repr=False)

    def __post_init__(self) -> None:
        if self.builtin is None:
            self.builtin = self.spec == "robustray"

    @property
    def label(self) -> str:
        """What tables and reports show: the name with the parameters (never a file path)."""
        _, sep, query = self.spec.partition("?")
        return f"{self.name}?{query}" if sep else self.name

    def resolve_contract(self) -> Contract:
        """Set and return :attr:`contract` from its sources (see the class docs).

        ``precision`` defaults to the target's ``precision`` attribute; a contract that
        declares it also sets :attr:`precision`.
        """
        base = DEFAULT_CONTRACT.override(
            {"precision": self.precision} if self.precision else None, "precision"
        )
        where = f"target {self.spec!r}"
        c = base.override(self.declared, f"{where}: the factory's contract attribute")
        c = c.override(self._probed_terms, f"{where}: the intersector's contract attribute")
        c = c.override(self.overrides, f"{where}: --contract")
        if any("precision" in t for t in (self.declared, self._probed_terms, self.overrides)):
            self.precision = c.precision
        self.contract = c
        return c

    def build(self, vertices: np.ndarray, faces: np.ndarray) -> CheckedIntersector:
        """Build the target over one scene; the result validates every answer.

        Raises InvalidArgument for a malformed scene, :class:`SceneRefused` (a TargetUnusable)
        when the factory raises, and TargetUnusable when it returns something without an
        ``intersect`` method.
        """
        v, f = check_scene(vertices, faces)
        return self._build_checked(v, f)

    def build_scenes(
        self, vertices: np.ndarray, faces: np.ndarray
    ) -> list[CheckedIntersector | SceneRefused]:
        """:meth:`build` for every scene of a batch: ``vertices`` (S, V, 3), shared ``faces``.

        The same intersectors as ``[build(v, faces) for v in vertices]`` (one factory call per
        scene, each given its own copy of the scene), with the scene checks and the vertex
        copy done once for the batch: with one ray per scene, per-scene checks cost as much
        as building an Embree scene. A scene the factory raised on holds its
        :class:`SceneRefused` instead of an intersector (the other scenes still build); any
        other TargetUnusable propagates. A batch that does not pass the checks at once is
        built scene by scene, so the error is the one :meth:`build` raises.
        """
        if not _scene_batch_ok(vertices, faces):
            return [self._refusing(self.build, v, faces) for v in vertices]
        V = np.array(vertices, dtype=np.float32, order="C", copy=True)  # scene s owns V[s]
        return [
            self._refusing(
                self._build_checked, V[s], np.array(faces, dtype=np.int32, order="C", copy=True)
            )
            for s in range(V.shape[0])
        ]

    @staticmethod
    def _refusing(build: Callable[..., Any], v: np.ndarray, f: np.ndarray) -> Any:
        try:
            return build(v, f)
        except SceneRefused as exc:
            return exc

    def build_batch(
        self, vertices: np.ndarray, faces: np.ndarray
    ) -> CheckedBatchIntersector | None:
        """The target's batched intersector over S scenes, validated, or None.

        None when the factory has no callable ``build_batch`` attribute (the batched
        protocol is optional) or when the batch fails the scene checks (the per-scene
        :meth:`build_scenes` then raises the error that names the problem). The target gets
        its own copies of ``vertices`` (S, V, 3) and ``faces``. A raise in ``build_batch`` is
        :class:`SceneRefused` and a result without ``intersect`` TargetUnusable, as for
        :meth:`build`.
        """
        builder = getattr(self.factory, "build_batch", None)
        if not callable(builder) or not _scene_batch_ok(vertices, faces) or not len(vertices):
            return None
        V = np.array(vertices, dtype=np.float32, order="C", copy=True)
        f = np.array(faces, dtype=np.int32, order="C", copy=True)
        scenes = f"{V.shape[0]} scenes of {V.shape[1]} vertices and {f.shape[0]} faces"
        raw = self._intersector(builder, V, f, "its factory's build_batch", "build_batch", scenes)
        return CheckedBatchIntersector(raw, V.shape[0], f.shape[0], self.name)

    def _build_checked(self, v: np.ndarray, f: np.ndarray) -> CheckedIntersector:
        """The factory on a scene already in :func:`check_scene`'s form, its result wrapped."""
        if self.factory is None:
            raise InvalidArgument(
                f"target {self.spec!r} has no factory: this record describes a target that was "
                "not loaded here; load it with harness.targets.load_target to build it"
            )
        scene = f"a scene of {v.shape[0]} vertices and {f.shape[0]} faces"
        raw = self._intersector(self.factory, v, f, "its factory", "the factory", scene)
        return CheckedIntersector(raw, f.shape[0], self.name)

    def _intersector(
        self,
        builder: Callable[..., Any],
        v: np.ndarray,
        f: np.ndarray,
        who: str,
        what: str,
        given: str,
    ) -> Any:
        """``builder(v, f)``, which must return an object with an ``intersect`` method.

        Anything it raises (but TargetUnusable) becomes :class:`SceneRefused`, a TargetUnusable
        naming ``who`` raised it on ``given``; a result without ``intersect`` is TargetUnusable
        naming ``what`` returned it.
        """
        try:
            raw = builder(v, f)
        except TargetUnusable:
            raise
        except Exception as exc:
            raise SceneRefused(
                f"target {self.spec!r} does not build: {who} raised "
                f"{type(exc).__name__} on {given}: {exc}"
            ) from exc
        finally:
            fpenv.check(f"target {self.spec!r}: {what} on {given}")
        if not callable(getattr(raw, "intersect", None)):
            raise TargetUnusable(
                f"target {self.spec!r}: {what} returned {describe(raw)}, which has no "
                "intersect(origins, directions, tmax) method"
            )
        return raw

    __call__ = build  # a TargetInfo can stand wherever a factory(vertices, faces) is expected

    def probe(self) -> TargetInfo:
        """Discover name, precision and capabilities on a one-triangle scene (in place).

        This runs the target's code: for untrusted native code, call it in a worker process.
        """
        checked = self.build(PROBE_VERTICES, PROBE_FACES)
        raw = checked.raw
        rays = (PROBE_ORIGINS, PROBE_DIRECTIONS, PROBE_TMAX)
        try:
            res = checked.intersect(*rays)
            caps = {"barycentrics"} if "b1" in res else set()
            if checked.has_occluded:
                checked.occluded(*rays)
                caps.add("occluded")
            self._probe_batch(caps)
        except TargetRaised as exc:
            raise TargetUnusable(
                f"target {self.spec!r} raised on the one-triangle probe scene: {exc}"
            ) from exc
        self.capabilities = frozenset(caps)
        self.name = typed_attribute(raw, "name", str) or self.name
        self.precision = declared_precision(raw, self.spec) or self.precision
        from . import version_hook

        self.version.update(version_hook(raw, self.spec, "the intersector"))
        self._probed_terms = declared_terms(
            raw, f"target {self.spec!r}: the intersector's contract attribute"
        )
        self.resolve_contract()
        return self

    def _probe_batch(self, caps: set[str]) -> None:
        """Check the batched protocol, if offered, on the probe scene (two copies of it).

        Its answers must have the form of the per-scene ones and the same capabilities
        (barycentrics, occluded): SceneRunner uses one path or the other, and the properties
        must not depend on which.
        """
        scenes = np.stack([PROBE_VERTICES, PROBE_VERTICES])
        batch = self.build_batch(scenes, PROBE_FACES)
        if batch is None:
            return
        rays = tuple(
            np.array(np.stack([a, a]), order="C")
            for a in (PROBE_ORIGINS, PROBE_DIRECTIONS, PROBE_TMAX)
        )
        res = batch.intersect_checked_rays(*rays)
        if ("b1" in res) != ("barycentrics" in caps):
            raise TargetUnusable(
                f"target {self.spec!r}: the batched intersect() "
                f"{'returns' if 'b1' in res else 'lacks'} barycentrics but the per-scene one "
                f"{'does not' if 'b1' in res else 'returns them'}; both paths must answer alike"
            )
        if batch.has_occluded != ("occluded" in caps):
            raise TargetUnusable(
                f"target {self.spec!r}: the batched intersector "
                f"{'has' if batch.has_occluded else 'lacks'} occluded() but the per-scene one "
                f"{'does not' if batch.has_occluded else 'has it'}; both paths must answer alike"
            )
        if batch.has_occluded:
            batch.occluded_checked_rays(*rays)

    def to_json(self) -> dict[str, Any]:
        """A JSON-ready record: everything but the factory (campaign.json and summary.json
        keep it per target, and it is what a worker sends the runner)."""
        return {
            "spec": self.spec,
            "kind": self.kind,
            "name": self.name,
            "precision": self.precision,
            "capabilities": None if self.capabilities is None else sorted(self.capabilities),
            "builtin": self.builtin,
            "version": dict(self.version),
            "parameters": dict(self.parameters),
            "contract": self.contract.to_json(),
            "label": self.label,
        }

    @classmethod
    def from_json(cls, data: Mapping[str, Any]) -> TargetInfo:
        """The record :meth:`to_json` wrote, without a factory; its contract is the effective
        one stored (re-applied by :meth:`resolve_contract` only when loaded again)."""
        caps = data["capabilities"]
        return cls(
            spec=data["spec"],
            name=data["name"],
            capabilities=None if caps is None else frozenset(caps),
            builtin=bool(data["builtin"]),
            precision=data["precision"],
            kind=data.get("kind"),
            version=dict(data.get("version") or {}),
            parameters=dict(data.get("parameters") or {}),
            contract=Contract.from_json(data.get("contract")),
        )


def _scene_batch_ok(vertices: object, faces: object) -> bool:
    """Whether a batch of scenes passes :func:`check_scene` for every scene at once."""
    return (
        isinstance(vertices, np.ndarray)
        and vertices.dtype == np.float32
        and vertices.ndim == 3
        and vertices.shape[2] == 3
        and isinstance(faces, np.ndarray)
        and faces.dtype == np.int32
        and faces.ndim == 2
        and faces.shape[1] == 3
        and (faces.size == 0 or (faces.min() >= 0 and faces.max() < vertices.shape[1]))
    )


def typed_attribute(obj: object, attr: str, kind: type) -> Any:
    """``obj.attr`` if it is an instance of ``kind``, else None."""
    value = getattr(obj, attr, None)
    return value if isinstance(value, kind) else None


def declared_precision(obj: object, spec: str) -> str | None:
    """The ``precision`` attribute ``obj`` declares (None if none), or TargetUnusable when it is
    neither "float32" nor "float64"."""
    value = getattr(obj, "precision", None)
    if value is None:
        return None
    if value not in _PRECISIONS:
        raise TargetUnusable(
            f"target {spec!r} has precision={value!r}; expected 'float32' or 'float64'"
        )
    return value
