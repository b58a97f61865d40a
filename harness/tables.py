"""Plain-text tables: the one formatter of every table the command line prints."""

from __future__ import annotations

from collections.abc import Collection, Sequence
from decimal import ROUND_CEILING, Decimal

__all__ = ["score_text", "text_table"]


def score_text(x: float) -> str:
    """A score with three significant digits, rounded toward +infinity, so that a score above
    a threshold never reads as the threshold (1.0001 reads "1.01", never "1")."""
    if x == 0:
        return "0"
    if x != x or x in (float("inf"), float("-inf")):
        return repr(x)
    d = Decimal(x)  # exact
    r = d.quantize(Decimal(1).scaleb(d.adjusted() - 2), rounding=ROUND_CEILING)
    return f"{r:.2e}" if abs(r) >= 10**6 or abs(r) < Decimal("1e-3") else f"{r.normalize():f}"


def text_table(
    rows: Sequence[Sequence[str]], right: Collection[int] = (), *, free_last: bool = False
) -> str:
    """``rows[0]`` is the header, with a rule of dashes under it.

    Columns are two spaces apart and left-aligned, except the column indices in ``right``;
    trailing blanks are cut. With ``free_last`` the last column is neither padded nor ruled:
    it holds free text (a path, a reason) that would otherwise widen every line.
    """
    n = len(rows[0])
    padded = n - 1 if free_last else n
    widths = [max(len(r[i]) for r in rows) for i in range(padded)]
    lines = []
    for r in rows:
        cells = [
            c.rjust(w) if i in right else c.ljust(w)
            for i, (c, w) in enumerate(zip(r[:padded], widths, strict=True))
        ]
        lines.append("  ".join([*cells, *r[padded:]]).rstrip())
    lines.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(lines)
