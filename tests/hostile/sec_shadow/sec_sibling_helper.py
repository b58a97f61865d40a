"""The sibling :mod:`sec_sibling` imports."""

from harness.targets.mt32 import factory  # noqa: F401
