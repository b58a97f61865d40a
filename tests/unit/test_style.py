"""The tree stays formatted, lint-clean and type-checked: CI runs the same ruff and mypy
checks as a developer.

The settings are in pyproject.toml: [tool.ruff] (fix a failure with
``ruff format . && ruff check --fix .``) and [tool.mypy], which names the checked files
(robustray and the harness's public API; run ``mypy`` in the checkout).
"""

from __future__ import annotations

import importlib.util
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


def _ruff() -> list[str]:
    exe = Path(sys.executable).with_name("ruff")
    if exe.exists():
        return [str(exe)]
    found = shutil.which("ruff")
    if found is None:
        pytest.fail("ruff is not installed: pip install -e '.[test]' installs it")
    return [found]


@pytest.mark.parametrize(
    "args", [("check", "."), ("format", "--check", ".")], ids=["check", "format"]
)
def test_ruff(args):
    proc = subprocess.run([*_ruff(), *args], cwd=ROOT, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stdout[-4000:] + proc.stderr[-2000:]


def test_mypy():
    if importlib.util.find_spec("mypy") is None:
        pytest.fail("mypy is not installed: pip install -e '.[test]' installs it")
    # The files and settings come from [tool.mypy]; the cache is the checkout's .mypy_cache.
    proc = subprocess.run(
        [sys.executable, "-m", "mypy"], cwd=ROOT, capture_output=True, text=True, timeout=540
    )
    assert proc.returncode == 0, proc.stdout[-6000:] + proc.stderr[-2000:]
