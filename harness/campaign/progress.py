"""Progress of a campaign: a tqdm bar on a terminal, plain periodic lines otherwise."""

from __future__ import annotations

import sys
import time
from typing import TextIO

__all__ = ["PLAIN_INTERVAL", "Progress"]

#: Seconds between plain progress lines when stderr is not a terminal.
PLAIN_INTERVAL = 10.0


class Progress:
    """Counts finished units (batches) and violations found."""

    def __init__(self, total: int, done: int, unit: str, stream: TextIO | None = None) -> None:
        self.total, self.done, self.unit = total, done, unit
        self.violations = 0
        self.stream = stream or sys.stderr
        self.start = self.last = time.monotonic()
        self.bar = None
        if self.stream.isatty():
            from tqdm import tqdm

            self.bar = tqdm(
                total=total, initial=done, unit=unit, file=self.stream, dynamic_ncols=True
            )

    def update(self, violations: int) -> None:
        """Count one finished batch and its violations."""
        self.done += 1
        self.violations += violations
        if self.bar is not None:
            self.bar.update(1)
            self.bar.set_postfix(violations=self.violations, refresh=False)
        else:
            self.tick()

    def tick(self) -> None:
        """Print a plain progress line if PLAIN_INTERVAL seconds have passed (no terminal)."""
        now = time.monotonic()
        if self.bar is None and now - self.last >= PLAIN_INTERVAL:
            self.last = now
            self._line()

    def _line(self) -> None:
        elapsed = time.monotonic() - self.start
        print(
            f"robustray: {self.done}/{self.total} {self.unit}, {self.violations} violations, "
            f"{elapsed:.0f} s",
            file=self.stream,
            flush=True,
        )

    def close(self) -> None:
        """Close the bar, or print the last plain line."""
        if self.bar is not None:
            self.bar.close()
        else:
            self._line()
