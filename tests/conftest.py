from __future__ import annotations

from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
SHARED = ROOT.parent / "shared"
ASSETS = SHARED / "assets"
EXAMPLES = ROOT / "examples"


@pytest.fixture(scope="session")
def assets() -> Path:
    if not ASSETS.is_dir():
        pytest.fail(
            f"the shared test models are missing: {ASSETS} (CI lays ../shared beside the clone)"
        )
    return ASSETS
