"""What a campaign runs: :class:`CampaignSpec`, the presets, the batch plan and batch seeds.

Presets
-------
Case counts are per property and are divided by the property's :attr:`~Property.cost`
(rounded, at least one batch's worth is never forced: at least 1 case):

========  ===========  ==========  ===========  =============  =============
preset    cases/prop   batch size  time budget  shrink budget  hunt examples
========  ===========  ==========  ===========  =============  =============
quick     2,000        500         50 s         5 s            100
standard  100,000      5,000       none         60 s           1,000
deep      1,000,000    20,000      none         120 s          10,000
========  ===========  ==========  ===========  =============  =============

A preset names a campaign size only; the pytest plugin's run profiles and the hypothesis
settings profiles are other tables (:mod:`harness.profiles` says how their names relate).

``quick`` is sized to finish within 30 s on two idle cores with every applicable property on
the built-in robustray target: a few worker-seconds of checks, 5 s of shrinking, and
start-up, throughput measurement and report of a few seconds each; it takes about 12 s
(docs/benchmarks.md). The 50 s budget stops scheduling new batches on a loaded machine or if
the catalogue grows past that (the summary then says ``"complete": false``).

The shrink budget bounds the whole shrink phase, all counterexamples on all workers together
(:meth:`CampaignSpec.shrink_phase_budget`): each shrink job gets its share of what is left when
it starts, so the phase ends near the budget however many tasks fail, and a shrink stopped by
its share stores the simplest failing case it reached (docs/design.md section 7.1). Without it
the quick preset's shrinking (37 jobs of up to ``shrink_time`` = 10 s each) took longer than
its checks.

Batch seeds
-----------
Batch ``k`` of the task (property, target, family, precision) uses the seed
``sha256("robustray-batch", seed, stream, family, precision, k)`` (first 8 bytes, 63 bits),
the stream being the property's id, or its case group's name
(:func:`~.planning.seed_stream`, docs/design.md section 7.1): stable across processes and
machines (never Python's ``hash()``), independent of the number of workers, and the *same
for every target*, so targets are compared on identical cases (docs/architecture.md,
"Properties and the runner").
"""

from __future__ import annotations

import hashlib
import math
import os
from dataclasses import asdict, dataclass
from typing import Any

from harness.targets import canonical_spec
from harness.targets.contract import parse_contract_options
from robustray.errors import InvalidArgument, describe

__all__ = [
    "MAX_WORKERS_PER_CPU",
    "PRESETS",
    "CampaignSpec",
    "Preset",
    "batch_key",
    "batch_seed",
    "cpu_count",
    "key_digest",
    "max_workers",
]

#: Local worker processes per CPU at most. Checks are CPU-bound: past a few per core more
#: workers only share the cores, each holding its own interpreter, numpy and targets
#: (about 30 MB), so ``--workers 1000`` on 2 cores would start hundreds for nothing.
MAX_WORKERS_PER_CPU = 4


def cpu_count() -> int:
    """CPUs this process may run on (its affinity mask where the OS has one)."""
    try:
        return len(os.sched_getaffinity(0)) or 1
    except (AttributeError, OSError):
        return os.cpu_count() or 1


def max_workers() -> int:
    """The cap on local worker processes: :data:`MAX_WORKERS_PER_CPU` per CPU."""
    return MAX_WORKERS_PER_CPU * cpu_count()


@dataclass(frozen=True)
class Preset:
    """Defaults a preset gives to the spec fields left as None."""

    cases: int
    batch_size: int
    time_budget: float | None
    shrink_budget: float
    hunt_examples: int


#: The presets by name (the table above).
PRESETS: dict[str, Preset] = {
    "quick": Preset(
        cases=2_000, batch_size=500, time_budget=50.0, shrink_budget=5.0, hunt_examples=100
    ),
    "standard": Preset(
        cases=100_000, batch_size=5_000, time_budget=None, shrink_budget=60.0, hunt_examples=1_000
    ),
    "deep": Preset(
        cases=1_000_000,
        batch_size=20_000,
        time_budget=None,
        shrink_budget=120.0,
        hunt_examples=10_000,
    ),
}


# Spec fields that do not change which cases run or what they count; a resumed campaign may
# change them freely.
_RUNTIME = ("workers", "time_budget", "batch_timeout", "shrink_time", "shrink_budget")


def _positive_int(value: object, name: str, *, allow_none: bool = True) -> None:
    if value is None and allow_none:
        return
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise InvalidArgument(f"{name}={describe(value)} must be a positive int")


def _positive_float(value: object, name: str, *, allow_none: bool = True) -> None:
    if value is None and allow_none:
        return
    # inf is refused too: campaign.json stores the spec as strict JSON, which has no inf, and
    # "no limit" is spelled by leaving the option out (where the option allows that).
    if (
        isinstance(value, bool)
        or not isinstance(value, (int, float))
        or not (value > 0 and math.isfinite(value))
    ):
        raise InvalidArgument(
            f"{name}={describe(value)} must be a positive, finite number of seconds"
        )


def _names(value: object, name: str, *, allow_none: bool) -> tuple[str, ...] | None:
    if value is None and allow_none:
        return None
    if isinstance(value, str) or not all(isinstance(v, str) and v for v in value):
        raise InvalidArgument(
            f"{name}={describe(value)} must be a sequence of non-empty strings, e.g. ('a', 'b')"
        )
    return tuple(value)


@dataclass(frozen=True)
class CampaignSpec:
    """A campaign: which properties, on which targets and families, how many cases.

    Attributes
    ----------
    targets : tuple[str, ...]
        Target specs (docs/design.md section 6); default the built-in ``"robustray"``. Each
        is kept as its canonical spec, the target's id (parameters sorted,
        :func:`harness.targets.canonical_spec`).
    properties : tuple[str, ...] or None
        Property ids; None runs every registered property (runner-level ones are reported,
        not scheduled).
    exclude : tuple[str, ...]
        Property ids left out of ``properties`` (or of every registered property).
    contract : dict of str or None
        Contract terms that override what every target declares (``--contract``;
        docs/design.md section 6.6), e.g. ``{"t_min": "closed"}``.
    families : tuple[str, ...] or None
        Families for every property; None uses each property's defaults.
    cases : int or None
        Cases per property (before dividing by cost); None uses the preset's.
    seed : int
        Campaign seed (batch seeds derive from it, see module docs).
    workers : int or None
        Worker processes; None is the CPU count. At most :func:`max_workers` run
        (:attr:`n_workers`); the runner says so when it caps the request.
    time_budget : float or None
        Seconds after which no new batch is scheduled in this run; None uses the preset's.
    batch_size : int or None
        Cases per batch; None uses the preset's.
    preset : "quick", "standard" or "deep"
    hunt : bool
        Also run hypothesis-guided hunting for properties that expose a score.
    plugins : tuple[str, ...]
        Modules or ``.py`` files imported in the runner and every worker before anything else;
        they register extra properties, families and targets.
    batch_timeout : float
        Seconds a worker may spend on one batch before it is killed and the batch recorded as
        an ``api.no_hang`` failure (default 120 s: far above the seconds a standard batch
        takes, short enough that a hang costs little).
    shrink_time : float
        Seconds the shrinker may spend on one counterexample at most (default 10 s).
    shrink_budget : float or None
        Wall seconds of the whole shrink phase, shared by every counterexample on every
        worker (:meth:`shrink_phase_budget`); None uses the preset's.
    counterexamples_per_task : int
        Violating batches per (property, target, family, precision) whose first violation is
        shrunk and stored (default 1).
    max_crash_rays : int
        Crashing or hanging rays isolated per batch before the rest of it is recorded as
        unresolved (default 3).
    """

    targets: tuple[str, ...] = ("robustray",)
    properties: tuple[str, ...] | None = None
    families: tuple[str, ...] | None = None
    cases: int | None = None
    seed: int = 0
    workers: int | None = None
    time_budget: float | None = None
    batch_size: int | None = None
    preset: str = "quick"
    hunt: bool = False
    plugins: tuple[str, ...] = ()
    batch_timeout: float = 120.0
    shrink_time: float = 10.0
    counterexamples_per_task: int = 1
    max_crash_rays: int = 3
    exclude: tuple[str, ...] = ()
    contract: dict[str, str] | None = None
    shrink_budget: float | None = None

    def __post_init__(self) -> None:
        targets = _names(self.targets, "targets", allow_none=False)
        object.__setattr__(self, "targets", tuple(canonical_spec(t) for t in targets))
        if not self.targets:
            raise InvalidArgument("targets=() is empty; name at least one target")
        if len(set(self.targets)) != len(self.targets):
            raise InvalidArgument(
                f"targets={list(self.targets)!r} names a target twice (ids are canonical specs)"
            )
        object.__setattr__(self, "exclude", _names(self.exclude, "exclude", allow_none=False))
        terms = parse_contract_options(self.contract)
        object.__setattr__(self, "contract", terms or None)
        object.__setattr__(
            self, "properties", _names(self.properties, "properties", allow_none=True)
        )
        object.__setattr__(self, "families", _names(self.families, "families", allow_none=True))
        object.__setattr__(self, "plugins", _names(self.plugins, "plugins", allow_none=False))
        _positive_int(self.cases, "cases")
        _positive_int(self.workers, "workers")
        _positive_int(self.batch_size, "batch_size")
        _positive_int(self.counterexamples_per_task, "counterexamples_per_task", allow_none=False)
        _positive_int(self.max_crash_rays, "max_crash_rays", allow_none=False)
        _positive_float(self.time_budget, "time_budget")
        _positive_float(self.batch_timeout, "batch_timeout", allow_none=False)
        _positive_float(self.shrink_time, "shrink_time", allow_none=False)
        _positive_float(self.shrink_budget, "shrink_budget")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise InvalidArgument(f"seed={describe(self.seed)} must be a non-negative int")
        if self.preset not in PRESETS:
            raise InvalidArgument(
                f"preset={self.preset!r} must be one of {', '.join(sorted(PRESETS))}"
            )
        if not isinstance(self.hunt, bool):
            raise InvalidArgument(f"hunt={describe(self.hunt)} must be a bool")

    @property
    def preset_values(self) -> Preset:
        """The :class:`Preset` this spec names."""
        return PRESETS[self.preset]

    @property
    def n_workers(self) -> int:
        """Worker processes to run: ``workers`` (default the CPU count), capped at
        :func:`max_workers`."""
        return min(self.workers or cpu_count(), max_workers())

    @property
    def budget(self) -> float | None:
        """The time budget in seconds: as given, else the preset's (None: unlimited)."""
        if self.time_budget is not None:
            return self.time_budget
        return PRESETS[self.preset].time_budget

    @property
    def shrink_phase_budget(self) -> float:
        """Wall seconds of the shrink phase: ``shrink_budget``, else the preset's."""
        if self.shrink_budget is not None:
            return self.shrink_budget
        return PRESETS[self.preset].shrink_budget

    @property
    def cases_per_property(self) -> int:
        """Cases per (property, target): as given, else the preset's."""
        return self.cases or PRESETS[self.preset].cases

    def cases_for(self, cost: float) -> int:
        """Cases for a property of relative cost ``cost``."""
        if self.cases is not None:
            return self.cases
        return max(1, round(PRESETS[self.preset].cases / max(cost, 1e-9)))

    def batch_size_for(self, n_cases: int) -> int:
        """The batch size for a task of ``n_cases`` cases (never more than the task)."""
        return min(n_cases, self.batch_size or PRESETS[self.preset].batch_size)

    def to_json(self) -> dict[str, Any]:
        """The spec as spec.json stores it (tuples as lists)."""
        data = asdict(self)
        for k in ("targets", "properties", "families", "plugins", "exclude"):
            if data[k] is not None:
                data[k] = list(data[k])
        # Absent when unused, so campaign.json of a campaign without them reads as before.
        for k in ("exclude", "contract", "shrink_budget"):
            if not data[k]:
                del data[k]
        return data

    def identity(self) -> dict[str, Any]:
        """The fields that decide which batches exist and what they contain."""
        data = self.to_json()
        for k in _RUNTIME:
            data.pop(k, None)  # shrink_budget is absent when unset
        return data

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> CampaignSpec:
        """The spec :meth:`to_json` wrote."""
        kw = dict(data)
        for k in ("targets", "properties", "families", "plugins", "exclude"):
            if kw.get(k) is not None:
                kw[k] = tuple(kw[k])
        return cls(**kw)


def _digest(*parts: object) -> bytes:
    h = hashlib.sha256()
    for p in parts:
        h.update(str(p).encode())
        h.update(b"\0")  # separator: ("ab", "c") and ("a", "bc") hash differently
    return h.digest()


def batch_seed(seed: int, stream: str, family: str, precision: str, k: int) -> int:
    """The seed of batch ``k`` of a task whose property draws from ``stream`` (same for
    every target; see module docs)."""
    return int.from_bytes(_digest("robustray-batch", seed, stream, family, precision, k)[:8]) >> 1


def batch_key(prop: str, target: str, family: str, precision: str, k: int) -> str:
    """The key a finished batch is stored under in results.jsonl."""
    return f"{prop}|{target}|{family}|{precision}|{k}"


def key_digest(key: str) -> str:
    """A short file-name-safe digest of a key."""
    return _digest(key).hex()[:16]
