"""A target file that imports a sibling module while it loads (still allowed)."""

from sec_sibling_helper import factory  # noqa: F401
