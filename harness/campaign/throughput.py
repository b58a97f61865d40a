"""Throughput of a target on a standard batch: the speed axis of the report's accuracy chart.

The standard batch
------------------
One scene and one ray set, the same for every target and every run: the unit icosphere with
one subdivision (80 faces, :func:`harness.families.meshes.icosphere`, rounded once to
float32) and up to :data:`STANDARD_RAYS` rays drawn from PCG64 seeded with
:data:`STANDARD_SEED`. Origins lie on the sphere of radius 3; each ray aims at a uniform point
of the cube [-1.2, 1.2]^3, so about half the rays hit (the fraction is recorded); tmax = 10.

How it is measured
------------------
``intersect`` alone is timed (the scene build is timed once and reported apart) with
:func:`time.perf_counter`, in a fresh interpreter per target, so foreign code that crashes
or hangs costs a failed measurement, not the campaign (the worker-isolation rule of
docs/design.md section 6). That process leads a session of its own and its output goes to a
file, never a pipe: whatever the target starts is ended with it (its process group is
killed when it ends or times out, and by a reaper if the runner dies), and no child of the
target can hold the measurement open by keeping a pipe alive (:mod:`.procs`).

A slow target (the exact reference takes milliseconds per ray) is timed
on the first ``n`` rays of the standard batch, ``n`` the smallest of 10^2, 10^3, 10^4, 10^5 whose
first run takes at least :data:`MIN_RUN_SECONDS` (or 10^5): the rays are independent draws, so a
prefix is a fair sample and the rate is comparable. The figure is the median over ``repeats`` runs
(default 5) of ``n / seconds``; every run's time is stored.

Speed is measured, never asserted (project rule): these figures go into the results
directory (``throughput.json``, with the time of measurement and the machine) and are drawn
against accuracy by the report.
"""

from __future__ import annotations

import datetime
import json
import os
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from robustray.errors import InvalidArgument, describe

from .environment import environment
from .jsonio import atomic_write_json
from .pool import SAFE_PATH
from .procs import Reaper, die_with_parent, kill_group

__all__ = [
    "DEFAULT_TIMEOUT",
    "FORMAT_VERSION",
    "MIN_RUN_SECONDS",
    "STANDARD_RAYS",
    "STANDARD_SEED",
    "load",
    "measure",
    "record",
    "standard_batch",
]

#: Version of throughput.json.
FORMAT_VERSION = 1
#: Rays in the full standard batch.
STANDARD_RAYS = 100_000
#: Seed of the standard batch (fixed forever: changing it changes every stored figure).
STANDARD_SEED = 20_240_607
#: A timed run shorter than this is too noisy; the ray count grows tenfold until it is not.
MIN_RUN_SECONDS = 0.2
#: Seconds one target's whole measurement may take before its process is killed (a campaign
#: passes its own limits instead: its batch timeout, and its time budget when it has one).
DEFAULT_TIMEOUT = 300.0

_LADDER = (100, 1_000, 10_000, STANDARD_RAYS)
_ENTRY = "import sys; from harness.campaign.throughput import _child; _child(sys.argv[1:])"


def standard_batch(n_rays: int = STANDARD_RAYS) -> dict[str, np.ndarray]:
    """The first ``n_rays`` rays of the standard batch and its scene (float32 arrays).

    Returns a dict with ``vertices`` (42, 3), ``faces`` (80, 3) int32, ``origins`` and
    ``directions`` (n_rays, 3) and ``tmax`` (n_rays,).
    """
    if isinstance(n_rays, bool) or not isinstance(n_rays, int) or not 1 <= n_rays <= STANDARD_RAYS:
        raise InvalidArgument(f"n_rays={describe(n_rays)} must be an int in [1, {STANDARD_RAYS}]")
    from harness.families.meshes import icosphere

    verts, faces = icosphere(1)
    rng = np.random.Generator(np.random.PCG64(STANDARD_SEED))
    # Draw the full batch and slice, so a prefix is the same rays whatever n_rays is.
    z = rng.uniform(-1.0, 1.0, STANDARD_RAYS)
    phi = rng.uniform(0.0, 2.0 * np.pi, STANDARD_RAYS)
    aim = rng.uniform(-1.2, 1.2, (STANDARD_RAYS, 3))
    r = np.sqrt(1.0 - z * z)
    origins = 3.0 * np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=-1)
    d = aim - origins
    d /= np.linalg.norm(d, axis=-1, keepdims=True)
    return {
        "vertices": verts.astype(np.float32),
        "faces": faces.astype(np.int32),
        "origins": origins[:n_rays].astype(np.float32),
        "directions": d[:n_rays].astype(np.float32),
        "tmax": np.full(n_rays, 10.0, dtype=np.float32),
    }


def _measure_here(spec: str, plugins: Sequence[str], repeats: int) -> dict[str, Any]:
    """The measurement itself (runs in the child process)."""
    from .registry import import_plugins, load_target

    import_plugins(plugins)
    factory = load_target(spec)
    full = standard_batch()
    start = time.perf_counter()
    inter = factory(full["vertices"], full["faces"])
    build = time.perf_counter() - start

    def run(n: int) -> tuple[float, dict[str, Any]]:
        o, d, tm = full["origins"][:n], full["directions"][:n], full["tmax"][:n]
        t0 = time.perf_counter()
        res = inter.intersect(o, d, tm)
        return time.perf_counter() - t0, res

    n = _LADDER[0]
    for n in _LADDER:
        first, res = run(n)
        if first >= MIN_RUN_SECONDS:
            break
    times = [first]
    for _ in range(repeats - 1):
        times.append(run(n)[0])
    hits = np.isfinite(np.asarray(res["t"], dtype=np.float64))
    return {
        "rays": n,
        "runs": repeats,
        "seconds": times,
        "median_seconds": statistics.median(times),
        "rays_per_second": n / statistics.median(times) if statistics.median(times) > 0 else None,
        "build_seconds": build,
        "hit_fraction": float(hits.mean()),
    }


def _child(argv: list[str]) -> None:
    spec, plugins, repeats, out, pdeathsig = argv
    if pdeathsig == "1":  # started from the main thread (see harness.campaign.procs)
        die_with_parent()
    result = _measure_here(spec, json.loads(plugins), int(repeats))
    Path(out).write_text(json.dumps(result), encoding="utf-8")


def measure(
    target_spec: str,
    *,
    plugins: Sequence[str] = (),
    repeats: int = 5,
    timeout: float = DEFAULT_TIMEOUT,
) -> dict[str, Any]:
    """Measure ``target_spec``'s rays per second on the standard batch, in a fresh process.

    Parameters
    ----------
    target_spec : str
        A target spec (docs/design.md section 6) or a plugin-registered target.
    plugins : sequence of str
        Plugins to import first (as the campaign's workers do).
    repeats : int
        Timed runs; the figure is their median.
    timeout : float
        Seconds before the measuring process is killed.

    Returns
    -------
    dict
        ``target``, ``ok``; when ok: ``rays_per_second`` (median), ``rays`` (the prefix of
        the standard batch timed), ``runs``, ``seconds`` (every run), ``median_seconds``,
        ``build_seconds``, ``hit_fraction``; when not: ``error`` (what went wrong). Also
        ``measured_at`` (UTC, ISO 8601).
    """
    if not isinstance(target_spec, str) or not target_spec:
        raise InvalidArgument(f"target_spec={describe(target_spec)} must be a target spec")
    if isinstance(repeats, bool) or not isinstance(repeats, int) or repeats < 1:
        raise InvalidArgument(f"repeats={describe(repeats)} must be a positive int")
    stamp = datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds")
    base = {"target": target_spec, "measured_at": stamp, "standard_seed": STANDARD_SEED}
    with tempfile.TemporaryDirectory(prefix="robustray-throughput-") as tmp:
        out = Path(tmp) / "result.json"
        output = Path(tmp) / "output.txt"
        cmd = [
            sys.executable,
            *SAFE_PATH,
            "-c",
            _ENTRY,
            target_spec,
            json.dumps(list(plugins)),
            str(repeats),
            str(out),
            "1" if threading.current_thread() is threading.main_thread() else "0",
        ]
        reaper = Reaper()
        with open(output, "wb") as sink:
            proc = subprocess.Popen(
                cmd,
                stdin=subprocess.DEVNULL,
                stdout=sink,
                stderr=sink,
                start_new_session=True,
                env=dict(os.environ),
            )
        reaper.track(proc.pid)
        try:
            code = proc.wait(timeout)
        except subprocess.TimeoutExpired:
            code = None
        finally:
            kill_group(proc.pid)  # the process on a timeout, and whatever the target started
            proc.wait()
            reaper.untrack(proc.pid)
            reaper.close()
        if code is None:
            return {**base, "ok": False, "error": f"the measurement took over {timeout:g} s"}
        if code != 0 or not out.exists():
            text = output.read_bytes()[-4000:].decode("utf-8", errors="replace")
            tail = text.strip().splitlines()[-1:] or [""]
            return {
                **base,
                "ok": False,
                "error": f"the measuring process exited with code {code}: {tail[0]}",
            }
        return {**base, "ok": True, **json.loads(out.read_text(encoding="utf-8"))}


def load(results_dir: str | os.PathLike[str]) -> dict[str, Any] | None:
    """The stored throughput.json of a results directory, or None (also when it is damaged)."""
    p = Path(results_dir) / "throughput.json"
    if not p.exists():
        return None
    # The file only caches measurements: one that is unreadable or not of this shape is
    # treated as absent (record() measures again and replaces it), never as an error.
    try:
        data = json.loads(p.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError):
        return None
    if not isinstance(data, dict) or not isinstance(data.get("targets"), dict):
        return None
    return data


def record(
    results_dir: str | os.PathLike[str],
    targets: Iterable[str],
    *,
    plugins: Sequence[str] = (),
    repeats: int = 5,
    remeasure: bool = False,
    timeout: float = DEFAULT_TIMEOUT,
    log: Any = None,
) -> dict[str, Any]:
    """Measure each target not yet stored in ``results_dir/throughput.json`` and store it.

    The file keeps one entry per target (the latest measurement when ``remeasure``) and the
    environment of the machine that measured. Targets are measured one after another, never
    in parallel with each other (they would share the cores and slow each other down), each
    within ``timeout`` seconds; ``log(message)``, when given, hears of each measurement.
    """
    root = Path(results_dir)
    if not root.is_dir():
        raise InvalidArgument(f"results_dir={str(root)!r} is not a directory")
    data = load(root) or {"format_version": FORMAT_VERSION, "targets": {}}
    changed = False
    for t in targets:
        if t in data["targets"] and data["targets"][t].get("ok") and not remeasure:
            continue
        if log is not None:
            log(f"measuring the throughput of {t!r} (at most {timeout:g} s)")
        data["targets"][t] = measure(t, plugins=plugins, repeats=repeats, timeout=timeout)
        if log is not None and not data["targets"][t]["ok"]:
            log(f"throughput of {t!r} not measured: {data['targets'][t]['error']}")
        changed = True
    if changed:
        data["environment"] = environment()
        data["standard_batch"] = {
            "scene": "icosphere level 1 (80 faces), float32",
            "rays": STANDARD_RAYS,
            "seed": STANDARD_SEED,
            "min_run_seconds": MIN_RUN_SECONDS,
        }
        atomic_write_json(root / "throughput.json", data)
    return data
