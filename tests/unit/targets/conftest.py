"""Fixtures for the target tests (helpers live in targets_helpers.py)."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import pytest
from targets_helpers import CFLAGS


@pytest.fixture(scope="session")
def c_build(tmp_path_factory):
    """build(source) -> path of a shared library compiled from ``source`` with cc."""
    cc = shutil.which("cc")
    if cc is None:
        pytest.skip("no C compiler 'cc' on PATH; the C-target tests build their libraries")
    out = tmp_path_factory.mktemp("clibs")

    def build(source: Path) -> Path:
        lib = out / f"lib{source.stem}.so"
        if not lib.exists():
            subprocess.run(
                [cc, *CFLAGS, "-o", str(lib), str(source), "-lm"],
                check=True,
                capture_output=True,
                text=True,
            )
        return lib

    return build
