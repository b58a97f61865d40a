"""The results directory (docs/design.md section 7) and its crash-safe writes.

Layout::

    <out>/campaign.json        spec + environment (written once; checked on resume) and the
                               loaded targets' records (rewritten when the targets load)
    <out>/results.jsonl        one JSON line per finished batch (or hunt), appended + fsynced
    <out>/inflight/<id>.json   the batch a worker is running (written before it is sent)
    <out>/counterexamples/     one JSON per stored counterexample (atomic rename)
    <out>/hunt/                the worst case of each hunt (atomic rename)
    <out>/workers/             per-worker faulthandler logs (tracebacks of crashes and hangs)
                               and target output (worker-N.out, capped)
    <out>/same_answers.json    the built-in targets' answers to every counterexample
    <out>/summary.json         written atomically at the end of every run
    <out>/workers/lock         held (flock) by the one run writing the directory

``FORMAT_VERSION`` (of :mod:`harness.results`) is the version of every file written here.

Resume rules: results.jsonl is read with the torn-line rule of :mod:`harness.results` (a line
counts once it is complete; a torn last line, left by a kill in the middle of a write, is cut
off before appending; a corrupt line that is not the last one means the file was edited or
damaged: that is an error, not something to skip silently). A key seen twice counts once
(the first).

One run per directory: :meth:`ResultsStore.open` takes an exclusive ``fcntl.flock`` on
``<out>/workers/lock`` (the pid of its holder is written inside, for the message) and holds
it until :meth:`ResultsStore.close`; a second run on the same ``--out`` refuses with
:class:`DirectoryInUse` instead of running every batch again beside the first. The kernel
releases the lock when its holder dies, so a killed run never leaves it stale.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
from pathlib import Path
from typing import Any

from harness.results import (
    FORMAT_VERSION,
    SAME_ANSWERS,
    ResultsError,
    read_campaign,
    read_json,
    read_records,
    read_same_answers,
)

from .errors import CampaignError, ResultsNotWritable, ResumeMismatch
from .jsonio import atomic_write_json, dumps, fsync_dir
from .spec import CampaignSpec, key_digest

__all__ = ["FORMAT_VERSION", "DirectoryInUse", "ResultsStore"]


class DirectoryInUse(CampaignError):
    """Another run holds the results directory's lock."""


def _probe_write(directory: Path) -> None:
    """Create and remove a file in ``directory``: OSError unless the run can write there (a
    resume reads before it writes, and a worker must not be the first to find out)."""
    probe = directory / f".write-probe-{os.getpid()}"
    fd = os.open(probe, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
    os.close(fd)
    os.unlink(probe)


class ResultsStore:
    """Reads and writes one results directory."""

    def __init__(self, root: str | os.PathLike[str]) -> None:
        self.root = Path(root)
        self.results = self.root / "results.jsonl"
        self.inflight = self.root / "inflight"
        self.counterexamples = self.root / "counterexamples"
        self.hunt = self.root / "hunt"
        self.workers = self.root / "workers"
        self._lock_fd: int | None = None

    def lock(self) -> None:
        """Take the directory's lock (module docs); DirectoryInUse when another run has it."""
        if self._lock_fd is not None:
            return
        path = self.workers / "lock"
        try:
            self.workers.mkdir(parents=True, exist_ok=True)
            fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
        except OSError as exc:
            raise CampaignError(
                f"cannot write to results directory {str(self.root)!r} ({exc}); give a "
                "writable --out"
            ) from exc
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(fd, 64, 0).decode(errors="replace").strip() or "unknown"
            os.close(fd)
            raise DirectoryInUse(
                f"results directory {str(self.root)!r} is in use by another robustray run "
                f"(pid {holder}); wait for it to finish, or give another --out"
            ) from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        self._lock_fd = fd

    def close(self) -> None:
        """Release the lock (the run is over)."""
        if self._lock_fd is not None:
            fd, self._lock_fd = self._lock_fd, None
            os.close(fd)  # closing the descriptor releases the flock

    def open(self, spec: CampaignSpec, environment: dict[str, Any]) -> bool:
        """Lock the directory, create it or check it belongs to ``spec``; True when
        resuming."""
        if self.root.exists() and not self.root.is_dir():
            raise ResumeMismatch(f"out={str(self.root)!r} exists and is not a directory")
        for d in (self.root, self.inflight, self.counterexamples, self.hunt, self.workers):
            try:
                d.mkdir(parents=True, exist_ok=True)
                _probe_write(d)
            except OSError as exc:
                raise ResultsNotWritable(
                    f"results directory {str(self.root)!r} is not writable ({d}: "
                    f"{exc.strerror or exc}): a campaign stores every batch there as it runs; "
                    "pick a writable --out, or copy the directory somewhere writable and "
                    "resume it there"
                ) from exc
        self.lock()
        # Holding the lock, no other runner writes here: a temporary file of an atomic write
        # (harness.campaign.jsonio) is what a killed run left, and is never read.
        for d in (self.root, self.inflight, self.counterexamples, self.hunt):
            for stale in d.glob(".*.tmp-*"):
                with contextlib.suppress(OSError):
                    stale.unlink()
        meta = self.root / "campaign.json"
        results = self.root / "results.jsonl"
        if not meta.exists() and results.exists() and results.stat().st_size:
            raise ResumeMismatch(
                f"results directory {str(self.root)!r} holds results.jsonl but no "
                "campaign.json: which campaign its batches belong to is unknown, so none can "
                "be reused; restore campaign.json or pick a new --out"
            )
        if meta.exists():
            try:
                old_identity = CampaignSpec.from_json(read_campaign(self.root)["spec"]).identity()
            except (ValueError, KeyError, TypeError) as exc:
                raise CampaignError(
                    f"{meta} is not a campaign.json written by robustray ({exc}); "
                    "use a fresh --out directory"
                ) from exc
            new_identity = spec.identity()
            diff = [
                f"{k}: stored {old_identity.get(k)!r}, now {new_identity.get(k)!r}"
                for k in sorted(set(old_identity) | set(new_identity))
                if old_identity.get(k) != new_identity.get(k)
            ]
            if diff:
                raise ResumeMismatch(
                    f"results directory {str(self.root)!r} holds a campaign with a different "
                    f"spec ({'; '.join(diff)}); resume it with the same options or pick a new "
                    "--out (workers, time budget and timeouts may change on resume)"
                )
            return True
        atomic_write_json(
            meta,
            {"format_version": FORMAT_VERSION, "spec": spec.to_json(), "environment": environment},
        )
        return False

    def load_records(self) -> dict[str, dict[str, Any]]:
        """Every complete record by key (the first of a key seen twice); a torn last line is
        cut off the file (the torn-line rule of :mod:`harness.results`)."""
        try:
            records = read_records(self.results, repair=True)
        except ResultsError as exc:
            raise CampaignError(f"{exc}: restore it or start a fresh --out directory") from exc
        out: dict[str, dict[str, Any]] = {}
        for rec in records:
            out.setdefault(rec.key, rec.data)
        return out

    def append(self, record: dict[str, Any]) -> None:
        """Append one record durably (one write of the whole line, then fsync).

        A write that fails (a full disk) cuts the file back to its size before the append, so
        no part of the line stays, and raises :class:`ResultsNotWritable`.
        """
        line = (dumps(record, sort_keys=True) + "\n").encode()
        try:
            fd = os.open(self.results, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
        except OSError as exc:
            raise ResultsNotWritable.of(self.results, exc, "append to") from exc
        try:
            size = os.fstat(fd).st_size
            view = memoryview(line)
            while view:
                n = os.write(fd, view)
                view = view[n:]
            os.fsync(fd)
        except OSError as exc:
            with contextlib.suppress(OSError):
                os.ftruncate(fd, size)
            raise ResultsNotWritable.of(self.results, exc, "append to") from exc
        finally:
            os.close(fd)

    def inflight_path(self, key: str) -> Path:
        """Where the in-flight marker of the task ``key`` lives."""
        return self.inflight / f"{key_digest(key)}.json"

    def write_inflight(self, key: str, description: dict[str, Any]) -> None:
        """Record the batch a worker is about to run (before it is sent)."""
        atomic_write_json(self.inflight_path(key), {"key": key, **description})

    def clear_inflight(self, key: str) -> None:
        """Remove the in-flight marker of ``key``, durably."""
        p = self.inflight_path(key)
        try:
            if p.exists():
                p.unlink()
                fsync_dir(self.inflight)
        except OSError as exc:
            raise ResultsNotWritable.of(p, exc, "remove") from exc

    def write_counterexample(self, name: str, data: dict[str, Any]) -> Path:
        """Write a counterexample atomically under counterexamples/; returns its path."""
        p = self.counterexamples / name
        atomic_write_json(p, data)
        return p

    def write_hunt(self, name: str, data: dict[str, Any]) -> Path:
        """Write a hunting record atomically under hunt/; returns its path."""
        p = self.hunt / name
        atomic_write_json(p, data)
        return p

    def list_counterexamples(self) -> list[tuple[str, dict[str, Any]]]:
        """(relative path, content) of every complete counterexample file, sorted by name."""
        out = []
        for p in sorted(self.counterexamples.glob("*.json")):
            if p.name.startswith("."):
                continue  # a temporary file of an interrupted atomic write
            out.append((f"counterexamples/{p.name}", read_json(p)))
        return out

    def write_targets(self, targets: dict[str, dict[str, Any]]) -> None:
        """Record the loaded targets in campaign.json (``targets``: id -> the
        :meth:`TargetInfo.to_json` record: name, contract, parameters, versions); the spec
        and environment stay as written."""
        data = read_campaign(self.root)
        atomic_write_json(self.root / "campaign.json", {**data, "targets": targets})

    def read_same_answers(self) -> dict[str, Any]:
        """same_answers.json (:mod:`harness.campaign.sameanswers`), or an empty record."""
        return read_same_answers(self.root) or {"format_version": FORMAT_VERSION}

    def write_same_answers(self, data: dict[str, Any]) -> Path:
        """Write same_answers.json (atomically) and return its path."""
        p = self.root / SAME_ANSWERS
        atomic_write_json(p, data)
        return p

    def write_summary(self, summary: dict[str, Any]) -> Path:
        """Write summary.json atomically; returns its path."""
        p = self.root / "summary.json"
        atomic_write_json(p, summary)
        return p
