"""A target file that leaves a mark when it is imported: a counterexample naming it must not
make ``robustray replay`` import it (the mark's path is in $ROBUSTRAY_SEC_MARK)."""

import os
from pathlib import Path

Path(os.environ["ROBUSTRAY_SEC_MARK"]).write_text("imported the target\n")

from harness.targets.mt32 import factory  # noqa: E402, F401
