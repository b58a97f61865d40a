"""The hostile user's tally: bad inputs, hostile targets, interruptions and corrupted states.

Run: python bench/hostile.py [--part inputs|targets|interruptions|states ...] [--json FILE]

Each part tries one kind of attack many ways and counts how many were handled as documented
(docs/design.md sections 7 and 9). Nothing is asserted: the script prints each attack, what
happened and whether that is what a user should get, then the count per part. The tests under
tests/hostile/ keep the individual cases; this is the measurement over all of them.

- ``inputs``: command lines and library calls with a bad value. Handled: a command exits 1
  (usage error) or 3 (an unusable target) with a message that names the argument or the
  value and no traceback; a library call raises :class:`robustray.InvalidArgument` (or
  :class:`robustray.PrecisionMismatch`) whose message names the argument.
- ``targets``: misbehaving targets (tests/hostile/*.py, tests/unit/targets/bad_targets.py,
  the broken C libraries of tests/unit/targets/bad_c/) run through ``robustray verify``.
  Handled: the documented exit code and verdict row for that misbehaviour, the run finishing
  within its limits, and no process of the target's left behind.
- ``interruptions``: a fixed campaign killed (SIGKILL of its whole session, SIGTERM, SIGINT)
  at different moments, then resumed. Handled: the resumed directory's summary and records
  equal an uninterrupted run's.
- ``states``: a finished results directory damaged one way (torn or corrupt lines, a missing
  or corrupt summary, a removed in-flight folder, leftover temporary files, a missing
  counterexample...), then resumed, reported and compared. Handled: the same records as
  before, or a clear error naming the file and what to do.

The parts are the modules of bench/hostile_attacks/.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from collections.abc import Callable
from dataclasses import asdict
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from bench.hostile_attacks import inputs, interruptions, states, targets  # noqa: E402
from bench.hostile_attacks.tally import Tally  # noqa: E402
from harness.bench import load_average  # noqa: E402

PARTS: dict[str, Callable[[Tally, Path], None]] = {
    "inputs": inputs.run,
    "targets": targets.run,
    "interruptions": interruptions.run,
    "states": states.run,
}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--part", action="append", choices=sorted(PARTS), dest="parts")
    ap.add_argument("--json", default=None, help="also write every attempt here")
    args = ap.parse_args()
    tally = Tally()
    print(f"load before: {load_average()}", flush=True)
    for part in args.parts or list(PARTS):
        with tempfile.TemporaryDirectory(prefix=f"rr-hostile-{part}-") as work:
            PARTS[part](tally, Path(work))
    print(f"load after: {load_average()}")
    for part, (ok, n) in tally.counts().items():
        print(f"{part}: {ok} of {n} handled")
    if args.json:
        Path(args.json).write_text(json.dumps([asdict(a) for a in tally.attempts], indent=1))


if __name__ == "__main__":
    main()
