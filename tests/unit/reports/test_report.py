"""The HTML report built from a real small campaign: structure, data island, escaping,
offline-ness, a real browser, size; and the display-honesty formatters."""

from __future__ import annotations

import json
import re
import shutil
import subprocess
import zlib
from html.parser import HTMLParser
from pathlib import Path

import pytest
from click.testing import CliRunner

from harness.cli import main
from reports.data import fmt_rate, fmt_up, load_report_data
from reports.render import render

EVIL = "<script>alert(1)</script>"

_URL_ATTRS = {"src", "href", "xlink:href", "action", "poster", "data"}
_NAMESPACES = {"http://www.w3.org/2000/svg", "http://www.w3.org/1999/xlink"}


class _Page(HTMLParser):
    """Collects tags, attributes, script bodies and text (coverage's HtmlReportParser habit)."""

    def __init__(self) -> None:
        super().__init__(convert_charrefs=True)
        self.tags: list[tuple[str, dict[str, str | None]]] = []
        self.stack: list[str] = []
        self.scripts: list[tuple[dict[str, str | None], str]] = []
        self.text: list[str] = []
        self._script: dict[str, str | None] | None = None
        self.charts: dict[str, int] = {}  # id or class of a chart div -> SVGs directly in it
        self._chart: list[str | None] = []

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        self.tags.append((tag, a))
        if tag == "script":
            self._script = a
            self.scripts.append((a, ""))
        if tag == "div":
            cls = a.get("class") or ""
            self._chart.append(f"{a.get('id') or ''}#{len(self.tags)}" if "chart" in cls else None)
        if tag == "svg" and self._chart and self._chart[-1] and "svg" not in self.stack:
            self.charts[self._chart[-1]] = self.charts.get(self._chart[-1], 0) + 1
        if tag not in (
            "meta",
            "br",
            "input",
            "link",
            "img",
            "path",
            "rect",
            "line",
            "use",
            "polygon",
            "circle",
        ):
            self.stack.append(tag)

    def handle_endtag(self, tag):
        if tag == "div" and self._chart:
            self._chart.pop()
        if tag == "script":
            self._script = None
        while self.stack:
            if self.stack.pop() == tag:
                break

    def handle_startendtag(self, tag, attrs):
        self.tags.append((tag, dict(attrs)))

    def handle_data(self, data):
        if self._script is not None:
            a, body = self.scripts[-1]
            self.scripts[-1] = (a, body + data)
        else:
            self.text.append(data)


def _parse(path: Path) -> _Page:
    __tracebackhide__ = True
    p = _Page()
    p.feed(path.read_text(encoding="ascii"))
    p.close()
    return p


@pytest.fixture(scope="module")
def report(results) -> Path:
    return render(results)


def test_report_structure(report, results):
    page = _parse(report)
    ids = {a.get("id") for _, a in page.tags}
    for table in ("verdict-table", "entries-table", "tightness-table", "speed-table"):
        assert table in ids
    sweep_tables = [a for t, a in page.tags if t == "table" and a.get("class") == "sweep-table"]
    assert len(sweep_tables) == 1
    # One SVG per chart: the speed chart and the one sweep chart.
    assert list(page.charts.values()) == [1, 1], page.charts
    summary = json.loads((results / "summary.json").read_text())
    text = " ".join(page.text)
    for row in summary["properties"]:
        assert row["id"] in text
    # Every violated row says so with its exact count; "held" only where every case held.
    data = load_report_data(results)
    for r in data.rows:
        assert (r.display == "held") == (
            r.status == "pass" and r.violations == 0 and r.undecided == 0 and r.cases > 0
        )
    violated = [r for r in data.rows if r.status == "fail"]
    assert violated, "the plugin property must find violations on mt32 (grazing, tiny)"
    for r in violated:
        assert f"{r.violations:,} / {r.cases:,}" in text
    # Counterexamples: replay command and the exact inputs in hex.
    assert data.counterexamples
    for cx in data.counterexamples:
        assert cx.replay in text
        assert any(h.startswith(("0x", "-0x")) for _, _, vals in cx.inputs for h, _ in vals)
    # Tightness metric of every target that hit something.
    assert any(m.tightness for m in data.metrics)
    # JSON twin beside the HTML.
    twin = json.loads(report.with_suffix(".json").read_text())
    assert twin["format_version"] == 1 and twin["summary"] == summary


def test_json_island_matches_summary(report, results):
    page = _parse(report)
    islands = [body for a, body in page.scripts if a.get("type") == "application/json"]
    assert len(islands) == 1
    island = json.loads(islands[0])
    assert island["summary"] == json.loads((results / "summary.json").read_text())
    assert island == json.loads(report.with_suffix(".json").read_text())


def test_target_name_and_odd_strings_render_as_text(results_copy):
    cx_dir = results_copy / "counterexamples"
    odd = '</script><img src=x onerror="alert(2)"> & "quotes" \u2603 \u00fc'
    for p in cx_dir.glob("*.json"):
        cx = json.loads(p.read_text())
        cx["target_answer"] = {"note": odd}
        cx["replay"] = f"robustray replay {odd}"
        p.write_text(json.dumps(cx))
    out = render(results_copy)
    raw = out.read_text(encoding="ascii")  # ASCII: non-ASCII became character references
    page = _parse(out)
    assert EVIL not in raw and "<img" not in raw
    assert not [a for t, a in page.tags if t == "img"]
    # Two script elements only: the data island and the page's own sorting code.
    assert len(page.scripts) == 2
    text = "".join(page.text)
    assert EVIL in text  # shown, as text
    assert "robustray replay </script><img" in text and "\u2603" in text
    island = json.loads(next(b for a, b in page.scripts if a.get("type") == "application/json"))
    assert any(EVIL == r["target"] for r in island["summary"]["properties"])


def test_offline_no_external_reference(report):
    raw = report.read_text(encoding="ascii")
    page = _parse(report)
    for tag, attrs in page.tags:
        for k, v in attrs.items():
            if k in _URL_ATTRS and v is not None:
                assert v.startswith("#"), (tag, k, v)
            if k.startswith("xmlns"):
                assert v in _NAMESPACES, (tag, k, v)
            if k == "style" and v:
                assert "url(" not in v or "url(#" in v
    for m in re.finditer(r"url\(\s*['\"]?([^)'\"]*)", raw):
        assert m.group(1).startswith("#"), m.group(0)
    assert "@import" not in raw and "fetch(" not in raw and "XMLHttpRequest" not in raw
    assert "<link" not in raw and "<iframe" not in raw


def _png_pixels_vary(png: bytes) -> bool:
    """Decode a PNG (zlib over the IDAT chunks) and tell whether its scanlines differ."""
    assert png[:8] == b"\x89PNG\r\n\x1a\n"
    pos, idat = 8, b""
    while pos < len(png):
        n = int.from_bytes(png[pos : pos + 4], "big")
        kind = png[pos + 4 : pos + 8]
        if kind == b"IDAT":
            idat += png[pos + 8 : pos + 8 + n]
        pos += 12 + n
    raw = zlib.decompress(idat)
    # Filtered scanlines: a uniform image compresses to identical rows; count distinct bytes.
    return len(set(raw[1000:2_000_000])) > 8


@pytest.mark.browser
def test_real_browser_renders_from_file_url(report, tmp_path):
    chromium = shutil.which("chromium") or shutil.which("chromium-browser")
    if chromium is None:
        pytest.skip("chromium is not installed (apt-get install -y chromium; .ci/run does it)")
    flags = [
        chromium,
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--no-first-run",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        f"--user-data-dir={tmp_path / 'profile'}",
    ]
    url = report.resolve().as_uri()
    shot = tmp_path / "shot.png"
    subprocess.run(
        [*flags, "--window-size=1280,1600", f"--screenshot={shot}", url],
        capture_output=True,
        timeout=120,
        check=True,
    )
    assert _png_pixels_vary(shot.read_bytes()), "the screenshot is blank"
    dom = subprocess.run(
        [*flags, "--dump-dom", url], capture_output=True, timeout=120, check=True, text=True
    ).stdout
    assert 'id="verdict-table"' in dom and "rtest.must_hit" in dom


def test_quick_preset_report_size_and_cli(results, tmp_path):
    out = tmp_path / "r.html"
    res = CliRunner().invoke(main, ["report", str(results), "-o", str(out)], catch_exceptions=False)
    assert res.exit_code == 0, res.output
    assert out.stat().st_size < 2_000_000 and out.with_suffix(".json").exists()
    bad = CliRunner().invoke(main, ["report", str(tmp_path)], catch_exceptions=False)
    assert bad.exit_code == 1 and "summary.json" in bad.output


def test_display_never_hides_a_violation():
    assert fmt_rate(0, 10) == "0%" and fmt_rate(10, 10) == "100%"
    for v, n in [(1, 10**9), (1, 3), (10**9 - 1, 10**9), (1, 10**18)]:
        text = fmt_rate(v, n).rstrip("%")
        assert float(text) != 0 and float(text) != 100
    for x in [1.0000001, 1 + 2**-52, 0.99999, 0.6, 3.3333, 12345.678, 2.5e-7]:
        shown = float(fmt_up(x))
        assert shown >= x
        assert (shown > 1) == (x > 1) and (shown < 1) == (x < 1)
    assert fmt_up(1.0) == "1" and fmt_up(None) == "n/a"


def test_a_sweep_curve_with_points_that_gave_no_answer_says_so(results_copy):
    """An onset read across errored points, or "no violation" over a curve whose points
    errored, is shown with how many points gave no answer, never as a clean curve."""
    from harness.campaign.sweep import curve_onset

    path = results_copy / "sweep.json"
    data = json.loads(path.read_text())
    curve = data["sweeps"]["grazing_angle"]["curves"][0]
    for pt in curve["points"][:2]:
        pt.update(cases=0, violations=0, errors=["TypeError: planted by the test"])
    curve["onset"] = curve_onset(curve["points"])
    assert curve["onset"]["unanswered"] == 2
    path.write_text(json.dumps(data))
    html = render(results_copy).read_text()
    n = len(curve["points"])
    assert f"(2 of {n} points gave no answer)" in html


def test_curve_onset_counts_the_points_that_gave_no_answer():
    from harness.campaign.sweep import curve_onset

    def pt(value, cases, violations, errors=()):
        return {
            "value": value,
            "cases": cases,
            "violations": violations,
            "crashed": 0,
            "errors": list(errors),
        }

    errored = pt(1.0, 0, 0, ["boom"])
    assert curve_onset([errored, pt(0.1, 10, 2)]) == {
        "kind": "at_start",
        "last_pass": None,
        "first_fail": 0.1,
        "unanswered": 1,
    }
    assert curve_onset([pt(1.0, 10, 0), errored, pt(0.01, 10, 0)]) == {
        "kind": "none",
        "last_pass": 0.01,
        "first_fail": None,
        "unanswered": 1,
    }
    assert curve_onset([pt(1.0, 10, 0), pt(0.1, 10, 3)])["unanswered"] == 0
