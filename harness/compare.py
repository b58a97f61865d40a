"""What changed between two results directories (``robustray compare OLD_DIR NEW_DIR``).

Rows are (property, target) pairs of the two ``summary.json`` files. For each it reports the
status change, the violation counts, the counterexample files that appeared or disappeared,
the change of every metric's maximum and mean (exact: the stored ``max_hex`` and exact sum,
so a change below display precision is still reported) and, when ``results.jsonl`` records
batch times, the throughput (cases per second of check time; a figure for reading only,
never a verdict, since speed is judged by bench/ runs).

Regression rule (exit code 2): a row whose new status is ``fail`` or ``error`` while its old
status was not (it passed, was skipped, or did not exist), or a row failing in both runs with
more violations: a higher count at the same number of cases, or a higher violation rate
(:attr:`harness.results.PropertyRow.rate`, compared exactly as fractions) when the case counts
differ. Everything else exits 0; unreadable directories exit 1.

:func:`format_table` is the comparison as text; :func:`reports.compare.comparison_html` draws
the same cells as a page.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from fractions import Fraction
from pathlib import Path
from typing import Any, ClassVar

from harness.exitcodes import OK, VIOLATIONS
from harness.results import PropertyRow, Summary, distinct_labels, read_records, read_summary
from harness.tables import text_table

__all__ = [
    "HEAD",
    "METRIC_HEAD",
    "Comparison",
    "MetricChange",
    "RowChange",
    "RunData",
    "compare_runs",
    "format_table",
    "load_run",
]

#: Column heads of the row table (text and HTML).
HEAD = ("property", "target", "old", "new", "old viol.", "new viol.", "change", "note")
#: Column heads of the metric-change table (text and HTML).
METRIC_HEAD = ("property", "target", "metric", "old max", "new max", "old mean", "new mean")


@dataclass
class RunData:
    """One results directory: its summary, rows by (property, target), throughput."""

    root: Path
    summary: Summary
    rows: dict[tuple[str, str], PropertyRow]
    #: (property, target) -> (cases, seconds) summed over the stored batch records.
    timing: dict[tuple[str, str], tuple[int, float]]


def load_run(root: str | Path) -> RunData:
    """Read ``summary.json`` (and ``results.jsonl`` if present) of a results directory.

    Raises :class:`harness.results.ResultsError` when either cannot be read.
    """
    root = Path(root)
    summary = read_summary(root)
    timing: dict[tuple[str, str], tuple[int, float]] = {}
    for rec in read_records(root):
        if rec.kind != "batch" or rec.elapsed is None:
            continue
        key = (rec.property, rec.target)
        cases, secs = timing.get(key, (0, 0.0))
        timing[key] = (cases + rec.n_cases, secs + rec.elapsed)
    return RunData(root, summary, {r.key: r for r in summary.rows}, timing)


def _fmt(x: float | Fraction | None) -> str:
    if x is None:
        return "-"
    # repr of a float is the shortest text that reads back to it: two different values never
    # print alike. A Fraction mean is shown by its correctly rounded float.
    return repr(float(x))


def _fmt_rate(x: float | None) -> str:
    return "-" if x is None else f"{x:.4g}"


@dataclass
class MetricChange:
    """One metric's maximum and exact mean in the old and the new run."""

    name: str
    old_max: float | None
    new_max: float | None
    old_mean: Fraction | None
    new_mean: Fraction | None

    @property
    def changed(self) -> bool:
        """Whether the metric's max or mean moved."""
        return self.old_max != self.new_max or self.old_mean != self.new_mean

    def means(self) -> tuple[str, str]:
        """The two means as text; equal texts of different means say so."""
        sa, sb = _fmt(self.old_mean), _fmt(self.new_mean)
        if self.old_mean != self.new_mean and sa == sb:
            sb += " (differs below float64 precision)"
        return sa, sb


@dataclass
class RowChange:
    """What changed for one (property, target)."""

    prop: str
    target: str
    old: PropertyRow | None
    new: PropertyRow | None
    kind: str = "unchanged"  # regression | fixed | changed | added | removed | unchanged
    notes: list[str] = field(default_factory=list)
    new_counterexamples: list[str] = field(default_factory=list)
    gone_counterexamples: list[str] = field(default_factory=list)
    metrics: list[MetricChange] = field(default_factory=list)
    throughput: tuple[float | None, float | None] = (None, None)
    label: str = ""  # the target as shown: its name with its parameters, never a file path

    @property
    def shown(self) -> str:
        """The target as a table shows it: its label, else its spec."""
        return self.label or self.target

    @property
    def old_status(self) -> str:
        """The old run's status, ``-`` where the row is new."""
        return "-" if self.old is None else self.old.status

    @property
    def new_status(self) -> str:
        """The new run's status, ``-`` where the row is gone."""
        return "-" if self.new is None else self.new.status

    def cells(self) -> tuple[str, ...]:
        """The row's cells under :data:`HEAD`."""

        def counts(r: PropertyRow | None) -> str:
            return "-" if r is None else f"{r.violations}/{r.cases}"

        return (
            self.prop,
            self.shown,
            self.old_status,
            self.new_status,
            counts(self.old),
            counts(self.new),
            self.kind,
            "; ".join(self.notes),
        )

    def metric_cells(self) -> list[tuple[str, ...]]:
        """One row of cells under :data:`METRIC_HEAD` per changed metric."""
        return [
            (self.prop, self.shown, m.name, _fmt(m.old_max), _fmt(m.new_max), *m.means())
            for m in self.metrics
        ]

    def throughput_cells(self) -> tuple[str, ...] | None:
        """(property, target, old, new, new/old) cases per second; None when neither run
        recorded batch times."""
        a, b = self.throughput
        if a is None and b is None:
            return None
        ratio = f"x{b / a:.3g}" if a and b else "-"
        return (self.prop, self.shown, _fmt_rate(a), _fmt_rate(b), ratio)


@dataclass
class Comparison:
    """The row changes between two runs, in the old run's row order (new rows last)."""

    old: RunData
    new: RunData
    rows: list[RowChange]
    head: ClassVar[tuple[str, ...]] = HEAD
    metric_head: ClassVar[tuple[str, ...]] = METRIC_HEAD

    @property
    def regressions(self) -> list[RowChange]:
        """The rows whose verdict got worse."""
        return [r for r in self.rows if r.kind == "regression"]

    @property
    def exit_code(self) -> int:
        """VIOLATIONS when anything regressed, else OK."""
        return VIOLATIONS if self.regressions else OK

    def verdict(self) -> str:
        """One line: how many regressions."""
        n = len(self.regressions)
        return f"{n} regression(s)" if n else "no regression"


def _metric_values(data: dict[str, Any] | None) -> tuple[float | None, Fraction | None]:
    if data is None:
        return None, None
    from harness.properties import Metric

    m = Metric.from_json(data)
    mean = m.sum / m.finite_count if m.finite_count else None
    return m.max, mean


def _more_violations(old: PropertyRow, new: PropertyRow) -> bool:
    if old.cases == new.cases:
        return new.violations > old.violations
    return (new.rate or Fraction(0)) > (old.rate or Fraction(0))


def _files(row: PropertyRow) -> set[str]:
    """A row's counterexample files: the first ones and the worst."""
    worst = row.worst.counterexample if row.worst is not None else None
    return set(row.counterexamples) | ({worst} if worst else set())


def _throughput(run: RunData, key: tuple[str, str]) -> float | None:
    cases, secs = run.timing.get(key, (0, 0.0))
    return cases / secs if cases and secs > 0 else None


def _classify(ch: RowChange, o: PropertyRow | None, n: PropertyRow) -> None:
    old_failing = o is not None and o.failing
    if n.failing and not old_failing:
        ch.kind = "regression"
        ch.notes.append(
            f"{'new row ' if o is None else ''}now {n.status}"
            + (f" ({n.violations} violations)" if n.violations else "")
        )
    elif o is not None and old_failing and n.failing and _more_violations(o, n):
        ch.kind = "regression"
        ch.notes.append(f"more violations: {o.violations}/{o.cases} -> {n.violations}/{n.cases}")
    elif o is not None and old_failing and not n.failing:
        ch.kind = "fixed"
        ch.notes.append(f"was {o.status} ({o.violations} violations), now {n.status}")
    elif o is None:
        ch.kind = "added"
        ch.notes.append("only in the new run")
    elif o.status != n.status:
        ch.kind = "changed"
        ch.notes.append(f"status {o.status} -> {n.status}")
    elif (o.violations, o.cases) != (n.violations, n.cases):
        ch.kind = "changed"


def compare_runs(old: RunData, new: RunData) -> Comparison:
    """Compare two loaded runs row by row (see the module docs for the regression rule)."""
    keys = list(old.rows) + [k for k in new.rows if k not in old.rows]
    # Targets are told apart by id (the canonical spec: two parameterisations of one
    # adapter are two targets) and shown by label, made distinct over both runs.
    labels = distinct_labels({**old.summary.labels(), **new.summary.labels()})
    out = []
    for key in keys:
        o, n = old.rows.get(key), new.rows.get(key)
        ch = RowChange(key[0], key[1], o, n, label=labels.get(key[1], key[1]))
        ch.throughput = (_throughput(old, key), _throughput(new, key))
        if n is None:
            ch.kind = "removed"
            ch.notes.append("only in the old run")
            out.append(ch)
            continue
        old_cx = _files(o) if o else set()
        ch.new_counterexamples = sorted(_files(n) - old_cx)
        ch.gone_counterexamples = sorted(old_cx - _files(n))
        _classify(ch, o, n)
        old_metrics = o.metrics if o else {}
        for name in sorted(set(old_metrics) | set(n.metrics)):
            old_max, old_mean = _metric_values(old_metrics.get(name))
            new_max, new_mean = _metric_values(n.metrics.get(name))
            mc = MetricChange(name, old_max, new_max, old_mean, new_mean)
            if mc.changed:
                ch.metrics.append(mc)
        if ch.kind == "unchanged" and (
            ch.metrics or ch.new_counterexamples or ch.gone_counterexamples
        ):
            ch.kind = "changed"
        out.append(ch)
    return Comparison(old, new, out)


def format_table(cmp: Comparison) -> str:
    """The comparison as plain text: the rows, then metric, counterexample, speed changes."""
    lines = [f"robustray compare: {cmp.old.root} -> {cmp.new.root}", ""]
    lines.append(text_table([HEAD, *(r.cells() for r in cmp.rows)], {4, 5}))
    metric_rows = [c for r in cmp.rows for c in r.metric_cells()]
    if metric_rows:
        lines += ["", "metric changes (exact values compared):"]
        lines.append(text_table([METRIC_HEAD, *metric_rows]))
    cx = [f"  + {cmp.new.root / p}" for r in cmp.rows for p in r.new_counterexamples]
    cx += [f"  - {cmp.old.root / p}" for r in cmp.rows for p in r.gone_counterexamples]
    if cx:
        lines += ["", "counterexamples (+ new in NEW_DIR, - only in OLD_DIR):", *cx]
    speed = [c for r in cmp.rows if (c := r.throughput_cells()) is not None]
    if speed:
        lines += [
            "",
            "throughput (check time per batch, from results.jsonl; for reading "
            "only, speed is measured by bench/):",
        ]
        head = ("property", "target", "old cases/s", "new cases/s", "new/old")
        lines.append(text_table([head, *speed], {2, 3, 4}))
    fixed = sum(r.kind == "fixed" for r in cmp.rows)
    changed = sum(r.kind != "unchanged" for r in cmp.rows)
    lines += [
        "",
        f"{len(cmp.regressions)} regression(s), {fixed} fixed, "
        f"{changed} changed row(s) of {len(cmp.rows)}",
    ]
    return "\n".join(lines)
