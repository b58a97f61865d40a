"""A full disk or a read-only results directory: a clear message naming the file and what to
do, the run's real exit code, no temporary files left, and nothing stored twice or torn.

The disk is filled by monkeypatching the writes of this process (the runner, the store, the
report), so the tests need no privileges; the workers write only their own logs.
"""

from __future__ import annotations

import errno
import json
import os
from pathlib import Path

import pytest
from click.testing import CliRunner

from harness.campaign import jsonio
from harness.cli import main
from harness.exitcodes import ERR, VIOLATIONS

# box.conservative fails on every batch of box_face for robustray (pbrt's IntersectP misses a
# box entered at exactly t = tmax), so a run that stored one batch has violations to report.
RUN = ["--property", "box.conservative", "--family", "box_face", "--cases", "100"]
RUN += ["--batch-size", "25", "--workers", "1"]
FULL = OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))


def _campaign(out: Path, *extra: str):
    return CliRunner().invoke(main, ["campaign", *RUN, "--out", str(out), *extra])


def _leftovers(root: Path) -> list[str]:
    return sorted(str(p.relative_to(root)) for p in root.rglob("*tmp*"))


def _fd_path(fd: int) -> str:
    try:
        return os.readlink(f"/proc/self/fd/{fd}")
    except OSError:
        return ""


@pytest.fixture
def disk_fills_after(monkeypatch):
    """``disk_fills_after(n)``: results.jsonl takes ``n`` appends, then half of the next line
    is written and the disk is full."""

    def arm(n: int) -> None:
        real = os.write
        state = {"appends": 0, "torn": False}

        def write(fd, data):
            if not _fd_path(fd).endswith("results.jsonl"):
                return real(fd, data)
            if state["appends"] < n:
                state["appends"] += 1
                return real(fd, data)
            if not state["torn"]:
                state["torn"] = True
                return real(fd, bytes(data)[: len(data) // 2])
            raise FULL

        monkeypatch.setattr(os, "write", write)

    return arm


@pytest.mark.skipif(not Path("/proc/self/fd").is_dir(), reason="needs /proc/self/fd (Linux)")
def test_a_full_disk_while_appending_stops_the_run_with_its_real_exit_code(
    tmp_path, monkeypatch, disk_fills_after
):
    # Before: an OSError traceback and exit code 1.
    out = tmp_path / "run"
    disk_fills_after(1)
    res = _campaign(out)
    assert res.exit_code == VIOLATIONS, res.output  # the stored batch has violations
    assert not isinstance(res.exception, OSError), res.exception
    message = f"cannot append to {out / 'results.jsonl'}: No space left on device"
    assert message in res.output
    assert "run the same command again" in res.output
    assert "incomplete: the results could not be written" in res.output
    lines = (out / "results.jsonl").read_bytes().split(b"\n")
    assert len(lines) == 2 and lines[-1] == b""  # one whole record; the torn half is cut off
    assert _leftovers(out) == []
    # Resumed with room on the disk, the run stores each batch once.
    monkeypatch.undo()
    res = _campaign(out)
    assert res.exit_code == VIOLATIONS, res.output
    keys = [json.loads(x)["key"] for x in (out / "results.jsonl").read_text().splitlines()]
    assert len(keys) == len(set(keys)) == 4


def test_a_full_disk_while_writing_the_summary_names_it_and_removes_the_temporary_file(
    tmp_path, monkeypatch
):
    real_open = open

    def full_open(path, mode="r", *args, **kwargs):
        f = real_open(path, mode, *args, **kwargs)
        if "w" in mode and Path(path).name.startswith(".summary.json.tmp"):
            f.write("{ half")
            f.close()
            raise FULL
        return f

    monkeypatch.setattr(jsonio, "open", full_open, raising=False)
    out = tmp_path / "run"
    res = _campaign(out)
    assert res.exit_code == VIOLATIONS, res.output
    assert f"cannot write {out / 'summary.json'}: No space left on device" in res.output
    assert _leftovers(out) == []


def test_a_full_disk_while_writing_the_report_keeps_the_verdicts_exit_code(tmp_path, monkeypatch):
    # Before: an OSError traceback, exit code 1, and a .report.html.tmp file left behind.
    real = Path.write_text

    def write_text(self, text, *args, **kwargs):
        if self.name.startswith(".report."):
            real(self, text[: len(text) // 2], *args, **kwargs)
            raise FULL
        return real(self, text, *args, **kwargs)

    monkeypatch.setattr(Path, "write_text", write_text)
    out = tmp_path / "run"
    res = _campaign(out)
    assert res.exit_code == VIOLATIONS, res.output
    assert "cannot write the report" in res.output and "No space left on device" in res.output
    assert f"robustray report {out}" in res.output
    assert _leftovers(out) == []
    res = CliRunner().invoke(main, ["report", str(out)])
    assert res.exit_code == ERR and "cannot write the report" in res.output
    assert _leftovers(out) == []


def test_resuming_into_a_read_only_directory_says_so_before_any_worker_starts(
    tmp_path, monkeypatch
):
    # Before: "a worker died while starting" (its log could not be created).
    out = tmp_path / "run"
    (out / "workers").mkdir(parents=True)
    real = os.open

    def read_only(path, flags, *args, **kwargs):
        if str(path).startswith(str(out)) and flags & (os.O_WRONLY | os.O_RDWR | os.O_CREAT):
            raise OSError(errno.EROFS, os.strerror(errno.EROFS), str(path))
        return real(path, flags, *args, **kwargs)

    monkeypatch.setattr(os, "open", read_only)
    res = _campaign(out)
    assert res.exit_code == ERR, res.output
    assert f"results directory {str(out)!r} is not writable" in res.output
    assert "Read-only file system" in res.output and "pick a writable --out" in res.output
    assert "worker" not in res.output.split("is not writable")[0]


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only directories")
def test_a_directory_without_write_permission_is_refused_the_same_way(tmp_path):
    out = tmp_path / "run"
    out.mkdir()
    out.chmod(0o555)
    try:
        res = _campaign(out)
    finally:
        out.chmod(0o755)
    assert res.exit_code == ERR, res.output
    assert f"results directory {str(out)!r} is not writable" in res.output
