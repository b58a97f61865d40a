"""Every counterexample stored in the repository still shows the failure it is filed under.

docs/findings/** holds the counterexamples that README.md and docs/*.md link to
(``python docs/findings/regenerate.py`` writes them). Each one is re-checked from its stored
floats with the current code, two ways:

- live: through replay's own check path (:func:`harness.replay.load_counterexample`, then the
  worker's ``replay`` operation, in this process), against the built-in target the file
  names; skipped, with the reason, when that target's library is not installed;
- from the stored answer alone, where it suffices (the target received one ray, and the file
  records its answer to it): the property judges the case against a target that gives that
  answer, so no third-party library is needed.

Either way the case must still violate the file's property with the failure signature the
file records (the same sub-claim and oracle kind), and for the properties about rays that
must hit, the exact crossing predicate (:func:`harness.oracle.crossing`, exact tier) must
re-derive the signature's certificate from the floats alone, whatever the file's
``must_hit`` flag says. :func:`recheck` returns what no longer holds; the tests at the end
show that it finds each kind of tampering.
"""

from __future__ import annotations

import copy
import json
import re
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from harness.campaign.registry import get_family
from harness.campaign.worker import _Worker
from harness.families._batch import array_from_json
from harness.oracle import crossing
from harness.oracle.crossing import KINDS
from harness.properties import get_property, load_catalogue
from harness.properties.scenes import Flat
from harness.replay import load_counterexample
from harness.targets import BUILTIN_TARGETS, TargetUnusable, load_target

ROOT = Path(__file__).resolve().parents[2]
FINDINGS = ROOT / "docs" / "findings"
_LINK = re.compile(r"\]\(([^)#\s]+\.json)\)")

load_catalogue()


def _linked() -> dict[Path, Path]:
    """Every .json file that README.md or a docs/*.md page links to -> the page."""
    out = {}
    for page in [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]:
        for link in _LINK.findall(page.read_text()):
            out[(page.parent / link).resolve()] = page
    return out


LINKED = _linked()
FILES = sorted({*FINDINGS.rglob("*.json"), *(p for p in LINKED if p.is_file())})
IDS = [str(p.relative_to(ROOT)) for p in FILES]


@cache
def _target(spec: str) -> Any:
    try:
        return load_target(spec)
    except TargetUnusable as exc:
        return exc


def _read(path: Path) -> dict[str, Any]:
    return json.loads(path.read_text())


# ---- the re-check -------------------------------------------------------------------------


def _signature_problems(data: dict[str, Any], violations: int, errors: Any, sig: Any) -> list:
    if errors:
        return [f"the check raised: {str(errors).strip().splitlines()[0]}"]
    if not violations:
        return [f"the case no longer violates {data['property']}"]
    if sig != data["signature"]:
        return [f"it fails another way: signature {sig}, the file records {data['signature']}"]
    return []


def _crossing_problems(data: dict[str, Any]) -> list[str]:
    """For a must-hit claim: the exact predicate certifies, from the floats alone, the
    crossing the signature names (kind and certificates) and the one the claim is about."""
    prop = get_property(data["property"])
    needed = getattr(prop, "certificate", None)
    if needed is None:
        return []
    want = data["signature"]
    batch = get_family(data["family"]).from_json(data["case"])
    flat = Flat.of(batch)
    # Row 0: the ray the signature describes (Property.failure_signature), flagged or not.
    cert = crossing(
        flat.verts[:1], flat.faces, flat.O[:1], flat.D[:1], flat.T[:1], force_exact=True
    )
    kind, names, reason = KINDS[cert.kind[0]], str(cert.certificate_names[0]), cert.reason_name[0]
    problems = []
    if not cert.has(needed)[0]:
        problems.append(
            f"the exact crossing predicate does not certify a {KINDS[needed]} crossing "
            f"(it finds {names}: {reason})"
        )
    if kind != want.get("kind"):
        problems.append(f"crossing kind {kind}, the signature says {want.get('kind')}")
    if names != want.get("certificates"):
        problems.append(
            f"crossing certificates {names}, the signature says {want.get('certificates')}"
        )
    return problems


def _filed_problems(data: dict[str, Any]) -> list[str]:
    """What the file itself must say: a registered property, a violation, its signature."""
    problems = []
    try:
        get_property(data["property"])
    except Exception as exc:
        return [f"property {data.get('property')!r}: {exc}"]
    if data.get("still_violates") is not True:
        problems.append("the file does not record a case that still violates")
    if not isinstance(data.get("signature"), dict):
        problems.append("the file records no failure signature")
    return problems


def recheck_live(path: Path, target: Any) -> list[str]:
    """Replay's check path on the file ``path``: :func:`~harness.replay.load_counterexample`,
    then the worker's ``replay`` operation (here in this process, not in a worker) against
    ``target``, the loaded built-in target the file names."""
    data = _read(path)
    problems = _filed_problems(data)
    if problems:
        return problems
    cx = load_counterexample(path)
    worker = _Worker(lambda progress: None)
    worker.contract = cx.job.get("contract")
    worker.targets[worker._key(data["target"])] = target
    res = worker.op_replay(cx.job)
    outcome = res["outcome"]
    problems = _signature_problems(
        data, outcome["violations"], outcome.get("errors"), res["signature"]
    )
    return problems + _crossing_problems(data)


class _StoredAnswers:
    """A target that answers the one ray a counterexample file says the target received
    with the answer the file records, and refuses any other ray (:class:`_NotRecorded`)."""

    def __init__(self, data: dict[str, Any]) -> None:
        (call,) = data["target_rays"]
        self.ray = tuple(array_from_json(call[k]) for k in ("origins", "directions", "tmax"))
        self.answer = data["target_answer"]
        self.precision = data["precision"]
        self.contract = data.get("contract")
        self.name = f"stored answer of {data['target']}"

    def __call__(self, vertices: np.ndarray, faces: np.ndarray) -> _StoredAnswers:
        return self

    def intersect(self, origins, directions, tmax) -> dict[str, np.ndarray]:
        # Bit for bit, whatever the layout: a batched target got the ray as (S, R, 3) arrays.
        got = (origins, directions, np.asarray(tmax))
        same = all(
            a.dtype == b.dtype and a.size == b.size and a.tobytes() == b.tobytes()
            for a, b in zip(got, self.ray, strict=True)
        )
        if not same:
            raise _NotRecorded("the check asks a ray the file holds no answer for")
        if "raised" in self.answer:
            raise RuntimeError(self.answer["raised"])
        dt = np.dtype(self.precision)
        out = {
            "t": np.array([float.fromhex(self.answer["t"])], dt),
            "prim": np.array([self.answer["prim"]], np.int32),
        }
        if "b1" in self.answer:
            out["b1"] = np.array([float.fromhex(self.answer["b1"])], dt)
            out["b2"] = np.array([float.fromhex(self.answer["b2"])], dt)
        return out


class _NotRecorded(LookupError):
    pass


def stored_answer_suffices(data: dict[str, Any]) -> str | None:
    """None when the file's stored answer is all the check needs, else why not."""
    prop = get_property(data["property"])
    if prop.level != "intersector":
        return f"{prop.id} checks robustray's own routines, not a target's answers"
    calls = data.get("target_rays") or []
    if len(calls) != 1 or calls[0]["method"] != "intersect":
        return f"the check makes {len(calls)} calls; the file records the answer of one"
    if np.prod(calls[0]["tmax"]["shape"]) != 1:
        return "the check asks several rays; the file records the answer of one"
    if "t" not in data.get("target_answer", {}) and "raised" not in data["target_answer"]:
        return "the file records no answer of the target"
    return None


def recheck_stored(data: dict[str, Any]) -> list[str]:
    """The property judged against the target's stored answer alone (no library)."""
    problems = _filed_problems(data)
    if problems:
        return problems
    prop = get_property(data["property"])
    case = get_family(data["family"]).from_json(data["case"])
    try:
        outcome, sig = prop.judge_signed(case, _StoredAnswers(data))
    except _NotRecorded as exc:
        return [f"the stored answer does not suffice: {exc}"]
    problems = _signature_problems(data, outcome.violations, outcome.errors, sig)
    return problems + _crossing_problems(data)


# ---- the tests ----------------------------------------------------------------------------


def test_there_are_stored_counterexamples() -> None:
    assert len(FILES) >= 10
    assert all(p.is_relative_to(FINDINGS) for p in FILES), "a linked finding lies elsewhere"


def test_every_link_to_a_finding_names_a_stored_counterexample() -> None:
    readme = [p for p, page in LINKED.items() if page.name == "README.md"]
    assert readme, "README.md links its counterexamples"
    for path, page in LINKED.items():
        assert path.is_file(), f"{page.name} links {path.relative_to(ROOT)}, which is missing"
        data = _read(path)
        assert path.name.startswith(f"{data['property']}__"), path


@pytest.mark.parametrize("path", FILES, ids=IDS)
def test_stored_counterexample_shows_its_failure_live(path: Path) -> None:
    data = _read(path)
    assert data["target"] in BUILTIN_TARGETS, "a stored counterexample names a built-in target"
    assert data["replay"] == f"robustray replay {path.relative_to(ROOT)}"
    target = _target(data["target"])
    if isinstance(target, TargetUnusable):
        pytest.skip(f"target {data['target']} is not installed here: {target}")
    assert recheck_live(path, target) == []


@pytest.mark.parametrize("path", FILES, ids=IDS)
def test_stored_counterexample_shows_its_failure_from_its_stored_answer(path: Path) -> None:
    data = _read(path)
    why = stored_answer_suffices(data)
    if why is not None:
        pytest.skip(f"re-checked live only: {why}")
    assert recheck_stored(data) == []


def test_most_stored_counterexamples_need_no_library() -> None:
    """The stored-answer re-check covers the intersector-level files with one ray."""
    usable = [p for p in FILES if stored_answer_suffices(_read(p)) is None]
    assert len(usable) >= len(FILES) // 2, f"{len(usable)} of {len(FILES)}"


# ---- the re-check fails on a tampered copy ------------------------------------------------


def _must_hit_file() -> Path:
    for p in FILES:
        data = _read(p)
        if (
            data["property"] == "tri.watertight_vertex"
            and "signature" in data
            and stored_answer_suffices(data) is None
        ):
            return p
    pytest.fail("no stored tri.watertight_vertex counterexample to tamper with")


def _floats(data: dict[str, Any], name: str) -> np.ndarray:
    arr = data["case"]["arrays"][name]
    return np.array([float.fromhex(h) for h in arr["hex"]], arr["dtype"]).reshape(-1, 3)


def _fold_fan(data: dict[str, Any]) -> None:
    """Reflect the rim vertices on one side of the ray (the plane through the hub that holds
    the ray) to the other side: seen along the ray the fan now folds over its hub, which the
    ray only touches, and its projection no longer winds around the ray."""
    v, d = _floats(data, "vertices"), _floats(data, "directions")[0].astype(np.float64)
    e = np.array([0.0, 0.0, 1.0]) if abs(d[2]) < 0.9 * np.linalg.norm(d) else np.eye(3)[0]
    side = np.cross(d, e)
    rel = v[1:].astype(np.float64) - v[0]
    below = rel @ side < 0
    rel[below] -= 2 * np.outer(rel[below] @ side, side) / (side @ side)
    v[1:] = (v[0] + rel).astype(v.dtype)
    arr = data["case"]["arrays"]["vertices"]
    arr["hex"] = [float(x).hex() for x in v.ravel()]
    arr.pop("decimal", None)


def _flip_face(data: dict[str, Any]) -> None:
    """Turn face 0 over (swap two of its vertices): the fan is no longer consistently
    oriented along the ray."""
    faces = data["case"]["arrays"]["faces"]["values"]
    faces[1], faces[2] = faces[2], faces[1]


def _tamper(edit) -> dict[str, Any]:
    data = copy.deepcopy(_read(_must_hit_file()))
    edit(data)
    return data


def test_recheck_accepts_the_untampered_copy() -> None:
    assert recheck_stored(_tamper(lambda d: None)) == []


@pytest.mark.parametrize(
    "edit, expected",
    [
        (lambda d: d.update(property="tri.watertight_edge"), "no longer violates"),
        (lambda d: d["signature"].update(sub_claim="raised"), "another way"),
        (lambda d: d["signature"].update(kind="edge"), "another way"),
        (lambda d: d["signature"].update(certificates="interior"), "another way"),
        (lambda d: d.update(still_violates=False), "still violates"),
        (lambda d: d.pop("signature"), "no failure signature"),
        (lambda d: d["target_answer"].update(t="0x1.0p-1", prim=0), "no longer violates"),
        (_fold_fan, "does not certify a vertex crossing"),
        (_flip_face, "does not certify a vertex crossing"),
    ],
    ids=[
        "other property",
        "other sub-claim",
        "other kind",
        "other certificates",
        "not violating",
        "no signature",
        "a hit answer",
        "folded fan",
        "flipped face",
    ],
)
def test_recheck_fails_on_a_tampered_copy(edit, expected: str) -> None:
    problems = recheck_stored(_tamper(edit))
    assert problems, "the re-check accepted a tampered counterexample"
    assert any(expected in p for p in problems), problems


@pytest.mark.parametrize("edit", [_fold_fan, _flip_face], ids=["folded fan", "flipped face"])
def test_live_recheck_fails_on_a_tampered_copy(tmp_path: Path, edit) -> None:
    """The tampered copy, written to a file and replayed: the target still misses (a miss of
    a fan the ray only touches is allowed), so it no longer shows a violation."""
    data = _tamper(edit)
    target = _target(data["target"])
    if isinstance(target, TargetUnusable):
        pytest.skip(f"target {data['target']} is not installed here: {target}")
    path = tmp_path / "tampered.json"
    path.write_text(json.dumps(data))
    problems = recheck_live(path, target)
    assert any("no longer violates" in p for p in problems), problems
    assert any("does not certify a vertex crossing" in p for p in problems), problems
