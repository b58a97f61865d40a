"""What the adapters of third-party ray casters share (``harness/targets/<library>.py``).

Each adapter wraps one library's own ray query and converts only its conventions into the
target protocol of docs/design.md section 6: it never answers a ray on the library's behalf
and never repairs an answer, so a defect that a property finds is the library's. Where a
convention cannot be converted exactly (a segment instead of a ray, a t recomputed from a hit
point) the adapter's docstring says where rounding enters.

Every adapter declares its conventions as a :class:`~harness.targets.contract.Contract`
(docs/design.md section 6.6) on the factory (:func:`declare`), and on the intersector where a
parameter changes them (Mitsuba's ``robust``), so that properties judge the library by its
own documented semantics; its intersector is an :class:`Intersector`, whose precision is its
contract's; it has a ``version_info()`` hook, hands its library the scene as
:func:`scene_arrays` of the library's types, takes its parameters as keyword arguments of the
factory (``SPEC?key=value``: they are part of the target's id), checks them with the
``check_*`` helpers here, and imports its library only when a scene is built
(:func:`import_library`, once per process through :func:`lazy_library`), so a missing
library is a :class:`TargetUnusable` naming the extra to install.
"""

from __future__ import annotations

import functools
import importlib
import importlib.metadata
from collections.abc import Callable, Iterator
from types import ModuleType

import numpy as np

from robustray.errors import InvalidArgument

from .contract import Contract
from .errors import TargetUnusable

__all__ = [
    "ALIVE",
    "Intersector",
    "SceneChunks",
    "SceneChunksOccluded",
    "check_bool",
    "check_string",
    "check_tolerance",
    "clip_to_tmax",
    "declare",
    "distribution_versions",
    "float64_rays",
    "import_library",
    "lazy_library",
    "miss_answer",
    "scene_arrays",
    "t_from_points",
    "tmax_groups",
]


def import_library(module: str, *, target: str, extra: str, hint: str = "") -> ModuleType:
    """``import module``, or TargetUnusable naming the target and the extra that installs it.

    Loading errors of a compiled extension (a missing system library such as Open3D's
    libusb-1.0) are ImportError or OSError; both are reported with the library's message and
    ``hint``.
    """
    try:
        return importlib.import_module(module)
    except (ImportError, OSError) as exc:
        raise TargetUnusable(
            f"target {target!r} needs the Python module {module!r}: install it with "
            f"pip install 'robustray[{extra}]'{hint}; importing it failed: "
            f"{type(exc).__name__}: {exc}"
        ) from exc


def lazy_library(
    module: str, *, target: str, extra: str, hint: str = ""
) -> Callable[[], ModuleType]:
    """A function that imports ``module`` when first called (:func:`import_library`, with
    these arguments) and returns the same module on every later call. A failed import is not
    remembered: each call reports it again."""
    return functools.cache(
        functools.partial(import_library, module, target=target, extra=extra, hint=hint)
    )


def distribution_versions(*distributions: str) -> dict[str, str]:
    """Installed version of each distribution (``"not installed"`` for a missing one)."""
    out = {}
    for dist in distributions:
        try:
            out[dist] = importlib.metadata.version(dist)
        except importlib.metadata.PackageNotFoundError:
            out[dist] = "not installed"
    return out


def declare(factory, name: str, contract: Contract, version_info) -> None:
    """Mark ``factory`` as the target ``name`` with ``contract`` (its precision is the
    contract's) and the ``version_info`` hook: the attributes the loader reads from a
    factory (docs/design.md section 6)."""
    factory.name = name
    factory.contract = contract
    factory.precision = contract.precision
    factory.version_info = version_info


class Intersector:
    """What the adapters' intersectors share: each sets ``name`` and ``contract`` (on the
    class, or in ``__init__`` where a parameter chooses them), and ``precision`` is the
    contract's, as :func:`declare` makes it on the factory."""

    name: str
    contract: Contract

    @property
    def precision(self) -> str:
        """What the intersector computes in: its contract's precision."""
        return self.contract.precision


def scene_arrays(
    vertices: np.ndarray, faces: np.ndarray, dtype: type, index_dtype: type
) -> tuple[np.ndarray, np.ndarray]:
    """The scene as the C-contiguous arrays a library's constructor takes: vertices in
    ``dtype``, faces in ``index_dtype``. The scene arrives as float32 vertices and int32
    faces (:func:`harness.targets.validation.check_scene`), so every conversion is exact."""
    return np.ascontiguousarray(vertices, dtype), np.ascontiguousarray(faces, index_dtype)


def float64_rays(origins: np.ndarray, directions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Origins and directions in float64, for the libraries that query in double (exact: every
    float32 is a double)."""
    return origins.astype(np.float64), directions.astype(np.float64)


def miss_answer(n: int, dtype: type, barycentrics: bool) -> dict[str, np.ndarray]:
    """An answer of ``n`` misses (t = +inf, prim = -1, b1 = b2 = 0) in ``dtype``."""
    out = {"t": np.full(n, np.inf, dtype), "prim": np.full(n, -1, np.int64)}
    if barycentrics:
        out["b1"] = np.zeros(n, dtype)
        out["b2"] = np.zeros(n, dtype)
    return out


def clip_to_tmax(answer: dict[str, np.ndarray], tmax: np.ndarray) -> dict[str, np.ndarray]:
    """Drop the hits of ``answer`` (in place) beyond each ray's tmax: the "clipped" contract.

    A hit is dropped when ``t > tmax`` (compared in the wider of the two dtypes, exactly) or
    when tmax is NaN (a NaN tmax bounds no interval: the default contract wants a miss). A hit
    whose t is NaN is kept: it is not beyond tmax, it is the library's answer to be judged.
    """
    t = answer["t"]
    with np.errstate(invalid="ignore"):
        drop = (answer["prim"] >= 0) & ((t > tmax) | np.isnan(tmax))
    answer["t"][drop] = np.inf
    answer["prim"][drop] = -1
    for key in ("b1", "b2"):
        if key in answer:
            answer[key][drop] = 0
    return answer


def tmax_groups(tmax: np.ndarray) -> Iterator[tuple[float, np.ndarray]]:
    """(value, ray indices) for each distinct tmax value, NaN as one group of its own.

    For libraries that take one far bound per call: each group is one call, and ``value`` is
    the float32 tmax as a Python float (exact: float32 -> double -> float32 round-trips).
    """
    nan = np.isnan(tmax)
    if nan.any():
        yield float("nan"), np.flatnonzero(nan)
    for value in np.unique(tmax[~nan]):
        yield float(value), np.flatnonzero(tmax == value)


def t_from_points(points: np.ndarray, origins: np.ndarray, directions: np.ndarray) -> np.ndarray:
    """t of hit points on their rays, ``((x - o) . d) / (d . d)`` in float64.

    For libraries that report a hit location and no t (trimesh, PyVista). Relative rounding
    error of the quotient: a few float64 ulps, on top of the location's own; a location that
    rounds onto the origin gives t = 0.
    """
    x = np.asarray(points, np.float64)
    o = np.asarray(origins, np.float64)
    d = np.asarray(directions, np.float64)
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        return np.einsum("ij,ij->i", x - o, d) / np.einsum("ij,ij->i", d, d)


#: Scenes a :class:`SceneChunks` batch keeps alive at once: far below the ~1,000 live scenes
#: past which the Embree-backed libraries that make a device per scene kill the process
#: (docs/findings.md), and enough that the per-chunk loop costs nothing beside the builds.
ALIVE = 256


class SceneChunks:
    """The batched protocol (docs/design.md section 6) over a per-scene factory, with at most
    ``alive`` of its scenes alive at once.

    Element [s, r] of an answer is what ``factory(vertices[s], faces)`` answers for ray r,
    because that is how it is computed: each call builds the scenes of one chunk of ``alive``,
    asks each its own rays, and drops the chunk before building the next. The library sees
    the same builds and calls as on the per-scene path, each scene is built afresh for each
    call, and only the number of scenes alive at a time differs. It is for libraries that die
    with many scenes alive (a campaign batch holds up to thousands of one-ray scenes), not for
    speed.
    """

    def __init__(
        self,
        factory: Callable[[np.ndarray, np.ndarray], object],
        vertices: np.ndarray,
        faces: np.ndarray,
        alive: int = ALIVE,
    ) -> None:
        self._factory, self._vertices, self._faces, self._alive = factory, vertices, faces, alive

    def _each(self, method: str, origins, directions, tmax) -> list:
        answers = []
        S = self._vertices.shape[0]
        for start in range(0, S, self._alive):
            scenes = [
                self._factory(self._vertices[s], self._faces)
                for s in range(start, min(S, start + self._alive))
            ]
            for k, scene in enumerate(scenes):
                s = start + k
                answers.append(getattr(scene, method)(origins[s], directions[s], tmax[s]))
            del scenes  # the chunk's scenes go before the next chunk's are built
        return answers

    def intersect(self, origins, directions, tmax) -> dict[str, np.ndarray]:
        """Each scene's ``intersect`` on its rays, stacked into (S, R) arrays."""
        answers = self._each("intersect", origins, directions, tmax)
        return {key: np.stack([np.asarray(a[key]) for a in answers]) for key in answers[0]}


class SceneChunksOccluded(SceneChunks):
    """:class:`SceneChunks` over a factory whose intersectors also answer ``occluded``."""

    def occluded(self, origins, directions, tmax) -> np.ndarray:
        """Each scene's ``occluded`` on its rays, stacked into an (S, R) array."""
        return np.stack([np.asarray(a) for a in self._each("occluded", origins, directions, tmax)])


def check_bool(target: str, name: str, value: object) -> bool:
    """``value``, or InvalidArgument unless it is a bool (``true``/``false`` in a spec)."""
    if not isinstance(value, bool):
        raise InvalidArgument(
            f"target {target!r}: parameter {name}={value!r} must be true or false"
        )
    return value


def check_string(target: str, name: str, value: object) -> str:
    """``value``, or InvalidArgument unless it is a non-empty string."""
    if not isinstance(value, str) or not value:
        raise InvalidArgument(
            f"target {target!r}: parameter {name}={value!r} must be a non-empty string"
        )
    return value


def check_tolerance(target: str, name: str, value: object) -> float:
    """``value`` as a float, or InvalidArgument unless it is a finite number >= 0."""
    if isinstance(value, bool) or not isinstance(value, int | float) or not value >= 0:
        raise InvalidArgument(
            f"target {target!r}: parameter {name}={value!r} must be a finite number >= 0"
        )
    if not np.isfinite(value):
        raise InvalidArgument(f"target {target!r}: parameter {name}={value!r} must be finite")
    return float(value)
