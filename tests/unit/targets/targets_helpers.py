"""Shared helpers of the target tests: planted-target specs, C sources, small scenes."""

from __future__ import annotations

from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
REPO = HERE.parents[2]
EXAMPLE_C = REPO / "examples" / "c_intersector" / "rr_example.c"
BAD_C = HERE / "bad_c"
BAD_TARGETS = HERE / "bad_targets.py"
CFLAGS = ["-O2", "-fPIC", "-shared", "-ffp-contract=off"]


def bad(name: str) -> str:
    """The spec string of a planted target in bad_targets.py."""
    return f"{BAD_TARGETS}:{name}"


def one_triangle():
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], np.float32)
    return v, np.array([[0, 1, 2]], np.int32)


def rays(origins, directions, tmax):
    return (
        np.asarray(origins, np.float32).reshape(-1, 3),
        np.asarray(directions, np.float32).reshape(-1, 3),
        np.asarray(tmax, np.float32).reshape(-1),
    )


def per_scene_info(info):
    """The loaded target ``info`` with its factory stripped of ``build_batch``: SceneRunner
    then builds and calls it scene by scene (the reference its batched path must equal)."""
    from harness.targets import TargetInfo

    raw = info.factory
    return TargetInfo(
        spec=info.spec,
        kind=info.kind,
        name=info.name,
        factory=lambda v, f: raw(v, f),
        precision=info.precision,
        capabilities=info.capabilities,
        contract=info.contract,
    )
