"""Shared pieces of the ecosystem adapter tests: the library guard, small scenes and the rays
every adapter is asked about, the answers those claims share, the smoke.

The claims every adapter is tested on run here, with each library's expected answers stated
in its own test module, so that the semantics it declares stay written in its own file: the
module subclasses :class:`SharedClaims` with its contract, dtypes and interval at 0, and calls
the other checks (:func:`tmax_sweep`, :func:`occluded_and_hit`...) with its own values. A
``cast`` passed in is ``cast(*key, scene, origins, directions, tmax)``: :func:`by_name`'s or a
module's own, with ``key`` the target name or configuration it takes first (none for
:func:`caster`'s)."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest
from targets_helpers import one_triangle, per_scene_info, rays

from harness.targets import Contract, load_target
from harness.verify import verify

__all__ = [
    "ABOVE",
    "AT_ZERO",
    "DOWN",
    "EMPTY_BATCH",
    "HIT_AT_HALF",
    "NEAREST_OF_TWO",
    "NONFINITE",
    "OCCLUSION",
    "PERMUTED",
    "ChildKilled",
    "SharedClaims",
    "assert_batched_is_per_scene",
    "assert_child_survived",
    "assert_closed_at_zero",
    "assert_empty_batch",
    "assert_empty_scene_and_batch",
    "batch_of_many_scenes_in_a_child",
    "assert_hit_at_half",
    "assert_permuted_answer",
    "build_cast",
    "by_name",
    "cast",
    "caster",
    "defect",
    "empty_scene",
    "empty_scene_in_a_child",
    "kills_the_process",
    "many_scenes_in_a_child",
    "next_down",
    "occluded_and_hit",
    "one_triangle",
    "permuted_triangle",
    "rays",
    "require",
    "run_isolated",
    "smoke",
    "stacked_pair",
    "target",
    "tmax_sweep",
]


def require(module: str):
    """Import ``module`` or skip; under CI (which installs robustray[ecosystem]) fail instead,
    so a broken install step cannot pass as a run of skipped tests."""
    if os.environ.get("CI"):
        __import__(module)
    return pytest.importorskip(module)


class ChildKilled(Exception):
    """The child interpreter was killed by a signal (a crash inside a library)."""


def kills_the_process(reason: str):
    """The strict xfail of a test whose library call kills the child interpreter: it pins the
    crash (:func:`assert_child_survived` raises ChildKilled) and fails once the library stops
    crashing."""
    return pytest.mark.xfail(strict=True, raises=ChildKilled, reason=reason)


def defect(raises: type[BaseException], reason: str):
    """The strict xfail of a test that pins a library's defect: the library's own call raises
    ``raises`` (or the test's assertion, AssertionError, fails) for the ``reason`` given."""
    return pytest.mark.xfail(strict=True, raises=raises, reason=reason)


def assert_child_survived(proc: subprocess.CompletedProcess) -> None:
    """ChildKilled when the child died of a signal, AssertionError when it exited non-zero:
    a strict xfail with ``raises=ChildKilled`` expects exactly the crash, nothing else."""
    if proc.returncode < 0:
        raise ChildKilled(f"killed by signal {-proc.returncode}: {proc.stderr[-300:]}")
    assert proc.returncode == 0, proc.stderr[-2000:]


def run_isolated(code: str, timeout: float = 120) -> subprocess.CompletedProcess:
    """Run ``code`` in a fresh interpreter: for library calls that may kill the process."""
    return subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        timeout=timeout,
        stdin=subprocess.DEVNULL,
    )


def target(spec: str):
    """The loaded (probed) target: the loader's checks run too."""
    return load_target(spec)


def cast(spec_or_info, vertices, faces, origins, directions, tmax):
    """Build the target over the scene (validated) and intersect the rays."""
    info = load_target(spec_or_info) if isinstance(spec_or_info, str) else spec_or_info
    return info.build(vertices, faces).intersect(*rays(origins, directions, tmax))


def build_cast(factory, scene, origins, directions, tmax, **params):
    """The adapter's factory called directly over ``scene`` (with spec ``params``), rays cast."""
    return factory(*scene, **params).intersect(*rays(origins, directions, tmax))


def caster(spec: str):
    """``cast(scene, origins, directions, tmax)`` through the loaded target ``spec``."""

    def cast_scene(scene, origins, directions, tmax):
        return cast(spec, *scene, origins, directions, tmax)

    return cast_scene


def by_name(factories):
    """A module's ``name`` fixture (each key of ``factories``, the built-ins it tests, in
    turn) and its ``cast(name, scene, origins, directions, tmax, **params)``."""

    @pytest.fixture(params=list(factories))
    def name(request):
        return request.param

    def cast(name, scene, origins, directions, tmax, **params):
        return build_cast(factories[name], scene, origins, directions, tmax, **params)

    return name, cast


def stacked_pair():
    """Two parallel triangles: face 0 at z = -1 (the farther from above), face 1 at z = 0."""
    v = np.array([[0, 0, -1], [1, 0, -1], [0, 1, -1], [0, 0, 0], [1, 0, 0], [0, 1, 0]], np.float32)
    return v, np.array([[0, 1, 2], [3, 4, 5]], np.int32)


def permuted_triangle():
    """A scene of three faces whose hit face 2 lists its vertices in the order (1, 2, 0):
    b1 weights vertex (0, 1, 0) and b2 vertex (0, 0, 0) of the unit triangle."""
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [5, 5, 5], [6, 5, 5], [5, 6, 5]], np.float32)
    f = np.array([[3, 4, 5], [5, 4, 3], [1, 2, 0]], np.int32)
    return v, f


def empty_scene():
    """The unit triangle's vertices and no face."""
    v, _ = one_triangle()
    return v, np.zeros((0, 3), np.int32)


DOWN = [[0, 0, -1]]

# The rays of the claims every adapter is tested on, as (origins, directions, tmax) for
# :func:`cast`. A ray at the unit triangle with |d| = 2, hitting (0.2, 0.3, 0) at t = 0.5:
HIT_AT_HALF = ([[0.2, 0.3, 1]], [[0, 0, -2]], [10])
#: At :func:`permuted_triangle`: a hit of face 2 at (0.2, 0.3, 0), and a miss.
PERMUTED = ([[0.2, 0.3, 1], [3, 3, 1]], DOWN * 2, [10, 10])
#: At :func:`stacked_pair`: from above both faces (face 1 is nearer), and between them.
NEAREST_OF_TWO = ([[0.2, 0.3, 1], [0.2, 0.3, -0.5]], DOWN * 2, [10, 10])
#: From a point of the unit triangle, down and up: t = 0 on a closed interval.
AT_ZERO = ([[0.2, 0.3, 0], [0.2, 0.3, 0]], [[0, 0, -1], [0, 0, 1]], [10, 10])
#: One ray down through (0.2, 0.3) of the unit triangle, from z = 1: exact t = 1.
ABOVE = ([[0.2, 0.3, 1]], DOWN, [10])
#: At :func:`stacked_pair`: five rays from above with tmax short of both faces, on the nearer
#: one's t, between them, NaN and negative, and a ray beside both faces.
OCCLUSION = ([[0.2, 0.3, 1]] * 5 + [[3, 3, 1]], DOWN * 6, [0.5, 1.0, 2.5, np.nan, -1.0, 10])
#: No rays at all.
EMPTY_BATCH = (np.zeros((0, 3)), np.zeros((0, 3)), [])

#: Five rays at the unit triangle from above, each with one non-finite part: a NaN origin, a NaN
#: direction, an infinite origin, a zero direction, and the direction (0, 0, -inf). (origins,
#: directions, tmax) for :func:`cast`.
NONFINITE = (
    [[np.nan, 0.3, 1], [0.2, 0.3, 1], [np.inf, 0.3, 1], [0.2, 0.3, 1], [0.2, 0.3, 1]],
    [[0, 0, -1], [0, np.nan, -1], [0, 0, -1], [0, 0, 0], [0, 0, -np.inf]],
    [10] * 5,
)


def assert_hit_at_half(res, t_dtype, b_dtype=None, atol: float = 1e-6) -> None:
    """The answer to :data:`HIT_AT_HALF`: t in units of d (0.5, not 1) in ``t_dtype``, face 0,
    and (when ``b_dtype``) the barycentrics (0.2, 0.3) in ``b_dtype``."""
    assert res["t"].dtype == t_dtype and res["prim"].dtype.kind == "i"
    assert res["prim"].tolist() == [0]
    np.testing.assert_allclose(res["t"], [0.5], rtol=3e-7)
    if b_dtype is not None:
        assert res["b1"].dtype == b_dtype and res["b2"].dtype == b_dtype
        np.testing.assert_allclose([res["b1"][0], res["b2"][0]], [0.2, 0.3], atol=atol)


def assert_permuted_answer(res, atol: float = 1e-6) -> None:
    """The answer to :data:`PERMUTED`: face 2 and then a miss. Face 2 is (1, 2, 0), so b1
    weights vertex 2 = (0, 1, 0) and b2 vertex 0 = (0, 0, 0); a miss has t = inf, b1 = b2 = 0."""
    assert res["prim"].tolist() == [2, -1]
    np.testing.assert_allclose([res["b1"][0], res["b2"][0]], [0.3, 0.5], atol=atol)
    assert np.isinf(res["t"][1]) and res["b1"][1] == 0 and res["b2"][1] == 0


def assert_closed_at_zero(res) -> None:
    """The answer of a closed interval to :data:`AT_ZERO`: both rays hit at t = 0."""
    assert res["prim"].tolist() == [0, 0] and res["t"].tolist() == [0, 0]


def assert_empty_batch(res) -> None:
    """The answer to :data:`EMPTY_BATCH`: empty arrays."""
    assert res["t"].shape == (0,) and res["prim"].shape == (0,)


class SharedClaims:
    """The claims every adapter is tested on. A library's test module subclasses it (as a
    ``TestSharedClaims...`` class) and states, as class attributes, the target specs and what
    they answer; each test runs once per spec (this folder's conftest parametrises ``spec``),
    through the loader."""

    #: The target specs whose answers the subclass states.
    specs: tuple[str, ...]
    #: The effective contract each spec declares (docs/design.md section 6.6).
    contract: Contract
    #: What each answers beyond t and prim ("barycentrics", "occluded").
    capabilities: frozenset[str] = frozenset()
    #: The distribution whose dotted version the target reports.
    distribution: str
    #: dtype of t, and of b1 and b2 (None: the target reports no barycentrics).
    t_dtype: type
    b_dtype: type | None
    #: Absolute tolerance of the barycentrics.
    atol = 1e-6
    #: t is exact on these hits (t = 0.5 at half, 1 and 0.5 for the nearest of two).
    exact_t = False
    #: :data:`AT_ZERO`'s rays hit at t = 0 (a closed interval) or both miss (open).
    closed_at_zero: bool

    @pytest.fixture
    def spec(self, request) -> str:
        return request.param

    @pytest.fixture
    def query(self, spec):
        return caster(spec)

    def test_declared_contract_precision_and_version(self, spec):
        info = target(spec)
        assert info.contract == self.contract and info.precision == self.contract.precision
        if "?" not in spec:  # a parameter may change the contract the factory declares
            assert info.factory.contract == self.contract
        assert info.capabilities == self.capabilities
        assert info.version[self.distribution].count(".") == 2

    def test_hit_dtypes_t_in_units_of_d_and_barycentrics(self, query):
        res = query(one_triangle(), *HIT_AT_HALF)
        if self.b_dtype is None:
            assert set(res) == {"t", "prim"}
        assert_hit_at_half(res, self.t_dtype, self.b_dtype, atol=self.atol)
        if self.exact_t:
            assert res["t"].tolist() == [0.5]

    def test_prim_index_and_barycentrics_follow_the_face_vertex_order(self, query):
        res = query(permuted_triangle(), *PERMUTED)
        if self.b_dtype is None:
            assert res["prim"].tolist() == [2, -1] and np.isinf(res["t"][1])
        else:
            assert_permuted_answer(res, atol=self.atol)

    def test_t_interval_at_zero(self, query):
        res = query(one_triangle(), *AT_ZERO)
        if self.closed_at_zero:
            assert_closed_at_zero(res)
        else:
            assert res["prim"].tolist() == [-1, -1]

    def test_nearest_of_two_not_lowest_index(self, query):
        res = query(stacked_pair(), *NEAREST_OF_TWO)
        assert res["prim"].tolist() == [1, 0]
        if self.exact_t:
            assert res["t"].tolist() == [1, 0.5]


def assert_empty_scene_and_batch(cast, *key) -> None:
    """A scene without faces answers :data:`ABOVE` with a miss, and no rays with no answers."""
    assert cast(*key, empty_scene(), *ABOVE)["prim"].tolist() == [-1]
    assert_empty_batch(cast(*key, one_triangle(), *EMPTY_BATCH))


def tmax_sweep(cast, *key, at=None, more=()):
    """Five rays as :data:`ABOVE` at the unit triangle, with tmax ``at``, the float32 below it,
    NaN, -1 and +inf (then the tmax values ``more``); ``at`` is by default the t the target
    returns with tmax = +inf. Returns that t and the answer."""
    v, f = one_triangle()
    origin, down, _ = ABOVE
    t = cast(*key, (v, f), origin, down, [np.inf])["t"][0]
    at = t if at is None else at
    tmaxes = [at, next_down(at), np.nan, -1, np.inf, *more]
    return t, cast(*key, (v, f), origin * len(tmaxes), down * len(tmaxes), tmaxes)


def occluded_and_hit(scene, origins, directions, tmax) -> tuple[list[bool], list[bool]]:
    """The built ``scene``'s ``occluded`` answer (a bool array) and whether ``intersect`` hit,
    for the same rays."""
    r = rays(origins, directions, tmax)
    occ = scene.occluded(*r)
    assert occ.dtype == np.bool_
    return occ.tolist(), (scene.intersect(*r)["prim"] >= 0).tolist()


def empty_scene_in_a_child(module: str, factory: str) -> subprocess.CompletedProcess:
    """``harness.targets.<module>.<factory>`` over a scene without faces, one ray through where
    the unit triangle would be, in a fresh interpreter (the library may kill the process);
    the child exits 0 when the ray misses."""
    code = f"""
import numpy as np
from harness.targets.{module} import {factory} as factory
v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], np.float32)
scene = factory(v, np.zeros((0, 3), np.int32))
o = np.array([[0.2, 0.3, 1]], np.float32)
d = np.array([[0, 0, -1]], np.float32)
assert scene.intersect(o, d, np.array([10], np.float32))["prim"].tolist() == [-1]
"""
    return run_isolated(code)


def many_scenes_in_a_child(module: str, factory: str, n: int = 1100):
    """``n`` scenes of ``harness.targets.<module>.<factory>`` alive at once in a fresh
    interpreter (a campaign batch builds one per case), each asked one ray as it is built (a
    library may build its scene on the first query); the child exits 0 when every ray hits."""
    code = f"""
import numpy as np
from harness.targets.{module} import {factory} as factory
v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], np.float32)
f = np.array([[0, 1, 2]], np.int32)
o, d = np.array([[0.2, 0.3, 1]], np.float32), np.array([[0, 0, -1]], np.float32)
scenes = []
for _ in range({n}):
    scenes.append(factory(v, f))
    assert scenes[-1].intersect(o, d, np.full(1, 10, np.float32))["prim"].tolist() == [0]
"""
    return run_isolated(code)


def batch_of_many_scenes_in_a_child(spec: str, n: int = 3000):
    """One campaign batch of ``n`` one-ray scenes (family ``random``) run through the loaded
    target ``spec`` by the harness's SceneRunner, as a worker runs it, in a fresh interpreter;
    the child exits 0 when the batch went through ``build_batch`` and every call answered."""
    code = f"""
from harness.families import gen
from harness.properties.scenes import SceneRunner
from harness.targets import load_target
from robustray.precision import FLOAT32
batch = gen("random", {{}}, 5, 0, {n}, FLOAT32)
assert batch.tmax.shape == ({n}, 1), batch.tmax.shape
runner = SceneRunner(batch, load_target({spec!r}))
assert runner.batched is not None
res = runner.intersect(batch.origins, batch.directions, batch.tmax)
assert res.error is None and not res.raised.any(), res.error
assert res.hit.sum() > {n} // 10, res.hit.sum()
"""
    return run_isolated(code, timeout=600)


def assert_batched_is_per_scene(spec: str, families=(("random", {}), ("edge", {}), ("vertex", {}))):
    """The loaded target's batched answers (``build_batch``) are its per-scene answers bit
    for bit, on batches of more scenes than one chunk holds (and occluded too, if it has it)."""
    from harness.families import gen
    from harness.properties.scenes import SceneRunner
    from harness.targets.ecosystem import ALIVE
    from robustray.precision import FLOAT32

    info = load_target(spec)
    single_info = per_scene_info(info)
    for family, params in families:
        batch = gen(family, params, 7, 0, ALIVE + 44, FLOAT32)
        batched, single = SceneRunner(batch, info), SceneRunner(batch, single_info)
        assert batched.batched is not None and single.batched is None
        O, D, T = batch.origins, batch.directions, batch.tmax
        a, b = batched.intersect(O, D, T), single.intersect(O, D, T)
        assert a.hit.any(), family
        for key in ("t", "prim", "b1", "b2", "raised"):
            if getattr(a, key) is None or getattr(b, key) is None:  # no barycentrics
                assert getattr(a, key) is getattr(b, key) is None, key
                continue
            x, y = np.ascontiguousarray(getattr(a, key)), np.ascontiguousarray(getattr(b, key))
            assert x.dtype == y.dtype and np.array_equal(x.view(np.uint8), y.view(np.uint8)), key
        assert a.error is None and b.error is None
        assert batched.has_occluded == single.has_occluded
        if single.has_occluded:
            occ_a, raised_a, _ = batched.occluded(O, D, T)
            occ_b, raised_b, _ = single.occluded(O, D, T)
            assert np.array_equal(occ_a, occ_b) and not raised_a.any() and not raised_b.any()


def next_down(x) -> np.float32:
    """The float32 just below ``x``."""
    return np.nextafter(np.float32(x), np.float32(-np.inf))


def smoke(spec: str, tmp_path, properties: tuple[str, ...], cases: int = 200):
    """A short ``verify`` run: the target is usable in the campaign's workers and each
    property runs to completion (a status other than error). Returns the VerifyResult."""
    res = verify(
        spec,
        tmp_path / "out",
        properties=properties,
        cases=cases,
        workers=1,
        shrink_time=0.5,
        log=lambda _m: None,
        measure=False,  # the properties are smoked here; the throughput is not asserted
    )
    assert not res.unusable, res.unusable
    rows = {r["id"]: r for r in res.rows}
    for prop in properties:
        assert rows[prop]["status"] in ("pass", "fail"), rows[prop]
        assert rows[prop]["cases"] >= cases, rows[prop]
    return res
