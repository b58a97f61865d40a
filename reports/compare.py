"""``robustray compare --html``: a comparison of two results directories as a page.

The comparison is computed by :func:`harness.compare.compare_runs`; this module draws the
cells that it gives (its ``head`` and ``metric_head``, and each row's ``cells()``,
``metric_cells()`` and ``throughput_cells()``: the same ones the text table prints) and
imports nothing of the harness. The page is small and self-contained: inline CSS, no
scripts, every string escaped.
"""

from __future__ import annotations

import html
from typing import Any

__all__ = ["comparison_html"]

_CSS = """body{font-family:system-ui,sans-serif;margin:2em;color:#222}
table{border-collapse:collapse;margin:1em 0}th,td{border:1px solid #ccc;padding:.25em .6em;
text-align:left;font-variant-numeric:tabular-nums}th{background:#f3f3f3}
tr.regression td{background:#fde2e2}tr.fixed td{background:#e2f5e2}
tr.changed td,tr.added td,tr.removed td{background:#fff8dc}code{font-size:90%}"""


def _table(head: tuple[str, ...], body: list[tuple[str, tuple[str, ...]]]) -> str:
    e = html.escape
    th = "".join(f"<th>{e(h)}</th>" for h in head)
    trs = "".join(
        f'<tr class="{e(cls)}">' + "".join(f"<td>{e(c)}</td>" for c in cells) + "</tr>"
        for cls, cells in body
    )
    return f"<table><thead><tr>{th}</tr></thead><tbody>{trs}</tbody></table>"


def comparison_html(cmp: Any) -> str:
    """The page of ``cmp``, a :class:`harness.compare.Comparison`."""
    e = html.escape
    main = [(r.kind, r.cells()) for r in cmp.rows]
    metrics = [("", cells) for r in cmp.rows for cells in r.metric_cells()]
    cx = [
        (r.kind, (r.prop, r.shown, sign, p))
        for r in cmp.rows
        for sign, paths in (("+", r.new_counterexamples), ("-", r.gone_counterexamples))
        for p in paths
    ]
    speed = [("", c) for r in cmp.rows if (c := r.throughput_cells()) is not None]
    verdict = cmp.verdict()
    parts = [
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8">',
        f"<title>robustray compare: {e(verdict)}</title><style>{_CSS}</style></head><body>",
        f"<h1>robustray compare: {e(verdict)}</h1>",
        f"<p>old: <code>{e(str(cmp.old.root))}</code><br>new: "
        f"<code>{e(str(cmp.new.root))}</code></p>",
        _table(cmp.head, main),
    ]
    if metrics:
        parts += ["<h2>Metric changes</h2>", _table(cmp.metric_head, metrics)]
    if cx:
        parts += [
            "<h2>Counterexamples</h2><p>+ new in the new run, - only in the old run</p>",
            _table(("property", "target", "", "file"), cx),
        ]
    if speed:
        parts += [
            "<h2>Throughput</h2><p>cases per second of check time, from results.jsonl "
            "(for reading only)</p>",
            _table(("property", "target", "old", "new", "new/old"), speed),
        ]
    parts.append("</body></html>")
    return "\n".join(parts) + "\n"
