"""Planted bugs the quick preset must find (docs/design.md section 5).

Each planted bug is a campaign plugin in ``planted/`` that replaces one robustray routine on
import (the runner imports plugins in every worker, so the replacement is what the workers
run). A campaign with the quick preset's budget on the property that should notice must fail
with a shrunk counterexample; the same campaign without the plugin must pass.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from harness.campaign import CampaignSpec, run_campaign

PLANTED = Path(__file__).parent / "planted"

# (plugin file, property that must catch it, families or None for the property's defaults)
CASES = [
    ("tri_drop_delta_e.py", "tri.t_bound", None),
    ("offset_wrong_side.py", "offset.correct_side", None),
    ("efloat_mul_no_outward.py", "efloat.enclosure", None),
    ("transform_gamma2.py", "transform.point_error", None),
    # The faithful box test already fails on the lattice box families (pbrt's documented
    # 0 * inf = NaN slab cases), so the factor is tested on the off-lattice family alone,
    # where the unmodified test has no violation.
    ("box_no_enlargement.py", "box.conservative", ("box_graze",)),
    ("tri_no_double_fallback.py", "tri.edge_sign", None),
]


def _run(
    tmp_path: Path,
    props: tuple[str, ...],
    plugins: tuple[str, ...],
    families: tuple[str, ...] | None = None,
) -> dict:
    spec = CampaignSpec(
        properties=props,
        preset="quick",
        workers=1,
        plugins=plugins,
        families=families,
        shrink_time=5.0,
    )
    result = run_campaign(spec, tmp_path, log=lambda msg: None, measure=False)
    return {e["id"]: e for e in result.summary["properties"]} | {"_root": result.root}


@pytest.mark.parametrize(
    ("plugin", "prop", "families"), CASES, ids=[c[0].removesuffix(".py") for c in CASES]
)
def test_planted_bug_is_caught_and_shrunk(tmp_path, plugin, prop, families):
    entries = _run(tmp_path, (prop,), (str(PLANTED / plugin),), families)
    e = entries[prop]
    assert e["status"] == "fail", e
    assert e["violations"] > 0
    assert e["counterexamples"], "a violation must leave a counterexample"
    cx = json.loads((entries["_root"] / e["counterexamples"][0]).read_text())
    assert cx["property"] == prop
    assert cx["still_violates"] is True
    assert cx["shrunk"] is True


def test_unmodified_routines_pass_the_same_budget(tmp_path):
    """The control: the same campaign without the plugin holds. On a property's own families
    that campaign is the quick preset's run of it on robustray (same seed, cases and
    batches; widened time budget), whose rows tests/campaigns/test_quick_preset_cli.py
    requires to pass with no violation: each such property must be one of them. A property
    planted on other families gets its own control run here."""
    from tests.campaigns.test_quick_preset_cli import MUST_HOLD

    assert {p for _, p, fams in CASES if fams is None} <= MUST_HOLD
    for _, p, fams in CASES:
        if fams is not None:
            e = _run(tmp_path / p, (p,), (), fams)[p]
            assert e["status"] == "pass", e
            assert e["violations"] == 0 and e["cases"] > 0
