"""The Dask executor on a real dask.distributed LocalCluster (two worker processes, loopback).

Checked: the same campaign through the local pool and through Dask gives identical
summary.json and identical batch records (every field but the measured ``elapsed``); a
third-party target given as a relative ``file.py:attr`` spec loads on the workers; a target
that segfaults is isolated and narrowed exactly as on the local pool; killing a Dask worker
mid-campaign loses nothing and counts nothing twice; a missing ``distributed`` gives a clear
error naming the extra.
"""

from __future__ import annotations

import json
import os
import signal
import sys
import threading
import time
from pathlib import Path

import pytest
from click.testing import CliRunner
from verify_helpers import PLUGIN, PROP, write_target

from harness.campaign import CampaignSpec, run_campaign
from harness.campaign.errors import CampaignError

distributed = pytest.importorskip(
    "distributed", reason='dask.distributed is not installed (pip install "robustray[dask]")'
)

from harness.campaign.dask_executor import dask_executor  # noqa: E402  (after the skip)

TOYS = str(Path(__file__).with_name("campaign") / "toys.py")


def _spec(**fields) -> CampaignSpec:
    """The campaigns of these tests: two workers (the cluster's two) and a time budget of
    600 s, ``fields`` added."""
    return CampaignSpec(workers=2, time_budget=600.0, **fields)


def _toy_spec(prop: str, cases: int, batch_size: int) -> CampaignSpec:
    """:func:`_spec` of one toy property on toy:ok."""
    return _spec(
        targets=("toy:ok",), properties=(prop,), plugins=(TOYS,), cases=cases, batch_size=batch_size
    )


@pytest.fixture(scope="module")
def client():
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0"
    ) as cluster:
        with distributed.Client(cluster) as c:
            yield c


def _records(root: Path) -> dict[str, dict]:
    out = {}
    for line in (root / "results.jsonl").read_text().splitlines():
        rec = json.loads(line)
        assert rec["key"] not in out, f"batch {rec['key']} recorded twice"
        rec.pop("elapsed", None)
        out[rec["key"]] = rec
    return out


def _same(a: Path, b: Path) -> None:
    assert json.loads((a / "summary.json").read_text()) == json.loads(
        (b / "summary.json").read_text()
    )
    assert _records(a) == _records(b)
    names = sorted(p.name for p in (a / "counterexamples").glob("*.json"))
    assert names == sorted(p.name for p in (b / "counterexamples").glob("*.json"))


# About 30 s; the default run keeps the CLI test of the Dask executor.
@pytest.mark.slow
def test_identical_to_the_local_pool_with_crashes_and_a_file_target(client, tmp_path, monkeypatch):
    src = tmp_path / "src"
    src.mkdir()
    write_target(src, 0.25, "bad.py")
    monkeypatch.chdir(src)  # the driver's cwd is not the workers' (they started elsewhere)
    assert set(client.run(os.getcwd).values()) != {str(src)}
    spec = _spec(
        targets=("toy:ok", "toy:segv", "bad.py:factory"),
        properties=("toy.small", "toy.poisoned", PROP),
        plugins=(TOYS, PLUGIN),
        cases=120,
        batch_size=20,
    )
    local = run_campaign(spec, tmp_path / "local", log=lambda _m: None)
    dask = run_campaign(
        spec, tmp_path / "dask", log=lambda _m: None, executor=dask_executor(client=client)
    )
    assert dask.exit_code == local.exit_code == 2
    _same(local.root, dask.root)
    rows = {(r["id"], r["target"]): r for r in dask.summary["properties"]}
    # The segfaulting target was isolated ray by ray on the Dask workers, and they survived.
    assert rows[("api.no_crash", "toy:segv")]["violations"] == 2
    assert rows[(PROP, "bad.py:factory")]["status"] == "fail"  # the file target loaded there
    assert rows[("toy.small", "toy:ok")]["status"] == "pass"
    assert len(client.nthreads()) == 2


# Kept with the other long Dask runs; resume itself is tested on the local pool.
@pytest.mark.slow
def test_resume_on_dask_runs_only_the_missing_batches(client, tmp_path):
    spec = _toy_spec("toy.small", cases=400, batch_size=50)
    full = run_campaign(spec, tmp_path / "full", log=lambda _m: None)
    part = tmp_path / "part"
    run_campaign(spec, part, log=lambda _m: None, executor=dask_executor(client=client))
    lines = (part / "results.jsonl").read_text().splitlines(keepends=True)
    # A run killed after three batches, the last line torn mid-write.
    (part / "results.jsonl").write_text("".join(lines[:3]) + lines[3][:17])
    again = run_campaign(spec, part, log=lambda _m: None, executor=dask_executor(client=client))
    assert again.resumed
    _same(full.root, part)


# About 15 s with a cluster start; worker kills are tested on the local pool by default.
@pytest.mark.slow
def test_killing_a_worker_mid_campaign_loses_and_duplicates_nothing(client, tmp_path):
    spec = _toy_spec("toy.slow_batch", cases=1200, batch_size=100)
    n_batches = 1200 // 100  # split over the two precisions
    reference = run_campaign(spec, tmp_path / "local", log=lambda _m: None)

    out = tmp_path / "dask"
    pids = client.run(os.getpid)
    victim_addr = sorted(pids)[0]
    killed: dict[str, object] = {}

    def kill_when_running() -> None:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            results = out / "results.jsonl"
            done = len(results.read_text().splitlines()) if results.exists() else 0
            busy = client.processing(workers=[victim_addr]).get(victim_addr, ())
            if done >= 2 and busy:
                killed["done_before"] = done
                killed["tasks"] = list(busy)
                os.kill(pids[victim_addr], signal.SIGKILL)
                return
            time.sleep(0.02)

    killer = threading.Thread(target=kill_when_running)
    killer.start()
    dask = run_campaign(spec, out, log=lambda _m: None, executor=dask_executor(client=client))
    killer.join()
    assert killed, "the worker was never seen busy: nothing was tested"
    assert killed["done_before"] < n_batches  # killed mid-campaign, with a task on it
    assert dask.exit_code == reference.exit_code
    _same(reference.root, out)
    assert len(_records(out)) == n_batches
    (row,) = [r for r in dask.summary["properties"] if r["id"] == "toy.slow_batch"]
    assert row["cases"] == 1200 and row["violations"] > 0
    # The nanny restarts the killed worker; the test's later users need two again.
    client.wait_for_workers(2, timeout=60)


def test_cli_executor_dask_starts_a_local_cluster(tmp_path):
    import dask

    from harness.cli import main

    out = tmp_path / "cli"
    args = [
        "campaign",
        "--target",
        "toy:ok",
        "--property",
        "toy.small",
        "--plugin",
        TOYS,
        "--cases",
        "200",
        "--batch-size",
        "100",
        "--workers",
        "2",
        "--batch-timeout",
        "900",
        "--out",
        str(out),
    ]
    # On a loaded machine, starting two worker processes (numpy, the harness) and their first
    # contact with the scheduler can take longer than distributed's 30 s defaults, and a batch
    # longer than the default batch timeout (--batch-timeout above, a runtime setting that
    # changes no result): both are waits, not what this test checks (the same results through
    # Dask as through the local pool). The worker processes inherit this configuration from
    # their nanny.
    slow_machine = {
        "distributed.comm.timeouts.connect": "300s",
        "distributed.comm.timeouts.tcp": "300s",
    }
    with dask.config.set(slow_machine):
        res = CliRunner().invoke(main, [*args, "--executor", "dask"])
    assert res.exit_code == 0, res.output
    local = tmp_path / "cli-local"
    res2 = CliRunner().invoke(main, [*args[:-1], str(local)])
    assert res2.exit_code == 0, res2.output
    _same(out, local)
    res3 = CliRunner().invoke(
        main, [*args[:-1], str(tmp_path / "x"), "--scheduler", "tcp://127.0.0.1:1"]
    )
    assert res3.exit_code == 1 and "--scheduler needs --executor dask" in res3.output


# distributed leaves the socket of a failed connection to the garbage collector.
@pytest.mark.filterwarnings("ignore::ResourceWarning")
@pytest.mark.filterwarnings("ignore::pytest.PytestUnraisableExceptionWarning")
def test_unreachable_scheduler_is_a_clear_error(tmp_path):
    spec = CampaignSpec(targets=("toy:ok",), properties=("toy.small",), plugins=(TOYS,), cases=10)
    with pytest.raises(CampaignError, match="cannot connect to the Dask scheduler"):
        run_campaign(
            spec,
            tmp_path / "x",
            log=lambda _m: None,
            executor=dask_executor("tcp://127.0.0.1:1", connect_timeout=1.0),
        )


def test_missing_distributed_names_the_extra(monkeypatch):
    from harness.campaign import dask_executor as mod

    monkeypatch.setitem(sys.modules, "distributed", None)  # import distributed -> ImportError
    with pytest.raises(CampaignError, match=r'pip install "robustray\[dask\]"'):
        mod.dask_executor()
