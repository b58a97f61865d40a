"""Shared pieces of the ecosystem adapter tests: the library guard, small scenes and the rays
every adapter is asked about, the answers those claims share, the smoke.

The claims every adapter is tested on run here; each library's test module calls them with
its own expected answers, so that the semantics it declares stay written in its own file. A
``cast`` passed in is ``cast(*key, scene, origins, directions, tmax)``: :func:`by_name`'s or a
module's own, with ``key`` the target name or configuration it takes first (none for
:func:`caster`'s)."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest
from targets_helpers import one_triangle, rays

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
    "assert_child_survived",
    "assert_closed_at_zero",
    "assert_contract",
    "assert_declared",
    "assert_empty_batch",
    "assert_empty_scene_and_batch",
    "assert_hit_at_half",
    "assert_permuted_answer",
    "build_cast",
    "by_name",
    "cast",
    "caster",
    "empty_scene",
    "empty_scene_in_a_child",
    "next_down",
    "occlude",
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


def occlude(spec_or_info, vertices, faces, origins, directions, tmax):
    info = load_target(spec_or_info) if isinstance(spec_or_info, str) else spec_or_info
    return info.build(vertices, faces).occluded(*rays(origins, directions, tmax))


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
    weights vertex 2 = (0, 1, 0) and b2 vertex 0 = (0, 0, 0); a miss has t = inf, b1 = 0."""
    assert res["prim"].tolist() == [2, -1]
    np.testing.assert_allclose([res["b1"][0], res["b2"][0]], [0.3, 0.5], atol=atol)
    assert np.isinf(res["t"][1]) and res["b1"][1] == 0


def assert_closed_at_zero(res) -> None:
    """The answer of a closed interval to :data:`AT_ZERO`: both rays hit at t = 0."""
    assert res["prim"].tolist() == [0, 0] and res["t"].tolist() == [0, 0]


def assert_empty_batch(res) -> None:
    """The answer to :data:`EMPTY_BATCH`: empty arrays."""
    assert res["t"].shape == (0,) and res["prim"].shape == (0,)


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


def assert_declared(
    factory, capabilities, version_key: str, *, t_min: str, tmax: str, nonfinite: str, precision
):
    """The built-in of ``factory``'s name as loaded: its precision and ``capabilities``, the
    dotted version of distribution ``version_key``, and the contract (:func:`assert_contract`).
    Returns the loaded target."""
    info = target(factory.name)
    assert info.name == factory.name and info.precision == precision
    assert info.capabilities == set(capabilities)
    assert info.version[version_key].count(".") == 2
    assert_contract(factory, t_min, tmax, nonfinite, precision)
    return info


def assert_contract(factory, t_min: str, tmax: str, nonfinite: str, precision: str) -> None:
    """The factory declares exactly this contract, and the loader's effective contract for
    the built-in of the factory's name (factory, then probed intersector) is the same."""
    want = Contract(t_min=t_min, tmax=tmax, nonfinite=nonfinite, precision=precision)
    assert factory.contract == want
    assert load_target(factory.name).contract == want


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
