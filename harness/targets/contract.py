"""What a target promises: :class:`Contract` (docs/design.md section 6.6).

A target may declare the conventions it keeps, so that properties judge it by its own
documented semantics and a convention is never reported as a defect. The terms and their
defaults (the semantics of docs/design.md section 5.3)::

    t_min      "open" | "closed"               open: a hit needs exact t > 0; closed: the ray
                                               interval is [0, tmax], a hit at exactly t = 0
                                               is a convention event, t < 0 still fails
    tmax       "native" | "clipped" | "none"   native: the library honours a per-ray tmax;
                                               clipped: the adapter drops hits beyond tmax
                                               itself (judged exactly like native); none: no
                                               per-ray tmax, so tri.tmax does not apply and
                                               the harness passes tmax = +inf everywhere else
    nonfinite  "miss" | "unspecified" | "may_raise"
                                               miss: NaN/inf/zero-direction rays must miss
                                               (ray.nonfinite); unspecified: any answer is
                                               accepted for them; may_raise: raising on them is
                                               allowed too
    precision  "float32" | "float64"           what the intersector computes in

Where it is declared, later sources overriding earlier ones field by field: the factory's
``contract`` attribute, the built intersector's ``contract`` attribute (read on the probe
scene), then the command line or API (``--contract key=value``, ``contract=``). An attribute
may be a mapping of some of the terms or a :class:`Contract`; a term it leaves out keeps the
value of the source before it (in the end the default, or for ``precision`` the target's
``precision`` attribute).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import asdict, dataclass, fields
from typing import Any

from robustray.errors import InvalidArgument, describe

__all__ = [
    "CHOICES",
    "DEFAULT_CONTRACT",
    "Contract",
    "contract_of",
    "declared_terms",
    "parse_contract_options",
]

#: The terms of a contract and their accepted values, the default first.
CHOICES: dict[str, tuple[str, ...]] = {
    "t_min": ("open", "closed"),
    "tmax": ("native", "clipped", "none"),
    "nonfinite": ("miss", "unspecified", "may_raise"),
    "precision": ("float32", "float64"),
}


def _check_term(key: object, value: object, where: str) -> None:
    shown = repr(value) if isinstance(value, str) else describe(value)
    if key not in CHOICES:
        raise InvalidArgument(
            f"{where}: unknown contract term {key!r} (value {shown}); the terms "
            f"are {', '.join(CHOICES)}"
        )
    if value not in CHOICES[key]:
        raise InvalidArgument(
            f"{where}: contract term {key}={shown} must be one of "
            f"{', '.join(repr(c) for c in CHOICES[key])}"
        )


@dataclass(frozen=True)
class Contract:
    """A target's declared conventions (module docs); every term has its default."""

    t_min: str = "open"
    tmax: str = "native"
    nonfinite: str = "miss"
    precision: str = "float32"

    def __post_init__(self) -> None:
        for f in fields(self):
            _check_term(f.name, getattr(self, f.name), "contract")

    @property
    def closed_at_zero(self) -> bool:
        """The ray interval includes t = 0 (a hit there is a convention event)."""
        return self.t_min == "closed"

    @property
    def has_tmax(self) -> bool:
        """The target takes a per-ray tmax (natively or clipped by its adapter)."""
        return self.tmax != "none"

    @property
    def nonfinite_judged(self) -> bool:
        """Non-finite rays must miss (ray.nonfinite applies)."""
        return self.nonfinite == "miss"

    @property
    def may_raise_on_nonfinite(self) -> bool:
        """Whether the target may raise on non-finite input rather than answer."""
        return self.nonfinite == "may_raise"

    def override(self, terms: Mapping[str, Any] | Contract | None, where: str) -> Contract:
        """This contract with the terms of ``terms`` replacing its own (field by field)."""
        if terms is None:
            return self
        return Contract(**{**asdict(self), **_terms(terms, where)})

    def differences(self) -> dict[str, str]:
        """The terms that differ from the default contract (their declared values)."""
        default = asdict(DEFAULT_CONTRACT)
        return {k: v for k, v in asdict(self).items() if v != default[k]}

    def describe(self) -> str:
        """``t_min=closed, tmax=none`` (the terms that differ from the default, precision
        aside), or ``default``."""
        diff = {k: v for k, v in self.differences().items() if k != "precision"}
        return ", ".join(f"{k}={v}" for k, v in diff.items()) or "default"

    def to_json(self) -> dict[str, str]:
        """The contract's terms by name."""
        return asdict(self)

    @classmethod
    def from_json(cls, data: Mapping[str, Any] | None) -> Contract:
        """The contract :meth:`to_json` wrote (the default for None)."""
        return DEFAULT_CONTRACT.override(data, "contract")


#: The contract of a target that declares nothing.
DEFAULT_CONTRACT = Contract()


def _terms(terms: Mapping[str, Any] | Contract, where: str) -> dict[str, str]:
    """``terms`` as a checked dict of contract terms; ``where`` names its source in errors."""
    if isinstance(terms, Contract):
        return asdict(terms)
    if not isinstance(terms, Mapping):
        raise InvalidArgument(
            f"{where}: contract={describe(terms)} must be a mapping of contract terms "
            f"({', '.join(CHOICES)}) or a harness.targets.Contract"
        )
    for key, value in terms.items():
        _check_term(key, value, where)
    return dict(terms)


def declared_terms(obj: object, where: str) -> dict[str, str]:
    """The contract terms ``obj`` declares in its ``contract`` attribute ({} when none)."""
    value = getattr(obj, "contract", None)
    if value is None:
        return {}
    return _terms(value, where)


def parse_contract_options(items: Iterable[str] | Mapping[str, Any] | None) -> dict[str, str]:
    """``("t_min=closed", "tmax=none")`` (``--contract`` values) or a mapping, checked.

    A term given twice keeps its last value, as repeated command-line options do.
    """
    if items is None:
        return {}
    if isinstance(items, Contract | Mapping):
        return _terms(items, "contract")
    if isinstance(items, str):
        items = (items,)
    out: dict[str, str] = {}
    for item in items:
        if not isinstance(item, str) or "=" not in item:
            raise InvalidArgument(
                f"contract={describe(item)} must be KEY=VALUE, e.g. t_min=closed; the terms "
                f"are {', '.join(CHOICES)}"
            )
        key, _, value = item.partition("=")
        _check_term(key.strip(), value.strip(), "contract")
        out[key.strip()] = value.strip()
    return out


def contract_of(target: object) -> Contract:
    """The effective contract of ``target``: a loaded :class:`TargetInfo`'s ``contract``, a
    bare factory's ``contract`` attribute over the default, or the default."""
    value = getattr(target, "contract", None)
    if isinstance(value, Contract):
        return value
    if value is None:
        return DEFAULT_CONTRACT
    return DEFAULT_CONTRACT.override(value, f"target {describe(target)}")
