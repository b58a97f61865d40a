"""Replay one stored counterexample (``robustray replay FILE``) and show both answers.

A counterexample file holds the case as it was generated (``original_case``) and as it was
shrunk (``case``); the shrunk form is replayed unless ``original`` is asked for (``robustray
replay FILE --original``). Either form shows the rays the target received and, for a
property with a score, the violation's score.

The case runs in a worker process, as in the campaign, so a case that crashes or hangs the
target is reported as such (exit 2) instead of killing the caller. Exit codes: 2 the case
still violates (or still crashes / hangs), 0 it now holds, 3 the target is unusable, 1 the
file is not a counterexample (or the check raised).
"""

from __future__ import annotations

import json
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from harness.campaign.pool import Event, Pool
from harness.campaign.registry import import_plugins
from harness.exitcodes import ERR, OK, TARGET_UNUSABLE, VIOLATIONS
from harness.properties import BatchOutcome, get_property
from harness.results import read_json
from robustray.errors import InvalidArgument, RobustRayError

__all__ = [
    "Counterexample",
    "Outcome",
    "load_counterexample",
    "rays_text",
    "replay",
    "side_by_side",
]

# Widest oracle column before a value gets a line of its own (the target's answer then goes
# on the next line): one long value, e.g. a mesh's per-face list, must not widen every line.
_COLUMN = 56


def _flatten(value: Any, prefix: str = "") -> list[tuple[str, str]]:
    if isinstance(value, dict):
        out = []
        for k, v in value.items():
            out += _flatten(v, f"{prefix}.{k}" if prefix else str(k))
        return out or [(prefix, "{}")]
    if isinstance(value, list) and value and all(isinstance(v, dict) for v in value):
        # One line per element (e.g. per face), not one line for the whole list.
        return [(f"{prefix}[{i}]", json.dumps(v)) for i, v in enumerate(value)]
    return [(prefix, json.dumps(value) if not isinstance(value, str) else value)]


def side_by_side(oracle: dict[str, Any], answer: dict[str, Any]) -> str:
    """The two answers in two columns, one key per line (keys of either side)."""
    left, right = dict(_flatten(oracle)), dict(_flatten(answer))
    keys = list(dict.fromkeys([*left, *right]))
    w_key = max([len(k) for k in keys] + [3])
    w_left = max([len(v) for v in left.values() if len(v) <= _COLUMN] + [6])
    lines = [f"{'key':<{w_key}}  {'oracle':<{w_left}}  target", "-" * (w_key + w_left + 12)]
    for k in keys:
        a, b = left.get(k, ""), right.get(k, "")
        mark = "" if a == b or not a or not b else "   <- differs"
        if len(a) > w_left:
            lines.append(f"{k:<{w_key}}  {a}")
            if b:
                lines.append(f"{'':<{w_key}}  {'':<{w_left}}  {b}{mark}")
        else:
            lines.append(f"{k:<{w_key}}  {a:<{w_left}}  {b}{mark}")
    return "\n".join(lines)


def rays_text(calls: list[dict[str, Any]]) -> list[str]:
    """The rays the target received, one line per ray of each call, exact (hex)."""
    lines = []
    for k, c in enumerate(calls):
        o, d, t = (c[key]["hex"] for key in ("origins", "directions", "tmax"))
        n = len(t)
        lines.append(f"call {k + 1}: {c['method']} on {n} ray{'s' if n != 1 else ''}")
        for i in range(n):
            oi, di = ", ".join(o[3 * i : 3 * i + 3]), ", ".join(d[3 * i : 3 * i + 3])
            lines.append(f"  o = ({oi})  d = ({di})  tmax = {t[i]}")
    return (["", "rays the target received:", *lines]) if lines else []


def _inputs(case: dict[str, Any]) -> str:
    """The case's input arrays, exact (hex) with the decimal beside, one line per array."""
    lines = ["inputs (exact):"]
    for name, arr in (case.get("arrays") or {}).items():
        if "hex" in arr:
            vals = [
                f"{h} ({d})"
                for h, d in zip(arr["hex"], arr.get("decimal", arr["hex"]), strict=False)
            ]
        else:
            vals = [str(v) for v in arr.get("values", [])]
        shown = ", ".join(vals[:12]) + (f", ... ({len(vals)} values)" if len(vals) > 12 else "")
        lines.append(f"  {name} {tuple(arr.get('shape', ()))}: {shown}")
    return "\n".join(lines)


@dataclass
class Counterexample:
    """A counterexample file, ready to replay: ``prop_id`` is the property the case runs
    under (for a stored crash or hang, the property whose batch crashed); ``original`` says
    whether the case as generated is replayed instead of the shrunk one."""

    data: dict[str, Any]
    prop_id: str
    job: dict[str, Any]
    plugins: list[str]
    original: bool = False

    def describe(self) -> str:
        """Property, target, family, precision, claim, which form is replayed and its exact
        inputs."""
        d = self.data
        role = d.get("role", "first")
        form = "the original case (before shrinking)" if self.original else "the shrunk case"
        if not d.get("shrunk"):
            form = "the case (it was not shrunk)"
        lines = [
            f"{d['property']} on {d['target']} ({d['family']}, {d.get('precision')})",
            f"claim: {d.get('claim', '')}",
            f"{role} counterexample; replaying {form}",
        ]
        score = d.get("original_score") if self.original else d.get("score")
        if score is not None and d.get("score_description"):
            lines.append(f"stored score: {_score(score)} ({d['score_description']})")
        lines.append(_inputs(self.job["case"]))
        return "\n".join(lines)


def _score(text: str) -> str:
    x = float.fromhex(text)
    return f"{x!r} ({text})"


def load_counterexample(file: str | Path, *, original: bool = False) -> Counterexample:
    """Read ``file`` and import the plugins it names; InvalidArgument when it is not a
    usable counterexample. With ``original``, the case as generated (``original_case``) is
    the one to replay, not the shrunk ``case``."""
    try:
        data = read_json(file)
        prop_id = data.get("via_property") or data["property"]
        job = {
            "op": "replay",
            "property": prop_id,
            "target": data["target"],
            "family": data["family"],
            "case": data["original_case"] if original else data["case"],
        }
        if data.get("contract"):
            # Judged by the contract it was found under (docs/design.md section 6.6).
            job["contract"] = data["contract"]
        plugins = list(data.get("plugins", []))
        import_plugins(plugins)
        get_property(prop_id)
    except (ValueError, KeyError, TypeError, AttributeError, RobustRayError) as exc:
        raise InvalidArgument(f"{file} is not a usable counterexample: {exc}") from exc
    return Counterexample(data, prop_id, job, plugins, original)


@dataclass
class Outcome:
    """What a replay found: the exit code, and the lines for stdout and stderr."""

    exit_code: int
    out: list[str] = field(default_factory=list)
    err: list[str] = field(default_factory=list)


def replay(cx: Counterexample, timeout: float) -> Outcome:
    """Run the case of ``cx`` in a worker; a target that spends more than ``timeout`` seconds
    in its own calls is a hang. Only the target's time counts (the pool's ``clock="target"``):
    the check's own work, the exact oracle on a large case, never makes a target "hang"."""
    with tempfile.TemporaryDirectory(prefix="robustray-replay-") as logs:
        pool = Pool(1, cx.plugins, Path(logs))
        try:
            pool.submit("replay", cx.job, timeout, clock="target")
            events: list[Event] = []
            while not events:
                events = pool.wait(1.0)
        finally:
            pool.close()
    ev = events[0]
    if ev.kind in ("died", "timeout"):
        what = "crashed" if ev.kind == "died" else f"hung (no answer in {timeout:g} s)"
        exit_note = f" (exit code {ev.exitcode})" if ev.kind == "died" else ""
        out = [f"the target still {what}{exit_note}"]
        if ev.log.strip():
            out.append(ev.log.rstrip())
        return Outcome(VIOLATIONS, out)
    if ev.kind == "error":
        unusable = ev.reply.get("unusable")
        code = TARGET_UNUSABLE if unusable else ERR
        return Outcome(code, err=[f"robustray replay: {ev.reply['error']}"])
    res = ev.reply["result"]
    outcome = BatchOutcome.from_json(res["outcome"])
    out = []
    if cx.data["property"] != cx.prop_id:
        # A stored crash or hang that no longer happens: the property it ran under decides.
        out.append(f"the target no longer crashes or hangs; {cx.prop_id} on the case:")
    out.append(side_by_side(res["oracle_answer"], res["target_answer"]))
    out.extend(rays_text(res.get("target_rays", [])))
    if outcome.worst is not None and outcome.worst.score is not None:
        out.append(f"score: {_score(float.hex(outcome.worst.score))}")
    if outcome.errors:
        return Outcome(ERR, out, [f"the check raised: {outcome.errors.strip().splitlines()[0]}"])
    if outcome.violations:
        return Outcome(VIOLATIONS, [*out, f"\nstill violates {cx.prop_id}"])
    return Outcome(OK, [*out, f"\n{cx.prop_id} now holds on this case"])
