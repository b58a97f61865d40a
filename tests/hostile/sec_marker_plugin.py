"""A plugin that leaves a mark when it is imported: replay, report, compare and resume must
never import a plugin because a file names it (the mark's path is in $ROBUSTRAY_SEC_MARK)."""

import os
from pathlib import Path

Path(os.environ["ROBUSTRAY_SEC_MARK"]).write_text("imported the plugin\n")
