from __future__ import annotations

import os
from pathlib import Path

import pytest
from hypothesis import settings

# CI runs the same examples every time (a red run must be reproducible); a developer's run
# explores new ones.
settings.register_profile("ci", derandomize=True, database=None)
settings.register_profile("dev")
settings.load_profile("ci" if os.environ.get("CI") else "dev")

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


@pytest.fixture(scope="session")
def gl():  # type: ignore[no-untyped-def]
    """The one GL renderer of the test session (contexts are created here only)."""
    from renderer.gl import GLRenderer

    renderer = GLRenderer()
    yield renderer
    renderer.release()
