"""A target file named like a library that is not installed: its ``import pybullet`` must
fail with ModuleNotFoundError instead of importing this file a second time."""

import pybullet

from harness.targets.mt32 import factory as _mt32


def factory(vertices, faces):
    return _mt32(vertices, faces)


factory.wrapped = pybullet
