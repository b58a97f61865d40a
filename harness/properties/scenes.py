"""Scene batches seen by the intersector-level properties: flattened, answered, asked of the oracle.

- :class:`Flat`: a scene batch flattened to one row per ray, with the vertices of every face
  gathered per ray on demand (what the oracle's vectorised ray/triangle test takes), and the
  oracle's answers for every face (:meth:`Flat.per_face`) or for chosen (face, row) pairs
  (:func:`face_oracle`), and the exact must-hit certificates of chosen rows
  (:func:`crossing_rows`);
- :class:`SceneRunner`: the target built once per scene (the factory contract of
  docs/design.md section 6) and called per scene or batched, a scene the factory refuses and
  a raise narrowed to the rays that cause it left unanswered; its :class:`Answer` holds what
  the target said. It keeps
  the target's contract (docs/design.md section 6.6) where the calls are concerned: a target
  without a per-ray tmax gets tmax = +inf, and one that may raise on non-finite rays has
  such raises excused; calls that change the floating-point environment are marked
  (:mod:`harness.targets.fpenv`).
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from harness.oracle import TriangleResult, crossing, ray_triangle
from harness.oracle.crossing import CrossingResult
from harness.targets import fpenv
from harness.targets.contract import contract_of
from harness.targets.errors import SceneRefused, TargetRaised, TargetUnusable
from harness.targets.validation import CheckedIntersector, check_rays
from robustray.errors import InvalidArgument, describe
from robustray.precision import FLOAT32

__all__ = [
    "Answer",
    "FaceResults",
    "Flat",
    "SceneRunner",
    "crossing_rows",
    "face_oracle",
    "nonfinite_rays",
]


def nonfinite_rays(O: np.ndarray, D: np.ndarray, T: np.ndarray) -> np.ndarray:
    """Rows the documented non-finite contract applies to (docs/design.md section 9): a NaN
    or infinite origin or direction component, a NaN tmax, tmax = -inf, or a zero
    direction (+-0 in every component)."""
    with np.errstate(all="ignore"):
        return (
            ~np.isfinite(O).all(1)
            | ~np.isfinite(D).all(1)
            | np.isnan(T)
            | (T == -np.inf)
            | (D == 0).all(1)
        )


# ---- flattened batches ---------------------------------------------------------------------


def _require_scene_batch(batch: Any) -> None:
    for attr in ("vertices", "faces", "origins", "directions", "tmax"):
        if not hasattr(batch, attr):
            raise InvalidArgument(
                f"batch={describe(batch)} has no {attr!r}: intersector properties take a scene "
                "CaseBatch (harness.families), not an operand batch"
            )
    if batch.faces.shape[0] == 0:
        raise InvalidArgument(
            f"batch of family {batch.family!r} has no triangle faces; intersector properties "
            "need triangle scenes"
        )
    if batch.vertices.dtype != np.float32:
        raise InvalidArgument(
            f"batch of family {batch.family!r} has {batch.vertices.dtype} geometry; targets "
            "take float32 (docs/design.md section 6), so generate it with precision float32"
        )


def _grid(name: str, doc: str) -> property:
    """A property reading ``result.<name>`` of a :class:`FaceResults` as an (F, n) array."""

    def read(self: FaceResults) -> np.ndarray:
        return getattr(self.result, name).reshape(self.F, self.n)

    return property(read, doc=doc)


@dataclass
class FaceResults:
    """The oracle's answers for a set of rows against every face, as (F, n) arrays.

    One :func:`~harness.oracle.ray_triangle` call over the F * n (face, row) pairs, face-major
    (pair ``j * n + k`` is face ``j`` and row ``k``), instead of one call per face: the
    oracle's answers are exact per pair, so batching them changes nothing but the number of
    calls (an 80-face mesh made 80 calls per property before).
    """

    F: int
    n: int
    result: TriangleResult  # over the F * n pairs

    code = _grid("code", "(F, n) kind codes (harness.oracle.KINDS).")
    in_range = _grid("in_range", "(F, n) exact 0 < t <= tmax.")
    hit = _grid("hit", "(F, n) hits of the closed triangle within the ray.")
    kind = _grid("kind", "(F, n) kind names.")
    t = _grid(
        "t", "(F, n) object array of exact t (computed for every pair: callers ask on few rows)."
    )


@dataclass
class Flat:
    """A scene batch as N = S * R rows (row ``n`` is ray ``n % R`` of scene ``n // R``).

    Face vertices are gathered on demand from the scenes' (S, V, 3) vertices and the shared
    (F, 3) faces, never materialised for every (face, row) pair: a closed-mesh batch (10
    scenes of 4000 rays on 1280 faces) would need 1.8 GB for that, and copying it took 96%
    of mesh.no_leak's time. ``P[j]`` is the triple (p0, p1, p2) of face ``j`` for every row,
    each (N, 3) in the vertices' dtype.
    """

    S: int
    R: int
    N: int
    O: np.ndarray
    D: np.ndarray
    T: np.ndarray
    verts: np.ndarray
    faces: np.ndarray

    @classmethod
    def of(cls, batch: Any, origins=None, directions=None, tmax=None) -> Flat:
        """Flatten ``batch``; ``origins``/``directions``/``tmax`` (S, R, ...) replace its rays."""
        _require_scene_batch(batch)
        S, R = batch.tmax.shape
        N = S * R
        o = batch.origins if origins is None else origins
        d = batch.directions if directions is None else directions
        t = batch.tmax if tmax is None else tmax
        faces = np.asarray(batch.faces, dtype=np.int64)
        return cls(S, R, N, o.reshape(N, 3), d.reshape(N, 3), t.reshape(N), batch.vertices, faces)

    @property
    def F(self) -> int:
        """Faces per scene."""
        return self.faces.shape[0]

    @property
    def P(self) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
        """Every face's vertices for every row (F triples of (N, 3) arrays): for small scenes."""
        rows = np.arange(self.N)
        return [self.face_rows(np.full(self.N, j), rows) for j in range(self.F)]

    def face_rows(self, face: np.ndarray, rows: np.ndarray):
        """(p0, p1, p2) of face ``face[i]`` for row ``rows[i]`` (each (len(rows), 3))."""
        scene = np.asarray(rows) // self.R
        face = np.asarray(face)
        return tuple(self.verts[scene, self.faces[face, k]] for k in range(3))

    def per_face(self, rows: np.ndarray | None = None, *, O=None, D=None, T="batch") -> FaceResults:
        """Oracle results of every face for ``rows`` (all if None), as :class:`FaceResults`.

        ``T="batch"`` uses the rays' tmax; None means unbounded (+inf).
        """
        idx = np.arange(self.N) if rows is None else np.asarray(rows)
        n, F = idx.size, self.F
        o = np.tile((self.O if O is None else O)[idx], (F, 1))
        d = np.tile((self.D if D is None else D)[idx], (F, 1))
        t = self.T[idx] if isinstance(T, str) else (None if T is None else T[idx])
        t = None if t is None else np.tile(t, F)
        # face-major pairs: pair j * n + i is face j with row idx[i]
        face = np.repeat(np.arange(F), n)
        p0, p1, p2 = self.face_rows(face, np.tile(idx, F))
        return FaceResults(F, n, ray_triangle(o, d, p0, p1, p2, t, prec=FLOAT32))


# ---- running the target --------------------------------------------------------------------


@dataclass
class Answer:
    """What the target answered for every row (float64 copies; conversions are exact).

    ``raised`` marks the rows whose call raised, narrowed to the ray (:class:`SceneRunner`),
    and ``refused`` the rows of scenes the factory would not build; neither is an answer (their
    t/prim read as a miss), and the properties count them as not evaluated (the runner reports
    them as api.no_raise / api.builds). ``error`` and ``refuse_error`` are the first such
    messages. ``excused`` marks non-finite rays whose call raised on a target whose contract
    allows it (``nonfinite: may_raise``): they read as a miss and are neither raised nor
    unanswered.
    """

    t: np.ndarray
    prim: np.ndarray
    b1: np.ndarray | None
    b2: np.ndarray | None
    raised: np.ndarray
    error: str | None = None
    excused: np.ndarray | None = None
    refused: np.ndarray | None = None
    refuse_error: str | None = None

    def __post_init__(self) -> None:
        if self.refused is None:
            self.refused = np.zeros(self.raised.shape, bool)

    @property
    def unanswered(self) -> np.ndarray:
        """Rows the target gave no answer for: it raised on them, or refused their scene."""
        return self.raised | self.refused

    @property
    def hit(self) -> np.ndarray:
        """Rows the target reported a hit for (not those it left unanswered)."""
        return (self.prim >= 0) & ~self.unanswered


def _copy_rows(rays: tuple[np.ndarray, ...], idx: np.ndarray) -> tuple[np.ndarray, ...]:
    """Fresh C-contiguous copies of rows ``idx`` of each array (the target may write into
    what it is given)."""
    return tuple(np.array(a[idx], order="C", copy=True) for a in rays)


def _narrowed(call: Callable, rays: tuple[np.ndarray, ...], first: TargetRaised):
    """The rays of one call that raised ``first`` as a whole, bisected to the rays that raise.

    ``call(o, d, t)`` is the target's checked method on (n, 3), (n, 3), (n,) rays; each part is
    called on its own copies, depth first in index order, so the same rays are found whatever
    ran before. Returns (answered parts [(indices, answer)], raised (n,) bool, first message).
    A raise that no single ray reproduces (the call raised, every part it was split into
    answered) marks every ray of the call: the raise is real, and no ray can be blamed.
    """
    n = rays[0].shape[0]
    raised = np.zeros(n, bool)
    error = str(first)
    parts: list[tuple[np.ndarray, Any]] = []
    if n > 1:
        half = n // 2
        stack = [np.arange(half, n), np.arange(half)]
        while stack:
            idx = stack.pop()
            try:
                parts.append((idx, call(*_copy_rows(rays, idx))))
            except TargetRaised:
                if idx.size == 1:
                    raised[idx] = True
                else:
                    h = idx.size // 2
                    stack += [idx[h:], idx[:h]]
    if not raised.any():
        return [], np.ones(n, bool), error
    return parts, raised, error


@dataclass
class _SceneAnswer:
    """One scene's call: the answered parts [(row indices, result)], the rows it raised on
    (narrowed), the non-finite rows whose raise the contract excuses, the first message."""

    parts: list[tuple[np.ndarray, Any]]
    raised: np.ndarray
    excused: np.ndarray
    error: str | None = None


class SceneRunner:
    """The target built once per scene of ``batch``; calls run scene by scene or batched.

    ``target`` is what the campaign runner passes (a :class:`harness.targets.TargetInfo`,
    whose ``build`` validates answers) or a bare ``factory(vertices, faces)``, which is wrapped
    in the same validation. A factory that raises on a scene refuses that scene
    (:class:`~harness.targets.errors.SceneRefused`): its rays are unanswered (``api.builds``),
    the other scenes build. A form error of the factory's result propagates (TargetUnusable:
    exit code 3). A raise inside ``intersect``/``occluded`` is confined to the rays that cause
    it: the scene's rays are bisected, each part called on its own, down to the rays that
    raise on their own (``api.no_raise``); the other rays keep the answers of their parts. On
    a target whose contract allows raising on non-finite rays (``nonfinite: may_raise``), a
    call holding such rays that raises is redone on the other rays alone, and the non-finite
    ones are excused (answered as a miss).

    Nearly every family holds one ray per scene, so everything here that is per scene rather
    than per batch is per case: the scenes are checked and copied once per batch
    (``TargetInfo.build_scenes``), the rays of a call are checked and copied once per call
    (each scene gets its own slice of the copy), and the answers are gathered into batch
    arrays once. The target still sees one build and one call per scene, with the same
    arguments as before.

    Batched targets (docs/architecture.md "Targets"): when ``target`` is a TargetInfo whose
    factory offers ``build_batch``, the batch is built with one ``build_batch`` call and each
    ``intersect``/``occluded`` is one call over all S scenes, validated as strictly as the
    per-scene answers (``harness.targets.validation.validate_intersect_batch``). The per-scene
    intersectors are then built only if needed: for rays that are not float32 (S, R, ...)
    arrays (the per-scene path raises the InvalidArgument that names them), when
    ``build_batch`` raises (the scenes that refuse are then found one by one), and when the
    batched call raises, in which case the call is redone scene by scene so that the raise
    stays confined to the rays that cause it.
    """

    def __init__(self, batch: Any, target: Any) -> None:
        _require_scene_batch(batch)
        self.S, self.R = batch.tmax.shape
        self._vertices, self._faces, self._target = batch.vertices, batch.faces, target
        self.contract = contract_of(target)
        self._scenes: list | None = None
        self.batched = None
        build = getattr(target, "build", None)
        if build is None:
            if not callable(target):
                raise InvalidArgument(
                    f"target={describe(target)} must be a loaded target (harness.targets."
                    "load_target) or a factory(vertices, faces)"
                )
            self._scenes = self._build_scenes()
        elif callable(getattr(target, "build_batch", None)):
            try:
                with self._watch(range(self.S * self.R)):
                    self.batched = target.build_batch(batch.vertices, batch.faces)
            except SceneRefused:
                self.batched = None  # built scene by scene below, which names the refusals
        if self.batched is None and self._scenes is None:
            self._scenes = self._build_scenes()

    @staticmethod
    @contextlib.contextmanager
    def _watch(rows: range):
        """Mark ``rows`` when a target call in the block changed the floating-point
        environment (:func:`harness.targets.fpenv.check` has restored it already)."""
        before = fpenv.changes()
        try:
            yield
        finally:
            if fpenv.changes() != before:
                fpenv.mark(rows)

    def _build_scenes(self) -> list:
        """One checked intersector per scene, or the scene's SceneRefused."""
        target, faces, S = self._target, self._faces, self.S
        build = getattr(target, "build", None)
        with self._watch(range(S * self.R)):
            if build is None:
                label = str(getattr(target, "name", None) or getattr(target, "__name__", "target"))

                def build(v, f):
                    try:
                        with fpenv.guard(f"target {label!r}: the factory"):
                            raw = target(v, f)
                    except TargetUnusable:
                        raise
                    except Exception as exc:
                        raise SceneRefused(
                            f"target {label!r} does not build: its factory raised "
                            f"{type(exc).__name__} on a scene of {v.shape[0]} vertices: {exc}"
                        ) from exc
                    return CheckedIntersector(raw, f.shape[0], label)

            elif callable(getattr(target, "build_scenes", None)):
                return target.build_scenes(self._vertices, faces)
            scenes = []
            for s in range(S):
                try:
                    scenes.append(build(self._vertices[s], faces))
                except SceneRefused as exc:
                    scenes.append(exc)
            return scenes

    @property
    def scenes(self) -> list:
        """The per-scene checked intersectors, a SceneRefused for a refused scene (built on
        first use when batched)."""
        if self._scenes is None:
            self._scenes = self._build_scenes()
        return self._scenes

    def _refusals(self) -> tuple[np.ndarray, str | None]:
        """(N,) rows of the refused scenes, and the first refusal's message."""
        if self._scenes is None:
            return np.zeros(self.S * self.R, bool), None
        refused = [isinstance(sc, SceneRefused) for sc in self._scenes]
        first = next((str(sc) for sc in self._scenes if isinstance(sc, SceneRefused)), None)
        return np.repeat(np.array(refused, bool), self.R), first

    @property
    def has_occluded(self) -> bool:
        """Whether the target answers ``occluded`` for every scene."""
        if self.batched is not None:
            return self.batched.has_occluded
        built = [sc for sc in self.scenes if not isinstance(sc, SceneRefused)]
        return bool(built) and all(sc.has_occluded for sc in built)

    def _tmax(self, T: Any) -> Any:
        """The tmax the target gets: +inf for a target without a per-ray tmax (contract
        ``tmax: none``), in the same array form so that the checks still see the caller's."""
        if self.contract.has_tmax or not isinstance(T, np.ndarray):
            return T
        return np.full(T.shape, np.inf, T.dtype)

    def _rays(self, O: np.ndarray, D: np.ndarray, T: np.ndarray):
        """Fresh C-contiguous float32 copies (S, R, 3), (S, R, 3), (S, R), or None.

        None when the arrays are not float32 of those shapes: the per-scene calls then go
        through :func:`check_rays`, whose InvalidArgument names the problem.
        """
        S, R = self.S, self.R
        for a, shape in ((O, (S, R, 3)), (D, (S, R, 3)), (T, (S, R))):
            if not isinstance(a, np.ndarray) or a.dtype != np.float32 or a.shape != shape:
                return None
        return tuple(np.array(a, dtype=np.float32, order="C", copy=True) for a in (O, D, T))

    def _excusable(self, O: Any, D: Any, T: Any) -> np.ndarray | None:
        """The non-finite rays of one scene's call, when the contract lets the target raise
        on them (``nonfinite: may_raise``) and there are some; else None."""
        if not self.contract.may_raise_on_nonfinite:
            return None
        try:
            special = nonfinite_rays(
                np.asarray(O, np.float64), np.asarray(D, np.float64), np.asarray(T, np.float64)
            )
        except (ValueError, TypeError):
            return None
        return special if special.any() else None

    def _scene_call(self, s: int, method: str, O, D, T, rays) -> _SceneAnswer:
        """One scene's ``method`` call (``rays`` its checked copies, or None: the caller's
        arrays, checked here), a raise narrowed to the rays that cause it. A raise on a call
        holding non-finite rays that the contract allows is excused: the call is redone on
        the other rays alone, and only a raise there is narrowed."""
        R = self.R
        call = getattr(self.scenes[s], f"{method}_checked_rays")
        scene_rays = check_rays(O[s], D[s], T[s]) if rays is None else tuple(a[s] for a in rays)
        no = np.zeros(R, bool)
        with self._watch(range(s * R, (s + 1) * R)):
            try:
                return _SceneAnswer([(np.arange(R), call(*scene_rays))], no, no)
            except TargetRaised as exc:
                first = exc
            special = self._excusable(O[s], D[s], T[s])
            if special is None:
                parts, raised, error = _narrowed(call, scene_rays, first)
                return _SceneAnswer(parts, raised, no, error)
            keep = np.flatnonzero(~special)
            if not keep.size:
                return _SceneAnswer([], no, special)
            kept = _copy_rows(scene_rays, keep)
            try:
                return _SceneAnswer([(keep, call(*kept))], no, special)
            except TargetRaised as again:
                parts, raised_kept, error = _narrowed(call, kept, again)
            raised = no.copy()
            raised[keep] = raised_kept
            return _SceneAnswer([(keep[i], res) for i, res in parts], raised, special, error)

    def _per_scene(self, method: str, O, D, T, rays):
        """``method`` scene by scene: per scene its :class:`_SceneAnswer` (None for a refused
        scene), and the (N,) raised and excused rows and the first raise's message."""
        answers: list[_SceneAnswer | None] = []
        raised = np.zeros((self.S, self.R), bool)
        excused = np.zeros((self.S, self.R), bool)
        error = None
        for s, sc in enumerate(self.scenes):
            if isinstance(sc, SceneRefused):
                answers.append(None)
                continue
            a = self._scene_call(s, method, O, D, T, rays)
            raised[s], excused[s] = a.raised, a.excused
            error = error or a.error
            answers.append(a)
        return answers, raised.reshape(-1), excused.reshape(-1), error

    def intersect(self, O: np.ndarray, D: np.ndarray, T: np.ndarray) -> Answer:
        """Call ``intersect`` (batched, or per scene); ``O``, ``D`` (S, R, 3), ``T`` (S, R)."""
        S, R = self.S, self.R
        T = self._tmax(T)
        rays = self._rays(O, D, T)
        if self.batched is not None and rays is not None:
            try:
                with self._watch(range(S * R)):
                    res = self.batched.intersect_checked_rays(*rays)
            except TargetRaised:
                res = None  # redone per scene below, confining the raise to its rays
                rays = self._rays(O, D, T)  # the target may have written into the copies
            if res is not None:
                has_b = "b1" in res
                return Answer(
                    t=res["t"].astype(np.float64),
                    prim=res["prim"].astype(np.int64),
                    b1=res["b1"].astype(np.float64) if has_b else None,
                    b2=res["b2"].astype(np.float64) if has_b else None,
                    raised=np.zeros(S * R, bool),
                )
        answers, raised, excused, error = self._per_scene("intersect", O, D, T, rays)
        refused, refuse_error = self._refusals()
        has_b = all("b1" in res for a in answers if a is not None for _, res in a.parts)

        def gather(key: str, fill: float, dtype) -> np.ndarray:
            # float64 holds every float32/float16 t and barycentric exactly, int64 every prim.
            out = np.full((S, R), fill, dtype)
            for s, a in enumerate(answers):
                for idx, res in a.parts if a is not None else ():
                    out[s, idx] = res[key]
            return out.reshape(-1)

        return Answer(
            t=gather("t", np.inf, np.float64),
            prim=gather("prim", -1, np.int64),
            b1=gather("b1", np.nan, np.float64) if has_b else None,
            b2=gather("b2", np.nan, np.float64) if has_b else None,
            raised=raised,
            error=error,
            excused=excused if excused.any() else None,
            refused=refused,
            refuse_error=refuse_error,
        )

    def occluded(self, O: np.ndarray, D: np.ndarray, T: np.ndarray):
        """(occluded (N,) bool, unanswered (N,) bool, first message or None), batched or per
        scene; unanswered rows (a raise, narrowed to the ray, or a refused scene) read False,
        and so do non-finite rays whose raise the contract excuses."""
        S, R = self.S, self.R
        T = self._tmax(T)
        rays = self._rays(O, D, T)
        if self.batched is not None and rays is not None and self.batched.has_occluded:
            try:
                with self._watch(range(S * R)):
                    occ = self.batched.occluded_checked_rays(*rays)
                return occ, np.zeros(S * R, bool), None
            except TargetRaised:
                rays = self._rays(O, D, T)  # redone per scene: fresh copies
        answers, raised, _, error = self._per_scene("occluded", O, D, T, rays)
        refused, refuse_error = self._refusals()
        occ = np.zeros((S, R), bool)
        for s, a in enumerate(answers):
            for idx, res in a.parts if a is not None else ():
                occ[s, idx] = res
        return occ.reshape(-1), raised | refused, error or refuse_error


def crossing_rows(flat: Flat, rows: np.ndarray) -> CrossingResult:
    """The exact must-hit certificates (:func:`~harness.oracle.crossing`) of the rays of
    ``rows`` against their own scenes."""
    rows = np.asarray(rows)
    return crossing(
        flat.verts[rows // flat.R], flat.faces, flat.O[rows], flat.D[rows], flat.T[rows]
    )


def face_oracle(flat: Flat, face: np.ndarray, rows: np.ndarray, O=None, D=None, T=None):
    """The oracle's TriangleResult of face ``face[i]`` for row ``rows[i]``, and those faces'
    vertices; ``O``/``D`` (N, 3) replace the rays, ``T`` (one per row of ``rows``) is the
    tmax (None: unbounded). ``.t`` is computed lazily."""
    p0, p1, p2 = flat.face_rows(face, rows)
    o = (flat.O if O is None else O)[rows]
    d = (flat.D if D is None else D)[rows]
    return ray_triangle(o, d, p0, p1, p2, T, prec=FLOAT32), (p0, p1, p2)
