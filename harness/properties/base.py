"""The model every property implements: :class:`Property`, and the registry of properties.

A property states one claim (docs/design.md section 5) and checks it on a batch of cases against a
target, returning a :class:`~harness.properties.outcome.BatchOutcome` (what it found, with
:class:`~harness.properties.metric.Metric` measurements). The campaign runner
(:mod:`harness.campaign`) schedules it over seeded batches, merges the outcomes of every batch,
shrinks violations and writes ``summary.json``. The properties the runner reports itself from
what it sees of a target (api.no_crash, api.no_hang, api.no_raise, api.builds,
api.fp_environment) are defined and registered here.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from contextvars import ContextVar
from typing import Any, ClassVar, Literal, NoReturn, TypeVar

from harness.targets import Contract, TargetInfo, contract_of
from robustray.errors import InvalidArgument, describe

from .outcome import BatchOutcome, Judged

__all__ = [
    "MEASURE",
    "REGISTRY",
    "RUNNER_PROPERTIES",
    "Builds",
    "FpEnvironment",
    "NoCrash",
    "NoHang",
    "NoRaise",
    "Property",
    "get_property",
    "register",
    "unregister",
]


#: False while :meth:`Property.violates` runs: checks may then skip their metrics (a Metric
#: costs ~0.1 ms to build, more than judging a one-case batch, and the shrinker asks
#: hundreds to thousands of times per counterexample whether a case still violates).
MEASURE: ContextVar[bool] = ContextVar("robustray_measure", default=True)


class Property:
    """Base class of every property; subclass it and :func:`register` an instance.

    Class attributes
    ----------------
    id : str
        Stable id (docs/design.md section 5), e.g. ``"tri.watertight_edge"``.
    claim : str
        The claim, one sentence.
    families : tuple[str, ...]
        Default case families.
    level : "reference" or "intersector"
        Reference properties check robustray's own routines and apply only to the built-in
        target (:attr:`TargetInfo.builtin`); intersector properties apply to any target.
    requires : frozenset[str]
        Target capabilities the check needs; a target lacking one gets status "skipped" with
        the missing capabilities as the reason.
    metrics : Mapping[str, str]
        Name -> description of each metric the check reports.
    metric_only : bool
        True for properties that measure rather than claim (``spawn.self_hit_rate``): the
        check's ``violations`` count *events* the property measures (e.g. self hits), they are
        reported as counted, no counterexample is shrunk for them and the status is "pass"
        unless the check raised. Their verdict never fails a campaign.
    precisions : tuple[str, ...]
        Working precisions to generate cases in (``"float32"``, ``"float64"``).
    cost : float
        Relative cost of one case (1.0 = a cheap vectorised check). Presets divide their
        per-property case counts by it, so the quick preset stays within its time.
    family_params : Mapping[str, Mapping[str, Any]]
        Parameters passed to each family's generator (default: none).
    case_group : str or None
        Properties that name the same case group draw the same batches in a campaign (each
        batch's seed comes from the group's name instead of the property's id,
        docs/design.md section 7), so that the runner can check them together in one job
        (:meth:`check_group`) when their tasks agree. None (default): the property's own.
    hunt_family : str or None
        The family whose ``from_json`` rebuilds the cases :meth:`hunt_strategy` draws
        (default: the first of :attr:`families`).
    score_description : str or None
        What the per-case score of a violation measures (larger is worse), which the check
        passes to :meth:`BatchOutcome.from_mask`; None for a claim without a magnitude, whose
        violations rank equally (module docs). Every property that can fail states it in its
        own class, even when it is None.

    Methods to implement: :meth:`check` and :meth:`describe_case`; optionally
    :meth:`hunt_strategy` and :meth:`score` for hunting mode.
    """

    id: ClassVar[str]
    claim: ClassVar[str]
    families: ClassVar[tuple[str, ...]]
    level: ClassVar[Literal["reference", "intersector"]]
    requires: ClassVar[frozenset[str]] = frozenset()
    metrics: ClassVar[Mapping[str, str]] = {}
    metric_only: ClassVar[bool] = False
    precisions: ClassVar[tuple[str, ...]] = ("float32",)
    cost: ClassVar[float] = 1.0
    family_params: ClassVar[Mapping[str, Mapping[str, Any]]] = {}
    case_group: ClassVar[str | None] = None
    hunt_family: ClassVar[str | None] = None
    score_description: ClassVar[str | None] = None
    #: Properties the runner reports itself instead of scheduling (api.no_crash, api.no_hang,
    #: api.no_raise, api.builds, api.fp_environment).
    runner_level: ClassVar[bool] = False

    def judge(self, batch: Any, target: Any) -> BatchOutcome:
        """``check(batch, target)`` with :data:`MEASURE` off, so that checks which read it
        skip their metrics; the verdicts and the worst violation's score are computed all
        the same (what the shrinker asks, thousands of times per counterexample)."""
        token = MEASURE.set(False)
        try:
            return self.check(batch, target)
        finally:
            MEASURE.reset(token)

    def violates(self, batch: Any, target: Any) -> bool:
        """``judge(batch, target).violations > 0``."""
        return self.judge(batch, target).violations > 0

    def failure_signature(self, case: Any, target: Any) -> dict[str, Any] | None:
        """How a one-case batch violates the claim, or None when the claim holds on it.

        The *failure signature* is a JSON-safe dict of scalars: the sub-claim that fails
        (which operation and endpoint, which component, which derivation of the ray...), the
        oracle's kind of the case and, for a claim about a ray that must hit, the exact
        crossing certificate (:func:`harness.oracle.crossing`). Two cases with equal
        signatures fail the same way. The shrinker accepts a step only if the smaller case
        has the original's signature, and the stored counterexamples are re-checked against
        theirs (docs/design.md section 7). It is :meth:`judge_signed`'s second half.
        """
        return self.judge_signed(case, target)[1]

    def judge_signed(self, case: Any, target: Any) -> tuple[BatchOutcome, dict[str, Any] | None]:
        """:meth:`judge` of a one-case batch and its :meth:`failure_signature`, from one
        check (the shrinker asks both of every candidate). This default names no sub-claim:
        ``{}`` when the case violates; the catalogue's properties override it."""
        outcome = self.judge(case, target)
        return outcome, ({} if outcome.violations else None)

    def judge_cases(self, batch: Any, target: Any) -> list[Judged]:
        """Each case of ``batch`` judged as :meth:`judge_signed` judges it alone: what the
        shrinker asks of a leaf's candidates, joined into one batch. This default judges the
        cases one by one; the catalogue's properties judge the batch in one check, since
        each of their cases is judged independently of the others."""
        out = []
        for i in range(batch.n_cases):
            outcome, sig = self.judge_signed(batch.take([i]), target)
            worst = outcome.worst
            out.append(Judged(outcome.violations > 0, None if worst is None else worst.score, sig))
        return out

    def applies_to(self, target: TargetInfo) -> bool:
        """Whether the property is about this target (default: by :attr:`level`)."""
        return target.builtin if self.level == "reference" else True

    def contract_reason(self, contract: Contract) -> str | None:
        """Why the property does not apply to a target with this contract (docs/design.md
        section 6.6), e.g. ``"contract: tmax none"``; None when it applies (default)."""
        return None

    def skip_reason(self, target: TargetInfo) -> str | None:
        """Why the property is skipped on ``target``, or None when it runs."""
        if not self.applies_to(target):
            if self.level == "reference":
                return (
                    f"{self.id} checks robustray's own routines; it applies only to the "
                    f"built-in robustray target, not {target.spec!r}"
                )
            return f"{self.id} does not apply to target {target.spec!r}"
        reason = self.contract_reason(contract_of(target))
        if reason is not None:
            return reason
        offered = target.capabilities or frozenset()  # None: not probed, nothing known
        missing = sorted(self.requires - offered)
        if missing:
            return (
                f"target {target.spec!r} lacks capability {', '.join(missing)} "
                f"(it offers: {', '.join(sorted(offered)) or 'nothing extra'})"
            )
        return None

    def check(self, batch: Any, target: Any) -> BatchOutcome:
        """Check the claim on every case of ``batch`` against ``target``."""
        raise NotImplementedError(f"{type(self).__name__} must implement check()")

    @classmethod
    def check_group(cls, props: Sequence[Property], batch: Any, target: Any) -> list[BatchOutcome]:
        """:meth:`check` of each of ``props`` (properties of one :attr:`case_group`, of this
        class or its subclasses) on the one ``batch``, in order. This default checks them one
        after the other; a group whose properties can share the work of a check (a replay,
        a build) overrides it, and must return what the checks one by one would."""
        return [p.check(batch, target) for p in props]

    def describe_case(self, case: Any, target: Any) -> tuple[dict[str, Any], dict[str, Any]]:
        """(oracle answer, target answer) for a one-case batch, JSON-safe, floats as hex."""
        raise NotImplementedError(f"{type(self).__name__} must implement describe_case()")

    def hunt_strategy(self, prec: Any) -> Any:
        """A hypothesis strategy of one-case batches for hunting mode, or None (default)."""
        return None

    def hunt_family_strategy(self, prec: Any) -> Any:
        """The hypothesis strategy of one-case batches of :attr:`hunt_family` (default: the
        first of :attr:`families`) with this property's parameters for it: what a
        :meth:`hunt_strategy` usually returns."""
        from harness.families import FAMILIES

        name = self.hunt_family or self.families[0]
        return FAMILIES[name].strategy(self.family_params.get(name, {}), prec)

    def score(self, case: Any, target: Any) -> float:
        """Hunting score of a one-case batch: larger is worse (e.g. error / bound)."""
        raise NotImplementedError(f"{type(self).__name__} exposes no hunting score")

    def __repr__(self) -> str:
        return f"<Property {self.id}>"


class _RunnerProperty(Property):
    """A property the runner reports from what it sees of a target rather than from a check:
    worker deaths (api.no_crash, api.no_hang), the cases other checks found unanswered
    (api.no_raise, api.builds), the floating-point environment (api.fp_environment)."""

    level = "intersector"
    families = ()
    runner_level = True

    def check(self, batch: Any, target: Any) -> NoReturn:
        raise InvalidArgument(
            f"{self.id} is reported by the campaign runner from what the other checks see; it "
            "has no check() of its own: run any other property on the target to exercise it"
        )

    def describe_case(self, case: Any, target: Any) -> tuple[dict[str, Any], dict[str, Any]]:
        return self.check(case, target)  # raises the same explanation


class NoCrash(_RunnerProperty):
    id = "api.no_crash"
    claim = "The target never kills its process (segfault, abort, exit) on any input."
    metrics = {}


class NoHang(_RunnerProperty):
    id = "api.no_hang"
    claim = "The target answers every batch within the per-batch timeout."
    metrics = {}


class NoRaise(_RunnerProperty):
    """Reported from the rays whose ``intersect``/``occluded`` call raised, in any property's
    check (narrowed to the ray by bisection); those rays count for no other property."""

    id = "api.no_raise"
    claim = "The target's intersect() and occluded() answer every ray without raising."
    metrics = {}


class Builds(_RunnerProperty):
    """Reported from the scenes whose factory call raised, in any property's check, once the
    target built the one-triangle probe; their rays count for no other property."""

    id = "api.builds"
    claim = "The target's factory builds every scene it is given."
    metrics = {}


class FpEnvironment(_RunnerProperty):
    """Reported by the worker from :mod:`harness.targets.fpenv`: the cases answered by a
    target call (build, intersect, occluded) after which the floating-point environment
    differed from the harness's. The harness restores it before judging anything, so the
    other properties' verdicts on those cases stand."""

    id = "api.fp_environment"
    claim = (
        "No call into the target leaves the floating-point environment changed "
        "(flush-to-zero, denormals-are-zero, rounding mode, exception masks)."
    )
    metrics = {}


#: Registered properties by id.
REGISTRY: dict[str, Property] = {}


# A Property instance or subclass: register returns what it is given (a class decorator).
_P = TypeVar("_P", bound="Property | type[Property]")


def register(prop: _P) -> _P:
    """Register a property (an instance, or a class instantiated with no arguments).

    Usable as a class decorator. Ids are unique: registering an id twice is an error.
    """
    inst = prop() if isinstance(prop, type) else prop
    if not isinstance(inst, Property):
        raise InvalidArgument(f"prop={describe(prop)} must be a Property subclass or instance")
    for attr in ("id", "claim", "families", "level"):
        if not hasattr(inst, attr):
            raise InvalidArgument(f"property {type(inst).__name__} must define {attr!r}")
    if inst.level not in ("reference", "intersector"):
        raise InvalidArgument(
            f"{inst.id}: level={inst.level!r} must be 'reference' or 'intersector'"
        )
    if inst.id in REGISTRY:
        raise InvalidArgument(f"property id {inst.id!r} is already registered")
    REGISTRY[inst.id] = inst
    return prop  # the class for a class decorator, else the instance registered


def get_property(prop_id: str) -> Property:
    """The registered property ``prop_id``, or an error listing the known ids."""
    try:
        return REGISTRY[prop_id]
    except KeyError:
        known = ", ".join(sorted(REGISTRY)) or "none registered"
        raise InvalidArgument(f"property={prop_id!r} is not registered; known: {known}") from None


def unregister(prop_ids: Iterable[str]) -> None:
    """Remove properties (for tests that register toy properties)."""
    for pid in prop_ids:
        REGISTRY.pop(pid, None)


#: Properties the runner reports itself (never scheduled as tasks).
RUNNER_PROPERTIES: tuple[Property, ...] = (
    NoCrash(),
    NoHang(),
    NoRaise(),
    Builds(),
    FpEnvironment(),
)
for _p in RUNNER_PROPERTIES:
    register(_p)
