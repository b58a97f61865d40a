"""A real small campaign, sweep and throughput measurement, shared by the report tests."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from harness.campaign import CampaignSpec, run_campaign
from harness.campaign.registry import import_plugins

PLUGIN = str(Path(__file__).with_name("rt_plugin.py"))
EVIL = "<script>alert(1)</script>"
TARGETS = ("robustray", "mt32", EVIL)


@pytest.fixture(scope="session")
def results(tmp_path_factory) -> Path:
    """A results directory: campaign (quick preset, small case count), throughput, sweep."""
    from harness.campaign.sweep import run_sweep
    from harness.campaign.throughput import record

    import_plugins([PLUGIN])
    root = tmp_path_factory.mktemp("report") / "run"
    spec = CampaignSpec(
        targets=TARGETS,
        properties=("rtest.must_hit",),
        cases=300,
        batch_size=100,
        workers=2,
        plugins=(PLUGIN,),
        preset="quick",
    )
    # The throughput is measured once, by record() below (one timed run per target is enough
    # for the report's speed chart), not also by the campaign.
    run_campaign(spec, root, log=lambda m: None, measure=False)
    record(root, TARGETS, plugins=(PLUGIN,), repeats=1)
    run_sweep(
        "grazing_angle",
        root,
        targets=TARGETS[:2],
        properties=["rtest.must_hit"],
        steps=3,
        cases=100,
        bisect_steps=1,
        workers=2,
        plugins=(PLUGIN,),
        log=lambda m: None,
    )
    return root


@pytest.fixture()
def results_copy(results, tmp_path) -> Path:
    dst = tmp_path / "copy"
    shutil.copytree(results, dst)
    return dst
