"""Keep each planted bug inside its own test.

A planted bug is a campaign plugin that patches a robustray routine on import; the runner
imports plugins in its own process too. Without this fixture the patch would outlive its
test and silently change every later test in the same pytest process.
"""

import sys
from pathlib import Path

import pytest

PLANTED = Path(__file__).parent / "planted"


@pytest.fixture(autouse=True)
def restore_robustray_modules():
    saved = {
        name: dict(vars(mod))
        for name, mod in list(sys.modules.items())
        if mod is not None and (name == "robustray" or name.startswith("robustray."))
    }
    before = set(sys.modules)
    yield
    for name, attrs in saved.items():
        mod = sys.modules.get(name)
        if mod is None:
            continue
        current = vars(mod)
        for key in [k for k in current if k not in attrs]:
            del current[key]
        current.update(attrs)
    for name in set(sys.modules) - before:
        file = getattr(sys.modules[name], "__file__", None) or ""
        if file and Path(file).resolve().is_relative_to(PLANTED.resolve()):
            del sys.modules[name]
