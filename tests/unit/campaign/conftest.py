from __future__ import annotations

from pathlib import Path

import pytest

from harness.campaign.registry import import_plugins

TOYS = str(Path(__file__).with_name("toys.py"))


@pytest.fixture(scope="session")
def toys() -> str:
    """The toy plugin's path, registered in this process too."""
    import_plugins([TOYS])
    return TOYS
