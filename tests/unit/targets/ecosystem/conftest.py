"""Each :class:`ecosystem_helpers.SharedClaims` subclass's tests run once per spec it names."""

from __future__ import annotations

from ecosystem_helpers import SharedClaims


def pytest_generate_tests(metafunc):
    cls = metafunc.cls
    if cls is not None and issubclass(cls, SharedClaims) and "spec" in metafunc.fixturenames:
        metafunc.parametrize("spec", cls.specs, indirect=True)
