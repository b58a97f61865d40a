"""The C target ABI through ctypes: the example library, planted bad libraries, errors."""

from __future__ import annotations

import ctypes
import signal
import subprocess
import sys
import textwrap

import numpy as np
import pytest
from targets_helpers import BAD_C, EXAMPLE_C, one_triangle, rays

from harness.targets import TargetUnusable, load_target
from harness.targets.cabi import c_factory


@pytest.fixture(scope="module")
def example(c_build):
    return c_build(EXAMPLE_C)


def _easy_rays(rng, v, f, n):
    """Rays through points well inside random faces, far from grazing."""
    face = rng.integers(0, f.shape[0], n)
    w = rng.uniform(0.1, 0.8, size=(n, 2))
    w[w.sum(1) > 0.9] *= 0.45
    p = v[f[face]].astype(np.float64)
    point = p[:, 0] + w[:, :1] * (p[:, 1] - p[:, 0]) + w[:, 1:] * (p[:, 2] - p[:, 0])
    d = np.column_stack([rng.normal(size=(n, 2)) * 0.3, -np.ones(n)])
    return rays(point - 3 * d, d, np.full(n, 100))


def test_example_builds_and_agrees_with_mt32_on_easy_rays(example):
    rng = np.random.default_rng(3)
    v = (rng.normal(size=(30, 3)) * [1, 1, 0.2]).astype(np.float32)
    f = rng.integers(0, 30, size=(10, 3)).astype(np.int32)
    f = f[(f[:, 0] != f[:, 1]) & (f[:, 1] != f[:, 2]) & (f[:, 0] != f[:, 2])]
    r = _easy_rays(rng, v, f, 500)
    info = load_target(f"c:{example}")
    assert info.capabilities == {"barycentrics"} and info.precision == "float32"
    assert info.version["sha256"] and info.spec == f"c:{example}"
    got = info.build(v, f).intersect(*r)
    ref = load_target("mt32").build(v, f).intersect(*r)
    assert got["t"].dtype == np.float32 and got["prim"].dtype == np.int32
    np.testing.assert_array_equal(got["prim"], ref["prim"])
    np.testing.assert_allclose(got["t"], ref["t"], rtol=1e-5)
    np.testing.assert_allclose(got["b2"], ref["b2"], atol=1e-5)


def test_example_is_watertight_on_a_shared_edge(example):
    """The Woop test: rays through exactly representable points of a shared edge hit."""
    v = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], np.float32)
    f = np.array([[0, 1, 2], [0, 2, 3]], np.int32)
    rng = np.random.default_rng(5)
    a = rng.random(2000).astype(np.float32)
    d = np.column_stack([rng.normal(size=(2000, 2)), -rng.uniform(0.05, 1, 2000)])
    # Origin = edge point - d (rounded): the ray crosses the edge to within rounding, and
    # the edge is interior to the square, so every ray must hit one of the two faces.
    r = rays(np.column_stack([a, a, np.zeros(2000)]) - d, d, np.full(2000, 10))
    res = load_target(f"c:{example}").build(v, f).intersect(*r)
    assert (res["prim"] >= 0).all()


def test_library_without_barycentrics_is_discovered(c_build):
    info = load_target(f"c:{c_build(BAD_C / 'rr_no_bary.c')}")
    assert info.capabilities == frozenset()
    res = info.build(*one_triangle()).intersect(*rays([[0.2, 0.2, 1]], [[0, 0, -1]], [9]))
    assert set(res) == {"t", "prim"} and res["prim"].tolist() == [0]


def test_missing_symbols_are_named(c_build):
    lib = c_build(BAD_C / "rr_missing_symbols.c")
    with pytest.raises(TargetUnusable, match="does not export rr_intersect, rr_release; a C"):
        load_target(f"c:{lib}")


def test_build_returning_null_is_unusable(c_build):
    with pytest.raises(TargetUnusable, match="rr_build of .* returned NULL for a scene of 3"):
        load_target(f"c:{c_build(BAD_C / 'rr_build_fails.c')}")


def test_missing_and_non_libraries_are_unusable(tmp_path):
    with pytest.raises(TargetUnusable, match="does not exist"):
        load_target(f"c:{tmp_path / 'nope.so'}")
    text = tmp_path / "text.so"
    text.write_text("not a shared object")
    with pytest.raises(TargetUnusable, match="does not load: .*text.so"):
        load_target(f"c:{text}")


def test_ndpointer_refuses_other_dtypes_instead_of_rounding(example):
    scene = c_factory(example)(*one_triangle())
    o, d, t = rays([[0.2, 0.2, 1]], [[0, 0, -1]], [9])
    with pytest.raises(ctypes.ArgumentError):
        scene.intersect(o.astype(np.float64), d, t)
    scene.release()
    scene.release()  # idempotent
    with pytest.raises(RuntimeError, match="released"):
        scene.intersect(o, d, t)


def test_segfaulting_library_crashes_only_on_its_planted_input(c_build):
    """A real SIGSEGV through ctypes on origin coordinate 13.0 (for api.no_crash later)."""
    lib = c_build(BAD_C / "rr_segv13.c")
    script = textwrap.dedent(
        f"""
        import sys, numpy as np
        from harness.targets import load_target
        scene = load_target({f"c:{lib}"!r}).build(
            np.array([[0,0,0],[1,0,0],[0,1,0]], np.float32), np.array([[0,1,2]], np.int32))
        o = np.array([[0.2, 0.2, float(sys.argv[1])]], np.float32)
        res = scene.intersect(o, np.array([[0,0,-1]], np.float32), np.array([99], np.float32))
        print(res["prim"][0])
        """
    )
    ok = subprocess.run([sys.executable, "-c", script, "12"], capture_output=True, text=True)
    assert ok.returncode == 0 and ok.stdout.strip() == "0"
    bad = subprocess.run([sys.executable, "-c", script, "13"], capture_output=True)
    assert bad.returncode == -signal.SIGSEGV
