"""The shapes the runner consumes: case batches, family sources and targets.

Case families (``harness.families``) implement :class:`Batch`; the runner never looks inside a
batch except through this protocol, and the generic shrinker works on its JSON form.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

from robustray.precision import Precision

__all__ = ["Batch", "FamilySource", "Generator"]


@runtime_checkable
class Batch(Protocol):
    """A batch of cases of one family.

    ``n_cases`` flat cases (``s * R + r`` for S scenes of R rays); ``take(indices)`` returns a
    batch of exactly those cases, in that order (narrowing and shrinking use one-case
    batches); ``to_json()`` gives a JSON-safe dict with exact floats (``float.hex()`` strings
    or JSON numbers that round-trip) that the family's ``from_json`` turns back into an equal
    batch.
    """

    @property
    def n_cases(self) -> int:
        """How many cases the batch holds."""

    def take(self, indices: Sequence[int]) -> Batch:
        """A batch of the cases at ``indices`` (a one-case batch for the shrinker)."""

    def to_json(self) -> dict[str, Any]:
        """The batch as JSON (a counterexample's case)."""


#: gen(family, params, seed, batch_index, n_cases, prec) -> Batch with exactly n_cases cases.
Generator = Callable[[str, Mapping[str, Any], int, int, int, Precision], Batch]


@dataclass(frozen=True)
class FamilySource:
    """Where the batches of one family come from.

    Attributes
    ----------
    name : str
        The family name.
    gen : Generator
        The seeded generator.
    from_json : callable
        ``from_json(dict) -> Batch``, the inverse of ``Batch.to_json``.
    strategy : callable or None
        Optional ``strategy(params, prec) -> SearchStrategy`` of one-case batches.
    """

    name: str
    gen: Generator
    from_json: Callable[[Mapping[str, Any]], Batch]
    strategy: Callable[[Mapping[str, Any], Precision], Any] | None = None
