"""Target contracts and spec parameters: where they are read, how they combine, what they change.

docs/design.md section 6.6: the factory's ``contract`` attribute, the built intersector's,
then ``--contract`` / ``contract=``, later sources overriding earlier ones term by term; an
unknown term or value is an InvalidArgument naming it. Specs ``SPEC?key=value`` bind
parameters to the factory and are canonical in the target's id.
"""

from __future__ import annotations

import dataclasses
import importlib.metadata
import textwrap

import numpy as np
import pytest
from targets_helpers import HERE, one_triangle, rays

from harness.targets import (
    DEFAULT_CONTRACT,
    Contract,
    canonical_spec,
    contract_of,
    load_target,
    split_spec,
)
from robustray.errors import InvalidArgument

TARGETS = HERE / "contract_targets.py"


def spec(name: str) -> str:
    return f"{TARGETS}:{name}"


def test_the_default_contract_is_the_semantics_of_section_5_3():
    assert DEFAULT_CONTRACT == Contract("open", "native", "miss", "float32")
    assert DEFAULT_CONTRACT.describe() == "default" and DEFAULT_CONTRACT.differences() == {}
    assert contract_of(object()) is DEFAULT_CONTRACT


@pytest.mark.parametrize(
    ("terms", "message"),
    [
        ({"t_min": "half-open"}, r"t_min='half-open' must be one of 'open', 'closed'"),
        ({"tnear": "open"}, r"unknown contract term 'tnear'.*terms are t_min, tmax"),
        ({"nonfinite": "raise"}, r"'miss', 'unspecified', 'may_raise'"),
        ("t_min", r"must be KEY=VALUE"),
    ],
)
def test_bad_terms_are_named(terms, message):
    with pytest.raises(InvalidArgument, match=message):
        load_target("mt32", probe=False, contract=terms if isinstance(terms, dict) else [terms])


def test_factory_intersector_and_override_combine_term_by_term(tmp_path):
    path = tmp_path / "declares.py"
    path.write_text(
        textwrap.dedent(
            """
            from harness.targets.mt32 import factory as _mt32

            class _Inner:
                contract = {"tmax": "clipped"}

                def __init__(self, v, f):
                    self.inner = _mt32(v, f)

                def intersect(self, o, d, t):
                    return self.inner.intersect(o, d, t)

            def factory(v, f):
                return _Inner(v, f)

            factory.contract = {"t_min": "closed", "tmax": "none"}
            """
        )
    )
    info = load_target(f"{path}:factory")
    # the intersector's tmax overrides the factory's; t_min stays the factory's
    assert info.contract == Contract(t_min="closed", tmax="clipped")
    info = load_target(f"{path}:factory", contract={"t_min": "open", "precision": "float64"})
    assert info.contract == Contract(t_min="open", tmax="clipped", precision="float64")
    assert info.precision == "float64"  # a declared precision term is the target's precision
    assert info.to_json()["contract"]["tmax"] == "clipped"
    assert load_target(f"{path}:factory", probe=False).contract.tmax == "none"


def test_a_contract_object_declares_every_term(tmp_path):
    path = tmp_path / "obj.py"
    path.write_text(
        "from harness.targets import Contract\n"
        "from harness.targets.mt32 import factory\n"
        "factory.contract = Contract(nonfinite='unspecified')\n"
    )
    assert load_target(f"{path}:factory").contract.nonfinite == "unspecified"


def test_a_bad_declared_contract_is_an_error_naming_its_source(tmp_path):
    path = tmp_path / "bad.py"
    path.write_text(
        "from harness.targets.mt64 import factory as _f\n"
        "def factory(v, f):\n    return _f(v, f)\n"
        "factory.contract = {'t_min': 'sometimes'}\n"
    )
    with pytest.raises(InvalidArgument, match=r"factory's contract attribute.*t_min='sometimes'"):
        load_target(f"{path}:factory")


def test_spec_parameters_parse_as_json_scalars_and_are_canonical():
    base, params = split_spec('vtk:cell_locator?tol=1e-6&mode=fast&n=3&on=true&s="7"&z=null')
    assert base == "vtk:cell_locator"
    assert params == {"tol": 1e-6, "mode": "fast", "n": 3, "on": True, "s": "7", "z": None}
    assert canonical_spec("x.y:f?tol=0.000001&a=b") == "x.y:f?a=b&tol=1e-06"
    assert canonical_spec('m:f?s="7"') == 'm:f?s="7"'  # a string that reads as a number
    assert canonical_spec("mt32") == "mt32"
    for bad in ("mt32?", "mt32?x", "mt32?1x=2", "mt32?a=1&a=2"):
        with pytest.raises(InvalidArgument, match="mt32"):
            split_spec(bad)


def test_parameters_are_bound_and_make_two_targets():
    v, f = one_triangle()
    r = rays([[0.25, 0.25, 1.0]], [[0, 0, -1]], [10])
    plain = load_target(spec("epsilon"))
    strict = load_target(spec("epsilon") + "?t_epsilon=2")
    assert plain.spec != strict.spec and strict.spec.endswith("?t_epsilon=2")
    assert plain.build(v, f).intersect(*r)["prim"].tolist() == [0]
    assert strict.build(v, f).intersect(*r)["prim"].tolist() == [-1]  # t = 1 < 2: rejected
    assert strict.parameters == {"t_epsilon": 2} and strict.label == "epsilon?t_epsilon=2"
    assert str(TARGETS.parent) not in strict.label


def test_an_unknown_parameter_names_the_accepted_ones():
    with pytest.raises(InvalidArgument, match=r"unknown parameter 'tol'.*accepts 't_epsilon'"):
        load_target(spec("epsilon") + "?tol=1", probe=False)
    with pytest.raises(InvalidArgument, match="accepts no parameters"):
        load_target("mt32?tol=1", probe=False)


def test_a_bound_factory_keeps_its_attributes_and_its_batched_path(tmp_path):
    path = tmp_path / "batched.py"
    path.write_text(
        textwrap.dedent(
            """
            import numpy as np
            from harness.targets.mt64 import factory as _mt64

            calls = []

            def factory(v, f, scale=1):
                return _mt64(v, f)

            def _batch(v, f, scale=1):
                calls.append(scale)
                return None  # not a batch intersector: the loader must reject it

            factory.build_batch = _batch
            factory.contract = {"t_min": "closed"}
            factory.name = "scaled"
            factory.version_info = lambda: {"scaledlib": "2.1"}
            """
        )
    )
    from harness.targets import TargetUnusable

    with pytest.raises(TargetUnusable, match="build_batch"):
        load_target(f"{path}:factory?scale=3")  # the probe runs the bound build_batch
    info = load_target(f"{path}:factory?scale=3", probe=False)
    assert info.name == "scaled" and info.contract.t_min == "closed"
    assert info.version["scaledlib"] == "2.1"
    assert info.factory.build_batch.keywords == {"scale": 3}


def test_module_targets_record_their_distribution_version():
    info = load_target("harness.targets.mt64:factory")
    assert info.version["robustray"] == importlib.metadata.version("robustray")
    assert info.label == "mt64"  # the intersector's name attribute


def test_tmax_none_target_gets_infinite_tmax_and_tri_tmax_does_not_apply():
    from harness import families
    from harness.properties import get_property, load_catalogue
    from harness.properties.scenes import SceneRunner
    from robustray.precision import FLOAT32

    load_catalogue()
    info = load_target(spec("no_tmax"))
    assert get_property("tri.tmax").skip_reason(info) == (
        "contract: tmax none (the target takes no tmax)"
    )
    batch = families.gen("random", {}, 1, 0, 50, FLOAT32)
    batch = dataclasses.replace(batch, tmax=np.full_like(batch.tmax, 0.5))
    seen = []
    original = info.factory

    def spy(v, f):
        inner = original(v, f)

        class Spy:
            def intersect(self, o, d, t):
                seen.append(t.copy())
                return inner.intersect(o, d, t)

        return Spy()

    info.factory = spy
    SceneRunner(batch, info).intersect(batch.origins, batch.directions, batch.tmax)
    assert seen and all(np.isposinf(t).all() for t in seen)
