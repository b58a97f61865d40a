"""The ``states`` part: a finished results directory damaged one way, then resumed, reported
and compared.

The damages: torn or corrupt lines, a missing or corrupt summary, a removed in-flight folder,
leftover temporary files, a missing counterexample... Handled: the same records as before, or a
clear error naming the file and what to do.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import time
from collections.abc import Callable
from pathlib import Path

from .reference_run import reference, resume, same
from .tally import CLI, Attempt, Tally


def _damage(work: Path, ref: Path, name: str, edit: Callable[[Path], None]) -> Path:
    out = work / f"state-{name}"
    shutil.copytree(ref, out)
    edit(out)
    return out


def _torn_last(out: Path) -> None:
    path = out / "results.jsonl"
    data = path.read_bytes()
    path.write_bytes(data[: len(data) - 40])


def _corrupt_middle(out: Path) -> None:
    path = out / "results.jsonl"
    lines = path.read_text().splitlines(keepends=True)
    lines[len(lines) // 2] = '{"key": "tri.tmax|robustray|ra\n'
    path.write_text("".join(lines))


def _duplicate_lines(out: Path) -> None:
    path = out / "results.jsonl"
    lines = path.read_text().splitlines(keepends=True)
    path.write_text("".join(lines + lines[:5]))


def _remove(rel: str) -> Callable[[Path], None]:
    def edit(out: Path) -> None:
        target = out / rel
        if target.is_dir():
            shutil.rmtree(target)
        else:
            target.unlink()

    return edit


def _write(rel: str, text: str) -> Callable[[Path], None]:
    return lambda out: (out / rel).write_text(text)


def _remove_a_counterexample(out: Path) -> None:
    first = sorted((out / "counterexamples").glob("*.json"))[0]
    first.unlink()


def _other_spec(out: Path) -> None:
    path = out / "campaign.json"
    spec = json.loads(path.read_text())
    spec["spec"]["cases"] = 12345
    path.write_text(json.dumps(spec))


def _leftover_tmp(out: Path) -> None:
    # What a run killed inside an atomic write leaves (harness.campaign.jsonio's names).
    (out / ".summary.json.tmp-4242").write_text("{half a summ")
    (out / "counterexamples" / ".x.json.tmp-4242").write_text("{")
    (out / "inflight" / ".0123456789abcdef.json.tmp-4242").write_text('{"key": ')


def run(tally: Tally, work: Path) -> None:
    ref, ref_code = reference(work)
    damages: list[tuple[str, Callable[[Path], None], str]] = [
        ("torn last line of results.jsonl", _torn_last, "same"),
        ("corrupt line in the middle of results.jsonl", _corrupt_middle, "error:results.jsonl"),
        ("every line of results.jsonl twice", _duplicate_lines, "same"),
        ("results.jsonl emptied", _write("results.jsonl", ""), "same"),
        ("summary.json removed", _remove("summary.json"), "same"),
        ("summary.json corrupt", _write("summary.json", "{not json"), "same"),
        ("campaign.json removed", _remove("campaign.json"), "error:campaign.json"),
        ("campaign.json corrupt", _write("campaign.json", "[1, 2"), "error:campaign.json"),
        ("campaign.json of another campaign", _other_spec, "error:campaign.json"),
        ("leftover temporary files", _leftover_tmp, "same"),
        ("a counterexample removed", _remove_a_counterexample, "same"),
        ("throughput.json corrupt", _write("throughput.json", "{"), "same"),
        ("inflight/ removed", _remove("inflight"), "same"),
    ]
    for label, edit, expect in damages:
        out = _damage(work, ref, label.split()[0] + str(len(tally.attempts)), edit)
        start = time.monotonic()
        proc = resume(out)
        text = proc.stdout + proc.stderr
        problems = []
        if "Traceback" in text:
            problems.append("a traceback")
        if expect == "same":
            if proc.returncode != ref_code:
                problems.append(f"resume exit {proc.returncode}, reference {ref_code}")
            # A directory whose lines were doubled by hand keeps them: the reader counts
            # each batch once, which the summary comparison checks.
            problems += same(ref, out, once=edit is not _duplicate_lines)
        else:
            name = expect.split(":", 1)[1]
            if proc.returncode != 1 or name not in text:
                problems.append(f"exit {proc.returncode} without a message naming {name}")
        # report and compare read the same directory by the same rule.
        for verb in (["report", str(out)], ["compare", str(ref), str(out)]):
            r = subprocess.run(
                [*CLI, *verb], cwd=work, capture_output=True, text=True, timeout=300, check=False
            )
            if "Traceback" in r.stdout + r.stderr:
                problems.append(f"{verb[0]}: a traceback")
            if expect != "same" and name == "results.jsonl" and r.returncode == 0:
                problems.append(f"{verb[0]} accepted the corrupt line")
        last = next((ln for ln in reversed(text.strip().splitlines()) if ln.strip()), "")
        detail = "; ".join(problems) or (
            "resumed to the same records" if expect == "same" else f"clear error: {last[:140]}"
        )
        tally.add(Attempt("states", label, not problems, detail, time.monotonic() - start))
