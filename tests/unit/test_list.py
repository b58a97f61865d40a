"""``robustray list``: the catalogue as the registry, the families and the targets hold it."""

from __future__ import annotations

import re

import pytest
from click.testing import CliRunner

from harness.catalogue import SECTIONS, families, properties, targets
from harness.cli import main
from harness.families import FAMILIES
from harness.properties import load_catalogue
from harness.targets import BUILTIN_TARGETS


def _list(*args: str):
    return CliRunner().invoke(main, ["list", *args], catch_exceptions=False)


def _entries(text: str) -> dict[str, list[str]]:
    """Entry head word -> its indented lines, below the section's count line."""
    out: dict[str, list[str]] = {}
    head = None
    for line in text.splitlines()[1:]:
        if line and not line.startswith(" "):
            head = line.split()[0]
            out[head] = []
        elif head is not None:
            out[head].append(line.strip())
    return out


def test_properties_list_claim_tolerance_families_and_capabilities():
    res = _list("properties")
    assert res.exit_code == 0, res.output
    registry = load_catalogue()
    assert res.output.startswith(f"properties ({len(registry)}):\n")
    entries = _entries(res.output)
    assert set(entries) == set(registry)
    for pid, prop in registry.items():
        lines = entries[pid]
        assert f"claim: {prop.claim}" in lines, pid
        fams = ", ".join(prop.families) or "- (every case run on the target)"
        assert f"families: {fams}" in lines, pid
        assert f"requires: {', '.join(sorted(prop.requires)) or '-'}" in lines, pid
        (tol,) = [ln for ln in lines if ln.startswith("tolerance: ")]
        if getattr(prop, "tolerances", None) is not None:
            for k, v in prop.tolerances.to_json().items():
                assert f"{k}={v:g}" in tol, pid
        else:
            assert tol.startswith("tolerance: none"), pid
    # One that needs a capability, and how the line reads for a level.
    assert "requires: occluded" in entries["api.occluded_consistent"]
    for pid, prop in registry.items():
        grouped = [line for line in entries[pid] if line.startswith("case group: ")]
        assert len(grouped) == (prop.case_group is not None), pid
    assert any(line.startswith("case group: arena ") for line in entries["arena.reuse"])
    assert re.search(r"^spawn\.self_hit_rate  \(intersector, measured only\)$", res.output, re.M)


def test_families_list_parameters_and_description():
    res = _list("families")
    assert res.exit_code == 0, res.output
    entries = _entries(res.output)
    assert set(entries) == set(FAMILIES)
    for name, fam in FAMILIES.items():
        assert fam.description in entries[name]
        for p in fam.parameters.values():
            assert p.describe() in entries[name], (name, p.name)


def test_targets_list_builtin_names_factories_and_what_they_are():
    res = _list("targets")
    assert res.exit_code == 0, res.output
    for t in targets():
        assert re.search(rf"^{re.escape(t.name)} +{re.escape(t.factory)}$", res.output, re.M)
        assert t.description and t.description in res.output
    assert [t.name for t in targets()] == list(BUILTIN_TARGETS)
    assert "Moller-Trumbore" in next(t for t in targets() if t.name == "mt32").description


def test_no_argument_lists_every_section_and_a_bad_one_exits_1():
    res = _list()
    assert res.exit_code == 0
    heads = [ln for ln in res.output.splitlines() if re.match(r"^\w+ \(\d+\):$", ln)]
    assert [h.split()[0] for h in heads] == list(SECTIONS)
    bad = CliRunner().invoke(main, ["list", "widgets"])
    assert bad.exit_code == 1 and "widgets" in bad.output


def test_the_listing_and_the_report_describe_properties_alike():
    from harness.results import describe_properties

    assert describe_properties() == properties()
    assert [f.name for f in families()] == sorted(FAMILIES)


@pytest.mark.parametrize("what", ["nope", ""])
def test_catalogue_text_names_the_bad_section(what):
    from harness.catalogue import catalogue_text
    from robustray.errors import InvalidArgument

    with pytest.raises(InvalidArgument, match="what="):
        catalogue_text(what)
