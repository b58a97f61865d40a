"""File-ready bug reports (``robustray bug-report FILE``) for the ecosystem built-in targets.

From one stored counterexample of a built-in target that wraps a third-party library
(:data:`harness.targets.ECOSYSTEM_TARGETS`), :func:`write_report` writes two files:

- ``<stem>.py``: a standalone Python script that rebuilds the scene and casts the rays with
  the library's own public API only (it imports numpy and the library, never robustray),
  every input a ``float.fromhex`` literal of the exact float32 value the target received,
  and prints, per ray, what the library answers beside the exact answer;
- ``<stem>.md``: what fails, the exact oracle's reasoning in one paragraph, the versions and
  the command that found it.

The rays are those the target received (``target_rays`` of the file: after the property's
own derivations, e.g. ``tri.behind_origin``'s reversed rays), not the family's draw, so the
script asks the library exactly what robustray asked it. Occlusion queries are replayed too,
for the libraries whose writer knows their occlusion call (``Writer.occluded_code``). A
counterexample of a runner row (:data:`RUNNER_ROWS`: the worker died or hung, the call
raised, the factory refused the scene) records no call, since none returned: its calls are
re-derived by running the property that was running (``via_property``) on the case against
the built-in ``exact`` target (:func:`derived_calls`), so the script makes the calls the
property makes of a correct ray caster, the first of them exactly the first the library
received. The exact answer is computed now, by :func:`harness.oracle.nearest_hit` (exact
rationals) on those rays, and written into the script as literals; the reasoning paragraph
uses the must-hit certificate of :func:`harness.oracle.crossing.crossing` where one holds.

Each library has a writer module (``harness/bugreport/<library>.py``) that knows how its
adapter calls the library and what it converts (a segment for a ray, t from a hit point,
tmax applied on the returned t); the script performs the same conversions, in the open, so
its printed answer is the adapter's answer, which the counterexample recorded.
"""

from __future__ import annotations

import importlib
import importlib.metadata
import json
import platform
import textwrap
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from harness.families import array_from_json
from harness.oracle import nearest_hit
from harness.oracle.crossing import EDGE, INSIDE_MESH, INTERIOR, NO_WINDING, VERTEX, crossing
from harness.results import read_json
from harness.targets import ECOSYSTEM_TARGETS, split_spec
from robustray.errors import InvalidArgument, describe

__all__ = [
    "MUST_HIT",
    "RUNNER_ROWS",
    "STAND_IN",
    "WRITER_MODULES",
    "Call",
    "Exact",
    "Stored",
    "Writer",
    "derived_calls",
    "exact_answers",
    "found_by",
    "load_stored",
    "markdown",
    "render",
    "script",
    "title",
    "write_report",
    "writer_for",
]

#: Ecosystem built-in target -> the writer module that knows its library.
WRITER_MODULES: dict[str, str] = {
    "open3d": "harness.bugreport.open3d",
    "warp": "harness.bugreport.warp",
    "mitsuba": "harness.bugreport.mitsuba",
    "vtk:obb_tree": "harness.bugreport.vtk",
    "vtk:cell_locator": "harness.bugreport.vtk",
    "libigl": "harness.bugreport.libigl",
    "libigl:ray_mesh_intersect": "harness.bugreport.libigl",
    "libigl:embree": "harness.bugreport.libigl",
    "pcu": "harness.bugreport.pcu",
    "trimesh": "harness.bugreport.trimesh",
    "trimesh:embree": "harness.bugreport.trimesh",
    "pyvista": "harness.bugreport.pyvista",
}


#: Properties whose claim is that a ray must be reported as a hit (the ones the must-hit
#: certificate of :func:`harness.oracle.crossing.crossing` speaks to).
MUST_HIT = ("tri.interior_hit", "tri.watertight_edge", "tri.watertight_vertex", "mesh.no_leak")

#: Rows the campaign runner reports itself when the target gave no answer (docs/design.md
#: section 7.2), -> what the target did; their counterexamples record no call into it.
RUNNER_ROWS = {
    "api.no_crash": "the worker process died (a crash in the library)",
    "api.no_hang": "the call did not return within the batch timeout",
    "api.no_raise": "the call raised",
    "api.builds": "the library refused to build the scene",
}

#: The built-in target whose calls stand in for those a runner row's target received.
STAND_IN = "exact"


@dataclass(frozen=True)
class Writer:
    """How one target's reproducer calls its library.

    ``code`` is the script's library part: Python source that reads the float32 arrays ``V``
    (V, 3), ``F`` (F, 3) int32, ``O``, ``D`` (N, 3) and ``TMAX`` (N,) and sets the lists
    ``face`` (int, -1 on a miss) and ``t`` (float, ``math.inf`` on a miss) in robustray's
    reading of the library's answer; ``imports`` are its import lines. ``conversions`` are
    sentences, one per convention the script converts, for the report. ``occluded_code``,
    for a library with an occlusion query, runs after ``code`` (on the scene it built),
    reads ``OCC_O``, ``OCC_D`` (M, 3) and ``OCC_TMAX`` (M,) and sets the list ``occluded``
    (bool); None when the target has no occlusion query.
    """

    library: str
    distributions: tuple[str, ...]
    pip: str
    api: str
    imports: str
    code: str
    conversions: tuple[str, ...] = ()
    occluded_code: str | None = None


@dataclass(frozen=True)
class Call:
    """One call into the target as recorded: rays exactly as the target received them."""

    method: str
    origins: np.ndarray
    directions: np.ndarray
    tmax: np.ndarray


@dataclass
class Stored:
    """A counterexample file, read and checked for a bug report."""

    path: Path
    data: dict[str, Any]
    target: str
    base: str
    params: dict[str, Any]
    vertices: np.ndarray
    faces: np.ndarray
    calls: list[Call]
    original: bool = False
    skipped_methods: list[str] = field(default_factory=list)  # calls not replayed (occluded)
    recorded: dict[str, Any] | None = None  # {"prim", "t"} for a one-ray case, else None
    occluded: list[Call] = field(default_factory=list)  # the occlusion queries, in order
    #: The file records only occlusion queries: ``calls`` are their rays, cast with intersect.
    occluded_only: bool = False
    #: A runner row's calls, re-derived (:func:`derived_calls`): the property that ran.
    derived_via: str | None = None

    @property
    def origins(self) -> np.ndarray:
        """The ray origins of every recorded call, in order."""
        return np.concatenate([c.origins for c in self.calls])

    @property
    def directions(self) -> np.ndarray:
        """The ray directions of every recorded call, in order."""
        return np.concatenate([c.directions for c in self.calls])

    @property
    def tmax(self) -> np.ndarray:
        """The tmax of every recorded call, in order."""
        return np.concatenate([c.tmax for c in self.calls])


@dataclass
class Exact:
    """The exact nearest hit of each ray (:func:`exact_answers`)."""

    face: list[int]
    t: list[Any]  # gmpy2.mpq, None on a miss
    tie_faces: list[tuple[int, ...]]
    kind: list[str | None]
    certificate: list[str] = field(default_factory=list)
    must_hit: list[bool] = field(default_factory=list)
    #: Per occlusion query: whether a face lies at exact 0 < t <= tmax.
    occluded: list[bool] = field(default_factory=list)


def _bad(path: Path, why: str) -> InvalidArgument:
    return InvalidArgument(f"file={str(path)!r} cannot be turned into a bug report: {why}")


def derived_calls(data: dict[str, Any], case: dict[str, Any]) -> list[dict[str, Any]]:
    """The calls (``target_rays`` form) that the property ``data["via_property"]`` makes of
    the built-in :data:`STAND_IN` target on ``case``: what a runner row's target was asked,
    exactly so up to the first call that did not return (a call's rays depend only on the
    case and the answers before it, and those the stand-in gives are the exact ones)."""
    from harness.campaign.registry import get_family
    from harness.families import array_to_json
    from harness.properties import get_property, load_catalogue
    from harness.targets import load_target
    from harness.targets.validation import recording_rays

    load_catalogue()
    prop = get_property(data["via_property"])
    batch = get_family(data["family"]).from_json(case)
    stand_in = load_target(STAND_IN)  # outside the recording: loading probes the target
    with recording_rays() as calls:
        prop.check(batch, stand_in)
    return [
        {
            "method": c["method"],
            **{k: array_to_json(c[k]) for k in ("origins", "directions", "tmax")},
        }
        for c in calls
    ]


def load_stored(path: str | Path, *, original: bool = False) -> Stored:
    """Read the counterexample ``path``; InvalidArgument naming the file and what it lacks
    when it is not one stored for an ecosystem built-in target, or holds no call into the
    target and is no runner row whose calls :func:`derived_calls` re-derives. With
    ``original``, the case as generated (before shrinking) and the rays the target received
    for it."""
    path = Path(path)
    try:
        data = read_json(path)
    except (OSError, ValueError) as exc:
        raise _bad(path, f"it is not a readable JSON file ({exc})") from exc
    if not isinstance(data, dict) or "target" not in data or "case" not in data:
        raise _bad(path, "it is not a counterexample (no 'target' and 'case' keys)")
    target = data["target"]
    base, params = split_spec(target)
    if base not in ECOSYSTEM_TARGETS:
        raise _bad(
            path,
            f"its target {target!r} is not an ecosystem built-in; expected one of "
            + ", ".join(sorted(ECOSYSTEM_TARGETS)),
        )
    rays, answer = data.get("target_rays"), data.get("target_answer")
    case = data["case"]
    if original and data.get("shrunk"):
        case = data.get("original_case") or {}
        before = data.get("original") or {}
        rays, answer = before.get("target_rays"), before.get("target_answer")
    try:
        arrays = case["arrays"]
        vertices = array_from_json(arrays["vertices"])
        faces = array_from_json(arrays["faces"]).astype(np.int32)
    except (KeyError, TypeError, ValueError) as exc:
        raise _bad(path, f"its case has no readable vertices and faces ({exc})") from exc
    if vertices.ndim != 3 or vertices.shape[0] != 1 or vertices.dtype != np.float32:
        raise _bad(
            path,
            f"its case holds vertices of shape {vertices.shape} and dtype {vertices.dtype}; "
            "expected one float32 scene (1, V, 3)",
        )
    via = None
    if not rays and data.get("property") in RUNNER_ROWS:
        if not data.get("via_property"):
            raise _bad(
                path,
                f"it is a {data['property']} counterexample ({RUNNER_ROWS[data['property']]}) "
                "that names no property that was running (via_property), so the calls the "
                "library was asked cannot be re-derived",
            )
        via = data["via_property"]
        try:
            rays = derived_calls(data, case)
        except Exception as exc:
            raise _bad(
                path,
                f"it is a {data['property']} counterexample, which records no call into the "
                f"library, and re-deriving the calls {via} makes of the built-in "
                f"{STAND_IN!r} target on its case failed ({type(exc).__name__}: {exc})",
            ) from exc
    calls: dict[str, list[Call]] = {"intersect": [], "occluded": []}
    skipped = []
    for c in rays or []:
        method = c.get("method")
        if method not in calls:
            skipped.append(str(method))
            continue
        o, d, t = (array_from_json(c[k]) for k in ("origins", "directions", "tmax"))
        calls[method].append(Call(method, o.reshape(-1, 3), d.reshape(-1, 3), t.reshape(-1)))
    occluded_only = not calls["intersect"]
    cast = calls["occluded"] if occluded_only else calls["intersect"]
    if not cast or not sum(c.tmax.size for c in cast):
        methods = sorted({c.get("method", "?") for c in rays or []})
        what = (
            f"; it is a {data['property']} counterexample whose property {via} makes no call "
            "into the target on its case"
            if via
            else ""
        )
        raise _bad(
            path,
            "it records no call of a ray into the target (calls: "
            + (", ".join(methods) or "none")
            + f"){what}; a reproducer replays intersect and occluded calls",
        )
    stored = Stored(path, data, target, base, params, vertices[0], faces, cast, original)
    stored.occluded = calls["occluded"]
    stored.occluded_only = occluded_only
    stored.derived_via = via
    stored.skipped_methods = sorted(set(skipped))
    if (
        isinstance(answer, dict)
        and {"prim", "t"} <= answer.keys()
        and stored.tmax.size == 1
        and not isinstance(answer["prim"], list)
    ):
        stored.recorded = {"prim": int(answer["prim"]), "t": _read_float(answer["t"])}
    return stored


def _read_float(text: Any) -> float:
    """A stored float: a hex string, "inf"/"-inf"/"nan", or a number."""
    if isinstance(text, str):
        try:
            return float.fromhex(text)
        except ValueError:
            return float(text)
    return float(text)


def writer_for(stored: Stored) -> Writer:
    """The writer of the stored target, with the target's parameters."""
    module = importlib.import_module(WRITER_MODULES[stored.base])
    try:
        return module.writer(stored.base, **stored.params)
    except TypeError as exc:
        raise _bad(stored.path, f"its target {stored.target!r} has parameters {exc}") from exc


def exact_answers(stored: Stored) -> Exact:
    """The exact nearest hit of every recorded ray, and its must-hit certificate."""
    v, f = stored.vertices, stored.faces
    o, d, t = stored.origins, stored.directions, stored.tmax
    near = nearest_hit(v, f, o, d, t)
    cert = crossing(v, f, o, d, t, parity=True)
    occluded = []
    if stored.occluded:
        occ = [np.concatenate([getattr(c, k) for c in stored.occluded]) for k in _RAYS]
        occluded = [int(x) >= 0 for x in nearest_hit(v, f, *occ).face]
    return Exact(
        face=[int(x) for x in near.face],
        t=list(near.t),
        tie_faces=[tuple(int(i) for i in x) for x in near.tie_faces],
        kind=list(near.kind),
        certificate=[_certificate(cert, i, v, f, o[i], d[i], near) for i in range(o.shape[0])],
        must_hit=[bool(x) for x in cert.must_hit],
        occluded=occluded,
    )


_RAYS = ("origins", "directions", "tmax")


def _q(t: Any) -> str:
    """An exact rational as text: ``p/q``, or ``p`` for an integer."""
    return str(t.numerator) if t.denominator == 1 else f"{t.numerator}/{t.denominator}"


def _fmt_t(t: Any) -> str:
    """An exact t: the rational, and its nearest double in hex."""
    return f"{_q(t)} (~ {float(t)!r}, {float(t).hex()})"


def _faces_text(faces: tuple[int, ...]) -> str:
    return "face " + str(faces[0]) if len(faces) == 1 else "faces " + ", ".join(map(str, faces))


def _shared(v: np.ndarray, f: np.ndarray, faces: tuple[int, ...]) -> list[int]:
    """Vertex indices (of the first face) whose position all ``faces`` share."""
    first = f[faces[0]]
    out = []
    for k in first:
        p = v[k]
        if all(any(np.array_equal(v[j], p) for j in f[g]) for g in faces):
            out.append(int(k))
    return out


def _certificate(cert, i: int, v, f, o, d, near) -> str:
    """One paragraph: why the exact answer of ray ``i`` is what it is."""
    kind = int(cert.kind[i])
    t = near.t[i]
    ties = tuple(int(x) for x in near.tie_faces[i])
    where = f"at exact t = {_fmt_t(t)}" if t is not None else ""
    if kind == INTERIOR:
        return (
            f"The ray meets the open interior of face {int(cert.face[i])} {where}, within "
            "its [0, tmax] interval and away from every edge: any ray caster must report a "
            "hit there, whatever its edge rules."
        )
    if kind == EDGE:
        edge = _shared(v, f, ties) if len(ties) > 1 else []
        between = f" between vertices {edge[0]} and {edge[1]}" if len(edge) == 2 else ""
        return (
            f"The ray passes exactly through the edge{between}, shared by {_faces_text(ties)}, "
            f"{where}. The two faces' third vertices lie strictly on opposite sides of the "
            "plane through the edge and the ray's direction, so seen along the ray the faces "
            "cover a neighbourhood of the crossing point: every ray near this one meets one "
            "of their interiors, and a watertight ray caster must report one of them."
        )
    if kind == VERTEX:
        shared = _shared(v, f, ties) if ties else []
        vx = f" {shared[0]}" if len(shared) == 1 else ""
        w = int(cert.winding[i])
        winds = "once" if abs(w) == 1 else f"{abs(w)} times"
        return (
            f"The ray passes exactly through vertex{vx} {where}. The {len(ties)} faces around "
            f"it ({_faces_text(ties)}) form a closed, consistently oriented fan that, seen "
            f"along the ray, winds {winds} around it, all "
            "facing the same way: they cover a neighbourhood of the vertex exactly once, so "
            "a watertight ray caster must report one of them."
        )
    if kind == INSIDE_MESH:
        w = int(cert.mesh_winding[i])
        count = (
            f"its exact winding number is {w}"
            if w != NO_WINDING
            else "a generic ray from it crosses the surface an odd number of times"
        )
        return (
            "The origin lies strictly inside the closed mesh (every edge is shared by exactly "
            f"two faces; {count}) and tmax is infinite, so every ray from it must leave "
            f"through some face; the nearest is {_faces_text(ties)} {where}."
        )
    reason = str(cert.reason_name[i]).replace("_", " ")
    if not np.isfinite(np.concatenate([o, d])).all():
        return (
            "The ray has a NaN or infinite component, so o + t d is no point of space for any "
            "t > 0: it meets no face, and the exact answer is a miss (robustray's claim for "
            "such rays is that they are answered as a miss, without raising)."
        )
    if not np.any(d):
        return (
            "The direction is zero, so the ray is the single point o for every t: it crosses "
            "no face, and the exact answer is a miss."
        )
    if t is None:
        return (
            "The exact ray/triangle tests in rationals find no face at 0 < t <= tmax: the "
            f"ray misses every face (the oracle's classification: {reason})."
        )
    return (
        f"The exact ray/triangle tests in rationals put the nearest hit on "
        f"{_faces_text(ties)} ({near.kind[i]}) {where}. No must-hit certificate holds "
        f"({reason}), so a miss may be allowed, but a hit elsewhere or at another t is not "
        "the exact answer."
    )


def _hex_list(a: np.ndarray, per_line: int) -> str:
    vals = [f'"{float(x).hex()}"' for x in np.asarray(a, np.float64).reshape(-1).tolist()]
    rows = [", ".join(vals[i : i + per_line]) for i in range(0, len(vals), per_line)]
    return "\n".join(f"    {r}," for r in rows)


def _exact_literal(stored: Stored, exact: Exact) -> str:
    lines = []
    for i, (face, t, ties) in enumerate(zip(exact.face, exact.t, exact.tie_faces, strict=True)):
        if t is None:
            lines.append(f"    # ray {i}: no face at exact 0 < t <= tmax")
            lines.append("    (-1, (), None, math.inf),")
        else:
            lines.append(
                f"    # ray {i}: nearest {_faces_text(ties)} ({exact.kind[i]}) at exact t = {_q(t)}"
            )
            lines.append(f'    ({face}, {ties!r}, "{_q(t)}", ')
            lines[-1] += f'float.fromhex("{float(t).hex()}")),'
    return "\n".join(lines)


def title(stored: Stored, writer: Writer) -> str:
    """The bug report's title: the library, the failing claim and the target."""
    claim = stored.data.get("property", "?")
    return f"{writer.library}: {claim} fails ({stored.target})"


def script(stored: Stored, writer: Writer, exact: Exact) -> str:
    """The standalone reproducer's source."""
    prop = stored.data.get("property", "?")
    conv = "".join(
        textwrap.fill(c, 96, initial_indent="# - ", subsequent_indent="#   ") + "\n"
        for c in writer.conversions
    )
    claim = textwrap.fill(f"Property {prop}: {stored.data.get('claim', '')}", 92)
    faces = textwrap.fill(
        repr(stored.faces.tolist()), 92, initial_indent="    ", subsequent_indent="    "
    )
    intro = textwrap.fill(
        "Standalone reproducer written by `robustray bug-report`: it needs numpy and "
        f"{writer.library} only (`{writer.pip}`). Every input is the exact float32 value "
        "the ray caster received, written as a float.fromhex literal.",
        92,
    )
    api = textwrap.fill(
        f"{writer.library}'s answer through {writer.api}, read as robustray reads it:",
        96,
        initial_indent="# ",
        subsequent_indent="# ",
    )
    stdlib = "import importlib.metadata\n" if "importlib.metadata" in writer.code else ""
    occluded = _occluded_section(stored, writer, exact) if stored.occluded else ""
    return f'''#!/usr/bin/env python3
"""{title(stored, writer)}

{intro}

{claim}
"""

{stdlib}import math

import numpy as np
{writer.imports}


def f32(values):
    return np.array([float.fromhex(h) for h in values], dtype=np.float32)


V = f32([
{_hex_list(stored.vertices, 3)}
]).reshape(-1, 3)
F = np.array(
{faces},
    dtype=np.int32,
).reshape(-1, 3)
O = f32([
{_hex_list(stored.origins, 3)}
]).reshape(-1, 3)
D = f32([
{_hex_list(stored.directions, 3)}
]).reshape(-1, 3)
TMAX = f32([
{_hex_list(stored.tmax, 4)}
])

# The exact answer, per ray: (nearest face, every face at that t, exact t, its nearest
# double). Computed by robustray's exact oracle (ray/triangle tests in exact rationals on
# these float32 inputs; a hit needs 0 < t <= tmax) and written here as literals.
EXACT = [
{_exact_literal(stored, exact)}
]

{api}
{conv}{writer.code.rstrip()}

print("{writer.library}", VERSION)
for i in range(len(O)):
    ef, ties, et, et_float = EXACT[i]
    lib = f"face={{face[i]}} t={{float(t[i]).hex()}}"
    want = f"face={{ef}} t={{et}} ({{et_float.hex()}})" if et else "miss"
    wrong = (face[i] >= 0) != (ef >= 0) or (ef >= 0 and face[i] not in ties)
    mark = "   <- differs" if wrong else ""
    print(f"ray {{i}}: {writer.library}: {{lib}} | exact: {{want}}{{mark}}")
{occluded}'''


def _occluded_section(stored: Stored, writer: Writer, exact: Exact) -> str:
    """The script's occlusion queries: each ray's answer beside the exact one and beside the
    library's own intersect answer on the same ray and tmax, where the script cast one."""
    occ = {k: np.concatenate([getattr(c, k) for c in stored.occluded]) for k in _RAYS}
    cast = {k: getattr(stored, k) for k in _RAYS}
    same = []
    for i in range(occ["tmax"].size):
        match = [
            j
            for j in range(cast["tmax"].size)
            if all(occ[k][i].tobytes() == cast[k][j].tobytes() for k in _RAYS)
        ]
        same.append(match[0] if match else None)
    return f"""

# The occlusion queries. OCC_EXACT: whether a face lies at exact 0 < t <= tmax. SAME: the
# index of the intersect ray above with the same origin, direction and tmax (None: none),
# whose answer the occlusion query must agree with.
OCC_O = f32([
{_hex_list(occ["origins"], 3)}
]).reshape(-1, 3)
OCC_D = f32([
{_hex_list(occ["directions"], 3)}
]).reshape(-1, 3)
OCC_TMAX = f32([
{_hex_list(occ["tmax"], 4)}
])
OCC_EXACT = {exact.occluded!r}
SAME = {same!r}

{writer.occluded_code.rstrip()}

for i in range(len(OCC_O)):
    j = SAME[i]
    own = "" if j is None else f"; its intersect (ray {{j}}): {{'hit' if face[j] >= 0 else 'miss'}}"
    wrong = occluded[i] != OCC_EXACT[i] or (j is not None and occluded[i] != (face[j] >= 0))
    mark = "   <- differs" if wrong else ""
    print(
        f"occluded ray {{i}}: {writer.library}: occluded={{bool(occluded[i])}}{{own}} | "
        f"exact: {{'hit' if OCC_EXACT[i] else 'miss'}}{{mark}}"
    )
"""


def _version(writer: Writer, stored: Stored) -> str:
    """The library's version: as recorded beside the counterexample (campaign.json), else as
    installed now."""
    recorded = {}
    info = stored.path.parent.parent / "campaign.json"
    if info.is_file():
        try:
            rec = read_json(info).get("targets", {}).get(stored.target, {})
            recorded = rec.get("version") or {}
        except (OSError, ValueError, AttributeError):
            recorded = {}
    parts = []
    for dist in writer.distributions:
        version = recorded.get(dist)
        if version is None:
            try:
                version = importlib.metadata.version(dist)
            except importlib.metadata.PackageNotFoundError:
                version = "not installed here"
        parts.append(f"{dist} {version}")
    return ", ".join(parts)


def _has_spec(stored: Stored) -> bool:
    """Whether the results directory of the file holds its run's spec (campaign.json)."""
    return (stored.path.parent.parent / "campaign.json").is_file()


def found_by(stored: Stored) -> str:
    """The command that found the counterexample, from its results directory when it holds
    the run's spec, else the campaign that regenerates the case's batch."""
    d = stored.data
    out = stored.path.parent.parent
    verify = out / "verify.json"
    spec: dict[str, Any] = {}
    if (out / "campaign.json").is_file():
        try:
            spec = read_json(out / "campaign.json").get("spec", {})
        except (OSError, ValueError, AttributeError):
            spec = {}
    seed = spec.get("seed", d.get("seed", 0))
    cases = spec.get("cases")
    if verify.is_file():
        cmd = f"robustray verify '{stored.target}' --seed {seed}"
        return cmd + (f" --cases {cases}" if cases else "")
    # A runner row is no property a campaign runs: the property that was running found it.
    prop = d.get("via_property") if d.get("property") in RUNNER_ROWS else d.get("property")
    cmd = (
        f"robustray campaign --target '{stored.target}' --property {prop} "
        f"--family {d.get('family')} --seed {seed}"
    )
    return cmd + (f" --cases {cases}" if cases else "")


def _answer_text(prim: int, t: float) -> str:
    return "a miss" if prim < 0 else f"face {prim} at t = {t!r} ({t.hex()})"


def markdown(stored: Stored, writer: Writer, exact: Exact, script_name: str) -> str:
    """The report's text."""
    d = stored.data
    i = 0
    exact_text = (
        "a miss"
        if exact.t[i] is None
        else f"{_faces_text(exact.tie_faces[i])} at exact t = {_fmt_t(exact.t[i])}"
    )
    n = stored.tmax.size
    rays = "the ray" if n == 1 else f"ray 0 of the {n} rays"
    answer = d.get("target_answer")
    if stored.recorded is not None:
        got = _answer_text(stored.recorded["prim"], stored.recorded["t"])
    elif d.get("property") in RUNNER_ROWS and isinstance(answer, dict):
        got = f"nothing: {RUNNER_ROWS[d['property']]} ({answer.get('detail', 'no detail')})"
    else:
        got = "`" + json.dumps(d.get("target_answer"), sort_keys=True)[:400] + "`"
    caution = ""
    if d.get("property") in MUST_HIT and not exact.must_hit[i]:
        caution = (
            "**Caution.** The property counted this ray as one that must be hit, but no exact "
            "must-hit certificate holds for it (the reasoning below): on this case a miss is "
            "not proven to be a defect. `robustray bug-report --original` writes the case as "
            "generated, before shrinking."
        )
    form = " (the case as generated, before shrinking)" if stored.original else ""
    shrunk = ", shrunk" if d.get("shrunk") and not stored.original else ""
    paragraphs = [
        caution,
        f"**What fails.** {d.get('claim', '')} (robustray property `{d.get('property')}`, "
        f"family `{d.get('family')}`.) On {rays} of `{script_name}`, {writer.library} "
        f"({writer.api}) answers {got}; the exact answer is {exact_text}.",
        f"**Why the exact answer is right.** {exact.certificate[i]}",
        f"**Reproduce.** `python {script_name}` needs numpy and {writer.library} only "
        f"(`{writer.pip}`); it prints, per ray, the library's answer beside the exact one and "
        "marks the rays where they differ. The inputs are the exact float32 values the "
        "library received. How the script reads the library's answer:",
    ]
    calls = len(stored.calls)
    if calls > 1:
        paragraphs.insert(
            -1,
            f"The target received these rays in {calls} intersect calls; the script casts them "
            "in one batch, so a library whose answer depends on the batch may answer "
            "otherwise (`robustray replay` makes the calls one by one).",
        )
    if stored.derived_via is not None:
        paragraphs.insert(
            -1,
            f"The counterexample records no call into {writer.library}, since none returned. "
            f"The script makes the calls that robustray's property `{stored.derived_via}` "
            f"makes of a correct ray caster (robustray's exact target) on this case: the first "
            f"is exactly the first {writer.library} received, and the others are the ones it "
            "would have received had it answered exactly. A failure that depends on the "
            "process's state (what the worker built before this case) may not recur in a "
            "fresh process.",
        )
    if stored.occluded:
        n_occ = sum(c.tmax.size for c in stored.occluded)
        paragraphs.insert(
            -1,
            f"The script also makes the property's {n_occ} occlusion "
            f"quer{'y' if n_occ == 1 else 'ies'} and prints each answer beside the exact one "
            f"(a face at exact 0 < t <= tmax) and beside {writer.library}'s own intersect "
            "answer on the same ray and tmax, which it must agree with.",
        )
    if stored.occluded_only:
        paragraphs.insert(
            -1,
            "The property made occlusion queries only; the script casts the same rays with "
            "intersect first, to compare.",
        )
    skipped = stored.skipped_methods
    if skipped:
        paragraphs.insert(
            -1,
            "The property also asked the target " + ", ".join(skipped) + " queries, which the "
            "script does not make: it replays the intersect calls only.",
        )
    text = [f"# {title(stored, writer)}{form}", ""]
    for par in paragraphs:
        if par:
            text += [textwrap.fill(par, 96), ""]
    text += [
        textwrap.fill(c, 96, initial_indent="- ", subsequent_indent="  ")
        for c in writer.conversions
    ]
    tail = [
        f"**Versions.** {_version(writer, stored)}; Python {platform.python_version()}, "
        f"numpy {np.__version__}, {platform.machine()}.",
        f"**{'Found by' if _has_spec(stored) else 'Task (no run spec beside the file)'}.** "
        f"`{found_by(stored)}` (seed {d.get('seed')}, batch {d.get('batch')}, "
        f"case {d.get('index')}; a {d.get('role', 'first')} counterexample{shrunk}). "
        f"`robustray replay {stored.path.name}` re-runs it through robustray.",
    ]
    for par in tail:
        text += ["", textwrap.fill(par, 96, break_on_hyphens=False, break_long_words=False)]
    return "\n".join(text) + "\n"


def render(path: str | Path, *, original: bool = False) -> tuple[str, str, str]:
    """(file stem, script source, markdown) for the counterexample ``path`` (``original``:
    its case as generated, before shrinking)."""
    stored = load_stored(path, original=original)
    writer = writer_for(stored)
    if stored.occluded and writer.occluded_code is None:
        stored.skipped_methods = sorted({*stored.skipped_methods, "occluded"})
        stored.occluded = []
    exact = exact_answers(stored)
    stem = "bugreport_" + Path(stored.path).stem.replace(".", "_")
    if stored.original:
        stem += "__original"
    src = script(stored, writer, exact)
    return stem, src, markdown(stored, writer, exact, f"{stem}.py")


def write_report(path: str | Path, out: str | Path, *, original: bool = False) -> tuple[Path, Path]:
    """Write ``<stem>.py`` and ``<stem>.md`` for the counterexample ``path`` into ``out``
    (created if needed); returns their paths. ``original``: the case before shrinking."""
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise InvalidArgument(f"out={describe(str(out))} must be a directory")
    stem, src, text = render(path, original=original)
    out.mkdir(parents=True, exist_ok=True)
    py, md = out / f"{stem}.py", out / f"{stem}.md"
    py.write_text(src)
    md.write_text(text)
    return py, md
