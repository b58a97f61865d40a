"""Bookkeeping shared by the oracle's result objects: filter statistics."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from contextvars import ContextVar
from dataclasses import dataclass, field
from typing import Any

import numpy as np

__all__ = ["FilterStatsMixin", "collect_results", "filter_failed", "filter_stats"]

_COLLECTED: ContextVar[list[Any] | None] = ContextVar("robustray_oracle_results", default=None)


@contextmanager
def collect_results() -> Iterator[list[Any]]:
    """Within the block, every oracle result made (with filter statistics) is appended to
    the list it yields: how a property reports the filter-failure rate of every oracle
    question its check asked, whichever function asked it."""
    got: list[Any] = []
    token = _COLLECTED.set(got)
    try:
        yield got
    finally:
        _COLLECTED.reset(token)


def filter_failed(results: list[Any]) -> np.ndarray:
    """1 (int64) per finite case of ``results`` that the float filter sent to the exact
    tier, 0 per case it decided, concatenated."""
    parts = [~r.filter_decided[~r.nonfinite] for r in results]
    return np.concatenate(parts).astype(np.int64) if parts else np.zeros(0, dtype=np.int64)


@dataclass(eq=False, kw_only=True)
class FilterStatsMixin:
    """The filter bookkeeping every oracle result carries, and :meth:`stats` over it; a
    result made while :func:`collect_results` is active is registered with it.

    The fields are keyword-only, so a result's own fields come first in its constructor.
    Each result's docstring says what its rows mean for it. ``undecided`` is all False, and
    not a constructor argument: exact arithmetic decides every row the filter leaves
    (docs/design.md section 3.2).
    """

    filter_decided: np.ndarray
    nonfinite: np.ndarray
    forced_exact: bool
    undecided: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        self.undecided = np.zeros(self.filter_decided.shape, dtype=bool)
        got = _COLLECTED.get()
        if got is not None:
            got.append(self)

    def stats(self) -> dict[str, Any]:
        """Counts of cases decided by the filter, by the exact tier, and left undecided.

        ``filter_failure_rate`` is the fraction of finite cases the filter sent to the exact
        tier (None when the call forced every case through the exact tier, or had no finite
        case).
        """
        n = int(self.filter_decided.size)
        nonfinite = int(np.count_nonzero(self.nonfinite))
        by_filter = int(np.count_nonzero(self.filter_decided & ~self.nonfinite))
        undecided = int(np.count_nonzero(self.undecided))
        finite = n - nonfinite
        exact = finite - by_filter - undecided
        rate = None
        if not self.forced_exact and finite:
            rate = (finite - by_filter) / finite
        return {
            "cases": n,
            "nonfinite": nonfinite,
            "filter_decided": by_filter,
            "exact_decided": exact,
            "undecided": undecided,
            "forced_exact": self.forced_exact,
            "filter_failure_rate": rate,
        }


def filter_stats(*results: FilterStatsMixin) -> dict[str, Any]:
    """Merged :meth:`FilterStatsMixin.stats` of several oracle results (of any kind)."""
    total: dict[str, Any] = {
        "cases": 0,
        "nonfinite": 0,
        "filter_decided": 0,
        "exact_decided": 0,
        "undecided": 0,
    }
    forced = False
    for r in results:
        s = r.stats()
        forced |= s["forced_exact"]
        for k in total:
            total[k] += s[k]
    finite = total["cases"] - total["nonfinite"]
    total["forced_exact"] = forced
    total["filter_failure_rate"] = (
        None if forced or not finite else (finite - total["filter_decided"]) / finite
    )
    return total
