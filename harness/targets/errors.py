"""Errors raised about intersector targets.

``TargetUnusable`` is the class the CLI maps to exit code 3 (docs/design.md section 7): the
target does not import, does not build, or does not return the documented shapes, dtypes and
keys. It is defined here, beside the loader and validators that raise it, and
``harness.campaign`` re-exports it (one class, so ``except TargetUnusable`` works wherever it
is caught).

``TargetRaised`` is different in kind: the target loaded and answered before, but raised on a
particular call. That is material for the ``api.no_raise`` property, not a reason to stop.

``SceneRefused`` is the factory raising on one scene. On the one-triangle probe it makes the
target unusable (it is a ``TargetUnusable``); on a scene of a batch, once the probe built, it
is material for the ``api.builds`` property: some libraries refuse tiny or zero-area
triangles at build time.
"""

from __future__ import annotations

from robustray.errors import RobustRayError

__all__ = ["SceneRefused", "TargetRaised", "TargetUnusable"]


class TargetUnusable(RobustRayError):
    """The target does not import, build or return the documented shapes (exit code 3)."""


class TargetRaised(RobustRayError):
    """The target raised (or its C ABI returned an error code) on one call.

    The original exception is chained as ``__cause__``; ``method`` is ``"intersect"`` or
    ``"occluded"`` and ``n_rays`` the size of the batch it failed on.
    """

    def __init__(self, message: str, *, method: str, n_rays: int) -> None:
        super().__init__(message)
        self.method = method
        self.n_rays = n_rays


class SceneRefused(TargetUnusable):
    """The factory (or the batched ``build_batch``) raised on the scene it was given; the
    original exception is chained as ``__cause__``."""
