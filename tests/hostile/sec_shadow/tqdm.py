"""A target file named like the library it wraps: ``import tqdm`` must get the installed
tqdm, not this file (the loader's sibling imports come after installed packages)."""

import tqdm

from harness.targets.mt32 import factory as _mt32


class _Intersector:
    # The name says which tqdm this file imported (the loader reads it on the probe).
    name = f"wraps {tqdm.__file__}"

    def __init__(self, inner):
        self.intersect = inner.intersect


def factory(vertices, faces):
    return _Intersector(_mt32(vertices, faces))
