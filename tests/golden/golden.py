"""Golden outputs: a fixed-seed campaign, a verify run and a report, normalised for comparison.

The outputs a user keeps (results directories, summary.json, verify.json, counterexamples, the
report and its JSON twin) must not change when the code is reorganised. This module runs the
same small workloads through the CLI and reduces each output file to a canonical text in which
only what legitimately differs between two runs of the same command is replaced:

- times (``elapsed``, ``measured_at``, shrink and throughput timings),
- the machine's environment record and library versions,
- the results directory's own path (it appears in replay commands and messages),
- the SVG bodies of the two matplotlib charts (their bytes belong to the installed
  matplotlib; the data they are drawn from is compared through report.json).

Everything else, every count, index, exact float, verdict and byte of the report's own markup,
is compared exactly. Lines of results.jsonl are sorted by key: their order is the order in
which workers finished.

``python tests/golden/golden.py --write`` regenerates ``tests/golden/expected/`` (do that only
when an output is meant to change, and say why in the commit). An expected output whose name
ends like source code (the report's ``.html``) is stored as ``<name>.expected``: it is data,
and tools that read source by its suffix (linters, the duplicate finder) leave it alone.
"""

from __future__ import annotations

import json
import re
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Any

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
EXPECTED = HERE / "expected"
#: The suffix of a stored expected output whose own name ends like source code.
STORED_SUFFIX = ".expected"
_SOURCE_SUFFIXES = (".html",)


def stored_name(rel: str) -> str:
    """The name under ``expected/`` of the output ``rel``."""
    return rel + STORED_SUFFIX if rel.endswith(_SOURCE_SUFFIXES) else rel


#: Both workloads: two workers, and a shrink time and shared shrink budget far above what their
#: counterexamples need to reach a fixpoint, so the shrunk forms do not depend on the machine.
SHRINK_ARGS = ("--workers", "2", "--shrink-time", "60", "--shrink-budget", "100000")

#: A small campaign whose every counterexample shrinks to a fixpoint well inside the shrink
#: time and the shared shrink budget (so its shrunk form does not depend on the machine's
#: speed or load) and that still covers a failing reference property, a failing intersector
#: property on two targets and a pass.
CAMPAIGN_ARGS = (
    "campaign",
    "--preset",
    "quick",
    "--property",
    "box.conservative",
    "--property",
    "gamma.bound",
    "--property",
    "tri.watertight_edge",
    "--target",
    "robustray",
    "--target",
    "mt32",
    "--seed",
    "3",
    "--cases",
    "1000",
    "--time-budget",
    "100000",
    *SHRINK_ARGS,
)

#: A verify run on the naive float32 Moller-Trumbore target: a failing and a passing claim.
VERIFY_ARGS = (
    "verify",
    "mt32",
    "--property",
    "tri.watertight_edge",
    "--property",
    "tri.clear_miss",
    "--cases",
    "1000",
    "--seed",
    "5",
    *SHRINK_ARGS,
)

_VOLATILE_KEYS = frozenset(
    {
        "elapsed",
        "measured_at",
        "seconds",
        "median_seconds",
        "rays_per_second",
        "build_seconds",
        "environment",
    }
)
#: In throughput.json the number of rays timed (and so the hit fraction among them) is chosen
#: from the clock, so the whole measurement is volatile; which targets were measured is not.
_THROUGHPUT_VOLATILE = _VOLATILE_KEYS | {"rays", "runs", "hit_fraction"}
_SVG_CHART = re.compile(r'(<div class="chart[^"]*"[^>]*>)\s*<svg\b.*?</svg>', re.S)


def run_cli(args: tuple[str, ...], out: Path) -> subprocess.CompletedProcess[str]:
    """Run ``robustray ARGS --out OUT`` in a fresh interpreter from the project root."""
    return subprocess.run(
        [sys.executable, "-m", "harness.cli", *args, "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=900,
        cwd=ROOT,
    )


def _scrub(node: Any, root: str, volatile: frozenset[str] = _VOLATILE_KEYS) -> Any:
    if isinstance(node, dict):
        return {
            k: ("<volatile>" if k in volatile else _scrub(v, root, volatile))
            for k, v in node.items()
        }
    if isinstance(node, list):
        return [_scrub(v, root, volatile) for v in node]
    if isinstance(node, str):
        return node.replace(root, "<out>")
    return node


def _json_text(value: Any) -> str:
    return json.dumps(value, indent=1, sort_keys=True) + "\n"


def normalise_text(name: str, text: str, root: str) -> str:
    """The canonical form of one output file of a results directory rooted at ``root``."""
    if name.endswith(".jsonl"):
        lines = [_scrub(json.loads(line), root) for line in text.splitlines() if line.strip()]
        lines.sort(key=lambda r: json.dumps(r.get("key"), sort_keys=True))
        return "".join(json.dumps(r, sort_keys=True) + "\n" for r in lines)
    if name == "throughput.json":
        data = json.loads(text)
        data["targets"] = _scrub(data["targets"], root, _THROUGHPUT_VOLATILE)
        return _json_text(_scrub(data, root))
    if name.endswith(".json"):
        return _json_text(_scrub(json.loads(text), root))
    if name.endswith(".html"):
        text = text.replace(root, "<out>")
        return _SVG_CHART.sub(r"\1<svg-chart/>", text)
    return text.replace(root, "<out>")


#: Files of a results directory that are outputs (not logs or scratch space).
def output_files(out: Path) -> list[Path]:
    keep = []
    for p in sorted(out.rglob("*")):
        rel = p.relative_to(out)
        if p.is_dir() or rel.parts[0] in ("workers", "inflight"):
            continue
        keep.append(p)
    return keep


def normalise_dir(out: Path) -> dict[str, str]:
    """Every output file of ``out`` by relative path, normalised."""
    root = str(out)
    return {
        str(p.relative_to(out)): normalise_text(p.name, p.read_text(encoding="utf-8"), root)
        for p in output_files(out)
    }


def stored_results(dest: Path) -> Path:
    """The golden campaign's results directory, rebuilt from ``expected/campaign`` into ``dest``.

    Volatile values are given fixed stand-ins of the right type so that the report can be
    rendered from it reproducibly: the report golden renders from exactly this directory.
    """
    src = EXPECTED / "campaign"
    dest.mkdir(parents=True, exist_ok=True)
    for p in sorted(src.rglob("*.json*")):
        rel = p.relative_to(src)
        if rel.name.startswith("report"):
            continue
        target = dest / rel
        target.parent.mkdir(parents=True, exist_ok=True)
        text = p.read_text(encoding="utf-8").replace("<out>", str(dest))
        if p.suffix == ".jsonl":
            rows = [_fixed(json.loads(line)) for line in text.splitlines() if line.strip()]
            target.write_text("".join(json.dumps(r) + "\n" for r in rows), encoding="utf-8")
        else:
            target.write_text(_json_text(_fixed(json.loads(text))), encoding="utf-8")
    return dest


FIXED_ENVIRONMENT = {
    "python": "3.11.7",
    "python_implementation": "CPython",
    "robustray": "0.1.0",
    "packages": {"numpy": "2.4.6", "embreex": "4.4.0.post1"},
    "embree": "4.4.0",
    "cpu": "golden CPU",
    "cpu_count": 2,
    "platform": "golden platform",
    "machine": "x86_64",
}


#: Stand-ins for the volatile values, by key, of the right type for the report to render.
FIXED_VALUES: dict[str, Any] = {
    "environment": FIXED_ENVIRONMENT,
    "measured_at": "2026-01-01T00:00:00+00:00",
    "seconds": [1.0] * 5,
    "median_seconds": 1.0,
    "rays_per_second": 100000.0,
    "build_seconds": 0.001,
    "elapsed": 0.5,
    "rays": 100000,
    "runs": 5,
    "hit_fraction": 0.5,
}


def _fixed(node: Any) -> Any:
    if isinstance(node, dict):
        out = {}
        for k, v in node.items():
            if v == "<volatile>":
                v = FIXED_VALUES[k]
            out[k] = _fixed(v)
        return out
    if isinstance(node, list):
        return [_fixed(v) for v in node]
    return node


def render_report(results: Path) -> dict[str, str]:
    """Render the report of ``results`` through the CLI; its HTML and JSON twin, normalised."""
    proc = subprocess.run(
        [sys.executable, "-m", "harness.cli", "report", str(results)],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=ROOT,
    )
    if proc.returncode != 0:
        raise RuntimeError(f"robustray report failed ({proc.returncode}): {proc.stderr[-2000:]}")
    root = str(results)
    return {
        name: normalise_text(name, (results / name).read_text(encoding="utf-8"), root)
        for name in ("report.html", "report.json")
    }


def produce(work: Path) -> dict[str, dict[str, str]]:
    """Run the campaign and verify workloads under ``work``; the normalised outputs of each
    (the report is rendered from the stored campaign: :func:`render_report`)."""
    out: dict[str, dict[str, str]] = {}
    for name, args in (("campaign", CAMPAIGN_ARGS), ("verify", VERIFY_ARGS)):
        proc = run_cli(args, work / name)
        files = normalise_dir(work / name)
        files = {k: v for k, v in files.items() if not k.startswith("report.")}
        files["exit_code"] = f"{proc.returncode}\n"
        files["stdout"] = _stdout(proc.stdout, work / name)
        out[name] = files
    return out


def _stdout(text: str, root: Path) -> str:
    """The verdict table and closing lines; progress lines carry times and are dropped."""
    text = text.replace(str(root), "<out>")
    return "".join(
        line + "\n" for line in text.splitlines() if not re.match(r"^\S+: \d+/\d+ batches", line)
    )


def write_expected(work: Path) -> None:
    if EXPECTED.exists():
        shutil.rmtree(EXPECTED)
    for name, files in produce(work).items():
        for rel, text in files.items():
            dest = EXPECTED / name / stored_name(rel)
            dest.parent.mkdir(parents=True, exist_ok=True)
            dest.write_text(text, encoding="utf-8")
    report = render_report(stored_results(work / "stored"))
    for rel, text in report.items():
        dest = EXPECTED / "report" / stored_name(rel)
        dest.parent.mkdir(parents=True, exist_ok=True)
        dest.write_text(text, encoding="utf-8")


def read_expected(name: str) -> dict[str, str]:
    """The stored outputs of workload ``name`` by their own relative names."""
    base = EXPECTED / name
    out = {}
    for p in sorted(base.rglob("*")):
        if p.is_file():
            rel = str(p.relative_to(base))
            stored = rel.removesuffix(STORED_SUFFIX)
            out[stored if stored_name(stored) == rel else rel] = p.read_text(encoding="utf-8")
    return out


if __name__ == "__main__":
    import tempfile

    if sys.argv[1:] != ["--write"]:
        sys.exit("usage: python tests/golden/golden.py --write")
    with tempfile.TemporaryDirectory() as tmp:
        write_expected(Path(tmp))
    print(f"wrote {EXPECTED}")
