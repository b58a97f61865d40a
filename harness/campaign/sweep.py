"""Stability sweeps: a property's violation rate as one family parameter moves.

A sweep fixes one readable parameter of a family to a value (both ends of its range set to
it), runs every (target, property, precision) curve on ``cases`` cases at each value of a
log-spaced grid, then locates the *onset* of each curve by bisection: walking from the grid's
first value (``--from``, the benign end by default), the onset is bracketed by the last value
with no violation and the first with one, and the bracket is halved (geometrically)
``bisect_steps`` times. A violation rate need not be monotone in the parameter; the onset is
defined by that walk, and every evaluated point is stored, so a reader sees any
non-monotonicity.

Batches are the runner's: each point is cut into ``batch``-sized jobs run by
:class:`~harness.campaign.pool.Pool` workers through the worker's ``op_batch`` (the same
check, the same isolation; a worker death or an overrun is recorded on the point and counts
as failing it). Batch ``k`` of every point of a curve uses
``batch_seed(seed, property, "sweep.<param>", precision, k)``, the same for every target, so
at one value all targets are checked on identical cases (the family hashes its parameters
into its generator's seed, so different values draw independent cases).

Parameters that can be swept (:data:`SWEEP_PARAMS`):

=============  ===========  ==============================  ==============
param          family       family parameters set to v      default range
=============  ===========  ==============================  ==============
grazing_angle  grazing      theta_min = theta_max = v       1e-1 .. 1e-12
distance       far          far_min = far_max = v           1 .. 1e8
size           tiny         relative_min = relative_max = v 1 .. 1e-6
=============  ===========  ==============================  ==============

The result is stored as ``sweep.json`` in the output directory, one entry per parameter (a
later sweep of the same parameter replaces it), format :data:`FORMAT_VERSION`.
"""

from __future__ import annotations

import datetime
import json
import math
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from harness.properties import REGISTRY, BatchOutcome, get_property
from harness.results import sweep_point_answered

from .environment import environment
from .errors import CampaignError
from .jsonio import atomic_write_json
from .pool import Event, Pool
from .registry import import_plugins
from .spec import batch_seed, max_workers

__all__ = [
    "FORMAT_VERSION",
    "SWEEP_PARAMS",
    "SweepParam",
    "curve_onset",
    "default_properties",
    "run_sweep",
]

FORMAT_VERSION = 1


@dataclass(frozen=True)
class SweepParam:
    """A sweepable parameter: which family, which of its parameters, the default range."""

    name: str
    family: str
    keys: tuple[str, str]
    start: float
    stop: float
    label: str


SWEEP_PARAMS: dict[str, SweepParam] = {
    p.name: p
    for p in (
        SweepParam(
            "grazing_angle",
            "grazing",
            ("theta_min", "theta_max"),
            1e-1,
            1e-12,
            "angle between the ray and the surface (rad)",
        ),
        SweepParam(
            "distance",
            "far",
            ("far_min", "far_max"),
            1.0,
            1e8,
            "distance of the scene from the origin",
        ),
        SweepParam(
            "size",
            "tiny",
            ("relative_min", "relative_max"),
            1.0,
            1e-6,
            "triangle size relative to its distance from the origin",
        ),
    )
}


def _check(cond: bool, msg: str) -> None:
    if not cond:
        raise CampaignError(msg)


def default_properties(param: str) -> list[str]:
    """Non-reference properties whose default families include the swept family."""
    fam = SWEEP_PARAMS[param].family
    return sorted(
        pid
        for pid, p in REGISTRY.items()
        if not p.runner_level and p.level == "intersector" and fam in p.families
    )


def _grid(start: float, stop: float, steps: int) -> list[float]:
    if steps == 1:
        return [start]
    a, b = math.log10(start), math.log10(stop)
    return [float(f"{10 ** (a + (b - a) * i / (steps - 1)):.6g}") for i in range(steps)]


class _Runner:
    """Runs points (lists of batch jobs) on a pool and folds the answers per point."""

    def __init__(self, pool: Pool, timeout: float, batch: int) -> None:
        self.pool, self.timeout, self.batch = pool, timeout, batch

    def run(self, points: list[dict[str, Any]]) -> None:
        """Evaluate every point in place (adds cases, violations, undecided, errors)."""
        pending: dict[tuple[int, int], dict[str, Any]] = {}
        for i, pt in enumerate(points):
            pt.update(cases=0, violations=0, undecided=0, errors=[], crashed=0, elapsed=0.0)
            n = pt["n_cases"]
            for k in range(math.ceil(n / self.batch)):
                job = {
                    "op": "batch",
                    "property": pt["property"],
                    "target": pt["target"],
                    "family": pt["family"],
                    "params": pt["params"],
                    "precision": pt["precision"],
                    "batch": k,
                    "seed": batch_seed(
                        pt["seed"], pt["property"], f"sweep.{pt['param']}", pt["precision"], k
                    ),
                    "n_cases": min(self.batch, n - k * self.batch),
                }
                pending[(i, k)] = job
                self.pool.submit((i, k), job, self.timeout)
        while pending:
            for ev in self.pool.wait(1.0):
                self._fold(points[ev.job_id[0]], pending.pop(ev.job_id), ev)

    def _fold(self, pt: dict[str, Any], job: dict[str, Any], ev: Event) -> None:
        if ev.kind == "ok":
            o = BatchOutcome.from_json(ev.reply["result"]["outcome"])
            pt["cases"] += o.cases
            pt["violations"] += o.violations
            pt["undecided"] += o.undecided
            pt["elapsed"] += ev.reply["result"]["elapsed"]
            if o.errors:
                pt["errors"].append(o.errors.strip().splitlines()[0])
        elif ev.kind == "error":
            pt["errors"].append(ev.reply.get("error", "the worker reported an error"))
        else:
            what = (
                "did not answer within the batch timeout"
                if ev.kind == "timeout"
                else f"died (exit code {ev.exitcode})"
            )
            pt["crashed"] += job["n_cases"]
            pt["errors"].append(f"the worker {what} on batch {job['batch']}")


def _fails(pt: dict[str, Any]) -> bool:
    return pt["violations"] > 0 or pt["crashed"] > 0


def curve_onset(points: list[dict[str, Any]]) -> dict[str, Any]:
    """The bracket of the first failure, walking the evaluated points from the start.

    A point that errored or checked no case gives no reading and is passed over; how many
    of the curve's points did so is ``unanswered``, so that an onset read across such points
    (or "none" over a curve that mostly errored) is shown with them, never as clean.
    """
    unanswered = sum(1 for pt in points if not sweep_point_answered(pt))
    prev = None
    for pt in points:
        if _fails(pt):
            kind = "at_start" if prev is None else "bracket"
            last = None if prev is None else prev["value"]
            return {
                "kind": kind,
                "last_pass": last,
                "first_fail": pt["value"],
                "unanswered": unanswered,
            }
        if sweep_point_answered(pt):
            prev = pt
    last = prev["value"] if prev else None
    return {"kind": "none", "last_pass": last, "first_fail": None, "unanswered": unanswered}


def run_sweep(
    param: str,
    out: str | Path,
    *,
    targets: Sequence[str] = ("robustray",),
    properties: Sequence[str] | None = None,
    start: float | None = None,
    stop: float | None = None,
    steps: int = 8,
    cases: int = 2_000,
    bisect_steps: int = 4,
    seed: int = 0,
    workers: int | None = None,
    batch_size: int = 5_000,
    batch_timeout: float = 120.0,
    plugins: Sequence[str] = (),
    log: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """Sweep ``param`` and store the curves and onsets in ``out/sweep.json``; see module docs.

    Returns the stored entry for ``param``.
    """
    if log is None:

        def log(msg: str) -> None:
            print(f"robustray: {msg}", file=sys.stderr, flush=True)

    _check(
        param in SWEEP_PARAMS, f"param={param!r} must be one of {', '.join(sorted(SWEEP_PARAMS))}"
    )
    sp = SWEEP_PARAMS[param]
    start = sp.start if start is None else float(start)
    stop = sp.stop if stop is None else float(stop)
    _check(
        start > 0 and stop > 0 and math.isfinite(start) and math.isfinite(stop),
        f"--from {start!r} and --to {stop!r} must be positive finite numbers (log scale)",
    )
    _check(start != stop, f"--from and --to are both {start!r}: a sweep needs a range")
    for name, v in (("steps", steps), ("cases", cases), ("batch_size", batch_size)):
        _check(
            isinstance(v, int) and not isinstance(v, bool) and v >= 1,
            f"{name}={v!r} must be a positive int",
        )
    _check(
        isinstance(bisect_steps, int) and bisect_steps >= 0,
        f"bisect_steps={bisect_steps!r} must be a non-negative int",
    )
    _check(bool(targets), "targets=() is empty; name at least one target")

    import_plugins(plugins)
    from harness.families import FAMILIES

    fam = FAMILIES[sp.family]
    for key in sp.keys:
        p = fam.parameters[key]
        for v in (start, stop):
            _check(
                p.lo <= v <= p.hi,
                f"{param}={v!r} is outside the {sp.family} family's range for {key} "
                f"[{p.lo:g}, {p.hi:g}]",
            )
    props = list(properties) if properties else default_properties(param)
    _check(
        bool(props),
        f"no registered intersector property runs on the {sp.family!r} family by default; "
        "name one with --property",
    )
    for pid in props:
        prop = get_property(pid)
        _check(not prop.runner_level, f"{pid} is reported by the runner; it cannot be swept")

    grid = _grid(start, stop, steps)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    began = time.monotonic()
    stamp = datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds")

    def point(t: str, pid: str, prec: str, v: float, how: str) -> dict[str, Any]:
        params = {**REGISTRY[pid].family_params.get(sp.family, {}), sp.keys[0]: v, sp.keys[1]: v}
        return {
            "target": t,
            "property": pid,
            "precision": prec,
            "value": v,
            "how": how,
            "family": sp.family,
            "params": params,
            "param": param,
            "seed": seed,
            "n_cases": cases,
        }

    curves = {
        (t, pid, prec): [point(t, pid, prec, v, "grid") for v in grid]
        for t in targets
        for pid in props
        for prec in get_property(pid).precisions
    }
    # The campaign's cap on local workers (harness.campaign.spec.max_workers).
    pool = Pool(min(workers or 1, max_workers()), list(plugins), out / "workers")
    runner = _Runner(pool, batch_timeout, min(batch_size, cases))
    try:
        log(f"sweep {param}: {len(curves)} curve(s) x {len(grid)} values x {cases} cases")
        runner.run([pt for pts in curves.values() for pt in pts])
        for step in range(bisect_steps):
            mids = []
            for pts in curves.values():
                o = curve_onset(pts)
                if o["kind"] == "bracket":
                    mid = float(f"{math.sqrt(o['last_pass'] * o['first_fail']):.6g}")
                    if mid not in (o["last_pass"], o["first_fail"]):
                        first = pts[0]
                        mids.append(
                            (
                                pts,
                                point(
                                    first["target"],
                                    first["property"],
                                    first["precision"],
                                    mid,
                                    "bisection",
                                ),
                            )
                        )
            if not mids:
                break
            log(f"sweep {param}: bisection step {step + 1}, {len(mids)} point(s)")
            runner.run([m for _, m in mids])
            for pts, m in mids:
                pts.append(m)
                # Keep the walk order: from the start of the range to its end.
                pts.sort(
                    key=lambda p: (
                        (math.log(p["value"]) - math.log(start))
                        / (math.log(stop) - math.log(start))
                    )
                )
    finally:
        pool.close()

    entry = {
        "param": param,
        "label": sp.label,
        "family": sp.family,
        "keys": list(sp.keys),
        "from": start,
        "to": stop,
        "steps": steps,
        "cases_per_point": cases,
        "bisect_steps": bisect_steps,
        "seed": seed,
        "targets": list(targets),
        "properties": props,
        "plugins": list(plugins),
        "started_at": stamp,
        "wall_seconds": round(time.monotonic() - began, 3),
        "curves": [
            {
                "target": t,
                "property": pid,
                "precision": prec,
                "points": [
                    {
                        k: p[k]
                        for k in (
                            "value",
                            "how",
                            "cases",
                            "violations",
                            "undecided",
                            "crashed",
                            "errors",
                            "elapsed",
                        )
                    }
                    for p in pts
                ],
                "onset": curve_onset(pts),
            }
            for (t, pid, prec), pts in curves.items()
        ],
    }
    path = out / "sweep.json"
    data = (
        json.loads(path.read_text(encoding="utf-8"))
        if path.exists()
        else {"format_version": FORMAT_VERSION, "sweeps": {}}
    )
    data["sweeps"][param] = entry
    data["environment"] = environment()
    atomic_write_json(path, data)
    return entry
