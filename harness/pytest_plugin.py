"""pytest plugin: verify an intersector from a test (registered as the ``robustray`` pytest11
entry point, so installing robustray makes it available; pytest's "Writing plugins" documentation).

Two ways to use it (docs/pytest-plugin.md):

- the fixture ``robustray_verify``, a callable::

      def test_my_intersector(robustray_verify):
          robustray_verify("my_pkg.intersect:factory", properties=["tri.interior_hit"])

- the marker, for a test whose body may inspect the result (fixture ``robustray_result``)::

      @pytest.mark.robustray(target="my_pkg.intersect:factory", cases=5000)
      def test_my_intersector(robustray_result):
          assert robustray_result.summary["verdict"] == "pass"

Either runs :func:`harness.verify.verify` (what ``robustray verify`` runs) on the chosen
properties (default: the verify suite, every registered intersector-level property) against
the target and fails the test with a table of the properties that failed and the paths of their
counterexample files, each replayable with ``robustray replay FILE``.

Command-line options: ``--robustray-profile ci|deep`` (see :data:`RUN_PROFILES`),
``--robustray-cases N`` (cases per property, overriding the profile and the marker),
``--robustray-seed N`` (default 0: the same cases on every run), ``--robustray-workers N`` and
``--robustray-out DIR`` (keep the results directories there, for CI artifacts, instead of
the test's ``tmp_path``).

The plugin is loaded in every pytest session of an environment where robustray is installed,
so importing it costs nothing: the harness is imported only when a test uses it, and the
hypothesis profile is changed only when ``--robustray-profile`` is given.
"""

from __future__ import annotations

import re
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import pytest

if TYPE_CHECKING:
    from harness.verify import VerifyResult

__all__ = [
    "DEFAULT_RUN_PROFILE",
    "RUN_PROFILES",
    "RunProfile",
    "Verifier",
    "robustray_result",
    "robustray_verify",
]


@dataclass(frozen=True)
class RunProfile:
    """What ``--robustray-profile`` selects.

    Attributes
    ----------
    preset : str
        Campaign preset (case counts, batch size; :data:`harness.campaign.PRESETS`).
    hypothesis : str
        Hypothesis settings profile loaded for the session
        (:data:`harness.profiles.HYPOTHESIS_PROFILES`), which also governs direct ``@given``
        tests over :mod:`harness.strategies`.
    time_budget : float or None
        Seconds after which no new batch starts; None keeps the preset's.
    hunt : bool
        Also run hypothesis-guided hunting for the worst case.
    """

    preset: str
    hypothesis: str
    time_budget: float | None
    hunt: bool


#: A name here that also names a preset or a hypothesis profile means the same setting there
#: (tests/unit/test_pytest_plugin.py checks it): ``ci`` is the deterministic gate, whose
#: hypothesis settings are the hypothesis profile ``ci`` (derandomized, no database), on the
#: quick preset with no effective time budget (a day), so it runs the same cases on every run
#: and never stops early on a slow machine. ``deep`` is the deep preset (10^6 cases per
#: property) with hunting and the exploratory hypothesis profile ``campaign``.
RUN_PROFILES: dict[str, RunProfile] = {
    "ci": RunProfile(preset="quick", hypothesis="ci", time_budget=86_400.0, hunt=False),
    "deep": RunProfile(preset="deep", hypothesis="campaign", time_budget=None, hunt=True),
}
#: The run profile without ``--robustray-profile``.
DEFAULT_RUN_PROFILE = "ci"

_MARKER_KEYS = (
    "target",
    "properties",
    "cases",
    "families",
    "seed",
    "plugins",
    "contract",
    "tolerate",
    "exclude",
)


def _names(value: Any, name: str) -> tuple[str, ...] | None:
    if value is None:
        return None
    if isinstance(value, str):
        return (value,)
    if not isinstance(value, Iterable) or not all(isinstance(v, str) and v for v in value):
        raise pytest.UsageError(
            f"robustray: {name}={value!r} must be a string or a list of strings"
        )
    return tuple(value)


class Verifier:
    """The ``robustray_verify`` fixture: call it to verify a target; see :meth:`__call__`."""

    def __init__(self, config: pytest.Config, base: Path) -> None:
        self.config = config
        self.base = base
        self._runs = 0
        self.results: list[VerifyResult] = []

    @property
    def profile(self) -> RunProfile:
        """The run profile the ``--robustray-profile`` option selects."""
        return RUN_PROFILES[self.config.getoption("robustray_profile") or DEFAULT_RUN_PROFILE]

    def __call__(
        self,
        target: str,
        properties: str | Sequence[str] | None = None,
        *,
        cases: int | None = None,
        families: str | Sequence[str] | None = None,
        seed: int | None = None,
        plugins: str | Sequence[str] = (),
        check: bool = True,
        contract: Mapping[str, str] | None = None,
        tolerate: Mapping[str, float] | None = None,
        exclude: str | Sequence[str] = (),
    ) -> VerifyResult:
        """Verify ``target``; fail the test (when ``check``) unless every property held.

        Parameters
        ----------
        target : str
            A target spec: built-in name, ``package.module:factory`` or ``file.py:factory``.
        properties : str or sequence of str, optional
            Property ids; default the verify suite (:func:`harness.verify.verify_properties`).
        cases : int, optional
            Cases per property; ``--robustray-cases`` overrides it, and the profile's preset
            applies when neither is given.
        families : str or sequence of str, optional
            Case families for every property; default each property's own.
        seed : int, optional
            Campaign seed; ``--robustray-seed`` (default 0) when not given.
        plugins : str or sequence of str
            Campaign plugins (modules or ``.py`` files registering properties, families,
            targets).
        check : bool
            Call ``pytest.fail`` with :meth:`VerifyResult.report` when the verdict is not a
            pass (default; an inconclusive verdict is not a pass). With False, return the
            result for the test to judge.
        contract : mapping, optional
            Contract terms the target keeps, over what it declares (docs/design.md section
            6.6), e.g. ``{"t_min": "closed"}``.
        tolerate : mapping, optional
            Property id -> the violation rate it may have and still pass.
        exclude : str or sequence of str
            Property ids to leave out.
        """
        from harness.verify import verify
        from robustray.errors import RobustRayError

        if not isinstance(target, str) or not target:
            raise pytest.UsageError(f"robustray: target={target!r} must be a target spec string")
        plugin_names = _names(plugins, "plugins") or ()
        prof = self.profile
        opt_cases = self.config.getoption("robustray_cases")
        opt_seed = self.config.getoption("robustray_seed")
        try:
            self._runs += 1
            result = verify(
                target,
                self.base / f"run{self._runs}",
                properties=_names(properties, "properties"),
                families=_names(families, "families"),
                cases=opt_cases if opt_cases is not None else cases,
                preset=prof.preset,
                max_batch=None,
                time_budget=prof.time_budget,
                hunt=prof.hunt,
                seed=seed if seed is not None else opt_seed,
                workers=self.config.getoption("robustray_workers"),
                plugins=plugin_names,
                log=lambda _msg: None,
                contract=contract,
                tolerate=tolerate,
                exclude=_names(exclude, "exclude") or (),
            )
        except RobustRayError as exc:
            pytest.fail(f"robustray: cannot verify {target!r}: {exc}", pytrace=False)
        self.results.append(result)
        if check and not result.passed:
            pytest.fail(result.report(), pytrace=False)
        return result


def _base_dir(request: pytest.FixtureRequest) -> Path:
    out = request.config.getoption("robustray_out")
    if out is None:
        return request.getfixturevalue("tmp_path")
    slug = re.sub(r"[^A-Za-z0-9._-]+", "_", request.node.nodeid).strip("_")[:120]
    path = Path(out) / slug
    path.mkdir(parents=True, exist_ok=True)
    return path


# -- pytest hooks and fixtures -----------------------------------------------------------------


def pytest_addoption(parser: pytest.Parser) -> None:
    group = parser.getgroup("robustray", "robustray intersector verification")
    group.addoption(
        "--robustray-profile",
        choices=sorted(RUN_PROFILES),
        default=None,
        help="ci: quick deterministic gate (default); deep: 10^6 cases per "
        "property with hunting. Also loads the matching hypothesis profile "
        "(ci, campaign) for @given tests.",
    )
    group.addoption(
        "--robustray-cases",
        type=int,
        default=None,
        metavar="N",
        help="Cases per property (overrides the profile and the marker).",
    )
    group.addoption(
        "--robustray-seed",
        type=int,
        default=0,
        metavar="N",
        help="Campaign seed (default 0: the same cases every run).",
    )
    group.addoption(
        "--robustray-workers",
        type=int,
        default=None,
        metavar="N",
        help="Worker processes per verification [cpu count].",
    )
    group.addoption(
        "--robustray-out",
        default=None,
        metavar="DIR",
        help="Keep results directories under DIR/<test id> instead of tmp_path.",
    )


def pytest_configure(config: pytest.Config) -> None:
    config.addinivalue_line(
        "markers",
        "robustray(target, properties=None, cases=None, families=None, seed=None, "
        "plugins=(), contract=None, tolerate=None, exclude=()): verify an intersector "
        "target with the robustray harness; the test fails with the failing properties and "
        "their counterexample files",
    )
    for opt in ("robustray_cases", "robustray_workers"):
        value = config.getoption(opt)
        if value is not None and value < 1:
            raise pytest.UsageError(f"--{opt.replace('_', '-')}={value} must be at least 1")
    if config.getoption("robustray_seed") < 0:
        raise pytest.UsageError(
            f"--robustray-seed={config.getoption('robustray_seed')} must be non-negative"
        )
    name = config.getoption("robustray_profile")
    if name is not None:
        explicit = config.getoption("--hypothesis-profile", default=None)
        if explicit is not None:
            return  # --hypothesis-profile was given too: the user's explicit choice wins
        from harness import profiles

        profiles.load(RUN_PROFILES[name].hypothesis)


@pytest.fixture
def robustray_verify(request: pytest.FixtureRequest) -> Verifier:
    """A :class:`Verifier`: ``robustray_verify(target, properties=None, cases=None, ...)``."""
    return Verifier(request.config, _base_dir(request))


_RESULT = pytest.StashKey[Any]()


@pytest.fixture(autouse=True)
def _robustray_marker(request: pytest.FixtureRequest) -> None:
    """Run the ``robustray`` marker's verification (a no-op for tests without it).

    The campaign runs here, in setup, so the test body can read ``robustray_result``; a
    failed verdict is raised in the call phase (:func:`pytest_runtest_call`), so it is
    reported as the test's failure rather than as a setup error.
    """
    marker = request.node.get_closest_marker("robustray")
    if marker is None:
        return
    kw = dict(marker.kwargs)
    if marker.args:
        if len(marker.args) > 1 or "target" in kw:
            raise pytest.UsageError(
                f"{request.node.nodeid}: @pytest.mark.robustray takes one target "
                f"(positional or target=...), got args={marker.args!r}"
            )
        kw["target"] = marker.args[0]
    unknown = sorted(set(kw) - set(_MARKER_KEYS))
    if unknown or "target" not in kw:
        raise pytest.UsageError(
            f"{request.node.nodeid}: @pytest.mark.robustray needs target=... and accepts "
            f"{', '.join(_MARKER_KEYS)}; got {sorted(kw)}"
        )
    verifier = Verifier(request.config, _base_dir(request))
    try:
        request.node.stash[_RESULT] = verifier(**kw, check=False)
    except pytest.fail.Exception as exc:  # cannot run at all: report it in the call phase
        request.node.stash[_RESULT] = exc


@pytest.fixture
def robustray_result(request: pytest.FixtureRequest, _robustray_marker: None) -> Any:
    """The :class:`VerifyResult` of this test's ``robustray`` marker.

    The test body runs only when the verification passed (otherwise the call phase fails
    first), so a body that asks for it can check extra conditions on a passing result.
    """
    result = request.node.stash.get(_RESULT, None)
    if result is None:
        raise pytest.UsageError(
            f"{request.node.nodeid}: robustray_result needs @pytest.mark.robustray(target=...)"
        )
    return None if isinstance(result, BaseException) else result


@pytest.hookimpl(wrapper=True)
def pytest_runtest_call(item: pytest.Item) -> Any:
    result = item.stash.get(_RESULT, None)
    if isinstance(result, BaseException):
        raise result
    if result is not None and not result.passed:
        pytest.fail(result.report(), pytrace=False)
    return (yield)
