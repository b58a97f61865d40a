"""Inline SVG charts for the report: matplotlib for the two data charts, a tiny emitter for the
many small pictures.

- :func:`speed_chart` (accuracy against speed) and :func:`sweep_chart` (violation rate against
  a swept parameter) are matplotlib figures saved as SVG with the Agg-independent SVG backend,
  ``svg.fonttype = 'none'`` (text stays text, files stay small), a fixed ``svg.hashsalt`` per
  chart (ids are deterministic, and distinct between the charts of one page: matplotlib's
  default salt is random "so that documents embedded in one page do not share ids") and no
  ``Date`` metadata, so a report is byte-for-byte reproducible from the same data
  (matplotlib's ``svg.*`` rcParams and ``savefig`` metadata). The XML prolog and the RDF
  metadata block are cut off: inline SVG in HTML needs neither, and the metadata holds URL
  attributes.
- :func:`histogram_svg` (one bound-tightness distribution) and :func:`geometry_svg` (one
  counterexample seen along its ray) are written directly: there are dozens of them per
  report, and a few hundred bytes each keeps the quick preset's report small.

Every label that comes from data is escaped (``html.escape`` here; matplotlib escapes its own
text, and ``$`` is escaped so a target name is never parsed as mathtext).
"""

from __future__ import annotations

import html
import io
import math
import re
from collections.abc import Sequence
from typing import Any

__all__ = ["geometry_svg", "histogram_svg", "speed_chart", "sweep_chart"]

_COLORS = (
    "#1f77b4",
    "#d62728",
    "#2ca02c",
    "#9467bd",
    "#ff7f0e",
    "#8c564b",
    "#e377c2",
    "#7f7f7f",
    "#bcbd22",
    "#17becf",
)


def _label(text: str) -> str:
    """A data string safe for matplotlib text (no mathtext)."""
    return str(text).replace("$", r"\$")


def _figure_svg(fig: Any, salt: str) -> str:
    import matplotlib

    with matplotlib.rc_context({"svg.fonttype": "none", "svg.hashsalt": salt}):
        buf = io.StringIO()
        fig.savefig(buf, format="svg", metadata={"Date": None}, bbox_inches="tight")
    import matplotlib.pyplot as plt

    plt.close(fig)
    text = buf.getvalue()
    text = text[text.index("<svg") :]
    text = re.sub(r"<metadata>.*?</metadata>", "", text, flags=re.S)
    return text.strip()


def _figure(width: float, height: float) -> tuple[Any, Any]:
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(width, height), dpi=72)
    ax.grid(True, which="major", alpha=0.3)
    return fig, ax


def speed_chart(points: Sequence[Any]) -> str | None:
    """Violation rate against rays per second, one point per target, Pareto front drawn.

    Targets without a violation are drawn on the floor line "none found" (a log axis has no
    zero) with an open marker; None when no target has both a speed and cases.
    """
    pts = [p for p in points if p.rays_per_second is not None and p.cases]
    if not pts:
        return None
    rates = [p.violations / p.cases for p in pts]
    nonzero = [r for r in rates if r > 0]
    floor = min(nonzero) / 10 if nonzero else 1e-6
    floor = min(floor, 0.1 / max(p.cases for p in pts))
    fig, ax = _figure(7.0, 4.2)
    for i, (p, r) in enumerate(zip(pts, rates, strict=True)):
        y = r if r > 0 else floor
        c = _COLORS[i % len(_COLORS)]
        ax.scatter(
            [p.rays_per_second],
            [y],
            s=60,
            color=c,
            zorder=3,
            facecolors=c if r > 0 else "white",
            edgecolors=c,
            linewidths=2,
        )
        ax.annotate(
            _label(p.label or p.target),
            (p.rays_per_second, y),
            textcoords="offset points",
            xytext=(6, 6),
            fontsize=9,
        )
    front = sorted((p for p in pts if p.pareto), key=lambda p: p.rays_per_second)
    if len(front) > 1:
        ax.plot(
            [p.rays_per_second for p in front],
            [max(p.violations / p.cases, floor) for p in front],
            color="#444",
            lw=1,
            ls="--",
            zorder=2,
            label="Pareto front",
        )
        ax.legend(loc="upper left", fontsize=8, frameon=False)
    ax.axhline(floor, color="#999", lw=0.8, ls=":")
    ax.text(
        0.99,
        floor,
        "none found (open markers)",
        transform=ax.get_yaxis_transform(),
        ha="right",
        va="bottom",
        fontsize=8,
        color="#666",
    )
    # Explicit padded limits, set before the log scales (which would otherwise autoscale):
    # one target alone gives identical limits and a matplotlib warning.
    speeds = [p.rays_per_second for p in pts]
    ax.set_xlim(min(speeds) / 3, max(speeds) * 3)
    ax.set_ylim(floor / 3, max([floor, *rates]) * 3)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("rays per second on the standard batch (median, higher is faster)")
    ax.set_ylabel("violation rate, intersector claims (lower is better)")
    return _figure_svg(fig, "robustray-speed")


def sweep_chart(sweep: Any, index: int) -> str:
    """Violation rate against the swept parameter, one curve per (target, property, precision).

    Filled markers have at least one violation, open markers none; the onset bracket's first
    failing value is marked with a dotted vertical line in the curve's colour.
    """
    fig, ax = _figure(7.0, 3.8)
    for i, c in enumerate(sweep.curves):
        color = _COLORS[i % len(_COLORS)]
        pts = sorted(c["points"], key=lambda p: p["value"])
        xs = [p["value"] for p in pts]
        ys = [(p["violations"] + p["crashed"]) / p["cases"] if p["cases"] else 0 for p in pts]
        label = f"{c['target']} · {c['property']}"
        if c.get("precision") and c["precision"] != "float32":
            label += f" ({c['precision']})"
        ax.plot(xs, ys, color=color, lw=1.5, label=_label(label))
        fails = [
            (x, y) for x, y, p in zip(xs, ys, pts, strict=True) if p["violations"] or p["crashed"]
        ]
        holds = [
            (x, y)
            for x, y, p in zip(xs, ys, pts, strict=True)
            if not (p["violations"] or p["crashed"])
        ]
        if fails:
            ax.scatter(*zip(*fails, strict=True), color=color, s=22, zorder=3)
        if holds:
            ax.scatter(
                *zip(*holds, strict=True), facecolors="white", edgecolors=color, s=22, zorder=3
            )
        onset = c["onset"]
        if onset["kind"] == "bracket":
            ax.axvline(onset["first_fail"], color=color, lw=1, ls=":")
    ax.set_xscale("log")
    if sweep.start > sweep.stop:
        ax.invert_xaxis()  # read left to right from the benign end, as the sweep walked
    ax.set_ylim(-0.03, 1.03)
    ax.set_xlabel(_label(sweep.label))
    ax.set_ylabel("violation rate")
    ax.legend(fontsize=8, frameon=False, loc="best")
    return _figure_svg(fig, f"robustray-sweep-{index}")


def histogram_svg(
    bins: Sequence[tuple[int, int]],
    extra: dict[str, int],
    *,
    title: str,
    tightness: bool,
    width: int = 300,
    height: int = 90,
) -> str:
    """A log2 histogram as bars: bin k counts 2^k <= x < 2^(k+1); bins k >= 0 are >= 1.

    ``extra`` adds labelled counts shown as text (zero, negative, NaN, inf) so that no value
    is silently left out of the picture.
    """
    esc = html.escape
    pad_l, pad_b, pad_t = 6, 18, 14
    parts = [
        f'<svg xmlns="http://www.w3.org/2000/svg" width="{width}" height="{height}" '
        f'viewBox="0 0 {width} {height}" role="img" aria-label="{esc(title)}">',
        f"<title>{esc(title)}</title>",
    ]
    if bins:
        lo, hi = bins[0][0], bins[-1][0]
        if tightness:
            lo, hi = min(lo, -1), max(hi, 0)
        n = hi - lo + 1
        top = max(c for _, c in bins)
        w = (width - 2 * pad_l) / n
        plot_h = height - pad_b - pad_t
        for k, c in bins:
            # sqrt scale: a single case in a far bin stays visible next to a large bin
            h = max(1.5, plot_h * math.sqrt(c / top))
            x = pad_l + (k - lo) * w
            color = "#d62728" if tightness and k >= 0 else "#1f77b4"
            parts.append(
                f'<rect x="{x:.1f}" y="{pad_t + plot_h - h:.1f}" '
                f'width="{max(w - 1, 1):.1f}" height="{h:.1f}" fill="{color}">'
                f"<title>2^{k} &lt;= x &lt; 2^{k + 1}: "
                f"{c}</title></rect>"
            )
        if tightness:
            x1 = pad_l + (0 - lo) * w
            parts.append(
                f'<line x1="{x1:.1f}" y1="{pad_t - 4}" x2="{x1:.1f}" '
                f'y2="{height - pad_b}" stroke="#000" stroke-dasharray="3,2"/>'
            )
            anchor = "end" if x1 > width / 2 else "start"
            parts.append(
                f'<text x="{x1 + (-2 if anchor == "end" else 2):.1f}" y="{pad_t - 4}" '
                f'font-size="9" text-anchor="{anchor}">bound (x = 1)</text>'
            )
        parts.append(f'<text x="{pad_l}" y="{height - 5}" font-size="9">2^{lo}</text>')
        parts.append(
            f'<text x="{width - pad_l}" y="{height - 5}" font-size="9" '
            f'text-anchor="end">2^{hi + 1}</text>'
        )
    else:
        parts.append(
            f'<text x="{pad_l}" y="{height / 2:.0f}" font-size="10">no positive finite '
            "values</text>"
        )
    notes = [f"{esc(k)}: {v}" for k, v in extra.items() if v]
    if notes:
        parts.append(
            f'<text x="{width / 2:.0f}" y="{height - 5}" font-size="9" '
            f'text-anchor="middle">{"; ".join(notes)}</text>'
        )
    parts.append("</svg>")
    return "".join(parts)


def _sub(a, b):
    return [a[0] - b[0], a[1] - b[1], a[2] - b[2]]


def _dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _cross(a, b):
    return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]


def _unit(a):
    n = math.sqrt(_dot(a, a))
    return [x / n for x in a]


def geometry_svg(geom: dict[str, Any], *, title: str, size: int = 220) -> str:
    """The scene seen along the ray: triangles projected on the plane normal to the ray
    direction, the ray itself a cross at the centre. Two panels: the whole scene, and a zoom
    onto the ray's neighbourhood (4x the distance from the ray to the nearest projected edge).

    Display only, in float64 (the exact inputs are in the table beside it).
    """
    esc = html.escape
    d = _unit(geom["direction"])
    o = geom["origin"]
    helper = [1.0, 0.0, 0.0] if abs(d[0]) < 0.9 else [0.0, 1.0, 0.0]
    u = _unit(_cross(d, helper))
    v = _cross(d, u)
    pts = [(_dot(_sub(p, o), u), _dot(_sub(p, o), v)) for p in geom["vertices"]]
    tris = [[pts[i] for i in f] for f in geom["faces"]]

    def seg_dist(a, b):
        ax_, ay = a
        bx, by = b
        dx, dy = bx - ax_, by - ay
        L = dx * dx + dy * dy
        t = 0.0 if L == 0 else max(0.0, min(1.0, -(ax_ * dx + ay * dy) / L))
        return math.hypot(ax_ + t * dx, ay + t * dy)

    near = min((seg_dist(t[i], t[(i + 1) % 3]) for t in tris for i in range(3)), default=0.0)
    extent = max((max(abs(x), abs(y)) for x, y in pts), default=1.0) or 1.0
    zoom = near * 4 if near > 0 else extent * 1e-3
    zoom = min(zoom, extent)
    panels = [("whole scene", extent * 1.1), (f"zoom: half-width {zoom:.3g}", zoom)]
    w = 2 * size + 10
    out = [
        f'<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{size + 16}" '
        f'viewBox="0 0 {w} {size + 16}" role="img" aria-label="{esc(title)}">',
        f"<title>{esc(title)}</title>",
    ]
    for j, (name, half) in enumerate(panels):
        x0 = j * (size + 10)
        # A nested <svg> clips what falls outside its panel (a <g> would not).
        out.append(
            f'<svg x="{x0}" y="0" width="{size}" height="{size + 16}" '
            f'viewBox="0 0 {size} {size + 16}"><rect width="{size}" height="{size}" '
            'fill="#fafafa" stroke="#ccc"/>'
        )
        s = size / (2 * half)
        for k, t in enumerate(tris):
            coords = " ".join(f"{size / 2 + x * s:.2f},{size / 2 - y * s:.2f}" for x, y in t)
            color = _COLORS[k % len(_COLORS)]
            out.append(
                f'<polygon points="{coords}" fill="{color}" fill-opacity="0.25" '
                f'stroke="{color}" stroke-width="1"/>'
            )
        c = size / 2
        out.append(
            f'<path d="M{c - 6},{c - 6}L{c + 6},{c + 6}M{c - 6},{c + 6}L{c + 6},{c - 6}" '
            'stroke="#000" stroke-width="2"/>'
        )
        out.append(f'<text x="4" y="{size + 12}" font-size="10">{esc(name)}</text></svg>')
    out.append("</svg>")
    return "".join(out)
