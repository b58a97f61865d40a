"""A target file named like the library it wraps loads under a private name and imports the
library, not itself: in this process and in the campaign's workers, from any directory."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pytest

from harness.campaign.pool import Pool
from harness.targets import TargetUnusable, load_target

SHADOW = Path(__file__).resolve().parent / "sec_shadow"
INSTALLED_TQDM = importlib.util.find_spec("tqdm").origin


def test_a_file_named_like_an_installed_library_imports_the_library():
    # Before: the file's folder came first on sys.path, and "import tqdm" imported the file.
    info = load_target(f"{SHADOW / 'tqdm.py'}:factory")
    assert info.name == f"wraps {INSTALLED_TQDM}"
    assert str(SHADOW) not in sys.path
    assert not any(getattr(f, "directory", None) == str(SHADOW) for f in sys.meta_path)


def test_a_file_named_like_a_missing_library_does_not_import_itself():
    # Before: "import pybullet" imported the file a second time, and the target loaded.
    with pytest.raises(TargetUnusable, match="ModuleNotFoundError: No module named 'pybullet'"):
        load_target(f"{SHADOW / 'pybullet.py'}:factory")


def test_siblings_still_import_while_the_file_loads():
    assert load_target(f"{SHADOW / 'sec_sibling.py'}:factory").name == "mt32"


def test_workers_started_in_the_files_folder_import_the_library(tmp_path, monkeypatch):
    # Workers run "python -c", which without -P puts the working directory first on sys.path.
    monkeypatch.chdir(SHADOW)
    pool = Pool(1, [], tmp_path)
    try:
        pool.submit("info", {"op": "info", "target": "tqdm.py:factory"}, 60.0)
        events = []
        while not events:
            events = pool.wait(1.0)
    finally:
        pool.close()
    (ev,) = events
    assert ev.kind == "ok", ev.reply
    assert ev.reply["result"]["name"] == f"wraps {INSTALLED_TQDM}"
