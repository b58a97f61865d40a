"""Check rate of every property: cases per CPU second of ``check()``, in process, per precision.

Usage: python bench/properties.py [--cases 5000] [--runs 3] [--target robustray]
       [--property P ...] [--json FILE] [--judge] [--default-malloc]

For each property that applies to the target and each of its precisions, one batch of
``--cases`` cases of each of its default families (with the property's family parameters,
seed 0) is generated once, then ``check(batch, target)`` is timed on every batch, round by
round, ``--runs`` times; the figure is the cases of all the families over the median of the
rounds' summed CPU time (``time.process_time``: the machine is shared, and CPU time depends
far less on the other users than wall time). Family generation is not timed
(bench/families.py times it). With ``--judge`` the timed call is ``judge`` instead: the
check with its metrics off, as the shrinker asks it (the filter-failure column then shows
only the metrics a check still reports that way).

Intersector-level properties call the target: its share (its factory and its ``intersect`` /
``occluded`` calls, timed through a wrapper around the factory) is measured separately and
the rate excluding it is printed beside the total. ``arena.*`` cases are sequences of
allocation requests, so their rate is also given in requests per second; so is that of
``blocked.*``, whose requests are the element offsets, reads and writes each case asks of
its BlockedArray (``requests_per_element`` per element: 1 for ``blocked.indexing``, 3 for
``blocked.roundtrip``).

The properties of one case group (``arena.*``, ``blocked.*``) are also timed together, as
a campaign checks them (one ``check_group`` per batch, one replay of each case for the whole
group), on the same batches, beside the sum of their times alone.

The filter-failure column is the largest mean of the property's ``oracle.filter_failed``
metrics where it reports any (the ray/triangle classification's, and each question's own,
``oracle.filter_failed.<question>``): the fraction of those oracle questions the float filter
sent to the exact tier. The ``uptime`` load averages are printed before and after.

The checks run with the malloc settings of every campaign worker (:mod:`harness.allocator`);
``--default-malloc`` leaves glibc's own, to measure what those settings are worth.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import statistics
import time
from typing import Any

import numpy as np

from harness.allocator import keep_freed_memory
from harness.bench import load_average
from harness.families import gen
from harness.properties import load_catalogue
from harness.targets import load_target
from robustray.precision import FLOAT32, FLOAT64

_PRECISIONS = {"float32": FLOAT32, "float64": FLOAT64}
_TIMED = ("intersect", "occluded")


class _Clock:
    """CPU seconds spent inside the target (accumulated across calls)."""

    def __init__(self) -> None:
        self.seconds = 0.0

    def timed(self, fn):
        def call(*args, **kwargs):
            t0 = time.process_time()
            try:
                return fn(*args, **kwargs)
            finally:
                self.seconds += time.process_time() - t0

        return call


class _TimedIntersector:
    """An intersector whose ``intersect`` and ``occluded`` calls are timed."""

    def __init__(self, raw: Any, clock: _Clock) -> None:
        self._raw, self._clock = raw, clock

    def __getattr__(self, name: str) -> Any:
        attr = getattr(self._raw, name)
        return self._clock.timed(attr) if name in _TIMED and callable(attr) else attr


def timed_target(info: Any, clock: _Clock) -> Any:
    """A copy of the loaded TargetInfo whose factory (and build_batch) time the target."""
    raw_factory = info.factory

    def factory(vertices, faces):
        return _TimedIntersector(clock.timed(raw_factory)(vertices, faces), clock)

    batch = getattr(raw_factory, "build_batch", None)
    if callable(batch):
        factory.build_batch = lambda v, f: _TimedIntersector(clock.timed(batch)(v, f), clock)
    for attr in ("name", "precision", "version_info"):
        if hasattr(raw_factory, attr):
            setattr(factory, attr, getattr(raw_factory, attr))
    return dataclasses.replace(info, factory=factory)


@dataclasses.dataclass
class Row:
    prop: str
    precision: str
    level: str
    cases: int
    seconds: float  # median CPU seconds of check() over the families
    target_seconds: float  # the target's share of them (median over the rounds)
    requests: int  # allocation requests (arena.*), element requests (blocked.*), else 0
    filter_failed: float | None

    @property
    def rate(self) -> float:
        return self.cases / self.seconds if self.seconds else float("inf")

    @property
    def rate_excluding_target(self) -> float:
        own = self.seconds - self.target_seconds
        return self.cases / own if own > 0 else float("inf")


def _requests(prop: Any, batch: Any) -> int:
    """The requests ``prop`` makes of robustray's memory classes on ``batch``: one per
    allocation of an ``arena_sequences`` case, ``requests_per_element`` per element of a
    ``blocked_arrays`` case; 0 for other properties."""
    arrays = getattr(batch, "arrays", None)
    if arrays is None:
        return 0
    if "bytes" in arrays and "reset" in arrays:
        return int(arrays["bytes"].size)
    per_element = getattr(prop, "requests_per_element", 0)
    if per_element and "u_res" in arrays and "v_res" in arrays:
        elements = arrays["u_res"].astype(np.int64) * arrays["v_res"].astype(np.int64)
        return per_element * int(elements.sum())
    return 0


#: The prefix of every filter-failure metric a property reports.
_FILTER_KEY = "oracle.filter_failed"


def _filter_failed(outcomes: list) -> float | None:
    """The largest over the property's ``oracle.filter_failed*`` metrics (the ray/triangle
    classification's and each question's own) of its mean over the outcomes."""
    means = []
    for key in sorted({k for o in outcomes for k in o.metrics if k.startswith(_FILTER_KEY)}):
        ms = [o.metrics[key] for o in outcomes if key in o.metrics]
        count = sum(m.count for m in ms)
        if count:
            means.append(float(sum(m.sum for m in ms) / count))
    return max(means, default=None)


def bench_property(prop, info, cases: int, runs: int, *, judge: bool = False) -> list[Row]:
    """The property's rows; ``judge``: time :meth:`~harness.properties.Property.judge` (the
    check with its metrics off, what the shrinker asks) instead of ``check``."""
    check = prop.judge if judge else prop.check
    rows = []
    for pname in prop.precisions:
        prec = _PRECISIONS[pname]
        batches = [
            gen(fam, dict(prop.family_params.get(fam, {})), 0, 0, cases, prec)
            for fam in prop.families
        ]
        clock = _Clock()
        target = timed_target(info, clock)
        totals, target_totals, outcomes = [], [], []
        for _ in range(runs):
            spent = 0.0
            clock.seconds = 0.0
            outcomes = []
            for b in batches:
                t0 = time.process_time()
                outcomes.append(check(b, target))
                spent += time.process_time() - t0
            totals.append(spent)
            target_totals.append(clock.seconds)
        rows.append(
            Row(
                prop=prop.id,
                precision=pname,
                level=prop.level,
                cases=sum(b.n_cases for b in batches),
                seconds=statistics.median(totals),
                target_seconds=statistics.median(target_totals) if prop.level != "reference" else 0,
                requests=sum(_requests(prop, b) for b in batches),
                filter_failed=_filter_failed(outcomes),
            )
        )
    return rows


@dataclasses.dataclass
class GroupRow:
    group: str
    members: list[str]
    precision: str
    cases: int
    seconds: float  # CPU seconds of check_group over the batches (median over the rounds)
    alone: float  # the members' own medians, summed
    requests: int  # the requests the group's check makes (0 where its members count none)


def bench_group(props: list, rows: list[Row], info, cases: int, runs: int) -> list[GroupRow]:
    """``check_group`` of ``props`` (one case group, each already timed alone in ``rows``)
    on the batches :func:`bench_property` times them on."""
    out = []
    group = type(props[0])
    for pname in props[0].precisions:
        prec = _PRECISIONS[pname]
        fams = props[0].families
        batches = [gen(f, dict(props[0].family_params.get(f, {})), 0, 0, cases, prec) for f in fams]
        target = timed_target(info, _Clock())
        totals = []
        for _ in range(runs):
            t0 = time.process_time()
            for b in batches:
                group.check_group(props, b, target)
            totals.append(time.process_time() - t0)
        own = [r for r in rows if r.precision == pname and r.prop in {p.id for p in props}]
        alone = sum(r.seconds for r in own)
        out.append(
            GroupRow(
                group=props[0].case_group,
                members=[p.id for p in props],
                precision=pname,
                cases=sum(b.n_cases for b in batches),
                seconds=statistics.median(totals),
                alone=alone,
                requests=_group_requests(props, own),
            )
        )
    return out


def _group_requests(props: list, own: list[Row]) -> int:
    """The requests of a case group checked together: each ``blocked.*`` member asks its own
    of the one BlockedArray built per case (their sum), while the ``arena.*`` members share
    one replay of each sequence (its requests, which each member counts)."""
    if all(getattr(p, "requests_per_element", 0) for p in props):
        return sum(r.requests for r in own)
    return max((r.requests for r in own), default=0)


def _table(head: str, lines: list[str]) -> str:
    return "\n".join([head, "-" * len(head), *lines])


def format_groups(rows: list[GroupRow]) -> str:
    head = (
        f"{'case group':12s} {'prec':7s} {'cases':>6s} {'together s':>10s} {'alone s':>8s} "
        f"{'ratio':>6s} {'cases/s':>9s} {'requests/s':>11s}  members"
    )
    return _table(
        head,
        [
            f"{g.group:12s} {g.precision:7s} {g.cases:6d} {g.seconds:10.3f} {g.alone:8.3f} "
            f"{g.alone / g.seconds:6.2f} {g.cases / g.seconds:9,.0f} "
            + (f"{g.requests / g.seconds:11,.0f}" if g.requests else " " * 11)
            + f"  {', '.join(g.members)}"
            for g in rows
        ],
    )


def _row_line(r: Row) -> str:
    inter = r.level == "intersector"
    return (
        f"{r.prop:32s} {r.precision:7s} {r.cases:6d} {r.seconds:7.3f} {r.rate:10,.0f} "
        + (f"{r.target_seconds:8.3f} {r.rate_excluding_target:12,.0f} " if inter else " " * 22)
        + (f"{r.requests / r.seconds:11,.0f} " if r.requests else " " * 12)
        + ("" if r.filter_failed is None else f"{r.filter_failed:11.2e}")
    )


def format_rows(rows: list[Row]) -> str:
    head = (
        f"{'property':32s} {'prec':7s} {'cases':>6s} {'cpu s':>7s} {'cases/s':>10s} "
        f"{'target s':>8s} {'excl. target':>12s} {'requests/s':>11s} {'filter fail':>11s}"
    )
    return _table(head, [_row_line(r) for r in rows])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--cases", type=int, default=5000, help="cases per family batch")
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--target", default="robustray")
    ap.add_argument("--property", action="append", default=None, dest="properties")
    ap.add_argument("--json", default=None, help="also write the rows as JSON here")
    ap.add_argument(
        "--judge",
        action="store_true",
        help="time Property.judge (the check without its metrics) instead of check",
    )
    ap.add_argument(
        "--default-malloc",
        action="store_true",
        help="keep glibc's malloc settings instead of a campaign worker's (harness.allocator)",
    )
    args = ap.parse_args()
    if not args.default_malloc:
        keep_freed_memory()
    registry = load_catalogue()
    info = load_target(args.target)
    ids = args.properties or [
        pid
        for pid, p in registry.items()
        if not p.runner_level and p.skip_reason(info) is None and p.families
    ]
    print(f"load before: {load_average()}", flush=True)
    rows: list[Row] = []
    for pid in ids:
        new = bench_property(registry[pid], info, args.cases, args.runs, judge=args.judge)
        rows.extend(new)
        for line in format_rows(new).splitlines()[2:]:
            print(line, flush=True)
    print()
    print(
        f"target {args.target}, {args.cases} cases per family batch, medians of {args.runs} "
        "rounds of CPU time"
    )
    print(format_rows(rows))
    groups: dict[str, list] = {}
    for pid in ids:
        if registry[pid].case_group is not None:
            groups.setdefault(registry[pid].case_group, []).append(registry[pid])
    group_rows = [
        g
        for members in groups.values()
        if len(members) > 1
        for g in bench_group(members, rows, info, args.cases, args.runs)
    ]
    if group_rows:
        print()
        print("case groups checked together (check_group) against the sum of their checks alone")
        print(format_groups(group_rows))
    print(f"load after: {load_average()}")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(
                {
                    "rows": [dataclasses.asdict(r) for r in rows],
                    "groups": [dataclasses.asdict(g) for g in group_rows],
                },
                fh,
                indent=1,
            )


if __name__ == "__main__":
    main()
