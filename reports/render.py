"""``render(results_dir, out_file)``: one self-contained HTML report and its JSON twin.

Data first (:mod:`reports.data`), then HTML: the jinja2 template ``templates/report.html``
(which extends ``templates/base.html``, the head and stylesheet it shares with the survey page)
is loaded from the package (:func:`page_template`) and rendered with autoescaping ON, so every
string that comes from a target or a file is escaped; the only markup passed through unescaped
is the SVG this package generates (:mod:`reports.charts`, which escapes its own labels) and the
JSON island, written with ``<``, ``>`` and ``&`` as ``\\u`` escapes so that no data can close
the ``<script>`` element. The page is written as ASCII with ``xmlcharrefreplace``
(coverage.py's ``write_html`` habit), holds its CSS, SVG and a few lines of optional JS inline,
and makes no network request (no CDN, no fetch, no external reference): it opens from
``file://``.

The JSON twin (``<out>.json``, ``report.json`` by default) holds the same data as the island:
``format_version`` (:data:`reports.data.FORMAT_VERSION`), the stored ``summary`` verbatim,
the verdict rows with their display text, counterexamples, metrics, speed points, sweeps and
the environment.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import os
import shutil
from pathlib import Path
from typing import Any

from markupsafe import Markup

from harness.results import ResultsError

from . import charts
from .data import FORMAT_VERSION, ReportData, fmt_rate, fmt_up, load_report_data

__all__ = ["REPORT_NAME", "build_html", "page_template", "render", "twin_data", "write_report"]

#: File names written into a results directory by :func:`write_report`.
REPORT_NAME = "report.html"


def page_template(name: str) -> Any:
    """The Jinja template ``templates/<name>`` of a report page (each page extends
    ``base.html``, the shared head and stylesheet), with the formatters the pages use."""
    import jinja2

    env = jinja2.Environment(
        loader=jinja2.PackageLoader("reports"),
        autoescape=True,
        undefined=jinja2.StrictUndefined,
        trim_blocks=True,
        lstrip_blocks=True,
    )
    env.globals.update(
        fmt_up=fmt_up,
        fmt_rate=fmt_rate,
        fmt_int=lambda n: f"{int(n):,}",
        fmt_json=lambda v: json.dumps(v, indent=1, sort_keys=True),
    )
    return env.get_template(name)


def twin_data(data: ReportData) -> dict[str, Any]:
    """The JSON twin / data island: plain JSON of the report's data."""

    def plain(obj: Any) -> Any:
        if dataclasses.is_dataclass(obj):
            out = {f.name: plain(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
            for prop in ("display", "rate", "replay_original", "score"):
                if isinstance(getattr(type(obj), prop, None), property):
                    out[prop] = plain(getattr(obj, prop))
            return out
        if isinstance(obj, dict):
            return {str(k): plain(v) for k, v in obj.items()}
        if isinstance(obj, (list, tuple)):
            return [plain(v) for v in obj]
        if isinstance(obj, float) and obj != obj:
            return "nan"
        if isinstance(obj, float) and obj in (float("inf"), float("-inf")):
            return "inf" if obj > 0 else "-inf"
        return obj

    body = plain(data)
    body.pop("summary")
    return {"format_version": FORMAT_VERSION, "summary": data.summary, "report": body}


def _island(value: Any) -> Markup:
    text = json.dumps(value, ensure_ascii=True, sort_keys=True, allow_nan=False)
    text = text.replace("<", "\\u003c").replace(">", "\\u003e").replace("&", "\\u0026")
    return Markup(text)


def build_html(data: ReportData) -> str:
    """The report page for ``data`` (a str of ASCII characters)."""
    matrix = {(r.prop, r.target): r for r in data.rows}
    tight = [(i, m) for i, m in enumerate(data.metrics) if m.tightness]
    other = [(i, m) for i, m in enumerate(data.metrics) if not m.tightness]
    hist = {}
    for i, m in enumerate(data.metrics):
        hist[i] = Markup(
            charts.histogram_svg(
                m.bins,
                {
                    "zero": m.zero,
                    "negative": m.neg,
                    "NaN": m.nan,
                    "+inf": m.pos_inf,
                    "-inf": m.neg_inf,
                },
                title=f"{m.prop} {m.name} on {data.label(m.target)}",
                tightness=m.tightness,
            )
        )
    geo = {
        (i, f.name): Markup(
            charts.geometry_svg(
                f.geometry,
                title=f"{c.prop} on {c.label or c.target} ({f.name}): the scene seen along the ray",
            )
        )
        for i, c in enumerate(data.counterexamples)
        for f in c.forms
        if f.geometry is not None
    }
    speed_svg = charts.speed_chart(data.speed)
    sweep_svgs = [Markup(charts.sweep_chart(s, i)) for i, s in enumerate(data.sweeps)]
    html = page_template("report.html").render(
        d=data,
        matrix=matrix,
        tight=tight,
        other=other,
        hist=hist,
        geo=geo,
        speed_svg=Markup(speed_svg) if speed_svg else None,
        sweep_svgs=sweep_svgs,
        island=_island(twin_data(data)),
    )
    return html.encode("ascii", "xmlcharrefreplace").decode("ascii")


def render(
    results_dir: str | os.PathLike[str], out_file: str | os.PathLike[str] | None = None
) -> Path:
    """Write the report of ``results_dir`` to ``out_file`` (default ``<dir>/report.html``)
    and its JSON twin beside it (same name, ``.json``); return the HTML path.

    A half-written file is never left behind: both are written to temporary names and
    renamed, and a write that fails (a full disk, a read-only directory) removes its
    temporary file and raises :class:`~harness.results.ResultsError` naming the file and
    what to do.
    """
    data = load_report_data(results_dir)
    out = Path(out_file) if out_file is not None else Path(results_dir) / REPORT_NAME
    page = build_html(data)
    twin = json.dumps(twin_data(data), indent=1, sort_keys=True, allow_nan=False)
    for path, text in ((out.with_suffix(".json"), twin + "\n"), (out, page)):
        tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
        try:
            out.parent.mkdir(parents=True, exist_ok=True)
            tmp.write_text(text, encoding="ascii", errors="xmlcharrefreplace")
            os.replace(tmp, path)
        except OSError as exc:
            with contextlib.suppress(OSError):
                tmp.unlink(missing_ok=True)
            raise ResultsError(
                f"cannot write the report {path}: {exc.strerror or exc}; free space or choose "
                f"a writable place, then run: robustray report {results_dir} [-o FILE]"
            ) from exc
    return out


def write_report(
    results_dir: str | os.PathLike[str], copy_to: str | os.PathLike[str] | None = None
) -> Path:
    """``render(results_dir)`` into ``<dir>/report.html`` (what ``robustray campaign``
    calls); with ``copy_to``, the page is also copied there (``robustray verify --html``).
    Returns the path of the page in the results directory."""
    out = render(results_dir)
    if copy_to is not None and Path(copy_to) != out:
        try:
            shutil.copyfile(out, copy_to)
        except OSError as exc:
            raise ResultsError(
                f"cannot copy the report to {copy_to}: {exc.strerror or exc}; it is in {out}"
            ) from exc
    return out
