"""Where the tests' files are: the checkout, its examples, the shared folder (spec, assets).
Plain paths with no test framework, so that scripts (scripts/gpu_bench.py) can use them too."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def _find_shared() -> Path:
    """The project's shared folder (spec, assets): TOONLIT_SHARED if set, else ../shared beside
    this checkout (as CI lays it out), else beside the local repository this checkout was
    cloned from (a clone in a temporary folder has no ../shared of its own)."""
    if os.environ.get("TOONLIT_SHARED"):
        return Path(os.environ["TOONLIT_SHARED"])
    beside = ROOT.parent / "shared"
    if beside.is_dir():
        return beside
    origin = subprocess.run(
        ["git", "-C", str(ROOT), "remote", "get-url", "origin"], capture_output=True, text=True
    ).stdout.strip()
    if origin and Path(origin).is_absolute():
        cloned_from = Path(origin).resolve().parent / "shared"
        if cloned_from.is_dir():
            return cloned_from
    return beside


SHARED = _find_shared()
ASSETS = SHARED / "assets"
EXAMPLES = ROOT / "examples"
TOONLIT = str(Path(sys.executable).parent / "toonlit")
