"""Rebuild docs/findings/verify/ and the README's verify table from scratch, or
docs/findings/survey/ and the README's survey table from a survey's results directory.

Run from the repository root:

    python docs/findings/regenerate.py                       # every built-in target
    python docs/findings/regenerate.py --target mt32 --property tri.watertight_edge
    python docs/findings/regenerate.py --survey DIR          # after robustray survey --out DIR

For each target it runs ``robustray verify TARGET --seed 0 --workers W --shrink-time 2`` with
the README's case counts (``embree`` 100,000 cases per property, ``exact`` 200, the others
2,000) into a results directory under ``--out`` (a temporary directory unless given), copies
the counterexamples of every failing property (the first of each task and the property's
worst, ``__worst.json``) into ``docs/findings/verify/TARGET/`` (their ``replay`` command
rewritten to name the copy), and rewrites the table of README.md section
"What `robustray verify TARGET` reports" and the two sentences under it.

Without ``--property`` a target's directory is emptied first and its table rows are
replaced; with it only those properties are re-run, their files replaced and their rows
merged with the rows already in the README (so a long target such as ``embree`` can be
refreshed property by property). tests/unit/test_stored_findings.py then re-checks every
stored file.

``--survey DIR`` reads the finished survey in DIR (``robustray survey --cases 2000
--time-budget 1500 --out DIR``, README section "Survey of the Python ray casters"; it runs
for about half an hour, so it is run apart): it empties docs/findings/survey/, copies there,
per target and violated property, the row's worst counterexample (the first when the row
has no worst: a runner row such as api.no_crash), in a directory named after the target
(``:`` written ``_``), and rewrites the rows of the README's survey table: versions, defects
(violations), convention events, rays/s, the built-in engines with the same answers on
every compared counterexample, and a link per violated property. The prose around the
table (wall time, load, the properties that passed everywhere) is the reader's to update.
"""

from __future__ import annotations

import argparse
import json
import re
import shutil
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
FINDINGS = ROOT / "docs" / "findings" / "verify"
SURVEY = ROOT / "docs" / "findings" / "survey"
README = ROOT / "README.md"
SURVEY_HEADER = (
    "| target | versions | defects | convention events | rays/s | same answers as | "
    "violated properties (worst counterexample) |"
)

#: Built-in targets in the README's order, with their cases per property.
TARGETS = {
    "embree": 100_000,
    "embree-fast": 2_000,
    "mt32": 2_000,
    "mt64": 2_000,
    "robustray": 2_000,
    "exact": 200,
}
SHRINK_TIME = 2.0
SEED = 0
HEADER = "| target | property | status | cases | violations | rate | counterexample |"
_RUNNER_ROWS = ("api.fp_environment", "api.no_crash", "api.no_hang")
_SELF_HIT = "spawn.self_hit_rate"


def run_target(target: str, props: list[str] | None, out: Path, workers: int) -> list[dict]:
    """verify ``target`` into ``out`` and return its verdict rows."""
    from harness.verify import verify

    if out.exists():
        shutil.rmtree(out)
    result = verify(
        target,
        out,
        properties=tuple(props) if props else None,
        cases=TARGETS[target],
        seed=SEED,
        workers=workers,
        shrink_time=SHRINK_TIME,
        measure=False,  # the table shows no throughput
        log=lambda msg: print(f"  [{target}] {msg}", file=sys.stderr),
    )
    for row in result.rows:
        row["root"] = str(result.root)
    return result.rows


def store(target: str, rows: list[dict], props: list[str] | None) -> None:
    """Copy the counterexamples of the failing ``rows`` into docs/findings/verify/TARGET."""
    dest = FINDINGS / target
    if props is None and dest.exists():
        shutil.rmtree(dest)
    dest.mkdir(parents=True, exist_ok=True)
    for old in dest.glob("*.json"):
        if props is not None and json.loads(old.read_text()).get("property") in props:
            old.unlink()
    for row in rows:
        if row["status"] != "fail":
            continue
        for rel in _files(row):
            data = json.loads((Path(row["root"]) / rel).read_text())
            name = Path(rel).name
            data["replay"] = f"robustray replay {(dest / name).relative_to(ROOT)}"
            (dest / name).write_text(json.dumps(data, indent=1) + "\n")


def _files(row: dict) -> list[str]:
    """A failing row's counterexamples: the first of each task, then the row's worst when
    it is a file of its own (docs/design.md section 7.2)."""
    worst = (row.get("worst") or {}).get("counterexample")
    return [
        *row["counterexamples"],
        *([worst] if worst not in (None, *row["counterexamples"]) else []),
    ]


def _link(target: str, rel: str) -> str:
    name = Path(rel).name
    family = json.loads((FINDINGS / target / name).read_text())["family"]
    return f"[{family}](docs/findings/verify/{target}/{name})"


def table_row(target: str, row: dict) -> str:
    if row["id"] == _SELF_HIT:
        rates = row.get("self_hit_rates") or {}
        rate = ", ".join(
            f"{k.removeprefix('self_hit_rate_')} {v:.3f}"
            for k, v in sorted(rates.items())
            if v is not None
        )
    else:
        rate = "" if row["rate"] is None else f"{row['rate']:.2e}"
    link = ""
    if row["status"] == "fail" and row["counterexamples"]:
        link = _link(target, row["counterexamples"][0])
        worst = (row.get("worst") or {}).get("counterexample")
        if worst is not None and worst != row["counterexamples"][0]:
            link += f", worst {_link(target, worst)}"
    status = row["status"] if row["status"] != "skipped" else f"skipped: {row['reason']}"
    return (
        f"| `{target}` | {row['id']} | {status} | {row['cases']} | {row['violations']} | "
        f"{rate} | {link} |"
    )


def shown(row: dict) -> bool:
    """A row the table shows: anything but a clean pass (and the self-hit measurement)."""
    return row["id"] == _SELF_HIT or row["status"] != "pass" or row["violations"] > 0


def _parse_rows(lines: list[str]) -> dict[tuple[str, str], str]:
    out = {}
    for line in lines:
        m = re.match(r"\| `([^`]+)` \| ([^ |]+) \|", line)
        if m:
            out[m.group(1), m.group(2)] = line
    return out


def _summary(rows: dict[tuple[str, str], str]) -> list[str]:
    """The sentences under the table, read off the table itself: it shows every row that is
    not a clean pass, so a property it never names passed on every target."""
    from harness.verify import verify_properties

    named = {p for _, p in rows}
    runner = [p for p in _RUNNER_ROWS if p not in named]
    clean = sorted(set(verify_properties()) - named - {_SELF_HIT})
    first = "Rows not shown passed with 0 violations"
    if len(runner) == len(_RUNNER_ROWS):
        first += f" ({', '.join(runner[:-1])} and {runner[-1]} passed for every target)"
    if not clean:
        return [f"{first}.", "No property passes on every target at these budgets."]
    listed = ", ".join(clean[:-1]) + (" and " if len(clean) > 1 else "") + clean[-1]
    return [f"{first}.", f"Every target passes {listed} at these budgets."]


def rewrite_readme(results: dict[str, list[dict]], props: list[str] | None) -> None:
    """Replace the table rows of what was re-run (every property of the targets in
    ``results``, or only ``props``), keep the others, and rewrite the sentences under it."""
    lines = README.read_text().split("\n")
    start = lines.index(HEADER)
    end = start + 2
    while end < len(lines) and lines[end].startswith("|"):
        end += 1
    rows = _parse_rows(lines[start + 2 : end])
    for target, verdicts in results.items():
        ran = {r["id"] for r in verdicts} if props is None else set(props)
        rows = {k: v for k, v in rows.items() if not (k[0] == target and k[1] in ran)}
        rows.update({(target, r["id"]): table_row(target, r) for r in verdicts if shown(r)})
    order = list(TARGETS)
    body = [rows[k] for k in sorted(rows, key=lambda k: (order.index(k[0]), k[1]))]
    tail = end
    while tail < len(lines) and not lines[tail].strip():
        tail += 1
    para_end = tail
    while para_end < len(lines) and lines[para_end].strip():
        para_end += 1
    lines[start:para_end] = [HEADER, lines[start + 1], *body, "", *_summary(rows)]
    README.write_text("\n".join(lines))


def survey_dir(target: str) -> Path:
    """docs/findings/survey/<target>, ``:`` and ``?`` written ``_``."""
    return SURVEY / re.sub(r"[:?&=]", "_", target)


def store_survey(root: Path) -> list[str]:
    """Copy the survey's counterexamples (module docs) into docs/findings/survey/ and return
    the README table's rows, in the survey's target order."""
    from harness.results import read_json, read_summary

    summary = read_summary(root)
    labels = summary.labels()
    throughput = root / "throughput.json"
    speeds = read_json(throughput).get("targets", {}) if throughput.exists() else {}
    if SURVEY.exists():
        shutil.rmtree(SURVEY)
    out = []
    for t in summary.targets:
        rows = [r for r in summary.rows if r.target == t]
        links = []
        for r in sorted(rows, key=lambda r: r.id):
            if r.status not in ("fail", "error"):
                continue
            rel = (r.worst.counterexample if r.worst else None) or next(
                iter(r.counterexamples), None
            )
            text = f"{r.id} {r.violations}/{r.cases}"
            if rel is None:
                links.append(text)
                continue
            data = json.loads((root / rel).read_text())
            dest = survey_dir(t) / Path(rel).name
            dest.parent.mkdir(parents=True, exist_ok=True)
            data["replay"] = f"robustray replay {dest.relative_to(ROOT)}"
            dest.write_text(json.dumps(data, indent=1) + "\n")
            links.append(f"[{text}]({dest.relative_to(ROOT)})")
        versions = _versions(summary.target_info.get(t))
        tp = speeds.get(t, {})
        rate = f"{tp['rays_per_second']:.3g}" if tp.get("ok") else "-"
        same = [
            f"{b} ({c['same']}/{c['of']})"
            for b, c in sorted(summary.same_answers(t).items())
            if c["of"] and c["same"] == c["of"]
        ]
        defects = sum(r.violations for r in rows if r.status != "measured")
        conventions = sum(r.conventions for r in rows)
        out.append(
            f"| `{labels.get(t, t)}` | {versions or '-'} | {defects} | {conventions} | {rate} | "
            f"{', '.join(same) or '-'} | {'; '.join(links) or 'none'} |"
        )
    return out


def _versions(info) -> str:
    """The library versions a target records, without its settings (``tol 0.0``, ``variant
    scalar_rgb``) and without robustray's own version beside a third-party library's."""
    found = {
        k: v
        for k, v in (info.version if info else {}).items()
        if re.fullmatch(r"\d+\.\d+\.\d+\S*", v)
    }
    if len(found) > 1:
        found.pop("robustray", None)
    return ", ".join(f"{k} {v}" for k, v in found.items())


def rewrite_survey_table(rows: list[str]) -> None:
    """Replace the rows of the README's survey table with ``rows``."""
    lines = README.read_text().split("\n")
    start = lines.index(SURVEY_HEADER)
    end = start + 2
    while end < len(lines) and lines[end].startswith("|"):
        end += 1
    lines[start + 2 : end] = rows
    README.write_text("\n".join(lines))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--survey", type=Path, help="a finished survey's results directory")
    ap.add_argument("--target", action="append", choices=list(TARGETS), help="repeatable")
    ap.add_argument("--property", action="append", help="only these properties (repeatable)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", type=Path, default=None, help="keep the results directories here")
    args = ap.parse_args()
    if args.survey is not None:
        rewrite_survey_table(store_survey(args.survey))
        return
    out = args.out or Path(tempfile.mkdtemp(prefix="robustray-findings-"))
    try:
        for target in args.target or list(TARGETS):
            print(f"verify {target} ({TARGETS[target]} cases per property)", file=sys.stderr)
            rows = run_target(target, args.property, out / target, args.workers)
            store(target, rows, args.property)
            rewrite_readme({target: rows}, args.property)  # after each: a long run keeps its work
    finally:
        if args.out is None:
            shutil.rmtree(out)


if __name__ == "__main__":
    main()
