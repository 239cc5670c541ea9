from __future__ import annotations

import json
import os
import subprocess
import urllib.request
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from hypothesis import settings

from service.readiness import free_port, wait_ready

# `make test` runs the same examples for everyone, CI or not (a fresh clone's run failed on an
# example CI never drew: issue 27); exploring new ones is asked for, `make test-explore`
# (TOONLIT_EXPLORE=1), and what it finds is kept as an explicit @example.
settings.register_profile("fixed", derandomize=True, database=None)
settings.register_profile("explore")
settings.load_profile("explore" if os.environ.get("TOONLIT_EXPLORE") else "fixed")

from tests.paths import ASSETS, EXAMPLES, ROOT, SHARED, TOONLIT  # noqa: E402

__all__ = ["ASSETS", "EXAMPLES", "ROOT", "SHARED", "TOONLIT"]


@pytest.fixture(scope="session")
def assets() -> Path:
    if not ASSETS.is_dir():
        pytest.fail(
            f"the shared test models are missing: {ASSETS} (CI lays ../shared beside the clone; "
            "TOONLIT_SHARED names another place)"
        )
    return ASSETS


@pytest.fixture(scope="session")
def gl():  # type: ignore[no-untyped-def]
    """The GL renderer of the test session (one context serves almost every test)."""
    from renderer.gl import GLRenderer

    renderer = GLRenderer()
    yield renderer
    renderer.release()


def post_scene(url: str, scene: dict[str, Any], timeout: float = 60) -> tuple[bytes, Any]:
    """POST a scene to a live service's /v1/render: the body and the headers."""
    req = urllib.request.Request(
        url + "/v1/render",
        data=json.dumps(scene).encode(),
        headers={"Content-Type": "application/json"},
        method="POST",
    )
    with urllib.request.urlopen(req, timeout=timeout) as r:
        return r.read(), r.headers


@pytest.fixture(scope="session")
def live_server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[str]:
    port = free_port()
    log_path = tmp_path_factory.mktemp("serve") / "serve.log"
    log = log_path.open("wb")
    proc = subprocess.Popen(
        [TOONLIT, "serve", "--host", "127.0.0.1", "--port", str(port), "--log-level", "warning"],
        cwd=ROOT,
        stdout=log,
        stderr=subprocess.STDOUT,
    )
    url = f"http://127.0.0.1:{port}"
    try:
        if wait_ready(url, proc, timeout=60) is None:
            pytest.fail(f"toonlit serve did not become ready: {log_path.read_text()}")
        yield url
    finally:
        proc.terminate()
        proc.wait(20)
        log.close()
