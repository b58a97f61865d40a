"""Replay one stored counterexample (``robustray replay FILE``) and show both answers.

A counterexample file holds the case as it was generated (``original_case``) and as it was
shrunk (``case``); the shrunk form is replayed unless ``original`` is asked for (``robustray
replay FILE --original``). Either form shows the rays the target received and, for a
property with a score, the violation's score.

The case runs in a worker process, as in the campaign, so a case that crashes or hangs the
target is reported as such (exit 2) instead of killing the caller. Exit codes: 2 the case
still violates (or still crashes / hangs), 0 it now holds, 3 the target is unusable, 1 the
file is not a counterexample (or the check raised). A case that still violates shows its
failure signature (:meth:`~harness.properties.base.Property.failure_signature`) and says so
when it differs from the one the file records.
"""

from __future__ import annotations

import json
import shlex
import tempfile
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import jsonschema

from harness.campaign.pool import Event, Pool
from harness.campaign.registry import get_family, import_plugins
from harness.exitcodes import ERR, OK, TARGET_UNUSABLE, VIOLATIONS
from harness.properties import UNANSWERED_KINDS, BatchOutcome, get_property
from harness.results import read_json
from harness.targets import BUILTIN_TARGETS, parse_spec
from robustray.errors import InvalidArgument, RobustRayError

__all__ = [
    "Counterexample",
    "Outcome",
    "UntrustedFile",
    "load_counterexample",
    "rays_text",
    "replay",
    "side_by_side",
    "validate_counterexample",
]

# What the target did, for each property a counterexample can be stored under while another
# property's check ran the case.
_RUNNER_VERBS = {
    "api.no_crash": "crashes",
    "api.no_hang": "hangs",
    "api.no_raise": "raises",
    "api.builds": "refuses the scene",
    "api.fp_environment": "changes the floating-point environment",
}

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
    under (for a stored crash, hang, raise, refused build or changed floating-point
    environment, the property whose check ran it); ``target`` is what the worker loads
    (``target_source`` says why it may: "built-in", "--target" or "--trust-file");
    ``plugins`` are the command line's; ``original`` says whether the case as generated is
    replayed instead of the shrunk one."""

    data: dict[str, Any]
    prop_id: str
    job: dict[str, Any]
    plugins: list[str]
    target: str = ""
    target_source: str = "built-in"
    notes: list[str] = field(default_factory=list)
    original: bool = False

    def describe(self) -> str:
        """Property, target, family, precision, claim, which form is replayed and its exact
        inputs."""
        d = self.data
        role = d.get("role", "first")
        form = "the original case (before shrinking)" if self.original else "the shrunk case"
        if not d.get("shrunk"):
            form = "the case (it was not shrunk)"
        target = d["target"]
        if self.target != target:
            target = f"{self.target} (--target; the file names {d['target']!r})"
        elif self.target_source == "--trust-file":
            target = f"{target} (named by the file, loaded on --trust-file)"
        lines = [
            f"{d['property']} on {target} ({d['family']}, {d.get('precision')})",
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


class UntrustedFile(InvalidArgument):
    """The counterexample names a target that replaying would load (run), and the command
    line neither named a target nor trusted the file."""


def _schema() -> dict[str, Any]:
    text = resources.files("harness").joinpath("schemas/counterexample.schema.json").read_text()
    return json.loads(text)


def validate_counterexample(data: Any, where: str) -> None:
    """InvalidArgument, naming the field, unless ``data`` matches
    ``harness/schemas/counterexample.schema.json``."""
    validator = jsonschema.Draft202012Validator(_schema())
    error = jsonschema.exceptions.best_match(validator.iter_errors(data))
    if error is None:
        return
    field = "".join(f"[{p}]" if isinstance(p, int) else f".{p}" for p in error.absolute_path)
    message, shown = error.message, repr(error.instance)
    if message.startswith(shown):  # jsonschema leads with the value, which may be the file
        message = _short(error.instance) + message[len(shown) :]
    raise InvalidArgument(
        f"{where} is not a robustray counterexample: at {field.lstrip('.') or 'the top level'}: "
        f"{message}"
    )


def _short(value: Any) -> str:
    """A value of a foreign file, shown in a line of an error message."""
    if isinstance(value, dict):
        return f"an object with {len(value)} keys"
    if isinstance(value, list):
        return f"a list of {len(value)} items"
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _load_what(data: dict[str, Any], where: str, plugins: list[str]) -> list[str]:
    """What replaying ``data`` would load, and how to allow it (the lines of UntrustedFile)."""
    spec = data["target"]
    try:
        kind = parse_spec(spec)[0]
    except InvalidArgument:
        kind = "unknown"
    what = {
        "file": "a Python file (loading it runs its code)",
        "module": "a Python module (importing it runs its code)",
        "c": "a shared library (loading it runs its code)",
    }.get(kind, "a target registered by a plugin, or no target this robustray knows")
    command = f"robustray replay {shlex.quote(where)}"
    ways = [
        (f"--target {shlex.quote(spec)}", "to load it (if you trust it)"),
        ("--target T", "to replay the case on another target T"),
        ("--trust-file", "to load what the file names"),
    ]
    width = max(len(flag) for flag, _ in ways)
    return [
        f"{where} names target {spec!r}: {what}.",
        "A counterexample file is data: replay loads no target it names other than a built-in "
        f"one ({', '.join(BUILTIN_TARGETS)}).",
        *(f"  {command} {flag:<{width}}  {why}" for flag, why in ways),
        *_plugin_lines(data, where, plugins),
    ]


def _plugin_lines(data: dict[str, Any], where: str, plugins: list[str]) -> list[str]:
    missing = [p for p in data.get("plugins", []) if p not in plugins]
    if not missing:
        return []
    flags = " ".join(f"--plugin {shlex.quote(p)}" for p in missing)
    return [
        f"It was written with plugins {', '.join(map(repr, missing))}, which replay never "
        f"imports from a file; if its property or family needs them, add {flags}."
    ]


def load_counterexample(
    file: str | Path,
    *,
    target: str | None = None,
    trust_file: bool = False,
    plugins: list[str] | tuple[str, ...] = (),
    original: bool = False,
) -> Counterexample:
    """Read and check ``file``; nothing it names is loaded unless the caller allows it.

    The whole file is validated against the counterexample schema and its cases are read
    back (exact floats, shapes, dtypes) before any of it is used. ``plugins`` (the command
    line's) are imported; the file's own ``"plugins"`` never are. The target replayed is
    ``target`` when given, else the file's when it is a built-in name or ``trust_file`` is
    set; otherwise :class:`UntrustedFile` says what the file would load and how to allow it.
    InvalidArgument when the file is not a usable counterexample. With ``original``, the case
    as generated (``original_case``) is the one to replay, not the shrunk ``case``.
    """
    where = str(file)
    try:
        data = read_json(file)
    except OSError as exc:
        raise InvalidArgument(f"{where} cannot be read: {exc}") from exc
    except ValueError as exc:
        raise InvalidArgument(f"{where} is not a robustray counterexample: {exc}") from exc
    validate_counterexample(data, where)
    plugins = list(plugins)
    import_plugins(plugins)
    prop_id = data.get("via_property") or data["property"]
    try:
        get_property(prop_id)
        family = get_family(data["family"])
    except RobustRayError as exc:
        raise InvalidArgument(
            " ".join(
                [f"{where} cannot be replayed here: {exc}", *_plugin_lines(data, where, plugins)]
            )
        ) from exc
    for key in ("case", "original_case"):
        try:
            family.from_json(data[key])
        except Exception as exc:  # the family's reader on foreign data: any failure is "unusable"
            why = str(exc) if isinstance(exc, RobustRayError) else f"{type(exc).__name__}: {exc}"
            raise InvalidArgument(f"{where} is not a usable counterexample: {key}: {why}") from exc
    if target is not None:
        source = "--target"
    elif data["target"] in BUILTIN_TARGETS:
        target, source = data["target"], "built-in"
    elif trust_file:
        target, source = data["target"], "--trust-file"
    else:
        raise UntrustedFile("\n".join(_load_what(data, where, plugins)))
    job = {
        "op": "replay",
        "property": prop_id,
        "target": target,
        "family": data["family"],
        "case": data["original_case"] if original else data["case"],
    }
    if data.get("contract"):
        # Judged by the contract it was found under (docs/design.md section 6.6).
        job["contract"] = data["contract"]
    return Counterexample(
        data, prop_id, job, plugins, target, source, _plugin_lines(data, where, plugins), original
    )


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
    stored = cx.data["property"]
    out = [side_by_side(res["oracle_answer"], res["target_answer"])]
    out.extend(rays_text(res.get("target_rays", [])))
    if outcome.worst is not None and outcome.worst.score is not None:
        out.append(f"score: {_score(float.hex(outcome.worst.score))}")
    if outcome.errors:
        return Outcome(ERR, out, [f"the check raised: {outcome.errors.strip().splitlines()[0]}"])
    for kind, u in outcome.unanswered.items():
        # The target raised on the case, or refused its scene: nothing was judged.
        prop_id = UNANSWERED_KINDS[kind]
        again = "still violates" if stored == prop_id else "now violates"
        return Outcome(VIOLATIONS, [*out, f"\n{again} {prop_id}: {u.error}"])
    if stored != cx.prop_id:
        # A stored crash, hang, raise or refusal that no longer happens: the property it ran
        # under decides.
        did = _RUNNER_VERBS.get(stored, f"violates {stored}")
        out.insert(0, f"the target no longer {did}; {cx.prop_id} on the case:")
    if outcome.violations:
        sig, stored = res.get("signature"), cx.data.get("signature")
        lines = [f"failure signature: {json.dumps(sig, sort_keys=True)}"]
        if stored is not None and cx.data["property"] == cx.prop_id and stored != sig:
            lines.append(
                f"  the file records {json.dumps(stored, sort_keys=True)}: the case now "
                "fails another way"
            )
        return Outcome(VIOLATIONS, [*out, *lines, f"\nstill violates {cx.prop_id}"])
    return Outcome(OK, [*out, f"\n{cx.prop_id} now holds on this case"])
