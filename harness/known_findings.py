"""Documented findings, by the (property, target) rows they explain.

A campaign on robustray's own target fails by design: the exact oracle refutes several of
pbrt's faithful routines (docs/findings.md). A user reading a verdict needs to tell those
rows from a new failure. This table names, for a property and a built-in target, the
findings.md sections that explain violations of it. The labels follow behaviour, not names:
a row of any target whose every counterexample a built-in target answers bit for bit the
same (``same_answers.json``, :mod:`harness.campaign.sameanswers`) gets that built-in
target's labels too, so a wrapper of Embree under another name is labelled as Embree. It is
an annotation and nothing more: it never changes a status, a count or an exit code, and a
labelled row still lists every counterexample (a new defect in the same property would show
there). The labels are shown by the report and the campaign's closing table;
`tests/unit/test_known_findings.py` checks that every section named here exists in
docs/findings.md.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from harness.results import PropertyRow

__all__ = ["FINDINGS_DOC", "KNOWN", "KnownFinding", "known_for", "known_lines"]

#: Where the findings are written up.
FINDINGS_DOC = "docs/findings.md"


@dataclass(frozen=True)
class KnownFinding:
    """One documented finding: the rows it explains and where it is written up.

    ``section`` is a heading of docs/findings.md (without the leading #'s); ``item``, when
    set, is the bold lead of a numbered item inside that section.
    """

    properties: tuple[str, ...]
    targets: tuple[str, ...]
    summary: str
    section: str
    item: str | None = None

    def where(self) -> str:
        """Where the finding is written up: the findings document, section and item."""
        ref = f'{FINDINGS_DOC}, "{self.section}"'
        return f'{ref}, item "{self.item}"' if self.item else ref


_INTERSECTOR = (
    "Intersector-level properties and `robustray verify` (harness/properties/intersector.py)"
)

#: Every documented finding that explains violations of a built-in target.
KNOWN: tuple[KnownFinding, ...] = (
    KnownFinding(
        ("tri.interior_hit", "tri.nearest", "tri.watertight_edge", "tri.watertight_vertex"),
        ("robustray",),
        "pbrt's deltaT mixes units: with short directions it exceeds t and real hits are rejected",
        _INTERSECTOR,
        "pbrt's deltaT mixes units, so pbrt's kernel rejects plain interior hits and leaks at",
    ),
    KnownFinding(
        ("mesh.no_leak",),
        ("robustray",),
        "pbrt's float32 kernel misses rays exactly through a vertex whose only accepted face "
        "is seen edge-on (2 in 10^6 on pbrt's Watertight sphere)",
        "pbrt's float32 watertight triangle test misses a ray through a vertex from inside",
    ),
    KnownFinding(
        ("tri.p_error",),
        ("robustray",),
        "pbrt's p_error bounds the distance to the plane, not to the exact hit point",
        "intersect_triangle p_error: it bounds the distance to the plane, not to the exact "
        "hit point",
    ),
    KnownFinding(
        ("tri.tmax",),
        ("robustray",),
        "pbrt's range test accepts hits up to deltaT beyond tmax",
        "Triangle: hits beyond tmax",
    ),
    KnownFinding(
        ("box.conservative",),
        ("robustray",),
        "pbrt's IntersectP misses a box entered at exactly t = tmax",
        "intersect_box: a box entered at exactly t = tmax can be missed",
    ),
    KnownFinding(
        ("box.conservative",),
        ("robustray",),
        "pbrt's precomputed box test loses rays lying in a face plane (0 * inf)",
        "pbrt BVH traversal loses every hit of a ray lying in a node's x face plane (d.x = +-0)",
    ),
    KnownFinding(
        ("interval.enclosure",),
        ("robustray",),
        "pbrt-v4 Interval DifferenceOfProducts picks the wrong endpoints with mixed signs",
        "pbrt-v4 Interval DifferenceOfProducts is not an enclosure with mixed signs",
    ),
    KnownFinding(
        ("interval.enclosure",),
        ("robustray",),
        "pbrt's one-ulp nudge of Sin/Cos/ACos fails with numpy's float32 libm",
        "numpy's float32 sin, cos, arccos are not correctly rounded: pbrt's one-ulp nudge fails",
    ),
    KnownFinding(
        ("interval.enclosure",),
        ("robustray",),
        "pbrt-v4 Cos(Interval) misses the maximum at 2 pi",
        "pbrt-v4 Cos(Interval) misses the maximum at 2*pi (float64 builds)",
    ),
    KnownFinding(
        ("interval.enclosure",),
        ("robustray",),
        "pbrt-v4 Sin(Interval) drops a negative low",
        "pbrt-v4 Sin(Interval) drops a negative low",
    ),
    KnownFinding(
        ("sphere.t_bound",),
        ("robustray",),
        "pbrt-v3 Sphere's t interval is not an enclosure",
        "pbrt-v3 Sphere's t interval is not an enclosure, even far from tangency",
    ),
    KnownFinding(
        ("sphere.t_bound",),
        ("robustray",),
        "pbrt-v3 Sphere reports hits beyond tMax",
        "pbrt-v3 Sphere reports hits beyond tMax",
    ),
    KnownFinding(
        ("sphere.p_error",),
        ("robustray",),
        "pbrt's pole fix x = 1e-5 r moves the point out of its float64 pError box",
        "pbrt's pole fix x = 1e-5 r breaks the gamma(5) pError bound in double precision",
    ),
    KnownFinding(
        ("sphere.p_error",),
        ("robustray",),
        "pbrt-v3 Sphere reports a hit with a NaN point when its root lands on the centre",
        "pbrt-v3 Sphere reports a hit with a NaN point when its root lands on the centre",
    ),
    KnownFinding(
        ("tri.t_bound", "tri.p_error.corrected"),
        ("robustray",),
        "pbrt's deltaT assumes |d| <= 1: long directions exceed it",
        "Triangle: deltaT is not an upper bound for long directions",
    ),
    KnownFinding(
        ("efloat.enclosure",),
        ("robustray",),
        "pbrt-v3 EFloat division by an interval touching 0 gives NaN for 0/0",
        "Quirks reproduced, not defects",
    ),
    KnownFinding(
        ("ray.nonfinite",),
        ("robustray",),
        "pbrt's tmax test is false for a NaN tmax, so a NaN ray can hit",
        "Targets (harness/targets)",
        "robustray's own target (pbrt's kernel) hits with a NaN tmax.",
    ),
    KnownFinding(
        ("tri.watertight_vertex",),
        ("embree",),
        "Embree's robust mode has pinholes at surrounded vertices",
        _INTERSECTOR,
        "Embree robust mode has pinholes at surrounded vertices: 450 of 100,000 rays (0.45%)",
    ),
    KnownFinding(
        ("mesh.no_leak",),
        ("embree",),
        "Embree (robust) leaks rays exactly through a vertex of a closed mesh",
        "Embree (robust mode) leaks rays that pass exactly through a vertex of a closed mesh",
    ),
    KnownFinding(
        ("tri.behind_origin",),
        ("embree", "embree-fast"),
        "Embree's ray interval is closed at tnear = 0: hits at exactly t = 0",
        _INTERSECTOR,
        "Embree reports hits at exactly t = 0",
    ),
    KnownFinding(
        ("tri.t_accuracy",),
        ("embree", "embree-fast"),
        "Embree's t on sliver triangles is far off the problem's conditioning",
        _INTERSECTOR,
        "Embree's t on sliver triangles is up to 7,900 x the problem's conditioning off",
    ),
    KnownFinding(
        (
            "tri.watertight_edge",
            "tri.watertight_vertex",
            "mesh.no_leak",
            "tri.interior_hit",
            "tri.nearest",
            "tri.t_accuracy",
            "tri.degenerate",
        ),
        ("mt32",),
        "naive float32 Moller-Trumbore (absolute epsilons) is not watertight",
        _INTERSECTOR,
        "`mt32` (Moller-Trumbore, det epsilon 1e-8, t epsilon 1e-6)",
    ),
    KnownFinding(
        ("tri.behind_origin",),
        ("mt64",),
        "Moller-Trumbore in float64 hits its own face from a vertex (t about 1e-18)",
        _INTERSECTOR,
        "`mt32` (Moller-Trumbore, det epsilon 1e-8, t epsilon 1e-6)",
    ),
)


def known_for(prop: str, target: str, like: Iterable[str] = ()) -> list[KnownFinding]:
    """The documented findings that explain violations of ``prop`` on built-in ``target``,
    or on any of the built-in targets ``like`` (those that answer its counterexamples the
    same way).

    ``target`` is the target's spec as a campaign records it; a property id's ``.corrected``
    or other variant suffix does not match its faithful id. A corrected property has a known
    finding only where one is listed for it by name: ``tri.p_error.corrected``, whose point
    box is built from pbrt's deltaT.
    """
    names = {target, *like}
    return [k for k in KNOWN if prop in k.properties and names & set(k.targets)]


def known_lines(rows: Iterable[PropertyRow]) -> list[str]:
    """Lines for a campaign's closing table: each violated row with documented findings.

    Empty when no violated row has one. ``rows`` are a summary's
    (:attr:`harness.results.Summary.rows`).
    """
    out = []
    for row in rows:
        found = row.known_findings() if row.status == "fail" else []
        if found:
            out.append(f"  {row.id} on {row.target}: " + "; ".join(k.summary for k in found))
    if out:
        out.insert(
            0,
            f"documented findings ({FINDINGS_DOC}) explain violations of this kind "
            "(read the counterexamples before assuming the documented cause):",
        )
    return out
