"""docs/architecture.md names only what exists: every path of its map and every dotted name.

The map under "Layers" is a tree: each line's first word is a folder (ending in ``/``) or a
file, relative to the nearest less-indented folder above it. Elsewhere on the page, a word
that starts with one of the repository's top folders is a path from the root, and a dotted
``robustray.``/``harness.``/``reports.`` name is a module or an attribute of one.
"""

from __future__ import annotations

import importlib
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
DOC = ROOT / "docs" / "architecture.md"
TOP = ("robustray", "harness", "reports", "tests", "bench", "docs")
_PATH = re.compile(rf"(?<![\w./-])((?:{'|'.join(TOP)})/[\w./-]*)")
_DOTTED = re.compile(r"(?<![\w./-])((?:robustray|harness|reports)(?:\.\w+)+)")


def _tree_paths(text: str) -> list[str]:
    """The paths of the map: the first fenced block after the "## Layers" heading."""
    block = text.split("## Layers", 1)[1].split("```text\n", 1)[1].split("```", 1)[0]
    paths, stack = [], []  # stack: (indent, folder path)
    for line in block.splitlines():
        word = line.split(maxsplit=1)[0] if line.strip() else ""
        indent = len(line) - len(line.lstrip())
        # A continuation line (a description wrapped onto the next line) starts far right.
        if not word or indent > (stack[-1][0] + 2 if stack else 0):
            continue
        while stack and stack[-1][0] >= indent:
            stack.pop()
        path = (stack[-1][1] if stack else "") + word
        paths.append(path)
        if word.endswith("/"):
            stack.append((indent, path))
    return paths


def _resolves(name: str) -> bool:
    parts = name.split(".")
    for k in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:k]))
        except ImportError:
            continue
        for attr in parts[k:]:
            if not hasattr(obj, attr):
                return False
            obj = getattr(obj, attr)
        return True
    return False


TEXT = DOC.read_text(encoding="utf-8")
TREE = _tree_paths(TEXT)
PROSE = TEXT.replace(TEXT.split("## Layers", 1)[1].split("```", 2)[1], "")


def test_the_map_is_read():
    # The parser sees the whole map: the three packages, nested modules, the test folders.
    assert {"robustray/", "harness/", "reports/", "tests/", "bench/"} <= set(TREE)
    assert "robustray/shapes/_watertight.py" in TREE
    assert "harness/oracle/crossing/_signs.py" in TREE
    assert len(TREE) > 100


@pytest.mark.parametrize("path", TREE)
def test_every_path_of_the_map_exists(path):
    assert (ROOT / path).exists(), f"docs/architecture.md maps {path}, which does not exist"


def test_every_module_is_on_the_map():
    # The map is complete: every module and package of the three trees has its line.
    mapped = set(TREE)
    missing = [
        str(p.relative_to(ROOT))
        for top in ("robustray", "harness", "reports")
        for p in sorted((ROOT / top).rglob("*.py"))
        if p.name != "__init__.py" and str(p.relative_to(ROOT)) not in mapped
    ]
    assert not missing, f"modules missing from docs/architecture.md: {missing}"


@pytest.mark.parametrize("path", sorted({m.rstrip(".,;:") for m in _PATH.findall(PROSE)}))
def test_every_path_named_in_the_text_exists(path):
    assert (ROOT / path).exists(), f"docs/architecture.md names {path}, which does not exist"


@pytest.mark.parametrize("name", sorted({m.rstrip(".") for m in _DOTTED.findall(TEXT)}))
def test_every_dotted_name_resolves(name):
    assert _resolves(name), f"docs/architecture.md names {name}, which does not resolve"
