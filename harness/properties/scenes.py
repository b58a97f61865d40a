"""Scene batches seen by the intersector-level properties: flattened, answered, asked of the oracle.

- :class:`Flat`: a scene batch flattened to one row per ray, with the vertices of every face
  gathered per ray on demand (what the oracle's vectorised ray/triangle test takes), and the
  oracle's answers for every face (:meth:`Flat.per_face`) or for chosen (face, row) pairs
  (:func:`face_oracle`);
- :class:`SceneRunner`: the target built once per scene (the factory contract of
  docs/design.md section 6) and called per scene or batched, with a raise on one scene
  confined to that scene's rays; its :class:`Answer` holds what the target said.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from harness.oracle import TriangleResult, ray_triangle
from harness.targets.errors import TargetRaised
from harness.targets.validation import CheckedIntersector
from robustray.errors import InvalidArgument, describe
from robustray.precision import FLOAT32

__all__ = [
    "Answer",
    "FaceResults",
    "Flat",
    "SceneRunner",
    "face_oracle",
]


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

    ``raised`` marks rows of scenes whose call raised (their t/prim read as a miss, and the
    property counts them as violations: the target gave no answer); ``error`` is the first
    such message.
    """

    t: np.ndarray
    prim: np.ndarray
    b1: np.ndarray | None
    b2: np.ndarray | None
    raised: np.ndarray
    error: str | None = None

    @property
    def hit(self) -> np.ndarray:
        """Rows the target reported a hit for (not those whose scene raised)."""
        return (self.prim >= 0) & ~self.raised


class SceneRunner:
    """The target built once per scene of ``batch``; calls run scene by scene or batched.

    ``target`` is what the campaign runner passes (a :class:`harness.targets.TargetInfo`,
    whose ``build`` validates answers) or a bare ``factory(vertices, faces)``, which is wrapped
    in the same validation. A build failure propagates (TargetUnusable: exit code 3); a raise
    inside ``intersect``/``occluded`` is confined to its scene's rays.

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
    arrays (the per-scene path raises the InvalidArgument that names them), and when the
    batched call raises, in which case the call is redone scene by scene so that the raise
    stays confined to the scenes that cause it.
    """

    def __init__(self, batch: Any, target: Any) -> None:
        _require_scene_batch(batch)
        self.S, self.R = batch.tmax.shape
        self._vertices, self._faces, self._target = batch.vertices, batch.faces, target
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
            self.batched = target.build_batch(batch.vertices, batch.faces)
        if self.batched is None and self._scenes is None:
            self._scenes = self._build_scenes()

    def _build_scenes(self) -> list:
        target, faces, S = self._target, self._faces, self.S
        build = getattr(target, "build", None)
        if build is None:
            label = str(getattr(target, "name", None) or getattr(target, "__name__", "target"))

            def build(v, f):
                return CheckedIntersector(target(v, f), f.shape[0], label)

        elif callable(getattr(target, "build_scenes", None)):
            return target.build_scenes(self._vertices, faces)
        return [build(self._vertices[s], faces) for s in range(S)]

    @property
    def scenes(self) -> list:
        """The per-scene checked intersectors (built on first use when batched)."""
        if self._scenes is None:
            self._scenes = self._build_scenes()
        return self._scenes

    @property
    def has_occluded(self) -> bool:
        """Whether the target answers ``occluded`` for every scene."""
        if self.batched is not None:
            return self.batched.has_occluded
        return all(sc.has_occluded for sc in self.scenes)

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

    def intersect(self, O: np.ndarray, D: np.ndarray, T: np.ndarray) -> Answer:
        """Call ``intersect`` (batched, or per scene); ``O``, ``D`` (S, R, 3), ``T`` (S, R)."""
        S, R = self.S, self.R
        rays = self._rays(O, D, T)
        if self.batched is not None and rays is not None:
            try:
                res = self.batched.intersect_checked_rays(*rays)
            except TargetRaised:
                res = None  # redone per scene below, confining the raise to its scenes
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
        answers: list[dict[str, np.ndarray] | None] = []
        raised = np.zeros(S, bool)
        error = None
        for s, sc in enumerate(self.scenes):
            try:
                if rays is None:
                    res = sc.intersect(O[s], D[s], T[s])
                else:
                    res = sc.intersect_checked_rays(rays[0][s], rays[1][s], rays[2][s])
            except TargetRaised as exc:
                raised[s] = True
                error = error or str(exc)
                res = None
            answers.append(res)
        ok = [a for a in answers if a is not None]
        has_b = all("b1" in a for a in ok)

        def gather(key: str, fill: float, dtype) -> np.ndarray:
            # float64 holds every float32/float16 t and barycentric exactly, int64 every prim.
            if not ok:
                return np.full(S * R, fill, dtype)
            blank = np.full(R, fill, dtype)
            return np.concatenate([blank if a is None else a[key] for a in answers]).astype(dtype)

        return Answer(
            t=gather("t", np.inf, np.float64),
            prim=gather("prim", -1, np.int64),
            b1=gather("b1", np.nan, np.float64) if has_b else None,
            b2=gather("b2", np.nan, np.float64) if has_b else None,
            raised=np.repeat(raised, R),
            error=error,
        )

    def occluded(self, O: np.ndarray, D: np.ndarray, T: np.ndarray):
        """(occluded (N,) bool, raised (N,) bool, first error or None), batched or per scene."""
        R = self.R
        rays = self._rays(O, D, T)
        if self.batched is not None and rays is not None and self.batched.has_occluded:
            try:
                return (self.batched.occluded_checked_rays(*rays), np.zeros(self.S * R, bool), None)
            except TargetRaised:
                rays = self._rays(O, D, T)  # redone per scene: fresh copies
        parts = []
        raised = np.zeros(self.S, bool)
        error = None
        for s, sc in enumerate(self.scenes):
            try:
                if rays is None:
                    parts.append(sc.occluded(O[s], D[s], T[s]))
                else:
                    parts.append(sc.occluded_checked_rays(rays[0][s], rays[1][s], rays[2][s]))
            except TargetRaised as exc:
                raised[s] = True
                error = error or str(exc)
                parts.append(np.zeros(R, bool))
        occ = np.concatenate(parts) if parts else np.zeros(0, bool)
        return occ, np.repeat(raised, R), error


def face_oracle(flat: Flat, face: np.ndarray, rows: np.ndarray, O=None, D=None):
    """The oracle's TriangleResult (tmax unbounded) of face ``face[i]`` for row ``rows[i]``,
    and those faces' vertices; ``O``/``D`` (N, 3) replace the rays. ``.t`` is computed lazily."""
    p0, p1, p2 = flat.face_rows(face, rows)
    o = (flat.O if O is None else O)[rows]
    d = (flat.D if D is None else D)[rows]
    return ray_triangle(o, d, p0, p1, p2, None, prec=FLOAT32), (p0, p1, p2)
