from __future__ import annotations

from pathlib import Path

import pytest

from harness.campaign.registry import import_plugins

TOYS = str(Path(__file__).parents[1] / "unit" / "campaign" / "toys.py")
PLUGIN = str(Path(__file__).with_name("proc_plugin.py"))


@pytest.fixture(scope="session")
def toys() -> str:
    """The toy plugin's path, registered in this process too."""
    import_plugins([TOYS])
    return TOYS


@pytest.fixture(scope="session")
def hostile_plugins(toys) -> tuple[str, str]:
    """The toy plugin and this folder's hostile plugin (which uses the toy family)."""
    import_plugins([PLUGIN])
    return (toys, PLUGIN)
